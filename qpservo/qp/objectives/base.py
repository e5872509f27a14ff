r"""Base class of QP objectives (as mink's ``Task``): a least-squares residual turned into ``(H, c)``.

An objective with residual :math:`r(\dot q) = J \dot q - b` and weight :math:`W` contributes

.. math:: \tfrac12 \|J \dot q - b\|^2_W = \tfrac12 \dot q^T (J^T W J) \dot q - (J^T W b)^T \dot q + \text{const}

to the cost, i.e. ``H = J^T W J`` and ``c = -J^T W b`` over the joint velocities (n,).
"""

from __future__ import annotations

import numpy as np

from ...errors import InvalidShapeError, InvalidValueError
from ..state import ServoState


def as_weight(name: str, weight) -> float | np.ndarray:
    """A finite weight >= 0: a scalar or a vector of per-row weights."""
    w = np.asarray(weight, dtype=float)
    if w.ndim > 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidValueError(f"{name} must be a finite scalar or vector >= 0, got {weight!r}")
    return float(w) if w.ndim == 0 else w.copy()


class Objective:
    """A term of the QP cost over the joint velocities ``q_dot`` (n,) [rad/s].

    Subclasses implement :meth:`compute_qp_objective`; users add their own the same way.

    Args:
        weight: scalar (or per-row vector) weight >= 0 of the term.
    """

    def __init__(self, weight=1.0):
        self.weight = as_weight(f"{type(self).__name__} weight", weight)

    @property
    def name(self) -> str:
        return type(self).__name__

    def compute_qp_objective(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(H (n, n), c (n,))`` of this term at ``state``."""
        raise NotImplementedError

    @staticmethod
    def least_squares(J: np.ndarray, b: np.ndarray, weight) -> tuple[np.ndarray, np.ndarray]:
        r"""``(J^T W J, -J^T W b)`` of :math:`\tfrac12 \|J \dot q - b\|^2_W` (W scalar or diagonal)."""
        if np.ndim(weight) == 0:
            WJ = J * weight
        elif np.shape(weight) != (J.shape[0],):
            raise InvalidShapeError(
                f"per-row weights must have shape ({J.shape[0]},) to match the task's rows, got {np.shape(weight)}"
            )
        else:
            WJ = J * np.asarray(weight)[:, None]
        return WJ.T @ J, -(WJ.T @ b)

    def __repr__(self) -> str:
        return f"{self.name}(weight={self.weight})"
