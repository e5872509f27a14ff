r"""A robot read from the MJCF file MuJoCo simulates, through pinocchio: limits, poses, Jacobians.

Symbols (docs/conventions.md, "Frames, poses and twists"): ``f`` robot base = world frame of the
MJCF, ``e`` end-effector (flange), ``c`` camera (vision convention: +Z optical axis, X right, Y
down). ``eJe(q)`` (6, nq) maps joint velocities [rad/s] to the end-effector twist ``(v, w)``
[m/s, rad/s] expressed in ``e``; ``cVe`` (6, 6) is the twist transform of the hand-eye pose ``eMc``.
Chaumette 2014, eqs. 2-5:

.. math::
    J_s = L_s\,{}^cV_e\,{}^eJ_e(q) \ \text{(eye-in-hand)}, \qquad
    J_s = -L_s\,{}^cV_f\,{}^fV_e(q)\,{}^eJ_e(q) \ \text{(eye-to-hand)}.

pinocchio reference frames: ``LOCAL`` is the twist of the frame expressed in the frame itself
(ViSP's ``eJe``); ``WORLD`` is the spatial twist expressed in the world frame at the world origin,
so that ``J_WORLD = fVe J_LOCAL`` (ViSP's ``fJe`` up to the point of application).
"""

from __future__ import annotations

import os
import tempfile
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pinocchio as pin

from . import models
from ._validation import all_finite, as_finite, as_pose, as_rotation, positive_limits, real_array
from .errors import (
    InvalidFrameError,
    InvalidShapeError,
    ModelError,
    NonFiniteError,
    UnknownOptionError,
)
from .spatial import inverse, twist_transform

_REFERENCES = {
    "local": pin.ReferenceFrame.LOCAL,
    "world": pin.ReferenceFrame.WORLD,
    "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
}
_QPOS_SIZE = {"free": 7, "ball": 4, "slide": 1, "hinge": 1}
_FLOAT = np.dtype(float)
_LOCAL = pin.LOCAL


@dataclass(frozen=True)
class _MjcfRobotData:
    """What pinocchio does not read from the MJCF: MuJoCo joint order, velocity limits, keyframe, and
    the names in the MJCF that are no robot frame, with why (for the error that names one)."""

    joint_names: tuple[str, ...]  # actuated (robot) joints, MuJoCo order
    v_max: dict[str, float]  # [rad/s] from <velocity> actuator ctrlrange
    q_home: dict[str, float] | None  # [rad] from <key name="home">
    limits: dict[str, tuple[float, float]]  # [rad or m] MuJoCo's jnt_range where limited, else +-inf
    not_frames: dict[str, str] = field(default_factory=dict)  # names in the MJCF that are no robot frame: why
    camera_conflicts: dict[str, str] = field(default_factory=dict)  # frames that are not their camera's: why


def _float_list(text: str | None) -> list[float]:
    return [float(t) for t in text.split()] if text else []


def _mujoco_joints(root: ET.Element, defaults: models.Defaults):
    """Joints ``[(name, type)]`` in MuJoCo order (bodies depth-first, joints in XML order) and the
    ``(parent, body)`` pairs of the bodies the simulator moves and not the robot: free-floating ones
    and mocap ones (``mocap="true"``, posed through ``data.mocap_pos``)."""
    joints: list[tuple[str | None, str]] = []
    free_bodies: list[tuple[ET.Element, ET.Element]] = []

    def joints_of(body: ET.Element, active: str) -> list[tuple[str | None, str]]:
        active = body.get("childclass", active)
        found = []
        for child in body:
            if child.tag == "freejoint":
                found.append((child.get("name"), "free"))
            elif child.tag == "joint":
                found.append((child.get("name"), defaults.get(child, "type", active) or "hinge"))
        return found

    def walk(body: ET.Element, active: str) -> None:
        joints.extend(joints_of(body, active))
        active = body.get("childclass", active)
        for child in body:
            if child.tag == "body":
                if child.get("mocap") == "true" or any(kind == "free" for _, kind in joints_of(child, active)):
                    free_bodies.append((body, child))
                walk(child, active)

    for worldbody in root.findall("worldbody"):
        walk(worldbody, "main")
    return joints, free_bodies


