r"""Joint velocity limits: :math:`-\dot q_{max} \le \dot q \le \dot q_{max}` [rad/s]."""

from __future__ import annotations

import numpy as np

from ..._validation import positive_limits, real_array
from ...errors import InvalidShapeError, InvalidValueError
from .base import BoxLimit, copy_bounds


class JointVelocityLimit(BoxLimit):
    """Box on the joint velocities.

    Args:
        robot: robot with ``v_max`` (n,) [rad/s] (or pass ``v_max``).
        v_max: override (n,) [rad/s], > 0; ``inf`` for a joint without limit (as ``Robot.v_max``);
            with a robot, a number is every joint's limit.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.

    ``v_max`` may be reassigned between steps (checked again).
    """

    relaxable = False  # actuator bounds: a relaxed step still respects them

    def __init__(self, robot=None, v_max=None, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        if v_max is None:
            if robot is None:
                raise InvalidValueError("JointVelocityLimit needs a robot or v_max (n,) [rad/s]")
            v_max = robot.v_max
        elif robot is not None and np.ndim(v_max) == 0:  # one limit for every joint of the robot
            v_max = np.full(robot.nq, real_array("JointVelocityLimit v_max [rad/s]", v_max))  # (checked below)
        self.v_max = v_max

    @property
    def v_max(self) -> np.ndarray:
        """Velocity limits (n,) [rad/s] (read-only: assign a new value to change them)."""
        return self._v_max

    @v_max.setter
    def v_max(self, value) -> None:
        v = positive_limits("JointVelocityLimit v_max [rad/s]", value)  # a copy
        minus = -v
        v.setflags(write=False)  # reassign to change it: -v_max is kept beside it
        minus.setflags(write=False)
        self._v_max, self._minus_v_max = v, minus

    bounds_kernel = staticmethod(copy_bounds)
    kernel_inputs: dict = {}  # v_max only

    def bounds_kernel_args(self, context, dt: float) -> tuple:
        """``(-v_max, v_max)`` (n,) [rad/s]."""
        if self._v_max.shape[0] != context.nv:
            raise InvalidShapeError(f"JointVelocityLimit v_max has {self._v_max.shape[0]} joints, q {context.nv}")
        return self._minus_v_max, self._v_max
