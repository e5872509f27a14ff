r"""Joint acceleration limits from the previous command:

.. math:: \dot q_{prev} - \ddot q_{max}\, dt \le \dot q \le \dot q_{prev} + \ddot q_{max}\, dt

Inactive at the first step (no previous command).
"""

from __future__ import annotations

import numpy as np

from ..._compiled import compiled
from ..._validation import as_finite
from ...errors import InvalidShapeError, InvalidValueError
from .base import BoxLimit


@compiled
def acceleration_bounds(lower, upper, q_dot_prev, has_prev, step):
    """``q_dot_prev -/+ step`` (n,) [rad/s] in place, or no bound (``-inf``, ``inf``) without a
    previous command (``has_prev`` False)."""
    for j in range(lower.shape[0]):
        if has_prev:
            lower[j] = q_dot_prev[j] - step[j]
            upper[j] = q_dot_prev[j] + step[j]
        else:
            lower[j] = -np.inf
            upper[j] = np.inf


class JointAccelerationLimit(BoxLimit):
    """Bound the change of command between two steps.

    Args:
        a_max: (n,) or scalar maximum joint accelerations [rad/s^2], > 0.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.

    ``a_max`` may be reassigned between steps (checked again).
    """

    def __init__(self, a_max, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        self.a_max = a_max

    @property
    def a_max(self) -> np.ndarray:
        """Acceleration limits, scalar or (n,) [rad/s^2] (read-only: assign a new value to change them)."""
        return self._a_max

    @a_max.setter
    def a_max(self, value) -> None:
        a = as_finite("a_max", value)
        if a.ndim > 1 or np.any(a <= 0):
            raise InvalidValueError(f"JointAccelerationLimit a_max must be > 0 [rad/s^2], got {value}")
        a = np.array(a)  # a read-only copy: a_max dt is kept beside it
        a.setflags(write=False)
        self._a_max = a

    bounds_kernel = staticmethod(acceleration_bounds)
    kernel_inputs: dict = {0: "kernel_q_dot_prev", 1: "has_q_dot_prev"}
    _step = None  # (a_max, dt, n, a_max dt (n,))
    _derived = frozenset({"_step"})

    def bounds_kernel_args(self, context, dt: float) -> tuple:
        """``(q_dot_prev (n,), whether there is one, a_max dt (n,))``."""
        n = context.nv
        found = self._step
        if found is None or found[0] is not self._a_max or found[1] != dt or found[2] != n:
            step = self._a_max * dt
            if step.ndim == 0:
                step = np.full(n, float(step))
            elif step.shape != (n,):
                raise InvalidShapeError(f"JointAccelerationLimit a_max must be a scalar or ({n},), got {step.shape}")
            found = self._step = (self._a_max, dt, n, step)
        return context.kernel_q_dot_prev, context.has_q_dot_prev, found[3]
