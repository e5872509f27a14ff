"""Image measurements from rendered (or real) RGB images with OpenCV.

One module per measurement: :mod:`.blobs` (coloured disc centroids), :mod:`.regions` (area moments and
the ellipse of a dark region), :mod:`.lines` (the edges of a dark square), :mod:`.line` (a dark
line on the floor), :mod:`.markers` (ArUco corners
and their pose by ``solvePnP``), :mod:`.homography` (the partial pose
between two images of a plane). Every function returns pixel coordinates [px] and takes a
:class:`~qpservo.camera.PinholeCamera` where it converts to normalized coordinates. The controller never
imports this package.
"""

from .blobs import COLOURS, colour_blobs
from .line import floor_line, line_parameters
from .lines import lines_from_corners, match_cyclic_order, square_corners
from .markers import detect_marker, marker_pose
from .regions import dark_region_mask, ellipse_moments, region_moments, touches_border

__all__ = [
    "COLOURS",
    "colour_blobs",
    "dark_region_mask",
    "region_moments",
    "touches_border",
    "ellipse_moments",
    "square_corners",
    "lines_from_corners",
    "match_cyclic_order",
    "floor_line",
    "line_parameters",
    "detect_marker",
    "marker_pose",
]
