"""Shipped MJCF models and the MJCF reading that pinocchio lacks.

``path("panda")`` is the file MuJoCo simulates and :class:`qpservo.Robot` reads: one source of truth
per robot. Names are paths relative to the models folder without ``.xml`` (``"panda"``,
``"scenes/<name>"``, ``"targets/<name>"``).

Where the models are (:data:`MODELS_DIR`, resolved once at import):

- an installed wheel ships them as the package data ``qpservo/models_data/`` (the repository's
  ``models/`` mapped onto the data package ``qpservo.models_data`` by ``pyproject.toml``, not a second
  copy), found with :func:`importlib.resources.files`;
- a source checkout or an editable install (``pip install -e .``) reads ``models/`` at the top of the
  repository, next to the package.

pinocchio 4.1's MJCF parser ignores ``<include>`` and reads only the first body of ``<worldbody>``;
:func:`load_mjcf` expands includes the way MuJoCo does (paths relative to the directory of the
top-level file, the included file's ``<mujoco>`` children inserted in place) so that the robot
reader can hand pinocchio a single self-contained tree. pinocchio also misreads some poses and
limits MuJoCo reads: :func:`explicit_poses` rewrites them the way MuJoCo compiles them (``<frame>``
elements, ``axisangle`` with a non-unit axis, ``euler`` with an extrinsic ``eulerseq``, site and
geom poses from default classes, site ``fromto``) and :func:`joint_limits` reads the joint limits
by MuJoCo's rules (``limited``, ``autolimits``, ``angle``; pinocchio shifts them by ``-ref`` and
ignores ``limited="false"``). No MuJoCo import here: the controller runs with numpy and pinocchio
only.
"""

from __future__ import annotations

import importlib.resources
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin

from .errors import ModelError, UnknownOptionError
from .spatial import MJ_TO_VISION

#: Name of the data package (inside ``qpservo``) that holds the models in an installed wheel.
DATA_PACKAGE = "models_data"


def _models_dir() -> Path:
    """The folder of the shipped models: the wheel's package data, else the checkout's ``models/``."""
    installed = importlib.resources.files(__package__) / DATA_PACKAGE
    if isinstance(installed, Path) and installed.is_dir():  # a wheel installed on the file system
        return installed.resolve()
    return Path(__file__).resolve().parent.parent / "models"  # source checkout, editable install


#: Folder of the shipped models (see the module docstring).
MODELS_DIR = _models_dir()

# MJCF actuator elements (all of them set the same <general> defaults).
ACTUATOR_TAGS = (
    "general", "motor", "position", "velocity", "intvelocity", "damper", "cylinder", "muscle",
    "adhesion", "plugin",
)


def names() -> list[str]:
    """Names of the shipped models, sorted (``"panda"``, ``"scenes/..."``, ...)."""
    if not MODELS_DIR.is_dir():
        return []
    return sorted(p.relative_to(MODELS_DIR).with_suffix("").as_posix() for p in MODELS_DIR.rglob("*.xml"))


def path(name: str) -> Path:
    """Absolute path of the shipped model ``name`` (see :func:`names`).

    Raises:
        UnknownOptionError: ``name`` is not a shipped model; the message lists them.
        ModelError: the models folder itself is missing (a broken installation).
    """
    if not MODELS_DIR.is_dir():
        raise ModelError(
            f"the shipped models are not at {MODELS_DIR}: reinstall qpservo (a wheel ships them as "
            f"qpservo/{DATA_PACKAGE}/, a source checkout has them in models/)"
        )
    candidate = MODELS_DIR / f"{name}.xml"
    valid = names()
    if str(name) not in valid or not candidate.is_file():
        raise UnknownOptionError("model", name, valid)
    return candidate


def _parse(file: Path) -> ET.Element:
    try:
        root = ET.parse(file).getroot()
    except FileNotFoundError:
        raise ModelError(f"MJCF file not found: {file}") from None
    except ET.ParseError as exc:
        raise ModelError(f"MJCF file {file} is not valid XML: {exc}") from None
    if root.tag != "mujoco":
        raise ModelError(f"MJCF file {file} must have a <mujoco> root element, got <{root.tag}>")
    return root


