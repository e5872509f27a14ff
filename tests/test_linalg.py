"""The small-matrix SVD and pseudo-inverse of a step (qpservo.linalg) against LAPACK: singular values,
factors, the pseudo-inverse with ViSP's rank threshold and J^+ e, over random sizes up to 12 x 12,
rank-deficient, ill-conditioned, clustered and badly scaled matrices; the LAPACK fallback; bad input."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import qpservo as qs
from qpservo import linalg
from qpservo.laws import pseudo_inverse

EPS = np.finfo(float).eps
KINDS = ("gaussian", "rank_deficient", "ill_conditioned", "clustered", "orthogonal", "ones", "zero")
THRESHOLD = 1e-6  # ViSP's


def orthonormal(rng, size: int, cols: int) -> np.ndarray:
    Q, _ = np.linalg.qr(rng.normal(size=(size, cols)))
    return Q


def make_matrix(kind: str, k: int, n: int, seed: int) -> np.ndarray:
    """A (k, n) matrix of the given kind; singular values kept away from THRESHOLD times the largest
    (within a factor 10 of the cut the rank is a matter of rounding, for LAPACK as for Jacobi)."""
    rng = np.random.default_rng(seed)
    m = min(k, n)
    if kind == "gaussian":
        return rng.normal(size=(k, n))
    if kind == "rank_deficient":
        r = int(rng.integers(0, m)) if m > 1 else 0
        return rng.normal(size=(k, r)) @ rng.normal(size=(r, n))
    if kind == "zero":
        return np.zeros((k, n))
    if kind == "ones":
        return np.full((k, n), rng.uniform(0.5, 2.0))
    if kind == "ill_conditioned":  # log10(sigma / sigma_max) in [-13, -7] or [-5, 0]
        logs = np.where(rng.uniform(size=m) < 0.4, rng.uniform(-13, -7, m), rng.uniform(-5, 0, m))
        logs[0] = 0.0
        sigma = 10.0**logs
    elif kind == "clustered":  # repeated and nearly repeated singular values
        sigma = rng.choice([1.0, 1.0 + 1e-9, 0.5, 1e-3], size=m)
        sigma[0] = 1.0
    else:  # orthogonal columns or rows: every singular value 1
        sigma = np.ones(m)
    return (orthonormal(rng, k, m) * sigma) @ orthonormal(rng, n, m).T


matrices = st.tuples(st.sampled_from(KINDS), st.integers(1, 12), st.integers(1, 12),
                     st.integers(0, 2**32 - 1))


def lapack_rank(s: np.ndarray, threshold: float = THRESHOLD) -> int:
    return int(np.sum(s > threshold * s[0])) if s.size and s[0] > 0 else 0


@pytest.mark.skipif(not linalg.COMPILED, reason="without numba the SVD is LAPACK's")
@settings(max_examples=150, deadline=None)
@given(matrices, st.sampled_from([1.0, 2.0**-600, 2.0**600]))
def test_jacobi_svd_matches_lapack(case, factor):
    A = make_matrix(*case) * factor  # powers of two: the exact SVD scales exactly
    k, n = A.shape
    m = min(k, n)
    U, s, Vt = linalg.svd(A)
    U0, s0, Vt0 = np.linalg.svd(A / factor, full_matrices=False)
    s = s / factor
    assert U.shape == (k, m) and s.shape == (m,) and Vt.shape == (m, n)
    assert np.all(np.diff(s) <= 0) and np.all(s >= 0)
    tol = 8 * m * EPS * max(s0[0], 1e-300)
    np.testing.assert_allclose(s, s0, rtol=0, atol=tol)
    np.testing.assert_allclose((U * s) @ Vt, A / factor, rtol=0, atol=tol)
    # the left singular vectors of the tall side are orthonormal; the others for every singular
    # value above rounding
    rotated, other = (U, Vt.T) if k >= n else (Vt.T, U)
    np.testing.assert_allclose(rotated.T @ rotated, np.eye(m), rtol=0, atol=8 * m * EPS)
    big = s > 1e-10 * s[0]
    np.testing.assert_allclose(other[:, big].T @ other[:, big], np.eye(big.sum()), rtol=0, atol=8 * m * EPS)


@settings(max_examples=150, deadline=None)
@given(matrices)
def test_pseudo_inverse_matches_lapack_with_visp_threshold(case):
    J = make_matrix(*case)
    k, n = J.shape
    e = np.random.default_rng(case[3] + 1).normal(size=k)
    s0 = np.linalg.svd(J, compute_uv=False)
    rank0 = lapack_rank(s0)
    P0 = np.linalg.pinv(J, rcond=THRESHOLD)  # drops singular values <= rcond * largest, as ViSP
    solver = linalg.PseudoInverse(k, n)
    e1 = solver.solve(J, e, THRESHOLD)
    P, Vr = solver.pinv()
    assert solver.rank == rank0 and P.shape == (n, k) and Vr.shape == (n, rank0)
    # both are exact for a nearby matrix: they differ by about eps times the kept condition number
    cond = s0[0] / s0[rank0 - 1] if rank0 else 1.0
    scale = max(np.abs(P0).max(), 1e-300)
    tol = 16 * max(k, n) * EPS * cond * scale
    np.testing.assert_allclose(P, P0, rtol=0, atol=tol)
    np.testing.assert_allclose(e1, P0 @ e, rtol=0, atol=tol * np.abs(e).sum())
    np.testing.assert_allclose(Vr.T @ Vr, np.eye(rank0), rtol=0, atol=8 * n * EPS)
    np.testing.assert_allclose(Vr @ Vr.T, P0 @ J, rtol=0, atol=16 * max(k, n) * EPS * cond)
    # the public function is the same solve
    P2, rank2, Vr2 = pseudo_inverse(J, THRESHOLD)
    assert rank2 == rank0
    np.testing.assert_array_equal(P2, P)
    np.testing.assert_array_equal(Vr2, Vr)


@settings(max_examples=60, deadline=None)
@given(matrices, st.sampled_from([1e-2, 1e-9, 0.5]))
def test_jacobi_and_lapack_paths_agree(case, threshold):
    J = make_matrix(*case)
    k, n = J.shape
    s0 = np.linalg.svd(J, compute_uv=False)
    if s0[0] > 0 and np.any(np.abs(np.log10(np.maximum(s0, 1e-300) / s0[0]) - np.log10(threshold)) < 0.5):
        return  # a singular value near the cut: the rank is rounding's choice
    e = np.ones(k)
    jacobi, lapack = linalg.PseudoInverse(k, n), linalg.PseudoInverse(k, n)
    lapack._jacobi = False  # the fallback of large matrices and of a numba-less install
    q1, q2 = jacobi.solve(J, e, threshold), lapack.solve(J, e, threshold)
    assert jacobi.rank == lapack.rank == lapack_rank(s0, threshold)
    r = jacobi.rank
    cond = s0[0] / s0[r - 1] if r else 1.0
    P1, P2 = jacobi.pinv()[0], lapack.pinv()[0]
    tol = 16 * max(k, n) * EPS * cond * max(np.abs(P2).max(), 1e-300)
    np.testing.assert_allclose(P1, P2, rtol=0, atol=tol)
    np.testing.assert_allclose(q1, q2, rtol=0, atol=tol * k)


def test_visp_threshold_is_strict_and_exact_rank_cases():
    # singular values 1, 2e-6, 1e-6: the one equal to the cut is dropped (ViSP: sv > threshold * max)
    for solver_jacobi in (True, False):
        solver = linalg.PseudoInverse(3, 3)
        solver._jacobi = solver_jacobi and solver._jacobi
        q = solver.solve(np.diag([1.0, 1e-6, 2e-6]), np.ones(3), 1e-6)
        assert solver.rank == 2
        np.testing.assert_allclose(q, [1.0, 0.0, 5e5], rtol=1e-15)
        P, Vr = solver.pinv()
        np.testing.assert_allclose(P, np.diag([1.0, 0.0, 5e5]), rtol=1e-15)
        np.testing.assert_allclose(Vr @ Vr.T, np.diag([1.0, 0.0, 1.0]), atol=1e-15)


def test_huge_and_tiny_entries_do_not_overflow():
    rng = np.random.default_rng(3)
    A = rng.normal(size=(8, 7))
    P0 = np.linalg.pinv(A)
    for factor in (1e300, 1e-300):  # squares overflow, or underflow to zero
        P, rank, _ = pseudo_inverse(A * factor)
        assert rank == 7
        np.testing.assert_allclose(P * factor, P0, rtol=1e-12, atol=0)
    P, rank, _ = pseudo_inverse(A * 1e-310)  # subnormal entries: J^+ (~1e310) overflows, rank kept
    assert rank == 7 and np.isinf(P).all()


def test_bad_input_is_reported_not_a_nan():
    for bad in (np.nan, np.inf, -np.inf):
        J = np.ones((8, 7))
        J[3, 2] = bad
        for solver_jacobi in (True, False):
            solver = linalg.PseudoInverse(8, 7)
            solver._jacobi = solver_jacobi and solver._jacobi
            assert solver.solve(J, np.ones(8), THRESHOLD) is None
            assert solver.solve(np.ones((8, 7)), np.full(8, bad), THRESHOLD) is None
        with pytest.raises(qs.NonFiniteError, match="J must be finite"):
            pseudo_inverse(J)
    # a failed solve keeps the last one
    solver = linalg.PseudoInverse(2, 2)
    q = solver.solve(np.diag([2.0, 4.0]), np.ones(2), THRESHOLD)
    assert solver.solve(np.full((2, 2), np.nan), np.ones(2), THRESHOLD) is None
    np.testing.assert_array_equal(solver.pinv()[0], np.diag([0.5, 0.25]))
    np.testing.assert_array_equal(q, [0.5, 0.25])


def test_size_switch_and_empty_matrices():
    assert linalg.uses_jacobi((8, 7)) == linalg.COMPILED
    assert linalg.uses_jacobi((100, linalg.JACOBI_MAX_SIZE)) == linalg.COMPILED
    assert not linalg.uses_jacobi((100, linalg.JACOBI_MAX_SIZE + 1))
    assert not linalg.uses_jacobi((linalg.JACOBI_MAX_WORK // 49 + 1, 7))  # tall: LAPACK's blocked QR
    assert not linalg.uses_jacobi((0, 7))
    A = np.random.default_rng(5).normal(size=(40, 30))  # LAPACK's
    U, s, Vt = linalg.svd(A)
    np.testing.assert_allclose((U * s) @ Vt, A, atol=1e-12)
    P, rank, Vr = pseudo_inverse(np.zeros((0, 7)))
    assert P.shape == (7, 0) and rank == 0 and Vr.shape == (7, 0)


def test_chain_product_and_first_nonfinite():
    rng = np.random.default_rng(6)
    L, V, eJe = rng.normal(size=(8, 6)), rng.normal(size=(6, 6)), rng.normal(size=(6, 7))
    np.testing.assert_allclose(linalg.chain_product(L, V, eJe), L @ (V @ eJe), rtol=1e-13, atol=1e-13)
    assert linalg.chain_product(np.zeros((0, 6)), V, eJe).shape == (0, 7)
    assert linalg.first_nonfinite(V, eJe) == 0
    bad = eJe.copy()
    bad[5, 6] = np.nan
    assert linalg.first_nonfinite(V, bad) == 2
    assert linalg.first_nonfinite(np.full((6, 6), np.inf), bad) == 1


def test_plain_numpy_kernels_give_the_compiled_numbers(monkeypatch):
    J = make_matrix("rank_deficient", 8, 7, 7)
    e = np.arange(8.0)
    compiled = linalg.PseudoInverse(8, 7)
    q = compiled.solve(J, e, THRESHOLD)
    P, Vr = compiled.pinv()
    for name in ("_row_norm2", "_jacobi_rows", "_power_of_two_scale", "_householder_qrcp",
                 "_apply_householder", "_jacobi_factor", "_left_vector"):
        monkeypatch.setattr(linalg, name, getattr(linalg, name).py_func)
    work = linalg._workspace(8, 7)
    out = np.empty(7)
    rank = linalg.jacobi_solve.py_func(J, e, THRESHOLD, *work, out)
    P_plain, Vr_plain = linalg.jacobi_pinv.py_func(*work, rank, 8, 7)
    assert rank == compiled.rank == 6
    for a, b in ((out, q), (P_plain, P), (Vr_plain, Vr)):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-14)


def test_classic_law_without_numba_is_the_same():
    """A numba-less install routes every SVD to LAPACK: the same joint velocity to 1e-12."""
    code = """
