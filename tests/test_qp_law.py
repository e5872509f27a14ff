"""QPLaw: constructor checks, equivalence with the classic law, infeasible steps, priorities, limits."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidBoundsError, InvalidValueError, UnknownOptionError
from qpservo.features.projection import transform_points
from qpservo.laws.classic import ClassicLaw
from qpservo.laws.gain import AdaptiveGain
from qpservo.laws.qp import QPLaw
from qpservo.qp import (
    FieldOfViewLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    PostureObjective,
    QPAssembly,
    StepContext,
    available_solvers,
)
from qpservo.robot import Robot
from qpservo.spatial import inverse
from qpservo.task import VisualTask

SOLVERS = available_solvers()
CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)


@pytest.fixture(scope="module")
def robot():
    return Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def square_task(robot, q, offset=(0.02, -0.01), Z=0.5, a=0.08):
    """4-point task seen from the camera at q: desired square centred, current shifted by ``offset``."""
    cP = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    desired = qs.ImagePoint.from_points(cP)
    current = qs.ImagePoint(desired.x + offset[0], desired.y + offset[1], desired.Z)
    task = VisualTask()
    task.add(current, desired)
    return task


def all_limits(robot, **fov):
    return [JointPositionLimit(robot), JointVelocityLimit(robot), FieldOfViewLimit(CAMERA, **fov)]


# -- construction ---------------------------------------------------------------------------------


def test_unknown_solver_raises_listing_available(robot):
    with pytest.raises(UnknownOptionError, match="quadprog"):
        QPLaw(solver="gurobi-not-here")


@pytest.mark.parametrize("dt", [0.0, -0.01, float("nan"), float("inf"), "fast"])
def test_bad_dt_raises(dt):
    with pytest.raises(InvalidValueError, match="dt"):
        QPLaw(dt=dt)


@pytest.mark.parametrize("gain", [0.0, -1.0, float("nan"), "high"])
def test_bad_gain_raises(gain):
    with pytest.raises(InvalidValueError, match="gain"):
        QPLaw(gain=gain)


@pytest.mark.parametrize("margin", [-1.0, 240.0, float("nan")])
def test_bad_margin_raises(margin):
    with pytest.raises(InvalidValueError, match="margin"):
        FieldOfViewLimit(CAMERA, margin=margin)


def test_other_constructor_raises(robot):
    with pytest.raises(InvalidValueError, match="damping"):
        QPLaw(damping=-1.0)
    with pytest.raises(UnknownOptionError, match="lexicographic"):
        QPLaw(priorities="lexicographic")
    with pytest.raises(InvalidValueError, match="safe_decay"):
        QPLaw(safe_decay=2.0)
    with pytest.raises(InvalidValueError, match="Limit objects"):
        QPLaw(limits=["joint limits"])
    with pytest.raises(InvalidValueError, match="Objective objects"):
        QPLaw(objectives=[3])
    with pytest.raises(InvalidValueError, match="weight"):
        QPLaw(weight=-1.0)
    with pytest.raises(InvalidValueError, match="gain"):
        FieldOfViewLimit(CAMERA, gain=1.5)
    with pytest.raises(InvalidValueError, match="gain"):
        JointPositionLimit(robot, gain=0.0)
    with pytest.raises(InvalidValueError, match="slack_weight"):
        JointVelocityLimit(robot, slack_weight=0.0)
    with pytest.raises(InvalidValueError, match="v_max"):
        JointVelocityLimit(v_max=[1.0, -1.0])
    with pytest.raises(InvalidValueError, match="a_max"):
        JointAccelerationLimit(a_max=0.0)
    with pytest.raises(InvalidBoundsError, match="joint position"):
        JointPositionLimit(q_min=[0.0, 1.0], q_max=[1.0, 0.0])
    with pytest.raises(InvalidValueError, match="rate"):
        PostureObjective(rate=0.0)


# -- equivalence with the classic law -------------------------------------------------------------


@pytest.mark.parametrize("name", SOLVERS)
def test_equals_classic_law_when_nothing_is_active_redundant_panda(robot, name):
    """7-dof Panda, 8 rows of rank 6: with mu = 0 the law adds a min-norm second level, so the QP
    returns exactly the classic minimum-norm -lambda J^+ e."""
    q = robot.q_home
    task = square_task(robot, q)
    law = QPLaw(gain=0.5, dt=0.01, solver=name, damping=0.0, limits=all_limits(robot))
    step = law.step(task, robot, q)
    classic = ClassicLaw(0.5).joint_velocity(task, np.eye(6), robot.camera_jacobian(q))
    assert step.status == "optimal"
    assert step.active == []
    np.testing.assert_allclose(step.q_dot, classic, atol=1e-8, rtol=0)


class SixDofRobot:
    """Synthetic 6-dof arm whose camera Jacobian is square and invertible (overdetermined 8x6 task)."""

    nq = 6
    q_min, q_max, v_max = -3 * np.ones(6), 3 * np.ones(6), 3 * np.ones(6)

    def __init__(self):
        rng = np.random.default_rng(7)
        self.Jc = rng.standard_normal((6, 6)) + 2 * np.eye(6)

    def camera_jacobian(self, q):
        return self.Jc


@pytest.mark.parametrize("name", SOLVERS)
def test_equals_classic_law_overdetermined(name):
    arm = SixDofRobot()
    task = square_task(arm, np.zeros(6))
    law = QPLaw(gain=0.7, dt=0.01, solver=name, damping=0.0,
                limits=[JointPositionLimit(arm), JointVelocityLimit(arm), FieldOfViewLimit(CAMERA)])
    step = law.step(task, arm, np.zeros(6))
    classic = ClassicLaw(0.7).velocity(task.interaction_matrix() @ arm.Jc, task.error())
    np.testing.assert_allclose(step.q_dot, classic, atol=1e-8, rtol=0)


def test_adaptive_gain_is_evaluated_on_the_error(robot):
    q = robot.q_home
    task = square_task(robot, q)
    gain = AdaptiveGain(4.0, 0.4, 30.0)
    law = QPLaw(gain=gain, solver="daqp", damping=0.0)
    step = law.step(task, robot, q)
    lam = gain(task.error())
    J = task.interaction_matrix() @ robot.camera_jacobian(q)
    np.testing.assert_allclose(step.q_dot, -lam * np.linalg.pinv(J) @ task.error(), atol=1e-8)


# -- infeasible and failing steps -----------------------------------------------------------------


@pytest.mark.parametrize("name", SOLVERS)
def test_goal_outside_image_keeps_points_in_view(robot, name):
    """Desired points far outside the image: the FoV limit stops them at the border (no exception)."""
    q = robot.q_home.copy()
    task = square_task(robot, q, offset=(0.0, 0.0))
    x, y, Z = task.pairs[0][0].x, task.pairs[0][0].y, task.pairs[0][0].Z
    task.update(0, qs.ImagePoint(x, y, Z), qs.ImagePoint(x + 0.8, y, Z))  # 480 px to the right
    law = QPLaw(gain=1.0, dt=0.01, solver=name, limits=all_limits(robot))
    wP = transform_points(robot.fMc(q), np.column_stack([x * Z, y * Z, Z]))
    for _ in range(60):
        step = law.step(task, robot, q)
        assert step.status in ("optimal", "relaxed")
        assert np.all(np.isfinite(step.q_dot))
        q = q + step.q_dot * law.dt
        current = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
        assert CAMERA.contains(current.pixels(CAMERA)).all()
        task.update(0, current)
    assert any("FieldOfViewLimit" in label for label in step.active)


def test_conflicting_hard_limits_give_relaxed(robot):
    """An acceleration limit around a previous command outside the velocity box cannot hold with it."""
    q = robot.q_home
    task = square_task(robot, q)
    law = QPLaw(solver="daqp", limits=[JointVelocityLimit(robot), JointAccelerationLimit(a_max=1.0)])
    law.q_dot_prev = np.full(robot.nq, 3.0)  # above v_max: |q_dot - 3| <= 0.01 conflicts with 2.175
    step = law.step(task, robot, q)
    assert step.status == "relaxed"
    assert np.all(np.isfinite(step.q_dot))
    assert step.slack.size > 0 and np.abs(step.slack).max() > 0  # signed: the lower side gave way


class ImpossibleLimit(Limit):
    """A non-relaxable limit asking every joint to move faster than its velocity limit: infeasible,
    even relaxed (the velocity box stays hard)."""

    relaxable = False

    def compute_qp_inequalities(self, context, dt):
        return qs.Constraint(np.eye(context.nv), np.full(context.nv, np.inf), np.full(context.nv, 10.0))


@pytest.mark.parametrize("name", SOLVERS)
def test_failed_solve_gives_a_finite_safe_stop(robot, name):
    q = robot.q_home
    task = square_task(robot, q)
    law = QPLaw(solver=name, limits=[JointPositionLimit(robot), JointVelocityLimit(robot)])
    good = law.step(task, robot, q)
    assert good.status == "optimal"
    law.limits = (*law.limits, ImpossibleLimit())
    step = law.step(task, robot, q)
    assert step.status == "safe_stop"
    assert np.all(np.isfinite(step.q_dot))
    np.testing.assert_allclose(step.q_dot, 0.5 * good.q_dot, atol=1e-12)  # decayed last valid command
    assert np.all(np.abs(step.q_dot) <= robot.v_max)


# -- priorities and secondary objectives ----------------------------------------------------------


def test_strict_priorities_keep_the_task_and_use_the_null_space(robot):
    q = robot.q_home
    task = square_task(robot, q)
    q_ref = robot.q_home + 0.5
    plain = QPLaw(solver="daqp", damping=0.0, limits=all_limits(robot)).step(task, robot, q)
    law = QPLaw(solver="daqp", priorities="strict", objectives=[PostureObjective(q_ref, rate=1.0, weight=1.0)],
                limits=all_limits(robot))
    step = law.step(task, robot, q)
    J = step.context.task_jacobian
    np.testing.assert_allclose(J @ step.q_dot, J @ plain.q_dot, atol=1e-8)  # level 1 untouched
    # the posture moved q toward q_ref more than the min-norm solution does
    assert np.dot(step.q_dot - plain.q_dot, q_ref - q) > 1e-6


def test_weighted_posture_trades_task_for_posture(robot):
    q = robot.q_home
    task = square_task(robot, q)
    q_ref = robot.q_home + 0.5
    law = QPLaw(solver="daqp", objectives=[PostureObjective(q_ref, weight=10.0)])
    step = law.step(task, robot, q)
    J = step.context.task_jacobian
    residual = np.linalg.norm(J @ step.q_dot + 0.5 * task.error())
    assert residual > 1e-4  # a heavy secondary term does bend the visual task in weighted mode


# -- limits and builder ---------------------------------------------------------------------------


def test_joint_position_damper_bounds(robot):
    q = robot.q_home
    context = StepContext(robot, q)
    lo, up = JointPositionLimit(robot, gain=0.5).compute_bounds(context, 0.01)
    np.testing.assert_allclose(lo, 0.5 * (robot.q_min - q) / 0.01)
    np.testing.assert_allclose(up, 0.5 * (robot.q_max - q) / 0.01)


def test_acceleration_limit_inactive_without_previous_command():
    context = StepContext(None, np.zeros(3))
    lo, up = JointAccelerationLimit(2.0).compute_bounds(context, 0.01)
    assert np.all(np.isinf(lo)) and np.all(np.isinf(up))
    context.q_dot_prev = np.array([0.1, 0.0, -0.1])
    lo, up = JointAccelerationLimit(2.0).compute_bounds(context, 0.01)
    np.testing.assert_allclose(up - context.q_dot_prev, 0.02)
    np.testing.assert_allclose(context.q_dot_prev - lo, 0.02)


def test_field_of_view_rows_predict_the_pixel_motion(robot):
    """G q_dot is the predicted pixel displacement over dt: check it against moving the robot (FD)."""
    q = robot.q_home + np.array([0.1, -0.1, 0.2, 0.1, -0.2, 0.1, 0.3])
    Z = 0.6
    cP = np.array([[-0.1, -0.05, Z], [0.12, -0.1, Z + 0.1], [0.05, 0.1, Z - 0.1]])
    wP = transform_points(robot.fMc(q), cP)
    points = qs.ImagePoint.from_points(cP)
    task = VisualTask()
    task.add(points, qs.ImagePoint(points.x * 0, points.y * 0 + 0.01, points.Z))
    law = QPLaw(solver="daqp", limits=[FieldOfViewLimit(CAMERA, margin=10.0, gain=1.0)])
    context = law.context(task, robot, q)
    dt = 1e-3
    G, h, lower = law.limits[0].compute_qp_inequalities(context, dt)
    q_dot = np.random.default_rng(3).standard_normal(robot.nq) * 0.5
    moved = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q + q_dot * dt)), wP)).pixels(CAMERA)
    delta = (moved - points.pixels(CAMERA)).ravel()
    np.testing.assert_allclose(G[: delta.size] @ q_dot, delta, atol=2e-3)
    np.testing.assert_allclose(h, (CAMERA.bounds(10.0)[1] - points.pixels(CAMERA)).ravel())
    np.testing.assert_allclose(lower, (CAMERA.bounds(10.0)[0] - points.pixels(CAMERA)).ravel())


def test_soft_limit_gets_slacks_in_the_problem(robot):
    q = robot.q_home
    task = square_task(robot, q)
    law = QPLaw(solver="daqp", limits=[JointPositionLimit(robot), FieldOfViewLimit(CAMERA, soft=True)])
    context = law.context(task, robot, q)
    P = law.build(context)
    assert P.nv == robot.nq and P.n_slack == 8  # 4 points x (u, v), two-sided rows
    np.testing.assert_allclose(P.G[:, robot.nq:], -np.eye(8))
    assert np.all(P.lb[robot.nq:] == -np.inf)  # free (signed) slacks
    hard = QPAssembly([law.visual], [JointPositionLimit(robot)]).build(context)
    assert hard.G.shape[0] == 0 and np.all(np.isfinite(hard.ub))


def test_keep_visible_names_other_points(robot):
    q = robot.q_home
    task = square_task(robot, q)
    others = qs.ImagePoint([0.3, -0.3], [0.2, 0.1], [0.5, 0.7])
    law = QPLaw(solver="daqp", limits=[FieldOfViewLimit(CAMERA)])
    points = law.context(task, robot, q, keep_visible=others).tracked_points
    np.testing.assert_allclose(points.xy, [[0.3, 0.2], [-0.3, 0.1]])
    np.testing.assert_allclose(points.jacobian, others.interaction_matrix() @ robot.camera_jacobian(q))
    assert law.step(task, robot, q, keep_visible=others).problem.G.shape[0] == 4  # 2 points x (u, v)


def test_eye_to_hand_camera_jacobian(robot):
    """Eye-to-hand J_c = -cVf fVe eJe: markers on the hand, fixed camera; check by finite differences."""
    q = robot.q_home
    fMe = robot.fMe(q)
    fMc = fMe.copy()
    fMc[:3, 3] += fMe[:3, :3] @ np.array([0.0, 0.0, 0.6])  # camera 0.6 m in front of the flange
    fMc[:3, :3] = fMe[:3, :3] @ np.diag([1.0, -1.0, -1.0])  # looking back at it
    eP = np.array([[0.03, 0.03, 0.0], [-0.03, 0.03, 0.0], [-0.03, -0.03, 0.0], [0.03, -0.03, 0.0]])
    law = QPLaw(solver="daqp", eye_to_hand_fMc=fMc)
    J_c = law.camera_jacobian(robot, q)

    def points(qq):
        return qs.ImagePoint.from_points(transform_points(inverse(fMc) @ robot.fMe(qq), eP))

    p0 = points(q)
    q_dot = np.random.default_rng(5).standard_normal(robot.nq)
    h = 1e-6
    fd = (points(q + h * q_dot).value - p0.value) / h
    np.testing.assert_allclose(p0.interaction_matrix() @ J_c @ q_dot, fd, atol=1e-4)


# -- feedforward, user objectives, slacks, reset (review: no test reached them) --------------------


@pytest.mark.parametrize("name", ["daqp", "proxqp"])
def test_feedforward_equals_classic_law(robot, name):
    """ff = s*_dot - ds/dt_hat enters the visual term: with nothing active the QP gives seed eq. 8."""
    q = robot.q_home
    task = square_task(robot, q)
    rng = np.random.default_rng(3)
    desired_rate, target_motion = 1e-3 * rng.standard_normal(8), 1e-3 * rng.standard_normal(8)
    law = QPLaw(gain=0.5, dt=0.01, solver=name, damping=0.0, limits=all_limits(robot))
    step = law.step(task, robot, q, desired_rate=desired_rate, target_motion=target_motion)
    classic = ClassicLaw(0.5).joint_velocity(task, np.eye(6), robot.camera_jacobian(q),
                                             desired_rate=desired_rate, target_motion=target_motion)
    assert step.status == "optimal"
    np.testing.assert_allclose(step.q_dot, classic, atol=1e-8, rtol=0)
    without = law.step(task, robot, q).q_dot
    assert np.max(np.abs(without - classic)) > 1e-4  # the feedforward did change the command
    with pytest.raises(qs.InvalidShapeError, match="desired_rate"):
        law.step(task, robot, q, desired_rate=np.zeros(3))


def test_linear_objective_fixed_and_callable(robot):
    """A user task ``J q_dot = b`` (here: joint 0 at 0.1 rad/s) in the strict mode's second level."""
    q = robot.q_home
    task = square_task(robot, q)
    J = np.zeros((1, robot.nq))
    J[0, 0] = 1.0
    for objective in (qs.qp.LinearObjective(J, [0.1]),
                      qs.qp.LinearObjective(lambda state: J, lambda state: np.array([0.1]))):
        law = QPLaw(solver="daqp", priorities="strict", objectives=[objective])
        step = law.step(task, robot, q)
        assert step.status == "optimal"
        J_task = task.interaction_matrix() @ robot.camera_jacobian(q)
        np.testing.assert_allclose(J_task @ step.q_dot, -0.5 * task.error(), atol=1e-8)
        # the 1-dim null space reaches joint 0: 0.1 rad/s up to the level-2 damping mu = 1e-6
        assert abs(step.q_dot[0] - 0.1) < 1e-5
    plain = QPLaw(solver="daqp", priorities="strict").step(task, robot, q)
    assert abs(plain.q_dot[0] - 0.1) > 1e-2


