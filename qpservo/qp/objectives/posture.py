r"""Posture (joint centering) objective: move toward a reference configuration.

.. math:: \tfrac12 w \|\dot q - k (q_{ref} - q)\|^2

a secondary task that, in the remaining freedom of the visual task, keeps the joints away from their
limits (the QP counterpart of the seed's redundancy term, eqs. 9-10). Default reference: the middle
of the joint range.
"""

from __future__ import annotations

import numpy as np

from ..._validation import as_finite
from ...errors import InvalidValueError
from ..state import ServoState
from .base import Objective


class PostureObjective(Objective):
    """Drive the joints toward ``q_ref`` at rate ``rate`` [1/s].

    Args:
        q_ref: reference configuration (n,) [rad]; ``None`` uses ``(q_min + q_max) / 2`` of the robot.
        rate: convergence rate k [1/s], > 0.
        weight: weight w of the term.
    """

    def __init__(self, q_ref=None, rate: float = 1.0, weight=1e-3):
        super().__init__(weight)
        self.q_ref = None if q_ref is None else as_finite("q_ref", q_ref, ndim=1)
        if not np.isfinite(rate) or rate <= 0:
            raise InvalidValueError(f"PostureObjective rate must be finite and > 0 [1/s], got {rate}")
        self.rate = float(rate)

    def reference(self, state: ServoState) -> np.ndarray:
        """``q_ref`` (n,) [rad], or the middle of the robot's joint range."""
        if self.q_ref is not None:
            return self.q_ref
        return 0.5 * (np.asarray(state.robot.q_min) + np.asarray(state.robot.q_max))

    def compute_qp_objective(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        n = state.nv
        b = self.rate * (self.reference(state) - state.q)
        return self.least_squares(np.eye(n), b, self.weight)
