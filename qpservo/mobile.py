r"""A differential-drive (unicycle) mobile base carrying a camera, fixed or on a pan joint, read from
the MJCF file MuJoCo simulates (pinocchio reads the base's subtree: one source of truth).

**Control inputs.** The "joint velocity" of this robot is the unicycle input, not the wheel speeds:

.. math:: \dot q = u = (v,\ \omega\ [,\ \dot\varphi])

with v [m/s] the forward speed of the base frame's origin (the middle of the wheel axle), omega
[rad/s] the base's yaw rate and :math:`\dot\varphi` [rad/s] the pan rate (pan camera only). Its
"joint positions" are the odometry coordinates whose derivatives these are,
:math:`q = (d, \psi [, \varphi])`: the distance driven d [m], the heading psi [rad] and the pan angle
phi [rad]. The base is non-holonomic: its position (x, y) is not a function of q, and nothing needs
it: the camera Jacobian depends on phi only.

**Camera Jacobian** (Chaumette 2014, eq. 3 with the base's twist in place of the end-effector's). The
base frame b moves with the twist :math:`v_b = (v, 0, 0, 0, 0, \omega)` expressed in b (no lateral
slip); the pan joint turns the camera about the base z axis through its origin p. With
:math:`{}^bM_c(\varphi) = (R, t)` and :math:`{}^cV_b` its twist transform (docs/conventions.md):

.. math::
    J_c = [\,{}^cV_b e_1,\ \ {}^cV_b e_6,\ \ {}^cJ_c^{pan}\,] =
    \begin{bmatrix} R^\top e_1 & R^\top (e_3 \times t) & R^\top (e_3 \times (t - p)) \\
                    0 & R^\top e_3 & R^\top e_3 \end{bmatrix} \quad (6 \times n)

maps u to the camera twist expressed in the camera frame (the pan column is pinocchio's LOCAL
frame Jacobian of the pan joint; without a pan joint the third column is absent, n = 2).

**Wheel speeds.** With the wheel radius r [m] and the track b [m] (distance between the wheels),
the wheels' angular speeds [rad/s] are linear in (v, omega):

.. math::
    \begin{bmatrix}\omega_l \\ \omega_r\end{bmatrix} = \frac{1}{r}
    \begin{bmatrix} 1 & -b/2 \\ 1 & b/2 \end{bmatrix}
    \begin{bmatrix} v \\ \omega \end{bmatrix}

so the wheels' speed limit :math:`|\omega_{l,r}| \le \omega_{w,max}` is a diamond in (v, omega)
(:class:`~qpservo.qp.limits.wheel_speed.WheelSpeedLimit`), inside the box
:math:`|v| \le r\,\omega_{w,max}`, :math:`|\omega| \le 2 r\,\omega_{w,max}/b` that ``v_max`` holds.
"""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import models
from ._validation import all_finite, as_finite, real_array
from .errors import (
    InvalidFrameError,
    InvalidShapeError,
    ModelError,
    NonFiniteError,
    UnknownOptionError,
)
from .robot import _FLOAT, _actuated_joints, _build_pinocchio, _check_rotations

_E3 = np.array([0.0, 0.0, 1.0])


def _find_body(root: ET.Element, name: str) -> ET.Element:
    for body in root.iter("body"):
        if body.get("name") == name:
            return body
    raise InvalidFrameError(name, [b.get("name") for b in root.iter("body") if b.get("name")])


def _wheel_radius(body: ET.Element, file: Path) -> float:
    """Radius [m] of the first cylinder geom of a wheel body (its tyre)."""
    for geom in body.findall("geom"):
        if geom.get("type") == "cylinder" and geom.get("size"):
            return float(geom.get("size").split()[0])
    raise ModelError(f"wheel body {body.get('name')!r} of {file} has no cylinder geom (its tyre)")


