r"""Task builders: turn one :class:`~qpservo.sim.measurement.Observation` into a
:class:`~qpservo.task.VisualTask` (and the image points the QP law must keep in view).

Each builder knows its target kind, computes its desired features from the desired pose ``cdMo``
(the image the camera would see there: "teach by showing" without rendering), and converts pixels to
normalized coordinates with the *controller's* camera, which may differ from the true one (intrinsics
error). Depth-like information the features need (point depths Z, the target plane) comes from the
true pose scaled by ``depth_scale`` (``depth="true"``) or from the desired depth (``depth="desired"``),
as ViSP examples do.
"""

from __future__ import annotations

import numpy as np

from ..camera import PinholeCamera
from ..errors import InvalidValueError, NonFiniteError, UnknownOptionError
from ..features.ellipse import Ellipse
from ..features.geometry import inverse_depth_plane, project_circle, transform_plane
from ..features.lines import Line
from ..features.points import MAX_NORMALIZED, ImagePoint
from ..features.pose import ThetaU, Translation
from ..features.two_half_d import TwoHalfD
from ..spatial import inverse
from ..task import VisualTask
from ..vision.lines import lines_from_corners
from ..vision.markers import marker_pose
from .measurement import DISC_RADIUS, Observation

DEPTH_SOURCES = ("true", "desired")
_TARGET_PLANE = np.array([0.0, 0.0, 1.0, 0.0])  # z = 0 in the target frame


def _normalized(camera: PinholeCamera, uv) -> np.ndarray:
    """Normalized coordinates (N, 2) [-] of pixels ``uv`` (N, 2) [px] through ``camera``."""
    uv = np.asarray(uv, dtype=float)
    return np.column_stack(camera.pixel_to_normalized(uv[:, 0], uv[:, 1]))


