"""A solver's answer is checked before the law commands it (the qpsolvers adapter refuses a "found"
solution whose KKT residuals say it is not optimal), and the OSQP adapter polishes without printing."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import qpsolvers

import qpservo as qs
from qpservo.bench.step import scene
from qpservo.features.projection import transform_points
from qpservo.qp import QPProblem, available_solvers, make_solver
from qpservo.qp.solvers import qpsolvers_solver as adapter
from qpservo.qp.solvers.osqp_solver import OsqpSolver, _has_active_set
from qpservo.qp.solvers.qpsolvers_solver import OPTIMALITY_TOLERANCE, QpsolversSolver
from qpservo.spatial import inverse

#: The state of the user's report: HiGHS (highspy 1.13) said "optimal" with every joint at its
#: velocity limit (objective 21.98 where the optimum is -0.00057).
REPORTED_Q = np.array([-0.94073390054497, -0.99986075390460, 0.51971124730835, -2.31613756286607,
                       0.44643611392775, 1.40357332773711, 0.21813794144096])
#: Every backend that goes through the qpsolvers adapter (the installed ones, and the forced generic
#: path of those with a direct adapter).
GENERIC = [n for n in ("clarabel", "piqp", "quadprog", "highs") if n in available_solvers()] + [
    f"qpsolvers:{n}" for n in ("daqp", "osqp", "proxqp") if n in available_solvers()]


def reported_state():
    """``(robot, task, limits)`` of the report: 4 points fixed in the world, seen from REPORTED_Q."""
    robot, _, q0, cP, desired = scene(4)
    wP = transform_points(robot.fMc(q0), cP)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(REPORTED_Q)), wP)), desired)
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
              qs.FieldOfViewLimit(qs.PinholeCamera(), margin=5.0)]
    return robot, task, limits


@pytest.fixture(scope="module")
def reported():
    robot, task, limits = reported_state()
    step = qs.QPLaw(gain=4.0, dt=0.02, solver="daqp", limits=limits).step(task, robot, REPORTED_Q)
    assert step.status == "optimal"
    return robot, task, step


def objective(P: QPProblem, x) -> float:
    return float(0.5 * x @ P.H @ x + P.c @ x)


# -- the qpsolvers adapter's optimality check ------------------------------------------------------


def test_the_reported_problem_is_never_answered_with_a_worse_point(reported):
    """Reference backends agree on the optimum; HiGHS either finds it too or says it did not (status
    numerical_error, "inaccurate" with its residuals): never a found point above the optimum."""
    _, _, step = reported
    P = step.problem
    best = objective(P, make_solver("daqp").solve(P).x)
    for name in ("quadprog", "clarabel"):
        result = make_solver(name).solve(P)
        assert result.found and objective(P, result.x) == pytest.approx(best, abs=1e-9)
    if "highs" not in available_solvers():
        pytest.skip("highs not installed")
    result = make_solver("highs").solve(P)
    if result.found:
        assert objective(P, result.x) == pytest.approx(best, abs=1e-9)
    else:
        assert result.x is None and result.status == "numerical_error", result
        assert result.raw_status.startswith("highs: inaccurate: reported optimal")
        assert "dual" in result.raw_status and "duality gap" in result.raw_status


def test_the_reported_step_with_highs_commands_the_optimum(reported):
    """The user's step itself: with HiGHS the law commands what DAQP commands (found at once, or after
    the relaxed retry; this hard problem's limits are not active at its optimum), not the box's corner."""
    if "highs" not in available_solvers():
        pytest.skip("highs not installed")
    robot, _, reference = reported
    _, task, limits = reported_state()
    step = qs.QPLaw(gain=4.0, dt=0.02, solver="highs", limits=limits).step(task, robot, REPORTED_Q)
    assert step.status in ("optimal", "relaxed")
    np.testing.assert_allclose(step.q_dot, reference.q_dot, atol=1e-6)
    assert np.abs(step.q_dot).max() < 0.5 * robot.v_max.min()  # far from every velocity limit


def small_problem():
    """min 1/2 |x|^2 + (-3, 0.5, 0) x s.t. x0 + x1 + x2 <= 2, -1 <= x <= 1: x* = (1, -0.5, 0), the
    upper bound of x0 active (multiplier 2)."""
    return QPProblem(H=np.eye(3), c=np.array([-3.0, 0.5, 0.0]), G=np.ones((1, 3)), h=np.array([2.0]),
                     A=np.zeros((0, 3)), b=np.zeros(0), lb=-np.ones(3), ub=np.ones(3), nv=3)


def forged(monkeypatch, x, z, z_box):
    """Make qpsolvers' backend answer (x, z, z_box), reported found, to every solve."""

    def solve_problem(problem, solver=None, **options):
        sol = qpsolvers.Solution(problem)
        sol.found, sol.x, sol.z, sol.y, sol.z_box = True, np.asarray(x, float), z, None, z_box
        return sol

    monkeypatch.setattr(adapter.qpsolvers, "solve_problem", solve_problem)


