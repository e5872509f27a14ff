r"""A MuJoCo scene of models/scenes/: robot + target + lights, with poses, sites, mocap and rendering.

Conventions: the world frame of the scene is the robot's base frame (scenes include the robot at the
origin). Camera poses are returned in the vision convention: the pose of a site or body named like the
camera when the model carries one (the robot models' vision-convention ``camera`` frame), else the
MuJoCo camera's pose converted by :func:`~qpservo.sim._mujoco.mujoco_camera_pose`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import models
from ..camera import PinholeCamera
from ..errors import InvalidFrameError, InvalidValueError, ModelError
from ..qp.limits.occlusion import CapsuleOccluder, SphereOccluder
from ._mujoco import mujoco, mujoco_camera_pose

SCENES_DIR = models.MODELS_DIR / "scenes"  # found as the package data of an installed wheel too


def scene_names() -> list[str]:
    """Names of the scenes shipped in models/scenes/ (files not meant to be included alone excluded)."""
    skip = {"common", "free_camera"}
    return sorted(p.stem for p in SCENES_DIR.glob("*.xml") if p.stem not in skip)


def scene_path(name: str | Path) -> Path:
    """Absolute path of a scene given by name (``"panda_four_points"``) or by path."""
    p = Path(name)
    if p.suffix != ".xml":
        p = SCENES_DIR / f"{name}.xml"
    p = p.resolve()
    if not p.is_file():
        raise ModelError(f"scene {str(name)!r} not found at {p}; shipped scenes: {', '.join(scene_names())}")
    return p


def _pose(pos, mat) -> np.ndarray:
    M = np.eye(4)
    M[:3, :3] = np.asarray(mat).reshape(3, 3)
    M[:3, 3] = pos
    return M


class Scene:
    """MuJoCo model and data of a scene file, loaded by absolute path (MuJoCo resolves the assets of
    included files relative to the main file only when given an absolute path).

    Args:
        name: scene name in models/scenes/ or a path to an MJCF file.
    """

    def __init__(self, name: str | Path):
        self.path = scene_path(name)
        try:
            self.model = mujoco.MjModel.from_xml_path(str(self.path))
        except ValueError as exc:  # MuJoCo reports XML and compile errors as ValueError
            raise ModelError(f"MuJoCo cannot load {self.path}: {exc}") from exc
        self.data = mujoco.MjData(self.model)
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        mujoco.mj_forward(self.model, self.data)

    # -- names ----------------------------------------------------------------------------
    def _id(self, kind, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            n = {mujoco.mjtObj.mjOBJ_SITE: self.model.nsite, mujoco.mjtObj.mjOBJ_BODY: self.model.nbody,
                 mujoco.mjtObj.mjOBJ_CAMERA: self.model.ncam, mujoco.mjtObj.mjOBJ_JOINT: self.model.njnt,
                 mujoco.mjtObj.mjOBJ_GEOM: self.model.ngeom, mujoco.mjtObj.mjOBJ_ACTUATOR: self.model.nu}[kind]
            valid = [mujoco.mj_id2name(self.model, kind, j) or "" for j in range(n)]
            raise InvalidFrameError(name, [v for v in valid if v])
        return i

    def has(self, kind: str, name: str) -> bool:
        """Whether the model has a ``kind`` ("site", "body", "camera", "joint") called ``name``."""
        obj = getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}")
        return mujoco.mj_name2id(self.model, obj, name) >= 0

    def sites(self, prefix: str) -> list[str]:
        """Names of the sites ``prefix0, prefix1, ...`` in index order."""
        names = []
        while self.has("site", f"{prefix}{len(names)}"):
            names.append(f"{prefix}{len(names)}")
        if not names:
            raise InvalidFrameError(f"{prefix}0", [self.model.site(i).name for i in range(self.model.nsite)])
        return names

    # -- poses ----------------------------------------------------------------------------
    def site_positions(self, names: list[str]) -> np.ndarray:
        """World positions (N, 3) [m] of the named sites."""
        ids = [self._id(mujoco.mjtObj.mjOBJ_SITE, n) for n in names]
        return self.data.site_xpos[ids].copy()

    def body_pose(self, name: str) -> np.ndarray:
        """World pose ``wMb`` (4, 4) of a body."""
        i = self._id(mujoco.mjtObj.mjOBJ_BODY, name)
        return _pose(self.data.xpos[i], self.data.xmat[i])

    def site_pose(self, name: str) -> np.ndarray:
        """World pose (4, 4) of a site."""
        i = self._id(mujoco.mjtObj.mjOBJ_SITE, name)
        return _pose(self.data.site_xpos[i], self.data.site_xmat[i])

    def camera_pose(self, name: str = "camera") -> np.ndarray:
        """Vision-convention pose ``wMc`` (4, 4) of camera ``name`` (see the module docstring)."""
        if self.has("site", name):
            return self.site_pose(name)
        if self.has("body", name):
            return self.body_pose(name)
        return mujoco_camera_pose(self.data, self._id(mujoco.mjtObj.mjOBJ_CAMERA, name))

    def occluders(self, geoms=(), bodies=()) -> list:
        """QP occluders (:class:`~qpservo.qp.limits.occlusion.CapsuleOccluder` /
        :class:`~qpservo.qp.limits.occlusion.SphereOccluder`) of the named geoms: capsules and spheres
        as they are, cylinders as the capsule of the same axis and radius (which contains them). A geom
        of the world body is given in the world frame; a geom of another body in that body's frame
        (``frame`` = the body name, which is the robot's link frame of the same name). ``bodies``: every
        sphere, capsule and cylinder geom of these bodies (a robot's links, for self-occlusion).

        Raises:
            InvalidValueError: a geom of another type (the message names it).
        """
        m, d = self.model, self.data
        ids = [self._id(mujoco.mjtObj.mjOBJ_GEOM, name) for name in geoms]
        round_kinds = {int(mujoco.mjtGeom.mjGEOM_SPHERE), int(mujoco.mjtGeom.mjGEOM_CAPSULE),
                       int(mujoco.mjtGeom.mjGEOM_CYLINDER)}
        for body in bodies:
            b = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
            ids += [g for g in range(m.ngeom) if m.geom_bodyid[g] == b and int(m.geom_type[g]) in round_kinds]
        out = []
        for g in ids:
            name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_GEOM, g) or f"geom {g}"
            kind, size, body = int(m.geom_type[g]), m.geom_size[g], int(m.geom_bodyid[g])
            if body == 0:  # world: its pose in the world frame
                pos, mat, frame = d.geom_xpos[g].copy(), d.geom_xmat[g].reshape(3, 3).copy(), "world"
            else:  # in its body's frame
                mat = np.zeros(9)
                mujoco.mju_quat2Mat(mat, m.geom_quat[g])
                pos, mat = m.geom_pos[g].copy(), mat.reshape(3, 3)
                frame = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_BODY, body)
            if kind == mujoco.mjtGeom.mjGEOM_SPHERE:
                out.append(SphereOccluder(pos, float(size[0]), frame=frame))
            elif kind in (mujoco.mjtGeom.mjGEOM_CAPSULE, mujoco.mjtGeom.mjGEOM_CYLINDER):
                axis = mat[:, 2] * float(size[1])
                out.append(CapsuleOccluder(pos - axis, pos + axis, float(size[0]), frame=frame))
            elif kind == mujoco.mjtGeom.mjGEOM_BOX:  # the capsule along its longest side that contains it
                long = int(np.argmax(size[:3]))
                others = [float(size[i]) for i in range(3) if i != long]
                axis = mat[:, long] * float(size[long])  # a corner lies on the cap around the segment's end
                out.append(CapsuleOccluder(pos - axis, pos + axis, float(np.hypot(*others)), frame=frame))
            else:
                raise InvalidValueError(f"geom {name!r} is not a sphere, capsule, cylinder or box: it cannot be "
                                        "an occluder")
        return out

    def hidden(self, eye, points, exclude_body: str | None = None, near: float = 0.03) -> np.ndarray:
        """Which ``points`` (N, 3) [m, world] are hidden from ``eye`` (3,) by a geom, ignoring the geoms
        of ``exclude_body`` (the target's own plate) and anything within ``near`` [m] of the eye (the
        camera's own housing): (N,) bool.

        Ray casting (``mj_ray``) both ways along each sight line, from the point towards the eye and
        from ``near`` in front of the eye towards the point: MuJoCo's ray-plane test is one-sided (a
        plane is hit only from its front), so one direction alone sees through a plane from behind (a
        point under the floor, seen from above it)."""
        m, d = self.model, self.data
        exclude = -1 if exclude_body is None else self._id(mujoco.mjtObj.mjOBJ_BODY, exclude_body)
        geom = np.zeros(1, dtype=np.int32)
        eye = np.asarray(eye, dtype=float)
        out = np.zeros(len(points), dtype=bool)
        for i, p in enumerate(np.asarray(points, dtype=float)):
            ray = eye - p
            length = float(np.linalg.norm(ray))
            if length <= near:  # nothing can stand between them
                continue
            x = mujoco.mj_ray(m, d, p, ray, None, 1, exclude, geom)
            if 0.0 <= x < 1.0 - near / length:
                out[i] = True
                continue
            start = eye - ray * (near / length)  # near [m] from the eye towards the point
            x = mujoco.mj_ray(m, d, start, p - start, None, 1, exclude, geom)
            out[i] = 0.0 <= x < 1.0
        return out

    def camera_intrinsics(self, name: str = "camera") -> PinholeCamera:
        r"""Intrinsics of MuJoCo camera ``name`` in the pixel-corner convention (see
        :mod:`qpservo.sim.measurement`), at the camera's ``resolution`` (W, H) (640 x 480 without one).

        A camera with a sensor (``sensorsize``, with ``focal``/``focalpixel`` and
        ``principal``/``principalpixel``; MuJoCo's ``cam_intrinsic`` = (fx, fy, cx, cy) and
        ``cam_sensorsize`` = (sx, sy), lengths): :math:`p_x = f_x W / s_x`, :math:`p_y = f_y H / s_y`,
        :math:`u_0 = W/2 - c_x W / s_x`, :math:`v_0 = H/2 - c_y H / s_y` (signs checked against MuJoCo's
        renders: a positive principal offset moves the image towards smaller u and v). Otherwise :math:`p_x = p_y = (H/2)/\tan(\mathrm{fovy}/2)`
        and the principal point at the image centre (W/2, H/2)."""
        m = self.model
        i = self._id(mujoco.mjtObj.mjOBJ_CAMERA, name)
        w, h = (int(r) for r in m.cam_resolution[i])
        if w <= 1 or h <= 1:
            w, h = 640, 480
        sx, sy = (float(v) for v in m.cam_sensorsize[i])
        if sx > 0.0 and sy > 0.0:
            fx, fy, cx, cy = (float(v) for v in m.cam_intrinsic[i])
            return PinholeCamera(width=w, height=h, px=fx / sx * w, py=fy / sy * h, u0=0.5 * w - cx / sx * w,
                                 v0=0.5 * h - cy / sy * h)
        return PinholeCamera.from_fovy(float(m.cam_fovy[i]), w, h)

    def set_mocap_pose(self, body: str, wMb) -> None:
        """Place a mocap body at pose ``wMb`` (4, 4) (takes effect at the next forward/step)."""
        i = self._id(mujoco.mjtObj.mjOBJ_BODY, body)
        k = int(self.model.body_mocapid[i])
        if k < 0:
            raise ModelError(f"body {body!r} of {self.path.name} is not a mocap body")
        quat = np.empty(4)
        mujoco.mju_mat2Quat(quat, np.ascontiguousarray(wMb[:3, :3]).reshape(-1))
        self.data.mocap_pos[k] = wMb[:3, 3]
        self.data.mocap_quat[k] = quat

    def forward(self) -> None:
        """Recompute positions after changing qpos or mocap poses."""
        mujoco.mj_forward(self.model, self.data)

    # -- rendering --------------------------------------------------------------------------
    def render(self, camera: str | int | mujoco.MjvCamera = "camera", width: int = 640,
               height: int = 480) -> np.ndarray:
        """RGB image (height, width, 3) uint8 seen by a MuJoCo camera (name, id, -1: free view, or an
        ``MjvCamera``); one renderer per resolution [px], kept until :meth:`close`."""
        key = (width, height)
        if key not in self._renderers:
            self._renderers[key] = mujoco.Renderer(self.model, height=height, width=width)
        r = self._renderers[key]
        r.update_scene(self.data, camera=camera)
        return r.render()

    def render_external(self, width: int = 640, height: int = 480, lookat=(0.3, 0.0, 0.4),
                        distance: float = 2.0, azimuth: float = 135.0, elevation: float = -25.0):
        """RGB image (height, width, 3) of the scene from an orbiting free camera (for videos) looking
        at ``lookat`` (3,) [m] from ``distance`` [m], ``azimuth`` and ``elevation`` [deg]."""
        cam = mujoco.MjvCamera()
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        return self.render(cam, width, height)

    def close(self) -> None:
        """Release the renderers' OpenGL contexts."""
        for r in self._renderers.values():
            r.close()
        self._renderers.clear()
