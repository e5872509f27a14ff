"""The solver adapters against the review's reproductions (real backends, no mocks): OSQP's constraint
matrix, ProxQP's cost scaling and cold retry, crossed and NaN data, quadprog's equal-sided rows, option
names, and OSQP's accuracy with nothing active."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidShapeError, InvalidValueError, NonFiniteError, UnknownOptionError
from qpservo.features.projection import transform_points
from qpservo.qp import QPProblem, available_solvers, make_solver
from qpservo.qp.problem import _cost_defects, _nan_entries
from qpservo.qp.solvers import daqp_solver
from qpservo.qp.solvers.base import cost_scale
from qpservo.qp.solvers.daqp_solver import _NAN_SIDE, _NON_FINITE_X, DaqpSolver, _copy_checked
from qpservo.qp.solvers.osqp_solver import OsqpSolver, osqp_form, osqp_matrix
from qpservo.qp.solvers.proxqp_solver import ProxqpSolver
from qpservo.qp.solvers.qpsolvers_solver import QpsolversSolver
from qpservo.spatial import inverse

SOLVERS = list(available_solvers()) + [f"qpsolvers:{n}" for n in ("daqp", "proxqp", "osqp")]
DAQP_BINDINGS = [b for b in daqp_solver.BINDINGS if b == "python" or daqp_solver.default_binding() == "c_api"]
CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
SQUARE = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])


def random_problem(rng, nx, m, p, semidef=False) -> QPProblem:
    """The review's random QP: feasible around a random x0, rows upper-only, lower-only, two-sided or
    equal-sided (h_lower == h), some bounds infinite."""
    M = rng.standard_normal((nx, nx))
    H = M @ M.T + (0 if semidef else 0.1) * np.eye(nx)
    if semidef:
        H = M[:, : nx - 2] @ M[:, : nx - 2].T + 1e-6 * np.eye(nx)
    c = rng.standard_normal(nx) * 3
    G = rng.standard_normal((m, nx))
    x0 = rng.standard_normal(nx) * 0.3
    g0 = G @ x0
    h = g0 + rng.uniform(0, 1, m)
    hl = g0 - rng.uniform(0, 1, m)
    kind = rng.integers(0, 4, m)
    h[kind == 1] = np.inf
    hl[kind == 2] = -np.inf
    hl[kind == 3] = h[kind == 3] = g0[kind == 3]
    A = rng.standard_normal((p, nx))
    b = A @ x0
    lb, ub = x0 - rng.uniform(0, 1, nx), x0 + rng.uniform(0, 1, nx)
    k = rng.integers(0, 4, nx)
    lb[k == 1] = -np.inf
    ub[k == 2] = np.inf
    return QPProblem(H=H, c=c, G=G, h=h, A=A, b=b, lb=lb, ub=ub, h_lower=hl, nv=nx)


@pytest.fixture(scope="module")
def panda():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def random_law_state(robot, trial: int, seed: int = 7):
    """The review's random Panda state ``trial`` (seed 7): ``(q, task, gain, q_dot_prev, limits)``, the
    4 points seen shifted, joint positions, velocities, accelerations and the field of view (soft or
    hard at random)."""
    wP = transform_points(robot.fMc(robot.q_home), SQUARE)
    rng = np.random.default_rng(seed)
    for t in range(trial + 1):
        q = np.clip(robot.q_home + rng.uniform(-1.0, 1.0, 7), robot.q_min - 0.05, robot.q_max + 0.05)
        cp = transform_points(inverse(robot.fMc(q)), wP)
        if np.any(cp[:, 2] < 0.1):
            assert t != trial
            continue
        shift = rng.normal(0, 0.3, 2)
        goal = SQUARE + rng.normal(0, 0.05, (4, 3)) * [1, 1, 0]
        soft, gain, prev = bool(rng.integers(0, 2)), float(rng.uniform(0.5, 30)), rng.uniform(-1, 1, 7)
    seen = qs.ImagePoint.from_points(cp)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(seen.x + shift[0], seen.y + shift[1], seen.Z), qs.ImagePoint.from_points(goal))
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.JointAccelerationLimit(np.full(7, 10.0)),
              qs.FieldOfViewLimit(CAMERA, margin=20.0, soft=soft)]
    return q, task, gain, prev, limits


def law_step(robot, state, solver):
    q, task, gain, prev, limits = state
    law = qs.QPLaw(gain=gain, dt=0.02, solver=solver, limits=limits)
    law.q_dot_prev = prev.copy()
    return law.step(task, robot, q)


#: Review states on which the shipped OSQP and ProxQP adapters stopped safely where DAQP relaxed
#: (OSQP at its iteration limit on the hard problem, ProxQP on the relaxed one).
STATES = (9, 12)


# -- 1. OSQP: the identity block of [G; A; I] is sparse ------------------------------------------------


def test_osqp_constraint_matrix_stores_the_identity_block_sparse():
    rows = np.array([[1.0, 0.0, 2.0], [0.0, 0.0, 0.0]])  # zeros of [G; A] stay in the pattern
    M, values = osqp_matrix(rows)
    assert M.shape == (5, 3) and M.nnz == 2 * 3 + 3
    np.testing.assert_array_equal(M.toarray(), np.vstack([rows, np.eye(3)]))
    np.testing.assert_array_equal(M.data, values.ravel())
    M0, _ = osqp_matrix(np.zeros((0, 2)))  # bounds only
    np.testing.assert_array_equal(M0.toarray(), np.eye(2))


@pytest.mark.parametrize("trial", STATES)
def test_osqp_solves_the_hard_law_problem_and_relaxes_as_daqp(panda, trial):
    """The shipped adapter (identity block stored dense) stopped at its iteration limit on these hard
    problems (feasible: DAQP, Clarabel solve them) and stopped safely; now it commands DAQP's."""
    state = random_law_state(panda, trial)
    daqp, osqp = law_step(panda, state, "daqp"), law_step(panda, state, "osqp")
    assert daqp.hard_status == "optimal" and daqp.status == "relaxed"
    assert (osqp.hard_status, osqp.status) == ("optimal", "relaxed"), osqp.message
    np.testing.assert_allclose(osqp.q_dot, daqp.q_dot, atol=1e-5)


