"""Visual features: value ``s``, interaction matrix ``L`` (s_dot = L v), error ``s - s*``."""

from .base import Feature, wrap_angle
from .ellipse import Ellipse
from .geometry import (
    inverse_depth_plane,
    line_plane,
    plane_from_point_normal,
    polygon_plane,
    project_circle,
    project_line,
    project_polygon,
    transform_plane,
)
from .lines import Line
from .moments import (
    ImageMoments,
    MomentAlpha,
    MomentArea,
    MomentCenter,
    MomentCommon,
    MomentInvariants,
    point_moments,
    polygon_moments,
)
from .points import Depth, ImagePoint, Point3D, PolarPoint
from .pose import ThetaU, Translation
from .projection import project_points, transform_points
from .segment import Segment
from .two_half_d import TwoHalfD, two_half_d

__all__ = [
    "Feature",
    "wrap_angle",
    "ImagePoint",
    "PolarPoint",
    "Point3D",
    "Depth",
    "Line",
    "Segment",
    "Ellipse",
    "ImageMoments",
    "MomentArea",
    "MomentCenter",
    "MomentAlpha",
    "MomentInvariants",
    "MomentCommon",
    "polygon_moments",
    "point_moments",
    "Translation",
    "ThetaU",
    "TwoHalfD",
    "two_half_d",
    "project_points",
    "transform_points",
    "project_line",
    "project_circle",
    "project_polygon",
    "line_plane",
    "polygon_plane",
    "plane_from_point_normal",
    "transform_plane",
    "inverse_depth_plane",
]
