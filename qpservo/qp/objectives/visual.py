r"""The visual servoing term of the QP law (Chaumette 2014, eq. 8, as a least-squares objective).

.. math:: \tfrac12 \| J_s \dot q + \lambda e - ff \|^2_W

with :math:`J_s = L_s J_c` (k, n), e (k,) the task error, :math:`\lambda` [1/s] the gain and ``ff``
(k,) the feed-forward :math:`\dot s^* - \widehat{\partial s/\partial t}`. Without constraints its
minimum-norm minimizer is the classic law :math:`\dot q = -\lambda J_s^+ e + J_s^+ ff`
(Chaumette & Hutchinson 2006).
"""

from __future__ import annotations

from ..._compiled import compiled
from .base import Objective, add_least_squares


@compiled
def add_tracking(H, c, J, W, e, gain, ff, unit_weight):
    r"""``H += J^T W J``, ``c -= J^T W b`` with ``b = -gain e (+ ff)``: the visual term for J (k, n), W
    (k,), e (k,) and ff (k,) or ``None`` (the kernel of :class:`VisualObjective`)."""
    b = -gain * e
    if ff is not None:
        b = b + ff
    add_least_squares(J, W, b, H, c, unit_weight)


class VisualObjective(Objective):
    """Track the visual task: ``J q_dot = -lambda e + ff``.

    Args:
        weight: scalar or (k,) per-row weights W of the error rows.
    """

    kernel = staticmethod(add_tracking)

    kernel_inputs = {0: "task_jacobian", 2: "error", 3: "gain", 4: "kernel_feedforward"}

    def kernel_args(self, context, dt: float) -> tuple:
        """``(J, W, e, lambda, ff, W is all ones)``: ``H += J^T W J``, ``c -= J^T W b`` with
        ``b = -lambda e + ff``; ``ff`` is zeros (k,) without a feed-forward, so that the arguments'
        types do not change when a loop starts passing one (a composed step would compile again)."""
        J = context.task_jacobian
        W, unit = self._kernel_weights(J.shape[0])
        return J, W, context.error, context.gain, context.kernel_feedforward, unit
