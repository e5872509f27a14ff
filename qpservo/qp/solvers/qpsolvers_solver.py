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

import inspect

import numpy as np
import qpsolvers
import scipy.sparse as sp

from ...errors import UnknownOptionError
from ..problem import QPProblem
from .base import (
    SOLVER_FAILURES,
    Solver,
    SolverResult,
    checked_result,
    cost_scale,
    exception_result,
    refused_data,
)
from .osqp_solver import _FAILURES, RENAMED, _has_active_set, osqp_form, setting_names
from .osqp_solver import EPS as OSQP_EPS

#: Wall-clock limit [s] of the backends that have one and could otherwise run unbounded on a hard
#: problem (HiGHS's QP solver was seen running for minutes on one random state of the property tests):
#: a solve that hits it is a failed solve, so the law relaxes or stops safely instead of hanging.
TIME_LIMIT = 1.0

#: ProxQP's iteration limit (it has no wall-clock one). With proxsuite's default of 10,000, one relaxed
#: law problem took 18 s (6000: 4 s; 3000: 0.06 s, the same answer); at 1e-11, 5 of the solvers
#: suite's 15 quick PBVS replays need more than 3000 (9 more than 1000, 2 more than 5000).
PROXQP_MAX_ITER = 3000

#: Backend options (tolerances tight enough for the 1e-8 equivalence with the classic law).
DEFAULT_OPTIONS: dict[str, dict] = {
    "clarabel": {"tol_gap_abs": 1e-12, "tol_gap_rel": 1e-12, "tol_feas": 1e-12, "time_limit": TIME_LIMIT},
    "piqp": {"eps_abs": 1e-11, "eps_rel": 1e-11},
    "proxqp": {"eps_abs": 1e-11, "eps_rel": 0.0, "max_iter": PROXQP_MAX_ITER},
    "osqp": {"eps_abs": OSQP_EPS, "eps_rel": OSQP_EPS, "polishing": True, "max_iter": 20000},
    "highs": {"qp_regularization_value": 1e-12, "time_limit": TIME_LIMIT},
    "quadprog": {},
    "daqp": {},
}

#: The backends whose relaxed problems (slack variables) are solved once more on their cost scaled by
#: :func:`~.base.cost_scale` when qpsolvers finds no solution, as their direct adapters do: their
#: absolute tolerances can be out of reach on the cost of a relaxed problem (slacks weighted 1e4).
#: Unscaled, qpsolvers' OSQP found no solution of the relaxed problem with joint 4 started past its
#: limit (200,000 iterations do), nor of one of two random review states, and its ProxQP of either;
#: scaled, both solve all three at DAQP's optimum.
SCALED_COST = ("osqp", "proxqp")

#: Largest scaled residual (:meth:`~qpservo.qp.problem.QPProblem.scaled_residuals`) of a solution reported as found. On 2806
#: problems of the law (the scenarios' closed loops and random states, hard and soft), every answer of
#: clarabel, daqp, osqp, piqp, proxqp and quadprog stayed below 1.1e-8 (the worst: OSQP's), HiGHS's
#: right answers below 8.4e-9, and HiGHS's 36 wrong "optimal" answers (objective 1.2e-3 to 22 above
#: the optimum, relative to 1 + |optimum|) were all above 1.1e-3. On 23 soft problems HiGHS's x was
#: right but its multipliers were not (residuals 6e-5 to 2e-2): refused too, nothing certifies that x.
OPTIMALITY_TOLERANCE = 1e-6


def _clarabel_names() -> tuple[str, ...]:
    import clarabel

    settings = clarabel.DefaultSettings()
    return tuple(a for a in dir(settings) if not a.startswith("_") and not callable(getattr(settings, a)))


def _piqp_names() -> tuple[str, ...]:
    import piqp

    return tuple(a for a in dir(piqp.DenseSolver().settings) if not a.startswith("_"))


def _highs_names() -> tuple[str, ...]:
    import highspy

    return tuple(a for a in dir(highspy.HighsOptions()) if not a.startswith("_"))


def _highs_knows(name: str) -> bool:
    """Whether HiGHS has an option ``name`` (its Python options object lists most of them only)."""
    import highspy

    highs = highspy.Highs()
    highs.setOptionValue("output_flag", False)  # (an unknown name is logged otherwise)
    return highs.getOptionType(name)[0] == highspy.HighsStatus.kOk