class TaskBuilder:
    """Base class. Subclasses set ``kind`` and implement ``set_desired`` and ``build``.

    Args:
        camera: the controller's intrinsics [px].
        interaction: ``"current"``, ``"desired"`` or ``"mean"`` (see :class:`~qpservo.task.VisualTask`).
        depth: ``"true"`` (true depth times ``depth_scale``) or ``"desired"`` (depths of the desired pose).
        depth_scale: multiplicative depth error [-] (1 = exact).
        true_camera: the intrinsics the measurement used (normalized coordinates of ``obs.ellipse``);
            ``None``: the controller's ``camera``.
    """

    kind = "four_points"

    def __init__(self, camera: PinholeCamera, interaction: str = "current", depth: str = "true",
                 depth_scale: float = 1.0, true_camera: PinholeCamera | None = None):
        self.check_depth(depth, depth_scale)
        self.camera, self.interaction, self.depth, self.depth_scale = camera, interaction, depth, depth_scale
        self.true_camera = true_camera
        self.cdMo: np.ndarray | None = None

    @classmethod
    def check_depth(cls, depth: str, depth_scale: float) -> None:
        """Refuse a depth source this builder does not apply (:class:`UnknownOptionError`, and
        :class:`InvalidValueError` from a builder that cannot model one), rather than run as if it were
        unset; checked at construction and by the configuration (:func:`~.config.check_parts`). The
        scale is checked by the sensor's configuration (finite, > 0)."""
        if depth not in DEPTH_SOURCES:
            raise UnknownOptionError("depth source", depth, DEPTH_SOURCES)

    def set_desired(self, cdMo, oP) -> None:
        """Desired pose (4, 4) of the target in the desired camera and the tracked object points (N, 3).

        The desired image points are taught by showing: the pixels the true camera sees at the desired
        pose, normalized through the controller's camera like every measurement (so that, whatever the
        intrinsics error, the features reach their desired value exactly when the image does)."""
        self.cdMo = np.asarray(cdMo, dtype=float)
        self.oP = np.asarray(oP, dtype=float)
        cP = self.oP @ self.cdMo[:3, :3].T + self.cdMo[:3, 3]
        if not np.all(cP[:, 2] > 0):
            raise InvalidValueError(
                f"the desired pose cdMo puts the target's points at depths Z = {np.round(cP[:, 2], 4)} m in the "
                "desired camera: every one must be in front of it (Z > 0; cdMo is the target's pose in the "
                "desired camera frame, +Z along the optical axis)")
        self.Z_desired = cP[:, 2]
        self.xy_desired = self._as_measured(cP)

    def _as_measured(self, cP: np.ndarray) -> np.ndarray:
        """Normalized coordinates (N, 2) [-] the law reads for camera-frame points ``cP`` (N, 3) [m] in
        front of the camera: their pixels in the true camera, normalized through the law's, as every
        measurement is."""
        true_cam = self.true_camera or self.camera
        uv = np.column_stack(true_cam.normalized_to_pixel(cP[:, 0] / cP[:, 2], cP[:, 1] / cP[:, 2]))
        return _normalized(self.camera, uv)

    def _pose(self, obs: Observation) -> np.ndarray | None:
        """The target pose ``cMo`` (4, 4) the controller estimates from the measured corners (solvePnP
        through its own intrinsics, in both measurement modes, so pixel noise and intrinsics errors
        reach the pose). With a corner missing there is no estimate: ``obs.cMo``, which is the true pose
        in geometric mode (the classic law's run past the image border stays comparable) and ``None``
        in image mode (no marker detected)."""
        if not obs.all_found:
            return obs.cMo
        try:
            return marker_pose(obs.uv, self.oP, self.camera)
        except (InvalidValueError, NonFiniteError):
            return None

    def _depths(self, cMo) -> np.ndarray:
        if self.depth == "desired":
            return self.Z_desired.copy()
        return (self.oP @ cMo[2, :3] + cMo[2, 3]) * self.depth_scale

    def _points(self, obs: Observation, cMo) -> ImagePoint | list:
        """The tracked points to keep in view: the measured ones, and where a point was not found (out
        of the image) its projection by the pose ``cMo`` the task is built from (the true pose in
        geometric mode: :meth:`_pose`), taken through the true camera to pixels and normalized through
        the law's as every measurement, so that the field-of-view rows push it back rather than
        vanish; ``[]`` (no point to keep at this step: the task's own features are no points) where a
        point is behind the camera or beyond any image (more than 84 deg off the axis)."""
        Z = self._depths(cMo)
        if np.any(Z <= 0):
            return []
        found = np.asarray(obs.found, dtype=bool)
        xy = np.empty((found.shape[0], 2))
        xy[found] = _normalized(self.camera, obs.uv[found])
        if not found.all():
            cP = self.oP[~found] @ cMo[:3, :3].T + cMo[:3, 3]
            if np.any(cP[:, 2] <= 0):
                return []
            xy[~found] = self._as_measured(cP)
            if np.any(np.abs(xy) > MAX_NORMALIZED):
                return []
        return ImagePoint(xy[:, 0], xy[:, 1], Z)

    def build(self, obs: Observation, cMo_true) -> tuple[VisualTask, ImagePoint | list | None] | None:
        """The task and the image points to keep in view (``None``: the task's own image points; ``[]``:
        none at this step) for one observation; ``None`` when the observation does not give the
        features (target lost). ``cMo_true``: true pose (4, 4)."""
        raise NotImplementedError


