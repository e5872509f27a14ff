"""The QP of the QP law: objectives (cost terms), limits (inequalities), the builder and solvers."""

from .builder import build_qp
from .lexicographic import row_space, second_level
from .limits import (
    BoxLimit,
    FieldOfViewLimit,
    JointAccelerationLimit,
    JointPositionLimit,
    JointVelocityLimit,
    Limit,
)
from .objectives import (
    DampingObjective,
    LinearObjective,
    Objective,
    PostureObjective,
    VisualObjective,
)
from .problem import QPProblem
from .solvers import Solver, SolverResult, available_solvers, make_solver
from .state import ServoState

__all__ = [
    "build_qp",
    "row_space",
    "second_level",
    "Limit",
    "BoxLimit",
    "JointPositionLimit",
    "JointVelocityLimit",
    "JointAccelerationLimit",
    "FieldOfViewLimit",
    "Objective",
    "VisualObjective",
    "DampingObjective",
    "PostureObjective",
    "LinearObjective",
    "QPProblem",
    "Solver",
    "SolverResult",
    "available_solvers",
    "make_solver",
    "ServoState",
]
