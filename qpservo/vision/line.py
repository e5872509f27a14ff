r"""A painted line on the floor: its image line from a rendered (or real) RGB image.

The line is the largest connected region darker than a threshold (:func:`~.regions.dark_region_mask`).
Each image row it crosses gives the middle of its run of dark pixels; rows where the run touches the
image's left or right border are left out (the run is cut there, its middle biased). A least-squares
fit :math:`u = a v + b` through these middles (``numpy.polyfit``) is the image of the line's centre.
For a camera without roll over a flat floor (pan and pitch only, as the mobile base's), every pixel of
a row sees the floor at the same depth, so the middle of a row's run is the image of the 3-D middle of
the stripe: the fit is the image of its centre line, not of one of its edges.

Pixel convention (docs/conventions.md, "Camera"): the centre of pixel (i, j) is (i + 0.5, j + 0.5).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite
from ..camera import PinholeCamera
from ..errors import InvalidValueError
from .lines import lines_from_corners
from .regions import dark_region_mask


def floor_line(image, threshold: int = 60, min_rows: int = 10) -> np.ndarray | None:
    """The image of a dark line's centre as two points (2, 2) [px]: the fit at the lowest row it
    crosses (the nearest floor) first, at the highest row second; ``None`` when fewer than
    ``min_rows`` rows see it, or when the region is wider than tall (its mean run longer than the
    rows it spans: a line nearer to an image row than this row-by-row fit can measure, whose run
    middles would all sit at its centre column and read as a vertical line).

    Args:
        image: RGB image (H, W, 3) uint8.
        threshold: gray level (0-255) below which a pixel belongs to the line.
        min_rows: fewest rows with a whole run (not cut by the image border) to fit the line.
    """
    if min_rows < 2:
        raise InvalidValueError(f"min_rows must be >= 2, got {min_rows}")
    mask = dark_region_mask(image, threshold)
    width = mask.shape[1]
    rows = np.flatnonzero(mask.any(axis=1))
    if rows.size < min_rows:
        return None
    band = mask[rows]
    count = band.sum(axis=1)
    cols = np.arange(width)
    middle = (band * cols).sum(axis=1) / count
    whole = ~band[:, 0] & ~band[:, -1]
    if whole.sum() < min_rows or count.mean() > rows.size:
        return None
    v = rows[whole] + 0.5
    u = middle[whole] + 0.5
    a, b = np.polyfit(v, u, 1)
    v_ends = np.array([v.max(), v.min()])
    return np.column_stack([a * v_ends + b, v_ends])


def line_parameters(points, camera: PinholeCamera) -> tuple[float, float]:
    r"""``(rho, theta)`` [-, rad] of the image line through two points (2, 2) [px], in normalized
    coordinates, oriented from the first point to the second (the normal turned +90 degrees from that
    direction, as :func:`~qpservo.features.geometry.project_line`; see
    :func:`~.lines.lines_from_corners`)."""
    points = as_finite("points", points, shape=(2, 2))
    xy = np.column_stack(camera.pixel_to_normalized(points[:, 0], points[:, 1]))
    rho, theta = lines_from_corners(xy)[0]
    return float(rho), float(theta)
