r"""Forward-speed objective of a mobile base: :math:`\tfrac12 w (v - v^*)^2`, v the first input [m/s].

The odometry's constant-speed task (Chaumette 2014, fig. 4: the translation is controlled by the
odometry to move at a constant velocity) as a QP term: ``H[0, 0] += w``, ``c[0] -= w v*``. It is the
:class:`~qpservo.qp.objectives.linear.LinearObjective` with ``J = e_1^T``, ``b = v*``, written in place.
"""

from __future__ import annotations

from ..._compiled import compiled
from ..._validation import as_finite
from ...errors import InvalidValueError
from .base import Objective, as_weight


@compiled
def add_forward_speed(H, c, w, speed):
    """``H[0, 0] += w``, ``c[0] -= w speed``: the kernel of :class:`ForwardSpeedObjective`."""
    H[0, 0] += w
    c[0] -= w * speed


class ForwardSpeedObjective(Objective):
    """Drive the base forward at ``speed`` [m/s].

    Args:
        speed: the set forward speed v* [m/s] (finite; negative drives backwards).
        weight: w >= 0 [(1/s)^2 per (m/s)^2 against the visual rows]: a large weight holds v at v*
            and leaves the visual task the other inputs (omega, pan rate); with ``priorities="strict"``
            the term acts in the visual task's remaining freedom (Chaumette 2014, eqs. 9-10).

    ``speed`` and ``weight`` may be reassigned between steps (checked again).
    """

    def __init__(self, speed: float, weight=1.0):
        super().__init__(weight)
        self.speed = speed

    @property
    def weight(self) -> float:
        """w >= 0 (a scalar: the term has one row)."""
        return self._weight

    @weight.setter
    def weight(self, value) -> None:
        w = as_weight("ForwardSpeedObjective weight", value)
        if not isinstance(w, float):
            raise InvalidValueError(f"ForwardSpeedObjective weight must be a scalar (one row), got {value!r}")
        self._weight = w

    @property
    def speed(self) -> float:
        """Set forward speed v* [m/s]."""
        return self._speed

    @speed.setter
    def speed(self, value: float) -> None:
        self._speed = float(as_finite("ForwardSpeedObjective speed [m/s]", value, shape=()))

    kernel = staticmethod(add_forward_speed)
    kernel_inputs: dict = {}  # the parameters only

    def kernel_args(self, context, dt: float) -> tuple:
        """``(w, v*)``: ``H[0, 0] += w``, ``c[0] -= w v*``."""
        return self._weight, self._speed
