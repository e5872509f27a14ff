"""Raises that no other test reached, and the bugs found with them (controller review)."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo._compiled import compiled
from qpservo._validation import as_pose, ordered_bounds, positive_limits
from qpservo.errors import (
    InvalidBoundsError,
    InvalidShapeError,
    InvalidValueError,
    NonFiniteError,
)
from qpservo.robot import Robot

ROBOT = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1"><joint name="j1" axis="0 1 0" range="-1 1"/><geom size="0.1" mass="1"/>
      {second}
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
</mujoco>"""
CAMERA = '<body name="flange" pos="0 0 0.2"><site name="camera"/></body>'
SECOND = f'<body name="l2"><joint name="j2" axis="1 0 0" range="-1 1"/><geom size="0.1" mass="1"/>{CAMERA}</body>'


def _robot(tmp_path_factory, n: int) -> Robot:
    path = tmp_path_factory.mktemp("robot") / "r.xml"
    actuators = "".join(f'<motor joint="j{i + 1}"/>' for i in range(n))
    path.write_text(ROBOT.format(second=SECOND if n == 2 else CAMERA, actuators=actuators))
    return Robot.from_mjcf(path)


@pytest.fixture(scope="module")
def unlimited_robot(tmp_path_factory):
    """A 2-dof robot whose joints have no velocity actuator: ``v_max = inf``."""
    return _robot(tmp_path_factory, 2)


@pytest.fixture(scope="module")
def one_joint_robot(tmp_path_factory):
    return _robot(tmp_path_factory, 1)


# -- bug: JointVelocityLimit refused the inf that Robot.v_max documents for an unlimited joint --------
def test_velocity_limit_accepts_a_joint_without_velocity_limit(unlimited_robot):
    robot = unlimited_robot
    assert robot.v_max.tolist() == [np.inf, np.inf]
    limit = qs.JointVelocityLimit(robot)
    np.testing.assert_array_equal(limit.v_max, [np.inf, np.inf])
    law = qs.QPLaw(gain=0.5, dt=0.01,
                   limits=[qs.JointPositionLimit(robot), limit, qs.FieldOfViewLimit(qs.PinholeCamera())])
    task = qs.VisualTask()
    task.add(qs.ImagePoint(0.05, 0.0, 1.0), qs.ImagePoint(0.0, 0.0, 1.0))
    step = law.step(task, robot, np.zeros(2))
    assert step.status == "optimal"
    assert np.isfinite(step.q_dot).all() and np.abs(step.q_dot[0]) > 1e-3


# -- bug: pinocchio (eigenpy) hands a one-joint Jacobian back as (6,), not (6, 1) ----------------------
def test_one_joint_robot_jacobians_are_6_by_1(one_joint_robot):
    robot, q = one_joint_robot, np.zeros(1)
    assert robot.camera_jacobian(q).shape == (6, 1)
    assert robot.eJe(q).shape == (6, 1)
    assert robot.frame_jacobian(q, "flange", "world").shape == (6, 1)
    assert robot.eye_in_hand_jacobian(np.ones((2, 6)), q).shape == (2, 1)
    assert robot.eye_to_hand_jacobian(np.ones((2, 6)), q, np.eye(4)).shape == (2, 1)
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                                               qs.FieldOfViewLimit(qs.PinholeCamera())])
    task = qs.VisualTask()
    task.add(qs.ImagePoint(0.05, 0.0, 1.0), qs.ImagePoint(0.0, 0.0, 1.0))
    step = law.step(task, robot, q)
    assert step.status == "optimal"
    assert step.q_dot.shape == (1,) and step.q_dot[0] > 1e-3  # rotating about +y moves x toward 0


@pytest.mark.parametrize("v_max, error, match", [
    ([1.0, np.nan], NonFiniteError, "NaN"),
    ([1.0, 0.0], InvalidValueError, r"> 0.*0\."),
    ([[1.0]], InvalidShapeError, r"\(N,\)"),
])
def test_velocity_limit_bad_values(v_max, error, match):
    with pytest.raises(error, match=match):
        qs.JointVelocityLimit(v_max=v_max)


