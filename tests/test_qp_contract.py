"""Contract of every limit and objective class (as pink's tests/test_limits.py): shapes, finiteness,
in-place fills equal to the computed terms, and a change made after the first step changes the next
command or is refused with a QpServoError, never silently ignored."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo import qp
from qpservo.errors import InvalidValueError, QpServoError
from qpservo.qp import StepContext

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def task_at(offset=0.05, a=0.1, Z=0.5):
    cP = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    desired = qs.ImagePoint.from_points(cP)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(desired.x + offset, desired.y - offset / 2, desired.Z), desired)
    return task


def line_task(offset=0.05):
    """Two image lines (a task of the line field of view) on the plane Z = 0.5 m; the first crosses the
    rows near the right border (u ~ 560 px)."""
    plane = np.array([0.0, 0.0, 1.0, -0.5])
    task = qs.VisualTask()
    task.add(qs.Line([0.4, -0.1], [0.05, 1.5], plane), qs.Line([0.4 - offset, -0.1 + offset], [0.1, 1.45], plane))
    return task


#: The task of a limit that needs one of its own (else the 4-point task_at)
TASKS = {"LineFieldOfViewLimit": line_task}


def task_for(name, offset=0.05):
    return TASKS.get(name, task_at)(offset=offset)


def limit_classes():
    return sorted({cls for name in qp.limits.__all__ if isinstance(cls := getattr(qp.limits, name), type)
                   and issubclass(cls, qp.Limit) and cls not in (qp.Limit, qp.BoxLimit, qp.Barrier)},
                  key=lambda c: c.__name__)


def objective_classes():
    return sorted({cls for name in qp.objectives.__all__ if isinstance(cls := getattr(qp.objectives, name), type)
                   and issubclass(cls, qp.Objective) and cls is not qp.Objective}, key=lambda c: c.__name__)


# Per class: a factory, and a change that must reach the next command (the terms bind at the start).
LIMITS = {
    "JointPositionLimit": (lambda r: qs.JointPositionLimit(r),
                           lambda lim, q: setattr(lim, "q_max", np.minimum(lim.q_max, q + 1e-4))),
    "JointVelocityLimit": (lambda r: qs.JointVelocityLimit(r),
                           lambda lim, q: setattr(lim, "v_max", np.full(q.shape, 1e-3))),
    "JointAccelerationLimit": (lambda r: qs.JointAccelerationLimit(a_max=50.0),
                               lambda lim, q: setattr(lim, "a_max", 0.1)),
    "FieldOfViewLimit": (lambda r: qs.FieldOfViewLimit(CAMERA, margin=20.0),
                         lambda lim, q: setattr(lim, "margin", 150.0)),
    "LineFieldOfViewLimit": (lambda r: qs.LineFieldOfViewLimit(CAMERA, margin=20.0),
                             lambda lim, q: setattr(lim, "margin", 150.0)),
    # a ball 0.25 m in front of the home camera, near the points' images
    "OcclusionLimit": (lambda r: qs.OcclusionLimit(CAMERA, [qs.SphereOccluder(
        r.fMc(r.q_home)[:3, :3] @ [0.09, 0.0, 0.25] + r.fMc(r.q_home)[:3, 3], 0.01)], margin=5.0),
        lambda lim, q: setattr(lim, "margin", 150.0)),
    # the first two joints read as a differential drive's (v, omega): the rows bind on any robot
    "WheelSpeedLimit": (lambda r: qs.WheelSpeedLimit(wheel_radius=0.05, track=0.26, wheel_speed_max=10.0),
                        lambda lim, q: setattr(lim, "wheel_speed_max", 1e-3)),
}
OBJECTIVES = {
    "VisualObjective": (lambda r: qp.VisualObjective(), lambda obj: setattr(obj, "weight", 20.0)),
    "DampingObjective": (lambda r: qs.DampingObjective(1e-4), lambda obj: setattr(obj, "weight", 0.5)),
    "PostureObjective": (lambda r: qs.PostureObjective(r.q_home + 0.3, weight=0.1),
                         lambda obj: setattr(obj, "q_ref", obj.q_ref - 0.6)),
    "LinearObjective": (lambda r: qs.LinearObjective(np.eye(r.nq)[:1], [0.2], weight=0.5),
                        lambda obj: setattr(obj, "b", [-0.2])),
    "ForwardSpeedObjective": (lambda r: qs.ForwardSpeedObjective(0.2, weight=0.5),
                              lambda obj: setattr(obj, "speed", -0.2)),
}


def test_every_shipped_term_is_covered():
    assert {c.__name__ for c in limit_classes()} == set(LIMITS)
    assert {c.__name__ for c in objective_classes()} == set(OBJECTIVES)


def context(robot, q=None, prev=True, name=None):
    q = robot.q_home if q is None else q
    return StepContext(robot, q, task_for(name), dt=DT, gain=0.5,
                       q_dot_prev=np.full(robot.nq, 0.1) if prev else None)


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_limit_rows_shapes_finite_and_fill_equals_compute(robot, name):
    limit = LIMITS[name][0](robot)
    ctx = context(robot, name=name)
    G, h, lower = limit.compute_qp_inequalities(ctx, DT)
    m = limit.num_rows(ctx)
    assert G.shape == (m, robot.nq) and h.shape == (m,) and lower.shape == (m,) and m > 0
    assert np.isfinite(G).all() and not np.isnan(h).any() and not np.isnan(lower).any()
    assert np.all(lower <= h)
    G2, lo2, up2 = np.full((m, robot.nq), np.nan), np.full(m, np.nan), np.full(m, np.nan)
    limit.fill_rows(ctx, DT, G2, lo2, up2)
    np.testing.assert_array_equal(G2, G)
    np.testing.assert_array_equal(lo2, lower)
    np.testing.assert_array_equal(up2, h)
    if isinstance(limit, qs.BoxLimit):
        lo, up = limit.compute_bounds(ctx, DT)
        assert lo.shape == up.shape == (robot.nq,) and np.all(lo <= up)
        lo3, up3 = np.full(robot.nq, np.nan), np.full(robot.nq, np.nan)
        limit.fill_bounds(ctx, DT, lo3, up3)
        np.testing.assert_array_equal(lo3, lo)
        np.testing.assert_array_equal(up3, up)


@pytest.mark.parametrize("name", sorted(OBJECTIVES))
def test_objective_terms_shapes_finite_and_fill_adds(robot, name):
    objective = OBJECTIVES[name][0](robot)
    ctx = context(robot)
    H, c = objective.compute_qp_objective(ctx, DT)
    n = robot.nq
    assert H.shape == (n, n) and c.shape == (n,)
    assert np.isfinite(H).all() and np.isfinite(c).all()
    np.testing.assert_allclose(H, H.T, atol=1e-12)
    assert np.linalg.eigvalsh(H).min() > -1e-10  # positive semidefinite
    H0, c0 = np.eye(n), np.ones(n)
    objective.fill(ctx, DT, H0, c0)
    np.testing.assert_allclose(H0, np.eye(n) + H, atol=1e-12)
    np.testing.assert_allclose(c0, 1.0 + c, atol=1e-12)


def law_with(robot, limits=(), objectives=(), **kw):
    return qs.QPLaw(gain=4.0, dt=DT, solver="daqp", limits=limits, objectives=objectives, **kw)


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_changing_a_limit_after_the_first_step_changes_the_command(robot, name):
    make, change = LIMITS[name]
    q0, q1 = robot.q_home, robot.q_home + 0.02
    changed, same = law_with(robot, [make(robot)]), law_with(robot, [make(robot)])
    task = task_for(name)
    for law in (changed, same):
        law.step(task, robot, q0)
    change(changed.limits[0], q1)
    task = task_for(name, offset=-0.05)  # a new error: the acceleration limit binds too
    a, b = changed.step(task, robot, q1), same.step(task, robot, q1)
    assert np.abs(a.q_dot - b.q_dot).max() > 1e-4


@pytest.mark.parametrize("name", sorted(OBJECTIVES))
def test_changing_an_objective_after_the_first_step_changes_the_command(robot, name):
    make, change = OBJECTIVES[name]
    task = task_at()
    if name == "VisualObjective":
        changed, same = law_with(robot, damping=1e-2), law_with(robot, damping=1e-2)
        targets = (changed.visual, None)
    else:
        changed, same = law_with(robot, objectives=[make(robot)]), law_with(robot, objectives=[make(robot)])
        targets = (changed.objectives[0], None)
    for law in (changed, same):
        law.step(task, robot, robot.q_home)
    change(targets[0])
    a, b = changed.step(task, robot, robot.q_home), same.step(task, robot, robot.q_home)
    assert np.abs(a.q_dot - b.q_dot).max() > 1e-5


@pytest.mark.parametrize("attr", ["track", "wheel_radius"])
def test_a_changed_wheel_geometry_reaches_the_rows(robot, attr):
    limit = qs.WheelSpeedLimit(wheel_radius=0.05, track=0.26, wheel_speed_max=10.0)
    law = law_with(robot, [limit])
    task = task_at()
    before = law.step(task, robot, robot.q_home).problem.G[:, :2].copy()
    setattr(limit, attr, 2.0 * getattr(limit, attr))
    after = law.step(task, robot, robot.q_home).problem.G[:, :2]
    r, b = limit.wheel_radius, limit.track
    np.testing.assert_allclose(after, np.array([[1.0, -b / 2], [1.0, b / 2]]) / r)
    assert not np.allclose(before, after)


@pytest.mark.parametrize(("make", "attr", "bad"), [
    (lambda r: qs.JointPositionLimit(r), "q_max", None),
    (lambda r: qs.JointVelocityLimit(r), "v_max", -1.0),
    (lambda r: qs.JointAccelerationLimit(a_max=1.0), "a_max", 0.0),
    (lambda r: qs.FieldOfViewLimit(CAMERA), "margin", 400.0),
    (lambda r: qs.FieldOfViewLimit(CAMERA), "gain", 2.0),
    (lambda r: qs.OcclusionLimit(CAMERA, [qs.SphereOccluder([0, 0, 1], 0.1)]), "margin", -3.0),
    (lambda r: qs.JointPositionLimit(r), "gain", 0.0),
    (lambda r: qs.PostureObjective(), "rate", -1.0),
    (lambda r: qs.PostureObjective(), "weight", np.nan),
    (lambda r: qs.LinearObjective(np.eye(7), np.zeros(7)), "b", [np.inf] * 7),
    (lambda r: qs.WheelSpeedLimit(wheel_radius=0.05, track=0.26, wheel_speed_max=10.0), "track", -0.1),
    (lambda r: qs.WheelSpeedLimit(wheel_radius=0.05, track=0.26, wheel_speed_max=10.0), "wheel_radius", 0.0),
])
def test_a_bad_change_is_refused(robot, make, attr, bad):
    term = make(robot)
    if bad is None:  # bounds that cross the other side
        bad = term.q_min - 1.0
    with pytest.raises(QpServoError, match=attr if attr != "q_max" else "joint position"):
        setattr(term, attr, bad)


def test_law_terms_are_tuples_and_reassignment_takes_effect(robot):
    task = task_at()
    law = law_with(robot, [qs.JointPositionLimit(robot)])
    free = law.step(task, robot, robot.q_home).q_dot
    assert isinstance(law.limits, tuple) and isinstance(law.objectives, tuple)
    with pytest.raises(AttributeError):
        law.limits.append(qs.JointVelocityLimit(v_max=1e-3))
    law.limits = (*law.limits, qs.JointVelocityLimit(v_max=np.full(robot.nq, 1e-3)))
    boxed = law.step(task, robot, robot.q_home).q_dot
    assert np.abs(boxed).max() <= 1e-3 + 1e-12 < np.abs(free).max()
    law.limits = law.limits[:1]  # the box removed again: back to the free command
    np.testing.assert_allclose(law.step(task, robot, robot.q_home).q_dot, free, atol=1e-12)
    law.objectives = [qs.PostureObjective(robot.q_home + 0.5, weight=1.0)]
    assert np.abs(law.step(task, robot, robot.q_home).q_dot - free).max() > 1e-3  # the posture pulls
    with pytest.raises(QpServoError, match="Limit objects"):
        law.limits = ["joint limits"]
    with pytest.raises(QpServoError, match="Objective objects"):
        law.objectives = [3]


@pytest.mark.parametrize(("attr", "value"), [("gain", 2.0), ("dt", 0.02), ("damping", 1e-2),
                                             ("weight", 5.0), ("priorities", "strict")])
def test_law_parameters_changed_between_steps_take_effect(robot, attr, value):
    task = task_at()
    q_max = robot.q_max.copy()
    q_max[:] = np.maximum(robot.q_home + 1e-3, robot.q_min + 1e-3)  # the dampers bind: dt matters
    limits = [qs.JointPositionLimit(robot, q_max=q_max), qs.FieldOfViewLimit(CAMERA)]
    changed, same = law_with(robot, limits, [qs.PostureObjective(weight=1e-2)]), law_with(
        robot, limits, [qs.PostureObjective(weight=1e-2)])
    for law in (changed, same):
        law.step(task, robot, robot.q_home)
    setattr(changed, attr, value)
    a, b = changed.step(task, robot, robot.q_home), same.step(task, robot, robot.q_home)
    assert np.abs(a.q_dot - b.q_dot).max() > 1e-6


@pytest.mark.parametrize(("attr", "value"), [("gain", -1.0), ("dt", 0.0), ("damping", -1.0),
                                             ("weight", -2.0), ("priorities", "lexicographic"),
                                             ("safe_decay", 3.0)])
def test_law_parameters_bad_change_is_refused(attr, value):
    law = qs.QPLaw()
    with pytest.raises(QpServoError):
        setattr(law, attr, value)


def test_the_solver_can_be_changed_between_steps(robot):
    task = task_at()
    law = law_with(robot, [qs.JointVelocityLimit(robot)])
    first = law.step(task, robot, robot.q_home)
    law.solver = "quadprog"
    assert law.solver_name == "quadprog" and "quadprog" in repr(law.solver)
    second = law.step(task, robot, robot.q_home)
    assert "quadprog" in second.solver_raw_status
    np.testing.assert_allclose(second.q_dot, first.q_dot, atol=1e-7)  # the same problem, another solver
    law.solver_name = "clarabel"
    assert "clarabel" in repr(law.solver)
    with pytest.raises(QpServoError, match="unknown QP solver"):
        law.solver = "osqpp"
    with pytest.raises(QpServoError, match="unknown QP solver"):
        law.solver_name = 3


class _RelaxableBox(qs.JointVelocityLimit):
    """A velocity box that may give way (a user's box limit: not the actuators')."""

    relaxable = True


@pytest.mark.parametrize("soft_before", [True, False])
def test_a_changed_soft_flag_or_slack_weight_reaches_the_next_step(robot, soft_before):
    task = task_at()
    tight = np.full(robot.nq, 1e-3)
    limit = _RelaxableBox(v_max=tight, soft=soft_before, slack_weight=1e4)
    law = law_with(robot, [limit])
    law.step(task, robot, robot.q_home)
    limit.soft, limit.slack_weight = True, 1e-2  # a weak penalty: the task pulls well past the box
    got = law.step(task, robot, robot.q_home)
    fresh = law_with(robot, [_RelaxableBox(v_max=tight, soft=True, slack_weight=1e-2)]).step(
        task, robot, robot.q_home)
    np.testing.assert_array_equal(got.problem.H, fresh.problem.H)
    np.testing.assert_allclose(got.q_dot, fresh.q_dot, atol=1e-10)
    assert np.abs(got.q_dot).max() > 10 * tight[0]
    with pytest.raises(QpServoError, match="slack_weight"):
        limit.slack_weight = 0.0


def test_the_actuator_bounds_cannot_be_soft(robot):
    """The joint velocity box and the wheel speed limit bound the actuators: soft=True is refused at
    construction, and assigned later it is refused at the next step (the command never leaves them)."""
    for make in (lambda: qs.JointVelocityLimit(robot, soft=True),
                 lambda: qs.WheelSpeedLimit(wheel_radius=0.05, track=0.3, wheel_speed_max=10.0, soft=True)):
        with pytest.raises(InvalidValueError, match="cannot be soft"):
            make()
    limit = qs.JointVelocityLimit(robot)
    law = law_with(robot, [limit])
    law.step(task_at(), robot, robot.q_home)
    limit.soft = True
    with pytest.raises(InvalidValueError, match="JointVelocityLimit bounds the actuators"):
        law.step(task_at(), robot, robot.q_home)


def test_limit_arrays_are_read_only_and_reassignment_takes_effect(robot):
    """An array a limit keeps is read-only (in place, a derived constant would go stale): assigning a
    new one is the way, and it reaches the next step on both sides."""
    task = task_at()
    velocity, acceleration = qs.JointVelocityLimit(robot), qs.JointAccelerationLimit(a_max=np.full(robot.nq, 50.0))
    fov = qs.FieldOfViewLimit(CAMERA, margin=20.0)
    for array in (velocity.v_max, acceleration.a_max, fov.lower, fov.upper):
        with pytest.raises(ValueError, match="read-only"):
            array[0] = 0.1
    law = law_with(robot, [velocity])
    law.step(task, robot, robot.q_home)
    velocity.v_max = np.full(robot.nq, 1e-3)
    step = law.step(task, robot, robot.q_home)
    np.testing.assert_array_equal(step.problem.lb[: robot.nq], -1e-3)
    np.testing.assert_array_equal(step.problem.ub[: robot.nq], 1e-3)


@pytest.mark.parametrize("name", ["FieldOfViewLimit", "LineFieldOfViewLimit", "OcclusionLimit"])
def test_a_reassigned_camera_or_geometry_equals_a_fresh_limit(robot, name):
    """The constants a visibility limit derives from its camera (and rows, occluders) follow a
    reassignment: the next step's problem is the one of a limit made with the new values."""
    other = qs.PinholeCamera(width=640, height=480, px=450, py=470, u0=300, v0=250)
    ball = [qs.SphereOccluder(robot.fMc(robot.q_home)[:3, :3] @ [0.09, 0.0, 0.25] + robot.fMc(robot.q_home)[:3, 3], 0.01)]
    moved = [qs.SphereOccluder(ball[0].p0 + [0.0, 0.02, 0.0], 0.015)]
    if name == "FieldOfViewLimit":
        make, changes = (lambda cam: qs.FieldOfViewLimit(cam, margin=30.0)), {}
    elif name == "LineFieldOfViewLimit":
        make, changes = (lambda cam, rows=(120.0, 380.0): qs.LineFieldOfViewLimit(cam, rows, margin=30.0)), {
            "rows_px": (100.0, 200.0, 300.0)}
    else:
        make, changes = (lambda cam, occ=ball: qs.OcclusionLimit(cam, occ, margin=5.0)), {"occluders": moved}
    task = task_for(name)
    limit = make(CAMERA)
    law = law_with(robot, [limit])
    law.step(task, robot, robot.q_home)
    limit.camera = other
    for attr, value in changes.items():
        setattr(limit, attr, value)
    fresh = make(other, *changes.values())
    got = law.step(task, robot, robot.q_home).problem
    want = law_with(robot, [fresh]).step(task, robot, robot.q_home).problem
    assert got.G.shape == want.G.shape and got.G.shape[0] > 0
    for x, y in ((got.G, want.G), (got.h, want.h), (got.h_lower, want.h_lower)):
        np.testing.assert_array_equal(x, y)