def test_osqp_follows_a_closed_loop_as_daqp():
    """The persistent path (values updated in the sparse pattern) over the benchmark's loop: OSQP's
    commands are DAQP's to 1e-8 (2.8e-6 at the former tolerance of 1e-9)."""
    from qpservo.bench.step import DT, GAIN, scene, three_limits

    robot, camera, q, cP, desired = scene(4)
    wP = transform_points(robot.fMc(q), cP)
    laws = [qs.QPLaw(gain=GAIN, dt=DT, solver=s, limits=three_limits(robot, camera)) for s in ("daqp", "osqp")]
    worst = 0.0
    for _ in range(40):
        task = qs.VisualTask()
        task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)), desired)
        ref, step = (law.step(task, robot, q) for law in laws)
        assert step.status == ref.status == "optimal"
        worst = max(worst, float(np.abs(step.q_dot - ref.q_dot).max()))
        q = q + DT * ref.q_dot
    assert worst < 1e-8


# -- 2. ProxQP (and OSQP): relaxed problems on a scaled cost -------------------------------------------


@pytest.mark.parametrize("trial", STATES)
@pytest.mark.parametrize("name", ["proxqp", "osqp", "qpsolvers:proxqp", "qpsolvers:osqp"])
def test_a_relaxed_law_problem_is_solved_again_on_its_scaled_cost(panda, trial, name):
    """DAQP's relaxed problem of the state (slacks weighted 1e4): ProxQP stopped at its iteration limit
    on it (OSQP too on state 12, qpsolvers' ProxQP found nothing on either); solved once more on the
    cost divided by max |H| (1e4), they find DAQP's optimum, multipliers in the problem's units."""
    P = law_step(panda, random_law_state(panda, trial), "daqp").problem
    assert P.nx > P.nv and cost_scale(P) == pytest.approx(1e-4)
    best = P.objective(make_solver("daqp").solve(P).x)
    # (qpsolvers' ProxQP at proxsuite's own limit, 10,000 iterations: 16 s before the retry)
    result = make_solver(name, **({"max_iter": 1000} if name == "qpsolvers:proxqp" else {})).solve(P)
    assert result.status == "optimal", result.raw_status
    assert (P.objective(result.x) - best) / (1 + abs(best)) == pytest.approx(0.0, abs=1e-8)
    assert max(P.scaled_residuals(result.x, result.z, result.y, result.z_box)) < 1e-6
    if name == "proxqp":
        assert result.iterations > 1000  # the cost as it is: the iteration limit, then the scaled cost