import json, sys
sys.modules["numba"] = None  # import numba fails
import numpy as np, qpservo as qs
assert not qs.linalg.COMPILED
rng = np.random.default_rng(0)
J, e = rng.normal(size=(8, 7)), rng.normal(size=8)
law = qs.ClassicLaw(0.5)
print(json.dumps({"q_dot": law.velocity(J, e).tolist(), "rank": law.rank}))
"""
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    result = json.loads(out.stdout)
    rng = np.random.default_rng(0)
    J, e = rng.normal(size=(8, 7)), rng.normal(size=8)
    law = qs.ClassicLaw(0.5)
    np.testing.assert_allclose(result["q_dot"], law.velocity(J, e), rtol=1e-12, atol=1e-15)
    assert result["rank"] == law.rank == 7


@pytest.mark.parametrize("dtype", [np.int64, np.float32])
def test_product_converts_other_dtypes_and_refuses_mismatched_shapes(dtype):
    rng = np.random.default_rng(2)
    A, B = (rng.standard_normal((9, 6)) * 10).astype(dtype), rng.standard_normal((6, 7))
    np.testing.assert_allclose(linalg.product(A, B), A.astype(float) @ B, rtol=1e-12, atol=1e-12)
    with pytest.raises(qs.InvalidShapeError, match=r"\(9, 6\) and \(7, 7\)"):
        linalg.product(A, rng.standard_normal((7, 7)))