def test_occluders_are_immutable():
    ball = qs.SphereOccluder([0.0, 0.0, 1.0], 0.1)
    with pytest.raises(QpServoError, match="immutable"):
        ball.radius = 0.2
    with pytest.raises(ValueError, match="read-only"):
        ball.p0[0] = 1.0


# -- user terms: validated where they enter the QP --------------------------------------------------


class RowsOfWrongWidth(qs.Limit):
    def compute_qp_inequalities(self, context, dt):
        return qs.Constraint(np.ones((2, context.nv + 1)), np.ones(2))


class NaNObjective(qs.Objective):
    def compute_qp_objective(self, context, dt):
        return qs.ObjectiveTerms(np.full((context.nv, context.nv), np.nan), np.zeros(context.nv))


class ForgotSuperInit(qs.Limit):
    def __init__(self, bound):
        self.bound = bound  # no super().__init__(): the base's defaults (hard, rho = 1e4) apply

    def compute_qp_inequalities(self, context, dt):
        return qs.Constraint(np.eye(context.nv), np.full(context.nv, self.bound))


def test_user_terms_are_checked_at_the_boundary(robot):
    task = task_at()
    with pytest.raises(qs.InvalidShapeError, match=r"RowsOfWrongWidth.*\(m, 7\)"):
        law_with(robot, [RowsOfWrongWidth()]).step(task, robot, robot.q_home)
    with pytest.raises(qs.NonFiniteError, match="NaNObjective"):
        law_with(robot, objectives=[NaNObjective()]).step(task, robot, robot.q_home)
    step = law_with(robot, [ForgotSuperInit(0.01)]).step(task, robot, robot.q_home)
    assert step.status == "optimal" and step.q_dot.max() <= 0.01 + 1e-9
    with pytest.raises(TypeError, match="compute_qp_inequalities"):
        type("NoRows", (qs.Limit,), {})
    with pytest.raises(TypeError, match="compute_qp_objective"):
        type("NoTerms", (qs.Objective,), {})


