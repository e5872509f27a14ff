r"""Assemble one control step's QP from objectives and limits (build separately from solve, as mink /
pink ``solve_ik``), so tests and benchmarks can inspect the exact problem.

Variables :math:`x = (\dot q, w)`: the n joint velocities [rad/s] then one slack per row of every soft
limit. Hard :class:`~qpservo.qp.limits.base.BoxLimit` s are intersected into the bounds ``lb <= q_dot
<= ub``; other hard limits become rows of ``G x <= h``; a soft limit's rows read
:math:`G_l \dot q - w_l \le h_l,\ w_l \ge 0` with :math:`\tfrac12 \rho_l \|w_l\|^2` in the cost.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from .limits.base import BoxLimit, Limit
from .objectives.base import Objective
from .problem import QPProblem
from .state import ServoState


def build_qp(
    objectives: Sequence[Objective],
    limits: Sequence[Limit],
    state: ServoState,
    dt: float,
    soften: bool = False,
) -> QPProblem:
    """Build the QP of one step.

    Args:
        objectives: cost terms (their ``(H, c)`` are summed).
        limits: constraints.
        state: the step's :class:`ServoState`.
        dt: control period [s].
        soften: treat every relaxable limit as soft (the relaxed retry of ``QPLaw`` after an infeasible
            solve); limits with ``relaxable = False`` (the joint velocity box) stay hard.
    """
    n = state.nv
    H = np.zeros((n, n))
    c = np.zeros(n)
    for objective in objectives:
        Hi, ci = objective.compute_qp_objective(state, dt)
        H += Hi
        c += ci
    lb = np.full(n, -np.inf)
    ub = np.full(n, np.inf)
    box_parts = []
    hard_G, hard_h, soft_G, soft_h, soft_rho, blocks = [], [], [], [], [], []
    m_hard = 0
    for limit in limits:
        soft = limit.soft or (soften and limit.relaxable)
        if isinstance(limit, BoxLimit) and not soft:
            lo, up = limit.compute_bounds(state, dt)
            np.maximum(lb, lo, out=lb)
            np.minimum(ub, up, out=ub)
            box_parts.append((limit, lo, up))
            continue
        G, h = limit.compute_qp_inequalities(state, dt)
        if G.shape[0] == 0:
            continue
        if soft:
            soft_G.append(G)
            soft_h.append(h)
            soft_rho.append(np.full(G.shape[0], limit.slack_weight))
            blocks.append((limit, None, G.shape[0]))
        else:
            hard_G.append(G)
            hard_h.append(h)
            blocks.append((limit, m_hard, G.shape[0]))
            m_hard += G.shape[0]
    n_w = sum(G.shape[0] for G in soft_G)
    nx = n + n_w
    m = m_hard + n_w
    G_all = np.zeros((m, nx))
    h_all = np.empty(m)
    if hard_G:
        G_all[:m_hard, :n] = np.vstack(hard_G)
        h_all[:m_hard] = np.concatenate(hard_h)
    rows = []
    soft_row = m_hard
    for limit, start, size in blocks:
        if start is None:
            rows.append((limit, soft_row, soft_row + size, n + soft_row - m_hard))
            soft_row += size
        else:
            rows.append((limit, start, start + size, -1))
    if n_w:
        G_all[m_hard:, :n] = np.vstack(soft_G)
        G_all[m_hard:, n:] = -np.eye(n_w)
        h_all[m_hard:] = np.concatenate(soft_h)
        H_all = np.zeros((nx, nx))
        H_all[:n, :n] = H
        H_all[n:, n:] = np.diag(np.concatenate(soft_rho))
        c_all = np.concatenate([c, np.zeros(n_w)])
        lb = np.concatenate([lb, np.zeros(n_w)])
        ub = np.concatenate([ub, np.full(n_w, np.inf)])
    else:
        H_all, c_all = H, c
    return QPProblem(
        H=H_all, c=c_all, G=G_all, h=h_all, A=np.zeros((0, nx)), b=np.zeros(0),
        lb=lb, ub=ub, nv=n, rows=rows, box_parts=box_parts,
    )
