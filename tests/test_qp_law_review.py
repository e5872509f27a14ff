"""The QP law's parameters and fallback, as reviewed: checked when reassigned, a relaxed command
that keeps the limits never relaxed, the measurement age checked."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.qp.limits.base import Constraint

_CP = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])


class _Base6:
    """(v, omega, 4 more) drive the camera directly (J_c = I)."""

    nq = 6
    v_max = np.full(6, 5.0)
    q_min, q_max = np.full(6, -50.0), np.full(6, 50.0)

    def camera_jacobian(self, q):
        return np.eye(6)


class _ForwardAtLeast(qs.Limit):
    """A relaxable user row: v >= 0.45 m/s."""

    def compute_qp_inequalities(self, context, dt):
        G = np.zeros((1, context.nv))
        G[0, 0] = 1.0
        return Constraint(G, np.array([np.inf]), np.array([0.45]))


def test_a_relaxed_command_stays_within_the_wheel_speeds():
    # the relaxed solution was clipped into the acceleration box, one joint at a time, and the clip
    # left the wheel-speed diamond: a wheel at 5.088 rad/s for a limit of 5, status "relaxed"
    r, b, w_max = 0.1, 0.5, 5.0
    robot = _Base6()
    law = qs.QPLaw(gain=0.5, dt=0.02, limits=[
        qs.JointVelocityLimit(robot), qs.WheelSpeedLimit(wheel_radius=r, track=b, wheel_speed_max=w_max),
        qs.JointAccelerationLimit(1.0), _ForwardAtLeast()])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(_CP), qs.ImagePoint.from_points(_CP))
    to_wheels = np.array([[1.0, -b / 2], [1.0, b / 2]]) / r
    rng = np.random.default_rng(0)
    relaxed = 0
    for trial in range(20):
        omega = rng.uniform(0.2, 1.6)
        law.q_dot_prev = np.r_[0.5 - 0.25 * omega, omega, np.zeros(4)]  # on the diamond's edge
        step = law.step(task, robot, np.zeros(6))
        relaxed += step.status == "relaxed"
        assert np.all(np.abs(to_wheels @ step.q_dot[:2]) <= w_max * (1 + 1e-6)), (trial, to_wheels @ step.q_dot[:2])
        assert np.all(np.abs(step.q_dot) <= robot.v_max)
    assert relaxed >= 15


@pytest.mark.parametrize("age", [np.nan, -0.5, -1e9, np.inf, "old"])
def test_the_measurement_age_is_a_finite_number_at_least_zero(age):
    # a NaN age passed measurement_timeout (a step with status "optimal"); negative ones were accepted
    robot = _Base6()
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot)], measurement_timeout=0.1)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(_CP), qs.ImagePoint.from_points(_CP * [1.1, 1.1, 1.0]))
    with pytest.raises(qs.InvalidValueError, match="measurement_age"):
        law.step(task, robot, np.zeros(6), measurement_age=age)
    assert law.step(task, robot, np.zeros(6), measurement_age=0.2).status == "safe_stop"
    assert law.step(task, robot, np.zeros(6), measurement_age=0.05).status == "optimal"


@pytest.mark.parametrize("name, bad", [
    ("measurement_timeout", -1.0), ("measurement_timeout", np.nan), ("pinv_threshold", 5.0),
    ("pinv_threshold", 0.0), ("latency_horizon", 0.0), ("latency_horizon", np.nan),
    ("innovation_noise_px", -5.0),
])
def test_reassigned_parameters_are_checked(name, bad):
    # the constructor checked them; an assignment later was accepted (a timeout of -1 stopped every
    # step, a NaN one let an hour-old measurement servo)
    with pytest.raises(qs.InvalidValueError, match=name):
        qs.QPLaw(**{name: bad})
    law = qs.QPLaw()
    with pytest.raises(qs.InvalidValueError, match=name):
        setattr(law, name, bad)


def test_reassigned_horizon_and_noise_reach_the_predictor_and_the_monitor():
    # latency_horizon and innovation_noise_px were constructor arguments only: assigning them later
    # changed nothing (the predictor kept 1 s, the monitor 1 px)
    law = qs.QPLaw(compensate_latency=True)
    law.latency_horizon, law.innovation_noise_px = 0.05, 3.0
    assert law.latency_horizon == 0.05 and law.innovation_noise_px == 3.0
    assert law.predictor.horizon == 0.05
    assert law.monitor.noise_px == 3.0
    law.measurement_timeout = None
    assert law.measurement_timeout is None


class _Believed:
    """The law's robot: the true one seen through a hand-eye error cMb."""

    def __init__(self, robot, cMb):
        from qpservo.spatial import inverse, twist_transform

        self._robot, self._V = robot, twist_transform(inverse(cMb))

    def camera_jacobian(self, q):
        return self._V @ self._robot.camera_jacobian(q)

    def __getattr__(self, name):
        return getattr(self._robot, name)


