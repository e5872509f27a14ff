"""ProxQP (proxsuite dense, Bambade et al. 2022) with a persistent workspace: ``init`` once per problem
structure, then ``update`` + warm-started ``solve`` at every step."""

from __future__ import annotations

import numpy as np
import proxsuite

from ..problem import QPProblem
from .base import BIG, SOLVER_FAILURES, Solver, SolverResult, checked_result, exception_result

_dense = proxsuite.proxqp.dense
_OUT = proxsuite.proxqp.QPSolverOutput
_SOLVED = _OUT.PROXQP_SOLVED
#: ProxQP output -> normalized status ("closest primal feasible": the rows were inconsistent).
_STATUS = {_OUT.PROXQP_SOLVED: "optimal", _OUT.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
           _OUT.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
           _OUT.PROXQP_MAX_ITER_REACHED: "iteration_limit", _OUT.PROXQP_DUAL_INFEASIBLE: "numerical_error"}


class ProxqpSolver(Solver):
    """proxsuite ``proxqp.dense.QP`` with two-sided rows ``l <= C x <= u`` and box constraints.

    Args:
        eps_abs: absolute tolerance (default 1e-13: the 1e-8 equivalence with the classic law needs it).
        max_iter: iteration limit.
    """

    name = "proxqp"

    def __init__(self, eps_abs: float = 1e-13, max_iter: int = 1000):
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self._qp = None
        self._structure = None

    def reset(self) -> None:
        self._qp = None
        self._structure = None

    def _data(self, problem: QPProblem):
        p, m = problem.A.shape[0], problem.G.shape[0]
        A = problem.A if p else None
        b = problem.b if p else None
        C = problem.G if m else None
        lo = np.clip(problem.h_lower, -BIG, BIG) if m else None
        up = np.clip(problem.h, -BIG, BIG) if m else None
        return A, b, C, lo, up, np.clip(problem.lb, -BIG, BIG), np.clip(problem.ub, -BIG, BIG)

    def solve(self, problem: QPProblem) -> SolverResult:
        nx, m, p = problem.structure()
        A, b, C, lo, up, lb, ub = self._data(problem)
        try:
            if self._structure != (nx, m, p):
                qp = _dense.QP(nx, p, m, True)
                qp.settings.eps_abs = self.eps_abs
                qp.settings.eps_rel = 0.0
                qp.settings.max_iter = self.max_iter
                qp.settings.verbose = False
                qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
                qp.init(problem.H, problem.c, A, b, C, lo, up, lb, ub)
                self._qp, self._structure = qp, (nx, m, p)
            else:
                qp = self._qp
                qp.update(problem.H, problem.c, A, b, C, lo, up, lb, ub)
            qp.solve()
        except SOLVER_FAILURES as exc:
            self.reset()
            return exception_result(exc)
        r = qp.results
        found = r.info.status == _SOLVED
        if not found:
            self.reset()  # do not warm start from a failed iterate
        z = np.asarray(r.z)
        result = SolverResult(
            np.array(r.x) if found else None,
            found,
            _STATUS.get(r.info.status, "failed"),
            z=z[:m].copy(),
            y=np.array(r.y),
            z_box=z[m:].copy(),
            iterations=int(r.info.iter),
            raw_status=str(r.info.status),
        )
        return checked_result(result, problem)
