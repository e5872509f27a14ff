"""QP limits: linear inequalities ``G q_dot <= h`` (hard, or soft with slacks)."""

from .base import BoxLimit, Limit
from .field_of_view import FieldOfViewLimit
from .joint_acceleration import JointAccelerationLimit
from .joint_position import JointPositionLimit
from .joint_velocity import JointVelocityLimit

__all__ = [
    "Limit",
    "BoxLimit",
    "JointPositionLimit",
    "JointVelocityLimit",
    "JointAccelerationLimit",
    "FieldOfViewLimit",
]