def test_a_problem_without_slacks_keeps_its_cost():
    P = random_problem(np.random.default_rng(3), 5, 4, 1)
    assert P.nx == P.nv and np.abs(P.H).max() > 1 and cost_scale(P) == 1.0


def past_limit_step(robot, solver):
    """The review's step with joint 4 0.1 rad past its upper limit (the hard box has lb > ub): the
    square seen 0.27 to the side of where it is, its goal 0.8 further."""
    wP = transform_points(robot.fMc(robot.q_home), SQUARE)
    seen = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(robot.q_home)), wP))
    goal = qs.ImagePoint.from_points(SQUARE)
    task = qs.VisualTask()
    task.add(qs.ImagePoint(seen.x + 0.27, seen.y, seen.Z), qs.ImagePoint(goal.x + 0.8, goal.y, goal.Z))
    q = robot.q_home.copy()
    q[3] = robot.q_max[3] + 0.1
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, margin=20.0)]
    return qs.QPLaw(gain=2.0, dt=0.02, solver=solver, limits=limits).step(task, robot, q)


def test_proxqp_relaxes_when_a_joint_starts_past_its_limit(panda):
    """The relaxed problem whose scaled cost ProxQP does not solve within its iterations (its dual
    residual stalls at 1e-12): solved on the cost as it is, as the shipped adapter did."""
    for name in ("daqp", "proxqp"):
        step = past_limit_step(panda, name)
        assert (step.hard_status, step.status) == ("infeasible", "relaxed"), (name, step.message)


# -- 3. ProxQP: no warm start carried into a failure ---------------------------------------------------


def test_persistent_proxqp_solves_every_feasible_problem_of_one_structure():
    """300 feasible random problems (nx = 7, m = 8) in a row on one adapter: warm-started from the
    previous result, ProxQP called 59 of them infeasible (a fresh adapter none); the cold retry
    solves them all, at DAQP's optimum."""
    rng = np.random.default_rng(12)
    solver, daqp = make_solver("proxqp"), make_solver("daqp")
    for _ in range(300):
        P = random_problem(rng, 7, 8, 0)
        result = solver.solve(P)
        assert result.status == "optimal", result.raw_status
        best = P.objective(daqp.solve(P).x)
        assert P.objective(result.x) == pytest.approx(best, rel=1e-7, abs=1e-7)


# -- 4 and 7. Crossed sides: "infeasible", not an exception nor 1000 iterations ------------------------


def crossed(kind: str) -> QPProblem:
    lb, ub, hl = -np.ones(3), np.ones(3), np.array([-np.inf, -1.0])
    if kind == "bounds":
        lb[0], ub[0] = 0.5, 0.2
    else:
        hl[0] = 3.0  # above h = 2
    return QPProblem(H=np.eye(3), c=np.array([-3.0, 0.5, 0.0]), G=np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]]),
                     h=np.array([2.0, 1.0]), A=np.zeros((0, 3)), b=np.zeros(0), lb=lb, ub=ub, h_lower=hl, nv=3)


@pytest.mark.parametrize("kind", ["bounds", "rows"])
@pytest.mark.parametrize("name", SOLVERS)
def test_crossed_sides_are_infeasible(name, kind):
    """ProxQP reported them as iteration_limit (after 1000 iterations), qpsolvers' OSQP raised
    OSQPException, Clarabel and quadprog said "failed": every adapter says "infeasible" now (DAQP by
    its own iterations)."""
    result = make_solver(name).solve(crossed(kind))
    assert (result.found, result.status, result.x) == (False, "infeasible", None), result.raw_status
    if name != "daqp":
        assert "lower side above upper side" in result.raw_status and result.iterations == -1


