"""OSQP (ADMM, Stellato et al. 2020) with a persistent workspace: ``setup`` once per problem structure,
then ``update`` of the numerical values (dense sparsity pattern, so the structure never changes) and a
warm-started ``solve``, polished when the solution has an active set.

Quiet polishing: OSQP 1.x prints "Polishing not needed - no active set detected at optimal point" to
stdout, whatever ``verbose`` says, on every polished solve whose active set is empty (most servo steps:
no limit reached), and no setting turns the line off. With ``polishing`` on (the default) the adapter
therefore solves with OSQP's polishing off and, only when that solution has an active row by OSQP's own
rule (lower side active if ``z - l < -y``, upper if ``u - z < y``, every ``l == u`` row), solves again,
warm-started, with polishing on (an empty active set is exactly where polishing changes nothing). OSQP
applies that rule to its scaled data, this adapter to the unscaled data: a row on the edge of being
active could be judged differently and the polished solve then print the line once. On the law's
problems this prints nothing and is as accurate as polishing every solve (measured on 2806
problems of the scenarios and of random states: a third of them solved twice, relative objective gap to
DAQP at most 3e-11 either way, the median solve 5 to 20 % slower over runs on a shared machine).
"""

from __future__ import annotations

import numpy as np
import osqp
import scipy.sparse as sp

from ..problem import QPProblem
from .base import SOLVER_FAILURES, Solver, SolverResult, checked_result, exception_result

#: OSQP raises its own exception on data it refuses (e.g. a lower bound above its upper bound).
_FAILURES = (*SOLVER_FAILURES, getattr(osqp, "OSQPException", RuntimeError))

#: OSQP ``status_val`` -> normalized status (1 solved, 2 solved inaccurate, 3/4 primal infeasible,
#: 5/6 dual infeasible, 7 maximum iterations, 8 time limit, 9 non-convex, 10 interrupted, 11 unsolved).
_STATUS = {1: "optimal", 2: "optimal", 3: "infeasible", 4: "infeasible", 5: "numerical_error",
           6: "numerical_error", 7: "iteration_limit", 8: "iteration_limit", 9: "numerical_error"}


def _dense_csc(M: np.ndarray) -> sp.csc_matrix:
    """CSC matrix holding every entry of M (zeros included), so updates keep the pattern."""
    rows, cols = M.shape
    indptr = np.arange(0, rows * cols + 1, rows)
    indices = np.tile(np.arange(rows), cols)
    return sp.csc_matrix((M.T.ravel().copy(), indices, indptr), shape=M.shape)


def osqp_form(problem: QPProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OSQP's form of a problem: ``(M (m + p + nx, nx), lower, upper (m + p + nx,))`` with
    ``lower <= M x <= upper``, ``M = [G; A; I]`` and the sides ``(h_lower, b, lb)``, ``(h, b, ub)``."""
    M = np.vstack([problem.G, problem.A, np.eye(problem.nx)])
    return (M, np.concatenate([problem.h_lower, problem.b, problem.lb]),
            np.concatenate([problem.h, problem.b, problem.ub]))


def _has_active_set(rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray,
                    y: np.ndarray) -> bool:
    """Whether OSQP's polish would find an active row at ``(x, y)`` (its rule, on the unscaled data):
    ``z - l < -y`` or ``u - z < y`` with ``z = rows x``, or ``l == u``."""
    z = rows @ x
    return bool(np.any((z - lower < -y) | (upper - z < y) | (lower == upper)))


class OsqpSolver(Solver):
    """OSQP backend; constraints stacked as ``l <= [G; A_eq; I] x <= u``.

    Args:
        **settings: OSQP settings (defaults: eps_abs = eps_rel = 1e-9, polishing, max_iter 20000,
            verbose off, warm start). ``polishing=True`` polishes the solutions that have an active set
            (module docstring); ``False`` never polishes.
    """

    name = "osqp"

    def __init__(self, **settings):
        self.settings = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000,
                         "verbose": False, "warm_starting": True, **settings}
        self._solver = None
        self._structure = None

    def reset(self) -> None:
        self._solver = None
        self._structure = None

    def _result(self, res, m: int, p: int, problem: QPProblem) -> SolverResult:
        status = _STATUS.get(int(res.info.status_val), "failed")
        found = status == "optimal"  # solved, solved inaccurate
        if not found:
            self.reset()
        y = np.asarray(res.y)
        result = SolverResult(
            np.array(res.x) if found else None,
            found,
            status,
            z=y[:m].copy(),
            y=y[m : m + p].copy(),
            z_box=y[m + p :].copy(),
            iterations=int(res.info.iter),
            raw_status=str(res.info.status),
        )
        return checked_result(result, problem)

    def solve(self, problem: QPProblem) -> SolverResult:
        nx, m, p = problem.structure()
        M, lower, upper = osqp_form(problem)
        crossed = lower > upper
        if crossed.any():  # OSQP refuses such data at setup: the constraints are inconsistent
            i = int(np.flatnonzero(crossed)[0])
            where = f"row {i}" if i < m else f"equality {i - m}" if i < m + p else f"bound of x[{i - m - p}]"
            return SolverResult(None, False, "infeasible", raw_status=f"lower side above upper side at "
                                f"{where} ({lower[i]:.6g} > {upper[i]:.6g}), not sent to OSQP")
        iu = np.triu_indices(nx)
        try:
            if self._structure != (nx, m, p):
                solver = osqp.OSQP(raise_error=False)
                P = sp.csc_matrix(np.triu(problem.H + 1e-14))  # pattern: full upper triangle
                # OSQP's own polishing stays off but for the second solve below (quiet polishing)
                solver.setup(P=P, q=problem.c, A=_dense_csc(M), l=lower, u=upper,
                             **{**self.settings, "polishing": False})
                self._solver, self._structure = solver, (nx, m, p)
                self._triu_order = np.lexsort((iu[0], iu[1]))  # CSC order of the upper triangle
                self._iu = iu
            else:
                Px = problem.H[self._iu][self._triu_order]
                self._solver.update(Px=Px, q=problem.c, Ax=M.T.ravel(), l=lower, u=upper)
            res = self._solver.solve(raise_error=False)
        except _FAILURES as exc:
            self.reset()
            return exception_result(exc)
        result = self._result(res, m, p, problem)
        if not (result.found and self.settings["polishing"]
                and _has_active_set(M, lower, upper, result.x, np.asarray(res.y))):
            return result
        solver = self._solver
        try:  # warm-started at the solution: ADMM stops at its first termination check, then polishes
            solver.update_settings(polishing=True)
            polished = self._result(solver.solve(raise_error=False), m, p, problem)
            solver.update_settings(polishing=False)
        except _FAILURES:
            self.reset()
            return result
        if not polished.found:
            return result
        polished.iterations += result.iterations  # both solves' ADMM iterations
        return polished
