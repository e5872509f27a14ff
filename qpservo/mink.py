r"""qpservo inside mink: the visual task as a ``mink.Task`` and the visibility rows as a ``mink.Limit``.

`mink <https://github.com/kevinzakka/mink>`_ solves differential inverse kinematics on a MuJoCo model:
each call of ``mink.solve_ik(configuration, tasks, dt, solver, damping, limits)`` solves

.. math::
    \min_{\Delta q}\ \sum_{tasks} \tfrac12 \| C (J \Delta q + \alpha e) \|^2 + \tfrac12 \mu \|\Delta q\|^2
    \quad \text{s.t.} \quad G \Delta q \le h

over the displacement :math:`\Delta q = \dot q\, dt` (nv,) [rad] in the tangent space of the
configuration, and returns the velocity :math:`\dot q = \Delta q / dt` [rad/s]. This module is the only
part of qpservo that imports mink.

**The visual task** (:class:`ImageFeatureTask`). For a :class:`~qpservo.task.VisualTask` with error
:math:`e = s - s^*` (k,) and interaction matrix L (k, 6) (camera twist (v, w) [m/s, rad/s] in the
camera frame, translation first; docs/conventions.md), the task rows are

.. math:: J = L\, {}^cJ_c(q) \quad (k, n_v), \qquad J \Delta q = -\alpha e

with :math:`{}^cJ_c` the camera frame's body Jacobian (:func:`camera_jacobian`). mink's ``gain``
:math:`\alpha \in [0, 1]` [-] is the fraction of the error removed by one solve, so the exponential
rate of qpservo's laws is :math:`\lambda = \alpha / dt` [1/s] (``alpha = lambda * dt``). Multiplying the
objective by :math:`1/dt^2` turns it into ``qpservo.QPLaw``'s cost in :math:`\dot q`:

.. math:: \tfrac12 \|C (J \dot q + \lambda e)\|^2 + \tfrac12 \mu \|\dot q\|^2

so mink's ``damping`` is QPLaw's ``damping`` :math:`\mu` and the task ``cost`` C is the square root of
QPLaw's row ``weight`` (:math:`W = C^2`): with the same limits both give the same :math:`\dot q`
(``tests/test_mink.py``).

**The visibility rows** (:class:`FieldOfViewLimit`). ``QPLaw``'s field-of-view damper on the pixel
coordinates y = (u1, v1, u2, v2, ...) (2N,) [px] of the tracked points,
:math:`\gamma (y_{min} - y) \le dt\, \partial y/\partial q\, \dot q \le \gamma (y_{max} - y)`, written
with :math:`\Delta q = \dot q\, dt`:

.. math:: \gamma (y_{min} - y) \le \frac{\partial y}{\partial q} \Delta q \le \gamma (y_{max} - y)

in mink's one-sided form ``G dq <= h``: :math:`G = [\partial y/\partial q;\ -\partial y/\partial q]`
(4N, nv) [px/rad], :math:`h = [\gamma (y_{max} - y);\ \gamma (y - y_{min})]` (4N,) [px]. The period dt
cancels, as in mink's ``ConfigurationLimit`` (:math:`\Delta q \le \gamma (q_{max} - q)` [rad]); mink's
``VelocityLimit`` is :math:`|\Delta q| \le v_{max}\, dt` [rad]. Every qpservo limit converts the same
way (:class:`QPServoLimit`): rows ``lower <= G q_dot <= upper`` become :math:`G/dt` with the same sides.
A limit whose rows read the previous command (``JointAccelerationLimit``, a limit with an
``uncertainty``) is told it by :meth:`QPServoLimit.commanded` after each solve.

**Camera frames.** The interaction matrices expect the vision convention (+Z optical axis, X right, Y
down). The shipped models carry a jointless ``camera`` body in that convention: pass it
(``frame_name="camera", frame_type="body"``) and mink's body Jacobian is used as is. A MuJoCo
``<camera>`` looks along its -Z with Y up; with ``frame_type="camera"`` it is converted here, in one
place (:func:`_mujoco_camera`): :math:`{}^wR_c = {}^wR_{c,mj}\, \mathrm{diag}(1, -1, -1)`.

Example (a PBVS or IBVS loop; ``visual_task`` is updated from the camera before each solve)::

    task = qpservo.mink.ImageFeatureTask(visual_task, "camera", gain=lam * dt)   # lam [1/s]
    fov = qpservo.mink.FieldOfViewLimit(camera, "camera", margin=20.0, gain=0.5)
    fov.track(points)                    # the ImagePoint features kept in view, each step
    q_dot = mink.solve_ik(configuration, [task, posture], dt, "daqp", damping=1e-4,
                          limits=[mink.ConfigurationLimit(model), fov])
"""

