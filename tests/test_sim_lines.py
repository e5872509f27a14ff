"""The lines task (four edge lines of the square, ViSP vpFeatureLine) in the closed loop.

The (rho, theta) the vision code computes through measured corners (:func:`qpservo.vision.lines_from_corners`)
must be the same parametrization, on the same branch of the (rho, theta) ~ (-rho, theta + pi) ambiguity,
as :meth:`qpservo.features.Line.from_segments` from the 3D points; the task's interaction matrix must
predict how those measured lines move.
"""

import numpy as np
import pytest

from qpservo.features.lines import Line
from qpservo.sim.measurement import Observation
from qpservo.sim.scenarios import prepare, run_scenario, scenario
from qpservo.sim.tasks import LinesTask
from qpservo.spatial import exp6, inverse, pose_from_theta_u
from qpservo.vision import lines_from_corners

SQUARE = np.array([[-0.08, -0.08, 0.0], [0.08, -0.08, 0.0], [0.08, 0.08, 0.0], [-0.08, 0.08, 0.0]])


def _poses(n=6, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        yield pose_from_theta_u([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.3, 0.8)],
                                rng.uniform(-0.6, 0.6, 3) * [1, 1, 4])


def _xy(cMo):
    cP = SQUARE @ cMo[:3, :3].T + cMo[:3, 3]
    return cP[:, :2] / cP[:, 2:]


def test_lines_through_corners_match_line_from_segments():
    for cMo in _poses(12):
        measured = lines_from_corners(_xy(cMo))
        ref = Line.from_segments(cMo, SQUARE, np.roll(SQUARE, -1, axis=0))
        assert np.allclose(measured[:, 0], ref.rho, atol=1e-12)
        assert np.allclose(measured[:, 1], ref.theta, atol=1e-12)


def test_lines_task_interaction_matrix_predicts_the_measured_lines():
    """Finite differences through the builder: move the camera by exp6(v h), re-measure the corners."""
    sc = scenario("panda_lines")
    setup = prepare(sc)
    builder = LinesTask(setup.camera)
    builder.set_desired(setup.cdMo, setup.truth.oP)
    rng = np.random.default_rng(1)
    h = 1e-6
    checked = 0
    for cMo in _poses(20, seed=2):
        uv, _, inside = setup.truth.project(cMo)
        if not np.all(inside):
            continue
        task, _ = builder.build(Observation(uv=uv, found=inside), cMo)
        v = rng.normal(size=6) * [0.1, 0.1, 0.1, 0.3, 0.3, 0.3]
        moved_cMo = inverse(exp6(v * h)) @ cMo  # the camera moved by exp6(v h)
        uv_h, _, _ = setup.truth.project(moved_cMo)
        moved, _ = builder.build(Observation(uv=uv_h, found=inside), moved_cMo)
        ds = moved.error() - task.error()
        ds[1::2] = (ds[1::2] + np.pi) % (2 * np.pi) - np.pi
        assert np.allclose(ds / h, task.interaction_matrix() @ v, rtol=1e-4, atol=1e-5)
        checked += 1
    assert checked >= 4


@pytest.mark.parametrize("law", ["classic", "qp"])
def test_lines_closed_loop_converges_geometric(law):
    rec, m = run_scenario("panda_lines", law, "geometric")
    e = rec.arrays("error_norm")
    assert e[0] > 0.5 and e[-1] < 0.005 * e[0]
    assert m.converged and m.final_error_px < 1.0 and m.lost_steps == 0 and m.steps_violated == 0
    # the error decreases (exponentially, lambda = 1/s): no sign error in the lines or their matrix
    assert np.all(np.diff(e[::10]) < 0)


def test_lines_closed_loop_image_mode_briefly():
    rec, m = run_scenario("panda_lines", "qp", "image", steps=40)
    _, geo = run_scenario("panda_lines", "qp", "geometric", steps=40)
    e = rec.arrays("error_norm")
    assert m.lost_steps == 0 and m.steps_violated == 0
    assert e[-1] < 0.5 * e[0]  # 40 steps = 0.8 s at lambda = 1/s: e^-0.8 = 0.45
    # the image-measured corners are within 1.5 px of the true ones along the run
    diff = np.linalg.norm(rec.arrays("uv_measured") - rec.arrays("uv"), axis=2)
    assert np.max(diff) < 1.5
    assert m.final_error_px == pytest.approx(geo.final_error_px, abs=2.0)
