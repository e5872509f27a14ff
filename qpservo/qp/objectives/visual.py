r"""The visual servoing term of the QP law (seed eq. 8 written as a least-squares objective).

.. math:: \tfrac12 \| J_s \dot q + \lambda e - ff \|^2_W

with :math:`J_s = L_s J_c` (k, n), e (k,) the task error, :math:`\lambda` [1/s] the gain and ``ff``
(k,) the feed-forward :math:`\dot s^* - \widehat{\partial s/\partial t}`. Without constraints its
minimum-norm minimizer is the classic law :math:`\dot q = -\lambda J_s^+ e + J_s^+ ff`
(Chaumette & Hutchinson 2006).
"""

from __future__ import annotations

import numpy as np

from ..state import ServoState
from .base import Objective


class VisualObjective(Objective):
    """Track the visual task: ``J q_dot = -lambda e + ff``.

    Args:
        weight: scalar or (k,) per-row weights W of the error rows.
    """

    def target(self, state: ServoState) -> np.ndarray:
        """Desired task rate ``b = -lambda e + ff`` (k,)."""
        b = -state.gain * state.error
        if state.feedforward is not None:
            b = b + state.feedforward
        return b

    def compute_qp_objective(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        return self.least_squares(state.J, self.target(state), self.weight)
