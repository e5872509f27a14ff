"""The composed step binds its terms' kernel arguments once (``kernel_inputs``): the arguments it reads
from the context at every step are the ones the terms pass, and any change of a term's parameter,
of the period or of the task's size reaches the next step, bit for bit as a law made with it."""

from __future__ import annotations

import numpy as np
import pytest
from test_qp_contract import LIMITS, OBJECTIVES, context, law_with, task_at, task_for

import qpservo as qs
from qpservo.qp import composed


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


@pytest.fixture
def compose_at_once(monkeypatch, made):
    """Every layout composed at its first build; the functions :func:`composed.compose` returned."""
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", False)
    return made


def kernel_args(term, ctx):
    if isinstance(term, qs.BoxLimit):
        return term.bounds_kernel_args(ctx, ctx.dt)
    if isinstance(term, qs.Limit):
        return term.row_kernel_args(ctx, ctx.dt)
    return term.kernel_args(ctx, ctx.dt)


#: The shipped terms (as the contract test makes them) whose kernel arguments are made at every step:
#: their rows come from the step's geometry (occluders, lines) through their barrier methods.
PER_STEP = {"OcclusionLimit", "LineFieldOfViewLimit"}


@pytest.mark.parametrize("name", sorted(LIMITS) + sorted(OBJECTIVES))
@pytest.mark.parametrize("prev", [True, False])
def test_the_named_inputs_are_the_contexts_own(robot, name, prev):
    term = (LIMITS.get(name) or OBJECTIVES[name])[0](robot)
    inputs = term.kernel_inputs
    assert (inputs is None) == (name in PER_STEP)  # the others bind
    if inputs is None:  # its method is called at every step
        return
    ctx = context(robot, prev=prev, name=name)
    args = kernel_args(term, ctx)
    assert composed.bound_args(args, inputs, ctx) is not None
    for position, attribute in inputs.items():
        value = getattr(ctx, attribute)
        assert args[position] is value or (np.ndim(value) == 0 and args[position] == value)


def steps(law, robot, task, count, q0):
    return [law.step(task, robot, q0 + 0.01 * i).q_dot for i in range(count)]


@pytest.mark.parametrize("name", sorted(LIMITS))
def test_a_limit_changed_after_a_composed_step_equals_a_law_made_with_it(robot, name, compose_at_once):
    make, change = LIMITS[name]
    q0 = robot.q_home
    changed = law_with(robot, [make(robot)])
    task = task_for(name)
    steps(changed, robot, task, 3, q0)
    assert compose_at_once and all(f is not None for f in compose_at_once)
    change(changed.limits[0], q0 + 0.03)
    fresh = law_with(robot, [changed.limits[0]])
    fresh.q_dot_prev = changed.q_dot_prev.copy()  # the acceleration limit reads it
    task = task_for(name, offset=-0.05)
    np.testing.assert_array_equal(changed.step(task, robot, q0 + 0.03).q_dot, fresh.step(task, robot, q0 + 0.03).q_dot)


@pytest.mark.parametrize("name", sorted(OBJECTIVES))
def test_an_objective_changed_after_a_composed_step_equals_a_law_made_with_it(robot, name, compose_at_once):
    make, change = OBJECTIVES[name]
    task, q0 = task_at(), robot.q_home
    if name == "VisualObjective":
        changed = law_with(robot, damping=1e-2)
        steps(changed, robot, task, 3, q0)
        change(changed.visual)
        fresh = law_with(robot, damping=1e-2, weight=changed.visual.weight)
    else:
        changed = law_with(robot, objectives=[make(robot)])
        steps(changed, robot, task, 3, q0)
        change(changed.objectives[0])
        fresh = law_with(robot, objectives=changed.objectives)
    assert compose_at_once and all(f is not None for f in compose_at_once)
    np.testing.assert_array_equal(changed.step(task, robot, q0).q_dot, fresh.step(task, robot, q0).q_dot)


