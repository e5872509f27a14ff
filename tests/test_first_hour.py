"""The first hour of a new user: every silent trap now raises or shows in the step's status fields.

One test (or more) per trap: q in degrees, image points in pixels, a fixed camera used eye-in-hand, a
start that already violates a limit, a limit that blocks the task, solver statuses that differ per
backend, a relaxed step that does not say why, user terms with wrong shapes, NaN or a skipped
``super().__init__()``; and the conveniences (border margin in pixels).
"""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo._compiled import compiled
from qpservo.errors import (
    InvalidShapeError,
    InvalidValueError,
    ModelError,
    NonFiniteError,
    QpServoError,
)
from qpservo.features.base import Feature
from qpservo.qp.context import Q_RANGE_TOLERANCE, StepContext
from qpservo.qp.limits.base import TermDefinitionError
from qpservo.qp.solvers import make_solver, valid_solver_names
from qpservo.qp.solvers.base import STATUSES
from qpservo.spatial import inverse

CAMERA = qs.PinholeCamera()
GOAL = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def task_of(current, desired=GOAL):
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(current), qs.ImagePoint.from_points(desired))
    return task


def three_limits(robot, **fov):
    return [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, **fov)]


# -- q in degrees -----------------------------------------------------------------------------------


def test_q_in_degrees_is_refused_naming_the_joint(robot):
    law = qs.QPLaw(limits=three_limits(robot))
    with pytest.raises(InvalidValueError, match=r"panda_joint2.*-45.*radians expected"):
        law.step(task_of(GOAL + [0.02, 0, 0]), robot, np.degrees(robot.q_home))
    with pytest.raises(InvalidValueError, match="radians expected"):  # the classic controller's context too
        StepContext(robot, np.degrees(robot.q_home))


def test_q_slightly_past_a_limit_is_accepted_and_reported(robot):
    q = robot.q_home.copy()
    q[3] = robot.q_max[3] + 0.3  # inside the 0.5 rad tolerance: a start on the stop, not a unit error
    assert 0.3 < Q_RANGE_TOLERANCE
    step = qs.QPLaw(limits=three_limits(robot)[:2]).step(task_of(GOAL + [0.02, 0, 0]), robot, q)
    assert step.status == "relaxed" and step.hard_status == "infeasible"
    assert step.violated_at_start == pytest.approx({"JointPositionLimit[joint 3 'panda_joint4' upper]": 0.3})
    message = step.message
    assert message.startswith("relaxed: the hard problem was infeasible")
    assert "JointPositionLimit[joint 3 'panda_joint4' upper] gave way by" in message and "rad/s" in message
    assert "q outside its range?" in message


def test_q_outside_the_tolerance_is_refused(robot):
    q = robot.q_home.copy()
    q[0] = robot.q_min[0] - Q_RANGE_TOLERANCE - 0.01
    with pytest.raises(InvalidValueError, match=r"'panda_joint1' .*radians expected"):
        StepContext(robot, q)


# -- pixels instead of normalized coordinates ----------------------------------------------------------


def test_pixels_instead_of_normalized_coordinates_are_refused():
    uv = CAMERA.project(GOAL)
    with pytest.raises(InvalidValueError, match=r"pixels\?"):
        qs.ImagePoint(uv[:, 0], uv[:, 1], GOAL[:, 2])
    x, y = CAMERA.pixel_to_normalized(uv[:, 0], uv[:, 1])  # the fix the message names
    np.testing.assert_allclose(qs.ImagePoint(x, y, GOAL[:, 2]).value, qs.ImagePoint.from_points(GOAL).value)


def test_normalized_bound_is_exact_for_large_point_sets():
    many = np.full(300, 0.5)  # s . s = 150 > 100: the exact check runs and accepts
    assert qs.ImagePoint(many, many, 1.0).n == 300
    far = many.copy()
    far[123] = 10.5
    with pytest.raises(InvalidValueError, match=r"point 123 is 10\.5.*pixels\?"):
        qs.ImagePoint(many, far, 1.0)
    assert qs.ImagePoint(10.0, -10.0, 1.0).n == 1  # the bound itself is accepted
    assert qs.ImagePoint.from_points([[20.0, 0.0, 1.0]]).x[0] == 20.0  # 3-D geometry is not bounded


