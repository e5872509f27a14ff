"""Generic adapter over ``qpsolvers.solve_problem`` (any backend qpsolvers knows, chosen by name).

A backend's "found" is not taken on trust: the adapter checks the answer's primal residual, dual
residual and duality gap (qpsolvers' measures), each scaled by the size of the terms it sums
(:meth:`QPProblem.scaled_residuals <qpservo.qp.problem.QPProblem.scaled_residuals>`, on the multipliers
folded back onto the two-sided rows), against :data:`OPTIMALITY_TOLERANCE`. HiGHS's
QP solver (highspy 1.13) was seen reporting "optimal" with every joint at its velocity limit (objective
21.98 where the optimum is -0.00057): its active-set iterations reach NaN (its log shows the objective
``-nan`` at the last iteration and a primal-dual objective error of 0.98) and it still returns
kOptimal, whatever the options (defaults, ``qp_regularization_value``, ``time_limit``, presolve off)
and whether the rows go in one-sided or two-sided; a bug of HiGHS, not of the conversion here.
"""

from __future__ import annotations

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ..problem import QPProblem
from .base import SOLVER_FAILURES, Solver, SolverResult, checked_result, exception_result
from .osqp_solver import _has_active_set, osqp_form

#: Wall-clock limit [s] of the backends that have one and could otherwise run unbounded on a hard
#: problem (HiGHS's QP solver was seen running for minutes on one random state of the property tests):
#: a solve that hits it is a failed solve, so the law relaxes or stops safely instead of hanging.
TIME_LIMIT = 1.0

#: Backend options (tolerances tight enough for the 1e-8 equivalence with the classic law).
DEFAULT_OPTIONS: dict[str, dict] = {
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "time_limit": TIME_LIMIT},
    "piqp": {"eps_abs": 1e-11, "eps_rel": 1e-11},
    "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000},
    "highs": {"qp_regularization_value": 1e-12, "time_limit": TIME_LIMIT},
    "quadprog": {},
    "daqp": {},
}

#: Largest scaled residual (:meth:`~qpservo.qp.problem.QPProblem.scaled_residuals`) of a solution reported as found. On 2806
#: problems of the law (the scenarios' closed loops and random states, hard and soft), every answer of
#: clarabel, daqp, osqp, piqp, proxqp and quadprog stayed below 1.1e-8 (the worst: OSQP's), HiGHS's
#: right answers below 8.4e-9, and HiGHS's 36 wrong "optimal" answers (objective 1.2e-3 to 22 above
#: the optimum, relative to 1 + |optimum|) were all above 1.1e-3. On 23 soft problems HiGHS's x was
#: right but its multipliers were not (residuals 6e-5 to 2e-2): refused too, nothing certifies that x.
OPTIMALITY_TOLERANCE = 1e-6


