"""What happens around the solve: strict priorities never buy a secondary objective with a limit's
slack, a task with every measurement lost stops safely, and DAQP's cycling on an (always feasible)
relaxed problem is retried rather than answered with a safe stop."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs

CAMERA = qs.PinholeCamera()
SQUARE = np.array([[-0.08, -0.08, 0.5], [0.08, -0.08, 0.5], [0.08, 0.08, 0.5], [-0.08, 0.08, 0.5]])


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def _limits(robot):
    return [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, margin=20.0)]


def _task(shift=(0.02, -0.01)):
    desired = qs.ImagePoint.from_points(SQUARE)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(desired.x + shift[0], desired.y + shift[1], desired.Z), desired)
    return task


def test_strict_level_two_never_makes_a_limit_give_way_further(robot):
    """Joint 1 0.1 rad past its upper limit (the relaxed retry): however heavy the posture objective
    pulling it further, level 2 keeps level 1's slack, so the command does not depend on its weight
    (a weight of 1e4 gave way 3.63 rad/s instead of level 1's 2.83)."""
    q = robot.q_home.copy()
    q[0] = robot.q_max[0] + 0.1
    q_ref = q.copy()
    q_ref[0] += 1.0  # the posture's reference on the far side of the limit
    steps = {}
    for weight in (1e-3, 1.0, 1e4):
        law = qs.QPLaw(gain=0.5, limits=_limits(robot), priorities="strict",
                       objectives=[qs.PostureObjective(q_ref, rate=1.0, weight=weight)])
        steps[weight] = law.step(_task(), robot, q)
    for weight, step in steps.items():
        assert step.status == "relaxed", weight
        np.testing.assert_allclose(step.q_dot[0], steps[1e-3].q_dot[0], atol=1e-6)
        gave = step.slack_by_limit["JointPositionLimit"][0]
        assert gave == pytest.approx(steps[1e-3].slack_by_limit["JointPositionLimit"][0], abs=1e-6), weight
    assert steps[1e-3].slack_by_limit["JointPositionLimit"][0] > 1.0  # the limit did give way [rad/s]


def test_every_measurement_lost_is_a_safe_stop(robot):
    law = qs.QPLaw(limits=_limits(robot))
    task = _task()
    first = law.step(task, robot, robot.q_home)
    assert first.status == "optimal" and np.abs(first.q_dot).max() > 1e-3
    task.update(0, task.pairs[0][0], visible=False)  # the pair's only feature lost
    for k in (1, 2):
        step = law.step(task, robot, robot.q_home)
        assert step.status == "safe_stop" and "every feature of the task is lost" in step.message
        np.testing.assert_allclose(step.q_dot, 0.5**k * first.q_dot, atol=1e-12)  # decayed, step after step


def test_daqp_cycling_on_a_relaxed_problem_is_retried(robot):
    """A random state where DAQP's dual cycled on the relaxed problem (its slack-penalized cost 1e8):
    the law made a safe stop though the problem is feasible; the retry with proximal iterations
    solves it to clarabel's cost."""
    q = np.array([-1.1697973982082697, -0.5012498559202958, 0.38231242381396935, -1.8700423712003214,
                  0.8793673431903002, 1.2450083987479525, 1.428735901085553])
    cur = np.array([[-0.17379150463347853, -0.0803131820203029, 0.4404395871418635],
                    [0.08406751866156735, -0.04271839748880716, 0.5522339054002171],
                    [0.06664797483053546, 0.2633072539238084, 0.45348847553540905],
                    [-0.13023004517236486, 0.12490125803930152, 0.6649784886457015]])
    prev = np.array([-0.5356860508717963, -0.5580008054312805, 0.1719192164213402, -1.2394986585742929,
                     -1.318521931760456, -0.8881710812657982, -0.22223785571850502])
    desired = qs.ImagePoint.from_points(SQUARE)
    commands = {}
    for solver in ("daqp", "clarabel"):
        task = qs.VisualTask()
        task.add(qs.ImagePoint.from_points(cur), desired)
        limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                  qs.FieldOfViewLimit(CAMERA, margin=200.0), qs.JointAccelerationLimit(100.0)]
        law = qs.QPLaw(gain=10.0, limits=limits, solver=solver)
        law.q_dot_prev = prev
        step = law.step(task, robot, q)
        assert step.status == "relaxed", (solver, step.solver_raw_status)
        commands[solver] = step
    P = commands["clarabel"].problem
    cost = {s: P.objective(st.x) for s, st in commands.items()}
    assert cost["daqp"] == pytest.approx(cost["clarabel"], rel=1e-8)