def test_limits_without_robot_or_values_say_what_they_need():
    with pytest.raises(InvalidValueError, match="robot or v_max"):
        qs.JointVelocityLimit()
    with pytest.raises(InvalidValueError, match="robot or both q_min and q_max"):
        qs.JointPositionLimit(q_min=[-1.0])
    limit = qs.JointPositionLimit(q_min=[-1.0], q_max=[2.0])
    np.testing.assert_array_equal(limit.q_max, [2.0])


def test_positive_limits_checks_the_shape():
    with pytest.raises(InvalidShapeError, match=r"v_max must have shape \(3,\), got \(2,\)"):
        positive_limits("v_max", [1.0, 2.0], shape=(3,))


def test_robot_constructor_checks_v_max(unlimited_robot):
    robot = unlimited_robot
    kwargs = {"joint_names": robot.joint_names, "q_home": [0.0, 0.0]}
    with pytest.raises(InvalidValueError, match="v_max must be > 0"):
        Robot(robot.model, v_max=[-1.0, 1.0], **kwargs)
    with pytest.raises(InvalidShapeError, match=r"\(2,\)"):
        Robot(robot.model, v_max=[1.0], **kwargs)


def test_ordered_bounds_shape_mismatch():
    with pytest.raises(InvalidShapeError, match=r"differ in shape: \(2,\) vs \(3,\)"):
        ordered_bounds("joint position", [0.0, 0.0], [1.0, 1.0, 1.0])
    with pytest.raises(InvalidBoundsError, match=r"index \[1\]"):
        ordered_bounds("joint position", [0.0, 2.0], [1.0, 1.0])


def test_pose_message_shows_the_matrix():
    M = np.eye(4)
    M[3, 0] = 0.5
    with pytest.raises(InvalidShapeError, match=r"last row 0 0 0 1\), got .*0\.5"):
        as_pose("cMo", M)
    M = np.eye(4)
    M[0, 0] = 2.0
    with pytest.raises(InvalidShapeError, match="orthonormal"):
        as_pose("cMo", M)


def test_robot_feature_jacobians_check_their_arguments(unlimited_robot):
    robot = unlimited_robot
    q = np.zeros(2)
    with pytest.raises(InvalidShapeError, match=r"L must have shape \(N, 6\)"):
        robot.eye_in_hand_jacobian(np.zeros((2, 5)), q)
    with pytest.raises(NonFiniteError, match="L must be finite"):
        robot.eye_in_hand_jacobian(np.full((2, 6), np.nan), q)
    bad = np.eye(4)
    bad[0, 3] = np.inf
    with pytest.raises(NonFiniteError, match="fMc"):
        robot.eye_to_hand_jacobian(np.zeros((2, 6)), q, bad)
    with pytest.raises(InvalidShapeError, match="fMc"):
        robot.eye_to_hand_jacobian(np.zeros((2, 6)), q, 2.0 * np.eye(4))


# -- laws ------------------------------------------------------------------------------------------
def test_classic_law_checks_its_inputs():
    law = qs.ClassicLaw(0.5)
    with pytest.raises(InvalidValueError, match=r"pinv_threshold must be in \(0, 1\), got 2"):
        qs.ClassicLaw(0.5, pinv_threshold=2.0)
    with pytest.raises(InvalidShapeError, match=r"task error e must have shape \(2,\), got \(3,\)"):
        law.velocity(np.eye(2), np.zeros(3))
    with pytest.raises(InvalidShapeError, match="dimension"):
        law.velocity(np.zeros(6), np.zeros(6))
    with pytest.raises(NonFiniteError, match="task Jacobian"):
        law.velocity(np.array([[1.0, np.nan]]), np.zeros(1))
    with pytest.raises(NonFiniteError, match="task error"):
        law.velocity(np.eye(2), np.array([0.0, np.inf]))
    # an unknown projector is refused even when there is no secondary task to project
    with pytest.raises(qs.UnknownOptionError, match="'big'.*classic, large"):
        law.velocity(np.eye(2), np.ones(2), projector="big")
    with pytest.raises(InvalidShapeError, match=r"secondary task must have shape \(2,\)"):
        law.velocity(np.eye(2), np.ones(2), secondary=np.zeros(3))