def test_a_changed_period_or_task_size_reaches_the_next_composed_step(robot, compose_at_once):
    limits = lambda: [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot)]  # noqa: E731
    law = law_with(robot, limits(), weight=2.0)
    steps(law, robot, task_at(), 3, robot.q_home)
    law.dt = 0.05  # the dampers' gain / dt
    fresh = law_with(robot, limits(), weight=2.0)
    fresh.dt = 0.05
    q = robot.q_home.copy()
    q[3] = robot.q_max[3] - 0.01  # near a limit: the damper binds
    np.testing.assert_array_equal(law.step(task_at(), robot, q).q_dot, fresh.step(task_at(), robot, q).q_dot)
    # three points instead of four: k = 6 rows, the visual weights (k,) bound again
    three = qs.VisualTask()
    full = task_at()
    p, d = full.pairs[0]
    three.add(qs.ImagePoint(p.x[:3], p.y[:3], p.Z[:3]), qs.ImagePoint(d.x[:3], d.y[:3], d.Z[:3]))
    fresh = law_with(robot, limits(), weight=2.0)
    fresh.dt = 0.05
    np.testing.assert_array_equal(law.step(three, robot, q).q_dot, fresh.step(three, robot, q).q_dot)


def test_a_user_subclass_of_a_library_term_is_not_bound_with_its_inputs(robot, compose_at_once):
    """A subclass defined outside qpservo that passes other arguments (here weights that follow the
    joints: not one of the library's inputs) is called at every step."""

    class JointWeightedTracking(qs.qp.VisualObjective):
        def kernel_args(self, context, dt):
            J, W, e, gain, ff, unit = super().kernel_args(context, dt)
            return J, W * (1.0 + 10.0 * abs(context.q[0])), e, gain, ff, False

    assert JointWeightedTracking.kernel_inputs is None
    task, fov = task_at(), lambda: [qs.FieldOfViewLimit(qs.PinholeCamera(640, 480, 600, 600, 320, 240))]  # noqa: E731
    law = law_with(robot, fov(), damping=1e-2)
    law.visual = JointWeightedTracking()
    law.limits = fov()  # a new assembly with the user's objective
    for i in range(4):
        q = robot.q_home.copy()
        q[0] = 0.2 * i
        weighted = law_with(robot, fov(), damping=1e-2, weight=1.0 + 10.0 * abs(q[0]))
        np.testing.assert_allclose(law.step(task, robot, q).q_dot, weighted.step(task, robot, q).q_dot,
                                   rtol=1e-12, atol=1e-15)
    assert compose_at_once and all(f is not None for f in compose_at_once)


@pytest.mark.parametrize("interaction", ["current", "desired", "mean"])
def test_the_point_task_quantities_are_the_tasks_own(robot, interaction):
    """A task of one image-point pair computes e and J = L J_c in one pass: the same values as the
    task's and the robot's own methods give."""
    task = task_at()
    task.interaction = interaction
    q = robot.q_home + 0.1
    ctx = qs.qp.StepContext(robot, q, task, dt=0.01, gain=0.5)
    J = ctx.task_jacobian
    np.testing.assert_array_equal(ctx.error, task.error())
    np.testing.assert_allclose(J, task.interaction_matrix() @ robot.camera_jacobian(q), rtol=1e-13, atol=1e-15)
    np.testing.assert_array_equal(ctx.interaction_matrix, task.interaction_matrix())
    if interaction == "current":  # made from the points, without L: summed as the product sums
        np.testing.assert_array_equal(J, qs.linalg.product(task.interaction_matrix(), ctx.camera_jacobian))


@pytest.mark.parametrize("points", [1, 8, 9, 64])  # up to 16 rows the product's loops, beyond BLAS
def test_the_point_task_jacobian_is_the_products_bit_for_bit(robot, points):
    rng = np.random.default_rng(points)
    cP = np.c_[rng.uniform(-0.2, 0.2, (points, 2)), rng.uniform(0.3, 1.5, points)]
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), qs.ImagePoint.from_points(cP + 0.01))
    q = robot.q_home + 0.1
    ctx = qs.qp.StepContext(robot, q, task, dt=0.01, gain=0.5)
    J = ctx.task_jacobian
    np.testing.assert_array_equal(J, qs.linalg.product(task.interaction_matrix(), ctx.camera_jacobian))
    np.testing.assert_array_equal(ctx.error, task.error())


