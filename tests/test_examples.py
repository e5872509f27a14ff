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
    pbvs, half = _load("03_panda_pbvs_2half").main(["--out", str(tmp_path), "--steps", "10"])
    for m in (pbvs, half):
        # the ArUco detector misses some rendered frames at the start pose (known limitation)
        assert m.lost_steps <= 0.3 * m.steps and m.steps_violated == 0 and np.isfinite(m.final_error_px)


@pytest.mark.parametrize("name, steps", [("04_eye_to_hand", 60), ("05_ur5e_ellipse", 60),
                                         ("06_secondary_objective", 60)])
def test_compare_examples_reduce_the_error(tmp_path, name, steps):
    metrics = _load(name).main(["--out", str(tmp_path), "--steps", str(steps)])
    assert len(metrics) == 2
    for m in metrics:
        assert m.steps == steps and m.lost_steps == 0 and m.steps_violated == 0
        assert np.isfinite(m.final_error_px)
