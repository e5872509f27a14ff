r"""Posture (joint centering) objective: move toward a reference configuration.

.. math:: \tfrac12 w \|\dot q - k (q_{ref} - q)\|^2

a secondary task that, in the remaining freedom of the visual task, keeps the joints away from their
limits (the QP counterpart of the redundancy term of Chaumette 2014, eqs. 9-10). Default reference:
the middle of the joint range.
"""

from __future__ import annotations

import numpy as np

from ..._compiled import compiled
from ..._validation import as_finite, positive_number
from ...errors import InvalidShapeError
from .base import Objective


@compiled
def add_posture(H, c, w, wk, q_ref, q):
    """``H += diag(w)``, ``c -= wk (q_ref - q)`` (all (n,); ``wk = w k``): the kernel of
    :class:`PostureObjective`. A joint whose ``q_ref`` is NaN (the middle of a range it does not have)
    gets no term."""
    for i in range(c.shape[0]):
        if q_ref[i] == q_ref[i]:
            H[i, i] += w[i]
            c[i] -= wk[i] * (q_ref[i] - q[i])


class PostureObjective(Objective):
    """Drive the joints toward ``q_ref`` at rate ``rate`` [1/s].

    Args:
        q_ref: reference configuration (n,) [rad]; ``None`` uses ``(q_min + q_max) / 2`` of the robot
            (a joint without a finite range, a continuous one, then has no posture term).
        rate: convergence rate k [1/s], > 0.
        weight: weight w of the term, scalar or per joint (n,).

    ``q_ref``, ``rate`` and ``weight`` may be reassigned between steps (checked again).
    """

    def __init__(self, q_ref=None, rate: float = 1.0, weight=1e-3):
        super().__init__(weight)
        self.q_ref = q_ref
        self.rate = rate

    @property
    def q_ref(self) -> np.ndarray | None:
        """Reference configuration (n,) [rad], or ``None`` (middle of the range)."""
        return self._q_ref

    @q_ref.setter
    def q_ref(self, value) -> None:
        self._q_ref = None if value is None else as_finite("q_ref", value, ndim=1)

    @property
    def rate(self) -> float:
        """Convergence rate k [1/s]."""
        return self._rate

    @rate.setter
    def rate(self, value: float) -> None:
        self._rate = positive_number("PostureObjective rate [1/s]", value)

    def reference(self, context) -> np.ndarray:
        """``q_ref`` (n,) [rad], or the middle of the robot's joint range."""
        if self._q_ref is not None:
            return self._q_ref
        robot = context.robot
        found = self._middle  # kept while the robot's limit arrays are the same objects
        if found is None or found[0] is not robot.q_min or found[1] is not robot.q_max:
            lo, hi = np.asarray(robot.q_min, dtype=float), np.asarray(robot.q_max, dtype=float)
            with np.errstate(invalid="ignore"):  # (-inf + inf: NaN, as for a side that is infinite below)
                middle = np.where(np.isfinite(lo) & np.isfinite(hi), 0.5 * (lo + hi), np.nan)
            found = self._middle = (robot.q_min, robot.q_max, middle)
        return found[2]

    kernel = staticmethod(add_posture)

    @property
    def kernel_inputs(self) -> dict | None:
        """``{3: "q"}`` with a given ``q_ref``; ``None`` for the middle of the robot's range (read from
        the step's robot)."""
        return None if self._q_ref is None else {3: "q"}

    _products = None  # (weight, rate, n, w (n,), w k (n,))
    _middle = None  # (q_min, q_max, their middle)
    _derived = Objective._derived | {"_products", "_middle"}

    def kernel_args(self, context, dt: float) -> tuple:
        """``(w (n,), w k (n,), q_ref (n,), q (n,))``: ``H += W``, ``c -= W k (q_ref - q)`` (W = w,
        diagonal)."""
        n = context.nv
        found = self._products
        if found is None or found[0] is not self._weight or found[1] != self._rate or found[2] != n:
            w = self._weight
            w = np.full(n, w) if w.__class__ is float else w
            if w.shape != (n,):
                raise InvalidShapeError(f"PostureObjective weight must be a scalar or ({n},), got {w.shape}")
            found = self._products = (self._weight, self._rate, n, w, w * self._rate)
        q_ref = self.reference(context)
        if q_ref.shape != (n,):
            raise InvalidShapeError(f"PostureObjective q_ref must have shape ({n},), got {q_ref.shape}")
        return found[3], found[4], q_ref, context.q
