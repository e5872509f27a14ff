r"""Joint position limits as velocity dampers (Faverjon & Tournassoud 1987; Kanoun 2011).

.. math:: \gamma \frac{q_{min} - q}{dt} \le \dot q \le \gamma \frac{q_{max} - q}{dt}

With :math:`\gamma = 1` the next position :math:`q + \dot q\, dt` stays in the range; with
:math:`\gamma < 1` a joint slows down smoothly as it approaches its limit.
"""

from __future__ import annotations

import numpy as np

from ..._validation import ordered_bounds
from ...errors import InvalidValueError
from ..state import ServoState
from .base import BoxLimit, check_gain


class JointPositionLimit(BoxLimit):
    """Keep ``q_min <= q <= q_max`` [rad].

    Args:
        robot: robot with ``q_min``, ``q_max`` (n,) [rad] (or pass ``q_min``/``q_max`` directly).
        gain: damper gain gamma in (0, 1].
        q_min, q_max: override the robot's limits (n,) [rad].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    def __init__(self, robot=None, gain: float = 0.5, q_min=None, q_max=None, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        if robot is None and (q_min is None or q_max is None):
            raise InvalidValueError("JointPositionLimit needs a robot or both q_min and q_max (n,) [rad]")
        q_min = robot.q_min if q_min is None else q_min
        q_max = robot.q_max if q_max is None else q_max
        self.q_min, self.q_max = ordered_bounds("joint position", q_min, q_max)
        self.gain = check_gain("JointPositionLimit gain", gain)

    def compute_bounds(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        k = self.gain / dt
        return k * (self.q_min - state.q), k * (self.q_max - state.q)