# -- a fixed camera used eye-in-hand ----------------------------------------------------------------


def test_fixed_camera_used_eye_in_hand_is_refused():
    robot = qs.Robot.from_mjcf(qs.models.path("panda_eye_to_hand"), camera_frame="fixed_camera")
    assert robot.camera_fixed
    q = robot.q_home
    eP = np.array([[0.03, 0.03, 0.0075], [-0.03, 0.03, 0.0075], [-0.03, -0.03, 0.0075], [0.03, -0.03, 0.0075]])
    fMc = robot.fMc(q)
    cP = qs.transform_points(inverse(fMc) @ robot.fMe(q), eP)
    task = task_of(cP + [0.01, 0, 0], cP)
    with pytest.raises(ModelError, match="for a fixed camera pass eye_to_hand_fMc"):
        qs.QPLaw(limits=[qs.JointVelocityLimit(robot)]).step(task, robot, q)
    step = qs.QPLaw(limits=[qs.JointVelocityLimit(robot)], eye_to_hand_fMc=fMc).step(task, robot, q)
    assert step.status == "optimal" and np.abs(step.q_dot).max() > 1e-3


def test_eye_in_hand_camera_is_not_fixed(robot):
    assert not robot.camera_fixed


class StillRobot:
    """A user robot object whose camera no joint moves (a zero camera Jacobian, no camera_fixed)."""

    nq = 2
    q_min, q_max, v_max = np.full(2, -1.0), np.full(2, 1.0), np.full(2, 1.0)

    def camera_jacobian(self, q):
        return np.zeros((6, 2))


def test_zero_camera_jacobian_of_a_user_robot_is_refused():
    with pytest.raises(ModelError, match="for a fixed camera pass eye_to_hand_fMc"):
        qs.QPLaw().step(task_of(GOAL + [0.02, 0, 0]), StillRobot(), np.zeros(2))


# -- a start that violates a limit, a limit that blocks the task -----------------------------------


def test_points_outside_the_image_at_the_start_are_reported(robot):
    # points 0.35 m to the right at 0.5 m: u up to 860 px, 241 px past the 20 px margin (u <= 599)
    step = qs.QPLaw(gain=1.0, limits=three_limits(robot)).step(task_of(GOAL + [0.35, 0, 0]), robot, robot.q_home)
    violated = step.violated_at_start
    assert set(violated) == {f"FieldOfViewLimit[point {i} u max]" for i in range(4)}
    assert violated["FieldOfViewLimit[point 1 u max]"] == pytest.approx(860 - 619)
    assert "already violated at the start: FieldOfViewLimit[point" in step.message
    assert "points outside the image at the start?" in step.message


def test_a_start_inside_every_limit_reports_nothing(robot):
    step = qs.QPLaw(limits=three_limits(robot)).step(task_of(GOAL + [0.02, 0, 0]), robot, robot.q_home)
    assert step.status == "optimal" and step.violated_at_start == {}
    assert not step.blocked and step.blocked.progress == pytest.approx(1.0, abs=1e-6)
    assert step.message == "optimal"
    assert step.solver_status == "optimal" and step.solver_raw_status == "hard: optimal"


class CameraHeightLimit(qs.Barrier):
    """Keep the camera at least ``z_min`` [m] above the base: y = z of the camera, dy/dq its row of the
    LOCAL_WORLD_ALIGNED Jacobian."""

    unit = "m"

    def __init__(self, z_min, frame="camera", gain=0.5):
        super().__init__(gain)
        self.frame = frame
        self._lo, self._up = np.array([z_min]), np.array([np.inf])

    def barrier(self, context):
        z = context.frame_pose(self.frame)[2, 3]
        return np.array([z]), context.frame_jacobian(self.frame, "local_world_aligned")[2:3]

    def interval(self, context):
        return self._lo, self._up