def _expand_includes(element: ET.Element, base_dir: Path, stack: tuple[Path, ...]) -> None:
    i = 0
    while i < len(element):
        child = element[i]
        if child.tag == "include":
            if "file" not in child.attrib:
                raise ModelError(f"<include> without a file attribute in {stack[-1]}")
            file = (base_dir / child.attrib["file"]).resolve()
            if file in stack:
                raise ModelError(f"recursive <include> of {file} from {stack[-1]}")
            included = _parse(file)
            _expand_includes(included, base_dir, (*stack, file))
            element.remove(child)
            for j, grandchild in enumerate(list(included)):
                element.insert(i + j, grandchild)
            i += len(included)
        else:
            _expand_includes(child, base_dir, stack)
            i += 1


def load_mjcf(file: str | Path) -> ET.Element:
    """Parse an MJCF file with every ``<include>`` expanded, as MuJoCo composes it.

    Asset directories are made absolute (``compiler assetdir/meshdir/texturedir``) so the tree can
    be written anywhere. Raises :class:`ModelError` naming the file when it is missing or invalid.
    """
    file = Path(file).expanduser().resolve()
    root = _parse(file)
    _expand_includes(root, file.parent, (file,))
    compilers = root.findall("compiler") or [ET.Element("compiler")]
    if not root.findall("compiler"):
        root.insert(0, compilers[0])
    for compiler in compilers:
        for attr in ("meshdir", "texturedir"):
            if attr in compiler.attrib:
                compiler.set(attr, str((file.parent / compiler.attrib[attr]).resolve()))
        compiler.set("assetdir", str((file.parent / compiler.get("assetdir", ".")).resolve()))
    return root


class Defaults:
    """MJCF default classes, to resolve an attribute the way MuJoCo does (element, class chain)."""

    def __init__(self, root: ET.Element):
        self._parent: dict[str, str | None] = {"main": None}
        self._attrs: dict[str, dict[str, dict[str, str]]] = {"main": {}}
        for top in root.findall("default"):
            self._collect(top, top.get("class", "main"), None)

    def _collect(self, node: ET.Element, name: str, parent: str | None) -> None:
        if name != "main" or parent is not None:
            self._parent[name] = parent
        table = self._attrs.setdefault(name, {})
        for child in node:
            if child.tag == "default":
                self._collect(child, child.get("class", "main"), name)
            else:
                table.setdefault(child.tag, {}).update(child.attrib)

    def get(self, element: ET.Element, attr: str, active_class: str = "main", tags=None):
        """Value of ``attr`` for ``element`` (own attribute, then its class chain), or None."""
        found = self.first(element, (attr,), active_class, tags)
        return None if found is None else found[1]

    def first(self, element: ET.Element, attrs, active_class: str = "main", tags=None):
        """``(attr, value)`` of the first of ``attrs`` that ``element`` sets, else of the nearest class
        of its chain that sets any of them (MuJoCo's rule for a group of exclusive attributes such as
        the orientation specifiers: a class's ``euler`` hides its parent's ``quat``), or None."""
        for attr in attrs:
            if attr in element.attrib:
                return attr, element.attrib[attr]
        cls: str | None = element.get("class", active_class)
        tags = tags or (element.tag,)
        while cls is not None:
            table = self._attrs.get(cls, {})
            for tag in tags:
                for attr in attrs:
                    if attr in table.get(tag, {}):
                        return attr, table[tag][attr]
            cls = self._parent.get(cls)
        return None


# -- compiler settings, poses and joint limits as MuJoCo compiles them ------------------------------


@dataclass(frozen=True)
class Compiler:
    """The ``<compiler>`` settings that change how poses and limits read (MuJoCo's defaults)."""

    degree: bool = True  # angle="degree" (MuJoCo's default): euler, axisangle, hinge range and ref
    eulerseq: str = "xyz"  # lowercase: intrinsic (moving axes), uppercase: extrinsic (fixed axes)
    autolimits: bool = True  # limited="auto" means limited when a range is given