def test_a_feasible_point_reported_optimal_is_refused(monkeypatch):
    """A feasible point that is not the optimum, with zero multipliers (what a backend stopping early
    could return as "optimal"): stationarity fails, the result is not found and says why."""
    P = small_problem()
    forged(monkeypatch, [0.2, 0.0, 0.0], np.zeros(1), np.zeros(3))
    result = QpsolversSolver("quadprog").solve(P)
    assert not result.found and result.x is None
    assert result.status == "numerical_error"
    assert result.raw_status.startswith("quadprog: inaccurate: reported optimal, but its scaled KKT residuals")
    assert "dual 7.0e-01" in result.raw_status  # |x + c| = 2.8 over 1 + max(|x|, |c|) = 4
    unchecked = QpsolversSolver("quadprog", optimality_tolerance=None).solve(P)
    assert unchecked.found and unchecked.status == "optimal"  # the check off: only the constraints count


def test_the_optimum_with_its_multipliers_passes(monkeypatch):
    P = small_problem()
    forged(monkeypatch, [1.0, -0.5, 0.0], np.zeros(1), np.array([2.0, 0.0, 0.0]))
    result = QpsolversSolver("quadprog").solve(P)
    assert result.found and result.status == "optimal"
    np.testing.assert_allclose(result.x, [1.0, -0.5, 0.0])


def test_missing_multipliers_cannot_certify_a_point(monkeypatch):
    P = small_problem()
    forged(monkeypatch, [1.0, -0.5, 0.0], None, np.array([2.0, 0.0, 0.0]))
    result = QpsolversSolver("quadprog").solve(P)
    assert not result.found and result.status == "numerical_error"
    assert "no multipliers" in result.raw_status


def test_the_residuals_are_scaled_by_the_problems_units():
    """A wrong point reads alike whatever the objective's units (the law's costs range from 1e-3 to
    1e4): the scaled residuals of the problem with its cost times 1e4 and times 1e6 agree, where
    qpsolvers' absolute ones are 100 times apart."""
    P = small_problem()
    x, z, z_box = np.array([0.2, 0.0, 0.0]), np.zeros(1), np.zeros(3)
    values, absolute = [], []
    for k in (1e4, 1e6):
        scaled = dataclasses.replace(P, H=k * P.H, c=k * P.c)
        sol = qpsolvers.Solution(qpsolvers.Problem(scaled.H, scaled.c, P.G, P.h, None, None, P.lb, P.ub))
        sol.found, sol.x, sol.z, sol.z_box = True, x, z, z_box
        values.append(scaled.scaled_residuals(x, z, None, z_box))
        absolute.append(sol.dual_residual())
        assert scaled.kkt_residuals(x, z, None, z_box)["dual"] == pytest.approx(sol.dual_residual(), rel=1e-12)
    assert absolute[1] == pytest.approx(100 * absolute[0])
    np.testing.assert_allclose(values[0], values[1], rtol=1e-3)
    assert values[0][1] == pytest.approx(2.8 / 3.0, rel=1e-3) and values[0][1] > OPTIMALITY_TOLERANCE


