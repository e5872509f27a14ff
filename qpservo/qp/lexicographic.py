r"""Strict priorities: a two-level (lexicographic) QP, as in hierarchical QP control (Kanoun 2011,
Escande 2014), restricted to two levels.

Level 1 minimizes the visual term under the limits and returns :math:`\dot q_1`. The task residual
:math:`J \dot q + \lambda e - ff` is then unique over all level-1 optima, so level 2 keeps it with the
equality :math:`V_r^T \dot q = V_r^T \dot q_1`, where :math:`V_r` (n, r) spans the row space of
J (SVD, rank r), and minimizes the secondary terms in the remaining freedom (the null space of J).
The slacks of the limits that gave way at level 1 keep their level-1 values at level 2: a secondary
objective never makes a limit give way further.

Level 1 alone is not strictly convex when J is rank deficient (a 4-point task on a 7-dof arm), so it
gets :math:`\tfrac12 \epsilon \|N^T \dot q\|^2` with N (n, n - r) a basis of the null space (added as
the projector :math:`N N^T = I - V_r V_r^T`, no basis computed) and
:math:`\epsilon = 10^{-6} \sigma_{max}^2`: this leaves the task rows untouched (without active limits
the level-1 task part is exact) and keeps :math:`H` well conditioned for every backend.
"""

from __future__ import annotations

import numpy as np

from .. import linalg
from .._compiled import compiled
from .assembly import SnapshotSource
from .problem import QPProblem

#: Level-1 null-space weight, relative to the largest squared singular value of J.
LEVEL1_NULL_WEIGHT = 1e-6

#: A level-1 row whose q_dot part lies in the row space of J to this relative distance is implied at
#: level 2 (the equalities fix its value, within its sides at level 1's solution): its sides are
#: made infinite there.
IMPLIED_ROW = 1e-9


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


@compiled
def fill_second_level(H, c, rows, upper, lower, H1, c1, upper1, lower1, G1, H2, c2, V, x1):
    """The level-2 arrays in place (one pass, see :class:`SecondLevel`): ``H``, ``c`` those of level 1
    with ``(H2, c2)`` over the n joint velocities; ``rows = [G1; V^T 0]``; ``upper``, ``lower`` level 1's
    then ``b = V^T x1`` (r,) in both (the equalities), and the slacks' bounds fixed at their level-1
    values ``x1[n:]`` (a secondary objective never makes a limit give way further); rows the
    equalities imply (:data:`IMPLIED_ROW`) get infinite sides."""
    nx, n, m, r = H.shape[0], H2.shape[0], G1.shape[0], V.shape[1]
    for i in range(nx):
        for j in range(nx):
            H[i, j] = H2[i, j] if i < n and j < n else H1[i, j]
        c[i] = c2[i] if i < n else c1[i]
    for i in range(m):
        for j in range(nx):
            rows[i, j] = G1[i, j]
    for i in range(nx + m):
        upper[i], lower[i] = upper1[i], lower1[i]
    for i in range(n, nx):  # the slacks held at level 1's: no limit gives way further for level 2
        upper[i] = lower[i] = x1[i]
    projection = np.empty(r)
    for i in range(m):  # a row in the row space of J (a field of view of the task's own points) is
        # fixed by the equalities (its slack is too): kept, it would make them degenerate for active-set
        # solvers (quadprog dropped level 2 on 32 of 56 states with the field of view active)
        norm2 = 0.0
        for j in range(n):
            norm2 += G1[i, j] * G1[i, j]
        for k in range(r):  # V^T g once per row
            g_k = 0.0
            for j in range(n):
                g_k += V[j, k] * G1[i, j]
            projection[k] = g_k
        residual2 = 0.0
        for j in range(n):
            p = G1[i, j]
            for k in range(r):
                p -= V[j, k] * projection[k]
            residual2 += p * p
        if residual2 <= IMPLIED_ROW * IMPLIED_ROW * norm2:
            upper[nx + i], lower[nx + i] = np.inf, -np.inf
    for k in range(r):
        b = 0.0
        for j in range(nx):
            v = V[j, k] if j < n else 0.0
            rows[m + k, j] = v
            if j < n:
                b += v * x1[j]
        upper[nx + m + k] = lower[nx + m + k] = b