from __future__ import annotations

from collections.abc import Sequence

# isort: off
from .sim._mujoco import MJ_TO_VISION, mujoco  # first: qpservo's MuJoCo import point sets MUJOCO_GL

import mink
import numpy as np

# isort: on
from ._validation import as_finite
from .camera import PinholeCamera
from .errors import (
    InvalidFrameError,
    InvalidShapeError,
    InvalidValueError,
    ModelError,
    NonFiniteError,
    UnknownOptionError,
)
from .features.base import Feature
from .features.points import ImagePoint
from .qp.context import StepContext
from .qp.limits.base import Limit
from .qp.limits.field_of_view import FieldOfViewLimit as _QPFieldOfViewLimit
from .qp.limits.line_field_of_view import LineFieldOfViewLimit
from .task import VisualTask

#: Frame types of the camera frame: mink's (a body, site or geom in the vision convention) and
#: ``"camera"`` (a MuJoCo ``<camera>``, converted to the vision convention).
FRAME_TYPES = ("body", "site", "geom", "camera")

_OBJ = {"body": mujoco.mjtObj.mjOBJ_BODY, "site": mujoco.mjtObj.mjOBJ_SITE,
        "geom": mujoco.mjtObj.mjOBJ_GEOM, "camera": mujoco.mjtObj.mjOBJ_CAMERA}
_COUNT = {"body": "nbody", "site": "nsite", "geom": "ngeom", "camera": "ncam"}
_POSE = {"body": ("xpos", "xmat"), "site": ("site_xpos", "site_xmat"), "geom": ("geom_xpos", "geom_xmat")}
_REFERENCES = ("local", "world", "local_world_aligned")


def _check_frame_type(frame_type: str) -> str:
    if frame_type not in FRAME_TYPES:
        raise UnknownOptionError("camera frame type", frame_type, FRAME_TYPES)
    return frame_type


def _frame_id(model: mujoco.MjModel, name, frame_type: str) -> int:
    """Id of the ``frame_type`` element ``name`` (its name, or its id as mink's ``get_frame_jacobian``
    takes); :class:`InvalidFrameError` lists the valid names and says where else a name is found."""
    count = getattr(model, _COUNT[frame_type])
    if isinstance(name, (int, np.integer)) and not isinstance(name, bool):
        if 0 <= name < count:
            return int(name)
        raise InvalidFrameError(f"{name} ({frame_type} id)", [f"0..{count - 1}"])
    if not isinstance(name, str):
        raise InvalidFrameError(f"{name!r} ({frame_type})", [], why=f"a frame is a name or an id, got {type(name).__name__}")
    i = mujoco.mj_name2id(model, _OBJ[frame_type], name)
    if i < 0:
        valid = [mujoco.mj_id2name(model, _OBJ[frame_type], j) or "" for j in range(count)]
        elsewhere = [kind for kind in FRAME_TYPES if kind != frame_type and mujoco.mj_name2id(model, _OBJ[kind], name) >= 0]
        why = (f"the model has a {' and a '.join(elsewhere)} called {name!r}: pass frame_type="
               f"{elsewhere[0]!r}" if elsewhere else None)
        raise InvalidFrameError(f"{name} ({frame_type})", [v for v in valid if v], why=why)
    return i


def _moved_frame(jacobian: np.ndarray, name, frame_type: str) -> np.ndarray:
    """The camera Jacobian, refused when it is exactly zero: no joint moves the frame (a fixed camera),
    and the servo would command nothing, step after step."""
    if not jacobian.any():
        raise ModelError(f"camera frame {name!r} ({frame_type}) is not moved by any joint: its Jacobian is zero "
                         "and the servo would command nothing; give the frame of the camera the robot carries")
    return jacobian