def test_classic_joint_limit_avoidance_uses_the_last_step():
    """ClassicLaw.joint_limit_avoidance: joint 0 past its activation threshold is pushed back."""
    law = qs.ClassicLaw(0.5)
    J = np.array([[1.0, 1.0, 0.0]])  # one task row: a 2-dim null space
    law.velocity(J, np.array([1.0]))
    q_min, q_max = -np.ones(3), np.ones(3)
    term = law.joint_limit_avoidance(np.array([0.95, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), q_min, q_max)
    assert term[0] < 0.0 and abs(J @ term).max() < 1e-12  # back from the upper limit, task untouched


def test_qp_law_pinv_threshold():
    with pytest.raises(InvalidValueError, match=r"pinv_threshold must be in \(0, 1\), got 0.0"):
        qs.QPLaw(pinv_threshold=0.0)


# -- features and geometry -------------------------------------------------------------------------
def test_circle_edge_on_or_behind_the_camera():
    with pytest.raises(InvalidValueError, match="edge-on.*D = 0"):
        qs.project_circle(np.eye(4), [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], 0.1)
    with pytest.raises(qs.InvalidDepthError, match=r"center \[ ?0\. +0\. +-1\.\].*radius 0.1 m"):
        qs.project_circle(np.eye(4), [0.0, 0.0, -1.0], [0.0, 0.0, 1.0], 0.1)
    with pytest.raises(qs.InvalidDepthError, match="not entirely in front"):  # straddles Z = 0
        qs.project_circle(np.eye(4), [0.3, 0.0, 0.05], [1.0, 0.0, 0.0], 0.1)


def test_point_moments_plane_through_the_optical_center():
    oP = [[0.0, 0.1, 1.0], [0.0, -0.1, 1.0], [0.0, 0.0, 2.0]]  # the plane X = 0
    with pytest.raises(InvalidValueError, match="optical center"):
        qs.ImageMoments.from_points(np.eye(4), oP)


def test_point_features_shape_errors():
    with pytest.raises(InvalidShapeError, match=r"ImagePoint needs x, y of shape \(N,\).*\(2,\), \(3,\)"):
        qs.ImagePoint([0.0, 0.1], [0.0, 0.1, 0.2], 1.0)
    with pytest.raises(InvalidShapeError, match=r"cP must have shape \(N, 3\), got \(2, 2\)"):
        qs.ImagePoint.from_points(np.ones((2, 2)))
    with pytest.raises(InvalidShapeError, match="same number of points.*'rho': 2.*'theta': 3"):
        qs.PolarPoint([0.1, 0.2], [0.0, 0.1, 0.2], 1.0)
    assert qs.ImagePoint.from_points([0.1, 0.2, 2.0]).value.tolist() == [0.05, 0.1]


def test_depth_broadcasts_a_shared_desired_depth():
    d = qs.Depth([0.0, 0.1], [0.0, 0.0], [1.0, 2.0], 1.0)
    np.testing.assert_allclose(d.value, [0.0, np.log(2.0)])
    np.testing.assert_allclose(d.error(), d.value)


def test_camera_principal_point_must_be_finite():
    with pytest.raises(InvalidValueError, match="u0 must be finite, got nan"):
        qs.PinholeCamera(u0=np.nan)
    np.testing.assert_array_equal(qs.PinholeCamera().K, [[600, 0, 320], [0, 600, 240], [0, 0, 1]])


@pytest.mark.parametrize(
    "make",
    [lambda: qs.ImagePoint([], [], []), lambda: qs.PolarPoint([], [], []),
     lambda: qs.Depth([], [], [], []), lambda: qs.Point3D([], [], [])],
)
def test_point_features_refuse_zero_points(make):
    with pytest.raises(qs.InvalidShapeError, match="N >= 1"):
        make()


def test_qp_per_row_weight_of_the_wrong_length_is_a_clear_error():
    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    task = qs.VisualTask()
    task.add(qs.ImagePoint([0.1, -0.1], [0.0, 0.05], 1.0), qs.ImagePoint([0.0, 0.0], [0.0, 0.1], 1.0))
    law = qs.QPLaw(solver="daqp", weight=np.ones(3))  # the task has 4 rows
    with pytest.raises(qs.InvalidShapeError, match=r"\(4,\)"):
        law.step(task, robot, robot.q_home)


def test_depth_shares_a_scalar_depth_like_the_other_point_features():
    d = qs.Depth([0.1, -0.2], [0.0, 0.1], 1.5, 1.0)
    np.testing.assert_allclose(d.value, np.log([1.5, 1.5]))
    assert d.interaction_matrix().shape == (2, 6)
    with pytest.raises(qs.InvalidShapeError):
        qs.Depth([0.1, -0.2], [0.0, 0.1], [1.5, 1.2, 1.1], 1.0)


def test_robot_with_a_ball_joint_is_refused(tmp_path):
    path = tmp_path / "ball.xml"
    path.write_text(
        '<mujoco><worldbody><body name="b"><joint name="j" type="ball"/><geom size="0.1" mass="1"/>'
        '<body name="camera" pos="0 0 0.1"/></body></worldbody>'
        '<actuator><velocity joint="j" ctrlrange="-1 1" kv="1"/></actuator></mujoco>'
    )
    with pytest.raises(qs.ModelError, match="nq=4 nv=3"):
        Robot.from_mjcf(path, camera_frame="camera")


@pytest.mark.parametrize(("make", "match"), [
    (lambda r: ([qs.JointVelocityLimit(v_max=np.ones(r.nq - 1))], []), "JointVelocityLimit v_max"),
    (lambda r: ([qs.JointAccelerationLimit(a_max=np.ones(r.nq + 1))], []), "JointAccelerationLimit a_max"),
    (lambda r: ([qs.JointPositionLimit(q_min=-np.ones(r.nq - 1), q_max=np.ones(r.nq - 1))], []),
     "JointPositionLimit has"),
    (lambda r: ([], [qs.PostureObjective(weight=np.ones(r.nq - 1))]), "PostureObjective weight"),
    (lambda r: ([], [qs.PostureObjective(q_ref=np.zeros(r.nq + 2))]), "PostureObjective q_ref"),
    (lambda r: ([], [qs.qp.DampingObjective(np.ones(3))]), "DampingObjective weight"),
])
def test_terms_sized_for_another_robot_are_refused_by_the_step(make, match):
    """A term's vectors of the wrong length raise at the step, naming the term, before any compiled
    kernel could read past them."""
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    limits, objectives = make(robot)
    law = qs.QPLaw(limits=limits, objectives=objectives)
    task = qs.VisualTask()
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    task.add(qs.ImagePoint.from_points(cP), qs.ImagePoint.from_points(cP + [0.02, 0.0, 0.0]))
    law.q_dot_prev = np.zeros(robot.nq)
    with pytest.raises(InvalidShapeError, match=match):
        law.step(task, robot, robot.q_home)



def test_first_hour_mistakes_get_errors_that_name_them():
    """Mistakes a new user made, each refused with what was expected (not a TypeError or an
    AttributeError from inside)."""
    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    with pytest.raises(InvalidValueError, match=r"wrap the JointVelocityLimit in a list"):
        qs.QPLaw(limits=qs.JointVelocityLimit(robot))
    with pytest.raises(InvalidValueError, match=r"wrap the PostureObjective in a list"):
        qs.QPLaw(objectives=qs.PostureObjective())
    with pytest.raises(InvalidValueError, match="needs a VisualTask"):
        qs.QPLaw().step(None, robot, robot.q_home)
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), qs.ImagePoint.from_points(cP * [1.1, 1.1, 1.0]))
    with pytest.raises(InvalidValueError, match=r"got a Robot: pass robot.cVe, robot.eJe\(q\)"):
        qs.ClassicLaw(gain=1.0).joint_velocity(task, robot, robot.q_home)  # QPLaw.step's arguments