@pytest.mark.parametrize("name", ["qpsolvers:osqp", "osqp", "proxqp", "daqp"])
def test_a_joint_past_its_limit_relaxes_with_every_osqp_path(panda, name):
    """QPLaw(solver='qpsolvers:osqp').step raised osqp's OSQPException when a joint started past its
    limit (the hard box lb > ub)."""
    step = past_limit_step(panda, name)
    assert step.hard_status == "infeasible" and step.status == "relaxed", step.message


# -- 5. Bad data ------------------------------------------------------------------------------------------


def base_data(**changes) -> dict:
    data = dict(H=np.eye(3), c=np.array([-3.0, 0.5, 0.0]), G=np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]]),
                h=np.array([2.0, 1.0]), A=np.zeros((0, 3)), b=np.zeros(0), lb=-np.ones(3), ub=np.ones(3),
                h_lower=np.array([-np.inf, -1.0]), nv=3)
    data.update(changes)
    return data


BAD = {
    "h too short": (dict(h=np.array([2.0])), InvalidShapeError, "h must have shape"),
    "h_lower too long": (dict(h_lower=np.zeros(3)), InvalidShapeError, "h_lower must have shape"),
    "h short, b long": (dict(h=np.array([2.0]), A=np.array([[0.0, 0.0, 1.0]]), b=np.array([0.3, 1.0])),
                        InvalidShapeError, "h must have shape"),
    "G one-dimensional": (dict(G=np.ones(3)), InvalidShapeError, "G must have shape"),
    "A with 2 columns": (dict(A=np.ones((1, 2)), b=np.ones(1)), InvalidShapeError, "A must have shape"),
    "H too small": (dict(H=np.eye(2)), InvalidShapeError, "H must have shape"),
    "lb too long": (dict(lb=-np.ones(4)), InvalidShapeError, "lb must have shape"),
    "nv above nx": (dict(nv=4), InvalidShapeError, "nv"),
    "NaN in h": (dict(h=np.array([np.nan, 1.0])), NonFiniteError, "h must not hold NaN"),
    "NaN in lb": (dict(lb=np.array([np.nan, -1.0, -1.0])), NonFiniteError, "lb must not hold NaN"),
    "NaN in h_lower": (dict(h_lower=np.array([np.nan, -1.0])), NonFiniteError, "h_lower must not hold NaN"),
    "NaN in c": (dict(c=np.array([np.nan, 0.5, 0.0])), NonFiniteError, "c must be finite"),
    "infinity in G": (dict(G=np.array([[np.inf, 1.0, 1.0], [1.0, -1.0, 0.0]])), NonFiniteError, "G must be finite"),
    "infinity in b": (dict(A=np.ones((1, 3)), b=np.array([np.inf])), NonFiniteError, "b must be finite"),
    "H not symmetric": (dict(H=np.array([[1.0, 5.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])), InvalidValueError,
                        "symmetric"),
    "H with a negative diagonal": (dict(H=np.diag([1.0, -1.0, 1.0])), InvalidValueError, "positive semidefinite"),
    "text in c": (dict(c=["a", 0.5, 0.0]), InvalidValueError, "real numbers"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_problem_data_is_refused_when_the_problem_is_built(case):
    """Accepted before: the adapters then raised their own exceptions (IndexError, broadcasting
    ValueError), ignored a NaN row or called a non-symmetric H optimal (ProxQP)."""
    changes, error, match = BAD[case]
    with pytest.raises(error, match=match):
        QPProblem(**base_data(**changes))


def test_infinite_sides_and_bounds_and_lists_are_accepted():
    P = QPProblem(**base_data(h=[np.inf, 1.0], lb=[-np.inf, -1, np.inf], ub=[np.inf, 1, np.inf], nv=2))
    assert P.h.dtype == float and P.lb[2] == np.inf
    assert make_solver("daqp").solve(P).status == "infeasible"  # lb = +inf: no x
    assert QPProblem(**base_data(h_lower=None)).h_lower.tolist() == [-np.inf, -np.inf]


@pytest.mark.parametrize("where", ["h", "h_lower", "lb", "ub"])
@pytest.mark.parametrize("name", SOLVERS)
def test_a_nan_side_written_into_a_problem_is_non_finite_for_every_adapter(name, where):
    """A NaN side was a missing side: h = [nan] gave found/optimal with the row ignored (DAQP, ProxQP,
    quadprog, Clarabel). Written into a built problem's arrays, it is "non_finite" everywhere, and
    the same adapter solves the problem again once the value is back."""
    P = QPProblem(**base_data())
    solver = make_solver(name)
    assert solver.solve(P).found
    array = getattr(P, where)
    keep = array.copy()
    array[1 if where != "h" else 0] = np.nan
    result = solver.solve(P)
    assert (result.found, result.status, result.x) == (False, "non_finite", None), result.raw_status
    array[:] = keep
    assert solver.solve(P).found


@pytest.mark.parametrize("binding", DAQP_BINDINGS)
def test_daqp_checks_the_sides_of_a_stacked_buffer_at_every_solve(binding):
    """The law's layout: bounds and sides in one buffer, bound once, written in place at every step."""
    nx, m = 3, 2
    upper, lower = np.array([1.0, 1, 1, 2, 1]), np.array([-1.0, -1, -1, -np.inf, -1])
    G = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0]])
    P = QPProblem(H=np.eye(nx), c=np.array([-3.0, 0.5, 0.0]), G=G, h=upper[nx:], A=np.zeros((0, nx)), b=np.zeros(0),
                  lb=lower[:nx], ub=upper[:nx], h_lower=lower[nx:], nv=nx, stacked=(upper, lower, G))
    assert P.stacked is not None and m == 2
    solver = DaqpSolver(binding=binding)
    assert solver.solve(P).found
    for side, i in ((upper, nx), (lower, nx + 1), (upper, 0)):
        keep = side[i]
        side[i] = np.nan
        result = solver.solve(P)
        assert (result.found, result.status) == (False, "non_finite") and "NaN in a side" in result.raw_status
        side[i] = keep
        assert solver.solve(P).status == "optimal"