def test_a_limit_that_blocks_the_task_says_so(robot):
    """The goal is 0.1 m closer (the camera looks down at home); a table 3 cm below the camera stops it."""
    q = robot.q_home.copy()
    fMc = robot.fMc(q)
    wP = qs.transform_points(fMc, GOAL + [0.0, 0.0, 0.1])  # the points, 0.6 m ahead of the camera
    table = CameraHeightLimit(fMc[2, 3] - 0.03)
    law = qs.QPLaw(gain=2.0, dt=0.01, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), table])
    task = task_of(qs.transform_points(inverse(fMc), wP))
    for _ in range(300):
        task.update(0, qs.ImagePoint.from_points(qs.transform_points(inverse(robot.fMc(q)), wP)))
        step = law.step(task, robot, q)
        q = q + law.dt * step.q_dot
    assert step.status == "optimal"  # nothing gave way: the limit holds the task back
    assert robot.fMc(q)[2, 3] >= fMc[2, 3] - 0.03 - 1e-6
    assert np.abs(task.error()).max() > 0.01  # stalled
    blocking = step.blocked
    assert blocking and blocking.progress < 0.1
    assert "CameraHeightLimit[0 lower]" in blocking.labels
    assert "the task is blocked" in step.message and "CameraHeightLimit[0 lower]" in step.message


# -- one status vocabulary -------------------------------------------------------------------------


def qp_problem(infeasible: bool) -> qs.qp.QPProblem:
    G = np.array([[1.0, 0.0], [-1.0, 0.0]])
    h = np.array([-1.0, -1.0]) if infeasible else np.array([1.0, 1.0])  # x0 <= -1 and x0 >= 1: infeasible
    return qs.qp.QPProblem(H=np.eye(2), c=np.array([-0.5, 0.2]), G=G, h=h, A=np.zeros((0, 2)), b=np.zeros(0),
                           lb=np.full(2, -5.0), ub=np.full(2, 5.0), nv=2)


@pytest.mark.parametrize("name", valid_solver_names())
def test_every_solver_speaks_one_status_vocabulary(name):
    good = make_solver(name).solve(qp_problem(False))
    assert good.found and good.status == "optimal" and isinstance(good.raw_status, str)
    bad = make_solver(name).solve(qp_problem(True))
    assert not bad.found and bad.status in STATUSES and bad.status != "optimal"
    if name in ("daqp", "proxqp", "osqp"):  # the direct adapters read the backend's reason
        assert bad.status == "infeasible"
    assert bad.raw_status


def test_raw_status_keeps_the_backend_text(robot):
    step = qs.QPLaw(solver="proxqp", limits=three_limits(robot)).step(task_of(GOAL + [0.02, 0, 0]), robot,
                                                                      robot.q_home)
    assert step.solver_status == "optimal"
    assert step.solver_raw_status == "hard: QPSolverOutput.PROXQP_SOLVED"


class NaNFeature(Feature):
    """A user feature whose interaction matrix holds NaN (reaches the QP's H)."""

    @property
    def value(self):
        return np.array([0.1, 0.2])

    def interaction_matrix(self):
        return np.full((2, 6), np.nan)


def test_non_finite_problem_data_is_a_status_and_a_message(robot):
    task = qs.VisualTask()
    task.add(NaNFeature(), NaNFeature())
    step = qs.QPLaw(limits=three_limits(robot)[:2]).step(task, robot, robot.q_home)
    assert step.status == "safe_stop" and step.hard_status == "non_finite"
    assert np.all(step.q_dot == 0.0)
    assert "NaN or infinity in the cost" in step.message


@compiled
def nan_rows(G, lower, upper):
    G[:] = np.nan
    lower[:] = -1.0
    upper[:] = 1.0


class NaNRows(qs.Limit):
    """A user limit whose compiled kernel writes NaN into its rows (nothing checks a kernel's writes)."""

    def num_rows(self, context):
        return 1

    row_kernel = staticmethod(nan_rows)

    def row_kernel_args(self, context, dt):
        return ()


def test_a_non_finite_row_names_its_limit(robot):
    step = qs.QPLaw(limits=[*three_limits(robot)[:2], NaNRows()]).step(task_of(GOAL + [0.02, 0, 0]), robot, robot.q_home)
    assert step.status == "safe_stop" and step.hard_status == "non_finite"
    assert "NaN or infinity in the rows of NaNRows" in step.message and "the cost" not in step.message


