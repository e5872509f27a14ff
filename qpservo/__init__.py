"""qpservo: constrained visual servoing with a quadratic program solved at every control step."""

from . import models, spatial
from .camera import PinholeCamera
from .errors import (
    InvalidBoundsError,
    InvalidDepthError,
    InvalidFrameError,
    InvalidShapeError,
    InvalidValueError,
    ModelError,
    NonFiniteError,
    QpServoError,
    SolverError,
    UnknownOptionError,
)
from .features import Depth, Feature, ImagePoint, Point3D, PolarPoint, project_points, transform_points
from .laws import AdaptiveGain, ClassicLaw
from .robot import Robot
from .sim.free_camera import FreeFlyingCamera
from .task import VisualTask

__version__ = "0.1.0"
