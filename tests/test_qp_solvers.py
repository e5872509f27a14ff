"""Every installed QP solver on shared problem factories with known answers, checked by KKT residuals."""

from __future__ import annotations

import numpy as np
import pytest

from qpservo.errors import UnknownOptionError
from qpservo.qp import QPProblem, available_solvers, make_solver
from qpservo.qp.solvers import valid_solver_names
from qpservo.qp.solvers.base import SolverResult, checked_result

SOLVERS = list(available_solvers()) + [f"qpsolvers:{n}" for n in ("daqp", "proxqp", "osqp")]


def problem(H, c, G=None, h=None, A=None, b=None, lb=None, ub=None) -> QPProblem:
    H = np.asarray(H, float)
    n = H.shape[0]
    G = np.zeros((0, n)) if G is None else np.asarray(G, float)
    A = np.zeros((0, n)) if A is None else np.asarray(A, float)
    return QPProblem(
        H=H, c=np.asarray(c, float), G=G, h=np.zeros(0) if h is None else np.asarray(h, float),
        A=A, b=np.zeros(0) if b is None else np.asarray(b, float),
        lb=np.full(n, -np.inf) if lb is None else np.asarray(lb, float),
        ub=np.full(n, np.inf) if ub is None else np.asarray(ub, float), nv=n,
    )


def unconstrained():
    rng = np.random.default_rng(1)
    M = rng.standard_normal((5, 5))
    H = M @ M.T + np.eye(5)
    c = rng.standard_normal(5)
    return problem(H, c, lb=np.full(5, -1e3), ub=np.full(5, 1e3)), np.linalg.solve(H, -c)


def box_active():
    # min 1/2 |x|^2 + (-3, 0.5, 0) x s.t. -1 <= x <= 1  ->  x = (1, -0.5, 0), upper bound of x0 active
    return problem(np.eye(3), [-3.0, 0.5, 0.0], lb=-np.ones(3), ub=np.ones(3)), np.array([1.0, -0.5, 0.0])


def inequality_active():
    # min 1/2 |x - (1, 1)|^2 s.t. x0 + x1 <= 1  ->  x = (0.5, 0.5), multiplier 0.5
    return problem(np.eye(2), [-1.0, -1.0], G=[[1.0, 1.0]], h=[1.0], lb=[-5, -5], ub=[5, 5]), np.array([0.5, 0.5])


def equality_and_inequality():
    # min 1/2 |x|^2 - x2 s.t. x0 + x1 + x2 = 1, x2 <= 0.5  ->  x = (0.25, 0.25, 0.5)
    P = problem(np.eye(3), [0.0, 0.0, -1.0], G=[[0.0, 0.0, 1.0]], h=[0.5], A=[[1.0, 1.0, 1.0]], b=[1.0],
                lb=np.full(3, -10.0), ub=np.full(3, 10.0))
    return P, np.array([0.25, 0.25, 0.5])


FACTORIES = [unconstrained, box_active, inequality_active, equality_and_inequality]


@pytest.mark.parametrize("factory", FACTORIES, ids=lambda f: f.__name__)
@pytest.mark.parametrize("name", SOLVERS)
def test_known_answer_and_kkt(name, factory):
    P, x_star = factory()
    result = make_solver(name).solve(P)
    assert result.found, result.status
    np.testing.assert_allclose(result.x, x_star, atol=1e-6)
    kkt = P.kkt_residuals(result.x, result.z, result.y, result.z_box)
    assert kkt["primal"] < 1e-6
    assert kkt["dual"] < 1e-5, kkt
    assert kkt["complementarity"] < 1e-5, kkt
    assert kkt["dual_sign"] > -1e-6, kkt


@pytest.mark.parametrize("name", SOLVERS)
def test_persistent_solver_follows_new_data(name):
    """A persistent backend re-uses its setup but must follow every change of the numbers."""
    solver = make_solver(name)
    for target in (-3.0, 0.2, 4.0):
        P = problem(np.eye(3), [-target, 0.5, 0.0], G=[[1.0, 1.0, 1.0]], h=[2.0], lb=-np.ones(3), ub=np.ones(3))
        result = solver.solve(P)
        assert result.found
        expected = np.array([np.clip(target, -1, 1), -0.5, 0.0])
        np.testing.assert_allclose(result.x, expected, atol=1e-6)
    bigger, x_star = equality_and_inequality()  # new structure: set up again
    np.testing.assert_allclose(solver.solve(bigger).x, x_star, atol=1e-6)