def test_safe_stop_message_names_each_attempt(robot):
    class Impossible(qs.Limit):
        relaxable = False

        def compute_qp_inequalities(self, context, dt):
            return qs.Constraint(np.eye(context.nv), np.full(context.nv, np.inf), np.full(context.nv, 10.0))

    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot), Impossible()])
    step = law.step(task_of(GOAL + [0.02, 0, 0]), robot, robot.q_home)
    assert step.status == "safe_stop" and [stage for stage, _ in step.results] == ["hard", "relaxed"]
    assert step.message.startswith("safe_stop: no solution (hard: infeasible; relaxed: infeasible)")


# -- user terms validated at the boundary ----------------------------------------------------------


def step_with(robot, limits=(), objectives=()):
    return qs.QPLaw(limits=limits, objectives=objectives).step(task_of(GOAL + [0.02, 0, 0]), robot, robot.q_home)


class RowsOneD(qs.Limit):
    def compute_qp_inequalities(self, context, dt):
        return qs.Constraint(np.ones(context.nv), np.ones(1))


class RowsThreeColumns(qs.Limit):
    def compute_qp_inequalities(self, context, dt):
        return qs.Constraint(np.ones((1, 3)), np.ones(1))


class BarrierNoSuper(qs.Barrier):
    def __init__(self, z_min):
        self.z_min = z_min  # forgot super().__init__(): Barrier keeps its gain there

    def barrier(self, context):
        return np.zeros(1), np.ones((1, context.nv))

    def interval(self, context):
        return np.array([self.z_min]), np.array([np.inf])


class BarrierWrongRows(qs.Barrier):
    def barrier(self, context):
        return np.zeros(2), np.ones((2, context.nv))  # two rows, its interval has one

    def interval(self, context):
        return np.zeros(1), np.ones(1)


class BarrierScalar(qs.Barrier):
    def barrier(self, context):
        return 0.0, np.ones(context.nv)  # y (1,) and dy/dq (1, n) expected

    def interval(self, context):
        return np.zeros(1), np.ones(1)


class BarrierNaN(qs.Barrier):
    def barrier(self, context):
        return np.array([np.nan]), np.ones((1, context.nv))

    def interval(self, context):
        return np.zeros(1), np.ones(1)


class IntervalCrossed(qs.Barrier):
    def barrier(self, context):
        return np.zeros(1), np.ones((1, context.nv))

    def interval(self, context):
        return np.ones(1), np.zeros(1)


class BoxWrongShape(qs.BoxLimit):
    def compute_bounds(self, context, dt):
        return -np.ones(3), np.ones(3)


class BoxNaN(qs.BoxLimit):
    def compute_bounds(self, context, dt):
        return -np.ones(context.nv), np.full(context.nv, np.nan)


class FillWrongShape(qs.Limit):
    def num_rows(self, context):
        return 2

    def fill_rows(self, context, dt, G, lower, upper):
        G[:] = np.ones((3, context.nv))
        lower[:] = -1.0
        upper[:] = 1.0


class NumRowsFloat(qs.Limit):
    def num_rows(self, context):
        return 1.5

    def fill_rows(self, context, dt, G, lower, upper):
        pass


class ObjectiveFillWrongShape(qs.Objective):
    def fill(self, context, dt, H, c):
        H += np.eye(3)


class ObjectiveFillNaN(qs.Objective):
    def fill(self, context, dt, H, c):
        c += np.nan


class LinearNoSuper(qs.LinearObjective):
    def __init__(self):
        pass


