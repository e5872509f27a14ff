r"""The fast path's QP build compiled with numba (optional: imported only when numba is installed).

One compiled call fills H, c, the field-of-view rows G and the bounds of the QP that
:class:`~qpservo.qp.fast.PointServoQP` builds with numpy, for N image points (seed eq. 6):

.. math::
    J = L_s J_c,\quad H = J^T J + \mu I,\quad c = \lambda J^T (s - s^*),\quad
    G = dt\, \mathrm{diag}(p_x, p_y) J,\quad
    \text{upper} = \min(a - b z,\ \text{cap}),\quad \text{lower} = \max(l - b z,\ -\text{cap})

with :math:`z = (q, s)` and the rows a, l, b, cap of the constant block
(:data:`~qpservo.qp.fast.CONST_ROWS`, formulas in :mod:`qpservo.qp.fast`). Tested equal to the
numpy build. The arguments are packed (one constant block, one work buffer) because numba's
dispatch costs about 0.15 us per array argument (16 arguments took ~2.7 us, these 8 ~1.4 us).
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .fast import (
    CAP,
    OFFSET_LOWER,
    OFFSET_UPPER,
    ROW_SCALE,
    S_DESIRED,
    SLOPE,
    split_work,
    work_size,
)

WARM = False  # set by qpservo.qp.fast.compiled_fill once warm_up() ran

_split_work = njit(cache=True)(split_work)


@njit(cache=True)
def fill_point_qp(Jc, s, Z, q, gain, mu, const, work):  # pragma: no cover
    """Fill the views J (2N, n), H (n, n), c (n,), G (2N, n), upper/lower (n + 2N,) of ``work``
    (:func:`~qpservo.qp.fast.split_work`) from Jc (6, n), s (2N,) [-], Z (N,) [m], q (n,) [rad],
    gain lambda [1/s], damping mu and the constant block ``const`` (6, n + 2N)."""
    n_points = Z.shape[0]
    n = Jc.shape[1]
    k = 2 * n_points
    J, H, c, G, upper, lower = _split_work(work, n, k)
    for i in range(n_points):
        x = s[2 * i]
        y = s[2 * i + 1]
        iZ = 1.0 / Z[i]
        lx0, lx2, lx3, lx4, lx5 = -iZ, x * iZ, x * y, -(1.0 + x * x), y
        ly1, ly2, ly3, ly4, ly5 = -iZ, y * iZ, 1.0 + y * y, -x * y, -x
        for j in range(n):
            J[2 * i, j] = lx0 * Jc[0, j] + lx2 * Jc[2, j] + lx3 * Jc[3, j] + lx4 * Jc[4, j] + lx5 * Jc[5, j]
            J[2 * i + 1, j] = (ly1 * Jc[1, j] + ly2 * Jc[2, j] + ly3 * Jc[3, j] + ly4 * Jc[4, j]
                               + ly5 * Jc[5, j])
    for a in range(n):
        for b in range(a, n):
            acc = 0.0
            for r in range(k):
                acc += J[r, a] * J[r, b]
            H[a, b] = acc
            H[b, a] = acc
        H[a, a] += mu
        acc = 0.0
        for r in range(k):
            acc += J[r, a] * (s[r] - const[S_DESIRED, n + r])
        c[a] = gain * acc
    for i in range(n + k):
        bz = const[SLOPE, i] * (q[i] if i < n else s[i - n])
        cap = const[CAP, i]
        upper[i] = min(const[OFFSET_UPPER, i] - bz, cap)
        lower[i] = max(const[OFFSET_LOWER, i] - bz, -cap)
    for r in range(k):
        for j in range(n):
            G[r, j] = J[r, j] * const[ROW_SCALE, n + r]


@njit(cache=True)
def clip_command(x, lower, upper, out):  # pragma: no cover
    """``out = clip(x, lower[:n], upper[:n])`` (n,); False if x holds a non-finite value."""
    for i in range(x.shape[0]):
        v = x[i]
        if not np.isfinite(v):
            return False
        if v > upper[i]:
            v = upper[i]
        if v < lower[i]:
            v = lower[i]
        out[i] = v
    return True


def warm_up() -> None:
    """Compile (or load from numba's cache) both functions for the argument types of a control step
    (pinocchio's C-ordered Jacobian, a feature's read-only values), so the first step does not pay it."""
    n, k = 2, 2
    readonly = np.zeros(k), np.ones(k // 2)
    for a in readonly:
        a.flags.writeable = False
    s, Z = readonly
    const = np.zeros((6, n + k))
    const[CAP] = 1.0
    fill_point_qp(np.zeros((6, n)), s, Z, np.zeros(n), 1.0, 1.0, const, np.zeros(work_size(n, k)))
    clip_command(np.zeros(n), np.zeros(n + k), np.zeros(n + k), np.zeros(n))
