r"""A quadratic program in the standard form shared by every solver adapter.

.. math::
    \min_x \tfrac12 x^T H x + c^T x \quad \text{s.t.}\quad G x \le h,\ A x = b,\ lb \le x \le ub

with ``x = (q_dot (n,), w (n_w,))``: joint velocities [rad/s] then slacks ``w >= 0`` of the soft
limits. Same form as qpsolvers' ``Problem`` (Caron et al.), so it converts for free.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class QPProblem:
    """One step's QP, as built by :func:`~qpservo.qp.builder.build_qp` (inspect it, then solve it).

    Attributes:
        H: (nx, nx) cost matrix, symmetric positive semidefinite.
        c: (nx,) cost vector.
        G, h: (m, nx), (m,) inequalities ``G x <= h`` (``m`` may be 0).
        A, b: (p, nx), (p,) equalities ``A x = b`` (``p`` may be 0).
        lb, ub: (nx,) bounds (``-inf`` / ``+inf`` where free).
        nv: number of joint velocities n (the first n variables).
        rows: ``(limit, start, stop, slack start or -1)`` for each block of G rows (``limit`` is the
            :class:`~qpservo.qp.limits.base.Limit` object; ``limit.name`` labels it).
        box_parts: ``(limit, lower (n,), upper (n,))`` [rad/s] of each hard box limit merged into lb/ub.
    """

    H: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    nv: int
    rows: list = field(default_factory=list)
    box_parts: list = field(default_factory=list)

    @property
    def nx(self) -> int:
        """Number of variables (joint velocities and slacks)."""
        return int(self.c.shape[0])

    @property
    def n_slack(self) -> int:
        """Number of slack variables."""
        return self.nx - self.nv

    def structure(self) -> tuple[int, int, int]:
        """``(nx, m, p)``: persistent solvers re-use their setup while it is unchanged."""
        return (self.nx, self.G.shape[0], self.A.shape[0])

    def objective(self, x) -> float:
        """Cost ``1/2 x^T H x + c^T x`` at x."""
        return float(0.5 * x @ self.H @ x + self.c @ x)

    def primal_residual(self, x) -> float:
        """Largest constraint violation at x (0 when feasible)."""
        r = [np.max(np.maximum(self.lb - x, 0.0), initial=0.0), np.max(np.maximum(x - self.ub, 0.0), initial=0.0)]
        if self.G.shape[0]:
            r.append(np.max(np.maximum(self.G @ x - self.h, 0.0)))
        if self.A.shape[0]:
            r.append(np.max(np.abs(self.A @ x - self.b)))
        return float(max(r))

    def kkt_residuals(self, x, z, y, z_box) -> dict[str, float]:
        r"""KKT residuals in qpsolvers' sign convention (``z >= 0`` for ``G x <= h``, ``z_box`` > 0 on an
        active upper bound and < 0 on an active lower bound):

        - primal: largest constraint violation,
        - dual: :math:`\|H x + c + G^T z + A^T y + z_{box}\|_\infty`,
        - complementarity: :math:`\max |z_i (G x - h)_i|` and the same for the bounds,
        - dual_sign: most negative ``z_i`` (0 when dual feasible).
        """
        x = np.asarray(x, dtype=float)
        z = np.zeros(self.G.shape[0]) if z is None else np.asarray(z, dtype=float)
        y = np.zeros(self.A.shape[0]) if y is None else np.asarray(y, dtype=float)
        z_box = np.zeros(self.nx) if z_box is None else np.asarray(z_box, dtype=float)
        stationarity = self.H @ x + self.c + self.G.T @ z + self.A.T @ y + z_box
        comp = [0.0]
        if self.G.shape[0]:
            comp.append(np.max(np.abs(z * (self.G @ x - self.h))))
        up = np.where(z_box > 0, z_box * (x - np.where(np.isfinite(self.ub), self.ub, x)), 0.0)
        lo = np.where(z_box < 0, z_box * (x - np.where(np.isfinite(self.lb), self.lb, x)), 0.0)
        comp.append(np.max(np.abs(up), initial=0.0))
        comp.append(np.max(np.abs(lo), initial=0.0))
        return {
            "primal": self.primal_residual(x),
            "dual": float(np.max(np.abs(stationarity))),
            "complementarity": float(max(comp)),
            "dual_sign": float(min(0.0, np.min(z, initial=0.0))),
        }
