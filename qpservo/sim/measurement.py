r"""Measurements of the target seen by a camera: ``geometric`` (true projection of the target's sites)
or ``image`` (MuJoCo offscreen rendering + OpenCV), and a :class:`Sensor` adding the defects of a real
camera (pixel noise, whole-frame latency, dropped frames).

Pixel convention: (u, v) [px] are continuous coordinates where pixel (i, j) covers
:math:`[i, i+1) \times [j, j+1)`, so the optical axis of an OpenGL/MuJoCo camera crosses the image at
exactly (W/2, H/2) = (u0, v0) of the default :class:`~qpservo.camera.PinholeCamera`. OpenCV returns
pixel-centre coordinates; the image measurement adds 0.5 px once, here.

Target kinds (models/targets/): ``four_points`` (sites ``target_p*``, coloured disc centroids),
``disc`` (rim sites ``target_r*``, ellipse moments), ``square`` (corner sites ``target_c*``),
``aruco`` (marker corner sites ``target_m*``, corners and the solvePnP pose), ``ee_markers`` (the
coloured discs ``marker*`` on the Panda's flange, body ``flange``, for eye-to-hand).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field, replace

import numpy as np

from .. import vision
from ..camera import PinholeCamera
from ..errors import InvalidDepthError, InvalidValueError, UnknownOptionError
from ..features.geometry import project_circle
from ..spatial import inverse
from .scene import Scene

TARGET_KINDS = {"four_points": "target_p", "disc": "target_r", "square": "target_c", "aruco": "target_m",
                "ee_markers": "marker"}
"""Target kind -> prefix of its tracked sites (``ee_markers``: the discs on the Panda's flange plate)."""
MODES = ("geometric", "image")
DISC_RADIUS = 0.06  # [m], models/targets/disc.xml
MIN_DISC_AREA = 20.0
"""Smallest disc image [px^2] that gives an ellipse: the image measurement's smallest dark region."""
CONTOUR_POINTS = 64
"""Points on the measured ellipse's contour that the :class:`Sensor`'s pixel noise perturbs before the
ellipse is fitted again (:func:`noisy_ellipse`)."""


def ellipse_pixels(ellipse, camera: PinholeCamera) -> tuple[np.ndarray, np.ndarray]:
    """Centre (2,) [px] and centred second moments per area (2, 2) [px^2] of the filled ellipse
    ``(xc, yc, n20, n11, n02)`` in normalized coordinates of ``camera``."""
    xc, yc, n20, n11, n02 = np.asarray(ellipse, dtype=float)[:5]
    centre = np.array([camera.u0 + camera.px * xc, camera.v0 + camera.py * yc])
    N = np.array([[n20 * camera.px**2, n11 * camera.px * camera.py], [n11 * camera.px * camera.py, n02 * camera.py**2]])
    return centre, N


def ellipse_from_pixels(centre, N, camera: PinholeCamera) -> np.ndarray:
    """The inverse of :func:`ellipse_pixels`: ``(xc, yc, n20, n11, n02)`` (5,) in normalized coordinates."""
    return np.array([(centre[0] - camera.u0) / camera.px, (centre[1] - camera.v0) / camera.py,
                     N[0, 0] / camera.px**2, N[0, 1] / (camera.px * camera.py), N[1, 1] / camera.py**2])


def ellipse_in_image(ellipse, camera: PinholeCamera) -> bool:
    """Whether the image measurement would measure this ellipse: its filled image, of at least
    :data:`MIN_DISC_AREA`, covers no pixel of the image's border (the pixel centres, 0.5 px inside the
    image's edges, lie outside it), the rule of :func:`qpservo.vision.touches_border`."""
    centre, N = ellipse_pixels(ellipse, camera)
    det = N[0, 0] * N[1, 1] - N[0, 1] ** 2
    if not (np.all(np.isfinite(N)) and N[0, 0] > 0.0 and det > 0.0):
        return False
    half = 2.0 * np.sqrt(np.diag(N))  # the filled ellipse {p : p^T (4 N)^-1 p <= 1}: its half extents
    lo, hi = centre - half, centre + half
    size = np.array([camera.width, camera.height])
    return bool(4.0 * np.pi * np.sqrt(det) >= MIN_DISC_AREA and np.all(lo > 0.5) and np.all(hi < size - 0.5))


def ellipse_contour(ellipse, camera: PinholeCamera, n: int = CONTOUR_POINTS) -> np.ndarray:
    """``n`` points (n, 2) [px] on the ellipse's contour, evenly spaced in its parametric angle."""
    centre, N = ellipse_pixels(ellipse, camera)
    w, V = np.linalg.eigh(4.0 * N)
    A = V * np.sqrt(np.maximum(w, 0.0))  # A A^T = 4 N: the contour is centre + A (cos t, sin t)
    t = 2.0 * np.pi * np.arange(n) / n
    return centre + np.column_stack([np.cos(t), np.sin(t)]) @ A.T


def fit_ellipse(uv) -> tuple[np.ndarray, np.ndarray] | None:
    """Least-squares ellipse through points (n, 2) [px], n >= 6 (Fitzgibbon's direct fit in Halir and
    Flusser's form, on centred and scaled points): its centre (2,) [px] and the centred second moments
    per area (2, 2) [px^2] of the filled ellipse; ``None`` when the points fit no ellipse."""
    uv = np.asarray(uv, dtype=float)
    m = uv.mean(axis=0)
    scale = np.sqrt(np.mean(np.sum((uv - m) ** 2, axis=1)))
    if not scale > 0.0:
        return None
    x, y = ((uv - m) / scale).T
    D1 = np.column_stack([x * x, x * y, y * y])
    D2 = np.column_stack([x, y, np.ones_like(x)])
    S1, S2, S3 = D1.T @ D1, D1.T @ D2, D2.T @ D2
    try:
        T = -np.linalg.solve(S3, S2.T)
        M = S1 + S2 @ T
        M = np.array([M[2] / 2.0, -M[1], M[0] / 2.0])  # C1^-1 M
        w, V = np.linalg.eig(M)
    except np.linalg.LinAlgError:
        return None
    V = np.real(V)
    ok = 4.0 * V[0] * V[2] - V[1] ** 2 > 0.0
    if not ok.any():
        return None
    a, b, c = V[:, int(np.argmax(ok))]
    d, e, f = T @ np.array([a, b, c])
    Q = np.array([[a, b / 2.0], [b / 2.0, c]])
    try:
        p0 = np.linalg.solve(Q, -0.5 * np.array([d, e]))
    except np.linalg.LinAlgError:
        return None
    k = -(f + 0.5 * (d * p0[0] + e * p0[1]))  # the ellipse: (p - p0)^T Q (p - p0) = k
    if not k / (a + c) > 0.0:
        return None
    N = np.linalg.inv(Q / k) / 4.0 * scale**2
    return m + scale * p0, N


def noisy_ellipse(ellipse, camera: PinholeCamera, noise_px: float, rng, n: int = CONTOUR_POINTS) -> np.ndarray | None:
    """The ellipse ``(xc, yc, n20, n11, n02)`` measured from ``n`` contour points (:func:`ellipse_contour`)
    each moved by Gaussian noise of standard deviation ``noise_px`` [px] in u and v (as every tracked
    point is) and fitted again (:func:`fit_ellipse`); ``None`` when the noisy points fit no ellipse."""
    uv = ellipse_contour(ellipse, camera, n)
    fit = fit_ellipse(uv + rng.normal(0.0, noise_px, uv.shape))
    return None if fit is None else ellipse_from_pixels(*fit, camera)


@dataclass
class Observation:
    """What the camera measured of the target at one frame.

    Attributes:
        uv: tracked points (N, 2) [px] (disc centroids, square or marker corners, disc rim points in
            geometric mode); NaN rows where not found.
        found: (N,) bool.
        cMo: target pose (4, 4) in the camera frame: the true one (geometric) or the solvePnP estimate
            (image, ArUco target); ``None`` when not measured.
        ellipse: ``(xc, yc, n20, n11, n02)`` (5,) of the disc in normalized coordinates of the
            measurement's camera, or ``None``.
        image: the rendered RGB image (image mode) or ``None``.
        stale: True when this frame was dropped and the previous observation is repeated.
        frame: index of the camera frame the measurement comes from.
        time: when that frame was taken [s] (its index times the sensor's period); the controller's
            ``measurement_age`` is the time of the step minus this.
        true_cMo: the true target pose (4, 4) in the camera frame when the frame was taken: the task
            builders' depths (``depth="true"``) come from it, so that a delayed observation's depths
            are those of its own pixels, not of the current pose; ``None`` when not known.
    """

    uv: np.ndarray
    found: np.ndarray
    cMo: np.ndarray | None = None
    ellipse: np.ndarray | None = None
    image: np.ndarray | None = field(default=None, repr=False)
    stale: bool = False
    frame: int = 0
    time: float = 0.0
    true_cMo: np.ndarray | None = field(default=None, repr=False)

    @property
    def all_found(self) -> bool:
        return bool(np.all(self.found))


def target_object_points(scene: Scene, kind: str, target_body: str = "target") -> np.ndarray:
    """Object-frame coordinates oP (N, 3) [m] of the tracked sites of a target kind in ``scene``."""
    if kind not in TARGET_KINDS:
        raise UnknownOptionError("target kind", kind, list(TARGET_KINDS))
    wP = scene.site_positions(scene.sites(TARGET_KINDS[kind]))
    oMw = inverse(scene.body_pose(target_body))
    return wP @ oMw[:3, :3].T + oMw[:3, 3]


class GeometricMeasurement:
    """True projection of the target's sites through the true camera pose (no rendering); a site
    outside the image or hidden behind a geom (ray casting) is not found. A disc's ellipse (the true
    projection of its circle) is reported only when the image measurement could measure it: no rim
    mark hidden and its image inside the image (:func:`ellipse_in_image`).

    Args:
        scene: the scene; its body ``target`` and the tracked sites of ``kind``.
        kind: target kind (see the module docstring).
        camera: true intrinsics; camera_name: the camera frame name in the scene.
    """

    mode = "geometric"

    def __init__(self, scene: Scene, kind: str, camera: PinholeCamera, camera_name: str = "camera",
                 target_body: str = "target"):
        self.scene, self.kind, self.camera, self.camera_name = scene, kind, camera, camera_name
        self.target_body = target_body
        self.oP = target_object_points(scene, kind, target_body)

    def true_pose(self) -> np.ndarray:
        """True ``cMo`` (4, 4) from the simulator."""
        return inverse(self.scene.camera_pose(self.camera_name)) @ self.scene.body_pose(self.target_body)

    def project(self, cMo) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Pixels (N, 2) [px], depths Z (N,) [m] and visibility (N,) of the sites for a pose cMo."""
        cP = self.oP @ cMo[:3, :3].T + cMo[:3, 3]
        Z = cP[:, 2]
        front = Z > 1e-6
        uv = np.full((len(Z), 2), np.nan)
        with np.errstate(divide="ignore", invalid="ignore"):
            uv[front, 0] = self.camera.u0 + self.camera.px * cP[front, 0] / Z[front]
            uv[front, 1] = self.camera.v0 + self.camera.py * cP[front, 1] / Z[front]
        inside = front & np.all((uv >= 0) & (uv <= [self.camera.width, self.camera.height]), axis=1)
        return uv, Z, inside

    def hidden(self) -> np.ndarray:
        """Which tracked sites (N,) are hidden from the true camera by a geom (ray casting in MuJoCo,
        the target's own geoms ignored)."""
        wMo = self.scene.body_pose(self.target_body)
        wP = self.oP @ wMo[:3, :3].T + wMo[:3, 3]
        return self.scene.hidden(self.scene.camera_pose(self.camera_name)[:3, 3], wP, self.target_body)

    def measure(self, frame: int = 0) -> Observation:
        cMo = self.true_pose()
        uv, _, inside = self.project(cMo)
        hidden = self.hidden()
        found = inside & ~hidden  # a site behind another geom is not seen, as in an image
        ellipse = None
        if self.kind == "disc" and not hidden.any():  # a rim mark hidden: part of the disc is covered
            try:
                ellipse, _ = project_circle(cMo, np.zeros(3), np.array([0.0, 0.0, 1.0]), DISC_RADIUS)
            except (InvalidValueError, InvalidDepthError):  # seen edge-on or not in front: no ellipse
                ellipse = None
            if ellipse is not None and not ellipse_in_image(ellipse, self.camera):
                ellipse = None  # cut by the image border or too small: the image measurement's rule
        uv = np.where(found[:, None], uv, np.nan)
        return Observation(uv=uv, found=found, cMo=cMo, ellipse=ellipse, frame=frame, true_cMo=cMo)


class ImageMeasurement(GeometricMeasurement):
    """Measurements extracted with OpenCV from the image MuJoCo renders for the camera.

    ``four_points``: hue-segmented disc centroids; ``disc``: moments of the dark region
    (:func:`qpservo.vision.ellipse_moments`); ``square``: sub-pixel corners, their order kept from
    frame to frame; ``aruco``: marker corners and the ``solvePnP`` pose.
    """

    mode = "image"

    def __init__(self, scene: Scene, kind: str, camera: PinholeCamera, camera_name: str = "camera",
                 target_body: str = "target"):
        super().__init__(scene, kind, camera, camera_name, target_body)
        # the same camera in OpenCV's pixel-centre convention
        self._cv_camera = replace(camera, u0=camera.u0 - 0.5, v0=camera.v0 - 0.5)
        self._previous_corners: np.ndarray | None = None

    def measure(self, frame: int = 0) -> Observation:
        true_cMo = self.true_pose()
        img = self.scene.render(self.camera_name, self.camera.width, self.camera.height)
        n = self.oP.shape[0]
        uv = np.full((n, 2), np.nan)
        found = np.zeros(n, dtype=bool)
        cMo = ellipse = None
        if self.kind in ("four_points", "ee_markers"):
            c, found = vision.colour_blobs(img)
            uv = c + 0.5
        elif self.kind == "disc":
            mask = vision.dark_region_mask(img)
            if mask.sum() >= 20 and not vision.touches_border(mask):  # a cut disc's moments are not its own
                ellipse = vision.ellipse_moments(mask, self._cv_camera)
        elif self.kind == "square":
            c = vision.square_corners(img)
            if c is not None:
                if self._previous_corners is None:  # initialise the order from the true projection
                    ref, _, _ = self.project(true_cMo)
                    if np.all(np.isfinite(ref)):
                        c = vision.match_cyclic_order(c, ref - 0.5)
                else:
                    c = vision.match_cyclic_order(c, self._previous_corners)
                self._previous_corners = c
                uv, found = c + 0.5, np.ones(n, dtype=bool)
        elif self.kind == "aruco":
            c = vision.detect_marker(img)
            if c is not None:
                uv, found = c + 0.5, np.ones(n, dtype=bool)
                try:
                    cMo = vision.marker_pose(c, self.oP, self._cv_camera)
                except InvalidValueError:  # degenerate corners: the corners are reported, no pose
                    cMo = None
        return Observation(uv=uv, found=found, cMo=cMo, ellipse=ellipse, image=img, frame=frame,
                           true_cMo=true_cMo)


def make_measurement(mode: str, scene: Scene, kind: str, camera: PinholeCamera,
                     camera_name: str = "camera", target_body: str = "target"):
    """A :class:`GeometricMeasurement` or :class:`ImageMeasurement` by mode name."""
    if mode not in MODES:
        raise UnknownOptionError("measurement mode", mode, MODES)
    cls = GeometricMeasurement if mode == "geometric" else ImageMeasurement
    return cls(scene, kind, camera, camera_name, target_body)


class Sensor:
    r"""Camera defects on top of a measurement.

    Args:
        measurement: a geometric or image measurement.
        noise_px: standard deviation of Gaussian noise added to every tracked pixel [px]; a measured
            ellipse is fitted again to :data:`CONTOUR_POINTS` points of its contour moved by that noise
            (:func:`noisy_ellipse`).
        latency_frames: the controller receives the observation of ``latency_frames`` frames ago.
        drop_rate: probability in [0, 1) that a frame is lost (the previous one is repeated, ``stale``).
        seed: random seed of the noise and drops.
        period: time between frames [s] (the control period), which stamps each observation's ``time``.

    The pose of a marker target is not re-estimated here: the task builder estimates it from the
    (noisy) corners through the controller's own intrinsics (:mod:`~.tasks`).
    """

    def __init__(self, measurement, noise_px: float = 0.0, latency_frames: int = 0,
                 drop_rate: float = 0.0, seed: int = 0, period: float = 0.0):
        if not np.isfinite(noise_px) or noise_px < 0:
            raise InvalidValueError(f"noise_px must be >= 0 [px], got {noise_px}")
        if int(latency_frames) != latency_frames or latency_frames < 0:
            raise InvalidValueError(f"latency_frames must be an integer >= 0, got {latency_frames}")
        if not 0.0 <= drop_rate < 1.0:
            raise InvalidValueError(f"drop_rate must be in [0, 1), got {drop_rate}")
        self.measurement = measurement
        self.noise_px, self.latency_frames, self.drop_rate = float(noise_px), int(latency_frames), drop_rate
        if not np.isfinite(period) or period < 0:
            raise InvalidValueError(f"period must be >= 0 [s], got {period}")
        self.period = float(period)
        self.rng = np.random.default_rng(seed)
        self._queue: deque[Observation] = deque(maxlen=self.latency_frames + 1)
        self._last: Observation | None = None
        self._frame = 0

    @property
    def now(self) -> float:
        """Time [s] of the latest frame acquired (the current control step's)."""
        return max(self._frame - 1, 0) * self.period

    def age(self, obs: Observation) -> float:
        """How old ``obs`` is at the current step [s] (latency and dropped frames)."""
        return self.now - obs.time

    def read(self) -> Observation:
        """Acquire one frame and return what the controller gets this control step."""
        obs = self.measurement.measure(self._frame)
        obs.time = self._frame * self.period
        self._frame += 1
        if self.noise_px > 0:
            obs = replace(obs, uv=obs.uv + self.rng.normal(0.0, self.noise_px, obs.uv.shape))
            if obs.ellipse is not None:  # its contour points get the same noise, then the ellipse is refitted
                obs = replace(obs, ellipse=noisy_ellipse(obs.ellipse, self.measurement.camera, self.noise_px,
                                                         self.rng))
        self._queue.append(obs)
        delayed = self._queue[0]
        if self._last is not None and self.rng.random() < self.drop_rate:
            return replace(self._last, stale=True)
        self._last = delayed
        return delayed
