"""Registry of QP solver adapters keyed by name (as qpsolvers' ``solvers/__init__.py``).

Every backend that ``qpsolvers.available_solvers`` reports is available by its qpsolvers name.
``daqp``, ``proxqp`` and ``osqp`` resolve to the direct, persistent fast paths; ``"qpsolvers:<name>"``
forces the generic ``qpsolvers.solve_problem`` path for any of them.
"""

from __future__ import annotations

import qpsolvers

from ...errors import UnknownOptionError
from .base import Solver, SolverResult
from .daqp_solver import DaqpSolver
from .osqp_solver import OsqpSolver
from .proxqp_solver import ProxqpSolver
from .qpsolvers_solver import QpsolversSolver

#: Direct adapters (persistent / called without qpsolvers' conversion).
FAST_SOLVERS: dict[str, type[Solver]] = {"daqp": DaqpSolver, "proxqp": ProxqpSolver, "osqp": OsqpSolver}


def available_solvers() -> tuple[str, ...]:
    """Names of the installed backends (qpsolvers' list), sorted."""
    return tuple(sorted(qpsolvers.available_solvers))


def valid_solver_names() -> tuple[str, ...]:
    """Every accepted name: the installed backends and their ``qpsolvers:<name>`` generic variants."""
    names = available_solvers()
    return names + tuple(f"qpsolvers:{n}" for n in names)


def make_solver(name: str, **options) -> Solver:
    """Adapter for solver ``name``; raises :class:`UnknownOptionError` listing the valid names."""
    installed = available_solvers()
    if isinstance(name, str) and name.startswith("qpsolvers:") and name[10:] in installed:
        return QpsolversSolver(name[10:], **options)
    if name not in installed:
        raise UnknownOptionError("QP solver", name, valid_solver_names())
    if name in FAST_SOLVERS:
        return FAST_SOLVERS[name](**options)
    return QpsolversSolver(name, **options)


__all__ = [
    "Solver",
    "SolverResult",
    "DaqpSolver",
    "ProxqpSolver",
    "OsqpSolver",
    "QpsolversSolver",
    "FAST_SOLVERS",
    "available_solvers",
    "valid_solver_names",
    "make_solver",
]