class PointsTask(TaskBuilder):
    """IBVS on N image points (Chaumette 2014, eq. 6); also the eye-to-hand markers."""

    #: frames a lost point's image position is extrapolated (constant image velocity) before its rows
    #: are dropped: a short occlusion then neither removes nor restores rows abruptly
    predict_frames = 5

    def __init__(self, camera, interaction="current", depth="true", depth_scale=1.0, true_camera=None,
                 kind="four_points"):
        super().__init__(camera, interaction, depth, depth_scale, true_camera)
        self.kind = kind
        self._track = None  # (last xy (N, 2), previous xy (N, 2), frames each point has been missing (N,))

    def _predicted(self, xy: np.ndarray, found: np.ndarray):
        """Measured points, and the recently lost ones extrapolated from their last two positions:
        ``(xy (N, 2), usable (N,))``."""
        track = self._track
        if track is None or track[0].shape != xy.shape:
            last, prev, missing = np.where(found[:, None], xy, np.nan), np.full(xy.shape, np.nan), np.zeros(len(xy), int)
        else:
            last, prev, missing = track
            missing = np.where(found, 0, missing + 1)
            velocity = np.nan_to_num(last - prev)
            extrapolated = last + velocity
            prev, last = last, np.where(found[:, None], xy, extrapolated)
        self._track = (last, prev, missing)
        usable = found | ((missing <= self.predict_frames) & np.isfinite(last).all(axis=1))
        return last, usable

    def set_desired(self, cdMo, oP) -> None:
        super().set_desired(cdMo, oP)
        self.desired = ImagePoint(self.xy_desired[:, 0], self.xy_desired[:, 1], self.Z_desired)

    def build(self, obs, cMo_true):
        """The task of the points found (a point lost for at most :attr:`predict_frames` frames is
        extrapolated; a visibility mask when some are missing longer); ``None`` when the rest no
        longer constrain the camera motion as all of them do (target lost)."""
        found = np.asarray(obs.found, dtype=bool)
        if not found.any():
            self._track = None
            return None
        xy_all, found = self._predicted(_normalized(self.camera, np.nan_to_num(obs.uv)), found)
        xy = xy_all[found]
        Z = self._depths(cMo_true)[found]
        if np.any(Z <= 0):
            return None
        task = VisualTask(self.interaction)
        task.add(ImagePoint(xy[:, 0], xy[:, 1], Z), self.desired, visible=None if found.all() else found)
        if not task.complete and not task.observability()[0]:
            return None
        return task, None


class PoseTask(TaskBuilder):
    r"""PBVS: :math:`({}^{c^*}t_c, \theta u({}^{c^*}R_c))` from the marker pose estimated from the
    measured corners (:meth:`TaskBuilder._pose`, geometric and image modes alike),
    :math:`{}^{c^*}M_c = {}^{c^*}M_o\,({}^cM_o)^{-1}`; the marker corners are kept in view."""

    kind = "aruco"

    def build(self, obs, cMo_true):
        cMo = self._pose(obs)
        if cMo is None:
            return None
        cdMc = self.cdMo @ inverse(cMo)
        task = VisualTask(self.interaction)
        task.add(Translation.from_pose(cdMc, kind="cdMc"))
        task.add(ThetaU.from_pose(cdMc, kind="cdRc"))
        return task, self._points(obs, cMo)


class TwoHalfDTask(TaskBuilder):
    r"""2-1/2D servoing (Malis 1999) on the marker centre, from the marker pose estimated from the
    measured corners (:meth:`TaskBuilder._pose`).

    ``depth_scale`` reaches the one metric quantity, the depth in the interaction matrix (as in
    :class:`~.tasks_homography.HomographyTwoHalfDTask`): the law's :math:`Z` and :math:`Z^*` are the
    estimated pose's times ``depth_scale``, so the feature :math:`\log(Z/Z^*)` keeps the estimated
    ratio. ``depth="desired"`` (:math:`Z^*` for :math:`Z`) is refused (:meth:`check_depth`): with
    :math:`Z = Z^*` the feature would read 0 whatever the distance."""

    kind = "aruco"

    @classmethod
    def check_depth(cls, depth: str, depth_scale: float) -> None:
        super().check_depth(depth, depth_scale)
        if depth == "desired":
            raise InvalidValueError(
                "TwoHalfDTask does not model depth='desired' (Z* for Z): its feature log(Z/Z*) would be 0 "
                "whatever the distance; use depth='true' with a depth_scale for a depth error")

    def set_desired(self, cdMo, oP) -> None:
        super().set_desired(cdMo, oP)
        d = TwoHalfD.from_pose(self.cdMo, self.cdMo, np.zeros(3))
        self._Z_desired = float(d.point.Z[0])
        Z = self._Z_desired * self.depth_scale
        self.desired = TwoHalfD(d.point.x[0], d.point.y[0], Z, Z, np.eye(3))

    def build(self, obs, cMo_true):
        cMo = self._pose(obs)
        if cMo is None:
            return None
        f = TwoHalfD.from_pose(cMo, self.cdMo, np.zeros(3))
        s = self.depth_scale
        task = VisualTask(self.interaction)
        task.add(TwoHalfD(f.point.x[0], f.point.y[0], f.point.Z[0] * s, self._Z_desired * s, f.rotation.R),
                 self.desired)
        return task, self._points(obs, cMo)


