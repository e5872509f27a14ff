r"""Fast path of the most common QP step: N image points, eye-in-hand, joint position dampers, joint
velocity box and field of view, all hard, weighted priorities, solved by DAQP directly.

Same problem as :class:`~qpservo.laws.qp.QPLaw` with those limits (tested equal to it), built into
preallocated arrays with no validation and no intermediate objects:

.. math::
    H = J^T J + \mu I,\quad c = \lambda J^T e,\quad
    \max(-\dot q_{max}, \gamma_q \tfrac{q_{min} - q}{dt}) \le \dot q \le
    \min(\dot q_{max}, \gamma_q \tfrac{q_{max} - q}{dt}),\quad
    \pm dt\, \mathrm{diag}(p_x, p_y) J \dot q \le \gamma_f (\text{bounds} - \text{pixels})

with :math:`J = L_s J_c` and :math:`L_s` the (2N, 6) point interaction matrix (seed eq. 6).
"""

from __future__ import annotations

import daqp
import numpy as np
import pinocchio as pin

from ..camera import PinholeCamera


def _point_interaction_coefficients() -> np.ndarray:
    """(16, 12) C such that the outer product of v = (1, x, y, 1/Z) with itself, flattened, times C is
    the point's two interaction-matrix rows (L_x, L_y) side by side."""
    C = np.zeros((16, 12))
    one, x, y, iZ = 0, 1, 2, 3

    def m(i, j):
        return 4 * i + j

    # L_x = [-1/Z, 0, x/Z, xy, -(1 + x^2), y]
    C[m(one, iZ), 0] = -1.0
    C[m(x, iZ), 2] = 1.0
    C[m(x, y), 3] = 1.0
    C[m(one, one), 4], C[m(x, x), 4] = -1.0, -1.0
    C[m(one, y), 5] = 1.0
    # L_y = [0, -1/Z, y/Z, 1 + y^2, -xy, -x]
    C[m(one, iZ), 7] = -1.0
    C[m(y, iZ), 8] = 1.0
    C[m(one, one), 9], C[m(y, y), 9] = 1.0, 1.0
    C[m(x, y), 10] = -1.0
    C[m(one, x), 11] = -1.0
    return C


class PointServoQP:
    """Preallocated QP step for N image points (call :meth:`step` at every control period).

    Args:
        robot: :class:`~qpservo.robot.Robot` (pinocchio ``model``/``data``, ``camera_frame``, limits).
        camera: :class:`PinholeCamera` of the FoV limit.
        n_points: number of tracked points N.
        gain: lambda [1/s] (constant).
        dt: control period [s].
        margin: FoV margin [px]; position_gain, fov_gain: damper gains gamma in (0, 1].
        damping: mu.
    """

    def __init__(self, robot, camera: PinholeCamera, n_points: int, gain=0.5, dt=0.01, margin=20.0,
                 position_gain=0.5, fov_gain=0.5, damping=1e-6):
        n, k = robot.nq, 2 * n_points
        self.robot, self.gain, self.dt, self.damping = robot, float(gain), float(dt), float(damping)
        self.n, self.k, self.n_points = n, k, n_points
        self._model, self._data = robot.model, robot.data
        self._camera_id = robot.frame_id(robot.camera_frame)
        lower, upper = camera.bounds(margin)
        kq = position_gain / dt
        self._kq = kq
        self._kq_q_max = kq * np.asarray(robot.q_max)
        self._kq_q_min = kq * np.asarray(robot.q_min)
        self._v_max = np.asarray(robot.v_max)
        center = np.tile([camera.u0, camera.v0], n_points)
        scale = np.tile([camera.px, camera.py], n_points)
        g = float(fov_gain)
        self._g_scale = g * scale
        self._g_hi = g * (np.tile(upper, n_points) - center)  # upper row: g (hi - center) - g scale s
        self._g_lo = g * (center - np.tile(lower, n_points))  # lower row: g scale s + g (center - lo)
        self._row_scale = (dt * scale)[:, None]
        self._C = _point_interaction_coefficients()
        self.V = np.ones((n_points, 4))
        self.s_desired = np.zeros(k)
        self.G = np.empty((2 * k, n))
        self.upper = np.empty(n + 2 * k)
        self.lower = np.empty(n + 2 * k)
        self.lower[n:] = -1e30
        self.sense = np.zeros(n + 2 * k, dtype=np.int32)
        self._diag = np.arange(n) * (n + 1)

    def set_desired(self, xd, yd) -> None:
        """Desired normalized coordinates (N,) of the points."""
        self.s_desired[0::2] = xd
        self.s_desired[1::2] = yd

    def interaction_matrix(self, x, y, Z) -> np.ndarray:
        """(2N, 6) point interaction matrix (seed eq. 6) from one outer product and one matmul."""
        V = self.V
        V[:, 1] = x
        V[:, 2] = y
        np.divide(1.0, Z, out=V[:, 3])
        W = (V[:, :, None] * V[:, None, :]).reshape(self.n_points, 16)
        return (W @ self._C).reshape(self.k, 6)

    def step(self, q, x, y, Z):
        """Joint velocities (n,) [rad/s] and DAQP's exit flag for points (x, y, Z) (N,).

        On a failed solve (exit flag < 1) the command is zero (the hard box always contains it).
        """
        n, k = self.n, self.k
        L = self.interaction_matrix(x, y, Z)
        J = L @ pin.computeFrameJacobian(self._model, self._data, q, self._camera_id, pin.LOCAL)
        s = self.V[:, 1:3].reshape(k)  # (x1, y1, x2, y2, ...)
        e = s - self.s_desired
        H = J.T @ J
        H.flat[self._diag] += self.damping
        c = J.T @ (self.gain * e)
        up, lo = self.upper, self.lower
        kq_q = self._kq * q
        np.minimum(self._v_max, self._kq_q_max - kq_q, out=up[:n])
        np.maximum(-self._v_max, self._kq_q_min - kq_q, out=lo[:n])
        t = self._g_scale * s
        np.subtract(self._g_hi, t, out=up[n : n + k])
        np.add(t, self._g_lo, out=up[n + k :])
        G = self.G
        np.multiply(J, self._row_scale, out=G[:k])
        np.negative(G[:k], out=G[k:])
        q_dot, _, exitflag, _ = daqp.solve(H, c, G, up, lo, self.sense)
        if exitflag < 1:
            return np.zeros(n), exitflag
        return np.asarray(q_dot), exitflag