def test_a_term_whose_parameters_change_its_inputs_is_bound_again_with_them(robot, compose_at_once):
    """A constant b made a callable of the context after a composed step is called at every step
    after it (the binding reads the term's declaration again), as in a law made with the callable."""
    task = task_at()

    def b(context):  # a target rate that follows the state
        return [2.0 * context.q[0]]

    lin = qs.LinearObjective(np.eye(robot.nq)[:1], [0.2], weight=0.5)
    law = law_with(robot, objectives=[lin])
    steps(law, robot, task, 3, robot.q_home)
    lin.b = b
    fresh = law_with(robot, objectives=[qs.LinearObjective(np.eye(robot.nq)[:1], b, weight=0.5)])
    states = [robot.q_home + 0.05 * i for i in range(3)]
    values = [law.step(task, robot, q).q_dot for q in states]
    for q, value in zip(states, values):
        np.testing.assert_array_equal(value, fresh.step(task, robot, q).q_dot)
    assert len({v[0] for v in values}) == 3  # the callable's new value reached every step
    # a given q_ref set back to None: the middle of the robot's range, as a fresh law's
    posture = qs.PostureObjective(robot.q_home + 0.3, weight=0.1)
    law = law_with(robot, objectives=[posture])
    steps(law, robot, task, 3, robot.q_home)
    posture.q_ref = None
    fresh = law_with(robot, objectives=[qs.PostureObjective(None, weight=0.1)])
    np.testing.assert_array_equal(law.step(task, robot, robot.q_home).q_dot, fresh.step(task, robot, robot.q_home).q_dot)


class Recording(qs.Objective):
    """A user objective that keeps a value of each step (not a change of configuration)."""

    def compute_qp_objective(self, context, dt):
        self.last_error = float(np.abs(context.error).max())
        n = context.nv
        return qs.qp.ObjectiveTerms(np.zeros((n, n)), np.zeros(n))


@pytest.mark.parametrize("name", sorted(LIMITS) + sorted(OBJECTIVES) + ["shared", "user"])
def test_steps_assign_no_term_parameter(robot, name, compose_at_once):
    """No step changes the configuration's revision (each change makes every law bind again): no
    library term keeps a value of a step on itself (the occlusion limit's geometry is the step's),
    a term shared by two laws of different periods keeps only caches, and a user term's own
    attributes do not count."""
    from qpservo.qp.revision import revision

    task = task_for(name)
    if name == "shared":
        shared = qs.JointAccelerationLimit(a_max=50.0)
        laws = [law_with(robot, [shared]), law_with(robot, [shared])]
        laws[1].dt = 0.02
    elif name == "user":
        laws = [law_with(robot, objectives=[Recording()]), law_with(robot)]
    elif name in LIMITS:
        laws = [law_with(robot, [LIMITS[name][0](robot)])]
    else:
        laws = [law_with(robot, objectives=[OBJECTIVES[name][0](robot)])]
    for i in range(3):
        for each in laws:
            each.step(task, robot, robot.q_home + 0.01 * i)
    before = revision()
    for i in range(5):
        for each in laws:
            each.step(task, robot, robot.q_home + 0.01 * i)
    assert revision() == before


def test_the_point_task_quantities_do_not_depend_on_which_is_read_first(robot):
    task = task_at()
    q = robot.q_home + 0.1
    first_e = qs.qp.StepContext(robot, q, task, dt=0.01, gain=0.5)
    e = first_e.error
    first_J = qs.qp.StepContext(robot, q, task, dt=0.01, gain=0.5)
    J = first_J.task_jacobian
    np.testing.assert_array_equal(e, first_J.error)
    np.testing.assert_array_equal(first_e.task_jacobian, J)
    np.testing.assert_array_equal(e, task.error())
    task.joint_jacobian = np.ones((8, robot.nq))  # a task's own Jacobian is read, not computed
    ctx = qs.qp.StepContext(robot, q, task, dt=0.01, gain=0.5)
    np.testing.assert_array_equal(ctx.error, task.error())  # read first
    np.testing.assert_array_equal(ctx.task_jacobian, task.joint_jacobian)


def test_a_user_term_cannot_declare_kernel_inputs():
    """Only the library's terms bind: a user's declaration could freeze an argument that changes (an
    input it forgot), so it is refused when the class is defined."""
    from qpservo.errors import TermDefinitionError

    with pytest.raises(TermDefinitionError, match="kernel_inputs"):
        class Declared(qs.Objective):  # noqa: F841
            kernel_inputs = {}

            def compute_qp_objective(self, context, dt):
                n = context.nv
                return qs.qp.ObjectiveTerms(np.zeros((n, n)), np.zeros(n))
    with pytest.raises(TermDefinitionError, match="kernel_inputs"):
        class DeclaredLimit(qs.FieldOfViewLimit):  # noqa: F841
            kernel_inputs = {0: "tracked_xy"}


