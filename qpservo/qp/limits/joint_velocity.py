r"""Joint velocity limits: :math:`-\dot q_{max} \le \dot q \le \dot q_{max}` [rad/s]."""

from __future__ import annotations

import numpy as np

from ..._validation import as_finite
from ...errors import InvalidValueError
from ..state import ServoState
from .base import BoxLimit


class JointVelocityLimit(BoxLimit):
    """Box on the joint velocities.

    Args:
        robot: robot with ``v_max`` (n,) [rad/s] (or pass ``v_max``).
        v_max: override (n,) [rad/s], > 0.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    relaxable = False  # actuator bounds: a relaxed step still respects them

    def __init__(self, robot=None, v_max=None, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        v_max = as_finite("v_max", robot.v_max if v_max is None else v_max, ndim=1)
        if np.any(v_max <= 0):
            raise InvalidValueError(f"JointVelocityLimit v_max must be > 0 [rad/s], got {v_max}")
        self.v_max = v_max.copy()

    def compute_bounds(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return -self.v_max, self.v_max
