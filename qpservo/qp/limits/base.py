r"""Base classes of QP limits (as mink's ``Limit``): linear inequalities ``G q_dot <= h`` for a state and dt.

A limit is *hard* (the QP must satisfy it) or *soft*: each of its rows gets a slack :math:`w_i \ge 0`,

.. math:: G \dot q - w \le h, \qquad \text{cost} \mathrel{+}= \tfrac12 \rho \|w\|^2

so the QP stays feasible and :math:`w` says by how much the limit had to give way.
"""

from __future__ import annotations

import numpy as np

from ...errors import InvalidValueError
from ..state import ServoState


def check_gain(name: str, gain: float) -> float:
    """A damper gain in (0, 1]."""
    try:
        g = float(gain)
    except (TypeError, ValueError):
        raise InvalidValueError(f"{name} must be a float in (0, 1], got {gain!r}") from None
    if not np.isfinite(g) or not 0.0 < g <= 1.0:
        raise InvalidValueError(f"{name} must be in (0, 1], got {gain}")
    return g


class Limit:
    """Linear inequalities on the joint velocities ``q_dot`` (n,) [rad/s].

    ``relaxable`` (class attribute): whether ``QPLaw`` may soften this limit when the hard problem is
    infeasible. Physical actuator bounds (the joint velocity box) are not relaxable, so a relaxed
    command still respects them.

    Args:
        soft: if True every row gets a slack penalized by ``slack_weight`` (the QP stays feasible).
        slack_weight: penalty rho > 0 of the squared slacks.
    """

    relaxable: bool = True

    def __init__(self, soft: bool = False, slack_weight: float = 1e4):
        if not np.isfinite(slack_weight) or slack_weight <= 0:
            raise InvalidValueError(f"{type(self).__name__} slack_weight must be finite and > 0, got {slack_weight}")
        self.soft = bool(soft)
        self.slack_weight = float(slack_weight)

    @property
    def name(self) -> str:
        """Label of the limit in ``QPStep.active`` and ``slack_by_limit`` (the class name)."""
        return type(self).__name__

    def compute_qp_inequalities(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(G (m, n), h (m,))`` with ``G q_dot <= h``; ``m`` may be 0."""
        raise NotImplementedError

    def row_label(self, row: int, state: ServoState | None = None) -> str:
        """Human-readable name of row ``row`` (used in :attr:`QPStep.active`)."""
        return f"{self.name}[{row}]"

    def __repr__(self) -> str:
        return f"{self.name}(soft={self.soft})"


class BoxLimit(Limit):
    """A limit of the form ``lower <= q_dot <= upper`` (n,): merged into the QP's variable bounds when hard."""

    def compute_bounds(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(lower (n,), upper (n,))`` [rad/s]."""
        raise NotImplementedError

    def compute_qp_inequalities(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """The box as rows (soft use): ``G = [I; -I]`` (m, n), ``h = [upper; -lower]``, infinite
        sides dropped."""
        lower, upper = self.compute_bounds(state, dt)
        n = lower.shape[0]
        keep = np.concatenate([np.isfinite(upper), np.isfinite(lower)])
        eye = np.eye(n)
        G = np.vstack([eye, -eye])[keep]
        h = np.concatenate([upper, -lower])[keep]
        return G, h

    def row_label(self, row: int, state: ServoState | None = None) -> str:
        if state is None:
            return f"{self.name}[{row}]"
        n = state.nv
        side = "upper" if row < n else "lower"
        return f"{self.name}[joint {row % n} {side}]"
