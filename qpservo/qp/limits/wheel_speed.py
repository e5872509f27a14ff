r"""Wheel-speed limits of a differential-drive base, as rows on its unicycle input (v, omega).

The wheels' speeds are linear in the input (:mod:`qpservo.mobile`):
:math:`\omega_l = (v - \omega b/2)/r`, :math:`\omega_r = (v + \omega b/2)/r` [rad/s], so the actuators'
bound :math:`|\omega_{l,r}| \le \omega_{w,max}` is two two-sided rows

.. math:: -\omega_{w,max} \le \frac{1}{r} \begin{bmatrix} 1 & -b/2 & 0 \\ 1 & b/2 & 0 \end{bmatrix}
          \dot q \le \omega_{w,max}

(a diamond in (v, omega): turning on the spot and driving straight share the wheels' speed), with a zero
column for the pan rate when the camera is on a pan joint. Rows in [rad/s] of wheel speed.
"""

from __future__ import annotations

import numpy as np

from ..._validation import positive_number
from ...errors import InvalidValueError
from .base import Limit


class WheelSpeedLimit(Limit):
    """Keep both wheel speeds within ``wheel_speed_max`` [rad/s].

    Args:
        robot: a :class:`~qpservo.mobile.MobileRobot` (its ``wheel_radius``, ``track`` and
            ``wheel_speed_max``), or pass the three numbers.
        wheel_radius: r [m], > 0; track: b [m], > 0 (distance between the wheels);
        wheel_speed_max: [rad/s], > 0.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (rows in [rad/s]).

    Not relaxable (actuator bounds, as the joint velocity box). ``wheel_speed_max`` may be reassigned
    between steps (checked again).
    """

    relaxable = False
    unit = "rad/s"

    def __init__(self, robot=None, wheel_radius=None, track=None, wheel_speed_max=None, soft=False,
                 slack_weight=1e4):
        super().__init__(soft, slack_weight)
        if robot is None and None in (wheel_radius, track, wheel_speed_max):
            raise InvalidValueError("WheelSpeedLimit needs a robot or wheel_radius [m], track [m] and "
                                    "wheel_speed_max [rad/s]")
        r = robot.wheel_radius if wheel_radius is None else wheel_radius
        b = robot.track if track is None else track
        self.wheel_radius = positive_number("WheelSpeedLimit wheel_radius [m]", r)
        self.track = positive_number("WheelSpeedLimit track [m]", b)
        self.wheel_speed_max = robot.wheel_speed_max if wheel_speed_max is None else wheel_speed_max
        self._rows = np.array([[1.0, -0.5 * self.track], [1.0, 0.5 * self.track]]) / self.wheel_radius

    @property
    def wheel_speed_max(self) -> float:
        """Wheel speed limit [rad/s]."""
        return self._w_max

    @wheel_speed_max.setter
    def wheel_speed_max(self, value) -> None:
        self._w_max = positive_number("WheelSpeedLimit wheel_speed_max [rad/s]", value)

    def num_rows(self, context) -> int:
        return 2

    def fill_rows(self, context, dt: float, G: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        if context.nv < 2:
            raise InvalidValueError(f"WheelSpeedLimit needs the inputs (v, omega, ...), got {context.nv} columns")
        G[:] = 0.0
        G[:, :2] = self._rows
        lower[:] = -self._w_max
        upper[:] = self._w_max

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        return f"{self.name}[{('left', 'right')[row]} wheel {'max' if side == 'upper' else 'min'}]"