@pytest.mark.parametrize(("make", "error", "pattern"), [
    (RowsOneD, InvalidShapeError, r"RowsOneD\.compute_qp_inequalities must return G \(m, 7\)"),
    (RowsThreeColumns, InvalidShapeError, r"RowsThreeColumns.*G \(m, 7\).*\(1, 3\)"),
    (BarrierWrongRows, InvalidShapeError, r"BarrierWrongRows\.barrier must return y \(1,\) and dy/dq \(1, 7\)"),
    (BarrierScalar, InvalidShapeError, r"BarrierScalar\.barrier must return y \(1,\).*got shapes \(\) and \(7,\)"),
    (BarrierNaN, NonFiniteError, r"BarrierNaN\.barrier returned non-finite"),
    (IntervalCrossed, InvalidValueError, r"IntervalCrossed\.interval returned y_min > y_max"),
    (BoxWrongShape, InvalidShapeError, r"BoxWrongShape\.compute_bounds must return \(lower \(7,\), upper \(7,\)\)"),
    (BoxNaN, NonFiniteError, r"BoxNaN\.compute_bounds returned NaN"),
    (FillWrongShape, InvalidShapeError, r"FillWrongShape\.fill_rows must write G \(2, 7\)"),
    (NumRowsFloat, InvalidValueError, r"NumRowsFloat\.num_rows must return an int"),
])
def test_a_wrong_user_limit_gets_a_qpservo_error_naming_it(robot, make, error, pattern):
    with pytest.raises(error, match=pattern):
        step_with(robot, limits=[make()])


@pytest.mark.parametrize(("make", "error", "pattern"), [
    (ObjectiveFillWrongShape, InvalidShapeError, r"ObjectiveFillWrongShape\.fill must add into H \(7, 7\)"),
    (ObjectiveFillNaN, NonFiniteError, r"ObjectiveFillNaN\.fill left non-finite"),
])
def test_a_wrong_user_objective_gets_a_qpservo_error_naming_it(robot, make, error, pattern):
    with pytest.raises(error, match=pattern):
        step_with(robot, objectives=[make()])


def test_a_constructor_that_skips_the_base_one_is_refused_where_the_base_needs_it():
    with pytest.raises(TermDefinitionError, match=r"BarrierNoSuper\.__init__ must call super\(\)\.__init__"):
        BarrierNoSuper(0.3)
    with pytest.raises(TermDefinitionError, match=r"LinearNoSuper.*LinearObjective"):
        LinearNoSuper()
    assert issubclass(TermDefinitionError, QpServoError)


def test_a_correct_user_barrier_works_and_is_labelled(robot):
    step = step_with(robot, limits=[CameraHeightLimit(0.0)])
    assert step.status == "optimal" and step.violated_at_start == {}
    far = step_with(robot, limits=[CameraHeightLimit(10.0)])  # the camera is 9 m too low at the start
    label = "CameraHeightLimit[0 lower]"
    assert far.violated_at_start[label] == pytest.approx(10.0 - robot.fMc(robot.q_home)[2, 3])
    assert f"{label} by" in far.message and " m" in far.message


# -- conveniences ----------------------------------------------------------------------------------


def test_margin_px_is_the_signed_distance_to_the_border():
    uv = np.array([[320.0, 240.0], [5.0, 100.0], [700.0, 240.0], [320.0, 479.0]])
    np.testing.assert_allclose(CAMERA.margin_px(uv), [239.0, 5.0, -61.0, 0.0])
    assert CAMERA.margin_px([10.0, 20.0]) == 10.0
    for m in (0.0, 20.0):  # inside bounds(m) exactly when the margin is >= m
        np.testing.assert_array_equal(CAMERA.contains(uv, m), CAMERA.margin_px(uv) >= m)
    with pytest.raises(InvalidShapeError, match=r"\(N, 2\)"):
        CAMERA.margin_px(np.zeros((2, 3)))


def test_a_strict_step_keeps_its_own_bounds_after_later_steps(robot):
    """With strict priorities the command comes from the second level; its box parts are the step's
    copy, not the law's buffer that the next step overwrites."""
    law = qs.QPLaw(limits=three_limits(robot), damping=0.0)
    task = task_of(GOAL + [0.02, 0, 0])
    first = law.step(task, robot, robot.q_home)
    law.step(task, robot, robot.q_home + 0.05)
    limit, lower, upper = first.problem.box_parts[0]
    np.testing.assert_allclose(lower, limit.gain * (robot.q_min - robot.q_home) / law.dt)
    assert first.problem.A.shape[0] > 0  # the second level's task rows
    assert first.level1_problem.A.shape[0] == 0


# -- a new user's own robot and first mistakes (what a first-hour review tried) ----------------------------