class QpsolversSolver(Solver):
    """Solve through qpsolvers (one Python conversion per call: the portable, slower path).

    A solution the backend reports as found comes back found (status ``"optimal"``) only when its
    constraints hold (:func:`~.base.checked_result`) and its scaled KKT residuals
    (:meth:`~qpservo.qp.problem.QPProblem.scaled_residuals`) are at most ``optimality_tolerance``; otherwise it comes back not
    found, status ``"numerical_error"``, with ``raw_status`` ``"<name>: inaccurate: ..."`` giving the
    three residuals, so that the law relaxes or stops safely. A backend that reports nothing found
    gives status ``"failed"`` (qpsolvers does not say why).

    Args:
        name: a name of ``qpsolvers.available_solvers``.
        optimality_tolerance: see above (default :data:`OPTIMALITY_TOLERANCE`); ``None`` skips the
            check (the constraints are still checked).
        **options: backend options passed to qpsolvers (defaults: :data:`DEFAULT_OPTIONS`).
    """

    def __init__(self, name: str, optimality_tolerance: float | None = OPTIMALITY_TOLERANCE, **options):
        self.name = name
        self.optimality_tolerance = None if optimality_tolerance is None else float(optimality_tolerance)
        self.options = {**DEFAULT_OPTIONS.get(name, {}), **options}

    def solve(self, problem: QPProblem) -> SolverResult:
        sparse = self.name in qpsolvers.sparse_solvers and self.name not in qpsolvers.dense_solvers
        conv = sp.csc_matrix if sparse else (lambda M: M)  # sparse-only backends want CSC input
        G, h = problem.one_sided()  # qpsolvers takes G x <= h only
        m, p_eq = G.shape[0], problem.A.shape[0]
        p = qpsolvers.Problem(
            conv(problem.H),
            problem.c,
            conv(G) if m else None,
            h if m else None,
            conv(problem.A) if p_eq else None,
            problem.b if p_eq else None,
            problem.lb,
            problem.ub,
        )
        try:
            sol, z = self._solve_problem(p, problem)
        except (qpsolvers.QPError, *SOLVER_FAILURES) as exc:
            return exception_result(exc)
        found = bool(sol.found) and sol.x is not None
        x = None if sol.x is None or not found else np.asarray(sol.x, dtype=float)
        # qpsolvers' Solution says whether a solution was found, not why not
        result = SolverResult(x, found, "optimal" if found else "failed", z, sol.y, sol.z_box,
                              raw_status=f"{self.name}: {'found' if found else 'not found'}")
        result = checked_result(result, problem)
        if result.found and self.optimality_tolerance is not None:
            self._check_optimality(result, problem)
        return result

    def _solve_problem(self, p: qpsolvers.Problem, problem: QPProblem):
        """``(qpsolvers.solve_problem's Solution, its multipliers z folded onto the two-sided rows)``;
        OSQP with ``polishing`` polishes quietly, as its own adapter (:mod:`~.osqp_solver`): a first
        solve without polishing, and only when its solution has an active row by OSQP's rule a second
        one, warm-started at it, with polishing (OSQP prints "Polishing not needed" on every polished
        solve without an active set)."""
        options = self.options
        if self.name != "osqp" or not options.get("polishing"):
            sol = qpsolvers.solve_problem(p, solver=self.name, **options)
            return sol, self._signed(problem, sol.z)
        sol = qpsolvers.solve_problem(p, solver="osqp", **{**options, "polishing": False})
        z = self._signed(problem, sol.z)
        if not sol.found or sol.x is None:
            return sol, z
        y = np.concatenate([np.zeros(problem.G.shape[0]) if z is None else z,
                            np.zeros(problem.A.shape[0]) if sol.y is None else sol.y,
                            np.zeros(problem.nx) if sol.z_box is None else sol.z_box])
        if not _has_active_set(*osqp_form(problem), np.asarray(sol.x, dtype=float), y):
            return sol, z
        polished = qpsolvers.solve_problem(p, solver="osqp", initvals=sol.x, **options)
        if polished.found and polished.x is not None:
            return polished, self._signed(problem, polished.z)
        return sol, z

    def _check_optimality(self, result: SolverResult, problem: QPProblem) -> None:
        """Turn a found result whose scaled KKT residuals exceed the tolerance into a failed one."""
        try:
            residuals = problem.scaled_residuals(result.x, result.z, result.y, result.z_box)
        except SOLVER_FAILURES as exc:  # mis-shaped multipliers: nothing certifies x
            residuals, why = (np.inf,) * 3, f"its residuals could not be computed ({type(exc).__name__}: {exc})"
        else:
            why = None
        if all(r <= self.optimality_tolerance for r in residuals):  # False on NaN
            return
        primal, dual, gap = residuals
        if why is None:
            why = (f"reported optimal, but its scaled KKT residuals are primal {primal:.1e}, dual {dual:.1e}, "
                   f"duality gap {gap:.1e} (tolerance {self.optimality_tolerance:.0e})")
            if not np.isfinite(dual) or not np.isfinite(gap):
                why += "; infinite where the backend returned no multipliers"
        result.found, result.x, result.status = False, None, "numerical_error"
        result.raw_status = f"{self.name}: inaccurate: {why}"

    @staticmethod
    def _signed(problem: QPProblem, z) -> np.ndarray | None:
        """Multipliers of the one-sided rows folded back onto the two-sided rows (upper - lower)."""
        if z is None:
            return None
        z = np.asarray(z, dtype=float)
        up, low = np.isfinite(problem.h), np.isfinite(problem.h_lower)
        signed = np.zeros(problem.G.shape[0])
        n_up = int(up.sum())
        signed[up] += z[:n_up]
        signed[low] -= z[n_up:]
        return signed
