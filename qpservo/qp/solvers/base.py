r"""Solver adapter interface: turn a :class:`~qpservo.qp.problem.QPProblem` into a :class:`SolverResult`.

Every adapter reports one status vocabulary, :data:`STATUSES` (``SolverResult.status``), and keeps the
backend's own text beside it (``SolverResult.raw_status``: ``'QPSolverOutput.PROXQP_SOLVED'``,
``'solved'``, DAQP's exit flag, ...):

- ``"optimal"``: a solution (DAQP's soft optimum and OSQP's "solved inaccurate" included);
- ``"infeasible"``: the backend proved the constraints inconsistent (primal infeasible);
- ``"iteration_limit"``: stopped by its iteration or time limit;
- ``"numerical_error"``: cycling, dual infeasible (unbounded), non-convex, a backend exception, or a
  reported solution that fails its check (its constraints, or for the qpsolvers adapter its scaled KKT
  residuals: ``"inaccurate"`` in ``raw_status``);
- ``"non_finite"``: NaN or infinity in the problem data or in the returned solution;
- ``"failed"``: no solution and the backend did not say why (qpsolvers' generic path).

Multipliers follow qpsolvers' convention: ``z >= 0`` for ``G x <= h``, ``y`` for ``A x = b``,
``z_box`` > 0 on an active upper bound and < 0 on an active lower bound, so that
:math:`H x + c + G^T z + A^T y + z_{box} = 0` at the optimum.
"""

from __future__ import annotations

import numpy as np

from ..._validation import all_finite
from ..problem import QPProblem

#: Exceptions a backend may raise on a numerically hopeless problem. They are turned into a failed
#: :class:`SolverResult` at this boundary (and only here), so that ``QPLaw.step`` never raises.
SOLVER_FAILURES = (ValueError, ArithmeticError, RuntimeError)

#: The normalized statuses of :attr:`SolverResult.status` (module docstring).
STATUSES = ("optimal", "infeasible", "iteration_limit", "numerical_error", "non_finite", "failed")

#: Stand-in for an infinite bound in backends that want finite numbers (DAQP's own infinity).
BIG = 1e30


class SolverResult:
    """Outcome of one solve.

    Attributes:
        x: primal solution (nx,), or ``None`` when ``found`` is False.
        found: the backend reports an optimal (or soft-optimal) solution.
        status: one of :data:`STATUSES` (``"optimal"`` exactly when ``found``).
        raw_status: the backend's own status text (or the exception it raised).
        z, y, z_box: multipliers (see module docstring), ``None`` when the backend gives none.
        iterations: iterations reported by the backend (-1 if unknown).

    An adapter that has the multipliers as one array ``(z_box, z, y)`` (DAQP's order) passes it as
    ``stacked`` with the row count m: ``z``, ``y`` and ``z_box`` are then its views, taken when read.
    """

    __slots__ = ("x", "found", "status", "raw_status", "_z", "_y", "_z_box", "iterations", "_stacked")

    def __init__(self, x, found, status="", z=None, y=None, z_box=None, iterations=-1, raw_status=None,
                 stacked: tuple | None = None):
        self.x, self.found = x, found
        self.status = status or ("optimal" if found else "failed")
        self.raw_status = self.status if raw_status is None else raw_status
        self._z, self._y, self._z_box, self.iterations = z, y, z_box, iterations
        self._stacked = stacked  # (lam (nx + m + p,), nx, m) or None

    def _multipliers(self) -> tuple:
        """``(z, y, z_box)``, views of the stacked array taken on first read."""
        if self._stacked is not None:
            lam, nx, m = self._stacked
            self._z_box, self._z, self._y, self._stacked = lam[:nx], lam[nx : nx + m], lam[nx + m :], None
        return self._z, self._y, self._z_box

    @property
    def z(self):
        return self._multipliers()[0]

    @property
    def y(self):
        return self._multipliers()[1]

    @property
    def z_box(self):
        return self._multipliers()[2]

    def __repr__(self) -> str:
        raw = f", raw_status={self.raw_status!r}" if self.raw_status != self.status else ""
        return f"SolverResult(found={self.found}, status={self.status!r}{raw}, iterations={self.iterations})"


class Solver:
    """A QP backend behind one name. Persistent backends keep their setup between calls while
    :meth:`QPProblem.structure` is unchanged (the fast path) and set up again otherwise."""

    name: str = ""

    def solve(self, problem: QPProblem) -> SolverResult:
        raise NotImplementedError

    def reset(self) -> None:
        """Forget any persistent setup / warm start."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r})"


#: A solution whose bounds, rows or equalities are violated by more than this, relative to
#: ``1 + |side|``, is not a solution (:func:`checked_result`): some backends report "optimal" with
#: constraints violated (HiGHS's QP solver was seen doing so on random states of the property tests).
PRIMAL_TOLERANCE = 1e-6


def _excess(value: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> float:
    """Largest violation of ``lower <= value <= upper`` relative to ``1 + |side|`` (<= 0 when it holds;
    infinite sides never count)."""
    worst = -np.inf
    for side, excess in ((upper, value - upper), (lower, lower - value)):
        finite = np.isfinite(side)
        if finite.any():
            worst = max(worst, float(np.max(excess[finite] / (1.0 + np.abs(side[finite])))))
    return worst


def primal_violation(problem: QPProblem, x: np.ndarray) -> float:
    """Largest relative violation (see :data:`PRIMAL_TOLERANCE`) of x's bounds, the two-sided rows
    ``h_lower <= G x <= h`` and the equalities ``A x = b`` (<= 0 when all hold)."""
    worst = _excess(x, problem.lb, problem.ub)
    if problem.G.shape[0]:
        worst = max(worst, _excess(problem.G @ x, problem.h_lower, problem.h))
    if problem.A.shape[0]:
        worst = max(worst, _excess(problem.A @ x, problem.b, problem.b))
    return worst


def checked_result(result: SolverResult, problem: QPProblem) -> SolverResult:
    """Mark a result as failed when its x is missing, mis-shaped or non-finite (status
    ``"non_finite"``), or violates the problem's constraints beyond :data:`PRIMAL_TOLERANCE` (status
    ``"numerical_error"``, the violation in ``raw_status``)."""
    x = result.x
    if not result.found:
        return result
    if x is None or x.shape != (problem.nx,) or not all_finite(x):
        result.found, result.x, result.status = False, None, "non_finite"
        result.raw_status += " (non-finite solution)"
        return result
    violation = primal_violation(problem, x)
    if violation > PRIMAL_TOLERANCE:
        result.found, result.x, result.status = False, None, "numerical_error"
        result.raw_status += f" (but its solution violates the constraints by {violation:.3g}, relative)"
    return result


def exception_result(exc: BaseException) -> SolverResult:
    """The failed result of a backend that raised ``exc`` (status ``"numerical_error"``)."""
    return SolverResult(None, False, "numerical_error", raw_status=f"{type(exc).__name__}: {exc}")