def test_first_mistakes_name_the_fix(robot):
    """A feature passed for a task, a limit class for a limit, the robot for the classic law's matrices,
    a point behind the camera: each error says what to do (they were an AttributeError, "got type", "cVe
    must be an array ... got Robot" and "Z must be > 0")."""
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot)])
    feature = qs.ImagePoint.from_points(GOAL)
    with pytest.raises(InvalidValueError, match=r"got a feature \(ImagePoint\): put it in a task, task = qs.VisualTask\(\)"):
        law.step(feature, robot, robot.q_home)
    with pytest.raises(InvalidValueError, match=r"got the class JointPositionLimit: make one, e.g. JointPositionLimit\(robot\)"):
        qs.QPLaw(limits=[qs.JointPositionLimit])
    with pytest.raises(InvalidValueError, match=r"got the class PostureObjective: make one"):
        qs.QPLaw(objectives=[qs.PostureObjective])
    with pytest.raises(InvalidValueError, match=r"pass robot.cVe, robot.eJe\(q\)"):
        qs.ClassicLaw().joint_velocity(task_of(GOAL + [0.01, 0, 0]), robot, robot.eJe(robot.q_home))
    with pytest.raises(qs.errors.InvalidDepthError, match=r"cP = cMw wP, not wMc.*\+Z along the optical axis"):
        qs.ImagePoint.from_points(GOAL * [1, 1, -1])


def test_one_velocity_limit_for_every_joint(robot):
    limit = qs.JointVelocityLimit(robot, v_max=0.5)
    np.testing.assert_array_equal(limit.v_max, np.full(robot.nq, 0.5))
    step = qs.QPLaw(gain=50.0, limits=[limit]).step(task_of(GOAL + [0.05, 0.02, 0]), robot, robot.q_home)
    assert np.abs(step.q_dot).max() == pytest.approx(0.5)


def test_a_slide_joint_out_of_range_is_said_in_metres(tmp_path):
    file = tmp_path / "slide.xml"
    file.write_text("""<mujoco><compiler angle="radian"/><worldbody><body name="carriage">
      <joint name="rail" type="slide" axis="1 0 0" range="-0.5 0.5"/><geom type="box" size="0.05 0.05 0.05" mass="1"/>
      <body name="flange" pos="0 0 0.1"><site name="camera" quat="0 1 0 0"/></body></body></worldbody>
      <actuator><velocity joint="rail" kv="5" ctrlrange="-1 1"/></actuator></mujoco>""")
    robot = qs.Robot.from_mjcf(file, camera_frame="camera")
    with pytest.raises(InvalidValueError, match=r"'rail' \(index 0\) is 1.2, outside .* \(rad, or m for a slide joint\)"):
        StepContext(robot, np.array([1.2]))


@pytest.mark.parametrize("argv", [["demo", "--mode", "geometric", "--steps", "2", "--no-video"],
                                  ["bench", "step", "--quick"]])
def test_an_output_folder_that_cannot_be_written_is_said_before_the_run(argv, tmp_path, capsys):
    from qpservo.cli import main

    blocked = tmp_path / "a_file"
    blocked.write_text("")
    with pytest.raises(SystemExit) as info:
        main([*argv, "--out", str(blocked / "out")])
    assert info.value.code == 2
    err = capsys.readouterr()
    assert f"cannot write the outputs to {blocked / 'out'}" in err.err and err.out == ""  # nothing ran


class _Gantry:
    """A camera on an x-y-z gantry (joint velocities = the camera's velocity), joint 0 limited."""

    nq = 3
    v_max = np.full(3, 1.0)
    q_min, q_max = np.array([-0.1, -9.0, -9.0]), np.array([0.1, 9.0, 9.0])
    joint_names = ("x", "y", "z")

    def camera_jacobian(self, q):
        return np.vstack([np.eye(3), np.zeros((3, 3))])


