"""Visual features: value ``s``, interaction matrix ``L`` (s_dot = L v), error ``s - s*``."""

from .base import Feature, wrap_angle
from .points import Depth, ImagePoint, Point3D, PolarPoint
from .projection import project_points, transform_points

__all__ = [
    "Feature",
    "wrap_angle",
    "ImagePoint",
    "PolarPoint",
    "Point3D",
    "Depth",
    "project_points",
    "transform_points",
]