def test_a_barrier_with_nothing_tracked_has_no_rows(robot):
    """No image point in the task (a PBVS task without keep_visible): the visibility barriers give
    (0, n) rows, computed or filled, and the step runs."""
    task = qs.VisualTask()
    task.add(qs.ThetaU.from_pose(qs.spatial.pose_from_theta_u([0, 0, 0], [0.0, 0.1, 0.0])))
    ctx = StepContext(robot, robot.q_home, task, dt=DT, gain=1.0)
    for limit in (qs.FieldOfViewLimit(CAMERA), qs.OcclusionLimit(CAMERA, [qs.SphereOccluder([0, 0, 1], 0.1)])):
        G, h, lower = limit.compute_qp_inequalities(ctx, DT)
        assert G.shape == (0, robot.nq) and h.shape == lower.shape == (0,)
    step = law_with(robot, [qs.FieldOfViewLimit(CAMERA), qs.JointVelocityLimit(robot)]).step(task, robot, robot.q_home)
    assert step.status == "optimal" and np.abs(step.q_dot).max() > 1e-4


class SwappedSides(qs.Limit):
    """Constraint(G, lower, upper) by analogy with fill_rows(G, lower, upper)."""

    def compute_qp_inequalities(self, context, dt):
        return qp.Constraint(np.eye(context.nv)[:1], np.array([-0.1]), np.array([0.1]))


class AsymmetricObjective(qs.Objective):
    def compute_qp_objective(self, context, dt):
        n = context.nv
        H = np.eye(n)
        H[0, 1] = 1.0  # solvers read different halves of it
        return qp.ObjectiveTerms(H, np.zeros(n))


def test_a_user_term_with_swapped_sides_or_a_non_symmetric_H_is_refused(robot):
    task = task_at()
    with pytest.raises(InvalidValueError, match=r"SwappedSides.*upper side first"):
        law_with(robot, [SwappedSides()]).step(task, robot, robot.q_home)
    with pytest.raises(InvalidValueError, match=r"AsymmetricObjective.*non-symmetric H"):
        law_with(robot, objectives=[AsymmetricObjective()]).step(task, robot, robot.q_home)