def _mujoco_camera(configuration: mink.Configuration, cam_id: int) -> tuple[np.ndarray, np.ndarray, int]:
    r"""Position (3,) [m], vision-convention rotation :math:`{}^wR_c` (3, 3) and carrying body of the
    MuJoCo camera ``cam_id``: the one conversion of this module, :math:`{}^wR_c = {}^wR_{c,mj}
    \mathrm{diag}(1, -1, -1)`. Computed from the body's pose (mink's ``Configuration.update`` runs the
    kinematics but not ``mj_camlight``), so the camera must be fixed to its body."""
    model, data = configuration.model, configuration.data
    if model.cam_mode[cam_id] != mujoco.mjtCamLight.mjCAMLIGHT_FIXED:
        raise ModelError(f"camera {model.cam(cam_id).name!r} is not fixed to its body (mode "
                         f"{int(model.cam_mode[cam_id])}): its Jacobian is not a body Jacobian")
    body = int(model.cam_bodyid[cam_id])
    R_wb = data.xmat[body].reshape(3, 3)
    R_bc = np.empty(9)
    mujoco.mju_quat2Mat(R_bc, model.cam_quat[cam_id])
    position = data.xpos[body] + R_wb @ model.cam_pos[cam_id]
    return position, R_wb @ R_bc.reshape(3, 3) @ MJ_TO_VISION, body


def camera_pose(configuration: mink.Configuration, frame_name: str, frame_type: str = "body") -> np.ndarray:
    """Pose ``wMc`` (4, 4) [m] of the camera frame in the world (the MJCF world frame, which is the
    robot base for the shipped models), in the vision convention (module docstring).

    Args:
        configuration: mink's configuration (its ``update`` has run).
        frame_name: the camera frame; frame_type: one of :data:`FRAME_TYPES`.
    """
    frame_type = _check_frame_type(frame_type)
    i = _frame_id(configuration.model, frame_name, frame_type)
    M = np.eye(4)
    if frame_type == "camera":
        M[:3, 3], M[:3, :3], _ = _mujoco_camera(configuration, i)
    else:
        pos, mat = _POSE[frame_type]
        M[:3, 3] = getattr(configuration.data, pos)[i]
        M[:3, :3] = getattr(configuration.data, mat)[i].reshape(3, 3)
    return M


def camera_jacobian(configuration: mink.Configuration, frame_name: str, frame_type: str = "body") -> np.ndarray:
    r"""Camera Jacobian :math:`{}^cJ_c` (6, nv): the camera twist (v, w) [m/s, rad/s], expressed in the
    (vision-convention) camera frame, per tangent velocity [rad/s] (per displacement [rad] for mink's
    :math:`\Delta q`); the ``J_c`` of docs/conventions.md, what the interaction matrices multiply.

    For a body, site or geom this is mink's ``Configuration.get_frame_jacobian`` (MuJoCo's ``mj_jac``
    of the frame origin, rotated into the frame: the body Jacobian, translation first, as pinocchio's
    ``LOCAL``). For a MuJoCo camera the rotation is the converted one of :func:`_mujoco_camera`.
    """
    frame_type = _check_frame_type(frame_type)
    i = _frame_id(configuration.model, frame_name, frame_type)
    if frame_type != "camera":
        return configuration.get_frame_jacobian(i, frame_type)
    position, R, body = _mujoco_camera(configuration, i)
    jac = np.empty((6, configuration.model.nv))
    mujoco.mj_jac(configuration.model, configuration.data, jac[:3], jac[3:], position, body)
    jac[:3] = R.T @ jac[:3]
    jac[3:] = R.T @ jac[3:]
    return jac


def _checked_configuration(configuration: mink.Configuration) -> None:
    """Refuse a configuration whose joint positions are not finite (mink would hand out a NaN command)."""
    q = configuration.q
    if not np.all(np.isfinite(q)):
        raise NonFiniteError(f"the mink configuration's q must be finite, got {q}")