class EllipseTask(TaskBuilder):
    r"""Ellipse moments of the disc (ViSP ``vpFeatureEllipse``), plane :math:`1/Z = Ax + By + C` from the
    true pose (``depth_scale`` scales Z); the ends of the ellipse's principal axes are kept in view."""

    kind = "disc"

    def set_desired(self, cdMo, oP) -> None:
        """The desired ellipse taught by showing, as the points are: the disc's image at ``cdMo`` in the
        true camera's normalized coordinates (the true pixels), read through the controller's camera
        like every measured ellipse (:meth:`_law_moments`), so that the task error is zero exactly when
        the image is the desired one, whatever the intrinsics error. Its plane is the true one."""
        super().set_desired(cdMo, oP)
        s, plane = project_circle(self.cdMo, np.zeros(3), np.array([0.0, 0.0, 1.0]), DISC_RADIUS)
        self.desired = Ellipse(*self._law_moments(s), plane=plane)

    def _law_moments(self, s) -> np.ndarray:
        """Ellipse moments ``(xc, yc, n20, n11, n02)`` (5,) in the measurement's (true camera's)
        normalized coordinates converted, through pixels, to the controller's camera's."""
        xc, yc, n20, n11, n02 = np.asarray(s, dtype=float)[:5]
        true_cam = self.true_camera or self.camera  # intrinsics of the measurement
        u, v = true_cam.u0 + true_cam.px * xc, true_cam.v0 + true_cam.py * yc
        c = self.camera
        sx, sy = true_cam.px / c.px, true_cam.py / c.py
        return np.array([(u - c.u0) / c.px, (v - c.v0) / c.py, n20 * sx * sx, n11 * sx * sy, n02 * sy * sy])

    def build(self, obs, cMo_true):
        if obs.ellipse is None:
            return None
        s = self._law_moments(obs.ellipse)
        if self.depth == "desired":
            plane = self.desired.plane
        else:
            plane = inverse_depth_plane(transform_plane(cMo_true, _TARGET_PLANE)) / self.depth_scale
        try:
            feature = Ellipse(*s, plane=plane)
        except InvalidValueError:  # degenerate moments or centre behind the camera: no ellipse feature
            return None
        task = VisualTask(self.interaction)
        task.add(feature, self.desired)
        w, V = np.linalg.eigh(np.array([[s[2], s[3]], [s[3], s[4]]]))
        axes = 2.0 * np.sqrt(np.maximum(w, 0.0))[None, :] * V  # columns: semi-axes (filled ellipse)
        ends = np.array([s[:2] + axes[:, 0], s[:2] - axes[:, 0], s[:2] + axes[:, 1], s[:2] - axes[:, 1]])
        iZ = plane[0] * ends[:, 0] + plane[1] * ends[:, 1] + plane[2]
        keep = ImagePoint(ends[:, 0], ends[:, 1], 1.0 / iZ) if np.all(iZ > 0) else []  # []: none this step
        return task, keep


class LinesTask(TaskBuilder):
    r"""The four edge lines :math:`(\rho, \theta)` of the square (ViSP ``vpFeatureLine``), through
    consecutive measured corners, each on the target plane: from the true pose with its distance times
    ``depth_scale`` (``depth="true"``), or the plane at the desired pose (``depth="desired"``)."""

    kind = "square"

    def set_desired(self, cdMo, oP) -> None:
        super().set_desired(cdMo, oP)
        self.plane_desired = transform_plane(self.cdMo, _TARGET_PLANE)
        rt = lines_from_corners(self.xy_desired)
        self.desired = Line(rt[:, 0], rt[:, 1], self.plane_desired)

    def build(self, obs, cMo_true):
        if not obs.all_found:
            return None
        try:
            rt = lines_from_corners(_normalized(self.camera, obs.uv))
        except InvalidValueError:  # coincident corners (a degenerate detection): no lines, target lost
            return None
        if self.depth == "desired":
            plane = self.plane_desired.copy()
        else:
            plane = transform_plane(cMo_true, _TARGET_PLANE)
            plane[3] *= self.depth_scale
        task = VisualTask(self.interaction)
        task.add(Line(rt[:, 0], rt[:, 1], plane), self.desired)
        return task, self._points(obs, cMo_true)
