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

Every bound, joint box and field-of-view row alike, has one form over the stacked state
:math:`z = (q, s)` (n + 2N,): :math:`\text{upper} = \min(a - b z,\ \text{cap})`,
:math:`\text{lower} = \max(l - b z,\ -\text{cap})`, with :math:`a = k_q q_{max},\ l = k_q q_{min},\
b = k_q,\ \text{cap} = \dot q_{max}` on the joints (:math:`k_q = \gamma_q / dt`) and
:math:`a = \gamma_f(\text{hi} - c_0),\ l = \gamma_f(\text{lo} - c_0),\ b = \gamma_f (p_x, p_y),\
\text{cap} = \infty` on the points (:math:`c_0 = (u_0, v_0)`, pixels :math:`= c_0 + (p_x, p_y) s`).
These rows are the constant block ``PointServoQP.const`` (:data:`CONST_ROWS`).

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

#: Rows of the constant block ``const`` (6, n + 2N) of :class:`PointServoQP` (module docstring).
CONST_ROWS = ("offset_upper", "offset_lower", "slope", "cap", "s_desired", "row_scale")
OFFSET_UPPER, OFFSET_LOWER, SLOPE, CAP, S_DESIRED, ROW_SCALE = range(len(CONST_ROWS))


def split_work(work, n, k):
    """Views ``(J (k, n), H (n, n), c (n,), G (k, n), upper (n + k,), lower (n + k,))`` of the fast
    path's one work buffer ``work`` (2kn + n^2 + 3n + 2k,), each contiguous (DAQP takes them as they
    are). Plain slicing, so numba compiles the same function for the compiled build."""
    J = work[: k * n].reshape(k, n)
    o = k * n
    H = work[o : o + n * n].reshape(n, n)
    o += n * n
    c = work[o : o + n]
    o += n
    G = work[o : o + k * n].reshape(k, n)
    o += k * n
    upper = work[o : o + n + k]
    o += n + k
    lower = work[o : o + n + k]
    return J, H, c, G, upper, lower


def work_size(n, k):
    """Length of the work buffer of :func:`split_work` for n joints and k = 2N point rows."""
    return 2 * k * n + n * n + n + 2 * (n + k)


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

    Attributes:
        const: (6, n + 2N) constant block, rows :data:`CONST_ROWS`: the bound offsets a and l,
            the slope b and the cap of the module docstring, the desired s* (point columns; [-])
            and the field-of-view rows' scale dt (p_x, p_y) [s px] (point columns); the joint
            columns of the last two are unused (0).
        work: one buffer whose contiguous views (:func:`split_work`) are the QP's ``H`` (n, n),
            ``c`` (n,), ``G`` (2N, n), ``upper``/``lower`` (n + 2N,) and the scratch ``J`` (2N, n).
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
        camera = fov.camera
        center = np.tile([camera.u0, camera.v0], n_points)  # [px]
        scale = np.tile([camera.px, camera.py], n_points)  # [px]
        kq, g = position.gain / dt, fov.gain  # [1/s], [-]
        const = np.zeros((len(CONST_ROWS), n + k))
        hi, lo = np.tile(fov.upper, n_points), np.tile(fov.lower, n_points)  # [px]
        const[OFFSET_UPPER] = np.concatenate([kq * position.q_max, g * (hi - center)])
        const[OFFSET_LOWER] = np.concatenate([kq * position.q_min, g * (lo - center)])
        const[SLOPE] = np.concatenate([np.full(n, kq), g * scale])
        const[CAP] = np.concatenate([velocity.v_max, np.full(k, np.inf)])
        const[ROW_SCALE, n:] = dt * scale
        self.const = const
        self.s_desired = const[S_DESIRED, n:]  # a view: set_desired writes into the block
        self.work = np.zeros(work_size(n, k))
        self._J, self.H, self.c, self.G, self.upper, self.lower = split_work(self.work, n, k)
        self.sense = np.zeros(n + k, dtype=np.int32)
        self.V = np.ones((n_points, 4))
        self._z = np.empty(n + k)
        self._mu_eye = self.damping * np.eye(n)
        self.solve_time = 0.0
        self.exitflag = 0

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
        gain = self.gain if self._constant_gain else self.gain(s - self.s_desired)
        Jc = pin.computeFrameJacobian(self._model, self._data, q, self._camera_id, pin.LOCAL)
        if self.compiled:
            self._fill(Jc, s, Z, q, gain, self.damping, self.const, self.work)
        else:
            self._fill_numpy(Jc, s, Z, q, gain)
        t0 = perf_counter()
        x, _, exitflag, _ = daqp.solve(self.H, self.c, self.G, self.upper, self.lower, self.sense)
        self.solve_time = perf_counter() - t0
        self.exitflag = exitflag
        if exitflag < 1:
            return None
        q_dot = np.empty(self.n)
        if self.compiled:
            return q_dot if self._clip(x, self.lower, self.upper, q_dot) else None
        if not np.isfinite(x).all():
            return None
        # DAQP meets the bounds to its tolerance: make them exact (as clip_command)
        np.minimum(x, self.upper[: self.n], out=q_dot)
        return np.maximum(q_dot, self.lower[: self.n], out=q_dot)

    def _fill_numpy(self, Jc, s, Z, q, gain) -> None:
        """The numpy build of H, c, G, upper and lower (the same arrays as the compiled one)."""
        n, const = self.n, self.const
        L = self.interaction_matrix(s[0::2], s[1::2], Z)
        J = np.matmul(L, Jc, out=self._J)
        H = np.matmul(J.T, J, out=self.H)
        H += self._mu_eye
        np.matmul(J.T, gain * (s - self.s_desired), out=self.c)
        np.multiply(J, const[ROW_SCALE, n:, None], out=self.G)
        z = self._z
        z[:n] = q
        z[n:] = s
        bz = const[SLOPE] * z
        np.minimum(const[OFFSET_UPPER] - bz, const[CAP], out=self.upper)
        np.maximum(const[OFFSET_LOWER] - bz, -const[CAP], out=self.lower)