class ImageFeatureTask(mink.Task):
    r"""A qpservo :class:`~qpservo.task.VisualTask` as a ``mink.Task`` (module docstring).

    Error :math:`e = s - s^*` (k,) (``visual_task.error()``, the features' units, angles wrapped) and
    Jacobian :math:`J = L\,{}^cJ_c(q)` (k, nv) [feature units per rad] (``visual_task.interaction_matrix()``
    times :func:`camera_jacobian`). The features are those the task holds: keep updating them with
    ``visual_task.update(...)`` from the camera before each ``mink.solve_ik``; the configuration gives
    only the camera Jacobian. Points, lines, ellipses, moments, PBVS (translation, theta-u) and 2-1/2D
    features all work, with the task's interaction-matrix kind (current, desired, mean).

    Args:
        visual_task: the :class:`~qpservo.task.VisualTask`.
        frame_name: the camera frame (``"camera"``, the vision-convention body of the shipped models).
        frame_type: one of :data:`FRAME_TYPES` (``"camera"``: a MuJoCo ``<camera>``, converted).
        gain: mink's task gain :math:`\alpha \in [0, 1]` [-], the fraction of the error removed per
            solve: the rate is :math:`\lambda = \alpha / dt` [1/s], so pass ``gain = lambda * dt``.
        cost: C >= 0, a scalar or (k,) [1 / feature unit]: each residual row of
            :math:`J \Delta q + \alpha e` is multiplied by it (QPLaw's ``weight`` is :math:`C^2`).
        lm_damping: mink's Levenberg-Marquardt scale >= 0 [-]: adds
            :math:`\text{lm\_damping}\, \|C \alpha e\|^2` to the diagonal (large when the error is).

    ``gain``, ``cost`` and ``lm_damping`` may be reassigned (checked again); a scalar ``cost``
    follows the task's size when features are added.
    """

    def __init__(self, visual_task: VisualTask, frame_name: str, frame_type: str = "body",
                 gain: float = 1.0, cost=1.0, lm_damping: float = 0.0):
        self.visual_task = visual_task
        self.frame_name = frame_name if isinstance(frame_name, (int, np.integer)) else str(frame_name)
        self.frame_type = _check_frame_type(frame_type)
        self.gain, self.lm_damping, self.cost = gain, lm_damping, cost  # checked before mink's checks
        super().__init__(cost=self._cost, gain=self._gain, lm_damping=self._lm_damping)

    # -- parameters (checked; mink reads them as attributes) ------------------------------------
    @property
    def visual_task(self) -> VisualTask:
        """The :class:`~qpservo.task.VisualTask` (may be reassigned: checked again)."""
        return self._visual_task

    @visual_task.setter
    def visual_task(self, value: VisualTask) -> None:
        if not isinstance(value, VisualTask):
            hint = (": put it in a task, task = qs.VisualTask(); task.add(feature, desired)"
                    if isinstance(value, Feature) else "")
            raise InvalidValueError(f"ImageFeatureTask needs a qpservo VisualTask, got {type(value).__name__}{hint}")
        self._visual_task = value

    @property
    def gain(self) -> float:
        r"""mink's gain :math:`\alpha \in [0, 1]` [-] (:math:`\lambda = \alpha / dt` [1/s])."""
        return self._gain

    @gain.setter
    def gain(self, value: float) -> None:
        try:
            g = float(value)
        except (TypeError, ValueError):
            g = np.nan
        if not 0.0 <= g <= 1.0:
            raise InvalidValueError(
                f"ImageFeatureTask gain is mink's alpha in [0, 1] (alpha = lambda dt), got {value!r}")
        self._gain = g

    @property
    def lm_damping(self) -> float:
        """mink's Levenberg-Marquardt scale >= 0 [-]."""
        return self._lm_damping

    @lm_damping.setter
    def lm_damping(self, value: float) -> None:
        try:
            d = float(value)
        except (TypeError, ValueError):
            d = np.nan
        if not (np.isfinite(d) and d >= 0.0):
            raise InvalidValueError(f"ImageFeatureTask lm_damping must be finite and >= 0, got {value!r}")
        self._lm_damping = d

    @property
    def cost(self) -> np.ndarray:
        """Row costs C (k,) [1 / feature unit] at the task's current size k."""
        k = self.visual_task.dim
        c = self._cost
        if c.ndim == 0:
            return np.full(k, float(c))
        if c.shape[0] != k:
            raise InvalidShapeError(
                f"ImageFeatureTask cost has shape {c.shape} but the visual task has {k} rows")
        return c

    @cost.setter
    def cost(self, value) -> None:
        c = np.array(value, dtype=float)
        if c.ndim > 1 or not np.all(np.isfinite(c)) or np.any(c < 0.0):
            raise InvalidValueError(
                f"ImageFeatureTask cost must be a finite scalar or (k,) vector >= 0, got {value!r}")
        c.setflags(write=False)
        self._cost = c

    # -- mink.Task -------------------------------------------------------------------------------
    def compute_error(self, configuration: mink.Configuration) -> np.ndarray:
        """Error :math:`e = s - s^*` (k,) of the visual task's current features."""
        _checked_configuration(configuration)
        return np.asarray(self.visual_task.error(), dtype=float)

    def compute_jacobian(self, configuration: mink.Configuration) -> np.ndarray:
        r"""Task Jacobian :math:`L\,{}^cJ_c(q)` (k, nv) [feature units per rad].

        Raises:
            ModelError: a camera frame that no joint moves (its Jacobian is zero).
            NonFiniteError: a configuration whose q is not finite.
        """
        _checked_configuration(configuration)
        L = self.visual_task.interaction_matrix()
        Jc = _moved_frame(camera_jacobian(configuration, self.frame_name, self.frame_type), self.frame_name,
                          self.frame_type)
        return L @ Jc

    def __repr__(self) -> str:
        return (f"ImageFeatureTask(k={self.visual_task.dim}, frame={self.frame_name!r} ({self.frame_type}), "
                f"gain={self._gain}, lm_damping={self._lm_damping})")