def test_optimal_steps_of_uncertain_rows_are_certified():
    # certified compared the twist with its bound to 1e-6 relative, while the rows (dt J_c q_dot within
    # +-dt vbar) hold to the solver's tolerance in their own units: optimal steps exceeding the bound
    # by 7.4e-6 m/s (rows within 3e-7) were reported uncertified, against "only a relaxed step can"
    from qpservo.features.projection import transform_points
    from qpservo.spatial import inverse, pose_from_theta_u

    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    U = qs.Uncertainty(focal=0.2, principal_point=10.0, depth=0.4, rotation=0.05, translation=0.02)
    cam_b = qs.PinholeCamera()
    cam_t = qs.PinholeCamera(px=500.0, py=500.0, u0=330.0, v0=250.0)  # the truth at U's bounds
    believed = _Believed(robot, pose_from_theta_u(
        [-0.010557861064117439, 0.012694968186959666, 0.011285803138584108],
        [-0.0038309329868757044, 0.023171617086813274, 0.044140685473066356]))
    q, dt, eps_d = robot.q_home.copy(), 0.04, -0.4
    fMc0 = robot.fMc(q)
    wP = transform_points(fMc0, np.array([[-0.08, -0.08, 0.6], [0.08, -0.08, 0.6], [0.08, 0.08, 0.6],
                                          [-0.08, 0.08, 0.6]]))

    def believed_point(cP):
        u, v = cam_t.u0 + cam_t.px * cP[:, 0] / cP[:, 2], cam_t.v0 + cam_t.py * cP[:, 1] / cP[:, 2]
        return qs.ImagePoint((u - cam_b.u0) / cam_b.px, (v - cam_b.v0) / cam_b.py, cP[:, 2] * (1 + eps_d))

    desired = believed_point(transform_points(inverse(fMc0 @ pose_from_theta_u([0.15, 0.12, 0.1], [-0.3, 0.3, 0.0])), wP))
    law = qs.QPLaw(gain=1.0, dt=dt, damping=1e-4, limits=[
        qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
        qs.FieldOfViewLimit(cam_b, margin=20.0, gain=0.5, uncertainty=U)])
    statuses, certified = set(), []
    for _ in range(150):
        task = qs.VisualTask()
        task.add(believed_point(transform_points(inverse(robot.fMc(q)), wP)), desired)
        step = law.step(task, believed, q)
        statuses.add(step.status)
        certified.append(step.prediction.certified)
        q = q + dt * step.q_dot
    assert statuses == {"optimal"}
    assert all(certified)


def _strict_state():
    """Panda, 4 points pushed toward the image's right edge: the field of view binds level 1."""
    from qpservo.features.projection import transform_points
    from qpservo.spatial import inverse

    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    wP = transform_points(robot.fMc(robot.q_home), cP)
    seen = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(robot.q_home)), wP))
    goal = qs.ImagePoint.from_points(cP)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(seen.x + 0.27, seen.y, seen.Z), qs.ImagePoint(goal.x + 0.8, goal.y, goal.Z))
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(camera, margin=20.0)]
    return robot, task, limits


