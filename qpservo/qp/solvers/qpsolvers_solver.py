"""Generic adapter over ``qpsolvers.solve_problem`` (any backend qpsolvers knows, chosen by name)."""

from __future__ import annotations

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ..problem import QPProblem
from .base import SOLVER_FAILURES, Solver, SolverResult, checked_result, exception_result

#: Tolerances tight enough for the 1e-8 equivalence with the classic law.
#: Wall-clock limit [s] of the backends that have one and could otherwise run unbounded on a hard
#: problem (HiGHS's QP solver was seen running for minutes on one random state of the property tests):
#: a solve that hits it is a failed solve, so the law relaxes or stops safely instead of hanging.
TIME_LIMIT = 1.0

DEFAULT_OPTIONS: dict[str, dict] = {
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "time_limit": TIME_LIMIT},
    "piqp": {"eps_abs": 1e-11, "eps_rel": 1e-11},
    "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0},
    "osqp": {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000},
    "highs": {"qp_regularization_value": 1e-12, "time_limit": TIME_LIMIT},
    "quadprog": {},
    "daqp": {},
}


class QpsolversSolver(Solver):
    """Solve through qpsolvers (one Python conversion per call: the portable, slower path).

    Args:
        name: a name of ``qpsolvers.available_solvers``.
        **options: backend options passed to qpsolvers (defaults: :data:`DEFAULT_OPTIONS`).
    """

    def __init__(self, name: str, **options):
        self.name = name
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
            sol = qpsolvers.solve_problem(p, solver=self.name, **self.options)
        except (qpsolvers.QPError, *SOLVER_FAILURES) as exc:
            return exception_result(exc)
        found = bool(sol.found) and sol.x is not None
        x = None if sol.x is None or not found else np.asarray(sol.x, dtype=float)
        # qpsolvers' Solution says whether a solution was found, not why not
        result = SolverResult(x, found, "optimal" if found else "failed", self._signed(problem, sol.z),
                              sol.y, sol.z_box, raw_status=f"{self.name}: {'found' if found else 'not found'}")
        return checked_result(result, problem)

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
