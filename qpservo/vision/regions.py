r"""Area moments of a dark planar region (the disc target) and its ellipse features.

Raw moments in normalized image coordinates, each pixel of the region counting
:math:`dA = 1/(p_x p_y)`:

.. math:: m_{ij} = \sum_{(u,v) \in R} x^i y^j \, dA, \qquad x = (u - u_0)/p_x,\ y = (v - v_0)/p_y

and the ellipse features of ViSP's ``vpFeatureEllipse`` (docs/conventions.md, "Ellipse"): the centroid
:math:`x_c = m_{10}/m_{00},\ y_c = m_{01}/m_{00}` and the centered moments normalized by the area
:math:`n_{ij} = \mu_{ij}/m_{00}`. Source: Chaumette 2004 (image moments), Tahri & Chaumette 2005.
"""

from __future__ import annotations

import cv2
import numpy as np

from ..camera import PinholeCamera
from ..errors import InvalidValueError
from ._image import as_rgb


def touches_border(mask: np.ndarray) -> bool:
    """Whether a region's mask (H, W) reaches the image's border: the image cuts it, and its shape,
    moments and corners there are the border's, not the object's."""
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


def dark_region_mask(image, threshold: int = 50) -> np.ndarray:
    """Boolean mask (H, W) of the largest connected region darker than ``threshold`` (0-255 gray)."""
    img = as_rgb(image)
    if not 0 < threshold < 255:
        raise InvalidValueError(f"threshold must be in (0, 255), got {threshold}")
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY)
    mask = (gray < threshold).astype(np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask, connectivity=8)
    if count < 2:
        return np.zeros(gray.shape, dtype=bool)
    best = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    return labels == best


def region_moments(mask, camera: PinholeCamera, order: int = 3) -> np.ndarray:
    r"""Raw moments :math:`m_{ij}` (order+1, order+1) of a region mask in normalized coordinates.

    ``m[i, j]`` holds :math:`m_{ij}` for :math:`i + j \le` ``order`` (other entries are 0).
    """
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (camera.height, camera.width):
        raise InvalidValueError(
            f"mask shape {mask.shape} differs from the camera image {(camera.height, camera.width)}"
        )
    if order < 0:
        raise InvalidValueError(f"order must be >= 0, got {order}")
    v, u = np.nonzero(mask)
    x = (u - camera.u0) / camera.px
    y = (v - camera.v0) / camera.py
    dA = 1.0 / (camera.px * camera.py)
    m = np.zeros((order + 1, order + 1))
    xp = np.ones_like(x)
    for i in range(order + 1):
        yp = np.ones_like(y)
        for j in range(order + 1 - i):
            m[i, j] = np.sum(xp * yp) * dA
            yp = yp * y
        xp = xp * x
    return m


def ellipse_moments(mask, camera: PinholeCamera) -> np.ndarray:
    r"""Ellipse features :math:`(x_c, y_c, n_{20}, n_{11}, n_{02})` (5,) of a region mask.

    Raises InvalidValueError when the region is empty.
    """
    m = region_moments(mask, camera, order=2)
    if m[0, 0] <= 0.0:
        raise InvalidValueError("the region is empty: no pixel darker than the threshold")
    a = m[0, 0]
    xc, yc = m[1, 0] / a, m[0, 1] / a
    n20 = m[2, 0] / a - xc * xc
    n11 = m[1, 1] / a - xc * yc
    n02 = m[0, 2] / a - yc * yc
    # each pixel is a square of side 1 px, not a point: add its own second moment (1/12 px^2)
    n20 += 1.0 / (12.0 * camera.px**2)
    n02 += 1.0 / (12.0 * camera.py**2)
    return np.array([xc, yc, n20, n11, n02])