def test_an_owners_buffer_problem_is_not_value_checked_when_built():
    """A QPProblem over its owner's buffer (``stacked``) gets its shapes checked only: the owner checks
    the values it writes (the law: QPStep.problem of a non-finite step stays readable)."""
    nx = 2
    upper, lower = np.array([1.0, 1.0, np.nan]), np.array([-1.0, -1.0, -1.0])
    G = np.array([[np.nan, 1.0]])
    P = QPProblem(H=np.eye(nx), c=np.zeros(nx), G=G, h=upper[nx:], A=np.zeros((0, nx)), b=np.zeros(0),
                  lb=lower[:nx], ub=upper[:nx], h_lower=lower[nx:], nv=nx, stacked=(upper, lower, G))
    assert P.stacked is not None
    assert make_solver("osqp").solve(P).status == "non_finite"
    with pytest.raises(InvalidShapeError):
        QPProblem(H=np.eye(nx), c=np.zeros(nx), G=G, h=upper[nx:], A=np.zeros((0, nx)), b=np.zeros(0),
                  lb=lower[:nx], ub=upper[:1], h_lower=lower[nx:], nv=nx, stacked=(upper, lower, G))


# -- 6. quadprog: equal-sided rows as equalities --------------------------------------------------------


def test_equal_sided_rows_go_to_qpsolvers_as_equalities():
    """300 feasible random problems: quadprog found no solution on 15 (rows with h_lower == h sent as
    two opposite inequalities); with them as equalities (as two inequalities again when that fails),
    on 2, both with more equalities than variables (dependent: quadprog needs them independent)."""
    if "quadprog" not in available_solvers():
        pytest.skip("quadprog not installed")
    rng = np.random.default_rng(0)
    quadprog, daqp = make_solver("quadprog"), make_solver("daqp")
    missed = []
    for trial in range(300):
        nx = int(rng.integers(2, 9))
        m, p = int(rng.integers(0, 8)), int(rng.integers(0, min(3, nx)))
        P = random_problem(rng, nx, m, p, semidef=trial % 5 == 0)
        result = quadprog.solve(P)
        if not result.found:
            missed.append((trial, p + int(P.equal_sided().sum()), nx))
            continue
        kkt = P.kkt_residuals(result.x, result.z, result.y, result.z_box)  # the multipliers folded back
        assert kkt["dual"] < 1e-6 and kkt["complementarity"] < 1e-6 and kkt["dual_sign"] < 1e-9, (trial, kkt)
        reference = daqp.solve(P)
        if reference.found:
            assert P.objective(result.x) == pytest.approx(P.objective(reference.x), rel=1e-8, abs=1e-8)
    assert len(missed) <= 2 and all(equalities > nx for _, equalities, nx in missed), missed