def test_only_values_that_cannot_change_in_place_are_packed():
    owned = np.arange(3.0)
    owned.flags.writeable = False
    view_of_writeable = np.arange(4.0)[1:]
    view_of_writeable.flags.writeable = False  # read-only, but its base may still be written
    writeable = np.arange(3.0)
    assert composed.packed_kind(owned) == composed.VECTOR
    assert composed.packed_kind(view_of_writeable) is composed.ARGUMENT
    assert composed.packed_kind(writeable) is composed.ARGUMENT
    assert composed.packed_kind(0.5) == composed.FLOAT
    assert composed.packed_kind(True) == composed.BOOL
    assert composed.packed_kind(3) is composed.ARGUMENT  # an int keeps its type
    assert composed.packed_kind(np.float64(0.5)) is composed.ARGUMENT
    base = np.array([7, 8], dtype=np.int64)
    params, o = composed.packed([owned, 0.5, True], base)
    assert o[:2].tolist() == [7, 8]
    spans = o[2:].reshape(-1, 2)
    assert params[spans[0, 0]:spans[0, 1]].tolist() == [0.0, 1.0, 2.0]
    assert params[spans[1, 0]] == 0.5 and params[spans[2, 0]] == 1.0



def test_a_view_of_a_read_only_owner_is_packed_a_foreign_buffer_is_not():
    owner = np.arange(6.0)
    owner.flags.writeable = False
    assert composed.packed_kind(owner[2:]) == composed.VECTOR
    foreign = np.frombuffer(bytearray(np.arange(3.0).tobytes()))  # memory numpy does not own
    foreign.flags.writeable = False
    assert composed.packed_kind(foreign) is composed.ARGUMENT


class CountedRows(qs.Limit):
    """A user's limit filled in Python (one row on the first joint): counts its fills."""

    def __init__(self):
        self.fills = 0

    def num_rows(self, context):
        return 1

    def fill_rows(self, context, dt, G, lower, upper):
        self.fills += 1
        G[:] = 0.0
        G[0, 0] = 1.0
        lower[:], upper[:] = -0.5, 0.5


def test_every_term_runs_once_a_step_across_binds_and_a_new_packing(robot, compose_at_once):
    """A step that binds again (a parameter assigned), or whose binding packs other arguments (a
    posture weight made a vector: the layout composes again), fills a Python-filled limit once and
    calls a kernel-argument method made at every step once; the commands are a fresh law's."""
    calls = []

    def b(context):  # a target rate of the state: its term's method runs at every step
        calls.append(1)
        return [0.1 * context.q[0]]

    def make(weight):
        posture = qs.PostureObjective(weight=weight, q_ref=robot.q_home)
        return [qs.JointVelocityLimit(robot), CountedRows()], [posture, qs.LinearObjective(np.eye(robot.nq)[:1], b)]

    limits, objectives = make(1e-3)
    law = law_with(robot, limits=limits, objectives=objectives)
    task, q = task_at(), robot.q_home + 0.1
    for i, weight in enumerate([1e-3, 1e-3, 2e-3, 2e-3, np.full(robot.nq, 3e-3), np.full(robot.nq, 3e-3)]):
        objectives[0].weight = weight  # binds again at every step; packs other arguments from 4 on
        calls.clear()
        fills, composed_before = limits[1].fills, len(compose_at_once)
        got = law.step(task, robot, q).q_dot
        assert limits[1].fills - fills == 1
        # it composes at the first step and at the one after the new packing (that one fills term by
        # term): there the method runs once more, for the compile's example
        assert len(calls) == (2 if i in (0, 5) else 1)
        assert len(compose_at_once) - composed_before == (1 if i in (0, 5) else 0)
        assert compose_at_once[-1] is not None
        fresh_limits, fresh_objectives = make(weight)
        fresh = law_with(robot, limits=fresh_limits, objectives=fresh_objectives)
        np.testing.assert_array_equal(got, fresh.step(task, robot, q).q_dot)
