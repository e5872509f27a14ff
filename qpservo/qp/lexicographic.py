r"""Strict priorities: a two-level (lexicographic) QP, as in hierarchical QP control (Kanoun 2011,
Escande 2014), restricted to two levels.

Level 1 minimizes the visual term under the limits and returns :math:`\dot q_1`. The task residual
:math:`J \dot q + \lambda e - ff` is then unique over all level-1 optima, so level 2 keeps it with the
equality :math:`V_r^T \dot q = V_r^T \dot q_1`, where :math:`V_r` (n, r) spans the row space of
J (SVD, rank r), and minimizes the secondary terms in the remaining freedom (the null space of J).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .problem import QPProblem


def row_space(J: np.ndarray, threshold: float = 1e-6) -> np.ndarray:
    """Orthonormal basis (n, r) of the row space of J, singular values below ``threshold * s_max`` dropped."""
    if J.size == 0:
        return np.zeros((J.shape[1], 0))
    _, s, Vt = np.linalg.svd(J, full_matrices=False)
    r = int(np.sum(s > threshold * max(s[0], 1e-300)))
    return Vt[:r].T


def second_level(problem: QPProblem, x1: np.ndarray, J: np.ndarray, H2: np.ndarray, c2: np.ndarray,
                 threshold: float = 1e-6) -> QPProblem | None:
    """Level-2 problem: the same limits (and slack penalties), cost ``(H2, c2)`` over q_dot, and the
    level-1 task residual fixed. ``None`` when J has full column rank (no freedom left)."""
    n = problem.nv
    V = row_space(J, threshold)
    r = V.shape[1]
    if r >= n:
        return None
    H = problem.H.copy()
    H[:n, :n] = H2
    c = problem.c.copy()
    c[:n] = c2
    A = np.zeros((r, problem.nx))
    A[:, :n] = V.T
    return replace(problem, H=H, c=c, A=A, b=V.T @ x1[:n])