class SecondLevel(SnapshotSource):
    """The level-2 problem of a level-1 problem, in one buffer kept while the level-1 problem object
    and its sizes (and the rank r) are unchanged: each step writes its values in place
    (:func:`fill_second_level`), so a solver adapter sees the same arrays step after step (DAQP binds
    them once). :meth:`snapshot` keeps a step's problem as the assembly's snapshots do (copied only
    when the next step would overwrite it)."""

    def __init__(self):
        self._key = self._problem = None

    def __getstate__(self) -> dict:
        """A copy starts empty (its buffer and views are made at its first problem)."""
        return {}

    def __setstate__(self, state: dict) -> None:
        self.__init__()

    def problem(self, problem: QPProblem, x1: np.ndarray, V: np.ndarray, H2: np.ndarray,
                c2: np.ndarray) -> QPProblem | None:
        """Level-2 problem: the same limits with their slacks held at level 1's (``x1`` (nx,): level 1's
        solution), cost ``(H2, c2)`` over q_dot, and the level-1 task residual fixed through ``V`` (n, r)
        (the row-space basis :func:`regularize_level1` returns). ``None`` when r = n (no freedom left)."""
        n, r = problem.nv, V.shape[1]
        if r >= n:
            return None
        nx, m = problem.nx, problem.G.shape[0]
        key = (problem, nx, m, r)
        found = self._key
        if found is None or found[0] is not problem or found[1:] != key[1:]:
            self._key, self.layout = key, _Level2Layout(problem, r)
            self.buffer = np.zeros(self.layout.size)
            self._problem = self.layout.problem(self.buffer)
        self._detach_snapshot()
        p2 = self._problem
        upper1, lower1 = problem.stacked_arrays()[:2]
        upper, lower, rows = p2.stacked
        fill_second_level(p2.H, p2.c, rows, upper, lower, problem.H, problem.c, upper1, lower1, problem.G,
                          H2, c2, np.ascontiguousarray(V), np.ascontiguousarray(x1, dtype=float))
        return p2


class _Level2Layout:
    """Offsets of a level-2 problem in a flat buffer: H (nx, nx), c, rows (m + r, nx), upper, lower."""

    def __init__(self, problem: QPProblem, r: int):
        self.nv, self.nx, self.m, self.r = problem.nv, problem.nx, problem.G.shape[0], r
        self.rows, self.box_parts, self.limits = problem.rows, problem.box_parts, problem.limits
        nx, k = self.nx, self.m + r
        self.sizes = (nx * nx, nx, k * nx, nx + k, nx + k)
        self.size = sum(self.sizes)

    def problem(self, buffer: np.ndarray) -> QPProblem:
        nx, m, k = self.nx, self.m, self.m + self.r
        parts, o = [], 0
        for size in self.sizes:
            parts.append(buffer[o : o + size])
            o += size
        H, c, rows, upper, lower = parts[0].reshape(nx, nx), parts[1], parts[2].reshape(k, nx), parts[3], parts[4]
        return QPProblem(H=H, c=c, G=rows[:m], h=upper[nx : nx + m], A=rows[m:], b=upper[nx + m :],
                         lb=lower[:nx], ub=upper[:nx], h_lower=lower[nx : nx + m], nv=self.nv, rows=self.rows,
                         box_parts=self.box_parts, limits=self.limits, stacked=(upper, lower, rows))


def second_level(problem: QPProblem, x1: np.ndarray, V: np.ndarray, H2: np.ndarray,
                 c2: np.ndarray) -> QPProblem | None:
    """Level-2 problem (its own arrays) of :meth:`SecondLevel.problem`; ``None`` when r = n (no freedom
    left)."""
    return SecondLevel().problem(problem, x1, V, H2, c2)
