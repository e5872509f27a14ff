r"""What the QP law commands when the solve did not give a clean answer.

- A solution is clipped to the hard box ``lb <= q_dot <= ub`` where that box is consistent (a joint
  past its limit has lb > ub; there the relaxed problem kept the non-relaxable velocity box hard and
  the solution already respects it): solvers meet bounds only to their tolerance.
  After a relaxed solve (relaxable limits made soft), the clip goes only as far toward the box as
  the limits that were never relaxed (hard rows, as the wheel speeds) allow (:func:`keep_hard_rows`).
- A step whose soft rows used slack beyond :data:`SLACK_TOLERANCE` is ``"relaxed"``.
- No solution at all: the *safe stop*, the last valid command times a decay factor, clipped to the
  hard box (zero where the box is inconsistent), status ``"safe_stop"``.
"""

from __future__ import annotations

import numpy as np

from .._compiled import compiled

#: Slack values above this [units of the limit's rows] mark a step as "relaxed".
SLACK_TOLERANCE = 1e-6


@compiled
def _clip_into(x, lb, ub, consistent, out) -> bool:
    """``out = min(max(x, lb), ub)`` (n,), ``x`` kept where ``lb > ub`` unless ``consistent``; returns
    whether every entry of ``out`` is finite."""
    finite = True
    for i in range(x.shape[0]):
        lo, up = lb[i], ub[i]
        v = x[i] if (not consistent and lo > up) else min(max(x[i], lo), up)
        out[i] = v
        if not (abs(v) < np.inf):  # a NaN fails the comparison
            finite = False
    return finite


def clip_to_box(x: np.ndarray, lb: np.ndarray, ub: np.ndarray, consistent: bool = False) -> tuple[np.ndarray, bool]:
    """``(x clipped to [lb, ub] where lb <= ub, whether it is finite)``: x, lb, ub (n,), the array a new
    one; ``consistent``: the caller knows ``lb <= ub`` everywhere (the hard problem was solved). The array
    is made here, not in the compiled kernel (a kernel's new array costs an unpickled dtype per call)."""
    out = np.empty(x.shape[0])
    return out, _clip_into(x, lb, ub, consistent, out)


def keep_hard_rows(x: np.ndarray, clipped: np.ndarray, problem) -> np.ndarray:
    """The clip ``clipped`` (n,) [rad/s] of the relaxed solution ``x[:n]`` (x (nx,): joint velocities
    then slacks), except on the joints that the hard
    rows of the relaxed ``problem`` read (the limits that are never relaxed, as the wheel speeds):
    those take the point of the segment from x to the clip nearest the clip on which every hard row
    holds as it does at x (the clip alone could leave them: a corner of the box outside the
    wheel-speed diamond). Both ends respect the joint velocity box, so every point between them
    does; the other joints are clipped whole."""
    n = clipped.shape[0]
    hard = [block for block in problem.rows if block.slack < 0]
    if not hard:
        return clipped
    start = x[:n]
    used = np.zeros(n, dtype=bool)  # the joints the hard rows read: only they move along the segment
    for block in hard:
        used |= np.any(problem.G[block.start:block.stop, :n] != 0.0, axis=0)
    step = np.where(used, clipped - start, 0.0)
    t = 1.0
    for block in hard:
        G = problem.G[block.start:block.stop, :n]
        at, rate = G @ start, G @ step
        upper = np.maximum(problem.h[block.start:block.stop], at)  # x's own solver-tolerance excess is kept
        lower = np.minimum(problem.h_lower[block.start:block.stop], at)
        with np.errstate(divide="ignore", invalid="ignore"):
            room = np.where(rate > 0, (upper - at) / rate, np.where(rate < 0, (lower - at) / rate, np.inf))
        t = min(t, float(np.min(room, initial=np.inf)))
    return clipped if t >= 1.0 else np.where(used, start + max(t, 0.0) * step, clipped)


def used_slack(slack: np.ndarray) -> bool:
    """Whether any soft row gave way (|w| > :data:`SLACK_TOLERANCE`)."""
    return bool(slack.size) and float(np.max(np.abs(slack))) > SLACK_TOLERANCE


def safe_command(q_dot_prev: np.ndarray | None, decay: float, lb: np.ndarray, ub: np.ndarray) -> np.ndarray:
    """Last valid command times ``decay``, clipped to the hard box (n,) [rad/s] (zero if none, and
    where the box is inconsistent or the value not finite)."""
    n = lb.shape[0]
    q_dot = np.zeros(n) if q_dot_prev is None else decay * q_dot_prev
    q_dot = np.where(lb <= ub, np.clip(q_dot, lb, ub), 0.0)
    return np.where(np.isfinite(q_dot), q_dot, 0.0)
