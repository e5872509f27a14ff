"""Package-level contracts: the public API names and the import rule of the architecture."""

import subprocess
import sys
import tempfile
from pathlib import Path

import qpservo as qs


def test_controller_imports_no_simulator_vision_or_plotting():
    code = (
        "import sys, qpservo, qpservo.laws.qp, qpservo.qp, qpservo.robot\n"
        "heavy = [m for m in sys.modules if m.split('.')[0] in ('mujoco', 'cv2', 'matplotlib')]\n"
        "print(','.join(heavy))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == ""


def test_public_api_names():
    names = [
        "ImagePoint", "PolarPoint", "Point3D", "Depth", "Line", "Ellipse", "Segment", "ThetaU",
        "Translation", "AdaptiveGain", "VisualTask", "ClassicLaw", "FreeFlyingCamera", "QpServoError",
        "Robot", "models", "QPLaw", "PinholeCamera", "JointPositionLimit", "JointVelocityLimit",
        "FieldOfViewLimit",
    ]  # fmt: skip
    missing = [n for n in names if not hasattr(qs, n)]
    assert missing == []
    assert issubclass(qs.InvalidDepthError, qs.QpServoError)


def test_cli_help_lists_the_subcommands():
    from qpservo.cli import build_parser

    text = build_parser().format_help()
    assert "demo" in text and "bench" in text


def test_cli_reports_a_bad_option_without_traceback():
    def run(*args):
        return subprocess.run([sys.executable, "-m", "qpservo.cli", *args], capture_output=True, text=True)

    bad_scenario = run("demo", "--scenario", "nope")  # refused by the parser, with the valid names
    assert bad_scenario.returncode == 2
    assert "nope" in bad_scenario.stderr and "panda_ibvs" in bad_scenario.stderr
    bad_solver = run("demo", "--mode", "geometric", "--law", "qp", "--solver", "nope", "--steps", "1",
                     "--no-video", "--out", str(Path(tempfile.mkdtemp())))
    assert bad_solver.returncode == 2  # a QpServoError from the library: one line, no traceback
    assert "qpservo: error: unknown QP solver 'nope'" in bad_solver.stderr and "daqp" in bad_solver.stderr
    for out in (bad_scenario, bad_solver):
        assert "Traceback" not in out.stderr