def test_scaled_residuals_are_qpsolvers_measures_on_the_two_sided_rows():
    """On a problem with rows bounded on both sides (one-sided for qpsolvers: twice as many rows), the
    residuals of a point with its folded multipliers equal qpsolvers' on the one-sided form: primal,
    dual and gap (scaled by the same terms' sizes, so compared unscaled through a zero-cost check)."""
    rng = np.random.default_rng(0)
    for _ in range(20):
        M = rng.standard_normal((4, 4))
        G = rng.standard_normal((3, 4))
        P = QPProblem(H=M @ M.T + np.eye(4), c=rng.standard_normal(4), G=G, h=np.array([1.0, np.inf, 0.5]),
                      h_lower=np.array([-1.0, -0.3, -np.inf]), A=np.zeros((0, 4)), b=np.zeros(0),
                      lb=np.full(4, -2.0), ub=np.array([2.0, np.inf, 2.0, 2.0]), nv=4)
        x, z, z_box = rng.standard_normal(4), rng.standard_normal(3), rng.standard_normal(4)
        z[1], z[2] = -abs(z[1]), abs(z[2])  # rows with one side: a multiplier on that side
        z_box[1] = -abs(z_box[1])
        G1, h1 = P.one_sided()
        up, low = np.isfinite(P.h), np.isfinite(P.h_lower)
        z1 = np.concatenate([np.maximum(z, 0.0)[up], np.maximum(-z, 0.0)[low]])
        sol = qpsolvers.Solution(qpsolvers.Problem(P.H, P.c, G1, h1, None, None, P.lb, P.ub))
        sol.found, sol.x, sol.z, sol.z_box = True, x, z1, z_box
        kkt = P.kkt_residuals(x, z, None, z_box)
        assert kkt["primal"] == pytest.approx(sol.primal_residual(), rel=1e-12)
        assert kkt["dual"] == pytest.approx(sol.dual_residual(), rel=1e-12)
        primal, dual, gap = P.scaled_residuals(x, z, None, z_box)
        Hx = P.H @ x
        terms = [x @ Hx, P.c @ x, P.h[up] @ np.maximum(z, 0.0)[up], P.h_lower[low] @ np.minimum(z, 0.0)[low],
                 P.ub[np.isfinite(P.ub)] @ np.maximum(z_box, 0.0)[np.isfinite(P.ub)], P.lb @ np.minimum(z_box, 0.0)]
        assert gap * (1.0 + max(abs(t) for t in terms)) == pytest.approx(sol.duality_gap(), rel=1e-9, abs=1e-12)
    assert np.isinf(P.scaled_residuals(x, None, None, z_box)[1])  # rows without multipliers: unchecked


def law_states():
    """Panda states with and without active limits: joint 7 turned 0.5 rad from the goal (nothing
    active), the points near the right border with their goal far beyond it (field of view active),
    the first state with a high gain (joint velocity box active)."""
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    wP = transform_points(robot.fMc(robot.q_home), cP)
    states = []
    for turn, seen_shift, goal_shift, gain in ((0.5, 0.0, 0.0, 0.5), (0.0, 0.27, 0.8, 2.0), (0.5, 0.0, 0.0, 30.0)):
        q = robot.q_home.copy()
        q[6] += turn
        seen = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
        goal = qs.ImagePoint.from_points(cP)
        task = qs.VisualTask()
        task.add(qs.ImagePoint(seen.x + seen_shift, seen.y, seen.Z), qs.ImagePoint(goal.x + goal_shift, goal.y, goal.Z))
        states.append((robot, camera, q, task, gain))
    return states


@pytest.mark.parametrize("name", GENERIC)
def test_good_backends_pass_the_check_on_the_laws_problems(name, monkeypatch):
    """Every backend through the qpsolvers adapter answers the law's hard and soft problems found,
    with scaled residuals well inside the tolerance. HiGHS only the hard ones: on soft problems (slack
    weight 1e4) its x can be right to 1e-7 while its multipliers are off by 0.05, which the check
    refuses (nothing certifies that x)."""
    captured = []
    solve = qpsolvers.solve_problem

    def capture(*args, **kwargs):
        captured.append(solve(*args, **kwargs))
        return captured[-1]

    monkeypatch.setattr(adapter.qpsolvers, "solve_problem", capture)
    for robot, camera, q, task, gain in law_states():
        for soft in (False,) if name == "highs" else (False, True):
            limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                      qs.FieldOfViewLimit(camera, margin=20.0, soft=soft)]
            P = qs.QPLaw(gain=gain, dt=0.02, solver="daqp", limits=limits).step(task, robot, q).problem
            result = make_solver(name).solve(P)
            assert result.found, (name, soft, result)
            assert max(P.scaled_residuals(result.x, result.z, result.y, result.z_box)) < 0.1 * OPTIMALITY_TOLERANCE
            kkt, sol = P.kkt_residuals(result.x, result.z, result.y, result.z_box), captured[-1]
            assert kkt["dual"] == pytest.approx(sol.dual_residual(), rel=1e-6, abs=1e-12)  # qpsolvers' measure
            reference = make_solver("daqp").solve(P).x
            assert objective(P, result.x) == pytest.approx(objective(P, reference), rel=1e-7, abs=1e-9)