def test_slack_by_limit_and_reset(robot):
    q = robot.q_home
    current = square_task(robot, q).pairs[0][1]  # centred square
    task = VisualTask()  # goal out of the image: the soft field of view gives way
    task.add(current, qs.ImagePoint(current.x + 0.6, current.y, current.Z))
    law = QPLaw(gain=50.0, solver="daqp", limits=[FieldOfViewLimit(CAMERA, soft=True, margin=100.0)])
    step = law.step(task, robot, q)
    slacks = step.slack_by_limit
    assert list(slacks) == ["FieldOfViewLimit"] and slacks["FieldOfViewLimit"].shape == (8,)
    assert step.status == "relaxed" and slacks["FieldOfViewLimit"].max() > 1e-6
    np.testing.assert_allclose(slacks["FieldOfViewLimit"], step.slack, atol=1e-8)  # the command's = the solver's
    assert law.q_dot_prev is not None
    law.reset()
    assert law.q_dot_prev is None


def test_soft_rows_keep_a_problem_feasible_for_daqp_too(robot):
    """A soft field of view far from holding (a 200 px margin): the slacks' penalty (1e4) dwarfs the
    joints' damping (1e-6), which DAQP's dual alone called infeasible; the step is solved (relaxed),
    with the command of quadprog."""
    from qpservo.bench.step import scene

    _, camera, q, cP, desired = scene(4)
    task = VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    steps = {}
    for solver in ("daqp", "quadprog"):
        limits = [JointPositionLimit(robot), JointVelocityLimit(v_max=np.full(7, 0.05)),
                  FieldOfViewLimit(camera, margin=200.0, soft=True)]
        steps[solver] = QPLaw(solver=solver, limits=limits).step(task, robot, q)
    assert steps["daqp"].status == "relaxed" and steps["daqp"].results[0][1].found
    np.testing.assert_allclose(steps["daqp"].q_dot, steps["quadprog"].q_dot, atol=1e-6)


