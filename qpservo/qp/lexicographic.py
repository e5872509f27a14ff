r"""Strict priorities: a two-level (lexicographic) QP, as in hierarchical QP control (Kanoun 2011,
Escande 2014), restricted to two levels.

Level 1 minimizes the visual term under the limits and returns :math:`\dot q_1`. The task residual
:math:`J \dot q + \lambda e - ff` is then unique over all level-1 optima, so level 2 keeps it with the
equality :math:`V_r^T \dot q = V_r^T \dot q_1`, where :math:`V_r` (n, r) spans the row space of
J (SVD, rank r), and minimizes the secondary terms in the remaining freedom (the null space of J).

Level 1 alone is not strictly convex when J is rank deficient (a 4-point task on a 7-dof arm), so it
gets :math:`\tfrac12 \epsilon \|N^T \dot q\|^2` with N (n, n - r) a basis of the null space (added as
the projector :math:`N N^T = I - V_r V_r^T`, no basis computed) and
:math:`\epsilon = 10^{-6} \sigma_{max}^2`: this leaves the task rows untouched (without active limits
the level-1 task part is exact) and keeps :math:`H` well conditioned for every backend.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .. import linalg
from .._compiled import compiled
from .problem import QPProblem

#: Level-1 null-space weight, relative to the largest squared singular value of J.
LEVEL1_NULL_WEIGHT = 1e-6


@compiled
def add_null_space_projector(H, V, weight):
    """``H[:n, :n] += weight (I - V V^T)`` in place, for V (n, r) with orthonormal columns (the
    null-space projector of the row space V spans; no basis of the null space needed)."""
    n, r = V.shape
    for i in range(n):
        for j in range(n):
            p = 1.0 if i == j else 0.0
            for k in range(r):
                p -= V[i, k] * V[j, k]
            H[i, j] += weight * p


def regularize_level1(problem: QPProblem, J: np.ndarray, threshold: float) -> np.ndarray:
    """Add the null-space term to ``problem.H`` in place; return the row-space basis V_r (n, r).

    One thin SVD of J (:func:`qpservo.linalg.svd`: the compiled small-matrix kernel at a step's
    sizes), and :math:`N N^T = I - V_r V_r^T` (:func:`add_null_space_projector`)."""
    n = J.shape[1]
    if J.size == 0:
        V, s_max = np.zeros((n, 0)), 0.0
    else:
        _, s, Vt = linalg.svd(J)
        sv = s.tolist()  # decreasing: the rank is the number of values above the cut
        s_max = sv[0]
        cut = threshold * max(s_max, 1e-300)
        V = Vt[: sum(1 for v in sv if v > cut)].T
    if V.shape[1] < n:
        add_null_space_projector(problem.H, V, LEVEL1_NULL_WEIGHT * max(s_max * s_max, 1e-12))
    return V


def second_level(problem: QPProblem, x1: np.ndarray, V: np.ndarray, H2: np.ndarray,
                 c2: np.ndarray) -> QPProblem | None:
    """Level-2 problem (its own arrays): the same limits (and slack penalties), cost ``(H2, c2)`` over
    q_dot, and the level-1 task residual fixed through ``V`` (n, r) (the row-space basis :func:`regularize_level1` returns). ``None`` when
    r = n (no freedom left)."""
    n = problem.nv
    r = V.shape[1]
    if r >= n:
        return None
    H = problem.H.copy()
    H[:n, :n] = H2
    c = problem.c.copy()
    c[:n] = c2
    A = np.zeros((r, problem.nx))
    A[:, :n] = V.T
    return replace(problem, H=H, c=c, G=problem.G.copy(), h=problem.h.copy(), h_lower=problem.h_lower.copy(),
                   lb=problem.lb.copy(), ub=problem.ub.copy(), A=A, b=V.T @ x1[:n], stacked=None)
