"""ViSP parity: tutorial-ibvs-4pts on the free-flying camera (ViSP 3.5 numbers)."""

import numpy as np
import pytest

import qpservo as qs
from qpservo.spatial import pose_from_theta_u

OBJECT_POINTS = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])


def image_points(cMo):
    return qs.ImagePoint(*qs.project_points(cMo, OBJECT_POINTS))


def run_tutorial(iterations=150, interaction="current"):
    cdMo = pose_from_theta_u([0.0, 0.0, 0.75], [0.0, 0.0, 0.0])
    cMo = pose_from_theta_u([0.15, -0.1, 1.0], np.radians([10.0, -10.0, 50.0]))
    task = qs.VisualTask(interaction)
    task.add(image_points(cMo), image_points(cdMo))
    law = qs.ClassicLaw(gain=0.5)
    camera = qs.FreeFlyingCamera(np.eye(4), dt=0.04)
    wMo = camera.wMc @ cMo
    velocities, squared_errors = [], []
    for _ in range(iterations):
        task.update(0, image_points(camera.cMo(wMo)))
        v = law.camera_velocity(task)
        squared_errors.append(float(task.error() @ task.error()))
        velocities.append(v)
        camera.apply(v)
    return np.array(velocities), np.array(squared_errors)


def test_first_velocity_matches_visp():
    v, _ = run_tutorial(iterations=1)
    expected = [0.010033, -0.044757, -0.063917, 0.075124, 0.001164, 0.515854]
    np.testing.assert_allclose(v[0], expected, atol=5e-7)


def test_squared_error_at_iteration_150_matches_visp():
    _, e2 = run_tutorial(iterations=150)
    assert e2[-1] == pytest.approx(5.2896e-4, abs=5e-8)
    assert np.all(np.diff(e2) < 0), "the error must decrease at every iteration"


@pytest.mark.parametrize("interaction", ["desired", "mean"])
def test_other_interaction_kinds_converge(interaction):
    _, e2 = run_tutorial(iterations=300, interaction=interaction)
    assert e2[-1] < 1e-4 * e2[0]
