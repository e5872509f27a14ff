r"""Joint acceleration limits from the previous command:

.. math:: \dot q_{prev} - \ddot q_{max}\, dt \le \dot q \le \dot q_{prev} + \ddot q_{max}\, dt

Inactive at the first step (no previous command).
"""

from __future__ import annotations

import numpy as np

from ..._validation import as_finite
from ...errors import InvalidValueError
from ..state import ServoState
from .base import BoxLimit


class JointAccelerationLimit(BoxLimit):
    """Bound the change of command between two steps.

    Args:
        a_max: (n,) or scalar maximum joint accelerations [rad/s^2], > 0.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    def __init__(self, a_max, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        a_max = as_finite("a_max", a_max)
        if a_max.ndim > 1 or np.any(a_max <= 0):
            raise InvalidValueError(f"JointAccelerationLimit a_max must be > 0 [rad/s^2], got {a_max}")
        self.a_max = a_max

    def compute_bounds(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        n = state.nv
        if state.q_dot_prev is None:
            return np.full(n, -np.inf), np.full(n, np.inf)
        step = np.broadcast_to(self.a_max * dt, (n,))
        return state.q_dot_prev - step, state.q_dot_prev + step
