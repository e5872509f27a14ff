"""QP objectives: terms ``(H, c)`` of the cost over the joint velocities."""

from .base import Objective, ObjectiveTerms
from .damping import DampingObjective
from .forward_speed import ForwardSpeedObjective
from .linear import LinearObjective
from .posture import PostureObjective
from .visual import VisualObjective

__all__ = ["Objective", "ObjectiveTerms", "VisualObjective", "DampingObjective", "PostureObjective",
           "LinearObjective", "ForwardSpeedObjective"]
