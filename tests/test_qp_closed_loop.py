"""Closed-loop kinematic servoing on the Panda (q += q_dot dt), classic law vs QP law, every solver.

Start poses where the classic law fails: a large rotation about (nearly) the optical axis (the camera
retreat of classic IBVS drives joints past their limits and points out of the image), and depths
estimated 3x too large. The QP law must keep every point inside the image and every joint inside its
limits at every step, and converge when the goal is reachable.
"""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.features.projection import transform_points
from qpservo.laws.classic import ClassicLaw
from qpservo.laws.gain import AdaptiveGain
from qpservo.laws.qp import QPLaw
from qpservo.qp import FieldOfViewLimit, JointPositionLimit, JointVelocityLimit, available_solvers
from qpservo.robot import Robot
from qpservo.spatial import inverse
from qpservo.task import VisualTask

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
DT = 0.01
GAIN = AdaptiveGain(4.0, 0.8, 30.0)  # [1/s]


@pytest.fixture(scope="module")
def scene():
    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    a, Z = 0.1, 0.5  # [m] 0.2 m square, 0.5 m in front of the camera at home
    cP = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    wP = transform_points(robot.fMc(robot.q_home), cP)
    return robot, wP, qs.ImagePoint.from_points(cP)


def run(scene, law, q, steps, depth_scale=1.0):
    """Servo for ``steps`` steps; returns per-step min joint margin [rad], points inside, error [px]."""
    robot, wP, desired = scene
    task = VisualTask("current")
    q = q.copy()
    margins, inside, errors, statuses = [], [], [], set()
    for _ in range(steps):
        cP = transform_points(inverse(robot.fMc(q)), wP)
        if np.any(cP[:, 2] <= 1e-3):  # a point went behind the camera
            inside.append(False)
            break
        current = qs.ImagePoint.from_points(cP)
        uv = current.pixels(CAMERA)
        inside.append(bool(CAMERA.contains(uv).all()))
        margins.append(float(np.min(np.minimum(q - robot.q_min, robot.q_max - q))))
        errors.append(float(np.max(np.abs(uv - desired.pixels(CAMERA)))))
        estimate = qs.ImagePoint(current.x, current.y, current.Z * depth_scale)
        if task.pairs:
            task.update(0, estimate)
        else:
            task.add(estimate, desired)
        if isinstance(law, QPLaw):
            step = law.step(task, robot, q)
            statuses.add(step.status)
            q_dot = step.q_dot
        else:
            q_dot = law.joint_velocity(task, np.eye(6), robot.camera_jacobian(q))
        q = q + q_dot * DT
    return np.array(margins), np.array(inside), np.array(errors), statuses


def qp_law(robot, solver):
    return QPLaw(gain=GAIN, dt=DT, solver=solver,
                 limits=[JointPositionLimit(robot), JointVelocityLimit(robot), FieldOfViewLimit(CAMERA, margin=20.0)])


def start(robot, dq7):
    q = robot.q_home.copy()
    q[6] += dq7
    return q


ROTATION = -2.4  # [rad] on joint 7: 137 degrees about an axis close to the optical axis


def test_classic_law_fails_from_the_rotation_start(scene):
    margins, inside, _, _ = run(scene, ClassicLaw(GAIN), start(scene[0], ROTATION), 500)
    assert margins.min() < 0.0  # a joint passes its limit
    assert not inside.all()  # and a point leaves the image


@pytest.mark.parametrize("solver", available_solvers())
def test_qp_law_keeps_limits_and_converges_from_the_rotation_start(scene, solver):
    robot = scene[0]
    margins, inside, errors, statuses = run(scene, qp_law(robot, solver), start(robot, ROTATION), 500)
    assert inside.all() and len(inside) == 500
    assert margins.min() >= -1e-9
    assert errors[-1] < 1.0, errors[-1]
    assert "optimal" in statuses and statuses <= {"optimal", "relaxed"}  # OSQP may relax a step


def test_classic_law_fails_with_wrong_depths(scene):
    _, inside, _, _ = run(scene, ClassicLaw(GAIN), start(scene[0], 1.8), 500, depth_scale=3.0)
    assert not inside.all()


@pytest.mark.parametrize("solver", available_solvers())
def test_qp_law_keeps_limits_with_wrong_depths(scene, solver):
    robot = scene[0]
    margins, inside, errors, _ = run(scene, qp_law(robot, solver), start(robot, 1.8), 300, depth_scale=3.0)
    assert inside.all() and len(inside) == 300
    assert margins.min() >= -1e-9
    assert errors[-1] < 0.5 * errors[0]  # still makes progress toward the goal
