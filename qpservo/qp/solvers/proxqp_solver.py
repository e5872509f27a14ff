"""ProxQP (proxsuite dense, Bambade et al. 2022) with a persistent workspace: ``init`` once per problem
structure, then ``update`` + warm-started ``solve`` at every step (cold again after a failure)."""

from __future__ import annotations

import numpy as np
import proxsuite

from ...errors import UnknownOptionError
from ..problem import QPProblem
from .base import (
    BIG,
    SOLVER_FAILURES,
    Solver,
    SolverResult,
    checked_result,
    cost_scale,
    exception_result,
    refused_data,
)

_dense = proxsuite.proxqp.dense
_OUT = proxsuite.proxqp.QPSolverOutput
_SOLVED, _MAX_ITER = _OUT.PROXQP_SOLVED, _OUT.PROXQP_MAX_ITER_REACHED
#: ProxQP output -> normalized status ("closest primal feasible": the rows were inconsistent).
_STATUS = {_OUT.PROXQP_SOLVED: "optimal", _OUT.PROXQP_PRIMAL_INFEASIBLE: "infeasible",
           _OUT.PROXQP_SOLVED_CLOSEST_PRIMAL_FEASIBLE: "infeasible",
           _OUT.PROXQP_MAX_ITER_REACHED: "iteration_limit", _OUT.PROXQP_DUAL_INFEASIBLE: "numerical_error"}


#: The setting names of proxsuite's ``Settings`` a :class:`ProxqpSolver` accepts.
SETTINGS = tuple(sorted(a for a in dir(_dense.QP(1, 0, 0, True).settings) if not a.startswith("_")))


class ProxqpSolver(Solver):
    """proxsuite ``proxqp.dense.QP`` with two-sided rows ``l <= C x <= u`` and box constraints.

    A solve that does not end SOLVED is solved again on a fresh workspace (cold) before the failure is
    reported: warm-started from the previous problem's result, ProxQP called 59 of 300 feasible random
    problems of one structure infeasible, a fresh workspace none. A relaxed problem (slack variables)
    that still stops at the iteration limit is solved once more, cold, on its cost scaled by
    :func:`~.base.cost_scale` (the multipliers scaled back): its dual residual's absolute tolerance is
    then ``eps_abs / scale`` in the problem's units. Crossed sides (``lb > ub``, ``h_lower > h``) are
    ``"infeasible"`` without a solve, NaN data ``"non_finite"`` (:func:`~.base.refused_data`).

    Args:
        eps_abs: absolute tolerance (default 1e-13: the 1e-8 equivalence with the classic law needs it).
        max_iter: iteration limit.
        **settings: other proxsuite settings by name (:data:`SETTINGS`: ``eps_rel``, ...).

    Raises:
        UnknownOptionError: a setting name proxsuite does not have.
    """

    name = "proxqp"

    def __init__(self, eps_abs: float = 1e-13, max_iter: int = 1000, **settings):
        for key in settings:
            if key not in SETTINGS:
                raise UnknownOptionError("ProxQP setting", key, SETTINGS)
        self.eps_abs = eps_abs
        self.max_iter = max_iter
        self.settings = {"eps_rel": 0.0, "verbose": False, **settings}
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

    def _setup(self, structure, H, c, data):
        """A fresh workspace for ``structure`` (nx, m, p) initialised on the data (no warm start)."""
        nx, m, p = structure
        qp = _dense.QP(nx, p, m, True)
        qp.settings.eps_abs = self.eps_abs
        qp.settings.max_iter = self.max_iter
        for key, value in self.settings.items():
            setattr(qp.settings, key, value)
        if "initial_guess" not in self.settings:
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        qp.init(H, c, *data)
        self._qp, self._structure = qp, structure
        return qp

    def solve(self, problem: QPProblem) -> SolverResult:
        refused = refused_data(problem, "ProxQP")  # crossed sides: ProxQP iterates to its limit on them
        if refused is not None:
            return refused
        structure = problem.structure()
        m = structure[1]
        data = self._data(problem)
        scale = 1.0
        try:
            qp, iterations = None, 0
            if self._structure == structure:  # warm-started from the previous result
                qp = self._qp
                qp.update(problem.H, problem.c, *data)
                qp.solve()
                iterations = int(qp.results.info.iter)
            if qp is None or qp.results.info.status != _SOLVED:  # cold: the warm start may be what failed
                qp = self._setup(structure, problem.H, problem.c, data)
                qp.solve()
                iterations += int(qp.results.info.iter)
            retry = cost_scale(problem) if qp.results.info.status == _MAX_ITER else 1.0
            if retry != 1.0:  # a relaxed problem
                scale = retry
                qp = self._setup(structure, problem.H * scale, problem.c * scale, data)
                qp.solve()
                iterations += int(qp.results.info.iter)
                self._structure = None  # (its multipliers are the scaled cost's: no warm start from them)
        except SOLVER_FAILURES as exc:
            self.reset()
            return exception_result(exc)
        r = qp.results
        found = r.info.status == _SOLVED
        if not found:
            self.reset()  # do not warm start from a failed iterate
        z = np.asarray(r.z) / scale
        result = SolverResult(
            np.array(r.x) if found else None,
            found,
            _STATUS.get(r.info.status, "failed"),
            z=z[:m],
            y=np.asarray(r.y) / scale,
            z_box=z[m:],
            iterations=iterations,
            raw_status=str(r.info.status),
        )
        return checked_result(result, problem)