def _actuated_joints(root: ET.Element, defaults: models.Defaults, file: Path):
    """Joints driven by an actuator (XML order) and the velocity limits [rad/s] of the joints
    driven by a ``<velocity>`` actuator: ``min(-lo, hi)`` of its ``ctrlrange``.

    A ``<velocity>`` actuator's ``gear`` (own or from its default classes) must be 1: MuJoCo's joint
    then tracks ``ctrl / gear``, while the simulator sends ``ctrl = q_dot`` and ``v_max`` reads the
    ctrlrange as joint speeds (:class:`ModelError` naming the actuator otherwise)."""
    actuated: list[str] = []
    v_max: dict[str, float] = {}
    index = 0
    for section in root.findall("actuator"):
        for act in section:
            if act.tag in models.ACTUATOR_TAGS:
                index += 1
            joint = act.get("joint") or act.get("jointinparent")
            if act.tag not in models.ACTUATOR_TAGS or joint is None:
                continue
            actuated.append(joint)
            if act.tag != "velocity":
                continue
            gear = _float_list(defaults.get(act, "gear", tags=models.ACTUATOR_TAGS)) or [1.0]
            if gear[0] != 1.0:
                name = act.get("name")
                label = repr(name) if name else f"#{index - 1} (unnamed)"
                raise ModelError(
                    f"velocity actuator {label} of joint {joint!r} in {file} has gear {gear[0]:g}: MuJoCo's "
                    f"joint then moves at ctrl / gear, but qpservo sends ctrl = q_dot [rad/s] and reads the "
                    f"ctrlrange as the joint's speed limit; use gear 1 (scale kv and the ctrlrange instead)"
                )
            limited = defaults.get(act, "ctrllimited", tags=models.ACTUATOR_TAGS) or "auto"
            ctrlrange = _float_list(defaults.get(act, "ctrlrange", tags=models.ACTUATOR_TAGS))
            if limited == "false" or len(ctrlrange) != 2:
                continue
            lo, hi = ctrlrange
            if not lo < 0.0 < hi:
                raise ModelError(
                    f"velocity actuator of joint {joint!r} in {file} needs ctrlrange lo < 0 < hi "
                    f"(the velocity limits [rad/s]), got {ctrlrange}"
                )
            v_max[joint] = min(-lo, hi)
    return actuated, v_max


def _home_key(root: ET.Element, joints, wanted) -> dict[str, float] | None:
    """Values of ``<key name="home" qpos=...>`` for the ``wanted`` joints, read in MuJoCo's qpos
    layout (free 7, ball 4, hinge and slide 1); a short key leaves the rest at qpos0, as MuJoCo."""
    for section in root.findall("keyframe"):
        for key in section.findall("key"):
            if key.get("name") != "home":
                continue
            qpos = _float_list(key.get("qpos"))
            home, address = {}, 0
            for name, kind in joints:
                if name in wanted and address < len(qpos):
                    home[name] = qpos[address]
                address += _QPOS_SIZE.get(kind, 1)
            return home
    return None


#: pinocchio's frame types that are robot frames: sites first (a site before a body of its name).
_FRAME_TYPES = (pin.FrameType.OP_FRAME, pin.FrameType.BODY)
#: Name prefix of the bodies :func:`_one_joint_per_body` adds (not frames of the robot).
JOINT_BODY_PREFIX = "qpservo_joint_body_"
_POSE_ATTRIBUTES = ("pos", *models.ORIENTATIONS)


def _one_joint_per_body(root: ET.Element) -> None:
    """Give each joint but the last of a body with several joints a massless body of its own, in
    place: a chain of bodies at the body's pose, each turned by its joint, the last (the body itself,
    its geoms, sites and children) by the body's last joint. MuJoCo moves a body with several
    joints so (each joint turns the frame in which the next one's axis and anchor are given, by
    ``qpos - ref``), and pinocchio reads one joint per body exactly, where it makes one composite
    joint of several and misplaces it when the first has a ``ref``. The added bodies, named
    :data:`JOINT_BODY_PREFIX` + the joint's name (its body's name and place for an unnamed joint),
    are no frames of the robot."""
    for parent in list(root.iter()):
        for body in [child for child in parent if child.tag == "body"]:
            joints = [child for child in body if child.tag == "joint"]
            if len(joints) < 2:
                continue
            holder, at = parent, list(parent).index(body)
            parent.remove(body)
            pose = {a: body.attrib.pop(a) for a in _POSE_ATTRIBUTES if a in body.attrib}
            for i, joint in enumerate(joints[:-1]):
                name = joint.get("name") or f"{body.get('name') or 'body'}_{i}"
                link = ET.Element("body", {"name": JOINT_BODY_PREFIX + name, **(pose if i == 0 else {})})
                if body.get("childclass") is not None:  # the joint's defaults as in its own body
                    link.set("childclass", body.get("childclass"))
                body.remove(joint)
                link.append(joint)
                holder.insert(at, link)
                holder, at = link, 1
            holder.insert(at, body)


