"""The QP of the QP law: the per-step context, objectives (cost terms), limits (rows and boxes), the
one in-place assembly, the fallback policy, the strict-priority strategy and the solver registry."""

from .assembly import QPAssembly
from .context import StepContext, TrackedPoints
from .lexicographic import second_level
from .limits import (
    Barrier,
    BoxLimit,
    CapsuleOccluder,
    Constraint,
    FieldOfViewLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
    LineFieldOfViewLimit,
    OcclusionLimit,
    SphereOccluder,
    WheelSpeedLimit,
)
from .objectives import (
    DampingObjective,
    ForwardSpeedObjective,
    LinearObjective,
    Objective,
    ObjectiveTerms,
    PostureObjective,
    VisualObjective,
)
from .problem import QPProblem, RowBlock
from .result import QPStep
from .solvers import Solver, SolverResult, available_solvers, make_solver

__all__ = [
    "QPAssembly",
    "StepContext",
    "TrackedPoints",
    "second_level",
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
    "Objective",
    "ObjectiveTerms",
    "VisualObjective",
    "DampingObjective",
    "PostureObjective",
    "LinearObjective",
    "ForwardSpeedObjective",
    "QPProblem",
    "RowBlock",
    "QPStep",
    "Solver",
    "SolverResult",
    "available_solvers",
    "make_solver",
]