class MobileRobot:
    r"""Differential-drive base with a camera (module docstring): the robot interface the QP law and
    :class:`~qpservo.qp.context.StepContext` read (``nq``, ``q_min``, ``q_max``, ``v_max``,
    ``camera_jacobian(q)``, ``frame_pose``, ``frame_jacobian``), with q = (d, psi[, phi]) and
    q_dot = (v, omega[, pan rate]).

    Attributes:
        nq: 2 (camera on the chassis) or 3 (camera on the pan joint).
        joint_names: ``("distance", "heading")`` [+ ``("pan",)``], the coordinates of q.
        q_min, q_max: (nq,) [m, rad, rad]: unbounded distance and heading, the pan joint's range (as
            MuJoCo reads it: ``-inf``/``inf`` when the joint is not limited).
        v_max: (nq,) [m/s, rad/s, rad/s]: ``r w_max``, ``2 r w_max / b`` and the pan actuator's limit.
        wheel_radius r [m], track b [m], wheel_speed_max w_max [rad/s] (the wheel actuators' ctrlrange).
        camera_frame: the vision-convention camera body; camera_fixed: always False (the base moves it).
        pan_joint: name of the pan joint, or ``None`` for a camera fixed on the chassis.
        floor_height: height [m] of the base frame's origin above the floor (= r, the wheels touch it).
        path: the MJCF file.
    """

    camera_fixed = False

    def __init__(self, model: pin.Model, *, camera_frame: str, wheel_radius: float, track: float,
                 wheel_speed_max: float, pan_rate_max: float | None = None, path: Path | None = None):
        self.model, self.data = model, model.createData()
        if camera_frame not in [f.name for f in model.frames]:
            raise InvalidFrameError(camera_frame, [f.name for f in model.frames if f.type == pin.FrameType.BODY])
        self.camera_frame = camera_frame
        self._camera_id = model.getFrameId(camera_frame)
        self._frame_ids = {camera_frame: self._camera_id}
        self.wheel_radius, self.track = float(wheel_radius), float(track)
        self.wheel_speed_max = float(wheel_speed_max)
        if not (self.wheel_radius > 0 and self.track > 0 and self.wheel_speed_max > 0):
            raise ModelError(f"wheel radius, track and wheel speed limit must be > 0, got {wheel_radius}, "
                             f"{track}, {wheel_speed_max}")
        self.floor_height = self.wheel_radius
        r, b, w = self.wheel_radius, self.track, self.wheel_speed_max
        self.pan_joint = model.names[1] if model.nq == 1 else None
        base_limits = [r * w, 2.0 * r * w / b]
        if self.pan_joint is None:
            self.joint_names = ("distance", "heading")
            self.q_min, self.q_max = np.full(2, -np.inf), np.full(2, np.inf)
            self.v_max = np.array(base_limits)
        else:
            if pan_rate_max is None or not pan_rate_max > 0:
                raise ModelError(f"pan joint {self.pan_joint!r} needs a <velocity> actuator with a ctrlrange")
            self.joint_names = ("distance", "heading", "pan")
            self.q_min = np.array([-np.inf, -np.inf, model.lowerPositionLimit[0]])
            self.q_max = np.array([np.inf, np.inf, model.upperPositionLimit[0]])
            self.v_max = np.array([*base_limits, pan_rate_max])
        self.nq = self.q_min.shape[0]
        self.q_home = np.zeros(self.nq)
        #: wheel speeds (omega_l, omega_r) [rad/s] = wheel_matrix @ (v, omega)
        self.wheel_matrix = np.array([[1.0, -0.5 * b], [1.0, 0.5 * b]]) / r
        self.path = path
        for a in (self.q_min, self.q_max, self.v_max, self.q_home, self.wheel_matrix):
            a.setflags(write=False)

    @classmethod
    def from_mjcf(cls, path: str | Path, camera_frame: str = "camera", base_body: str = "base",
                  wheels: tuple[str, str] = ("left_wheel", "right_wheel"), pan_joint: str = "pan") -> MobileRobot:
        """Read the base ``base_body`` of an MJCF file (a robot file or a scene including it).

        The wheels are the hinge joints ``wheels`` (left, right) of bodies of the same names: their
        radius is the first cylinder geom of each body, the track the distance between the two bodies,
        the speed limit the ``ctrlrange`` of their ``<velocity>`` actuators. The camera is on the pan
        joint ``pan_joint`` when that joint moves ``camera_frame`` (nq = 3), else fixed on the chassis
        (nq = 2).

        Raises:
            ModelError: missing file, wheels not symmetric about the base origin, missing actuators.
            InvalidFrameError: an unknown body or frame (the message lists the valid ones).
        """
        file = Path(path).expanduser().resolve()
        if not file.is_file():
            raise ModelError(f"MJCF file not found: {file}")
        root = models.load_mjcf(file)
        defaults, compiler = models.Defaults(root), models.compiler(root, file)
        models.explicit_poses(root, defaults, compiler, file)  # <frame>, euler, axisangle as MuJoCo reads them
        limits = _actuated_joints(root, defaults, file)[1]  # v_max by joint [rad/s], as Robot reads it
        joint_limits = models.joint_limits(root, defaults, compiler, file)
        base = _find_body(root, base_body)
        wheel_bodies = [_find_body(base, w) for w in wheels]
        radius = _wheel_radius(wheel_bodies[0], file)
        missing = [w for w in wheels if w not in limits]
        if missing:
            raise ModelError(f"wheel joints {missing} of {file} need <velocity> actuators with a ctrlrange")
        # pinocchio reads the base's subtree, the base at the origin, without its free joint
        sub = ET.Element("mujoco", {"model": base_body})
        for tag in ("compiler", "default"):
            for section in root.findall(tag):
                sub.append(section)
        base = ET.fromstring(ET.tostring(base))
        for joint in base.findall("freejoint") + base.findall("joint"):
            base.remove(joint)
        for attr in ("pos", "quat", "euler", "axisangle", "xyaxes", "zaxis"):
            base.attrib.pop(attr, None)
        world = ET.SubElement(ET.SubElement(sub, "worldbody"), "body", {"name": "world"})
        world.append(base)
        try:
            full = _build_pinocchio(sub)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"pinocchio cannot read the base {base_body!r} of {file}: {exc}") from None
        _check_rotations(full, file)
        names = [full.names[i] for i in range(1, full.njoints)]
        for w in wheels:
            if w not in names:
                raise ModelError(f"wheel joint {w!r} is not in the base {base_body!r} of {file}: {names}")
        p_left, p_right = (full.jointPlacements[full.getJointId(w)].translation for w in wheels)
        if not (np.allclose(p_left + p_right, 0.0, atol=1e-9) and abs(p_left[0]) < 1e-9):
            raise ModelError(f"the wheels of {file} must sit at (0, +-b/2, 0) in the base frame (the axle's "
                             f"middle is its origin), got {p_left} and {p_right}")
        track = float(p_left[1] - p_right[1])
        if track <= 0:
            raise ModelError(f"wheels {wheels} of {file}: the left one must have y > 0, got track {track}")
        if not full.existFrame(camera_frame):
            raise InvalidFrameError(camera_frame, [f.name for f in full.frames if f.type == pin.FrameType.BODY])
        parent = full.frames[full.getFrameId(camera_frame)].parentJoint
        on_pan = parent != 0 and full.names[parent] == pan_joint
        if parent != 0 and not on_pan:
            raise ModelError(f"camera {camera_frame!r} of {file} is moved by joint {full.names[parent]!r}: "
                             f"only the pan joint {pan_joint!r} may move it")
        keep = {pan_joint} if on_pan else set()
        locked = [full.getJointId(n) for n in names if n not in keep]
        model = pin.buildReducedModel(full, locked, pin.neutral(full))
        if on_pan:  # MuJoCo's limits (pinocchio shifts them by -ref and ignores limited="false")
            lo, hi = joint_limits.get(pan_joint, (-np.inf, np.inf))
            model.lowerPositionLimit, model.upperPositionLimit = np.array([lo]), np.array([hi])
        return cls(model, camera_frame=camera_frame, wheel_radius=radius, track=track,
                   wheel_speed_max=min(limits[w] for w in wheels),
                   pan_rate_max=limits.get(pan_joint) if on_pan else None, path=file)

    # -- kinematics --------------------------------------------------------------------------
    def _pan(self, q) -> np.ndarray:
        if type(q) is not np.ndarray or q.dtype != _FLOAT:
            q = real_array("q", q)
        if q.shape != (self.nq,):
            raise InvalidShapeError(f"q must have shape ({self.nq},) {self.joint_names}, got {q.shape}")
        if not all_finite(q):
            raise NonFiniteError(f"q must be finite [m, rad], got {q}")
        return q[2:]

    def _frame_id(self, frame: str) -> int:
        fid = self._frame_ids.get(frame)
        if fid is None:
            if not self.model.existFrame(frame):
                raise InvalidFrameError(frame, [f.name for f in self.model.frames if f.type == pin.FrameType.BODY])
            fid = self._frame_ids[frame] = self.model.getFrameId(frame)
        return fid

    def frame_pose(self, q, frame: str) -> np.ndarray:
        """Pose ``bMx`` (4, 4) [m] of a frame of the base's subtree in the base frame b at ``q``."""
        fid = self._frame_id(frame)
        pin.forwardKinematics(self.model, self.data, self._pan(q))
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def bMc(self, q) -> np.ndarray:
        """Camera pose ``bMc`` (4, 4) [m] in the base frame (vision convention) at ``q`` (nq,)."""
        return self.frame_pose(q, self.camera_frame)

    def frame_jacobian(self, q, frame: str, reference: str = "local") -> np.ndarray:
        r"""Jacobian (6, nq) of ``frame``: its twist expressed in itself [m/s, rad/s] per input
        (v, omega[, pan rate]) (module docstring): with :math:`{}^bM_x = (R, t)`, the columns
        :math:`(R^\top e_1, 0)`, :math:`(R^\top (e_3 \times t), R^\top e_3)` and pinocchio's LOCAL
        column of the pan joint. Only ``reference="local"``: the base's world pose is not a function of
        q (non-holonomic)."""
        if reference != "local":
            raise UnknownOptionError("mobile-robot Jacobian reference", reference, ("local",))
        fid = self._frame_id(frame)
        pan = self._pan(q)
        J = np.zeros((6, self.nq))
        if self.nq == 3:  # the pan column
            J[:, 2] = pin.computeFrameJacobian(self.model, self.data, pan, fid, pin.LOCAL).reshape(6)
        pin.forwardKinematics(self.model, self.data, pan)
        bMx = pin.updateFramePlacement(self.model, self.data, fid)
        Rt, t = bMx.rotation.T, bMx.translation
        J[:3, 0] = Rt[:, 0]  # R^T e1
        J[:3, 1] = Rt[:, 0] * -t[1] + Rt[:, 1] * t[0]  # R^T (e3 x t), e3 x t = (-t_y, t_x, 0)
        J[3:, 1] = Rt[:, 2]  # R^T e3
        return J

    def camera_jacobian(self, q) -> np.ndarray:
        """Camera Jacobian ``J_c`` (6, nq): the camera twist in the camera frame [m/s, rad/s] per input."""
        return self.frame_jacobian(q, self.camera_frame)

    def floor_plane(self, q) -> np.ndarray:
        r"""The floor ``(A, B, C, D)`` (4,) in the camera frame, :math:`A X + B Y + C Z + D = 0` [-, m]:
        the base-frame plane :math:`z_b = -r` seen through :math:`{}^bM_c = (R, t)`, i.e.
        :math:`(R^\top e_3,\ t_z + r)`; D is the camera's height above the floor [m]."""
        bMc = self.bMc(q)
        return np.append(bMc[:3, :3].T @ _E3, bMc[2, 3] + self.floor_height)

    # -- wheels ------------------------------------------------------------------------------
    def wheel_speeds(self, q_dot) -> np.ndarray:
        """Wheel speeds ``(omega_l, omega_r)`` (2,) [rad/s] of the input q_dot (nq,) (its first two
        entries (v, omega))."""
        q_dot = as_finite("q_dot", q_dot, shape=(self.nq,))
        return self.wheel_matrix @ q_dot[:2]

    def unicycle(self, wheel_speeds) -> np.ndarray:
        """``(v, omega)`` (2,) [m/s, rad/s] of the wheel speeds (omega_l, omega_r) (2,) [rad/s]."""
        w = as_finite("wheel_speeds", wheel_speeds, shape=(2,))
        r, b = self.wheel_radius, self.track
        return np.array([0.5 * r * (w[0] + w[1]), r * (w[1] - w[0]) / b])

    def __repr__(self) -> str:
        path = f", path={str(self.path)!r}" if self.path else ""
        return (f"MobileRobot(nq={self.nq}, camera={self.camera_frame!r}, r={self.wheel_radius:g} m, "
                f"b={self.track:g} m{path})")