class _ConfigurationRobot:
    """The robot interface the QP terms read (``camera_jacobian``, ``frame_pose``, ``frame_jacobian``,
    ``camera_frame``, ``nq``) over a mink configuration, in its tangent space (``nq`` is the model's
    nv). Frames are the camera frame (vision convention) and the model's bodies and sites; world =
    the MJCF world frame. The joint-position argument ``q`` is ignored: the configuration holds it."""

    def __init__(self, configuration: mink.Configuration, frame_name: str, frame_type: str):
        self.configuration = configuration
        self.camera_frame = frame_name
        self._camera_type = frame_type
        self.nq = configuration.model.nv

    def camera_jacobian(self, q=None) -> np.ndarray:
        _checked_configuration(self.configuration)
        return _moved_frame(camera_jacobian(self.configuration, self.camera_frame, self._camera_type),
                            self.camera_frame, self._camera_type)

    def _frame(self, frame: str) -> tuple[str, int | None]:
        if frame == self.camera_frame:
            return self._camera_type, None
        model = self.configuration.model
        for kind in ("body", "site"):
            i = mujoco.mj_name2id(model, _OBJ[kind], frame)
            if i >= 0:
                return kind, i
        valid = [model.body(j).name for j in range(model.nbody)] + [model.site(j).name for j in range(model.nsite)]
        raise InvalidFrameError(frame, [v for v in valid if v])

    def frame_pose(self, q, frame: str) -> np.ndarray:
        """Pose (4, 4) [m] of a body or site (or the camera frame) in the world."""
        kind, _ = self._frame(frame)
        return camera_pose(self.configuration, frame, kind)

    def frame_jacobian(self, q, frame: str, reference: str = "local") -> np.ndarray:
        """Jacobian (6, nv) of a frame, with pinocchio's reference names (``"local"``, ``"world"``,
        ``"local_world_aligned"``; see :meth:`qpservo.robot.Robot.frame_jacobian`)."""
        if reference not in _REFERENCES:
            raise UnknownOptionError("Jacobian reference", reference, _REFERENCES)
        kind, _ = self._frame(frame)
        J = camera_jacobian(self.configuration, frame, kind)  # LOCAL: the frame's body Jacobian
        if reference == "local":
            return J
        M = camera_pose(self.configuration, frame, kind)
        R, p = M[:3, :3], M[:3, 3]
        Jv, Jw = R @ J[:3], R @ J[3:]
        if reference == "world":  # spatial twist at the world origin: v_0 = v_p - w x p = v_p + p x w
            Jv = Jv + np.cross(p, Jw, axis=0)
        return np.vstack([Jv, Jw])