def test_the_law_states_include_active_limits():
    """law_states covers both cases (else the test above would check only unconstrained problems)."""
    actives = []
    for robot, camera, q, task, gain in law_states():
        limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                  qs.FieldOfViewLimit(camera, margin=20.0)]
        actives.append(qs.QPLaw(gain=gain, dt=0.02, solver="daqp", limits=limits).step(task, robot, q).active)
    assert actives[0] == [] and all(actives[1:]), actives


# -- OSQP: polished, quietly -------------------------------------------------------------------------


@pytest.mark.parametrize("solver", ["osqp", "qpsolvers:osqp"])
def test_osqp_law_steps_print_nothing(capfd, solver):
    """A few QPLaw steps with OSQP (its adapter, or through qpsolvers), with and without an active set,
    print nothing (OSQP 1.1's C polish routine prints "Polishing not needed ..." whenever it polishes a
    solution with no active set; captured at the file-descriptor level and through sys.stdout alike)."""
    capfd.readouterr()
    for robot, camera, q, task, gain in law_states():
        law = qs.QPLaw(gain=gain, dt=0.02, solver=solver,
                       limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                               qs.FieldOfViewLimit(camera, margin=20.0)])
        for _ in range(3):
            step = law.step(task, robot, q)
            assert step.status == "optimal"
    out, err = capfd.readouterr()
    assert out == "" and "Polishing" not in err


def test_osqp_polishes_a_solution_with_an_active_set():
    """Polished to the exact active-set solution (unpolished ADMM at 1e-9 is ~2e-10 off here)."""
    P = small_problem()
    P.H = np.diag([1.0, 2.0, 3.0])
    P.c = np.array([-3.0, 0.5, 0.3])
    P.h = np.array([0.5])  # x* = (1, -0.34, -0.16): x0's upper bound and the row active
    for solver in (OsqpSolver(), QpsolversSolver("osqp")):
        result = solver.solve(P)
        assert result.found
        np.testing.assert_allclose(result.x, [1.0, -0.34, -0.16], atol=1e-13, rtol=0)
    unpolished = OsqpSolver(polishing=False).solve(P)
    assert unpolished.found and np.abs(unpolished.x - [1.0, -0.34, -0.16]).max() > 1e-13


def test_osqp_active_set_rule():
    """OSQP's rule on ``[rows; I]``: ``rows`` the block of G and A (k, nx), then the bounds of x."""
    none, lower, upper = np.zeros((0, 2)), -np.ones(2), np.ones(2)  # bounds only
    assert not _has_active_set(none, lower, upper, np.array([0.1, -0.1]), np.zeros(2))
    assert _has_active_set(none, lower, upper, np.array([1.0, -0.1]), np.array([0.5, 0.0]))  # upper side
    assert _has_active_set(none, lower, upper, np.array([0.1, -1.0]), np.array([0.0, -0.5]))  # lower side
    assert _has_active_set(none, np.array([-1.0, 0.3]), np.array([1.0, 0.3]), np.array([0.1, 0.3]),
                           np.zeros(2))  # an equality row is always active
    row = np.array([[1.0, 1.0]])  # x0 + x1 <= 1, free bounds
    sides = (np.array([-np.inf, -np.inf, -np.inf]), np.array([1.0, np.inf, np.inf]))
    assert not _has_active_set(row, *sides, np.array([0.2, 0.3]), np.zeros(3))
    assert _has_active_set(row, *sides, np.array([0.5, 0.5]), np.array([0.5, 0.0, 0.0]))


def test_osqp_without_polishing_stays_quiet(capfd):
    capfd.readouterr()
    P = small_problem()
    P.c = np.array([-0.1, 0.1, 0.0])  # nothing active
    for polishing in (True, False):
        result = OsqpSolver(polishing=polishing).solve(P)
        assert result.found
        np.testing.assert_allclose(result.x, [0.1, -0.1, 0.0], atol=1e-8)
    assert capfd.readouterr().out == ""
