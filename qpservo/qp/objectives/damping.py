r"""Damping (Levenberg-Marquardt / minimum-norm) term :math:`\tfrac12 \mu \|\dot q\|^2`, ``H = mu I``."""

from __future__ import annotations

import numpy as np

from ..state import ServoState
from .base import Objective


class DampingObjective(Objective):
    r"""Penalize joint velocities: :math:`\tfrac12 \mu \|\dot q\|^2` with :math:`\mu` = ``weight``."""

    def compute_qp_objective(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(mu I (n, n), 0 (n,))`` (``diag(mu)`` for per-joint weights)."""
        n = state.nv
        w = self.weight if np.ndim(self.weight) == 0 else np.diag(self.weight)
        return np.eye(n) * w, np.zeros(n)