def _reshape_for_pinocchio(root: ET.Element, free_bodies) -> None:
    """Make ``root`` readable by pinocchio 4.1, in place (poses already made explicit by
    :func:`qpservo.models.explicit_poses`).

    Free-floating bodies (targets) and keyframes are dropped; a body with several joints becomes a
    chain of one-joint bodies (:func:`_one_joint_per_body`); compiler, option and default
    sections are merged and moved first (pinocchio reads in file order, MuJoCo in any order);
    every ``<worldbody>`` child is wrapped in one jointless body ``world`` (pinocchio reads only
    the first root body).
    """
    for parent, body in free_bodies:
        parent.remove(body)
    _one_joint_per_body(root)
    for section in root.findall("keyframe"):
        root.remove(section)
    merged = {}
    for tag in ("compiler", "option", "default"):
        sections = root.findall(tag)
        if sections:
            merged[tag] = ET.Element(tag)
            for section in sections:
                merged[tag].attrib.update(section.attrib)
                merged[tag].extend(list(section))
                root.remove(section)
    for tag in ("default", "option", "compiler"):
        if tag in merged:
            root.insert(0, merged[tag])
    worldbodies = root.findall("worldbody")
    if worldbodies:
        children = [child for wb in worldbodies for child in list(wb)]
        position = list(root).index(worldbodies[0])
        for wb in worldbodies:
            root.remove(wb)
        worldbody = ET.Element("worldbody")
        ET.SubElement(worldbody, "body", {"name": "world"}).extend(children)
        root.insert(position, worldbody)


def _prepare_tree(root: ET.Element, file: Path) -> _MjcfRobotData:
    """Read what pinocchio does not (joint order, joint and velocity limits, home key), then
    reshape ``root``."""
    defaults = models.Defaults(root)
    compiler = models.compiler(root, file)
    models.explicit_poses(root, defaults, compiler, file)  # first: it flattens <frame>, joints included
    not_frames, conflicts = models.camera_frames(root, defaults, compiler, file)  # <camera>s: frames, vision convention
    limits = models.joint_limits(root, defaults, compiler, file)
    joints, free_bodies = _mujoco_joints(root, defaults)
    actuated, v_max = _actuated_joints(root, defaults, file)
    names = [name for name, kind in joints if kind != "free" and name]
    unknown = [j for j in actuated if j not in names]
    if unknown:
        raise ModelError(f"actuators in {file} drive unknown joints {unknown}; joints: {names}")
    joint_names = tuple(n for n in names if n in actuated) if actuated else tuple(names)
    q_home = _home_key(root, joints, joint_names)
    for _, body in free_bodies:  # dropped: what they hold moves with the simulator, not the robot
        for kind in ("camera", "site", "body"):  # (a camera's frame is a body of its name)
            for element in body.iter(kind):
                if element.get("name"):
                    moved = "mocap" if body.get("mocap") == "true" else "free-floating"
                    holder = body.get("name") or "(unnamed)"
                    not_frames.setdefault(element.get("name"), f"the {kind} is on the {moved} body {holder}, which the "
                                          "simulator moves, not the robot")
    _reshape_for_pinocchio(root, free_bodies)
    return _MjcfRobotData(joint_names, v_max, q_home, limits, not_frames, conflicts)


def _build_pinocchio(root: ET.Element) -> pin.Model:
    fd, tmp = tempfile.mkstemp(suffix=".xml", prefix="qpservo_mjcf_")
    try:
        with os.fdopen(fd, "wb") as f:
            ET.ElementTree(root).write(f)
        return pin.buildModelFromMJCF(tmp)
    finally:
        os.unlink(tmp)


