r"""State of one control step, shared by every objective and limit of the QP law.

Symbols (conventions.md): ``q`` (n,) joint positions [rad], ``J_c`` (6, n) maps joint velocities to
the camera-frame twist that the interaction matrices see (eye-in-hand :math:`{}^cV_e\,{}^eJ_e`,
eye-to-hand :math:`-{}^cV_f\,{}^fV_e\,{}^eJ_e`), ``e`` (k,) the task error, ``L`` (k, 6) its
interaction matrix and :math:`J = L J_c` (k, n) the task Jacobian.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class ServoState:
    r"""Everything an objective or a limit may read at one step (built once by ``QPLaw``).

    Attributes:
        q: joint positions (n,) [rad].
        robot: the robot (``nq``, ``q_min``, ``q_max``, ``v_max``, ...), may be ``None`` in unit tests.
        J_c: (6, n) joint velocities -> camera-frame relative twist [m/s, rad/s per rad/s].
        error: task error e (k,).
        L: task interaction matrix (k, 6).
        J: task Jacobian L J_c (k, n).
        gain: gain lambda [1/s] evaluated on this error.
        feedforward: feed-forward term ff (k,) [1/s units of e] or ``None``:
            :math:`\dot s^*` minus the estimated target motion :math:`\widehat{\partial s/\partial t}`.
        points_xy: normalized coordinates (N, 2) [-] of the image points kept in view, or ``None``.
        points_J: their Jacobian :math:`L_p J_c` (2N, n) [1/s per rad/s], rows (x1, y1, x2, y2, ...).
        q_dot_prev: previous command (n,) [rad/s] or ``None``.
        row_space: (n, r) row-space basis of J (strict priorities only).
    """

    q: np.ndarray
    robot: object = None
    J_c: np.ndarray | None = None
    error: np.ndarray | None = None
    L: np.ndarray | None = None
    J: np.ndarray | None = None
    gain: float = 0.0
    feedforward: np.ndarray | None = None
    points_xy: np.ndarray | None = None
    points_J: np.ndarray | None = None
    q_dot_prev: np.ndarray | None = None
    row_space: np.ndarray | None = None

    @property
    def nv(self) -> int:
        """Number of joint velocities n."""
        return int(self.q.shape[0])
