r"""A user task in joint space: :math:`\tfrac12 \|J \dot q - b\|^2_W` with a fixed (J, b) or callables.

Any secondary task with a Jacobian fits here (e.g. a frame velocity, manipulability gradient).
"""

from __future__ import annotations

import numpy as np

from ..._compiled import compiled
from ..._validation import as_finite
from ...errors import InvalidShapeError
from .base import Objective, add_least_squares


@compiled
def add_linear(H, c, J, W, b, unit_weight):
    """``H += J^T W J``, ``c -= J^T W b``: the kernel of :class:`LinearObjective`."""
    add_least_squares(J, W, b, H, c, unit_weight)


class LinearObjective(Objective):
    """Least-squares task ``J q_dot = b``.

    Args:
        J: (r, n) matrix, or a callable ``J(context) -> (r, n)``.
        b: (r,) target rate, or a callable ``b(context) -> (r,)``.
        weight: scalar or (r,) weights.
    """

    def __init__(self, J, b, weight=1.0):
        super().__init__(weight)
        self.J, self.b = J, b

    @property
    def J(self):
        """(r, n) matrix or callable."""
        return self._J

    @J.setter
    def J(self, value) -> None:
        self._J = value if callable(value) else np.ascontiguousarray(as_finite("J", value, ndim=2))

    @property
    def b(self):
        """(r,) target rate or callable."""
        return self._b

    @b.setter
    def b(self, value) -> None:
        self._b = value if callable(value) else np.ascontiguousarray(as_finite("b", value, ndim=1))

    kernel = staticmethod(add_linear)

    @property
    def kernel_inputs(self) -> dict | None:
        """``{}`` (constant J and b), ``None`` when either is a callable of the context."""
        return None if callable(self._J) or callable(self._b) else {}

    def kernel_args(self, context, dt: float) -> tuple:
        """``(J (r, n), W (r,), b (r,), W is all ones)`` of this step (a callable's J and b checked)."""
        J, b = self._J, self._b
        if callable(J):
            J = np.ascontiguousarray(as_finite("LinearObjective J(context)", J(context), ndim=2))
        if callable(b):
            b = np.ascontiguousarray(as_finite("LinearObjective b(context)", b(context), ndim=1))
        r, n = J.shape[0], context.nv
        if J.shape[1] != n or b.shape != (r,):
            raise InvalidShapeError(f"LinearObjective needs J ({r}, {n}) and b ({r},) for {n} joint velocities, "
                                    f"got J {J.shape} and b {b.shape}")
        W, unit = self._kernel_weights(r)
        return J, W, b, unit