def _check_rotations(model: pin.Model, file: Path) -> None:
    """:class:`ModelError` unless every joint and frame placement pinocchio built is a rotation
    (orthonormal to 1e-9, determinant +1): the last guard against an orientation it misread."""
    placements = [(f"joint {model.names[i]!r}", model.jointPlacements[i]) for i in range(1, model.njoints)]
    placements += [(f"frame {f.name!r}", f.placement) for f in model.frames]
    for what, placement in placements:
        try:
            as_rotation(f"the rotation of {what}", np.asarray(placement.rotation), tol=1e-9)
        except InvalidShapeError as exc:
            raise ModelError(f"pinocchio read a placement in {file} that is not a rigid motion, an orientation "
                             f"of the MJCF that it misreads: {exc}") from None


def _read_only(name: str, doc: str, remedy: str) -> property:
    """A property fixed at construction: assigning it raises an :class:`AttributeError` that names the
    value and says how to get another one (``remedy``, formatted with the assigned ``value``)."""

    def get(self):
        return getattr(self, "_" + name)

    def refuse(self, value):
        raise AttributeError(f"Robot.{name} is fixed at construction (the frame ids, the hand-eye transform "
                             f"eMc/cVe and camera_fixed derive from the frames), got {value!r}: {remedy.format(value=value)}")

    return property(get, refuse, doc=doc)