def compiler(root: ET.Element, where: object = "the MJCF") -> Compiler:
    """The :class:`Compiler` settings of ``root`` (every ``<compiler>`` element, later ones last)."""
    attrs: dict[str, str] = {}
    for section in root.findall("compiler"):
        attrs.update(section.attrib)
    angle, seq = attrs.get("angle", "degree"), attrs.get("eulerseq", "xyz")
    autolimits = attrs.get("autolimits", "true")
    if angle not in ("degree", "radian"):
        raise ModelError(f'compiler angle={angle!r} in {where}: MuJoCo takes "degree" or "radian"')
    if len(seq) != 3 or any(c not in "xyzXYZ" for c in seq):
        raise ModelError(f"compiler eulerseq={seq!r} in {where}: three of x, y, z, X, Y, Z")
    if autolimits not in ("true", "false"):
        raise ModelError(f'compiler autolimits={autolimits!r} in {where}: "true" or "false"')
    return Compiler(degree=angle == "degree", eulerseq=seq, autolimits=autolimits == "true")


#: MJCF orientation attributes (at most one per element).
ORIENTATIONS = ("quat", "axisangle", "euler", "xyaxes", "zaxis")
_SIZES = {"quat": 4, "axisangle": 4, "euler": 3, "xyaxes": 6, "zaxis": 3, "pos": 3, "axis": 3, "dir": 3,
          "fromto": 6, "fullinertia": 6, "range": 2}
_EPS = 1e-14  # MuJoCo's mjEPS: a shorter axis is refused


def _numbers(element: ET.Element, attr: str, text: str, where: object) -> np.ndarray:
    try:
        values = np.array([float(t) for t in text.split()], dtype=float)
    except ValueError:
        values = np.zeros(0)
    if values.shape != (_SIZES[attr],) or not np.isfinite(values).all():
        raise ModelError(f"{_describe(element)} in {where}: {attr}={text!r} must be {_SIZES[attr]} numbers")
    return values


def _describe(element: ET.Element) -> str:
    name = element.get("name")
    return f"<{element.tag} name={name!r}>" if name else f"<{element.tag}> (unnamed)"


def _text(values) -> str:
    return " ".join(repr(float(v)) for v in values)


def _wxyz(q: pin.Quaternion) -> np.ndarray:
    """The (w, x, y, z) array of a pinocchio (Eigen) quaternion, MJCF's order."""
    return np.array([q.w, q.x, q.y, q.z])


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of quaternions (w, x, y, z)."""
    return _wxyz(pin.Quaternion(*a) * pin.Quaternion(*b))


def _z_quat(z: np.ndarray) -> np.ndarray:
    """MuJoCo's ``mju_z2quat``: the shortest rotation taking +Z onto the unit vector ``z``."""
    axis = np.array([-z[1], z[0], 0.0])  # e3 x z
    s = float(np.linalg.norm(axis))
    axis = np.array([1.0, 0.0, 0.0]) if s < 1e-10 else axis / s
    angle = math.atan2(s, z[2])
    return np.r_[math.cos(0.5 * angle), math.sin(0.5 * angle) * axis]


def _unit(element: ET.Element, v: np.ndarray, what: str, where: object) -> np.ndarray:
    n = float(np.linalg.norm(v))
    if n < _EPS:
        raise ModelError(f"{_describe(element)} in {where}: {what} is too small (MuJoCo refuses it)")
    return v / n


