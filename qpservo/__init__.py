"""qpservo: constrained visual servoing with a quadratic program solved at every control step.

The controller (features, task, laws, qp, robot) needs only numpy, pinocchio and a QP solver;
MuJoCo, OpenCV and matplotlib are used by ``qpservo.sim`` and ``qpservo.vision`` only.
"""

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
from .features import (
    Depth,
    Ellipse,
    Feature,
    ImageMoments,
    ImagePoint,
    Line,
    MomentAlpha,
    MomentArea,
    MomentCenter,
    MomentCommon,
    MomentInvariants,
    Point3D,
    PolarPoint,
    Segment,
    ThetaU,
    Translation,
    TwoHalfD,
    project_circle,
    project_line,
    project_points,
    project_polygon,
    transform_points,
    two_half_d,
)
from .laws import AdaptiveGain, ClassicLaw
from .laws.qp import QPLaw, QPStep
from .qp import (
    DampingObjective,
    FieldOfViewLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    Objective,
    PostureObjective,
    available_solvers,
)
from .robot import Robot
from .sim.free_camera import FreeFlyingCamera
from .task import VisualTask

__version__ = "0.1.0"

__all__ = [
    "AdaptiveGain",
    "ClassicLaw",
    "DampingObjective",
    "Depth",
    "Ellipse",
    "Feature",
    "FieldOfViewLimit",
    "FreeFlyingCamera",
    "ImageMoments",
    "ImagePoint",
    "InvalidBoundsError",
    "InvalidDepthError",
    "InvalidFrameError",
    "InvalidShapeError",
    "InvalidValueError",
    "JointAccelerationLimit",
    "JointPositionLimit",
    "JointVelocityLimit",
    "Limit",
    "Line",
    "ModelError",
    "MomentAlpha",
    "MomentArea",
    "MomentCenter",
    "MomentCommon",
    "MomentInvariants",
    "NonFiniteError",
    "Objective",
    "PinholeCamera",
    "Point3D",
    "PolarPoint",
    "PostureObjective",
    "QPLaw",
    "QPStep",
    "QpServoError",
    "Robot",
    "Segment",
    "SolverError",
    "ThetaU",
    "Translation",
    "TwoHalfD",
    "UnknownOptionError",
    "VisualTask",
    "available_solvers",
    "models",
    "project_circle",
    "project_line",
    "project_points",
    "project_polygon",
    "spatial",
    "transform_points",
    "two_half_d",
    "__version__",
]
