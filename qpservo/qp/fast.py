r"""Fast path of the most common QP step, chosen automatically by :class:`~qpservo.laws.qp.QPLaw`:
N image points (current interaction matrix), eye-in-hand, hard joint position dampers, hard joint
velocity box and hard field of view, weighted priorities, solved by DAQP directly.

Same problem as the generic :func:`~qpservo.qp.builder.build_qp` of those limits (tested equal), built
into preallocated arrays with no validation and no intermediate objects:

.. math::
    H = J^T J + \mu I,\quad c = \lambda J^T e,\quad
    \max(-\dot q_{max}, \gamma_q \tfrac{q_{min} - q}{dt}) \le \dot q \le
    \min(\dot q_{max}, \gamma_q \tfrac{q_{max} - q}{dt}),\quad
    \gamma_f (\text{lower} - \text{pixels}) \le dt\, \mathrm{diag}(p_x, p_y) J \dot q
        \le \gamma_f (\text{upper} - \text{pixels})

with :math:`J = L_s J_c` and :math:`L_s` the (2N, 6) point interaction matrix (seed eq. 6). The
field-of-view rows are two-sided (DAQP takes ``lower <= A x <= upper``), so there are 2N of them.

When numba is installed the build is one compiled call (:mod:`qpservo.qp._fast_numba`, about 3x
faster here); without it the same arrays are filled with numpy, so the controller still needs only
numpy, pinocchio and a QP solver.
"""

from __future__ import annotations

from time import perf_counter

import daqp
import numpy as np
import pinocchio as pin

from ..errors import SolverError
from .limits.field_of_view import FieldOfViewLimit
from .limits.joint_position import JointPositionLimit
from .limits.joint_velocity import JointVelocityLimit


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


_C = _point_interaction_coefficients()


def compiled_fill():
    """The numba-compiled ``(fill_point_qp, clip_command)`` of :mod:`qpservo.qp._fast_numba`, or
    ``None`` without numba. Imported on first use, so ``import qpservo`` does not load numba; the first
    call compiles them (or loads numba's on-disk cache: ~0.3 s), which ``QPLaw`` does at construction
    when it has the fast path's structure, so no control step pays it."""
    try:
        from . import _fast_numba
    except ImportError:  # pragma: no cover - numba not installed
        return None
    if not _fast_numba.WARM:
        _fast_numba.warm_up()
        _fast_numba.WARM = True
    return _fast_numba.fill_point_qp, _fast_numba.clip_command