def orientation_quat(element: ET.Element, attr: str, text: str, comp: Compiler,
                     where: object = "the MJCF") -> np.ndarray:
    """Unit quaternion (w, x, y, z) of the orientation specifier ``attr="text"`` of ``element``, by
    MuJoCo's rules: ``quat`` normalized; ``axisangle`` about the normalized axis, angle in the
    compiler's unit; ``euler`` in the compiler's ``eulerseq`` (each lowercase axis turns about the
    moving frame, each uppercase one about the fixed frame) and unit; ``xyaxes`` with y made
    orthogonal to x; ``zaxis`` the shortest rotation from +Z."""
    v = _numbers(element, attr, text, where)
    scale = math.pi / 180.0 if comp.degree else 1.0
    if attr == "quat":
        return _unit(element, v, "quat", where)
    if attr == "axisangle":
        axis, angle = _unit(element, v[:3], "the axisangle axis", where), v[3] * scale
        return np.r_[math.cos(0.5 * angle), math.sin(0.5 * angle) * axis]
    if attr == "euler":
        q = np.array([1.0, 0.0, 0.0, 0.0])
        for axis, angle in zip(comp.eulerseq, v * scale):
            turn = np.zeros(4)
            turn[0], turn[1 + "xyz".index(axis.lower())] = math.cos(0.5 * angle), math.sin(0.5 * angle)
            q = _quat_mul(q, turn) if axis.islower() else _quat_mul(turn, q)
        return q / np.linalg.norm(q)
    if attr == "xyaxes":
        x = _unit(element, v[:3], "the x axis of xyaxes", where)
        y = _unit(element, v[3:] - x * float(x @ v[3:]), "the y axis of xyaxes", where)
        z = _unit(element, np.cross(x, y), "the cross product of xyaxes", where)
        return _wxyz(pin.Quaternion(np.column_stack([x, y, z])).normalized())
    if attr == "zaxis":
        return _z_quat(_unit(element, v, "zaxis", where))
    raise ValueError(attr)


def _own_orientation(element: ET.Element, where: object):
    found = [a for a in ORIENTATIONS if a in element.attrib]
    if len(found) > 1:
        raise ModelError(f"{_describe(element)} in {where}: multiple orientation specifiers {found} "
                         "(MuJoCo refuses them)")
    return (found[0], element.attrib[found[0]]) if found else None


# elements whose pose default classes may set (pinocchio 4.1 reads only the element's own attributes)
_CLASSED_POSES = ("site", "geom", "camera")
_POSED = ("body", "inertial", "frame", *_CLASSED_POSES)