def test_strict_level_two_is_not_degenerate_where_the_field_of_view_binds():
    # the field-of-view rows of the task's own points lie in J's row space, which level 2 fixes by
    # equalities: kept, they made level 2 degenerate and quadprog dropped it, silently (0.69 rad/s
    # from DAQP's command, status and message "optimal")
    robot, task, limits = _strict_state()
    commands = {}
    for solver in ("daqp", "quadprog", "clarabel"):
        law = qs.QPLaw(gain=2.0, dt=0.02, solver=solver, limits=limits,
                       objectives=[qs.PostureObjective(rate=5.0, weight=1.0)], priorities="strict")
        step = law.step(task, robot, robot.q_home)
        assert step.status == "optimal" and step.level2_failure is None, (solver, step.message)
        assert step.problem.A.shape[0] > 0  # the command is level 2's
        commands[solver] = step.q_dot
    for solver in ("quadprog", "clarabel"):
        np.testing.assert_allclose(commands[solver], commands["daqp"], atol=1e-8)


def test_a_second_level_the_solver_does_not_solve_is_reported():
    # it was dropped without trace: results held level 1's only and the message said "optimal"
    robot, task, limits = _strict_state()

    law = qs.QPLaw(gain=2.0, dt=0.02, solver=_Level2Fails(), limits=limits,
                   objectives=[qs.PostureObjective(rate=5.0, weight=1.0)], priorities="strict")
    step = law.step(task, robot, robot.q_home)
    assert step.level2_failure is not None and step.level2_failure.status == "iteration_limit"
    assert "second level (strict priorities) was not solved (iteration_limit" in step.message
    assert step.problem.A.shape[0] == 0  # level 1's problem made the command
    assert law.step(task, robot, robot.q_home).level2_failure is not None
    law.priorities = "weighted"
    assert law.step(task, robot, robot.q_home).level2_failure is None


def test_a_step_that_does_not_solve_does_not_report_the_last_steps_second_level():
    # a non-finite problem returned before the solve, and kept the previous step's level-2 failure
    robot, task, limits = _strict_state()
    law = qs.QPLaw(gain=2.0, dt=0.02, solver=_Level2Fails(), limits=limits,
                   objectives=[qs.PostureObjective(rate=5.0, weight=1.0)], priorities="strict")
    assert law.step(task, robot, robot.q_home).level2_failure is not None
    broken = qs.VisualTask()
    broken.add(_NaNFeature(), _NaNFeature())
    step = law.step(broken, robot, robot.q_home)
    assert step.status == "safe_stop" and step.hard_status == "non_finite"
    assert step.level2_failure is None and "second level" not in step.message
    assert law.step(task, robot, robot.q_home).level2_failure is not None  # and it comes back with the state


class _Level2Fails(qs.qp.solvers.Solver):
    """DAQP, except that every problem with equalities (the strict mode's second level) fails."""

    name = "daqp, failing every problem with equalities"

    def __init__(self):
        self._inner = qs.qp.solvers.make_solver("daqp")

    def solve(self, problem):
        if problem.A.shape[0]:
            return qs.qp.solvers.SolverResult(None, False, "iteration_limit", raw_status="stopped at 1000")
        return self._inner.solve(problem)


class _NaNFeature(qs.features.base.Feature):
    """A user feature whose interaction matrix holds NaN (it reaches the QP's H)."""

    @property
    def value(self):
        return np.array([0.1, 0.2])

    def interaction_matrix(self):
        return np.full((2, 6), np.nan)


@pytest.mark.parametrize("focal, certified", [(0.4, False), (0.05, True)])
def test_a_capped_tightening_is_not_certified(focal, certified):
    # the field of view caps a tightening at half the image interval (the rows then collapse to the
    # image centre and no longer enforce the stated uncertainty) while the step read certified
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    cam = qs.PinholeCamera()
    U = qs.Uncertainty(focal=focal, principal_point=10.0, depth=0.5, rotation=0.1, translation=0.02)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(0.0, 0.0, 0.3), qs.ImagePoint(0.01, 0.0, 0.3))
    law = qs.QPLaw(gain=1.0, dt=0.1, limits=[qs.JointVelocityLimit(robot),
                                            qs.FieldOfViewLimit(cam, margin=20.0, gain=0.2, uncertainty=U)])
    step = law.step(task, robot, robot.q_home)
    assert step.status == "optimal"
    assert step.prediction.certified is certified
    assert ("not certified: a tightening exceeded its row's room" in step.prediction.status) is not certified


