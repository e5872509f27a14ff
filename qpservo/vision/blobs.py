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
        ``(uv (N, 2) [px], found (N,) bool)``; rows of missing blobs are NaN.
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
        uv[i] = centroids[best]
        found[i] = True
    return uv, found