class PointServoQP:
    """Preallocated QP step for N image points (call :meth:`step` at every control period).

    Args:
        robot: :class:`~qpservo.robot.Robot` (pinocchio ``model``/``data``, ``camera_frame``).
        n_points: number of tracked points N.
        position: the hard :class:`JointPositionLimit` (its q_min, q_max and damper gain).
        velocity: the hard :class:`JointVelocityLimit` (its v_max).
        fov: the hard :class:`FieldOfViewLimit` (its camera, margin bounds and damper gain).
        gain: lambda [1/s], a float or an :class:`~qpservo.laws.gain.AdaptiveGain` (evaluated on |e|_inf).
        dt: control period [s].
        damping: mu > 0.
        compiled: build with the numba-compiled :func:`fill_point_qp` (default: when numba is
            installed); ``False`` uses numpy.
    """

    def __init__(
        self,
        robot,
        n_points: int,
        position: JointPositionLimit,
        velocity: JointVelocityLimit,
        fov: FieldOfViewLimit,
        gain: float = 0.5,
        dt: float = 0.01,
        damping: float = 1e-6,
        compiled: bool | None = None,
    ):
        n, k = robot.nq, 2 * n_points
        fill = compiled_fill() if compiled is None or compiled else None
        if compiled and fill is None:
            raise SolverError("PointServoQP(compiled=True) needs numba: pip install numba")
        self._fill, self._clip = fill if fill is not None else (None, None)
        self.compiled = fill is not None
        self.robot, self.gain, self.dt, self.damping = robot, gain, float(dt), float(damping)
        self._constant_gain = not callable(gain)
        self.n, self.k, self.n_points = n, k, n_points
        self._model, self._data = robot.model, robot.data
        self._camera_id = robot.frame_id(robot.camera_frame)
        kq = position.gain / dt
        self._kq = kq
        self._kq_q_max = kq * position.q_max
        self._kq_q_min = kq * position.q_min
        self._v_max = velocity.v_max.copy()
        self._neg_v_max = -velocity.v_max
        camera = fov.camera
        center = np.tile([camera.u0, camera.v0], n_points)
        scale = np.tile([camera.px, camera.py], n_points)
        g = fov.gain
        self._g_scale = g * scale
        self._g_hi = g * (np.tile(fov.upper, n_points) - center)  # g (hi - center) - g scale s
        self._g_lo = g * (np.tile(fov.lower, n_points) - center)  # g (lo - center) - g scale s
        self._row_scale = (dt * scale)[:, None]
        self.V = np.ones((n_points, 4))
        self.s_desired = np.zeros(k)
        self.G = np.empty((k, n))
        self.upper = np.empty(n + k)
        self.lower = np.empty(n + k)
        self.sense = np.zeros(n + k, dtype=np.int32)
        self._mu_eye = self.damping * np.eye(n)
        self._e = np.empty(k)
        self.solve_time = 0.0
        self.exitflag = 0
        self._J = np.empty((k, n))
        self.H = np.empty((n, n))
        self.c = np.empty(n)
        self._joint = np.vstack([self._kq_q_max, self._kq_q_min, self._v_max])
        self._rows = np.vstack([self._g_scale, self._g_hi, self._g_lo, self._row_scale[:, 0]])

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
        return (W @ _C).reshape(self.k, 6)

    def step(self, q, s, Z) -> np.ndarray | None:
        """Joint velocities (n,) [rad/s] for points ``s = (x1, y1, ..., xN, yN)`` (2N,) with depths
        Z (N,) [m] at q (n,) [rad], clipped to the joint bounds; ``None`` when DAQP fails or returns a
        non-finite value (``exitflag`` holds DAQP's flag, ``solve_time`` [s] the time inside DAQP).
        """
        n = self.n
        if self.compiled:
            gain = self.gain if self._constant_gain else self.gain(s - self.s_desired)
            Jc = pin.computeFrameJacobian(self._model, self._data, q, self._camera_id, pin.LOCAL)
            self._fill(Jc, s, Z, self.s_desired, gain, self.damping, self._kq, q, self._joint,
                       self._rows, self._J, self.H, self.c, self.G, self.upper, self.lower)
            t0 = perf_counter()
            x, _, exitflag, _ = daqp.solve(self.H, self.c, self.G, self.upper, self.lower, self.sense)
            self.solve_time = perf_counter() - t0
            self.exitflag = exitflag
            q_dot = np.empty(n)
            return q_dot if exitflag >= 1 and self._clip(x, self.lower, self.upper, q_dot) else None
        V = self.V
        V[:, 1:3] = s.reshape(self.n_points, 2)
        np.divide(1.0, Z, out=V[:, 3])
        W = (V[:, :, None] * V[:, None, :]).reshape(self.n_points, 16)
        L = (W @ _C).reshape(self.k, 6)
        J = L @ pin.computeFrameJacobian(self._model, self._data, q, self._camera_id, pin.LOCAL)
        H = np.matmul(J.T, J, out=self.H)
        H += self._mu_eye
        e = np.subtract(s, self.s_desired, out=self._e)
        e *= self.gain if self._constant_gain else self.gain(e)  # ViSP's adaptive gain: |e|_inf
        c = np.matmul(J.T, e, out=self.c)
        up, lo = self.upper, self.lower
        kq_q = self._kq * q
        np.subtract(self._kq_q_max, kq_q, out=up[:n])
        np.minimum(up[:n], self._v_max, out=up[:n])
        np.subtract(self._kq_q_min, kq_q, out=lo[:n])
        np.maximum(lo[:n], self._neg_v_max, out=lo[:n])
        t = self._g_scale * s
        np.subtract(self._g_hi, t, out=up[n:])
        np.subtract(self._g_lo, t, out=lo[n:])
        np.multiply(J, self._row_scale, out=self.G)
        t0 = perf_counter()
        x, _, exitflag, _ = daqp.solve(H, c, self.G, up, lo, self.sense)
        self.solve_time = perf_counter() - t0
        self.exitflag = exitflag
        if exitflag < 1 or not np.isfinite(x).all():
            return None
        q_dot = np.minimum(x, up[:n])  # DAQP meets the bounds to its tolerance: make it exact
        return np.maximum(q_dot, lo[:n], out=q_dot)