@pytest.mark.parametrize("name", [n for n in SOLVERS if n not in ("daqp", "osqp", "proxqp")])
def test_multipliers_of_equal_sided_rows_are_folded_back(name):
    """min 1/2 |x|^2 + c x with two rows h_lower == h (and one equality): the signed multipliers of the
    rows (their equalities') and of A x = b satisfy the KKT conditions of the two-sided problem."""
    H, c = np.eye(3), np.array([-1.0, -2.0, 0.5])
    G = np.array([[1.0, 1.0, 1.0], [1.0, -1.0, 0.0], [0.0, 1.0, 0.0]])
    P = QPProblem(H=H, c=c, G=G, h=np.array([0.5, 0.2, 5.0]), h_lower=np.array([0.5, 0.2, -np.inf]),
                  A=np.array([[0.0, 0.0, 1.0]]), b=np.array([-0.5]), lb=-np.ones(3) * 4, ub=np.ones(3) * 4, nv=3)
    result = make_solver(name).solve(P)
    assert result.found, result.raw_status
    kkt = P.kkt_residuals(result.x, result.z, result.y, result.z_box)
    assert kkt["primal"] < 1e-7 and kkt["dual"] < 1e-7, kkt
    assert result.y.shape == (1,) and result.z.shape == (3,) and abs(result.z[2]) < 1e-7


# -- 8. Options --------------------------------------------------------------------------------------------


def active_problem() -> QPProblem:
    # x* = (1, -0.34, -0.16): x0's upper bound and the row active (polishing makes it exact)
    return QPProblem(H=np.diag([1.0, 2.0, 3.0]), c=np.array([-3.0, 0.5, 0.3]), G=np.ones((1, 3)), h=np.array([0.5]),
                     A=np.zeros((0, 3)), b=np.zeros(0), lb=-np.ones(3), ub=np.ones(3), nv=3)


@pytest.mark.parametrize("name", ["osqp", "qpsolvers:osqp"])
def test_osqp_polish_false_is_honoured(name):
    """``polish`` (OSQP's deprecated name of ``polishing``) was passed on while the adapter's own
    ``polishing=True`` still ran the polished second solve."""
    P = active_problem()
    off = make_solver(name, polish=False).solve(P)
    reference = make_solver(name, polishing=False).solve(P)
    polished = make_solver(name).solve(P)
    assert off.found and polished.found
    np.testing.assert_array_equal(off.x, reference.x)
    assert np.abs(polished.x - [1.0, -0.34, -0.16]).max() < 1e-13 < np.abs(off.x - [1.0, -0.34, -0.16]).max()


@pytest.mark.parametrize("name", ["osqp", "qpsolvers:osqp", "proxqp", "clarabel", "piqp", "highs", "quadprog",
                                  "qpsolvers:daqp"])
def test_an_unknown_option_name_is_refused_with_the_valid_names(name):
    """clarabel raised AttributeError and quadprog TypeError at the first solve, PIQP and HiGHS dropped
    the name silently, OSQP gave a numerical_error result at every solve, ProxQP a TypeError."""
    if name.split(":")[-1] not in available_solvers():
        pytest.skip(f"{name} not installed")
    with pytest.raises(UnknownOptionError, match="bogus") as info:
        make_solver(name, bogus=1)
    assert len(info.value.valid) >= 1 and "bogus" not in info.value.valid