class _AdapterContext(StepContext):
    """A :class:`~qpservo.qp.context.StepContext` that records whether a term read ``q_dot_prev``
    (:attr:`read_previous`): :class:`QPServoLimit` asks for :meth:`~QPServoLimit.commanded` only from
    limits that need the previous command."""

    __slots__ = ("read_previous",)

    def __init__(self, *args, **kwargs):
        self.read_previous = False
        super().__init__(*args, **kwargs)

    @property
    def q_dot_prev(self):
        self.read_previous = True
        return _PREVIOUS_SLOT.__get__(self)

    @q_dot_prev.setter
    def q_dot_prev(self, value) -> None:
        _PREVIOUS_SLOT.__set__(self, value)


_PREVIOUS_SLOT = StepContext.__dict__["q_dot_prev"]  # the base class's slot, under the property


class QPServoLimit(mink.Limit):
    r"""Any (hard) qpservo :class:`~qpservo.qp.limits.base.Limit` as a ``mink.Limit``.

    The limit's rows of one step, ``lower <= G q_dot <= upper`` (built for the period dt by the same
    code as ``QPLaw``), in mink's variable :math:`\Delta q = \dot q\, dt`:
    :math:`\text{lower} \le (G/dt)\, \Delta q \le \text{upper}`, written ``G' dq <= h'`` with
    :math:`G' = [G/dt;\ -G/dt]` and :math:`h' = [\text{upper};\ -\text{lower}]` (infinite sides
    dropped). For a barrier (damper) on y, :math:`G/dt = \partial y/\partial q` [y units per rad] and the
    sides are :math:`\gamma (y_{max} - y)`, :math:`\gamma (y - y_{min})` [y units].

    The terms read the step context of a robot built from mink's configuration: the camera frame's
    pose and Jacobian (:func:`camera_pose`, :func:`camera_jacobian`), the poses and Jacobians of bodies
    and sites, and the image points given to :meth:`track`. ``context.q`` is the configuration when
    nq = nv, else a zero placeholder of size nv (such a model's terms must not read joint positions: a
    limit that does, ``JointPositionLimit``, is refused there; use mink's ``ConfigurationLimit`` for
    joints).

    **The previous command.** ``mink.solve_ik`` does not tell a limit what was commanded before, and some
    limits' rows depend on it (``context.q_dot_prev``): ``JointAccelerationLimit``
    (:math:`|\dot q - \dot q_{prev}| \le \ddot q_{max}\, dt`) and a visibility limit with an
    ``uncertainty`` (its camera-twist bound grows from the previous command's twist). Give it with
    :meth:`commanded` after each solve (``solve_ik``'s answer, the velocity [rad/s] the configuration is
    integrated with); the next rows read it as ``QPLaw`` reads its previous command::

        limit.commanded(np.zeros(model.nv))   # optional: the robot starts at rest
        for ...:
            v = mink.solve_ik(configuration, tasks, dt, "daqp", limits=[..., limit])
            limit.commanded(v)
            configuration.integrate_inplace(v, dt)

    The first rows after construction (or :meth:`reset`) without a :meth:`commanded` are ``QPLaw``'s
    first step, which has no previous command: no acceleration bound, the twist bound at
    :data:`~qpservo.qp.prediction.TWIST_FLOOR`. Later rows of a limit that reads the previous command
    raise :class:`~qpservo.errors.InvalidValueError` when no :meth:`commanded` came since the last
    rows (the limit would otherwise stay at its first step, or bound the change from a stale command).
    Limits that do not read it (joint position and velocity, field of view and occlusion without an
    uncertainty) need no :meth:`commanded`.

    Args:
        limit: a hard qpservo limit (mink has no slack variables: ``soft=True`` is refused).
        frame_name, frame_type: the camera frame (see :class:`ImageFeatureTask`).
    """

    def __init__(self, limit: Limit, frame_name: str, frame_type: str = "body"):
        if not isinstance(limit, Limit):
            raise InvalidValueError(f"QPServoLimit needs a qpservo Limit, got {type(limit).__name__}")
        if limit.soft:
            raise InvalidValueError(
                f"{limit.name} is soft, but mink has no slack variables: pass a hard limit (soft=False)")
        if isinstance(limit, LineFieldOfViewLimit):  # it reads the task's lines, and a mink limit has no task
            raise InvalidValueError(
                f"{limit.name} keeps the task's lines in view, and a mink limit sees no task: it would have no "
                "rows; keep points of the lines (their ends) in view with qpservo.mink.FieldOfViewLimit and track()")
        self.limit = limit
        self.frame_name = str(frame_name)
        self.frame_type = _check_frame_type(frame_type)
        self._points: ImagePoint | tuple[ImagePoint, ...] | None = None
        self._previous: np.ndarray | None = None  # the last commanded() velocity (nv,) [rad/s]
        self._fresh = False  # commanded() since the last rows
        self._started = False  # rows computed since construction or reset()

    def commanded(self, q_dot) -> None:
        """The command (nv,) [rad/s] sent since the last rows (``mink.solve_ik``'s answer): the previous
        command ``context.q_dot_prev`` of the next rows (class docstring). Call it after every solve."""
        v = np.array(as_finite("commanded q_dot [rad/s]", q_dot), dtype=float)
        if v.ndim != 1:
            raise InvalidShapeError(f"commanded() takes the velocity (nv,) [rad/s], got shape {v.shape}")
        v.setflags(write=False)
        self._previous, self._fresh = v, True

    @property
    def previous(self) -> np.ndarray | None:
        """The last command given to :meth:`commanded` (nv,) [rad/s], or ``None``."""
        return self._previous

    def reset(self) -> None:
        """Forget the previous command: the next rows are a first step (class docstring)."""
        self._previous, self._fresh, self._started = None, False, False

    def track(self, points: ImagePoint | Sequence[ImagePoint] | None) -> None:
        """The image points (an :class:`~qpservo.features.points.ImagePoint` of N points, or a list of
        them; ``None``: none) that the limit keeps in view from now on (QPLaw's ``keep_visible``).
        Call it each step with the measured points."""
        if points is not None:
            try:
                group = (points,) if isinstance(points, ImagePoint) else tuple(points)
            except TypeError:
                group = (points,)
            bad = [type(p).__name__ for p in group if not isinstance(p, ImagePoint)]
            if not group or bad:
                raise InvalidShapeError(f"track() takes an ImagePoint or a list of them, got "
                                        f"{type(points).__name__} holding {sorted(set(bad)) or 'nothing'}")
            points = group[0] if len(group) == 1 else group
        self._points = points

    @property
    def tracked(self) -> ImagePoint | tuple[ImagePoint, ...] | None:
        """The points given to :meth:`track` (or ``None``)."""
        return self._points

    def context(self, configuration: mink.Configuration, dt: float) -> StepContext:
        """The qpservo step context the limit's rows are built from (its ``q_dot_prev``: the last
        :meth:`commanded`, or ``None``)."""
        robot = _ConfigurationRobot(configuration, self.frame_name, self.frame_type)
        model = configuration.model
        if model.nq == model.nv:
            q = configuration.q
        elif "q" in (self.limit.kernel_inputs or {}).values():  # joint positions it cannot be given
            raise InvalidValueError(
                f"{self.limit.name} reads joint positions, but the model's configuration (nq = {model.nq}) is "
                f"not its tangent space (nv = {model.nv}: a free or ball joint): use mink's ConfigurationLimit "
                "for the joints")
        else:
            q = np.zeros(model.nv)  # a placeholder: the terms here read frames, not joint positions
        prev = self._previous
        if prev is not None and prev.shape != (model.nv,):
            raise InvalidShapeError(f"commanded() gave a velocity of shape {prev.shape}, but the model has "
                                    f"nv = {model.nv}")
        return _AdapterContext(robot, q, task=None, dt=dt, keep_visible=self._points, q_dot_prev=prev)

    def compute_qp_inequalities(self, configuration: mink.Configuration, dt: float) -> mink.Constraint:
        r"""mink's rows ``G dq <= h`` (class docstring): G (m', nv) [row units per rad], h (m',) [row
        units]; inactive (``mink.Constraint()``) when the limit has no row (e.g. no tracked point)."""
        try:
            ok = float(dt) > 0.0 and np.isfinite(dt)
        except (TypeError, ValueError):
            ok = False
        if not ok:
            raise InvalidValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        ctx = self.context(configuration, float(dt))
        if self.limit.num_rows(ctx) == 0:
            return mink.Constraint()
        G, upper, lower = self.limit.compute_qp_inequalities(ctx, float(dt))
        if ctx.read_previous and self._started and not self._fresh:
            raise InvalidValueError(
                f"{self.limit.name} reads the previous command, but commanded() was not called since its "
                f"last rows: call {type(self).__name__}.commanded(v) with mink.solve_ik's answer v after "
                f"every solve (only the first rows after construction or reset() have none)")
        self._started, self._fresh = True, False
        G = as_finite(f"{self.limit.name} rows", G, shape=(None, ctx.nv)) / dt
        upper = np.asarray(upper, dtype=float)
        lower = np.full(upper.shape, -np.inf) if lower is None else np.asarray(lower, dtype=float)
        up, lo = np.isfinite(upper), np.isfinite(lower)
        if not (up.any() or lo.any()):
            return mink.Constraint()
        return mink.Constraint(G=np.vstack([G[up], -G[lo]]), h=np.concatenate([upper[up], -lower[lo]]))

    def __repr__(self) -> str:
        return f"QPServoLimit({self.limit!r}, frame={self.frame_name!r} ({self.frame_type}))"


