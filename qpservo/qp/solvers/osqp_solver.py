"""OSQP (ADMM, Stellato et al. 2020) with a persistent workspace: ``setup`` once per problem structure,
then ``update`` of the numerical values (the rows [G; A] stored dense, the bounds' identity block
sparse: the pattern never changes, :func:`osqp_matrix`) and a warm-started ``solve``, polished when
the solution has an active set.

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

#: OSQP raises its own exception on data it refuses (e.g. a lower bound above its upper bound).
_FAILURES = (*SOLVER_FAILURES, getattr(osqp, "OSQPException", RuntimeError))

#: OSQP ``status_val`` -> normalized status (1 solved, 2 solved inaccurate, 3/4 primal infeasible,
#: 5/6 dual infeasible, 7 maximum iterations, 8 time limit, 9 non-convex, 10 interrupted, 11 unsolved).
_STATUS = {1: "optimal", 2: "optimal", 3: "infeasible", 4: "infeasible", 5: "numerical_error",
           6: "numerical_error", 7: "iteration_limit", 8: "iteration_limit", 9: "numerical_error"}


#: OSQP's default tolerances here (eps_abs and eps_rel). A solution with no active set is not polished
#: (OSQP's polish has nothing to do), so its accuracy is ADMM's: at 1e-9 the QP law's command with
#: damping 0 and nothing active was 1.45e-7 from the classic law's -lambda J^+ e (4 points on the
#: Panda), and 2.8e-6 from DAQP's over 150 steps of the benchmark's loop; at 1e-10, 1.7e-12 and
#: 3.2e-10, for 100 ADMM iterations instead of 75 on the first and the same mean (50) on the loop.
EPS = 1e-10

#: OSQP's deprecated setting names (accepted by OSQP 1.x with a warning) -> their names.
RENAMED = {"polish": "polishing", "warm_start": "warm_starting"}
_NAMES: tuple[str, ...] = ()


def setting_names() -> tuple[str, ...]:
    """The setting names OSQP's ``setup`` and ``update_settings`` accept (its settings struct's fields,
    ``solver_type`` and ``cg_preconditioner``), sorted."""
    global _NAMES
    if not _NAMES:
        fields = osqp.OSQP().ext.OSQPSettings.__dict__
        _NAMES = tuple(sorted({k for k in fields if not k.startswith("_")} | {"solver_type", "cg_preconditioner"}))
    return _NAMES


def osqp_settings(settings: dict) -> dict:
    """``settings`` with OSQP's deprecated names (:data:`RENAMED`: ``polish``, ``warm_start``) under
    their names, so that the user's ``polish=False`` is the adapter's ``polishing`` (OSQP maps the old
    name itself, but the adapter's own ``polishing`` then won); :class:`UnknownOptionError` listing
    the valid names for a name OSQP does not know."""
    out = {}
    for name, value in settings.items():
        name = RENAMED.get(name, name)
        if name not in setting_names():
            raise UnknownOptionError("OSQP setting", name, setting_names())
        out[name] = value
    return out


def osqp_form(problem: QPProblem) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """OSQP's form of a problem: ``lower <= [rows; I] x <= upper`` with ``rows = [G; A]`` (m + p, nx)
    (returned without the identity block) and the sides ``(h_lower, b, lb)``, ``(h, b, ub)`` (m + p +
    nx,)."""
    rows = problem.stacked_arrays()[2]  # [G; A]: the owner's buffer itself where it has one
    return (rows, np.concatenate([problem.h_lower, problem.b, problem.lb]),
            np.concatenate([problem.h, problem.b, problem.ub]))


def osqp_matrix(rows: np.ndarray) -> tuple[sp.csc_matrix, np.ndarray]:
    """``(M, values)``: OSQP's constraint matrix ``M = [rows; I]`` in CSC form, ``rows`` (k, nx) with
    every entry stored (zeros included, so that updates keep the pattern) and the identity block with
    its nx ones only, and ``values`` (nx, k + 1), whose ravel is ``M``'s data: column j holds
    ``rows[:, j]`` then 1.

    The identity block stored dense (nx^2 entries, nx^2 - nx of them explicit zeros) made OSQP fail on
    feasible law problems: on 32 random Panda states where DAQP relaxes, 16 safe stops (OSQP at its
    iteration limit on the hard problem, then on the relaxed one or calling it infeasible), 4 with
    the identity block sparse (measured: the mathematical problem is the same, OSQP's iterations are
    not), 1 with the relaxed problems' retry on a scaled cost (:func:`~.base.cost_scale`)."""
    k, nx = rows.shape
    values = np.ones((nx, k + 1))
    values[:, :k] = rows.T
    indices = np.empty((nx, k + 1), dtype=np.int64)
    indices[:, :k] = np.arange(k)
    indices[:, k] = k + np.arange(nx)
    indptr = np.arange(0, nx * (k + 1) + 1, k + 1)
    return sp.csc_matrix((values.ravel().copy(), indices.ravel(), indptr), shape=(k + nx, nx)), values


def _has_active_set(rows: np.ndarray, lower: np.ndarray, upper: np.ndarray, x: np.ndarray,
                    y: np.ndarray) -> bool:
    """Whether OSQP's polish would find an active row at ``(x, y)`` (its rule, on the unscaled data):
    ``z - l < -y`` or ``u - z < y`` with ``z = [rows; I] x`` (``rows`` (k, nx) and the sides and ``y``
    (k + nx,) of :func:`osqp_form`), or ``l == u``."""
    z = np.concatenate([rows @ x, x])
    return bool(np.any((z - lower < -y) | (upper - z < y) | (lower == upper)))


class OsqpSolver(Solver):
    """OSQP backend; constraints stacked as ``l <= [G; A_eq; I] x <= u``.

    Args:
        **settings: OSQP settings by name (:func:`setting_names`; defaults: eps_abs = eps_rel =
            :data:`EPS`, polishing, max_iter 20000, verbose off, warm start; ``polish`` and
            ``warm_start``, OSQP's deprecated names, are ``polishing`` and ``warm_starting``).
            ``polishing=True`` polishes the solutions that have an active set (module docstring);
            ``False`` never polishes.

    Raises:
        UnknownOptionError: a setting name OSQP does not have.
    """

    name = "osqp"

    def __init__(self, **settings):
        self.settings = {"eps_abs": EPS, "eps_rel": EPS, "polishing": True, "max_iter": 20000,
                         "verbose": False, "warm_starting": True, **osqp_settings(settings)}
        self._solver = None
        self._structure = None

    def reset(self) -> None:
        self._solver = None
        self._structure = None

    def _result(self, res, m: int, p: int, problem: QPProblem, scale: float) -> SolverResult:
        status = _STATUS.get(int(res.info.status_val), "failed")
        found = status == "optimal"  # solved, solved inaccurate
        if not found:
            self.reset()
        y = np.asarray(res.y) / scale  # (a copy)
        result = SolverResult(
            np.array(res.x) if found else None,
            found,
            status,
            z=y[:m],
            y=y[m : m + p],
            z_box=y[m + p :],
            iterations=int(res.info.iter),
            raw_status=str(res.info.status),
        )
        return checked_result(result, problem)

    def _run(self, problem: QPProblem, rows, lower, upper, scale: float):
        """One ADMM solve: on the persistent workspace (values updated) when the structure is unchanged
        and ``scale == 1``, else on a workspace set up now; ``scale != 1``: on the cost multiplied by
        ``scale`` with ``eps_abs`` too (the same dual tolerance in the problem's units), a workspace
        not kept past this solve."""
        nx, m, p = structure = problem.structure()
        H, c = (problem.H, problem.c) if scale == 1.0 else (problem.H * scale, problem.c * scale)
        if self._structure != structure or scale != 1.0:
            solver = osqp.OSQP(raise_error=False)
            iu = np.triu_indices(nx)
            P = sp.csc_matrix(np.triu(H + 1e-14))  # pattern: full upper triangle
            A, self._values = osqp_matrix(rows)
            # OSQP's own polishing stays off but for the second solve below (quiet polishing)
            settings = {**self.settings, "polishing": False, "eps_abs": self.settings["eps_abs"] * scale}
            solver.setup(P=P, q=c, A=A, l=lower, u=upper, **settings)
            self._solver, self._structure = solver, (structure if scale == 1.0 else None)
            order = np.lexsort((iu[0], iu[1]))  # CSC order of the upper triangle
            self._triu = (iu[0][order], iu[1][order])
        else:
            values = self._values
            values[:, : m + p] = rows.T  # the identity block's ones stay
            self._solver.update(Px=H[self._triu], q=c, Ax=values.ravel(), l=lower, u=upper)
        return self._solver.solve(raise_error=False)

    def solve(self, problem: QPProblem) -> SolverResult:
        refused = refused_data(problem, "OSQP")  # OSQP refuses crossed sides at setup
        if refused is not None:
            return refused
        _, m, p = problem.structure()
        rows, lower, upper = osqp_form(problem)
        scale = 1.0
        try:
            res = self._run(problem, rows, lower, upper, scale)
            result = self._result(res, m, p, problem, scale)
            retry = cost_scale(problem) if result.status == "iteration_limit" else 1.0
            if retry != 1.0:  # a relaxed problem
                first, scale = result.iterations, retry
                res = self._run(problem, rows, lower, upper, scale)
                result = self._result(res, m, p, problem, scale)
                result.iterations += first
        except _FAILURES as exc:
            self.reset()
            return exception_result(exc)
        if not (result.found and self.settings["polishing"]
                and _has_active_set(rows, lower, upper, result.x, np.asarray(res.y))):
            return result
        solver = self._solver
        try:  # warm-started at the solution: ADMM stops at its first termination check, then polishes
            solver.update_settings(polishing=True)
            polished = self._result(solver.solve(raise_error=False), m, p, problem, scale)
            solver.update_settings(polishing=False)
        except _FAILURES:
            self.reset()
            return result
        if not polished.found:
            return result
        polished.iterations += result.iterations  # both solves' ADMM iterations
        return polished
