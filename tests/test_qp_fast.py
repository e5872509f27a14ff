"""The preallocated fast path solves the same QP as QPLaw with the same three limits."""

from __future__ import annotations

import numpy as np

import qpservo as qs
from qpservo.features.projection import transform_points
from qpservo.laws.qp import QPLaw
from qpservo.qp import FieldOfViewLimit, JointPositionLimit, JointVelocityLimit
from qpservo.qp.fast import PointServoQP
from qpservo.robot import Robot
from qpservo.spatial import inverse
from qpservo.task import VisualTask


def test_fast_path_matches_qplaw_including_active_limits():
    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera()
    a, Z = 0.1, 0.5
    goal = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    wP = transform_points(robot.fMc(robot.q_home), goal)
    desired = qs.ImagePoint.from_points(goal)
    fast = PointServoQP(robot, camera, 4, gain=40.0, dt=0.01, margin=20.0)
    fast.set_desired(desired.x, desired.y)
    law = QPLaw(gain=40.0, dt=0.01, solver="daqp",
                limits=[JointPositionLimit(robot), JointVelocityLimit(robot), FieldOfViewLimit(camera, margin=20.0)])
    rng = np.random.default_rng(0)
    n_active = 0
    n_tested = 0
    while n_tested < 10:
        q = np.clip(robot.q_home + rng.normal(0, 0.15, robot.nq), robot.q_min + 1e-3, robot.q_max - 1e-3)
        cP = transform_points(inverse(robot.fMc(q)), wP)
        if np.any(cP[:, 2] < 0.05):
            continue
        current = qs.ImagePoint.from_points(cP)
        if not camera.contains(current.pixels(camera), margin=20.0).all():
            continue  # hard FoV infeasible at this draw: QPLaw would relax, the fast path stops
        n_tested += 1
        np.testing.assert_allclose(fast.interaction_matrix(current.x, current.y, current.Z),
                                   current.interaction_matrix(), atol=1e-14)
        task = VisualTask()
        task.add(current, desired)
        step = law.step(task, robot, q)
        q_dot, flag = fast.step(q, current.x, current.y, current.Z)
        assert flag >= 1 and step.status == "optimal"
        np.testing.assert_allclose(q_dot, step.q_dot, atol=1e-7)
        n_active += bool(step.active)
    assert n_active > 0  # some draws do hit a limit, so the comparison covers active sets
