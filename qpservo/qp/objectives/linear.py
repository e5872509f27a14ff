r"""A user task in joint space: :math:`\tfrac12 \|J \dot q - b\|^2_W` with a fixed (J, b) or callables.

Any secondary task with a Jacobian fits here (e.g. a frame velocity, manipulability gradient).
"""

from __future__ import annotations

import numpy as np

from ..._validation import as_finite
from ..state import ServoState
from .base import Objective


class LinearObjective(Objective):
    """Least-squares task ``J q_dot = b``.

    Args:
        J: (r, n) matrix, or a callable ``J(state) -> (r, n)``.
        b: (r,) target rate, or a callable ``b(state) -> (r,)``.
        weight: scalar or (r,) weights.
    """

    def __init__(self, J, b, weight=1.0):
        super().__init__(weight)
        self._J = J if callable(J) else as_finite("J", J, ndim=2)
        self._b = b if callable(b) else as_finite("b", b, ndim=1)

    def compute_qp_objective(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        J = self._J(state) if callable(self._J) else self._J
        b = self._b(state) if callable(self._b) else self._b
        return self.least_squares(np.asarray(J, dtype=float), np.asarray(b, dtype=float), self.weight)
