"""`qpservo demo` end to end (briefly), the harness's argument checks, and the metrics table."""

import argparse
import json

import numpy as np
import pytest

from qpservo.cli import build_parser
from qpservo.errors import InvalidValueError
from qpservo.sim import demo
from qpservo.sim.loop import Record
from qpservo.sim.metrics import compute_metrics, format_table
from qpservo.sim.scenarios import SCENARIOS, make_controller, prepare, run_scenario
from qpservo.sim.video import write_video


def test_demo_writes_plot_video_and_metrics(tmp_path, capsys):
    args = build_parser().parse_args(["demo", "--out", str(tmp_path), "--steps", "8", "--mode", "geometric"])
    assert demo.main(args) == 0
    out = capsys.readouterr().out
    assert "final error [px]" in out and "classic" in out and "qp" in out
    assert (tmp_path / "panda_ibvs.png").stat().st_size > 0
    videos = list(tmp_path.glob("panda_ibvs.*[4f]"))  # .mp4 or the .gif fallback
    assert videos and videos[0].stat().st_size > 0
    metrics = json.loads((tmp_path / "panda_ibvs_metrics.json").read_text())
    assert [m["name"] for m in metrics] == ["classic", "qp"]


def test_demo_single_law_no_video(tmp_path):
    args = argparse.Namespace(scenario="eye_to_hand", law="qp", solver="daqp", mode="geometric",
                              out=str(tmp_path), steps=5, video=False)
    assert demo.main(args) == 0
    assert not list(tmp_path.glob("eye_to_hand.mp4")) and not list(tmp_path.glob("eye_to_hand.gif"))
    assert (tmp_path / "eye_to_hand.png").stat().st_size > 0
    metrics = json.loads((tmp_path / "eye_to_hand_metrics.json").read_text())
    assert [(m["name"], m["steps"]) for m in metrics] == [("qp", 5)]


def test_control_rate_must_divide_the_physics_step():
    sc = SCENARIOS["panda_ibvs"]
    setup = prepare(sc)
    with pytest.raises(InvalidValueError, match="333"):
        run_scenario(sc.replace(control_rate=333.0), "qp", "geometric", steps=2, setup=setup)
    with pytest.raises(InvalidValueError, match="-5"):
        run_scenario(sc.replace(control_rate=-5.0), "classic", "geometric", steps=2, setup=setup)
    assert make_controller(sc, setup, "classic").name == "classic"


def test_metrics_convergence_and_violations():
    rec = Record(t=[0.0, 0.1, 0.2, 0.3], error_px=[5.0, 0.5, 2.0, 0.4], fov_margin=[3.0, -1.0, 2.0, 4.0],
                 joint_margin=[0.1, 0.1, -0.01, 0.2], status=["optimal"] * 3 + ["lost"], solve_time=[1e-4] * 4,
                 build_time=[2e-5, 2e-5, 2e-5, 0.0],
                 error_norm=[1.0, 0.1, 0.2, 0.05], name="x")
    m = compute_metrics(rec, threshold_px=1.0)
    assert m.converged and m.converged_at == pytest.approx(0.3)
    assert (m.fov_violations, m.joint_violations, m.steps_violated) == (1, 1, 2)
    assert m.worst_fov_margin_px == -1.0 and m.worst_joint_margin_rad == -0.01
    assert m.step_time_median_us == pytest.approx(120.0)  # solve + build, the lost step left out
    assert not compute_metrics(rec, threshold_px=0.3).converged
    assert "steps violated" in format_table([m]) and "2 / 4" in format_table([m])
    assert np.isfinite(m.tracking_error_px)


def test_video_frames_are_labelled_with_their_own_time():
    """9 steps at 0.1 s with a frame every 4 steps: frames at 0, 0.4, 0.8 s (the label was once
    derived as len(t) // len(frames) = 3 steps apart: 0.6 s on the last frame)."""
    from qpservo.sim.video import annotate, compose_frames

    img = np.full((48, 320, 3), 255, np.uint8)
    uv = np.array([[10.0, 20.0]])
    rec = Record(t=[0.1 * k for k in range(9)], dt=0.1, name="qp", uv_desired=np.array([[30.0, 30.0]]),
                 frames=[(0.1 * k, img, img, uv) for k in (0, 4, 8)])
    frames = compose_frames(rec)
    assert len(frames) == 3 and frames[-1].shape == (48, 640, 3)
    assert np.array_equal(frames[-1][:, :320], annotate(img, uv, rec.uv_desired, "qp  t = 0.80 s"))
    assert not np.array_equal(frames[-1][:, :320], annotate(img, uv, rec.uv_desired, "qp  t = 0.60 s"))
    with pytest.raises(InvalidValueError, match="no frames"):
        write_video([], "unused.mp4")
