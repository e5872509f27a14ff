"""QP limits: rows ``lower <= G q_dot <= upper`` (hard, or soft with slacks) and box limits."""

from .barrier import Barrier
from .base import BoxLimit, Constraint, Limit
from .field_of_view import FieldOfViewLimit
from .joint_acceleration import JointAccelerationLimit
from .joint_position import JointPositionLimit
from .joint_velocity import JointVelocityLimit
from .line_field_of_view import LineFieldOfViewLimit
from .occlusion import CapsuleOccluder, OcclusionLimit, SphereOccluder
from .wheel_speed import WheelSpeedLimit

__all__ = [
    "Limit",
    "BoxLimit",
    "Barrier",
    "Constraint",
    "JointPositionLimit",
    "JointVelocityLimit",
    "JointAccelerationLimit",
    "FieldOfViewLimit",
    "LineFieldOfViewLimit",
    "OcclusionLimit",
    "SphereOccluder",
    "CapsuleOccluder",
    "WheelSpeedLimit",
]