class Concave(qs.Objective):
    def compute_qp_objective(self, context, dt):
        return qs.ObjectiveTerms(-10.0 * np.eye(context.nv), np.zeros(context.nv))


def test_a_nonconvex_user_objective_is_refused_naming_it():
    """(It was a safe stop whose message blamed the solver's "nonconvex": DAQP says so, but OSQP, PIQP and
    ProxQP answer a mildly indefinite H 'optimal'; the H is now checked where it enters.)"""
    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), qs.ImagePoint.from_points(cP * [1.1, 1.1, 1.0]))
    law = qs.QPLaw(objectives=[Concave()], limits=[qs.JointVelocityLimit(robot)])
    with pytest.raises(InvalidValueError, match=r"Concave.compute_qp_objective returned an H that is not positive "
                                                 r"semidefinite \(smallest eigenvalue -10\)"):
        law.step(task, robot, robot.q_home)
    # a compiled kernel's H is not checked (it fills in place): DAQP finds it nonconvex, the step says so
    step = qs.QPLaw(objectives=[ConcaveKernel()], limits=[qs.JointVelocityLimit(robot)]).step(task, robot, robot.q_home)
    assert step.status == "safe_stop" and "nonconvex" in step.message and "user objective" in step.message
    assert np.all(np.isfinite(step.q_dot)) and np.all(np.abs(step.q_dot) <= robot.v_max)


