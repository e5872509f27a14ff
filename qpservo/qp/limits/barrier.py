r"""Barrier (velocity damper) limits: one base for every constraint on a quantity of the state.

A barrier term supplies a quantity :math:`y(q)` (m,), its Jacobian :math:`\partial y/\partial q`
(m, n) and an interval :math:`[y_{min}, y_{max}]`; the base turns them into the rows

.. math:: \gamma\,(y_{min} - y) \le dt\, \frac{\partial y}{\partial q}\, \dot q \le \gamma\,(y_{max} - y)

the predicted change of y over one period, in the units of y, limited to a fraction
:math:`\gamma \in (0, 1]` of the distance to each side (Faverjon & Tournassoud 1987; Kanoun 2011):
with :math:`\gamma = 1` the next value's first-order prediction stays inside, with :math:`\gamma < 1`
y slows down smoothly as it approaches a side. Infinite sides give one-sided rows. This is pink's
barrier idea (h(q) >= 0 and dh/dq) in its damper form; a new constraint of this kind is one small
subclass.

The rows hold to first order: the true next value may pass a side by the one-step remainder, at most
:math:`dt^2/2 \max |\ddot y|` over the step (2.2 to 4.4 px for image points at dt = 0.04 s in the
Panda IBVS loop of docs/conventions.md, "QP law"; it scales as :math:`dt^2`). A quantity linear in q
(the joint positions) has none.
"""

from __future__ import annotations

import numpy as np

from ..._compiled import compiled
from .base import Limit, check_gain


@compiled
def damped_rows(G, lower, upper, y, dy_dq, dt, y_min, y_max, k):
    """``G = dt dy/dq`` (m, n), ``lower = k (y_min - y)``, ``upper = k (y_max - y)`` (m,), in place
    (one pass, no temporary): the row kernel of every :class:`Barrier`."""
    m, n = dy_dq.shape
    for r in range(m):
        for j in range(n):
            G[r, j] = dt * dy_dq[r, j]
        lower[r] = k * (y_min[r] - y[r])
        upper[r] = k * (y_max[r] - y[r])


@compiled
def damped_bounds(lower, upper, y, y_min, y_max, k):
    """``lower = k (y_min - y)``, ``upper = k (y_max - y)`` (m,), in place."""
    for r in range(y.shape[0]):
        lower[r] = k * (y_min[r] - y[r])
        upper[r] = k * (y_max[r] - y[r])


class Barrier(Limit):
    r"""Damped interval on :math:`y(q)` (module docstring).

    Subclasses implement :meth:`barrier` (``y`` and its Jacobian at this step) and :meth:`interval`
    (``y_min``, ``y_max``, built once in the constructor where they are constant).

    Args:
        gain: damper gain :math:`\gamma` in (0, 1].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    row_kernel = staticmethod(damped_rows)

    def __init__(self, gain: float = 0.5, soft: bool = False, slack_weight: float = 1e4):
        super().__init__(soft, slack_weight)
        self.gain = gain

    @property
    def gain(self) -> float:
        r"""Damper gain :math:`\gamma` in (0, 1]."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        self._gain = check_gain(f"{type(self).__name__} gain", value)

    def barrier(self, context) -> tuple[np.ndarray, np.ndarray]:
        """``(y (m,), dy/dq (m, n))`` at this step."""
        raise NotImplementedError

    def interval(self, context) -> tuple[np.ndarray, np.ndarray]:
        """``(y_min (m,), y_max (m,))`` (``-inf`` / ``inf`` for a missing side)."""
        raise NotImplementedError

    def num_rows(self, context) -> int:
        return self.interval(context)[0].shape[0]

    def barrier_rows(self, context) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(y, dy/dq, y_min, y_max)`` of this step: :meth:`barrier` and :meth:`interval` (a term
        whose interval depends on the state computes all four at once instead)."""
        y, dy_dq = self.barrier(context)
        return (y, dy_dq, *self.interval(context))

    def row_kernel_args(self, context, dt: float) -> tuple:
        """``(y, dy/dq, dt, y_min, y_max, gain)`` of :func:`damped_rows` (:meth:`barrier_rows`)."""
        y, dy_dq, y_min, y_max = self.barrier_rows(context)
        return (y, dy_dq, dt, y_min, y_max, self._gain)
