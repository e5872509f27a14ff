"""Every example runs briefly (few steps) headless and reports sensible metrics."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


def _load(name):
    spec = importlib.util.spec_from_file_location(name, EXAMPLES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_01_feedforward_tracks_better(tmp_path):
    plain, ff = _load("01_pan_tilt_tracking").main(["--out", str(tmp_path), "--steps", "100"])
    assert ff.tracking_error_px < plain.tracking_error_px
    assert (tmp_path / "01_pan_tilt_tracking.png").stat().st_size > 0


def test_02_default_scenario_image_mode_briefly(tmp_path):
    classic, qp = _load("02_panda_ibvs").main(["--out", str(tmp_path), "--steps", "12"])
    assert qp.steps == 12 and qp.lost_steps == 0 and qp.steps_violated == 0
    assert classic.steps >= 1
    assert (tmp_path / "panda_ibvs.png").stat().st_size > 0


def test_03_pbvs_and_2half_image_mode_briefly(tmp_path):
    pbvs_c, pbvs_qp, half_c, half_qp = _load("03_panda_pbvs_2half").main(
        ["--out", str(tmp_path), "--steps", "12"])
    # PBVS with the classic law drives the marker corners out of the image from step 6 on: the
    # detector loses it; every other run detects the marker in every frame
    assert pbvs_c.fov_violations >= 3 and pbvs_c.lost_steps >= 3
    for m in (pbvs_qp, half_c, half_qp):
        assert m.steps == 12 and m.lost_steps == 0 and m.steps_violated == 0 and np.isfinite(m.final_error_px)
    assert (tmp_path / "03_panda_pbvs_2half.png").stat().st_size > 0


def test_06_secondary_objective_margins(tmp_path):
    # 250 of the scenario's 300 steps: the two converging laws converge at 4.2 s (step 211), every
    # worst margin falls before step 100
    classic, jla, qp = _load("06_secondary_objective").main(["--out", str(tmp_path), "--steps", "250"])
    assert classic.joint_violations > 0 and not classic.converged
    assert jla.converged and qp.converged and qp.steps_violated == 0
    assert qp.worst_joint_margin_rad > 0.2 > jla.worst_joint_margin_rad + 0.05
    assert (tmp_path / "panda_secondary.png").stat().st_size > 0


@pytest.mark.parametrize("name, steps", [("04_eye_to_hand", 60), ("05_ur5e_ellipse", 60)])
def test_compare_examples_reduce_the_error(tmp_path, name, steps):
    metrics = _load(name).main(["--out", str(tmp_path), "--steps", str(steps)])
    assert len(metrics) == 2
    for m in metrics:
        assert m.steps == steps and m.lost_steps == 0 and m.steps_violated == 0
        assert np.isfinite(m.final_error_px)


def test_08_eye_to_hand_plain_loop_converges_in_view():
    result = _load("08_eye_to_hand_qp_loop").main(["--mode", "geometric"])
    assert result["error_px"] < 0.5 and result["statuses"] == {"optimal": 300}
    assert result["worst_margin_px"] >= 20.0  # the field-of-view limit's margin


def test_08_eye_to_hand_plain_loop_image_mode_briefly():
    result = _load("08_eye_to_hand_qp_loop").main(["--steps", "8"])
    assert result["statuses"] == {"optimal": 8}  # every disc found in every rendered frame
    assert 0.0 < result["error_px"] < 92.0  # from about 92 px at the start, decreasing


def test_09_custom_limit_holds_and_says_the_task_is_blocked():
    free, table = _load("09_custom_limit").main([])
    assert free["error_px"] < 1.0 and free["lowest_above_table_m"] == pytest.approx(0.20, abs=2e-3)
    assert table["lowest_above_table_m"] >= 0.25 - 1e-6
    assert table["status"] == "optimal" and table["blocked"] and table["error_px"] > 10.0
    assert "the task is blocked" in table["message"] and "CameraAboveTable[camera 0.25 m above the table]" in \
        table["message"]


def test_examples_do_not_use_the_private_compare_module():
    for path in sorted(EXAMPLES.glob("0*.py")):
        assert "_compare" not in path.read_text(), path.name