@pytest.mark.parametrize(("name", "options"), [
    ("osqp", dict(polish=True, warm_start=False, rho=0.2)), ("qpsolvers:osqp", dict(raise_error=False)),
    ("proxqp", dict(eps_rel=1e-9)), ("clarabel", dict(max_iter=50)), ("piqp", dict(max_iter=50, backend="dense")),
    ("highs", dict(simplex_strategy=1, verbose=False)), ("quadprog", {}), ("qpsolvers:daqp", dict(iter_limit=100)),
])
def test_valid_options_are_accepted(name, options):
    if name.split(":")[-1] not in available_solvers():
        pytest.skip(f"{name} not installed")
    assert make_solver(name, **options).solve(active_problem()).found


def test_proxqp_settings_reach_proxsuite():
    P = active_problem()
    assert make_solver("proxqp", max_iter=1).solve(P).status == "iteration_limit"
    loose = ProxqpSolver(eps_abs=1e-7, eps_rel=1e-7).solve(P)
    assert loose.found and loose.iterations < make_solver("proxqp").solve(P).iterations


# -- 9. OSQP with nothing active ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["osqp", "qpsolvers:osqp"])
def test_osqp_minimum_norm_command_with_nothing_active(panda, name):
    """damping = 0, 4 points, no limit active: the command is -lambda J^+ e to 1e-8 (1.45e-7 at OSQP's
    former tolerance of 1e-9: an unpolished solution is as accurate as ADMM's tolerance)."""
    q = panda.q_home.copy()
    q[6] += 0.5
    wP = transform_points(panda.fMc(panda.q_home), SQUARE)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(panda.fMc(q)), wP)), qs.ImagePoint.from_points(SQUARE))
    law = qs.QPLaw(gain=0.5, dt=0.02, solver=name, damping=0.0,
                   limits=[qs.JointPositionLimit(panda), qs.JointVelocityLimit(panda)])
    step = law.step(task, panda, q)
    assert step.status == "optimal" and step.active == []
    J, e = step.context.task_jacobian, step.context.error
    np.testing.assert_allclose(step.q_dot, -0.5 * np.linalg.pinv(J, rcond=1e-6) @ e, atol=1e-8, rtol=0)


# -- Kernels -----------------------------------------------------------------------------------------------


def test_new_kernels_compiled_equal_plain():
    rng = np.random.default_rng(5)
    for source, upper, lower in ((rng.normal(size=8), rng.normal(size=5), rng.normal(size=5)),
                                 (np.r_[rng.normal(size=2), np.inf, rng.normal(size=5)], np.zeros(5), np.zeros(5)),
                                 (rng.normal(size=8), np.r_[np.zeros(4), np.nan], np.zeros(5))):
        outs = [np.zeros(8), np.zeros(8)]
        codes = [kernel(source, out, upper, lower) for kernel, out in zip((_copy_checked, _copy_checked.py_func), outs)]
        assert codes[0] == codes[1] and np.array_equal(outs[0], outs[1]) and np.array_equal(outs[0], source)
    assert _copy_checked(np.r_[np.nan, np.zeros(4)], np.zeros(5), np.zeros(3), np.zeros(3)) == _NON_FINITE_X
    assert _copy_checked(np.zeros(5), np.zeros(5), np.zeros(3), np.r_[0.0, np.nan, 0.0]) == _NAN_SIDE
    for arr in (rng.normal(size=6), np.r_[rng.normal(size=3), np.nan], np.r_[np.inf, -np.inf]):
        assert _nan_entries(arr) == _nan_entries.py_func(arr) == bool(np.isnan(arr).any())
    H = rng.normal(size=(4, 4))
    assert _cost_defects(H) == pytest.approx(_cost_defects.py_func(H))
    assert _cost_defects(H)[2] == H.diagonal().min()


def test_osqp_form_shares_the_owners_rows():
    P = random_problem(np.random.default_rng(2), 4, 3, 1)
    rows, lower, upper = osqp_form(P)
    np.testing.assert_array_equal(rows, np.vstack([P.G, P.A]))
    assert lower.shape == upper.shape == (3 + 1 + 4,)
    assert isinstance(OsqpSolver().solve(P).x, np.ndarray)
    assert QpsolversSolver("osqp").solve(P).found
