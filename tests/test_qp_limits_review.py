"""Review of the visibility limits: checked parameters (an occlusion limit's uncertainty, a line limit's
image rows), the capped-tightening flag, the order-independent camera-twist bound and its fit, and the
latency prediction's error bound."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidValueError
from qpservo.features.projection import transform_points

CAMERA = qs.PinholeCamera()


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def test_occlusion_uncertainty_is_checked_when_assigned_later(robot):
    """It was a plain attribute: 0.2 assigned after construction was accepted, and the next step failed
    with an AttributeError ('float' object has no attribute 'is_zero')."""
    q = robot.q_home
    P = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P * [1.1, 1.1, 1]))
    ball = qs.SphereOccluder(transform_points(robot.fMc(q), np.array([[0.2, 0.2, 0.3]]))[0], 0.01)
    occ = qs.OcclusionLimit(CAMERA, [ball])
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot), occ])
    law.step(task, robot, q)
    for bad in (0.2, {"focal": 0.2}, "0.2"):
        with pytest.raises(InvalidValueError, match="uncertainty must be a qpservo.Uncertainty"):
            occ.uncertainty = bad
    assert occ.uncertainty is None
    occ.uncertainty = qs.Uncertainty(focal=0.1)  # a real one is taken and used
    assert law.step(task, robot, q).status == "optimal"
    assert occ.num_rows(law.step(task, robot, q).context) == 4 + 6
    occ.uncertainty = None
    assert occ.num_rows(law.step(task, robot, q).context) == 4


@pytest.mark.parametrize("rows", [(480.0,), (120.0, 480.0), (-0.5,), (479.5,), (), "middle", [[100.0, 200.0]]])
def test_line_limit_refuses_rows_outside_the_image(rows):
    """The image's rows are 0 .. H - 1 (camera.bounds(0)); rows_px = 480 was accepted for a 480-row image."""
    with pytest.raises(InvalidValueError, match=r"rows_px must be image rows .* \[0, 479\] px"):
        qs.LineFieldOfViewLimit(CAMERA, rows_px=rows)
    limit = qs.LineFieldOfViewLimit(CAMERA, rows_px=(0.0, 479.0))
    with pytest.raises(InvalidValueError, match="rows_px"):
        limit.rows_px = rows
    np.testing.assert_array_equal(limit.rows_px, [0.0, 479.0])  # unchanged by the refused assignment
