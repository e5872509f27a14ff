r"""Small dense linear algebra of a control step: the SVD and the pseudo-inverse of a task Jacobian.

A step's task Jacobian is small (8 x 7 for four image points on a 7-dof arm), where LAPACK's
``dgesdd`` spends most of its time in setup (~18 us on a slow machine for 8 x 7). For such sizes the
SVD here is one-sided Jacobi (Hestenes 1958; Demmel & Veselic 1992), compiled by
:func:`~qpservo._compiled.compiled`: plane rotations orthogonalize the rows of :math:`J^\top`
(:math:`k \ge n`) or of :math:`J` (:math:`k < n`), the smaller side, until every pair is orthogonal
to working precision,

.. math:: |a_i^\top a_j| \le \epsilon\, \|a_i\|\, \|a_j\| \quad \text{for all } i < j,

then :math:`\sigma_i = \|a_i\|`. Like Eigen's ``JacobiSVD``, this is accurate to a few ulps (singular
values to high relative accuracy), sorted in decreasing order as LAPACK's. The matrix is first
scaled by a power of two (exact), so entries near the overflow or underflow thresholds are safe.

Above :data:`JACOBI_MAX_SIZE` (the smaller side), or without numba, the same functions call LAPACK
(``np.linalg.svd``), which wins there.
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import COMPILED, compiled

#: Largest smaller side min(k, n) solved by the Jacobi kernel; LAPACK above (and without numba).
JACOBI_MAX_SIZE = 24

#: Sweeps after which the Jacobi kernel stops even if some pair is not orthogonal to working precision
#: (never reached in practice: a handful of sweeps converge quadratically).
MAX_SWEEPS = 60

_EPS = float(np.finfo(float).eps)


@compiled
def _jacobi_rows(D, R, nrm):
    """One-sided Jacobi in place: rotate pairs of rows of ``D`` (m, p) until they are orthogonal,
    applying the same rotations to ``R`` (m, m) (start from I: R then holds the rotation's rows).
    ``nrm`` (m,) receives the squared row norms of the result. Returns the sweeps used."""
    m, p = D.shape
    tol = _EPS
    for sweep in range(MAX_SWEEPS):
        for i in range(m):  # exact norms at the start of every sweep, updated by each rotation
            acc = 0.0
            for c in range(p):
                acc += D[i, c] * D[i, c]
            nrm[i] = acc
        rotated = False
        for i in range(m - 1):
            for j in range(i + 1, m):
                alpha, beta = nrm[i], nrm[j]
                gamma = 0.0
                for c in range(p):
                    gamma += D[i, c] * D[j, c]
                if gamma == 0.0 or abs(gamma) <= tol * math.sqrt(alpha) * math.sqrt(beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                if abs(zeta) > 1e150:  # zeta^2 would overflow: t = 1 / (2 zeta) to working precision
                    t = 0.5 / zeta
                else:
                    t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for c in range(p):
                    di, dj = D[i, c], D[j, c]
                    D[i, c] = cs * di - sn * dj
                    D[j, c] = sn * di + cs * dj
                for c in range(m):
                    ri, rj = R[i, c], R[j, c]
                    R[i, c] = cs * ri - sn * rj
                    R[j, c] = sn * ri + cs * rj
                # the smaller norm decreases by |t gamma|: recomputed exactly when that cancels most
                # of it (the update's rounding would then dominate it)
                nrm[i] = alpha - t * gamma
                nrm[j] = beta + t * gamma
                for r in (i, j):
                    if nrm[r] < 0.01 * min(alpha, beta):
                        acc = 0.0
                        for c in range(p):
                            acc += D[r, c] * D[r, c]
                        nrm[r] = acc
        if not rotated:
            return sweep + 1
    for i in range(m):
        acc = 0.0
        for c in range(p):
            acc += D[i, c] * D[i, c]
        nrm[i] = acc
    return MAX_SWEEPS


@compiled
def _power_of_two_scale(A):
    """``(f1, f2)``, two powers of two with ``f1 f2 max|A|`` in [0.5, 1) (1, 1 when A is zero):
    ``A f1 f2`` is exact, and split in two factors so that neither over- nor underflows."""
    big = 0.0
    for v in A.ravel():
        a = abs(v)
        if a > big:
            big = a
    if big == 0.0:
        return 1.0, 1.0
    ex = math.frexp(big)[1]  # big = m 2^ex, m in [0.5, 1)
    half = -ex // 2
    return 2.0**half, 2.0 ** (-ex - half)


@compiled
def _jacobi_factors(A):
    """Jacobi SVD factors of A (k, n), unsorted: ``(D, R, sigma, transposed, f1, f2)``.

    ``D`` (m, p) holds the orthogonalized rows of ``f1 f2 A^T`` (k >= n) or of ``f1 f2 A`` (k < n),
    m = min(k, n); ``R`` (m, m) the rotation; ``sigma`` (m,) the singular values of the scaled matrix.
    For k >= n (not transposed): ``D[i] = sigma_i u_i``, ``R[i] = v_i``; for k < n: ``D[i] = sigma_i
    v_i``, ``R[i] = u_i``.
    """
    k, n = A.shape
    f1, f2 = _power_of_two_scale(A)
    transposed = k < n
    if transposed:
        D = (A * f1) * f2
    else:
        D = np.ascontiguousarray(A.T) * f1 * f2
    m = D.shape[0]
    R = np.eye(m)
    nrm = np.empty(m)
    _jacobi_rows(D, R, nrm)
    sigma = np.sqrt(nrm)
    return D, R, sigma, transposed, f1, f2


@compiled
def jacobi_svd(A):
    """Thin SVD ``(U (k, m), s (m,), Vt (m, n))`` of a finite A (k, n), m = min(k, n), by one-sided
    Jacobi, ``s`` in decreasing order (as ``np.linalg.svd(A, full_matrices=False)``). A column of U
    or V of a zero singular value is a unit vector orthogonal to the others only for the rotated side
    (V for k >= n, U for k < n); on the other side it is zero."""
    k, n = A.shape
    D, R, sigma, transposed, f1, f2 = _jacobi_factors(A)
    m = D.shape[0]
    order = np.argsort(-sigma, kind="mergesort")
    s = np.empty(m)
    U = np.zeros((k, m))
    Vt = np.zeros((m, n))
    for o in range(m):
        i = order[o]
        si = sigma[i]
        s[o] = si / f1 / f2
        inv = 1.0 / si if si > 0.0 else 0.0
        if transposed:  # D[i] = sigma_i v_i, R[i] = u_i
            U[:, o] = R[i]
            Vt[o] = D[i] * inv
        else:  # D[i] = sigma_i u_i, R[i] = v_i
            U[:, o] = D[i] * inv
            Vt[o] = R[i]
    return U, s, Vt


@compiled
def jacobi_pinv_solve(J, e, threshold):
    r"""Pseudo-inverse of a (k, n) J with ViSP's rank threshold, and :math:`J^+ e`, in one call.

    Singular values not above ``threshold`` times the largest count as 0 (as ViSP
    ``vpMatrix::pseudoInverse``). First checks that every entry of J and e (k,) is finite.

    Returns:
        ``(finite, J_pinv (n, k), rank, Vr (n, rank), J_pinv @ e (n,))``: ``Vr`` an orthonormal
        basis of the row space of J (columns in decreasing singular-value order), so that
        :math:`J^+ J = V_r V_r^\top`. When ``finite`` is False the other outputs are zeros.
    """
    k, n = J.shape
    finite = True
    for v in J.ravel():
        if not math.isfinite(v):
            finite = False
    for v in e:
        if not math.isfinite(v):
            finite = False
    if not finite:
        return False, np.zeros((n, k)), 0, np.zeros((n, 0)), np.zeros(n)
    D, R, sigma, transposed, f1, f2 = _jacobi_factors(J)
    m = D.shape[0]
    order = np.argsort(-sigma, kind="mergesort")
    rank = 0
    if m and sigma[order[0]] > 0.0:
        cut = threshold * sigma[order[0]]
        for o in range(m):
            if sigma[order[o]] > cut:
                rank += 1
    J_pinv = np.zeros((n, k))
    Vr = np.empty((n, rank))
    for o in range(rank):
        i = order[o]
        si = sigma[i]
        w = 1.0 / (si * si)
        if transposed:  # sum of v_i u_i^T / sigma_i with D[i] = sigma_i v_i, R[i] = u_i
            Vr[:, o] = D[i] * (1.0 / si)
            for r in range(n):
                a = D[i, r] * w
                for c in range(k):
                    J_pinv[r, c] += a * R[i, c]
        else:  # D[i] = sigma_i u_i, R[i] = v_i
            Vr[:, o] = R[i]
            for r in range(n):
                a = R[i, r] * w
                for c in range(k):
                    J_pinv[r, c] += a * D[i, c]
    # J = (f1 f2)^-1 J_scaled, so J^+ = f1 f2 J_scaled^+
    for r in range(n):
        for c in range(k):
            J_pinv[r, c] = J_pinv[r, c] * f1 * f2
    e1 = np.zeros(n)
    for r in range(n):
        acc = 0.0
        for c in range(k):
            acc += J_pinv[r, c] * e[c]
        e1[r] = acc
    return True, J_pinv, rank, Vr, e1


def uses_jacobi(shape: tuple) -> bool:
    """Whether a matrix of ``shape`` (k, n) goes to the Jacobi kernel (compiled, min(k, n) <=
    :data:`JACOBI_MAX_SIZE`, not empty) rather than to LAPACK."""
    return COMPILED and 0 < min(shape) <= JACOBI_MAX_SIZE


def svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``(U (k, m), s (m,), Vt (m, n))`` of a finite float A (k, n), m = min(k, n), s in
    decreasing order: :func:`jacobi_svd` for small matrices, ``np.linalg.svd`` otherwise."""
    A = np.ascontiguousarray(A, dtype=float)
    if uses_jacobi(A.shape):
        return jacobi_svd(A)
    return np.linalg.svd(A, full_matrices=False)


def _lapack_pinv_solve(J, e, threshold):
    """:func:`jacobi_pinv_solve` through LAPACK (large matrices, or numba missing)."""
    k, n = J.shape
    if not (math.isfinite(np.vdot(J, J) + np.vdot(e, e)) or (np.isfinite(J).all() and np.isfinite(e).all())):
        return False, np.zeros((n, k)), 0, np.zeros((n, 0)), np.zeros(n)
    U, s, Vt = np.linalg.svd(J, full_matrices=False)
    sv = s.tolist()  # decreasing: the rank is the number of values above the cut
    rank = 0
    if sv and sv[0] > 0:
        cut = threshold * sv[0]
        rank = sum(1 for v in sv if v > cut)
    Vr = Vt[:rank].T
    J_pinv = (Vr / s[:rank]) @ U[:, :rank].T
    return True, J_pinv, rank, Vr, J_pinv @ e


def pinv_solve(J: np.ndarray, e: np.ndarray, threshold: float = 1e-6):
    r"""Pseudo-inverse of J (k, n) with ViSP's rank threshold and :math:`J^+ e` for e (k,), one SVD.

    Args:
        J, e: C-contiguous float64 arrays (the callers have converted and shape-checked them).
        threshold: relative singular-value threshold in (0, 1) [-].

    Returns:
        ``(finite, J_pinv (n, k), rank, Vr (n, rank), J_pinv @ e (n,))`` as :func:`jacobi_pinv_solve`;
        ``finite`` False (and zeros) when J or e holds a NaN or an infinity.
    """
    if uses_jacobi(J.shape):
        return jacobi_pinv_solve(J, e, threshold)
    return _lapack_pinv_solve(J, e, threshold)
