r"""ArUco marker corners (``cv2.aruco``) and the marker pose by ``cv2.solvePnP``.

The pose ``cMo`` minimises the reprojection error of the four corners
:math:`\sum_i \| \pi(K\, {}^cM_o\, {}^oP_i) - u_i \|^2` (planar IPPE initialisation, then
Levenberg-Marquardt refinement). Source: Collins & Bartoli 2014 (IPPE); OpenCV ``solvePnP``.

Detector parameters: OpenCV (>= 4.7) groups quadrilateral candidates whose corners lie on average
closer than ``minMarkerDistanceRate`` times their perimeter and decodes one of the group. With the
default 0.125, the marker's black square and the outline of its white quiet zone (one cell wide, i.e.
1/24 of the marker perimeter, e.g. the 0.16 m plate of models/targets/aruco.xml around the 0.12 m
marker) fall into one group whenever the background is darker than the plate; when the outline wins,
the frame is lost (5 % of random views, and 3 of the first 4 frames of the 2-1/2D scenario). A rate of
0.05 separates the two quadrilaterals (corner distance = cell width x sqrt(2) = 0.059 of the
perimeter) and still merges duplicates of one square.
"""

from __future__ import annotations

import cv2
import numpy as np

from .._validation import as_finite
from ..camera import PinholeCamera
from ..errors import InvalidValueError, UnknownOptionError
from ._image import as_rgb

_DICTIONARIES = ("DICT_4X4_50", "DICT_4X4_100", "DICT_5X5_50", "DICT_6X6_50", "DICT_ARUCO_ORIGINAL")
_detectors: dict[str, cv2.aruco.ArucoDetector] = {}
#: Candidates closer than this times their perimeter are merged (OpenCV's default 0.125; see above).
MIN_MARKER_DISTANCE_RATE = 0.05


def _detector(dictionary: str) -> cv2.aruco.ArucoDetector:
    if dictionary not in _DICTIONARIES:
        raise UnknownOptionError("ArUco dictionary", dictionary, _DICTIONARIES)
    if dictionary not in _detectors:
        params = cv2.aruco.DetectorParameters()
        params.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
        params.minMarkerDistanceRate = MIN_MARKER_DISTANCE_RATE
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary))
        _detectors[dictionary] = cv2.aruco.ArucoDetector(d, params)
    return _detectors[dictionary]


def detect_marker(image, marker_id: int = 0, dictionary: str = "DICT_4X4_50") -> np.ndarray | None:
    """Corners (4, 2) [px] of marker ``marker_id`` in OpenCV's order (top-left, top-right,
    bottom-right, bottom-left of the marker image), or ``None`` when it is not seen."""
    img = as_rgb(image)
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    corners, ids, _ = _detector(dictionary).detectMarkers(gray)
    if ids is None:
        return None
    for c, i in zip(corners, ids.ravel()):
        if int(i) == marker_id:
            return c.reshape(4, 2).astype(float)
    return None


def marker_pose(corners, object_points, camera: PinholeCamera) -> np.ndarray:
    """Pose ``cMo`` (4, 4) of a planar marker from its corners (4, 2) [px] and their object
    coordinates ``object_points`` (4, 3) [m] (z = 0)."""
    corners = as_finite("corners", corners, shape=(4, 2))
    oP = as_finite("object_points", object_points, shape=(4, 3))
    if not np.allclose(oP[:, 2], 0.0):
        raise InvalidValueError(f"object_points must lie in the plane z = 0, got z = {oP[:, 2]}")
    K = camera.K
    dist = np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(oP, corners, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise InvalidValueError(f"solvePnP failed on corners {corners.tolist()}")
    rvec, tvec = cv2.solvePnPRefineLM(oP, corners, K, dist, rvec, tvec)
    M = np.eye(4)
    M[:3, :3] = cv2.Rodrigues(rvec)[0]
    M[:3, 3] = tvec.ravel()
    depths = oP @ M[2, :3] + M[2, 3]
    if not (np.isfinite(M).all() and np.all(depths > 0.0)):  # degenerate corners: solvePnP's NaN
        raise InvalidValueError(f"no marker pose from corners {corners.tolist()} (degenerate: coincident or "
                                f"collinear points give the pose {M[:3].tolist()})")
    return M
