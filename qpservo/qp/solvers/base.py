r"""Solver adapter interface: turn a :class:`~qpservo.qp.problem.QPProblem` into a :class:`SolverResult`.

Every adapter reports one status vocabulary, :data:`STATUSES` (``SolverResult.status``), and keeps the
backend's own text beside it (``SolverResult.raw_status``: ``'QPSolverOutput.PROXQP_SOLVED'``,
``'solved'``, DAQP's exit flag, ...):

- ``"optimal"``: a solution (DAQP's soft optimum and OSQP's "solved inaccurate" included);
- ``"infeasible"``: the backend proved the constraints inconsistent (primal infeasible), or a lower
  side is above its upper side (:func:`refused_data`: not sent to the backend);
- ``"iteration_limit"``: stopped by its iteration or time limit;
- ``"numerical_error"``: cycling, dual infeasible (unbounded), non-convex, a backend exception, or a
  reported solution that fails its check (its constraints, or for the qpsolvers adapter its scaled KKT
  residuals: ``"inaccurate"`` in ``raw_status``);
- ``"non_finite"``: NaN or infinity in the problem data (H, c, G, A, b), NaN in a side or a bound
  (``+-inf`` there means no side), or NaN or infinity in the returned solution;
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

    An adapter that has the multipliers as one array ``(z_box, z, y)`` (DAQP's order) after the nx
    entries of x passes that array as ``stacked = (array, nx, m)``: ``z``, ``y`` and ``z_box`` are then
    its views, taken when read.
    """

    __slots__ = ("x", "found", "status", "raw_status", "_z", "_y", "_z_box", "iterations", "_stacked")

    def __init__(self, x, found, status="", z=None, y=None, z_box=None, iterations=-1, raw_status=None,
                 stacked: tuple | None = None):
        self.x, self.found = x, found
        self.status = status or ("optimal" if found else "failed")
        self.raw_status = self.status if raw_status is None else raw_status
        self._z, self._y, self._z_box, self.iterations = z, y, z_box, iterations
        self._stacked = stacked  # (x then lam (nx + nx + m + p,), nx, m) or None

    def _multipliers(self) -> tuple:
        """``(z, y, z_box)``, views of the stacked array taken on first read."""
        if self._stacked is not None:
            out, nx, m = self._stacked
            self._z_box, self._z, self._y, self._stacked = out[nx : 2 * nx], out[2 * nx : 2 * nx + m], out[2 * nx + m :], None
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

    def __getstate__(self) -> dict:
        """A copy (``copy.deepcopy``, pickle) starts without the backend's setup, as after :meth:`reset`
        (a setup points at the original's arrays, and some backends' cannot be copied)."""
        clone = object.__new__(type(self))
        clone.__dict__.update(self.__dict__)
        clone.reset()
        return clone.__dict__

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


def refused_data(problem: QPProblem, backend: str) -> SolverResult | None:
    """The failed result of a problem not worth sending to ``backend``, ``None`` when it is:

    - status ``"non_finite"``: NaN or infinity in H, c, G, A or b, or NaN in a side or a bound
      (:meth:`QPProblem.bad_data <qpservo.qp.problem.QPProblem.bad_data>`; a NaN side is not an absent
      side, whatever a backend makes of it);
    - status ``"infeasible"``: a lower side above its upper side (``lb > ub`` or ``h_lower > h``): the
      constraints are inconsistent (OSQP refuses such data, ProxQP iterates to its limit on them).

    A :class:`QPProblem` refuses such data when it is built; this catches what was written into its
    arrays since (a few compiled passes over the data)."""
    why = problem.bad_data()
    if why is not None:
        return SolverResult(None, False, "non_finite", raw_status=f"non-finite problem data: {why}; not sent to "
                            f"{backend}")
    for what, lower, upper in (("bound of x", problem.lb, problem.ub), ("row", problem.h_lower, problem.h)):
        crossed = lower > upper
        if crossed.any():
            i = int(np.flatnonzero(crossed)[0])
            where = f"bound of x[{i}]" if what == "bound of x" else f"row {i}"
            return SolverResult(None, False, "infeasible", raw_status=f"lower side above upper side at {where} "
                                f"({lower[i]:.6g} > {upper[i]:.6g}), not sent to {backend}")
    return None


def cost_scale(problem: QPProblem) -> float:
    """``1 / max(1, max |H|)`` for a problem with slack variables (``nx > nv``: soft rows), else 1.

    The ProxQP and OSQP adapters solve a relaxed problem once more on its cost multiplied by this
    factor when it stopped at their iteration limit (the qpsolvers adapter with those backends when
    qpsolvers found nothing; the multipliers scaled back, OSQP's ``eps_abs`` scaled too). With the slacks weighted 1e4
    (objectives of 1e5 to 1e8) their absolute tolerances on the dual residual can be out of reach:
    on 32 random Panda states where DAQP relaxes, the law stopped safely with ProxQP on 28 (3
    commands DAQP's), with the retry on 1 (30 DAQP's); with OSQP (its identity block sparse) on 4 (26
    DAQP's), with the retry on 1 (31 DAQP's; unscaled, that one needs 42,375 iterations).

    Not scaled first: on a soft problem with nothing active (its smallest curvatures, along the
    task's near null space, shrink by max |H| too) OSQP's command came 4.5e-2 from DAQP's (2.9e-10
    unscaled) and ProxQP stopped at its iteration limit; and a problem without slacks keeps its cost
    (scaled, ProxQP's command was 2.7e-7 from the classic law's with max |H| = 256, 6e-10 unscaled)."""
    if problem.nx == problem.nv:
        return 1.0
    return 1.0 / max(1.0, float(np.max(np.abs(problem.H), initial=0.0)))


def exception_result(exc: BaseException) -> SolverResult:
    """The failed result of a backend that raised ``exc`` (status ``"numerical_error"``)."""
    return SolverResult(None, False, "numerical_error", raw_status=f"{type(exc).__name__}: {exc}")