class Robot:
    r"""Serial robot kinematics from an MJCF file (pinocchio model, preallocated data).

    Attributes:
        model, data: pinocchio ``Model`` and its ``Data`` (reused by every call).
        nq: number of robot joints (the actuated joints of the MJCF, MuJoCo order).
        joint_names: their names, tuple of length nq.
        q_min, q_max: joint position limits (nq,) [rad] (MJCF ``range`` as MuJoCo reads it:
            ``jnt_range`` where ``limited``, by its ``limited``/``autolimits`` rules; ``-inf``/``inf``
            for an unlimited joint).
        v_max: joint velocity limits (nq,) [rad/s] (``min(-lo, hi)`` of the ``ctrlrange`` of the MJCF
            ``<velocity>`` actuators, the speed allowed both ways; ``inf`` for a joint without one).
        q_home: home configuration (nq,) [rad] (MJCF ``<key name="home">``; zeros without one).
        frame_names: bodies, sites and (through ``from_mjcf``) MuJoCo cameras usable as frames, tuple
            of str.
        camera_frame, end_effector_frame: names of the camera ``c`` and end-effector ``e`` frames
            (read-only: build another Robot for other frames).
        camera_fixed: whether no joint moves the camera frame (it hangs from the world body, as the
            ``fixed_camera`` of an eye-to-hand scene): its eye-in-hand Jacobian is then zero, and the
            QP law refuses it eye-in-hand (pass ``eye_to_hand_fMc``).
        path: the MJCF file.
    """

    def __init__(
        self,
        model: pin.Model,
        *,
        joint_names,
        q_home,
        v_max,
        camera_frame: str | None = "camera",
        end_effector_frame: str | None = None,
        path: Path | None = None,
        q_min=None,
        q_max=None,
    ):
        self.model = model
        self.data = model.createData()
        self.nq = int(model.nq)
        if model.nq != model.nv:
            raise ModelError(f"Robot supports revolute/prismatic joints only (nq = nv), got nq={model.nq} "
                             f"nv={model.nv}")
        self.joint_names = tuple(joint_names)
        # from_mjcf passes MuJoCo's limits; the model keeps the same (pinocchio's are shifted by -ref)
        self.q_min = np.array(model.lowerPositionLimit if q_min is None else q_min, dtype=float)
        self.q_max = np.array(model.upperPositionLimit if q_max is None else q_max, dtype=float)
        if self.q_min.shape != (self.nq,) or self.q_max.shape != (self.nq,) or np.isnan(self.q_min).any() \
                or np.isnan(self.q_max).any() or not np.all(self.q_min <= self.q_max):
            raise ModelError(f"joint limits must be (nq,) = ({self.nq},) with q_min <= q_max, got {self.q_min} "
                             f"and {self.q_max}")
        model.lowerPositionLimit, model.upperPositionLimit = self.q_min.copy(), self.q_max.copy()
        self.v_max = positive_limits("v_max", v_max, shape=(self.nq,))
        self.q_home = as_finite("q_home", q_home, shape=(self.nq,)).copy()
        self.path = path
        # bodies and sites by name (a site before a body of its name, as the simulator's camera_pose
        # takes them); pinocchio's frames of joints may share a name (MuJoCo's namespaces are per kind)
        frames: dict[str, int] = {}
        for kind in _FRAME_TYPES:
            for i, f in enumerate(model.frames):
                if f.type == kind and not f.name.startswith(JOINT_BODY_PREFIX):
                    frames.setdefault(f.name, i)
        self._frames = dict(sorted(frames.items(), key=lambda item: item[1]))
        self.frame_names = tuple(self._frames)
        if end_effector_frame is None:  # the shipped robots' flange, else the camera, else the last frame
            end_effector_frame = next(f for f in ("flange", camera_frame, self.frame_names[-1])
                                      if f is not None and f in self._frames)
        self._end_effector_frame = end_effector_frame
        self._ee_id = self._argument_frame("end_effector_frame", end_effector_frame)
        self._camera_frame = camera_frame
        self._camera_id = None if camera_frame is None else self._argument_frame("camera_frame", camera_frame)
        # parent joint 0 is pinocchio's universe: no joint moves the frame, its Jacobian is zero
        self._camera_fixed = self._camera_id is not None and model.frames[self._camera_id].parentJoint == 0
        self._eMc = None
        if self._camera_id is not None:
            cam, ee = model.frames[self._camera_id], model.frames[self._ee_id]
            if cam.parentJoint == ee.parentJoint:  # rigidly attached: eMc is constant
                self._eMc = (ee.placement.inverse() * cam.placement).homogeneous
                self._cVe = twist_transform(inverse(self._eMc))
        for a in (self.q_min, self.q_max, self.v_max, self.q_home):
            a.setflags(write=False)

    camera_frame = _read_only("camera_frame", "Camera frame ``c`` (body or site), or None (read-only).",
                              "build another Robot, e.g. Robot.from_mjcf(path, camera_frame={value!r})")
    end_effector_frame = _read_only("end_effector_frame", "End-effector frame ``e`` (body or site) (read-only).",
                                    "build another Robot, e.g. Robot.from_mjcf(path, end_effector_frame={value!r})")
    camera_fixed = _read_only("camera_fixed", "Whether no joint moves the camera frame (read-only).",
                              "it follows from camera_frame: build a Robot with another camera_frame")

    @classmethod
    def from_mjcf(
        cls,
        path: str | Path,
        camera_frame: str | None = "camera",
        end_effector_frame: str | None = None,
    ) -> Robot:
        """Load a robot (or a scene containing one) from an MJCF file.

        The robot joints are the joints driven by an actuator (all joints if there is none);
        free-floating and mocap bodies (moved by the simulator) are left out, other unactuated joints
        are locked at their MJCF ``qpos0``. The robot's joints are MuJoCo's, one per degree of freedom,
        in its order (a body may have several). ``<include>`` is expanded and ``<frame>`` elements are composed into their
        children as MuJoCo does; poses and joint limits are read by MuJoCo's rules
        (:func:`qpservo.models.explicit_poses`, :func:`qpservo.models.joint_limits`).

        Args:
            path: MJCF file (e.g. ``qpservo.models.path("panda")``).
            camera_frame: body or site of the camera in the vision convention, or a MuJoCo
                ``<camera>`` (fixed in its body), whose frame is turned into that convention (None:
                no camera).
            end_effector_frame: body or site of the end-effector ``e`` (``None``: ``"flange"`` where
                the model has one, as the shipped robots, else the camera frame, else the last frame).

        Raises:
            ModelError: missing or invalid file (message names it), inconsistent model, a
                ``<velocity>`` actuator with a gear other than 1, a ``camera_frame`` named like a
                ``<camera>`` whose frame it is not (in the vision convention, fixed).
            InvalidFrameError: a frame is not in the model (message lists the valid frames).
        """
        file = Path(path).expanduser().resolve()
        if not file.is_file():
            raise ModelError(f"MJCF file not found: {file}")
        root = models.load_mjcf(file)
        info = _prepare_tree(root, file)
        try:
            full = _build_pinocchio(root)
        except (RuntimeError, ValueError) as exc:
            raise ModelError(f"pinocchio cannot read {file}: {exc}") from None
        _check_rotations(full, file)
        full_names = [full.names[i] for i in range(1, full.njoints)]
        missing = [j for j in info.joint_names if j not in full_names]
        if missing:
            raise ModelError(f"joints {missing} of {file} are not in the pinocchio model {full_names}")
        locked = [full.getJointId(n) for n in full_names if n not in info.joint_names]
        model = full
        if locked:
            q0 = pin.neutral(full)
            for entry in full.referenceConfigurations:
                if entry.key() == "qpos0":
                    q0 = entry.data().copy()
            model = pin.buildReducedModel(full, locked, q0)
        names = [model.names[i] for i in range(1, model.njoints)]
        if tuple(names) != info.joint_names:
            raise ModelError(f"joint order differs between pinocchio {names} and MuJoCo {info.joint_names}")
        q_home = [(info.q_home or {}).get(n, 0.0) for n in names]
        v_max = [info.v_max.get(n, np.inf) for n in names]
        q_min, q_max = (np.array([info.limits.get(n, (-np.inf, np.inf))[k] for n in names]) for k in (0, 1))
        if not info.joint_names:
            raise ModelError(f"{file} has no joint for a robot: its bodies are fixed, free-floating or mocap ones "
                             "(which the simulator moves, not a robot)")
        if camera_frame in info.camera_conflicts:
            raise ModelError(info.camera_conflicts[camera_frame])
        try:
            return cls(model, joint_names=names, q_home=q_home, v_max=v_max, camera_frame=camera_frame,
                       end_effector_frame=end_effector_frame, path=file, q_min=q_min, q_max=q_max)
        except InvalidFrameError as exc:  # a name of the MJCF that is no robot frame: say why
            why = info.not_frames.get(exc.frame)
            if why is None:
                raise
            raise InvalidFrameError(exc.frame, exc.valid, f"{exc.why}: {why}" if exc.why else why) from None

    # -- checks ---------------------------------------------------------------------------------

    def _argument_frame(self, argument: str, frame: str) -> int:
        """:meth:`frame_id` of the frame an argument names (the error names the argument)."""
        try:
            return self.frame_id(frame)
        except InvalidFrameError as exc:
            raise InvalidFrameError(frame, exc.valid, f"given as {argument}") from None

    def frame_id(self, frame: str) -> int:
        """pinocchio frame index of a body or site name; :class:`InvalidFrameError` if unknown."""
        found = self._frames.get(frame)
        if found is None:
            raise InvalidFrameError(frame, self.frame_names)
        return found

    def _q(self, q) -> np.ndarray:
        if type(q) is not np.ndarray or q.dtype != _FLOAT:  # the hot path passes float arrays
            q = real_array("q", q)
        if q.shape != (self.nq,):
            raise InvalidShapeError(f"q must have shape ({self.nq},) for joints {self.joint_names}, got {q.shape}")
        if not all_finite(q):
            raise NonFiniteError(f"q must be finite, got {q}")
        return q

    # -- poses ----------------------------------------------------------------------------------

    def frame_pose(self, q, frame: str) -> np.ndarray:
        """Pose ``fMx`` (4, 4) of ``frame`` in the robot base / world frame at ``q`` (nq,) [rad]."""
        fid = self.frame_id(frame)
        q = self._q(q)
        pin.forwardKinematics(self.model, self.data, q)
        return pin.updateFramePlacement(self.model, self.data, fid).homogeneous

    def fMe(self, q) -> np.ndarray:
        """End-effector pose ``fMe`` (4, 4) [m] in the base frame at ``q`` (nq,) [rad]."""
        return self.frame_pose(q, self.end_effector_frame)

    def fMc(self, q) -> np.ndarray:
        """Camera pose ``fMc`` (4, 4) [m] in the base frame at ``q`` (nq,) [rad]."""
        return self.frame_pose(q, self._need_camera())

    @property
    def eMc(self) -> np.ndarray:
        """Hand-eye transform ``eMc`` (4, 4): camera pose in the end-effector frame (from the MJCF)."""
        self._need_rigid_camera()
        return self._eMc.copy()

    @property
    def cVe(self) -> np.ndarray:
        r"""Twist transform ``cVe`` (6, 6) = ``twist_transform(inverse(eMc))``: :math:`v_c = {}^cV_e v_e`."""
        self._need_rigid_camera()
        return self._cVe.copy()

    def fVe(self, q) -> np.ndarray:
        """Twist transform ``fVe(q)`` (6, 6) from end-effector to base frame at ``q`` (nq,) [rad]."""
        return twist_transform(self.fMe(q))

    @staticmethod
    def cVf(fMc) -> np.ndarray:
        """Twist transform ``cVf`` (6, 6) of a fixed camera of pose ``fMc`` (4, 4) in the base frame."""
        return twist_transform(inverse(as_pose("fMc", fMc)))

    # -- Jacobians ------------------------------------------------------------------------------

    def frame_jacobian(self, q, frame: str, reference: str = "local") -> np.ndarray:
        r"""Jacobian (6, nq) of ``frame``: its twist ``(v, w)`` [m/s, rad/s] per joint velocity.

        ``reference="local"``: pinocchio ``LOCAL``, twist expressed in the frame itself (``eJe``).
        ``"world"``: pinocchio ``WORLD``, spatial twist in the base frame at its origin
        (``fVe @ eJe``). ``"local_world_aligned"``: velocity of the frame origin and angular
        velocity, both in base-frame axes.
        """
        if reference not in _REFERENCES:
            raise UnknownOptionError("Jacobian reference", reference, list(_REFERENCES))
        fid = self.frame_id(frame)
        q = self._q(q)
        return self._jacobian(q, fid, _REFERENCES[reference])

    def eJe(self, q) -> np.ndarray:
        """End-effector Jacobian ``eJe`` (6, nq) [m/s, rad/s per rad/s] at ``q`` (nq,) [rad], pinocchio LOCAL."""
        return self._jacobian(self._q(q), self._ee_id, pin.LOCAL)

    def camera_jacobian(self, q, checked: bool = False) -> np.ndarray:
        r"""Camera Jacobian ``cJc`` (6, nq): camera twist expressed in the camera frame (LOCAL).

        Equals :math:`{}^cV_e\,{}^eJ_e(q)` for an eye-in-hand camera. Hot path: one pinocchio
        ``computeFrameJacobian`` call on preallocated data.

        Args:
            q: joint positions (nq,) [rad].
            checked: q is already known to be a finite float64 array of shape (nq,) (a step's
                :class:`~qpservo.qp.context.StepContext` checked it): it is not checked again.
        """
        fid = self._camera_id
        if fid is None:
            self._need_camera()
        if not checked:
            q = self._q(q)
        return self._jacobian(q, fid, _LOCAL)

    def eye_in_hand_jacobian(self, L, q) -> np.ndarray:
        r"""Feature Jacobian :math:`J_s = L\,{}^cV_e\,{}^eJ_e(q)` (k, nq) (Chaumette 2014, eq. 3).

        Args:
            L: interaction matrix (k, 6) of features seen by the camera.
            q: joint configuration (nq,) [rad].
        """
        return as_finite("L", L, shape=(None, 6)) @ self.camera_jacobian(q)

    def eye_to_hand_jacobian(self, L, q, fMc) -> np.ndarray:
        r"""Feature Jacobian :math:`J_s = -L\,{}^cV_f\,{}^fV_e(q)\,{}^eJ_e(q)` (k, nq) (Chaumette 2014, eq. 5).

        The features are carried by the end-effector and seen by a fixed camera of pose ``fMc``
        (4, 4) in the base frame; moving the object by a twist is seen as moving the camera by
        its opposite, hence the minus sign.
        """
        L = as_finite("L", L, shape=(None, 6))
        cMf = pin.SE3(as_pose("fMc", fMc)).inverse()
        fJe = self._jacobian(self._q(q), self._ee_id, pin.WORLD)
        return -L @ (cMf.action @ fJe)  # fJe (pinocchio WORLD) = fVe eJe

    # -- helpers --------------------------------------------------------------------------------

    def _jacobian(self, q: np.ndarray, fid: int, reference) -> np.ndarray:
        """pinocchio ``computeFrameJacobian`` (6, nq) on the preallocated data (q already checked)."""
        J = pin.computeFrameJacobian(self.model, self.data, q, fid, reference)
        return J if J.ndim == 2 else J.reshape(6, self.nq)  # eigenpy returns (6,) for one joint

    def _need_camera(self) -> str:
        if self.camera_frame is None:
            raise ModelError("this Robot was built with camera_frame=None")
        return self.camera_frame

    def _need_rigid_camera(self) -> None:
        self._need_camera()
        if self._eMc is None:
            raise ModelError(
                f"camera frame {self.camera_frame!r} is not rigidly attached to the end-effector "
                f"frame {self.end_effector_frame!r}: eMc and cVe are not constant"
            )

    def __repr__(self) -> str:
        path = f", path={str(self.path)!r}" if self.path else ""
        return f"Robot(nq={self.nq}, joints={list(self.joint_names)}{path})"