def test_a_relaxed_command_clipped_back_to_the_joint_limits_says_so(robot):
    """Joints boxed to +-1 mrad around q and a field of view far from holding: the relaxed solution
    moves the joints, the command keeps every joint within its damper's bounds, and the message says
    it was clipped back (the slack the solution used is not what the command does)."""
    from qpservo.bench.step import scene

    _, camera, q, cP, desired = scene(4)
    task = VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    q_min, q_max = np.maximum(q - 1e-3, robot.q_min), np.minimum(q + 1e-3, robot.q_max)
    position = JointPositionLimit(robot, q_min=q_min, q_max=q_max)
    law = QPLaw(limits=[position, JointVelocityLimit(robot), FieldOfViewLimit(camera, margin=200.0)])
    step = law.step(task, robot, q)
    assert step.status == "relaxed" and "clipped back to the hard box" in step.message
    lo, up = position.compute_bounds(step.context, law.dt)
    assert np.all(step.q_dot >= lo - 1e-12) and np.all(step.q_dot <= up + 1e-12)
    assert np.abs(step.x[: robot.nq] - step.q_dot).max() > 1e-3
    problem, n = step.problem, robot.nq  # the reported slacks and active rows are the command's
    (block,) = [b for b in problem.rows if b.limit.name == "FieldOfViewLimit"]
    g = problem.G[block.start : block.stop, :n] @ step.q_dot
    outside = np.maximum(g - problem.h[block.start : block.stop], 0.0) + np.minimum(
        g - problem.h_lower[block.start : block.stop], 0.0)
    np.testing.assert_allclose(step.slack_by_limit["FieldOfViewLimit"], outside, atol=1e-12)
    assert np.abs(outside).max() > 1.0
    assert np.abs(step.slack_by_limit["JointPositionLimit"]).max() <= 1e-9  # clipped into its rows
    assert not any(part.startswith("JointPositionLimit[") and "gave way" in part for part in step.message.split("; "))


def test_strict_priorities_without_damping_follow_the_secondary_objective(robot):
    """damping = 0: level 2 is the posture objective with a tie-breaking weight 1e-6 of its curvature
    (a weight of 1 made its null-space motion 1000x too small); without objectives, the minimum norm."""
    q = robot.q_home.copy()
    q[6] += 0.3
    task = square_task(robot, q)
    q_ref = robot.q_home + 0.3
    step = QPLaw(gain=1.5, dt=0.01, damping=0.0, objectives=[PostureObjective(q_ref, rate=1.0)]).step(task, robot, q)
    J = step.context.task_jacobian
    N = np.eye(robot.nq) - np.linalg.pinv(J) @ J
    target = N @ (1.0 * (q_ref - q))  # the posture rate (rate 1/s) projected on the null space
    np.testing.assert_allclose(N @ step.q_dot, target, rtol=1e-3, atol=1e-6)
    plain = QPLaw(gain=1.5, dt=0.01, damping=0.0).step(task, robot, q)
    np.testing.assert_allclose(plain.q_dot, -1.5 * np.linalg.pinv(J) @ task.error(), atol=1e-9)
