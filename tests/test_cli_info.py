"""``qpservo --version`` and ``qpservo info``: the version of the project, the versions of the packages
and solvers actually installed, the solvers available, the models folder and the MuJoCo GL backend."""

from __future__ import annotations

import importlib.metadata as metadata
import json
import os
import subprocess
import sys
from pathlib import Path

import qpservo as qs
from qpservo import cli
from qpservo.qp.solvers.daqp_solver import DaqpSolver

ROOT = Path(__file__).resolve().parents[1]


def _run(*args, env=None):
    return subprocess.run([sys.executable, "-m", "qpservo.cli", *args], capture_output=True, text=True, env=env)


def test_version_is_the_projects():
    out = _run("--version")
    assert out.returncode == 0, out.stderr
    text = (ROOT / "pyproject.toml").read_text()
    declared = next(line.split("=", 1)[1].strip().strip('"') for line in text.splitlines()
                    if line.startswith("version"))
    assert out.stdout.strip() == qs.__version__ == declared


def test_info_reports_the_installed_versions_and_solvers(capsys):
    assert cli.main(["info"]) == 0
    text = capsys.readouterr().out
    lines = text.splitlines()
    assert lines[0].startswith(f"qpservo {qs.__version__} ")
    for label, dist in [("numpy", "numpy"), ("pinocchio", "pin"), ("qpsolvers", "qpsolvers"), ("mujoco", "mujoco"),
                        ("mink", "mink"), ("numba", "numba")]:
        (row,) = [line for line in lines if line.split()[:1] == [label]]
        assert row.split()[1] == metadata.version(dist), row
    available = qs.available_solvers()
    assert f"available solvers: {', '.join(available)}" in lines
    for name in available:  # every solver with the version of the distribution that provides it
        (row,) = [line for line in lines if line.strip().startswith((name + " ", name + "*"))]
        assert row.split("]")[1].split()[0] == "available", row
        dist = row.split("[")[1].split("]")[0]
        assert row.split()[1] == metadata.version(dist), row
    assert "daqp*" in text  # qpservo's direct adapter
    if "daqp" in available:  # and the binding it calls, as the adapter reports it
        (row,) = [line for line in lines if line.strip().startswith("daqp*")]
        binding = DaqpSolver().binding
        assert row.endswith("(C API)" if binding == "c_api" else "(daqp.solve)"), row
        assert cli.info()["solvers"]["daqp"]["binding"] == binding
    assert f"models: {len(qs.models.names())} in {qs.models.MODELS_DIR}" in lines
    assert "GL backend: " in text


def test_info_json_gl_backend_from_the_environment():
    env = {k: v for k, v in os.environ.items() if k != "MUJOCO_GL"}
    unset = _run("info", "--json", env=env)
    assert unset.returncode == 0, unset.stderr
    report = json.loads(unset.stdout)
    assert report["gl_backend"]["MUJOCO_GL"] is None and report["gl_backend"]["backend"] == "egl"
    assert "unset" in report["gl_backend"]["note"]
    chosen = json.loads(_run("info", "--json", env={**env, "MUJOCO_GL": "egl"}).stdout)
    assert chosen["gl_backend"] == {"MUJOCO_GL": "egl", "backend": "egl", "note": "set by the user"}
    assert report["packages"]["mink"]["version"] == metadata.version("mink")
    assert report["available_solvers"] == list(qs.available_solvers())
    assert report["models"] == {"path": str(qs.models.MODELS_DIR), "count": len(qs.models.names())}
    assert report["numba_compiles_kernels"] is True


def test_info_says_what_is_missing(monkeypatch):
    real = cli._version
    monkeypatch.setattr(cli, "_version", lambda dist: None if dist in ("mink", "quadprog") else real(dist))
    monkeypatch.setattr(cli, "_declared_solvers", lambda: ["daqp", "no_such_solver"])
    text = cli.format_info(cli.info())
    (mink_row,) = [line for line in text.splitlines() if line.split()[:1] == ["mink"]]
    assert "not installed" in mink_row
    (row,) = [line for line in text.splitlines() if line.strip().startswith("no_such_solver")]
    assert "not installed" in row and row.endswith("not available")
    (quadprog,) = [line for line in text.splitlines() if line.strip().startswith("quadprog")]
    assert "not installed" in quadprog


def test_help_lists_info():
    assert "info" in cli.build_parser().format_help()
