r"""The fast path's QP build compiled with numba (optional: imported only when numba is installed).

One compiled call fills H, c, the field-of-view rows G and the bounds of the QP that
:class:`~qpservo.qp.fast.PointServoQP` builds with numpy, for N image points (seed eq. 6):

.. math::
    J = L_s J_c,\quad H = J^T J + \mu I,\quad c = \lambda J^T (s - s^*),\quad
    G = dt\, \mathrm{diag}(p_x, p_y) J,

bounds :math:`\max(-\dot q_{max}, k_q q_{min} - k_q q) \le \dot q \le \min(\dot q_{max}, k_q q_{max} - k_q q)`
and :math:`\gamma_f(\text{lo} - u) \le G \dot q \le \gamma_f(\text{hi} - u)`. Tested equal to the numpy build.
"""

from __future__ import annotations

import numpy as np
from numba import njit

WARM = False  # set by qpservo.qp.fast.compiled_fill once warm_up() ran


@njit(cache=True)
def fill_point_qp(Jc, s, Z, s_desired, gain, mu, kq, q, joint, rows, J, H, c, G, upper, lower):  # pragma: no cover
    """Fill J (2N, n), H (n, n), c (n,), G (2N, n), upper/lower (n + 2N,) in place.

    ``joint`` (3, n): kq q_max, kq q_min, v_max; ``rows`` (4, 2N): gamma (px, py), gamma (hi - center),
    gamma (lo - center), dt (px, py).
    """
    n_points = Z.shape[0]
    n = Jc.shape[1]
    k = 2 * n_points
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
            acc += J[r, a] * (s[r] - s_desired[r])
        c[a] = gain * acc
        u = joint[0, a] - kq * q[a]
        upper[a] = u if u < joint[2, a] else joint[2, a]
        lo = joint[1, a] - kq * q[a]
        lower[a] = lo if lo > -joint[2, a] else -joint[2, a]
    for r in range(k):
        t = rows[0, r] * s[r]
        upper[n + r] = rows[1, r] - t
        lower[n + r] = rows[2, r] - t
        for j in range(n):
            G[r, j] = J[r, j] * rows[3, r]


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
    work = [np.zeros((k, n)), np.zeros((n, n)), np.zeros(n), np.zeros((k, n)), np.zeros(n + k),
            np.zeros(n + k)]
    fill_point_qp(np.zeros((6, n)), s, Z, np.zeros(k), 1.0, 1.0, 1.0, np.zeros(n), np.zeros((3, n)),
                  np.zeros((4, k)), *work)
    clip_command(np.zeros(n), np.zeros(n + k), np.zeros(n + k), np.zeros(n))
