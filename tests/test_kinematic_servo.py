"""Closed-loop 4-point IBVS on the Panda, integrated kinematically (q += q_dot dt).

Eye-in-hand: the camera on the flange servoes to the image of 4 world points seen from a desired
configuration. Eye-to-hand: the fixed camera watches the 4 marker discs of the flange, and the arm
brings them to their image at a desired configuration. Both use the classic law (seed eq. 8)
with the Jacobians of seed eqs. 3 and 5 built by the Robot.
"""

import numpy as np
import pytest

from qpservo import models
from qpservo.camera import PinholeCamera
from qpservo.features import ImagePoint
from qpservo.laws.classic import ClassicLaw
from qpservo.robot import Robot
from qpservo.spatial import inverse
from qpservo.task import VisualTask

DT = 0.04  # [s]
GAIN = 1.5  # [1/s]
STEPS = 250


def project(cMf, fP):
    cP = (cMf[:3, :3] @ fP.T).T + cMf[:3, 3]
    return ImagePoint.from_points(cP)


def run(robot, q0, measure, jacobian_velocity):
    """Integrate q += q_dot dt; return the error norms (STEPS + 1,) and the final q."""
    camera = PinholeCamera()
    q = q0.copy()
    norms = []
    for _ in range(STEPS):
        task_error, q_dot = jacobian_velocity(q, measure(q))
        norms.append(np.linalg.norm(task_error))
        assert np.all(np.abs(q_dot) <= robot.v_max), "commanded joint velocity above the MJCF limits"
        q = q + q_dot * DT
        assert np.all(q >= robot.q_min) and np.all(q <= robot.q_max), "left the joint range"
        assert camera.contains(measure(q).pixels(camera), margin=0).all(), "a point left the image"
    norms.append(np.linalg.norm(jacobian_velocity(q, measure(q))[0]))
    return np.array(norms), q


def assert_converged(norms):
    assert norms[0] > 0.05  # a real displacement to correct
    assert norms[-1] < 1e-6
    # the error decreases at every step (exponential decrease of the classic law, lambda dt < 1)
    assert np.all(np.diff(norms) < 0.0)
    # and roughly at the rate exp(-lambda t) near convergence
    assert norms[-1] / norms[-51] < np.exp(-0.5 * GAIN * 50 * DT)


@pytest.mark.parametrize("interaction", ["current", "mean"])
def test_eye_in_hand_four_points_converges(interaction):
    robot = Robot.from_mjcf(models.path("panda"))
    q_star = robot.q_home
    # a 0.2 m square 0.5 m in front of the camera at the desired configuration
    fMc_star = robot.fMc(q_star)
    cP_star = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    fP = (fMc_star[:3, :3] @ cP_star.T).T + fMc_star[:3, 3]
    desired = project(inverse(fMc_star), fP)
    task = VisualTask(interaction=interaction)
    index = task.add(desired, desired)
    law = ClassicLaw(gain=GAIN)

    def measure(q):
        return project(inverse(robot.fMc(q)), fP)

    def step(q, feature):
        task.update(index, feature)
        q_dot = law.joint_velocity(task, robot.cVe, robot.eJe(q))
        np.testing.assert_allclose(law.J, robot.eye_in_hand_jacobian(task.interaction_matrix(), q),
                                   atol=1e-12)
        return task.error(), q_dot

    q0 = q_star + np.array([0.1, -0.1, -0.1, 0.15, 0.1, -0.1, 0.5])
    norms, q = run(robot, q0, measure, step)
    assert_converged(norms)
    # 8 independent features fix the 6-dof camera pose: the camera is back at its desired pose
    np.testing.assert_allclose(robot.fMc(q), fMc_star, atol=1e-6)


def test_eye_to_hand_four_markers_converges():
    robot = Robot.from_mjcf(models.path("panda_eye_to_hand"))
    fMc = robot.frame_pose(robot.q_home, "fixed_camera")
    cMf = inverse(fMc)
    q_star = robot.q_home + np.array([0.1, 0.1, -0.05, 0.1, 0.0, -0.1, 0.2])

    def measure(q):
        fP = np.array([robot.frame_pose(q, f"marker{i}")[:3, 3] for i in range(4)])
        return project(cMf, fP)

    desired = measure(q_star)
    task = VisualTask()
    index = task.add(desired, desired)
    law = ClassicLaw(gain=GAIN)

    def step(q, feature):
        task.update(index, feature)
        q_dot = law.eye_to_hand_velocity(task, robot.cVf(fMc), robot.fVe(q), robot.eJe(q))
        np.testing.assert_allclose(law.J, robot.eye_to_hand_jacobian(task.interaction_matrix(), q, fMc),
                                   atol=1e-12)
        return task.error(), q_dot

    q0 = q_star + np.array([-0.2, 0.15, 0.2, -0.2, 0.2, 0.2, -0.3])
    norms, q = run(robot, q0, measure, step)
    assert_converged(norms)
    np.testing.assert_allclose(robot.fMe(q), robot.fMe(q_star), atol=1e-6)
