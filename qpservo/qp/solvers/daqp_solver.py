"""DAQP called directly through its Python API (dual active set, Arnstrom et al. 2022).

``daqp.solve`` takes the two-sided rows and the bounds as one ``upper`` and one ``lower`` array, which
the assembly builds contiguously (:attr:`QPProblem.stacked`), so a step passes its arrays as they are.
``daqp.solve`` on dense arrays is faster than a persistent ``daqp.Model`` update for problems this
small (measured: ~9 vs ~11 us at n = 7, m = 16); the working set left in ``sense`` warm-starts the
next solve of the same structure.
"""

from __future__ import annotations

import daqp
import numpy as np

from ..._validation import all_finite
from ..problem import QPProblem
from .base import SOLVER_FAILURES, Solver, SolverResult, exception_result

#: DAQP exit flag -> (normalized status, DAQP's name of the flag).
_EXIT = {1: ("optimal", "optimal"), 2: ("optimal", "soft optimal"), -1: ("infeasible", "infeasible"),
         -2: ("numerical_error", "cycling"), -3: ("numerical_error", "unbounded"),
         -4: ("iteration_limit", "iteration limit"), -5: ("numerical_error", "nonconvex"),
         -6: ("numerical_error", "overdetermined initial active set")}


class DaqpSolver(Solver):
    """DAQP backend. Rows are ``[G; A_eq]`` (equalities as rows with equal sides); the first nx
    bounds are the variable bounds.

    Args:
        **settings: DAQP settings (``primal_tol``, ``iter_limit``, ...).
    """

    name = "daqp"

    def __init__(self, **settings):
        self.settings = settings
        self._structure = None

    def reset(self) -> None:
        self._structure = None

    def solve(self, problem: QPProblem) -> SolverResult:
        nx, m, p = structure = (problem.c.shape[0], problem.G.shape[0], problem.A.shape[0])
        if self._structure != structure:
            self._structure = structure
            self._sense = np.zeros(nx + m + p, dtype=np.int32)
            self._sense[nx + m :] = 5  # equality rows
        upper, lower = problem.stacked_bounds()
        A = problem.G
        if p:
            A = np.vstack([problem.G, problem.A])
            upper = np.concatenate([upper, problem.b])
            lower = np.concatenate([lower, problem.b])
        try:
            if self.settings:
                x, _, exitflag, info = daqp.solve(problem.H, problem.c, A, upper, lower, self._sense,
                                                  **self.settings)
            else:  # no keyword unpacking on the common path
                x, _, exitflag, info = daqp.solve(problem.H, problem.c, A, upper, lower, self._sense)
        except SOLVER_FAILURES as exc:
            self.reset()
            return exception_result(exc)
        status, raw = _EXIT.get(exitflag) or ("numerical_error", f"exitflag {exitflag}")
        found = exitflag >= 1
        if found and not all_finite(x):
            found, status, raw = False, "non_finite", f"{raw} (non-finite solution)"
        if not found:
            self.reset()  # no warm start from a failed working set
        lam = info["lam"]
        return SolverResult(x if found else None, found, status, z=lam[nx : nx + m], y=lam[nx + m :],
                            z_box=lam[:nx], iterations=int(info.get("iterations", -1)), raw_status=raw)