class FieldOfViewLimit(QPServoLimit):
    r"""Keep the tracked image points ``margin`` [px] inside the image: ``QPLaw``'s field-of-view damper
    (:class:`qpservo.FieldOfViewLimit`) as a ``mink.Limit`` (module docstring).

    For N points, :math:`G = [\partial y/\partial q;\ -\partial y/\partial q]` (4N, nv) [px/rad] with
    :math:`\partial y/\partial q = \mathrm{diag}(p_x, p_y)\, L_{x,i}\, {}^cJ_c` per point (``ImagePoint``'s
    interaction matrix) and :math:`h = [\gamma (y_{max} - y);\ \gamma (y - y_{min})]` (4N,) [px], the
    interval being ``camera.bounds(margin)``; the limit is inactive while no point is tracked.

    Args:
        camera: :class:`~qpservo.camera.PinholeCamera` (intrinsics of the pixels) [px].
        frame_name, frame_type: the camera frame (see :class:`ImageFeatureTask`).
        margin: border margin m [px] >= 0.
        gain: damper gain :math:`\gamma \in (0, 1]` [-]: a point may cover at most this fraction of its
            distance to the margin per solve (as ``ConfigurationLimit``'s gain for the joints).

    ``margin`` and ``gain`` may be reassigned (checked again). Points already outside the margin are
    asked back by :math:`\gamma` of their distance per solve; with other limits this can be
    infeasible, and mink then raises ``NoSolutionFound``.
    """

    def __init__(self, camera: PinholeCamera, frame_name: str, frame_type: str = "body",
                 margin: float = 20.0, gain: float = 0.5):
        if not isinstance(camera, PinholeCamera):
            raise InvalidValueError(f"FieldOfViewLimit needs a qpservo PinholeCamera, got {type(camera).__name__}")
        super().__init__(_QPFieldOfViewLimit(camera, margin=margin, gain=gain), frame_name, frame_type)

    @property
    def camera(self) -> PinholeCamera:
        """The intrinsics [px]."""
        return self.limit.camera

    @property
    def margin(self) -> float:
        """Border margin [px]."""
        return self.limit.margin

    @margin.setter
    def margin(self, value: float) -> None:
        self.limit.margin = value

    @property
    def gain(self) -> float:
        r"""Damper gain :math:`\gamma \in (0, 1]` [-]."""
        return self.limit.gain

    @gain.setter
    def gain(self, value: float) -> None:
        self.limit.gain = value

    def __repr__(self) -> str:
        return (f"FieldOfViewLimit(margin={self.margin} px, gain={self.gain}, frame={self.frame_name!r} "
                f"({self.frame_type}))")


__all__ = ["FRAME_TYPES", "FieldOfViewLimit", "ImageFeatureTask", "QPServoLimit", "camera_jacobian",
           "camera_pose"]