class _PoseResolver:
    def __init__(self, defaults: Defaults, comp: Compiler, where: object):
        self.defaults, self.comp, self.where = defaults, comp, where

    def orientation(self, element: ET.Element, active: str):
        """``(attr, value)`` of the element's orientation (own, or its class chain's for classed
        elements), or None."""
        own = _own_orientation(element, self.where)
        if own is not None or element.tag not in _CLASSED_POSES:
            return own
        return self.defaults.first(element, ORIENTATIONS, active)

    def get(self, element: ET.Element, attr: str, active: str) -> str | None:
        if element.tag in (*_CLASSED_POSES, "joint", "light"):
            return self.defaults.get(element, attr, active)
        return element.get(attr)

    def fromto(self, element: ET.Element, active: str) -> np.ndarray | None:
        text = self.get(element, "fromto", active) if element.tag in ("site", "geom") else None
        return None if text is None else _numbers(element, "fromto", text, self.where)

    def pose(self, element: ET.Element, active: str) -> tuple[np.ndarray, np.ndarray]:
        """Position (3,) and unit quaternion (4,) of a body, inertial, frame, site, geom or camera
        in its parent's frame (``fromto`` for sites and geoms: the middle, +Z along from - to)."""
        fromto = self.fromto(element, active)
        if fromto is not None:
            return 0.5 * (fromto[:3] + fromto[3:]), _z_quat(
                _unit(element, fromto[:3] - fromto[3:], "fromto's length", self.where))
        text = self.get(element, "pos", active)
        pos = np.zeros(3) if text is None else _numbers(element, "pos", text, self.where)
        spec = self.orientation(element, active)
        quat = np.array([1.0, 0.0, 0.0, 0.0]) if spec is None else orientation_quat(
            element, *spec, self.comp, self.where)
        return pos, quat

    def set_pose(self, element: ET.Element, pos: np.ndarray, quat: np.ndarray) -> None:
        for attr in (*ORIENTATIONS, "pos", "fromto"):
            element.attrib.pop(attr, None)
        element.set("pos", _text(pos))
        element.set("quat", _text(quat))

    def explicit(self, element: ET.Element, active: str) -> None:
        """Rewrite the element's pose as explicit ``pos`` and ``quat`` where pinocchio would misread
        it: an ``euler`` or ``axisangle`` of its own, a pose from its class chain, a site's
        ``fromto``. Anything else is left as written."""
        own = _own_orientation(element, self.where)
        rewrite = own is not None and own[0] in ("euler", "axisangle")
        if element.tag in _CLASSED_POSES:
            fromto = self.fromto(element, active)
            if fromto is not None:
                if element.tag == "site":  # pinocchio reads a site's pos and orientation only
                    self.set_pose(element, *self.pose(element, active))
                return  # a geom's fromto is read by pinocchio as MuJoCo does
            rewrite = rewrite or (own is None and self.orientation(element, active) is not None)
            rewrite = rewrite or ("pos" not in element.attrib and self.get(element, "pos", active) is not None)
        if rewrite:
            pos, quat = self.pose(element, active)
            if element.tag == "inertial" and "fullinertia" in element.attrib:
                raise ModelError(f"{_describe(element)} in {self.where}: fullinertia with an orientation")
            self.set_pose(element, pos, quat)

    def flatten(self, frame: ET.Element, active: str) -> list[ET.Element]:
        """The children of ``<frame>`` with its pose composed into theirs (explicit ``pos``/``quat``,
        a joint's ``pos``/``axis``, a light's ``pos``/``dir``, a geom's ``fromto``) and its
        ``childclass`` made theirs: what MuJoCo compiles, without the frame."""
        p_f, q_f = self.pose(frame, active)
        R = pin.Quaternion(*q_f).toRotationMatrix()
        inner = frame.get("childclass", frame.get("class"))
        kids = list(frame)
        for kid in kids:
            scope = active if inner is None else inner
            if kid.tag in _POSED:
                fromto = self.fromto(kid, scope)
                if kid.tag == "geom" and fromto is not None:
                    kid.set("fromto", _text(np.r_[p_f + R @ fromto[:3], p_f + R @ fromto[3:]]))
                else:
                    if kid.tag == "inertial" and "fullinertia" in kid.attrib:
                        inertia = _numbers(kid, "fullinertia", kid.get("fullinertia"), self.where)
                        I = np.array([[inertia[0], inertia[3], inertia[4]], [inertia[3], inertia[1], inertia[5]],
                                      [inertia[4], inertia[5], inertia[2]]])
                        I = R @ I @ R.T
                        kid.set("fullinertia", _text([I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]]))
                        kid.set("pos", _text(p_f + R @ self.pose(kid, scope)[0]))
                    else:
                        pos, quat = self.pose(kid, scope)
                        self.set_pose(kid, p_f + R @ pos, _quat_mul(q_f, quat))
            elif kid.tag in ("joint", "light"):
                direction = "axis" if kid.tag == "joint" else "dir"
                pos, d = (self.get(kid, attr, scope) for attr in ("pos", direction))
                pos = np.zeros(3) if pos is None else _numbers(kid, "pos", pos, self.where)
                default = (0.0, 0.0, 1.0) if kid.tag == "joint" else (0.0, 0.0, -1.0)
                d = np.array(default) if d is None else _numbers(kid, direction, d, self.where)
                kid.set("pos", _text(p_f + R @ pos))
                kid.set(direction, _text(R @ d))
            if inner is not None:
                if kid.tag in ("body", "frame"):
                    kid.attrib.setdefault("childclass", inner)
                elif kid.tag in ("joint", "geom", "site", "camera", "light"):
                    kid.attrib.setdefault("class", inner)
        return kids

    def walk(self, parent: ET.Element, active: str) -> None:
        i = 0
        while i < len(parent):
            child = parent[i]
            if child.tag == "frame":
                kids = self.flatten(child, active)
                parent.remove(child)
                for j, kid in enumerate(kids):
                    parent.insert(i + j, kid)
                continue  # the children now sit at i (a nested frame is flattened in turn)
            if child.tag in _POSED:
                self.explicit(child, active)
            if child.tag == "body":
                self.walk(child, child.get("childclass", active))
            i += 1


