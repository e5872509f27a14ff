r"""Small dense linear algebra of a control step: the SVD and the pseudo-inverse of a task Jacobian.

A step's task Jacobian is small (8 x 7 for four image points on a 7-dof arm), where LAPACK's
``dgesdd`` spends most of its time in setup (~18 us on a slow machine for 8 x 7). For such sizes the
SVD here is preconditioned one-sided Jacobi (Hestenes 1958; Demmel & Veselic 1992; Drmac & Veselic
2008), compiled by :func:`~qpservo._compiled.compiled`. With X the matrix or its transpose, whichever
is tall (p, m), p >= m:

1. Householder QR with column pivoting :math:`X P = Q R` (R (m, m));
2. plane rotations G of the rows of R until every pair is orthogonal to working precision,
   :math:`|d_i^\top d_j| \le \epsilon \|d_i\| \|d_j\|` for the rows :math:`d_i` of :math:`D = G R`;
3. :math:`X = \sum_i \sigma_i (Q g_i)(P d_i / \sigma_i)^\top` with :math:`\sigma_i = \|d_i\|`.

Like Eigen's ``JacobiSVD``, this is accurate to a few ulps, singular values sorted in decreasing
order as LAPACK's; the pivoting isolates a rank deficiency, so the sweeps converge in 3-5 sweeps.
The matrix is first scaled by a power of two (exact), so entries near the overflow or underflow
thresholds are safe.

Beyond :data:`JACOBI_MAX_SIZE` and :data:`JACOBI_MAX_WORK`, or without numba, the same functions call
LAPACK (``np.linalg.svd``), which wins there.
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import COMPILED, compiled
from ._validation import _finite_entries, all_finite
from .errors import InvalidShapeError

#: Largest smaller side m = min(k, n) solved by the Jacobi kernel, and largest p m^2 (p = max(k, n),
#: the QR's work): LAPACK above (measured: Jacobi 8 x 7 ~9 us vs LAPACK ~35; even at 2048 x 7 and
#: 24 x 24; LAPACK ahead at 32 x 32 and 200 x 24), and without numba.
JACOBI_MAX_SIZE = 24
JACOBI_MAX_WORK = 65536

#: Sweeps after which the Jacobi kernel stops even if some pair is not orthogonal to working precision
#: (never reached in practice: a handful of sweeps converge quadratically).
MAX_SWEEPS = 60

_EPS = float(np.finfo(float).eps)


@compiled
def _row_norm2(W, i, p):
    """Squared norm of ``W[i, :p]``."""
    acc = 0.0
    for c in range(p):
        acc += W[i, c] * W[i, c]
    return acc


@compiled
def _jacobi_rows(W, p, nrm):
    """One-sided Jacobi in place on ``W`` (m, p + m) = [D | R]: rotate pairs of rows until the rows
    of D (m, p) are orthogonal, the same rotations applied to R (start from I: R then holds the
    rotation's rows). ``nrm`` (m,) receives the squared row norms of D. Returns the sweeps used.

    A pair is left alone when its cosine is at most eps, or when one of its rows has a norm at most
    eps times the largest (zero to working precision: rotating it would only move rounding noise).
    """
    m, width = W.shape
    for sweep in range(MAX_SWEEPS):
        big = 0.0
        for i in range(m):  # exact norms at the start of every sweep, updated by each rotation
            nrm[i] = _row_norm2(W, i, p)
            big = max(big, nrm[i])
        negligible = _EPS * _EPS * big
        rotated = False
        for i in range(m - 1):
            for j in range(i + 1, m):
                alpha, beta = nrm[i], nrm[j]
                if alpha <= negligible or beta <= negligible:
                    continue
                gamma = 0.0
                for c in range(p):
                    gamma += W[i, c] * W[j, c]
                if abs(gamma) <= _EPS * math.sqrt(alpha) * math.sqrt(beta):
                    continue
                rotated = True
                zeta = (beta - alpha) / (2.0 * gamma)
                if abs(zeta) > 1e150:  # zeta^2 would overflow: t = 1 / (2 zeta) to working precision
                    t = 0.5 / zeta
                else:
                    t = (1.0 if zeta >= 0.0 else -1.0) / (abs(zeta) + math.sqrt(1.0 + zeta * zeta))
                cs = 1.0 / math.sqrt(1.0 + t * t)
                sn = cs * t
                for c in range(width):
                    wi, wj = W[i, c], W[j, c]
                    W[i, c] = cs * wi - sn * wj
                    W[j, c] = sn * wi + cs * wj
                # the smaller norm decreases by |t gamma|: recomputed exactly when that cancels most
                # of it (the update's rounding would then dominate it)
                floor = 0.01 * min(alpha, beta)
                nrm[i] = alpha - t * gamma
                if nrm[i] < floor:
                    nrm[i] = _row_norm2(W, i, p)
                nrm[j] = beta + t * gamma
                if nrm[j] < floor:
                    nrm[j] = _row_norm2(W, j, p)
        if not rotated:
            return sweep + 1
    for i in range(m):
        nrm[i] = _row_norm2(W, i, p)
    return MAX_SWEEPS


@compiled
def _power_of_two_scale(A):
    """``(f1, f2)``, two powers of two with ``f1 f2 max|A|`` in [0.5, 1) (1, 1 when A is zero):
    ``A f1 f2`` is exact, and split in two factors so that neither over- nor underflows."""
    big = 0.0
    for r in range(A.shape[0]):
        for c in range(A.shape[1]):
            big = max(big, abs(A[r, c]))
    if big == 0.0:
        return 1.0, 1.0
    ex = math.frexp(big)[1]  # big = m 2^ex, m in [0.5, 1)
    half = -ex // 2
    return 2.0**half, 2.0 ** (-ex - half)


@compiled
def _householder_qrcp(X, tau, perm):
    """Householder QR with column pivoting of X (p, m), p >= m, in place (LAPACK ``dgeqp3``'s
    factorization, norms recomputed at each step): ``X[:, perm] = Q R`` with R (m, m) upper
    triangular in X's upper triangle, and ``Q = H_0 ... H_{m-1}``, ``H_j = I - tau_j v_j v_j^T``,
    ``v_j = (0, ..., 0, 1, X[j+1:, j])``. Pivoting moves the columns of negligible norm last, so
    the Jacobi sweeps on the rows of R converge in a few sweeps."""
    p, m = X.shape
    for j in range(m):
        perm[j] = j
    for j in range(m):
        best, piv = -1.0, j
        for c in range(j, m):
            acc = 0.0
            for r in range(j, p):
                acc += X[r, c] * X[r, c]
            if acc > best:
                best, piv = acc, c
        if piv != j:
            for r in range(p):
                X[r, j], X[r, piv] = X[r, piv], X[r, j]
            perm[j], perm[piv] = perm[piv], perm[j]
        alpha = X[j, j]
        xnorm = 0.0
        for r in range(j + 1, p):
            xnorm += X[r, j] * X[r, j]
        xnorm = math.sqrt(xnorm)
        if xnorm == 0.0:  # already triangular in this column: H_j = I
            tau[j] = 0.0
            continue
        beta = -math.copysign(math.hypot(alpha, xnorm), alpha)
        tau[j] = (beta - alpha) / beta
        inv = 1.0 / (alpha - beta)
        for r in range(j + 1, p):
            X[r, j] *= inv
        X[j, j] = beta
        for c in range(j + 1, m):  # X[j:, c] -= tau v (v^T X[j:, c])
            w = X[j, c]
            for r in range(j + 1, p):
                w += X[r, j] * X[r, c]
            w *= tau[j]
            X[j, c] -= w
            for r in range(j + 1, p):
                X[r, c] -= w * X[r, j]


@compiled
def _apply_householder(X, tau, y, transpose):
    """``y <- Q^T y`` (``transpose``) or ``y <- Q y`` in place, y (p,), Q from :func:`_householder_qrcp`."""
    p, m = X.shape
    for step in range(m):
        j = step if transpose else m - 1 - step
        if tau[j] == 0.0:
            continue
        w = y[j]
        for r in range(j + 1, p):
            w += X[r, j] * y[r]
        w *= tau[j]
        y[j] -= w
        for r in range(j + 1, p):
            y[r] -= w * X[r, j]


@compiled
def _jacobi_factor(A, X, W, vectors, index, scale):
    r"""SVD factors of A (k, n) into the workspace of :func:`_workspace`, m = min(k, n), p = max(k, n).

    With :math:`X = f A` (k >= n) or :math:`f A^\top` (k < n), X (p, m), f = ``scale[0] scale[1]``
    a power of two (:func:`_power_of_two_scale`): Householder QR with column pivoting
    :math:`X P = Q R` (X keeps Q's reflectors, ``vectors[1]`` their tau, ``index[0]`` the
    permutation), then one-sided Jacobi on the rows of R (Drmac & Veselic 2008's preconditioned
    Jacobi): ``W`` (m, 2m) = [D | G] with :math:`G R = D`, the rows of D orthogonal. So
    :math:`X = \sum_i \sigma_i a_i b_i^\top` with :math:`\sigma_i = \|D_i\|` (``vectors[0]``),
    :math:`a_i = Q (G_i, 0)` and :math:`b_i[perm_c] = D_{ic} / \sigma_i`; ``index[1]`` orders the
    :math:`\sigma_i` decreasingly. For k >= n, u_i = a_i, v_i = b_i; for k < n, u_i = b_i, v_i = a_i.
    """
    k, n = A.shape
    f1, f2 = _power_of_two_scale(A)
    scale[0], scale[1] = f1, f2
    p, m = X.shape
    for r in range(p):
        for c in range(m):
            X[r, c] = (A[c, r] if k < n else A[r, c]) * f1 * f2
    _householder_qrcp(X, vectors[1], index[0])
    for i in range(m):
        for c in range(2 * m):
            W[i, c] = X[i, c] if i <= c < m else (1.0 if c == m + i else 0.0)
    sigma = vectors[0]
    _jacobi_rows(W, m, sigma)
    order = index[1]
    for i in range(m):
        sigma[i] = math.sqrt(sigma[i])
        order[i] = i
    for i in range(1, m):  # stable insertion sort by decreasing sigma (np.argsort compiles for long)
        cur, j = order[i], i
        while j > 0 and sigma[order[j - 1]] < sigma[cur]:
            order[j] = order[j - 1]
            j -= 1
        order[j] = cur


def _workspace(k: int, n: int):
    """``(X (p, m), W (m, 2m), vectors (2, m), index (2, m), scale (2,))`` for :func:`_jacobi_factor`
    of a (k, n) matrix, m = min(k, n), p = max(k, n)."""
    m, p = min(k, n), max(k, n)
    return np.empty((p, m)), np.empty((m, 2 * m)), np.empty((2, m)), np.empty((2, m), dtype=np.int64), np.empty(2)


@compiled
def _left_vector(X, W, vectors, i, out):
    """``out = a_i = Q (G_i, 0)`` (p,) of :func:`_jacobi_factor`."""
    m = W.shape[0]
    for r in range(out.shape[0]):
        out[r] = W[i, m + r] if r < m else 0.0
    _apply_householder(X, vectors[1], out, False)


@compiled
def _jacobi_svd_into(A, U, s, Vt):
    """The thin SVD of :func:`jacobi_svd` into U (k, m) and Vt (m, n), zeroed, and s (m,)."""
    k, n = A.shape
    m, p = min(k, n), max(k, n)
    X, W = np.empty((p, m)), np.empty((m, 2 * m))
    vectors, index, scale = np.empty((2, m)), np.empty((2, m), dtype=np.int64), np.empty(2)
    _jacobi_factor(A, X, W, vectors, index, scale)
    sigma, perm, order = vectors[0], index[0], index[1]
    a = np.empty(p)
    for o in range(m):
        i = order[o]
        si = sigma[i]
        s[o] = si / scale[0] / scale[1]
        inv = 1.0 / si if si > 0.0 else 0.0
        _left_vector(X, W, vectors, i, a)
        for c in range(m):
            if k < n:  # u_i = b_i, v_i = a_i
                U[perm[c], o] = W[i, c] * inv
            else:
                Vt[o, perm[c]] = W[i, c] * inv
        for r in range(p):
            if k < n:
                Vt[o, r] = a[r]
            else:
                U[r, o] = a[r]


def jacobi_svd(A):
    """Thin SVD ``(U (k, m), s (m,), Vt (m, n))`` of a finite A (k, n), m = min(k, n), by
    QR-preconditioned one-sided Jacobi (:func:`_jacobi_factor`), ``s`` in decreasing order (as
    ``np.linalg.svd(A, full_matrices=False)``). The left singular vectors of the tall side (U for
    k >= n, V for k < n) are orthonormal; on the other side, those of singular values at most eps
    times the largest are not orthogonalized (rounding noise, zero for an exact zero). One compiled
    pass into arrays made here (an array a kernel returns is boxed at every call)."""
    k, n = A.shape
    m = min(k, n)
    U, s, Vt = np.zeros((k, m)), np.empty(m), np.zeros((m, n))
    _jacobi_svd_into(A, U, s, Vt)
    return U, s, Vt


@compiled
def jacobi_solve(J, e, threshold, X, W, vectors, index, scale, out):
    r"""One SVD of J (k, n) into the workspace (:func:`_jacobi_factor`), the rank with ViSP's
    threshold and ``out = J^+ e`` (n,) for e (k,); returns the rank, or -1 (workspace and out
    untouched) when J or e holds a NaN or an infinity.

    Singular values not above ``threshold`` times the largest count as 0 (as ViSP
    ``vpMatrix::pseudoInverse``): :math:`J^+ e = \sum_{i < r} v_i\, (u_i^\top e) / \sigma_i`.
    """
    k, n = J.shape
    if not (_finite_entries(J) and _finite_entries(e)):
        return -1
    _jacobi_factor(J, X, W, vectors, index, scale)
    m = W.shape[0]
    sigma, perm, order = vectors[0], index[0], index[1]
    rank = 0
    if m and sigma[order[0]] > 0.0:
        cut = threshold * sigma[order[0]]
        while rank < m and sigma[order[rank]] > cut:
            rank += 1
    # below, u_i^T e / sigma_i^2 times D_i (= sigma_i b_i) gives the term v_i u_i^T e / sigma_i
    if k >= n:  # u_i = a_i: a_i^T e = G_i (Q^T e)[:m];  v_i = b_i
        y = np.empty(k)
        for c in range(k):
            y[c] = e[c]
        _apply_householder(X, vectors[1], y, True)
        out[:] = 0.0
        for o in range(rank):
            i = order[o]
            ue = 0.0
            for c in range(m):
                ue += W[i, m + c] * y[c]
            a = ue / (sigma[i] * sigma[i])
            for c in range(m):
                out[perm[c]] += W[i, c] * a
    else:  # u_i = b_i, v_i = a_i: J^+ e = Q (sum_i G_i (b_i^T e) / sigma_i, 0)
        out[:] = 0.0
        for o in range(rank):
            i = order[o]
            ue = 0.0
            for c in range(m):
                ue += W[i, c] * e[perm[c]]
            a = ue / (sigma[i] * sigma[i])
            for c in range(m):
                out[c] += W[i, m + c] * a
        _apply_householder(X, vectors[1], out, False)
    for r in range(n):  # the kernel factored f J (f a power of two): J^+ = f (f J)^+
        out[r] = out[r] * scale[0] * scale[1]
    return rank


@compiled
def jacobi_pinv(X, W, vectors, index, scale, rank, k, n):
    r"""``(J_pinv (n, k), Vr (n, rank))`` from the factors :func:`jacobi_solve` left in the workspace
    for a (k, n) J: :math:`J^+ = \sum_{i < r} v_i u_i^\top / \sigma_i` and ``Vr`` the v_i, an
    orthonormal basis of the row space of J (:math:`J^+ J = V_r V_r^\top`)."""
    p, m = X.shape
    sigma, perm, order = vectors[0], index[0], index[1]
    J_pinv = np.zeros((n, k))
    Vr = np.empty((n, rank))
    a = np.empty(p)
    b = np.empty(m)
    for o in range(rank):
        i = order[o]
        si = sigma[i]
        _left_vector(X, W, vectors, i, a)
        for c in range(m):
            b[perm[c]] = W[i, c] / si
        for r in range(n):
            vr = a[r] if k < n else b[r]
            Vr[r, o] = vr
            w = vr / si
            for c in range(k):
                J_pinv[r, c] += w * (b[c] if k < n else a[c])
    for r in range(n):  # J^+ = f (f J)^+
        for c in range(k):
            J_pinv[r, c] = J_pinv[r, c] * scale[0] * scale[1]
    return J_pinv, Vr


@compiled
def first_nonfinite(A, B):
    """0 when every entry of the 2-D arrays A and B is finite, else 1 (A holds a NaN or an
    infinity) or 2 (only B does): one call instead of a check per array."""
    if not _finite_entries(A):
        return 1
    return 0 if _finite_entries(B) else 2


@compiled
def _difference_into(a, b, out):
    """``out = a - b`` (see :func:`difference`)."""
    for i in range(a.shape[0]):
        out[i] = a[i] - b[i]


def difference(a, b):
    """``a - b`` for 1-D float arrays of one shape (k,), the result a new array: one compiled pass.
    At a step's sizes numpy's subtraction is dominated by its ufunc machinery, which in a control
    step cost ~4-10 us in sequence against a fraction of that for this loop (measured at 4 points:
    the task error)."""
    if a.shape != b.shape or a.ndim != 1:
        raise InvalidShapeError(f"difference of arrays of shapes {a.shape} and {b.shape}: (k,) and (k,) expected")
    out = np.empty(a.shape[0])
    _difference_into(a, b, out)
    return out


#: Rows of A up to which :func:`product` multiplies by loops (BLAS beyond: measured faster from
#: ~16-32 rows of 6 columns).
PRODUCT_LOOP_ROWS = 16


@compiled
def _product_into(A, B, out):
    """``out = A @ B`` (see :func:`product`)."""
    k, m = A.shape
    if k > PRODUCT_LOOP_ROWS:
        np.dot(A, B, out)
        return
    for r in range(k):
        for c in range(B.shape[1]):
            s = 0.0
            for i in range(m):
                s += A[r, i] * B[i, c]
            out[r, c] = s


_FLOAT64 = np.dtype(float)


def product(A, B):
    """``A @ B`` for 2-D float64 A (k, m), B (m, n): one compiled call, by loops up to
    :data:`PRODUCT_LOOP_ROWS` rows and BLAS beyond (e.g. the task Jacobian :math:`L J_c`, k = 2N).
    The result is made here and filled by the kernel: an array returned by a kernel is boxed at
    each call, which cost ~5 us per step in sequence, more than the product (measured at 4 points)."""
    if A.ndim != 2 or B.ndim != 2 or A.shape[1] != B.shape[0]:  # the loops do not check their indices
        raise InvalidShapeError(f"product of arrays of shapes {A.shape} and {B.shape}: (k, m) and (m, n) expected")
    if A.dtype != _FLOAT64 or B.dtype != _FLOAT64:  # (integer or float32 inputs: converted)
        A, B = np.asarray(A, dtype=float), np.asarray(B, dtype=float)
    out = np.empty((A.shape[0], B.shape[1]))
    _product_into(A, B, out)
    return out


@compiled
def _chain_product_into(A, B, C, out):
    """``out += A @ (B @ C)`` by loops (see :func:`chain_product`)."""
    l = A.shape[1]
    m, n = C.shape
    BC = np.zeros((l, n))
    for i in range(l):
        for j in range(m):
            b = B[i, j]
            for c in range(n):
                BC[i, c] += b * C[j, c]
    for i in range(A.shape[0]):
        for j in range(l):
            a = A[i, j]
            for c in range(n):
                out[i, c] += a * BC[j, c]


def chain_product(A, B, C):
    """``A @ (B @ C)`` for 2-D A (k, l), B (l, m), C (m, n), by compiled loops (no BLAS call per
    product: cheaper at a step's sizes, e.g. L cVe eJe with k = 8, l = m = 6, n = 7). The result is
    made here and filled by the kernel (an array returned by a kernel costs more)."""
    out = np.zeros((A.shape[0], C.shape[1]))
    _chain_product_into(A, B, C, out)
    return out


def uses_jacobi(shape: tuple) -> bool:
    """Whether a matrix of ``shape`` (k, n) goes to the Jacobi kernel (compiled, not empty, within
    :data:`JACOBI_MAX_SIZE` and :data:`JACOBI_MAX_WORK`) rather than to LAPACK."""
    m, p = min(shape), max(shape)
    return COMPILED and 0 < m <= JACOBI_MAX_SIZE and p * m * m <= JACOBI_MAX_WORK


def svd(A: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Thin SVD ``(U (k, m), s (m,), Vt (m, n))`` of a finite float A (k, n), m = min(k, n), s in
    decreasing order: :func:`jacobi_svd` for small matrices, ``np.linalg.svd`` otherwise."""
    A = np.ascontiguousarray(A, dtype=float)
    if uses_jacobi(A.shape):
        return jacobi_svd(A)
    return np.linalg.svd(A, full_matrices=False)


def kernel_array(a: np.ndarray) -> np.ndarray:
    """A float64 array ``a`` itself when C-contiguous and writeable, else a C-contiguous copy: the
    kernels are compiled for that one layout (a read-only or transposed array would compile them
    once more)."""
    flags = a.flags
    return a if flags.c_contiguous and flags.writeable else np.array(a, order="C")


class PseudoInverse:
    r"""Workspace of the pseudo-inverse of a (k, n) matrix with ViSP's rank threshold: one SVD per
    :meth:`solve`, :math:`J^+` and the row-space basis only when asked (:meth:`pinv`).

    The SVD is :func:`jacobi_solve`'s for small matrices (:func:`uses_jacobi`), LAPACK's otherwise;
    the workspace is allocated once for the shape and reused by every solve.
    """

    __slots__ = ("shape", "rank", "_jacobi", "_work", "_lapack", "_pinv")

    def __init__(self, k: int, n: int):
        self.shape = (k, n)
        self.rank = 0
        self._jacobi = uses_jacobi(self.shape)
        self._work = _workspace(k, n) if self._jacobi else None
        self._lapack = None
        self._pinv = None

    def solve(self, J: np.ndarray, e: np.ndarray, threshold: float) -> np.ndarray | None:
        r""":math:`J^+ e` (n,) (a new array) for J (k, n) and e (k,), C-contiguous writeable float64
        arrays (the callers have converted and shape-checked them); ``None`` (and the last solve
        kept) when J or e holds a NaN or an infinity. Sets :attr:`rank`.

        Args:
            threshold: relative singular-value threshold in (0, 1) [-]: singular values not above
                ``threshold * sigma_max`` count as 0 (ViSP ``vpMatrix::pseudoInverse``).
        """
        out = np.empty(self.shape[1])
        if self._jacobi:
            rank = jacobi_solve(J, e, threshold, *self._work, out)
            if rank < 0:
                return None
        else:
            if not (all_finite(J) and all_finite(e)):  # (not a BLAS dot: OpenBLAS threads on large J)
                return None
            U, s, Vt = np.linalg.svd(J, full_matrices=False)
            sv = s.tolist()  # decreasing: the rank is the number of values above the cut
            rank = sum(1 for v in sv if v > threshold * sv[0]) if sv and sv[0] > 0 else 0
            self._lapack = (U[:, :rank], s[:rank], Vt[:rank])
            out[:] = Vt[:rank].T @ ((U[:, :rank].T @ e) / s[:rank])
        self.rank, self._pinv = rank, None
        return out

    def pinv(self) -> tuple[np.ndarray, np.ndarray]:
        r"""``(J_pinv (n, k), Vr (n, rank))`` of the last :meth:`solve`: :math:`J^+` and an orthonormal
        basis of the row space of J (:math:`J^+ J = V_r V_r^\top`), computed once per solve."""
        if self._pinv is None:
            if self._jacobi:
                self._pinv = jacobi_pinv(*self._work, self.rank, *self.shape)
            else:
                U, s, Vt = self._lapack
                Vr = Vt.T
                self._pinv = ((Vr / s) @ U.T, Vr)
        return self._pinv