@pytest.mark.parametrize("name", SOLVERS)
def test_infeasible_is_a_result_not_an_exception(name):
    # x0 <= -1 and x0 >= 1 (through G) with bounds: primal infeasible
    P = problem(np.eye(2), [0.0, 0.0], G=[[1.0, 0.0], [-1.0, 0.0]], h=[-1.0, -1.0], lb=[-5, -5], ub=[5, 5])
    result = make_solver(name).solve(P)
    assert not result.found
    assert result.x is None or not np.allclose(P.primal_residual(result.x), 0.0)


def test_unknown_solver_lists_the_valid_names():
    with pytest.raises(UnknownOptionError, match="nosuchsolver") as info:
        make_solver("nosuchsolver")
    for name in available_solvers():
        assert name in str(info.value)
    assert set(info.value.valid) == set(valid_solver_names())


def test_every_qpsolvers_backend_is_registered():
    import qpsolvers

    assert set(available_solvers()) == set(qpsolvers.available_solvers)


@pytest.mark.parametrize("name", [n for n in ("highs", "clarabel") if n in available_solvers()])
def test_a_backend_that_could_run_unbounded_has_a_time_limit(name):
    """HiGHS and Clarabel get a wall-clock limit (a hard problem cannot hang the control loop); a solve
    that hits it is a failed solve, which the law answers by relaxing or stopping safely."""
    from qpservo.qp.solvers.qpsolvers_solver import DEFAULT_OPTIONS, TIME_LIMIT, QpsolversSolver

    assert DEFAULT_OPTIONS[name]["time_limit"] == TIME_LIMIT > 0
    P, x_expected = equality_and_inequality()
    assert np.allclose(make_solver(name).solve(P).x, x_expected, atol=1e-6)
    late = QpsolversSolver(name, time_limit=1e-9).solve(P)
    assert not late.found and late.x is None


@pytest.mark.parametrize("factory", FACTORIES, ids=lambda f: f.__name__)
def test_a_solution_that_violates_its_constraints_is_refused(factory):
    """An "optimal" answer whose bounds, rows or equalities are violated beyond the tolerance (as some
    backends return) becomes a failed result that says by how much; the true optimum passes."""
    P, x_star = factory()
    assert checked_result(SolverResult(x_star.copy(), True, "optimal"), P).found
    x_bad = x_star + 0.1 * np.sign(x_star + 0.5)  # pushes an active side past its limit, or the equality
    if factory is unconstrained:
        x_bad = np.full(5, 2e3)  # the 1e3 box
    result = checked_result(SolverResult(x_bad, True, "optimal", raw_status="optimal"), P)
    assert not result.found and result.x is None and result.status == "numerical_error"
    assert "violates the constraints" in result.raw_status


def test_a_nonfinite_solution_is_refused():
    P, x_star = box_active()
    x = x_star.copy()
    x[1] = np.nan
    result = checked_result(SolverResult(x, True, "optimal"), P)
    assert not result.found and result.status == "non_finite"


def test_qpsolvers_proxqp_has_an_iteration_limit():
    """ProxQP has no wall-clock limit: through qpsolvers it gets an iteration limit (proxsuite's default
    of 10,000 iterations took 18 s on one relaxed law problem); a solve that reaches it is not found."""
    from qpservo.qp.solvers.qpsolvers_solver import (
        DEFAULT_OPTIONS,
        PROXQP_MAX_ITER,
        QpsolversSolver,
    )

    assert DEFAULT_OPTIONS["proxqp"]["max_iter"] == PROXQP_MAX_ITER < 10_000
    P, x_expected = equality_and_inequality()
    assert np.allclose(make_solver("qpsolvers:proxqp").solve(P).x, x_expected, atol=1e-6)
    stopped = QpsolversSolver("proxqp", max_iter=1).solve(P)
    assert not stopped.found and stopped.x is None
