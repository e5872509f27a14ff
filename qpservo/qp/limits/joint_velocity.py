r"""Joint velocity limits: :math:`-\dot q_{max} \le \dot q \le \dot q_{max}` [rad/s]."""

from __future__ import annotations

import numpy as np

from ..._validation import positive_limits
from ...errors import InvalidValueError
from ..state import ServoState
from .base import BoxLimit


class JointVelocityLimit(BoxLimit):
    """Box on the joint velocities.

    Args:
        robot: robot with ``v_max`` (n,) [rad/s] (or pass ``v_max``).
        v_max: override (n,) [rad/s], > 0; ``inf`` for a joint without limit (as ``Robot.v_max``).
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    relaxable = False  # actuator bounds: a relaxed step still respects them

    def __init__(self, robot=None, v_max=None, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        if v_max is None:
            if robot is None:
                raise InvalidValueError("JointVelocityLimit needs a robot or v_max (n,) [rad/s]")
            v_max = robot.v_max
        self.v_max = positive_limits("JointVelocityLimit v_max [rad/s]", v_max)

    def compute_bounds(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return -self.v_max, self.v_max