def test_a_task_pushed_back_by_a_limit_is_said_to_move_against_its_rate():
    """Joint 0 started past its upper limit while the task asks to move it further: the damper drives it
    back, against the task. The message said "it gets -100% of its unconstrained rate"."""
    robot = _Gantry()
    P = np.array([[-0.1, -0.1, 1.0], [0.1, -0.1, 1.0], [0.1, 0.1, 1.0], [-0.1, 0.1, 1.0]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P - [0.05, 0.0, 0.0]))  # wants +x
    law = qs.QPLaw(gain=1.0, dt=0.02, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot)])
    step = law.step(task, robot, np.array([0.11, 0.0, 0.0]))
    assert step.status == "optimal" and step.q_dot[0] < 0 and step.blocked.progress < 0
    assert "the task is blocked: it moves against its unconstrained rate (" in step.message
    assert "JointPositionLimit[joint 0 'x' upper]" in step.message


class _ReturnedRows(qs.Limit):
    """A user limit returning ``rows`` (whatever it is) from compute_qp_inequalities."""

    def __init__(self, rows):
        super().__init__()
        self.rows = rows

    def compute_qp_inequalities(self, context, dt):
        return self.rows


class _ReturnedCost(qs.Objective):
    def __init__(self, H):
        super().__init__()
        self.H = H

    def compute_qp_objective(self, context, dt):
        return qs.ObjectiveTerms(self.H, np.zeros(context.nv))


@pytest.mark.parametrize("term, error, match", [
    (_ReturnedRows({"G": np.ones((1, 7)), "h": np.ones(1)}), InvalidShapeError, r"must return Constraint\(G \(m, 7\)"),
    (_ReturnedRows(qs.Constraint(np.ones((1, 7)) * 1j, np.ones(1))), InvalidValueError,
     r"compute_qp_inequalities's G must hold real numbers, got dtype complex"),
    (_ReturnedRows(qs.Constraint(np.ones((1, 7)), np.array(["a"]))), InvalidValueError,
     r"compute_qp_inequalities's h must hold real numbers, got dtype <U1"),
    (_ReturnedRows(qs.Constraint(np.ones((1, 7)), np.array([-np.inf]))), InvalidValueError, r"no command can meet"),
    (_ReturnedRows(qs.Constraint(np.ones((1, 7)), np.array([np.inf]), np.array([np.inf]))), InvalidValueError,
     r"no command can meet \(h = -inf or lower = \+inf\) at rows \[0\]"),
    (_ReturnedCost(np.diag([1.0, 1.0, -0.03, 1.0, 1.0, 1.0, 1.0])), InvalidValueError,
     r"H that is not positive semidefinite \(smallest eigenvalue -0.03\)"),
])
def test_a_user_term_that_returns_what_no_qp_takes_is_named(robot, term, error, match):
    """A dict (its keys were taken as G and h), a complex G (its imaginary part dropped with a warning),
    text (numpy's bare ValueError), rows that no command meets (every solver then failed, each saying
    something else) and an indefinite H (DAQP, OSQP, PIQP and ProxQP answered 'optimal' at the velocity
    box): each is refused, naming the method."""
    kind = "limits" if isinstance(term, qs.Limit) else "objectives"
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot)] + ([term] if kind == "limits" else []),
                   objectives=[term] if kind == "objectives" else [])
    with pytest.raises(error, match=match) as info:
        law.step(task_of(GOAL + [0.02, 0, 0]), robot, robot.q_home)
    assert type(term).__name__ in str(info.value)


def test_an_unknown_demo_solver_is_refused_before_the_run(capsys):
    """It was refused after the scenario's banner (the run's settings are checked first now, by the
    scenario's own checks)."""
    from qpservo.cli import main

    with pytest.raises(SystemExit) as info:
        main(["demo", "--solver", "fast_qp", "--steps", "2"])
    err = capsys.readouterr()
    assert info.value.code == 2 and "unknown QP solver 'fast_qp'" in err.err and err.out == ""


@pytest.mark.parametrize("dt", [1, 10, 33.3, 1000])
def test_a_period_in_milliseconds_is_refused_with_the_period_in_seconds(dt):
    with pytest.raises(InvalidValueError, match=rf"seconds.*{dt / 1000:g}"):
        qs.QPLaw(dt=dt)
    law = qs.QPLaw(dt=0.999)  # just under a second: a slow loop, accepted
    with pytest.raises(InvalidValueError, match="milliseconds"):
        law.dt = dt
    assert law.dt == 0.999
