r"""Joint position limits as velocity dampers (Faverjon & Tournassoud 1987; Kanoun 2011).

The barrier of :mod:`~qpservo.qp.limits.barrier` on :math:`y = q` (identity Jacobian), i.e. the bounds

.. math:: \gamma \frac{q_{min} - q}{dt} \le \dot q \le \gamma \frac{q_{max} - q}{dt}

With :math:`\gamma = 1` the next position :math:`q + \dot q\, dt` stays in the range; with
:math:`\gamma < 1` a joint slows down smoothly as it approaches its limit.
"""

from __future__ import annotations

import numpy as np

from ..._validation import ordered_bounds
from ...errors import InvalidShapeError, InvalidValueError
from .barrier import Barrier, damped_bounds
from .base import BoxLimit


class JointPositionLimit(BoxLimit, Barrier):
    """Keep ``q_min <= q <= q_max`` [rad].

    Args:
        robot: robot with ``q_min``, ``q_max`` (n,) [rad] (or pass ``q_min``/``q_max`` directly).
        gain: damper gain gamma in (0, 1].
        q_min, q_max: override the robot's limits (n,) [rad]; ``-inf`` / ``+inf`` for a joint without
            a limit on that side (a continuous joint, as ``Robot.q_min`` / ``q_max`` give it).
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (soft rows in [rad/s]).

    ``q_min``, ``q_max`` and ``gain`` may be reassigned between steps (checked again).
    """

    unit = "rad"

    def __init__(self, robot=None, gain: float = 0.5, q_min=None, q_max=None, soft=False, slack_weight=1e4):
        Barrier.__init__(self, gain, soft, slack_weight)
        if robot is None and (q_min is None or q_max is None):
            raise InvalidValueError("JointPositionLimit needs a robot or both q_min and q_max (n,) [rad]")
        self._bounds = ordered_bounds("joint position", robot.q_min if q_min is None else q_min,
                                      robot.q_max if q_max is None else q_max, unbounded=True)

    @property
    def q_min(self) -> np.ndarray:
        """Lower joint limits (n,) [rad]."""
        return self._bounds[0]

    @q_min.setter
    def q_min(self, value) -> None:
        self._bounds = ordered_bounds("joint position", value, self._bounds[1], unbounded=True)

    @property
    def q_max(self) -> np.ndarray:
        """Upper joint limits (n,) [rad]."""
        return self._bounds[1]

    @q_max.setter
    def q_max(self, value) -> None:
        self._bounds = ordered_bounds("joint position", self._bounds[0], value, unbounded=True)

    def barrier(self, context):
        return context.q, np.eye(context.nv)

    def interval(self, context):
        return self._bounds

    bounds_kernel = staticmethod(damped_bounds)
    kernel_inputs: dict = {0: "q"}

    def bounds_kernel_args(self, context, dt: float) -> tuple:
        """``(q, q_min, q_max, k)`` with ``k = gain / dt``: the damped bounds
        ``k (q_min - q) <= q_dot <= k (q_max - q)`` [rad/s]."""
        q, (q_min, q_max) = context.q, self._bounds
        if q.shape != q_min.shape:
            raise InvalidShapeError(f"JointPositionLimit has {q_min.shape[0]} joints, q {q.shape[0]}")
        return (q, q_min, q_max, self._gain / dt)