def test_a_relaxed_command_is_clipped_whole_on_the_joints_no_hard_row_reads():
    # the hard rows held the whole command on one segment: with a wheel row active at the relaxed
    # solution the clip was dropped on joints 2..5 too (0.38 and 0.86 rad/s past the acceleration box)
    r, b, w_max = 0.1, 0.5, 5.0
    robot = _Base6()
    acceleration = qs.JointAccelerationLimit(1.0, slack_weight=1.0)  # cheap: the relaxed x leaves it
    law = qs.QPLaw(gain=2.0, dt=0.02, limits=[
        qs.JointVelocityLimit(robot), qs.WheelSpeedLimit(wheel_radius=r, track=b, wheel_speed_max=w_max),
        acceleration, _ForwardAtLeast()])
    seen = qs.ImagePoint.from_points(_CP)
    task = qs.VisualTask()
    task.add(seen, qs.ImagePoint(seen.x + 0.1, seen.y + 0.05, seen.Z))
    to_wheels = np.array([[1.0, -b / 2], [1.0, b / 2]]) / r
    rng = np.random.default_rng(0)
    outside = 0
    for _ in range(20):
        omega = rng.uniform(0.2, 1.6)
        law.q_dot_prev = previous = np.r_[0.5 - 0.25 * omega, omega, np.zeros(4)]
        step = law.step(task, robot, np.zeros(6))
        assert np.all(np.abs(step.q_dot[2:] - previous[2:]) <= 0.02 + 1e-12)  # the box, joints 2..5
        assert np.all(np.abs(to_wheels @ step.q_dot[:2]) <= w_max * (1 + 1e-6))
        outside += step.status == "relaxed" and np.any(np.abs(step.x[2:6] - previous[2:]) > 0.02 + 1e-6)
    assert outside > 0  # relaxed solutions did leave the box there


@pytest.mark.parametrize("fov_uncertain", [True, False, None])
def test_an_uncertainty_stated_on_the_occlusion_limit_is_monitored(fov_uncertain):
    # the monitor read only the first limit with a prediction (the field of view): with the uncertainty
    # on the occlusion limit alone it never widened (1.00) with depths believed at half the true ones
    from qpservo.features.projection import transform_points
    from qpservo.spatial import inverse

    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    cam = qs.PinholeCamera()
    U = qs.Uncertainty(depth=0.05)
    square = np.array([[-0.08, -0.08, 0.6], [0.08, -0.08, 0.6], [0.08, 0.08, 0.6], [-0.08, 0.08, 0.6]])
    q = robot.q_home.copy()
    fMc0 = robot.fMc(q)
    wP = transform_points(fMc0, square)
    ball = qs.SphereOccluder(transform_points(fMc0, np.array([[-0.3, -0.3, 0.3]]))[0], 0.01)
    limits = [qs.JointVelocityLimit(robot), qs.OcclusionLimit(cam, [ball], uncertainty=U)]
    if fov_uncertain is not None:
        limits.insert(1, qs.FieldOfViewLimit(cam, uncertainty=U if fov_uncertain else None))
    law = qs.QPLaw(gain=2.0, dt=0.02, limits=limits)
    goal = qs.ImagePoint.from_points(square + [0.1, 0.05, -0.1])
    widening = []
    for _ in range(30):
        cP = transform_points(inverse(robot.fMc(q)), wP)
        p = qs.ImagePoint.from_points(cP)
        task = qs.VisualTask()
        task.add(qs.ImagePoint(p.x, p.y, 0.5 * cP[:, 2]), goal)  # depths believed at half the truth
        step = law.step(task, robot, q)
        widening.append(step.prediction.widening)
        q = q + 0.02 * step.q_dot
    assert max(widening) > 2.0


class _CameraHeight(qs.Barrier):
    """The camera frame's height above the base z >= z_min [m] (a user's barrier)."""

    unit = "m"

    def __init__(self, z_min, frame="camera", **kwargs):
        super().__init__(**kwargs)
        self.z_min, self.frame = z_min, frame

    def barrier(self, context):
        return (np.array([context.frame_pose(self.frame)[2, 3]]),
                context.frame_jacobian(self.frame, "local_world_aligned")[2:3])

    def interval(self, context):
        return np.array([self.z_min]), np.array([np.inf])


