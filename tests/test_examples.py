"""Every example runs briefly (few steps) headless and reports sensible metrics."""

import importlib.util
import json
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


def _read_outputs(out, name):
    """The example's plot (a non-empty PNG) and its metrics JSON, read back."""
    png = out / f"{name}.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    return json.loads((out / f"{name}_metrics.json").read_text())


def test_08_eye_to_hand_plain_loop_converges_in_view(tmp_path):
    result = _load("08_eye_to_hand_qp_loop").main(["--mode", "geometric", "--out", str(tmp_path)])
    assert result["error_px"] < 0.5 and result["statuses"] == {"optimal": 300}
    assert result["worst_margin_px"] >= 20.0  # the field-of-view limit's margin
    written = _read_outputs(tmp_path, "08_eye_to_hand_qp_loop")
    assert written["mode"] == "geometric" and written["steps"] == 300 and written["statuses"] == {"optimal": 300}
    assert written["error_px"] == pytest.approx(result["error_px"]) and written["worst_joint_margin_rad"] > 0.0


def test_08_eye_to_hand_plain_loop_image_mode_briefly(tmp_path):
    result = _load("08_eye_to_hand_qp_loop").main(["--steps", "8", "--out", str(tmp_path)])
    assert result["statuses"] == {"optimal": 8}  # every disc found in every rendered frame
    assert 0.0 < result["error_px"] < 92.0  # from about 92 px at the start, decreasing
    written = _read_outputs(tmp_path, "08_eye_to_hand_qp_loop")
    assert written["mode"] == "image" and written["steps"] == 8
    assert written["worst_margin_px"] == pytest.approx(result["worst_margin_px"]) and result["worst_margin_px"] >= 20.0


def test_09_custom_limit_holds_and_says_the_task_is_blocked(tmp_path):
    free, table = _load("09_custom_limit").main(["--out", str(tmp_path)])
    assert free["error_px"] < 1.0 and free["lowest_above_table_m"] == pytest.approx(0.20, abs=2e-3)
    assert table["lowest_above_table_m"] >= 0.25 - 1e-6
    assert table["status"] == "optimal" and table["blocked"] and table["error_px"] > 10.0
    assert "the task is blocked" in table["message"] and "CameraAboveTable[camera 0.25 m above the table]" in \
        table["message"]
    written = _read_outputs(tmp_path, "09_custom_limit")
    assert [w["name"] for w in written] == [free["name"], table["name"]] and written[1]["mode"] == "geometric"
    assert written[1]["lowest_above_table_m"] == pytest.approx(table["lowest_above_table_m"])
    assert written[1]["blocked"] and written[1]["statuses"] == {"optimal": 300}


def test_09_custom_limit_image_mode_briefly(tmp_path):
    """The rendered discs are found in every frame and their centroids give the geometric run's error."""
    free, table = _load("09_custom_limit").main(["--mode", "image", "--steps", "5", "--out", str(tmp_path)])
    geometric, _ = _load("09_custom_limit").main(["--steps", "5", "--out", str(tmp_path / "geometric")])
    for r in (free, table):
        assert r["statuses"] == {"optimal": 5}
    assert free["error_px"] == pytest.approx(geometric["error_px"], abs=0.5)
    assert _read_outputs(tmp_path, "09_custom_limit")[0]["mode"] == "image"


def test_examples_do_not_use_the_private_compare_module():
    for path in sorted(EXAMPLES.glob("0*.py")):
        assert "_compare" not in path.read_text(), path.name