def explicit_poses(root: ET.Element, defaults: Defaults | None = None, comp: Compiler | None = None,
                   where: object = "the MJCF") -> None:
    """Rewrite ``root`` in place so that pinocchio 4.1 reads every pose as MuJoCo compiles it.

    - ``<frame>`` elements (which pinocchio drops with everything inside) are replaced by their
      children, the frame's pose composed into theirs and its ``childclass`` made theirs;
    - an ``euler`` or ``axisangle`` becomes the explicit ``quat`` MuJoCo computes (pinocchio leaves a
      non-unit axis unnormalized, a non-rotation, and reads an uppercase, extrinsic ``eulerseq`` as
      intrinsic);
    - a site's or geom's ``pos`` and orientation from its default classes, and a site's ``fromto``,
      become explicit (pinocchio reads neither);
    - MuJoCo's refusals (several orientation specifiers, a zero axis) raise :class:`ModelError`.

    Poses pinocchio already reads as MuJoCo does (own ``pos``, ``quat``, ``xyaxes``, ``zaxis``) are
    left as written.
    """
    defaults = Defaults(root) if defaults is None else defaults
    comp = compiler(root, where) if comp is None else comp
    resolver = _PoseResolver(defaults, comp, where)
    for worldbody in root.findall("worldbody"):
        resolver.walk(worldbody, "main")


#: :data:`~qpservo.spatial.MJ_TO_VISION` as the quaternion (w, x, y, z).
_MUJOCO_TO_VISION_QUAT = _wxyz(pin.Quaternion(MJ_TO_VISION))


def camera_frames(root: ET.Element, defaults: Defaults | None = None, comp: Compiler | None = None,
                  where: object = "the MJCF") -> dict[str, str]:
    """Give each named MuJoCo ``<camera>`` an empty ``<body>`` of the same name and pose in the vision
    convention (+Z along the optical axis, X right, Y down; MuJoCo's cameras look along -Z with Y up),
    in place, so that the kinematics (pinocchio reads bodies and sites, not cameras) have the camera's
    frame. A camera whose name a body or a site already has gets none: that frame is the camera's, as
    the simulator's :meth:`~qpservo.sim.scene.Scene.camera_pose` takes it, so it must be the camera's
    frame in the vision convention (the camera inside that body, or beside that site in one body,
    turned by pi about X, as the shipped models pose it: ``quat="0 1 0 0"``), and fixed: the kinematics
    would use one frame and MuJoCo render from another. Run after :func:`explicit_poses`. Returns
    ``(no_frame, conflicts)``: ``{name: why}`` of the cameras that are no frame (their ``mode`` is not
    ``fixed``: they turn to track a target, not rigid in their body), and ``{name: message}`` of the
    names whose frame is not their camera's (a camera frame of that name is refused with the message:
    :class:`~qpservo.errors.ModelError`)."""
    defaults = Defaults(root) if defaults is None else defaults
    comp = compiler(root, where) if comp is None else comp
    resolver = _PoseResolver(defaults, comp, where)
    taken = {e.get("name") for tag in ("body", "site") for e in root.iter(tag)} - {None, ""}
    skipped: dict[str, str] = {}
    conflicts: dict[str, str] = {}

    def walk(parent: ET.Element, active: str) -> None:
        for child in list(parent):
            if child.tag == "body":
                walk(child, child.get("childclass", active))
            elif child.tag == "camera":
                name = child.get("name")
                if not name:
                    continue
                mode = defaults.get(child, "mode", active) or "fixed"
                if name in taken:
                    if mode != "fixed":
                        conflicts[name] = (f"camera {name!r} in {where} tracks a target (mode={mode!r}) and is named "
                                           "like a body or site: the kinematics would take that fixed frame while "
                                           "MuJoCo renders from the turning camera; rename one, or make the camera "
                                           "fixed")
                    else:
                        why = _named_frame_mismatch(parent, child, name, resolver, active, where)
                        if why is not None:
                            conflicts[name] = why
                    continue
                if mode != "fixed":
                    skipped[name] = f"the camera's mode is {mode!r}: it turns to track a target, not rigid in its body"
                    continue
                pos, quat = resolver.pose(child, active)
                frame = ET.Element("body", {"name": name, "pos": _text(pos),
                                            "quat": _text(_quat_mul(quat, _MUJOCO_TO_VISION_QUAT))})
                parent.insert(list(parent).index(child) + 1, frame)
                taken.add(name)

    for worldbody in root.findall("worldbody"):
        walk(worldbody, "main")
    return skipped, conflicts