@compiled
def _concave_kernel(H, c):
    for i in range(H.shape[0]):
        H[i, i] -= 10.0


class ConcaveKernel(qs.Objective):
    kernel = staticmethod(_concave_kernel)

    def kernel_args(self, context, dt):
        return ()


@pytest.mark.parametrize("make", [
    lambda value: qs.QPLaw(relax=value),
    lambda value: qs.QPLaw(compensate_latency=value),
    lambda value: qs.JointPositionLimit(q_min=-np.ones(2), q_max=np.ones(2), soft=value),
    lambda value: setattr(qs.QPLaw(), "compensate_latency", value),
    lambda value: setattr(qs.QPLaw(), "relax", value),
    lambda value: setattr(qs.JointPositionLimit(q_min=-np.ones(2), q_max=np.ones(2)), "soft", value),
])
@pytest.mark.parametrize("value", ["False", "no", None, 0.5, 2, 1, 0])
def test_switches_take_true_or_false_only(make, value):
    # bool() read the string "False" as True: compensate_latency="False" turned compensation on
    with pytest.raises(qs.InvalidValueError, match="must be True or False"):
        make(value)


def test_switches_keep_their_meaning():
    law = qs.QPLaw(relax=False, compensate_latency=np.bool_(True))
    assert law.relax is False and law.compensate_latency is True
    limit = qs.JointPositionLimit(q_min=-np.ones(2), q_max=np.ones(2), soft=np.bool_(True))
    assert limit.soft is True
    limit.soft = False
    assert limit.soft is False


@pytest.mark.parametrize("make", [
    lambda value: qs.Segment(0.1, 0.0, 0.2, 0.1, 1.0, 1.0, normalized=value),
    lambda value: qs.MomentAlpha(qs.ImageMoments([0.0, 0.2, 0.2, 0.0], [0.0, 0.0, 0.1, 0.1], [0.0, 0.0, 1.0]),
                                 symmetric=value),
])
def test_feature_switches_take_true_or_false_only(make):
    # bool() read normalized="False" and symmetric="False" as True
    with pytest.raises(qs.InvalidValueError, match="must be True or False"):
        make("False")
