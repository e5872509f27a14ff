r"""Damping (Levenberg-Marquardt / minimum-norm) term :math:`\tfrac12 \mu \|\dot q\|^2`, ``H = mu I``."""

from __future__ import annotations

import numpy as np

from ..._validation import read_only
from ...errors import InvalidShapeError
from .base import Objective, diagonal_kernel


class DampingObjective(Objective):
    r"""Penalize joint velocities: :math:`\tfrac12 \mu \|\dot q\|^2` with :math:`\mu` = ``weight``
    (scalar or per joint (n,))."""

    _diagonal = None
    _derived = Objective._derived | {"_diagonal"}
    kernel = staticmethod(diagonal_kernel)
    kernel_inputs: dict = {}  # mu only

    def kernel_args(self, context, dt: float) -> tuple:
        """``(mu (n,),)``: ``mu`` added to the diagonal of H (n, n)."""
        w = self._weight
        if w.__class__ is float:  # the scalar as a (n,) vector, kept while n and mu are unchanged
            diag = self._diagonal
            if diag is None or diag.shape[0] != context.nv or diag[0] != w:
                diag = self._diagonal = read_only(np.full(context.nv, w))
            w = diag
        elif w.shape != (context.nv,):
            raise InvalidShapeError(f"DampingObjective weight must be a scalar or ({context.nv},), got {w.shape}")
        return (w,)
