r"""Corners and straight lines of a dark square (the square target).

The square's outline is the largest dark contour; ``cv2.approxPolyDP`` finds its four corners, each side
is refitted by least squares (``cv2.fitLine``) to the contour points away from the corners, and the
corners are the intersections of consecutive sides (sub-pixel). A line through normalized points
:math:`p_1, p_2` is written :math:`x\cos\theta + y\sin\theta = \rho` with the normal
:math:`n = (\cos\theta, \sin\theta) \perp (p_2 - p_1)` and :math:`\rho = n \cdot p_1`.
"""

from __future__ import annotations

import cv2
import numpy as np

from .._validation import as_finite
from ..errors import InvalidShapeError, InvalidValueError
from .regions import dark_region_mask, touches_border


def square_corners(image, threshold: int = 50) -> np.ndarray | None:
    """Four corners (4, 2) [px] of the largest dark quadrilateral, clockwise in the image
    (counter-clockwise seen with y up), starting from the corner nearest the image's top-left;
    ``None`` when no quadrilateral is found, or when the image's border cuts it (its corners there
    would be the border's)."""
    region = dark_region_mask(image, threshold)
    if touches_border(region):
        return None
    mask = region.astype(np.uint8)
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return None
    contour = max(contours, key=cv2.contourArea)
    if cv2.contourArea(contour) < 50:
        return None
    perimeter = cv2.arcLength(contour, True)
    approx = cv2.approxPolyDP(contour, 0.02 * perimeter, True).reshape(-1, 2).astype(float)
    if approx.shape[0] != 4:
        return None
    pts = contour.reshape(-1, 2).astype(float)
    # contour pixels are pixel centres inside the region: shift them half a pixel outwards below
    centre = approx.mean(axis=0)
    lines = []
    for k in range(4):
        a, b = approx[k], approx[(k + 1) % 4]
        side = b - a
        length = np.linalg.norm(side)
        t = (pts - a) @ side / length**2
        rel = pts - a
        dist = np.abs(side[0] * rel[:, 1] - side[1] * rel[:, 0]) / length
        keep = (t > 0.1) & (t < 0.9) & (dist < 3.0)
        if keep.sum() < 2:
            return None
        vx, vy, x0, y0 = cv2.fitLine(pts[keep].astype(np.float32), cv2.DIST_L2, 0, 0.01, 0.01).ravel()
        direction = np.array([vx, vy], dtype=float)
        normal = np.array([-vy, vx], dtype=float)
        point = np.array([x0, y0], dtype=float)
        if normal @ (point - centre) < 0:
            normal = -normal
        lines.append((point + 0.5 * normal, direction))
    corners = np.empty((4, 2))
    for k in range(4):
        (p, d), (q, e) = lines[k - 1], lines[k]
        # p + s d = q + t e
        A = np.column_stack([d, -e])
        s, _ = np.linalg.solve(A, q - p)
        corners[k] = p + s * d
    mid = corners.mean(axis=0)
    angle = np.arctan2(corners[:, 1] - mid[1], corners[:, 0] - mid[0])
    corners = corners[np.argsort(angle)]  # increasing image angle = clockwise on screen
    start = int(np.argmin(corners.sum(axis=1)))
    return np.roll(corners, -start, axis=0)


def match_cyclic_order(points, reference) -> np.ndarray:
    """Cyclic shift of ``points`` (N, 2) that best matches ``reference`` (N, 2) (sum of squared distances).

    Resolves the symmetry of a square: the caller tracks corners from the previous frame.
    """
    points = as_finite("points", points, shape=(None, 2))
    reference = as_finite("reference", reference, shape=(points.shape[0], 2))
    costs = [np.sum((np.roll(points, -k, axis=0) - reference) ** 2) for k in range(points.shape[0])]
    return np.roll(points, -int(np.argmin(costs)), axis=0)


def lines_from_corners(xy) -> np.ndarray:
    r"""Lines ``(rho, theta)`` (N, 2) through consecutive normalized corners ``xy`` (N, 2), line i
    joining corner i to corner i+1 (mod N): :math:`\theta = \operatorname{atan2}(n_y, n_x)` with
    :math:`n = (-(y_2 - y_1), x_2 - x_1)/\|p_2 - p_1\|`, :math:`\rho = n \cdot p_1`."""
    xy = as_finite("corners", xy, shape=(None, 2))
    if xy.shape[0] < 2:
        raise InvalidShapeError(f"need at least 2 corners, got {xy.shape[0]}")
    d = np.roll(xy, -1, axis=0) - xy
    length = np.linalg.norm(d, axis=1)
    if not np.all(length > 0.0):
        k = int(np.flatnonzero(~(length > 0.0))[0])
        raise InvalidValueError(f"corners {k} and {(k + 1) % xy.shape[0]} coincide at {xy[k].tolist()}: no line "
                                "through them")
    n = np.column_stack([-d[:, 1], d[:, 0]]) / length[:, None]
    rho = np.sum(n * xy, axis=1)
    theta = np.arctan2(n[:, 1], n[:, 0])
    return np.column_stack([rho, theta])
