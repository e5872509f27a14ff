r"""Centroids of coloured discs (the 4-point target) by hue segmentation.

Each disc is segmented in HSV (saturated pixels whose hue lies within ``hue_tolerance`` of the disc's
colour), its largest connected component kept, and its centroid
:math:`(u, v) = (m_{10}/m_{00},\ m_{01}/m_{00})` [px] returned. For a disc of radius r at depth Z the
centroid of its image differs from the image of its centre by :math:`O(r^2/Z^2)` px, well below a pixel
for the target's 15 mm discs beyond 0.2 m.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..errors import InvalidValueError, UnknownOptionError
from ._image import as_rgb

COLOURS: dict[str, int] = {"red": 0, "yellow": 30, "green": 60, "blue": 120}
"""OpenCV hues (0-180) of the disc colours of ``models/targets/four_points.xml``."""


def colour_blobs(
    image,
    colours=("red", "green", "blue", "yellow"),
    hue_tolerance: int = 12,
    min_saturation: int = 120,
    min_value: int = 60,
    min_area: int = 4,
) -> tuple[np.ndarray, np.ndarray]:
    """Centroid [px] of the largest blob of each colour.

    Args:
        image: RGB image (H, W, 3) uint8.
        colours: names in :data:`COLOURS`, in the order of the target's points.
        hue_tolerance: accepted hue distance (OpenCV units, 0-90).
        min_saturation, min_value: HSV thresholds (0-255) that reject the white plate and shadows.
        min_area: blobs with fewer pixels count as not found.

    Returns:
        ``(uv (N, 2) [px], found (N,) bool)``; rows of missing blobs are NaN. A blob the image's border
        cuts gives the centre of the circle fitted to its outline off the border (its centroid is
        pulled inwards), and is missing when that centre lies outside the image.
    """
    img = as_rgb(image)
    for name in colours:
        if name not in COLOURS:
            raise UnknownOptionError("blob colour", name, list(COLOURS))
    if not 0 < hue_tolerance < 90:
        raise InvalidValueError(f"hue_tolerance must be in (0, 90), got {hue_tolerance}")
    hsv = cv2.cvtColor(img, cv2.COLOR_RGB2HSV)
    hue = hsv[..., 0].astype(np.int16)
    saturated = (hsv[..., 1] >= min_saturation) & (hsv[..., 2] >= min_value)
    uv = np.full((len(colours), 2), np.nan)
    found = np.zeros(len(colours), dtype=bool)
    for i, name in enumerate(colours):
        dh = np.abs(hue - COLOURS[name])
        dh = np.minimum(dh, 180 - dh)  # hue is circular
        mask = (saturated & (dh <= hue_tolerance)).astype(np.uint8)
        count, labels, stats, centroids = cv2.connectedComponentsWithStats(mask, connectivity=8)
        if count < 2:
            continue
        best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        if stats[best, cv2.CC_STAT_AREA] < min_area:
            continue
        x, y, w, h = stats[best, :4]
        if x == 0 or y == 0 or x + w == mask.shape[1] or y + h == mask.shape[0]:  # cut by the border
            centre = _centre_of_cut_disc(labels == best)
            if centre is None or not (-0.5 <= centre[0] <= mask.shape[1] - 0.5 and -0.5 <= centre[1] <= mask.shape[0] - 0.5):
                continue  # (a centre outside the image is not seen: as the geometric measurement says)
            uv[i] = centre
        else:
            uv[i] = centroids[best]
        found[i] = True
    return uv, found


def _centre_of_cut_disc(blob: np.ndarray, min_points: int = 8) -> np.ndarray | None:
    """Centre (2,) [px] of a disc's blob (H, W) that the image border cuts: the circle fitted (least
    squares, Kasa) to its outline off the border (the centroid of the visible part is pulled inwards,
    up to 13 px at a third of a disc); ``None`` with fewer than ``min_points`` such outline pixels."""
    contours, _ = cv2.findContours(blob.astype(np.uint8), cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    pts = np.concatenate([c.reshape(-1, 2) for c in contours]).astype(float)
    H, W = blob.shape
    off = (pts[:, 0] > 0) & (pts[:, 1] > 0) & (pts[:, 0] < W - 1) & (pts[:, 1] < H - 1)
    pts = pts[off]
    if pts.shape[0] < min_points:
        return None
    A = np.column_stack([pts, np.ones(pts.shape[0])])
    D, E, _ = np.linalg.lstsq(A, -(pts ** 2).sum(axis=1), rcond=None)[0]
    return np.array([-D / 2.0, -E / 2.0])