def test_strict_priorities_report_the_limits_that_hold_level_one():
    """With strict priorities the command is level 2's, whose problem fixes the task rows: a row that
    they imply has infinite sides there. ``active``, ``blocked`` and the message read level 2's problem
    and never named the field-of-view rows that held the task (weighted: every step). They read the
    limits' rows of level 1 now, as ``violated_at_start`` did."""
    robot, task, limits = _strict_state()
    reports = {}
    for priorities in ("weighted", "strict"):
        law = qs.QPLaw(gain=2.0, dt=0.02, limits=limits, priorities=priorities)
        step = law.step(task, robot, robot.q_home)
        reports[priorities] = (step.active, bool(step.blocked), step.message)
    assert any(label.startswith("FieldOfViewLimit[") for label in reports["weighted"][0])
    assert reports["strict"][0] == reports["weighted"][0] and reports["strict"][1] == reports["weighted"][1]
    assert "FieldOfViewLimit[" in reports["strict"][2]


def test_two_limits_of_one_class_are_told_apart():
    """Two soft height limits (the camera's, the flange's) and two violated barriers: ``slack_by_limit``
    kept one entry per class name (the second limit's slack lost), ``violated_at_start`` and the labels
    one name for both. The second of a name is numbered now."""
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    q = robot.q_home
    P = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P * [1, 1, 0.7]))  # wants to go down
    z_cam, z_flange = robot.frame_pose(q, "camera")[2, 3], robot.frame_pose(q, "flange")[2, 3]
    camera = _CameraHeight(z_cam + 0.01, soft=True, slack_weight=1e2)
    flange = _CameraHeight(z_flange + 0.02, frame="flange", soft=True, slack_weight=1e2)
    step = qs.QPLaw(gain=1.0, dt=0.02, limits=[qs.JointVelocityLimit(robot), camera, flange]).step(task, robot, q)
    slacks = step.slack_by_limit
    assert set(slacks) == {"_CameraHeight", "_CameraHeight#2"}
    np.testing.assert_allclose(np.concatenate([slacks["_CameraHeight"], slacks["_CameraHeight#2"]]), step.slack, atol=1e-12)
    assert np.all(step.slack < 0)  # both gave way (soft): each is its own entry
    assert step.violated_at_start == pytest.approx({"_CameraHeight[0 lower]": 0.01, "_CameraHeight#2[0 lower]": 0.02})
    assert "_CameraHeight#2[0 lower] by 0.02 m" in step.message and "_CameraHeight[0 lower] by 0.01 m" in step.message


def test_the_number_of_a_second_limit_of_one_class_follows_the_law_not_the_step():
    """Box limits were numbered before rows: of a soft position limit (rows) given before a hard one (a
    box), the soft one was 'Name#2', and 'Name' at a step where it was a box too. Numbered in the law's
    order now, a limit keeps its name. A user row_label that does not start with the name gets the
    number before it."""

    class Labelled(_CameraHeight):
        def row_label(self, row, context=None, side="upper"):
            return f"camera height {side}"

    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    q = robot.q_home
    P = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P * [1, 1, 0.7]))
    soft = qs.JointPositionLimit(robot, soft=True, slack_weight=1e2)
    soft.q_max = np.where(np.arange(robot.nq) == 3, q + 1e-3, robot.q_max)  # joint 3 at its upper side
    z = robot.frame_pose(q, "camera")[2, 3]
    limits = [soft, qs.JointPositionLimit(robot), Labelled(z + 0.01), Labelled(z + 0.02)]
    step = qs.QPLaw(gain=1.0, dt=0.02, limits=[*limits, qs.JointVelocityLimit(robot)]).step(task, robot, q)
    assert set(step.slack_by_limit) == {"JointPositionLimit"}  # the soft one, first in the law
    assert set(step.violated_at_start) == {"camera height lower", "Labelled#2: camera height lower"}