def _daqp_names() -> tuple[str, ...]:
    from .daqp_solver import SETTINGS

    return SETTINGS


#: The option names each backend takes through qpsolvers, where the backend lists them: its settings
#: object's fields (clarabel, piqp, highs: most of its options), OSQP's settings, DAQP's, quadprog's
#: one keyword. qpsolvers hands Clarabel's to ``setattr`` (an AttributeError at the first solve),
#: PIQP's and HiGHS's to ``setattr`` / ``setOptionValue`` and drops an unknown one silently, quadprog's
#: to ``solve_qp`` (a TypeError at the first solve). Not listed: proxqp (qpsolvers hands them to
#: ``proxsuite.proxqp.dense.solve``, whose keywords are its overloads').
BACKEND_OPTIONS = {
    "clarabel": _clarabel_names,
    "piqp": _piqp_names,
    "highs": _highs_names,
    "quadprog": lambda: ("factorized",),
    "osqp": lambda: (*setting_names(), "raise_error"),
    "daqp": _daqp_names,
}


def checked_options(name: str, options: dict) -> dict:
    """``options`` for backend ``name`` through qpsolvers: OSQP's deprecated names under their names
    (``polish`` is ``polishing``), and :class:`UnknownOptionError` listing the valid names for a name
    the backend does not have (where :data:`BACKEND_OPTIONS` lists them; qpsolvers' own keywords, such
    as ``verbose`` and piqp's ``backend``, are valid too)."""
    if name == "osqp":
        options = {RENAMED.get(k, k): v for k, v in options.items()}
    listed = BACKEND_OPTIONS.get(name)
    if listed is None:
        return options
    keywords = [k for k, v in inspect.signature(qpsolvers.solvers.solve_function[name]).parameters.items()
                if v.kind is v.POSITIONAL_OR_KEYWORD and k not in ("problem", "initvals")]
    valid = tuple(sorted({*listed(), *keywords}))
    for key in options:
        if key not in valid and not (name == "highs" and _highs_knows(key)):
            raise UnknownOptionError(f"{name} option (through qpsolvers)", key, valid)
    return options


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
        self.options = {**DEFAULT_OPTIONS.get(name, {}), **checked_options(name, options)}

    def solve(self, problem: QPProblem) -> SolverResult:
        refused = refused_data(problem, self.name)  # NaN data; crossed sides (OSQP raises on them)
        if refused is not None:
            return refused
        # qpsolvers takes G x <= h and A x = b: the rows with h_lower == h go in as equalities, as
        # two opposite inequalities only if that fails (quadprog fails on such a pair, and on
        # dependent equalities: more of them than variables)
        eq = problem.equal_sided()
        result = self._solve_form(problem, eq)
        if not result.found and eq.any():
            retry = self._solve_form(problem, np.zeros_like(eq))
            if retry.found:
                return retry
        if not result.found and self.name in SCALED_COST and cost_scale(problem) != 1.0:
            retry = self._solve_form(problem, eq, cost_scale(problem))
            if retry.found:
                return retry
        return result

    def _solve_form(self, problem: QPProblem, eq: np.ndarray, scale: float = 1.0) -> SolverResult:
        """The checked result of one ``qpsolvers.solve_problem`` on the problem with its rows ``eq``
        (bool (m,), equal-sided) as equalities and the others as one-sided rows, its cost multiplied by
        ``scale`` (OSQP's ``eps_abs`` too; the multipliers in the problem's units)."""
        sparse = self.name in qpsolvers.sparse_solvers and self.name not in qpsolvers.dense_solvers
        conv = sp.csc_matrix if sparse else (lambda M: M)  # sparse-only backends want CSC input
        if eq.any():
            G, h, A, b = problem.one_sided_with_equalities()
        else:
            (G, h), A, b = problem.one_sided(), problem.A, problem.b
        m, p_eq = G.shape[0], A.shape[0]
        p = qpsolvers.Problem(
            conv(problem.H if scale == 1.0 else problem.H * scale),
            problem.c if scale == 1.0 else problem.c * scale,
            conv(G) if m else None,
            h if m else None,
            conv(A) if p_eq else None,
            b if p_eq else None,
            problem.lb,
            problem.ub,
        )
        try:
            sol, z, y = self._solve_problem(p, problem, eq, scale)
        except (qpsolvers.QPError, *_FAILURES) as exc:  # (OSQP's own exception included)
            return exception_result(exc)
        found = bool(sol.found) and sol.x is not None
        x = None if sol.x is None or not found else np.asarray(sol.x, dtype=float)
        z_box = sol.z_box
        if scale != 1.0:  # the multipliers of the scaled cost's problem, in the problem's units
            z, y, z_box = (None if v is None else np.asarray(v, dtype=float) / scale for v in (z, y, z_box))
        # qpsolvers' Solution says whether a solution was found, not why not
        result = SolverResult(x, found, "optimal" if found else "failed", z, y, z_box,
                              raw_status=f"{self.name}: {'found' if found else 'not found'}")
        result = checked_result(result, problem)
        if result.found and self.optimality_tolerance is not None:
            self._check_optimality(result, problem)
        return result

    def _solve_problem(self, p: qpsolvers.Problem, problem: QPProblem, eq: np.ndarray, scale: float = 1.0):
        """``(qpsolvers.solve_problem's Solution, its multipliers z and y folded back onto the problem's
        two-sided rows and equalities)`` (``eq``: the rows given as equalities); OSQP with
        ``polishing`` polishes quietly, as its own adapter (:mod:`~.osqp_solver`): a first solve
        without polishing, and only when its solution has an active row by OSQP's rule a second one,
        warm-started at it, with polishing (OSQP prints "Polishing not needed" on every polished solve
        without an active set)."""
        options = self.options
        if scale != 1.0 and "eps_abs" in options and self.name == "osqp":
            options = {**options, "eps_abs": options["eps_abs"] * scale}
        if self.name != "osqp" or not options.get("polishing"):
            sol = qpsolvers.solve_problem(p, solver=self.name, **options)
            return (sol, *self._signed(problem, sol.z, sol.y, eq))
        sol = qpsolvers.solve_problem(p, solver="osqp", **{**options, "polishing": False})
        z, y = self._signed(problem, sol.z, sol.y, eq)
        if not sol.found or sol.x is None:
            return sol, z, y
        y_all = np.concatenate([np.zeros(problem.G.shape[0]) if z is None else z,
                                np.zeros(problem.A.shape[0]) if y is None else y,
                                np.zeros(problem.nx) if sol.z_box is None else sol.z_box])
        if not _has_active_set(*osqp_form(problem), np.asarray(sol.x, dtype=float), y_all):
            return sol, z, y
        polished = qpsolvers.solve_problem(p, solver="osqp", initvals=sol.x, **options)
        if polished.found and polished.x is not None:
            return (polished, *self._signed(problem, polished.z, polished.y, eq))
        return sol, z, y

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
    def _signed(problem: QPProblem, z, y, eq: np.ndarray) -> tuple[np.ndarray | None, np.ndarray | None]:
        """``(z (m,), y (p,))``: the multipliers of the one-sided rows and of the equalities (``A x =
        b`` then the rows ``eq``, as :meth:`~qpservo.qp.problem.QPProblem.one_sided_with_equalities`
        gives them) folded back onto the two-sided rows (upper - lower; an equal-sided row's is its
        equality's) and the problem's equalities; ``None`` where the backend gave none (nothing
        certifies a solution then)."""
        p = problem.A.shape[0]
        y = None if y is None else np.asarray(y, dtype=float)
        up, low = np.isfinite(problem.h) & ~eq, np.isfinite(problem.h_lower) & ~eq
        n_up = int(up.sum())
        y_out = None if y is None else y[:p]
        if problem.G.shape[0] == 0:
            return (None if z is None else np.asarray(z, dtype=float)), y_out
        if (z is None and (n_up or low.any())) or (y is None and eq.any()):
            return None, y_out
        signed = np.zeros(problem.G.shape[0])
        if z is not None:
            z = np.asarray(z, dtype=float)
            signed[up] += z[:n_up]
            signed[low] -= z[n_up:]
        if eq.any():
            signed[eq] = y[p:]
        return signed, y_out