def _named_frame_mismatch(body: ET.Element, camera: ET.Element, name: str, resolver, active: str,
                          where) -> str | None:
    """Why the body or site ``name`` is not the frame of ``camera`` (a child of ``body``) in the vision
    convention, to 1e-9 (the body itself, or a site of ``body``), or ``None`` when it is."""
    pos, quat = resolver.pose(camera, active)
    vision = _quat_mul(quat, _MUJOCO_TO_VISION_QUAT)
    if body.get("name") == name:
        frame, what = (np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])), f"the body {name!r} it is in"
    else:
        site = next((s for s in body.findall("site") if s.get("name") == name), None)
        if site is None:
            return (f"camera {name!r} in {where} (in body {body.get('name')!r}) is named like a body or site in "
                    "another body: the kinematics would use that frame and MuJoCo render from the camera; rename one")
        frame, what = resolver.pose(site, active), f"the site {name!r} beside it"
    offset = float(np.linalg.norm(pos - frame[0]))
    angle = 2.0 * math.degrees(math.acos(min(1.0, abs(float(np.dot(vision, frame[1]))))))
    if offset > 1e-9 or angle > 1e-7:
        return (f"camera {name!r} in {where} is not the frame of {what}: they differ by {offset:.3g} m and "
                f"{angle:.3g} deg, so the kinematics (that frame) and MuJoCo's images (the camera) would disagree. "
                "Pose the camera as that frame turned by pi about X (MuJoCo cameras look along -Z with Y up; "
                'e.g. quat="0 1 0 0" at its origin), or rename one of them')
    return None


def joint_limits(root: ET.Element, defaults: Defaults | None = None, comp: Compiler | None = None,
                 where: object = "the MJCF") -> dict[str, tuple[float, float]]:
    """Position limits ``(lo, hi)`` [rad or m] of every named hinge and slide joint, as MuJoCo's
    ``jnt_range`` where ``jnt_limited``, ``(-inf, inf)`` elsewhere.

    MuJoCo's rules, through the default classes (``childclass`` chain): ``limited="true"`` needs
    ``range`` lo < hi; ``"false"`` is unlimited whatever the range; ``"auto"`` (the default) is
    limited when lo < hi under ``autolimits="true"`` (the default) and refused when a range is given
    under ``autolimits="false"``. A hinge's range is in degrees under ``angle="degree"`` (the default).
    The range is that of the joint's qpos itself: ``ref`` does not shift it.
    """
    defaults = Defaults(root) if defaults is None else defaults
    comp = compiler(root, where) if comp is None else comp
    limits: dict[str, tuple[float, float]] = {}

    def joint(element: ET.Element, active: str) -> None:
        kind = defaults.get(element, "type", active) or "hinge"
        name = element.get("name")
        if kind not in ("hinge", "slide") or not name:
            return
        limited = defaults.get(element, "limited", active) or "auto"
        text = defaults.get(element, "range", active)
        values = _numbers(element, "range", text, where) if text else np.zeros(2)
        if limited not in ("true", "false", "auto"):
            raise ModelError(f"joint {name!r} in {where}: limited={limited!r} range={text!r} (MuJoCo takes "
                             'limited "true", "false" or "auto" and a range of 2 numbers)')
        if limited == "auto":
            if not comp.autolimits and text is not None and values[0] < values[1]:
                raise ModelError(f'joint {name!r} in {where} has a range but no limited under autolimits="false" '
                                 '(MuJoCo refuses it): set limited="true" or "false"')
            limited = "true" if comp.autolimits and values[0] < values[1] else "false"
        if limited == "false":
            limits[name] = (-math.inf, math.inf)
            return
        if not values[0] < values[1]:
            raise ModelError(f"joint {name!r} in {where}: limited with range {values} (MuJoCo needs lo < hi)")
        scale = math.pi / 180.0 if kind == "hinge" and comp.degree else 1.0
        limits[name] = (values[0] * scale, values[1] * scale)

    def walk(parent: ET.Element, active: str) -> None:
        for child in parent:
            if child.tag == "joint":
                joint(child, active)
            elif child.tag == "body":
                walk(child, child.get("childclass", active))
            elif child.tag == "frame":
                walk(child, child.get("childclass", child.get("class", active)))

    for worldbody in root.findall("worldbody"):
        walk(worldbody, "main")
    return limits
