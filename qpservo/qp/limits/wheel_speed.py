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

from ..._compiled import compiled
from ..._validation import positive_number
from ...errors import InvalidValueError
from .base import Limit


@compiled
def wheel_rows(G, lower, upper, rows, w_max):
    """``G = [rows, 0]`` (2, n), ``-w_max <= G q_dot <= w_max``: the row kernel of
    :class:`WheelSpeedLimit` (``rows`` (2, 2): the wheels' speeds per (v, omega))."""
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = rows[r, j] if j < 2 else 0.0
        lower[r] = -w_max
        upper[r] = w_max


class WheelSpeedLimit(Limit):
    """Keep both wheel speeds within ``wheel_speed_max`` [rad/s].

    Args:
        robot: a :class:`~qpservo.mobile.MobileRobot` (its ``wheel_radius``, ``track`` and
            ``wheel_speed_max``), or pass the three numbers.
        wheel_radius: r [m], > 0; track: b [m], > 0 (distance between the wheels);
        wheel_speed_max: [rad/s], > 0.
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (rows in [rad/s]).

    Not relaxable (actuator bounds, as the joint velocity box). ``wheel_radius``, ``track`` and
    ``wheel_speed_max`` may be reassigned between steps (checked again; the rows follow).
    """

    relaxable = False
    unit = "rad/s"

    def __init__(self, robot=None, wheel_radius=None, track=None, wheel_speed_max=None, soft=False,
                 slack_weight=1e4):
        super().__init__(soft, slack_weight)
        if robot is None and None in (wheel_radius, track, wheel_speed_max):
            raise InvalidValueError("WheelSpeedLimit needs a robot or wheel_radius [m], track [m] and "
                                    "wheel_speed_max [rad/s]")
        self._rows = None
        self.wheel_radius = robot.wheel_radius if wheel_radius is None else wheel_radius
        self.track = robot.track if track is None else track
        self.wheel_speed_max = robot.wheel_speed_max if wheel_speed_max is None else wheel_speed_max

    @property
    def wheel_radius(self) -> float:
        """Wheel radius r [m], > 0."""
        return self._radius

    @wheel_radius.setter
    def wheel_radius(self, value) -> None:
        self._radius = positive_number("WheelSpeedLimit wheel_radius [m]", value)
        self._rows = None  # the rows follow the geometry

    @property
    def track(self) -> float:
        """Distance b [m] between the wheels, > 0."""
        return self._track

    @track.setter
    def track(self, value) -> None:
        self._track = positive_number("WheelSpeedLimit track [m]", value)
        self._rows = None

    @property
    def wheel_speed_max(self) -> float:
        """Wheel speed limit [rad/s]."""
        return self._w_max

    @wheel_speed_max.setter
    def wheel_speed_max(self, value) -> None:
        self._w_max = positive_number("WheelSpeedLimit wheel_speed_max [rad/s]", value)

    def num_rows(self, context) -> int:
        return 2

    row_kernel = staticmethod(wheel_rows)
    _derived = frozenset({"_rows"})  # the geometry's rows, made again after a change of it
    kernel_inputs: dict = {}  # the geometry only

    def row_kernel_args(self, context, dt: float) -> tuple:
        """``(rows (2, 2), wheel_speed_max)``: the wheels' speeds [rad/s] per (v [m/s], omega [rad/s])."""
        if context.nv < 2:
            raise InvalidValueError(f"WheelSpeedLimit needs the inputs (v, omega, ...), got {context.nv} columns")
        rows = self._rows
        if rows is None:
            half = 0.5 * self._track
            rows = self._rows = np.array([[1.0, -half], [1.0, half]]) / self._radius
        return rows, self._w_max

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        return f"{self.name}[{('left', 'right')[row]} wheel {'max' if side == 'upper' else 'min'}]"
