"""Review of the visibility limits: checked parameters (an occlusion limit's uncertainty, a line limit's
image rows), the capped-tightening flag, the order-independent camera-twist bound and its fit, and the
latency prediction's error bound."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidValueError
from qpservo.features.projection import transform_points

CAMERA = qs.PinholeCamera()


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def test_occlusion_uncertainty_is_checked_when_assigned_later(robot):
    """It was a plain attribute: 0.2 assigned after construction was accepted, and the next step failed
    with an AttributeError ('float' object has no attribute 'is_zero')."""
    q = robot.q_home
    P = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P * [1.1, 1.1, 1]))
    ball = qs.SphereOccluder(transform_points(robot.fMc(q), np.array([[0.2, 0.2, 0.3]]))[0], 0.01)
    occ = qs.OcclusionLimit(CAMERA, [ball])
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot), occ])
    law.step(task, robot, q)
    for bad in (0.2, {"focal": 0.2}, "0.2"):
        with pytest.raises(InvalidValueError, match="uncertainty must be a qpservo.Uncertainty"):
            occ.uncertainty = bad
    assert occ.uncertainty is None
    occ.uncertainty = qs.Uncertainty(focal=0.1)  # a real one is taken and used
    assert law.step(task, robot, q).status == "optimal"
    assert occ.num_rows(law.step(task, robot, q).context) == 4 + 6
    occ.uncertainty = None
    assert occ.num_rows(law.step(task, robot, q).context) == 4


@pytest.mark.parametrize("rows", [(480.0,), (120.0, 480.0), (-0.5,), (479.5,), (), "middle", [[100.0, 200.0]]])
def test_line_limit_refuses_rows_outside_the_image(rows):
    """The image's rows are 0 .. H - 1 (camera.bounds(0)); rows_px = 480 was accepted for a 480-row image."""
    with pytest.raises(InvalidValueError, match=r"rows_px must be image rows .* \[0, 479\] px"):
        qs.LineFieldOfViewLimit(CAMERA, rows_px=rows)
    limit = qs.LineFieldOfViewLimit(CAMERA, rows_px=(0.0, 479.0))
    with pytest.raises(InvalidValueError, match="rows_px"):
        limit.rows_px = rows
    np.testing.assert_array_equal(limit.rows_px, [0.0, 479.0])  # unchanged by the refused assignment


def _twist_order_law(robot, order):
    """The reviewer's case: point 0 12 px inside the margin, an uncertain field of view and an uncertain
    occlusion limit (a ball far from every point) in the given order, the last command 0.3 m/s, 0.6 rad/s."""
    U = qs.Uncertainty(focal=0.2, principal_point=5.0, depth=0.3)
    q = robot.q_home
    uv = np.array([[CAMERA.width - 1 - 20.0 - 40.0, 240.0], [300.0, 250.0], [250, 200], [330, 300]])
    x = (uv - [CAMERA.u0, CAMERA.v0]) / [CAMERA.px, CAMERA.py]
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x[:, 0], x[:, 1], np.full(4, 0.5)), qs.ImagePoint(x[:, 0] - 0.2, x[:, 1], np.full(4, 0.5)))
    ball = qs.SphereOccluder(transform_points(robot.fMc(q), np.array([[-0.3, -0.3, 0.25]]))[0], 0.01)
    fov = qs.FieldOfViewLimit(CAMERA, uncertainty=U)
    occ = qs.OcclusionLimit(CAMERA, [ball], uncertainty=U)
    limits = [fov, occ] if order == "fov first" else [occ, fov]
    law = qs.QPLaw(gain=1.0, dt=0.04, limits=[qs.JointVelocityLimit(robot), qs.JointPositionLimit(robot), *limits])
    law.q_dot_prev = np.linalg.pinv(robot.camera_jacobian(q)) @ np.array([0.3, 0.0, 0.0, 0.0, 0.6, 0.0])
    return law.step(task, robot, q), fov


def test_the_twist_bound_does_not_depend_on_the_order_of_the_limits(robot):
    """The step's twist bound was stored by whichever uncertain limit asked first: an occlusion limit
    listed first stored the unscaled default, the field of view then never fitted it (vbar (0.6 .. 1.2),
    u_max 564.2 px for a point at 579 px: 14.8 px 'violated at the start', |q_dot| 0.82 against 0.22).
    Fitted with the floored components held fixed, the tightened interval contains the current pixel
    (clamping to the floor after the fit missed it by 0.47 px)."""
    from qpservo.qp.prediction import TWIST_BOUND, TWIST_FLOOR

    steps = {order: _twist_order_law(robot, order) for order in ("fov first", "occlusion first")}
    (a, fov_a), (b, fov_b) = steps.values()
    np.testing.assert_allclose(a.context.memo[TWIST_BOUND], b.context.memo[TWIST_BOUND], rtol=1e-12)
    np.testing.assert_allclose(a.q_dot, b.q_dot, atol=1e-9)
    for step, fov in steps.values():
        vbar = step.context.memo[TWIST_BOUND]
        assert np.all(vbar >= TWIST_FLOOR) and np.any(vbar > TWIST_FLOOR) and np.any(vbar == TWIST_FLOOR)
        y, _, lower, upper = fov.barrier_rows(step.context)
        n = y.shape[0] - 6
        assert np.all(lower[:n] <= y[:n] + 1e-9) and np.all(y[:n] <= upper[:n] + 1e-9)  # q_dot = 0 feasible
        assert upper[0] - y[0] < 1e-6  # and the bound is the largest that fits: point 0's row is tight
        assert not step.violated_at_start and step.status == "optimal"


def test_a_capped_tightening_is_recorded_in_the_step(robot):
    """tightened_interval caps the tightening at half the interval (388 px asked of a 299.5 / 219.5 px
    half interval): the rows then do not enforce it, and the step records CAPPED. A normal step does not;
    neither does one whose occlusion pairs are clear of their tightening, and one with a pair inside its
    band does."""
    from qpservo.qp.prediction import CAPPED

    U = qs.Uncertainty(focal=0.4, principal_point=10.0, depth=0.5, rotation=0.1, translation=0.02)
    x = (np.array([[320.0, 240.0]]) - [CAMERA.u0, CAMERA.v0]) / [CAMERA.px, CAMERA.py]
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x[:, 0], x[:, 1], [0.3]), qs.ImagePoint(x[:, 0] + 0.01, x[:, 1], [0.3]))
    fov = qs.FieldOfViewLimit(CAMERA, margin=20.0, gain=0.2, uncertainty=U)
    law = qs.QPLaw(gain=1.0, dt=0.1, limits=[qs.JointVelocityLimit(robot), fov])
    step = law.step(task, robot, robot.q_home)
    assert np.all(fov.tightening(step.context) > 0.5 * (fov.upper - fov.lower))
    assert step.context.memo.get(CAPPED) is True

    normal, _ = _twist_order_law(robot, "fov first")
    assert CAPPED not in normal.context.memo
    mild = qs.Uncertainty(focal=0.05)
    law = qs.QPLaw(gain=1.0, dt=0.04, limits=[qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, uncertainty=mild)])
    assert CAPPED not in law.step(task, robot, robot.q_home).context.memo

    q = robot.q_home
    P = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    square = qs.VisualTask()
    square.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P * [1.1, 1.1, 1]))
    for centre, capped in (([0.2, 0.2, 0.3], False), ([0.045, 0.045, 0.3], True)):  # far from / near point 2
        ball = qs.SphereOccluder(transform_points(robot.fMc(q), np.array([centre]))[0], 0.01)
        occ = qs.OcclusionLimit(CAMERA, [ball], margin=5.0, uncertainty=qs.Uncertainty(focal=0.2))
        step = qs.QPLaw(gain=1.0, limits=[qs.JointVelocityLimit(robot), occ]).step(square, robot, q)
        d, b = occ.distances(step.context).ravel(), occ.tightening(step.context)
        assert np.nanmin(d) > 5.0  # clear of the margin
        assert np.any(d - 5.0 < b) == capped  # within its tightening of the margin: held, not tightened
        assert (CAPPED in step.context.memo) == capped, (centre, d, b)


CONTINUOUS = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1" pos="0 0 0.1">
      <joint name="turntable" axis="0 0 1"/>
      <geom type="cylinder" size="0.1 0.02" mass="1"/>
      <body name="l2" pos="0 0 0.1">
        <joint name="shoulder" axis="0 1 0" range="-1.2 1.2"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="0.5"/>
        <body name="flange" pos="0.3 0 0">
          <joint name="wrist" axis="1 0 0" range="-2 2"/>
          <site name="camera" pos="0.02 0 0" quat="0.5 0.5 -0.5 0.5"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="turntable" kv="5" ctrlrange="-1 1"/><velocity joint="shoulder" kv="5" ctrlrange="-1 1"/>
    <velocity joint="wrist" kv="5" ctrlrange="-1 1"/>
  </actuator>
</mujoco>"""


@pytest.mark.parametrize("solver", qs.available_solvers())
def test_a_continuous_joint_has_no_position_damper(tmp_path, solver):
    """A joint without a range (a turntable: ``Robot.q_min`` -inf, ``q_max`` +inf) took a
    JointPositionLimit(robot) down with "lower bound must be finite". It has no damper now: the
    commands equal those with its bounds at +-100 rad (never active), hard and soft, and the shoulder,
    started 0.05 rad from its limit, stays within it."""
    file = tmp_path / "continuous.xml"
    file.write_text(CONTINUOUS)
    robot = qs.Robot.from_mjcf(file, camera_frame="camera", end_effector_frame="flange")
    assert robot.q_min[0] == -np.inf and robot.q_max[0] == np.inf
    q = np.array([7.0, 1.15, 0.3])  # the turntable past a turn, the shoulder 0.05 rad from its limit
    P = np.array([[-0.05, -0.05, 0.6], [0.05, -0.05, 0.6], [0.05, 0.05, 0.6], [-0.05, 0.05, 0.6]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P + [0.2, 0.1, 0.0]))
    wide = qs.JointPositionLimit(q_min=[-100.0, *robot.q_min[1:]], q_max=[100.0, *robot.q_max[1:]])
    for soft in (False, True):
        commands = []
        for limit in (qs.JointPositionLimit(robot, soft=soft), wide):
            limit.soft = soft
            law = qs.QPLaw(gain=5.0, dt=0.02, solver=solver, limits=[limit, qs.JointVelocityLimit(robot)])
            step = law.step(task, robot, q)
            assert step.status == "optimal" and np.isfinite(step.q_dot).all(), step.message
            assert q[1] + step.q_dot[1] * law.dt <= robot.q_max[1] + 1e-6
            assert not step.violated_at_start and step.message  # (the explanations read the infinite bounds)
            commands.append(step.q_dot)
        np.testing.assert_allclose(commands[0], commands[1], atol=1e-6, err_msg=f"{solver}, soft={soft}")
    with pytest.raises(qs.errors.NonFiniteError, match=r"lower bound must be finite or -inf \(no bound\)"):
        qs.JointPositionLimit(q_min=[np.inf, 0.0, 0.0], q_max=[np.inf, 1.0, 1.0])


def test_the_posture_and_the_joint_limit_avoidance_leave_a_continuous_joint_alone(tmp_path):
    """The default posture centres each joint in its range: a continuous joint's middle was NaN, every step a
    safe stop. It has no posture term now (the same command as a posture that weighs it 0), and ViSP's
    joint-limit avoidance gives it no term (it raised "lower bound must be finite")."""
    file = tmp_path / "continuous.xml"
    file.write_text(CONTINUOUS)
    robot = qs.Robot.from_mjcf(file, camera_frame="camera", end_effector_frame="flange")
    q = np.array([7.0, 0.3, 0.3])
    P = np.array([[-0.05, -0.05, 0.6], [0.05, -0.05, 0.6], [0.05, 0.05, 0.6], [-0.05, 0.05, 0.6]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(P), qs.ImagePoint.from_points(P + [0.02, 0.01, 0.0]))
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot)]
    middle = qs.QPLaw(limits=limits, objectives=[qs.PostureObjective(weight=0.1)]).step(task, robot, q)
    explicit = qs.PostureObjective(q_ref=[0.0, 0.0, 0.0], weight=np.array([0.0, 0.1, 0.1]))
    reference = qs.QPLaw(limits=limits, objectives=[explicit]).step(task, robot, q)
    assert middle.status == "optimal", middle.message
    np.testing.assert_allclose(middle.q_dot, reference.q_dot, atol=1e-12)
    import warnings

    with warnings.catch_warnings():  # (an overflow of its sigmoids, far out of a stand-in range, warned)
        warnings.simplefilter("error")
        for turn in (7.0, -50.0):
            avoid = qs.laws.redundancy.joint_limit_avoidance(np.array([turn, 0.3, 0.3]), np.array([0.5, 0.5, 0.5]),
                                                             robot.q_min, robot.q_max, np.eye(3))
            assert np.isfinite(avoid).all() and avoid[0] == 0.0


@pytest.mark.parametrize("v_max", ["0.5", True, 1j, "fast"])
def test_one_velocity_limit_for_every_joint_is_a_real_number(v_max):
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    with pytest.raises(InvalidValueError, match=r"JointVelocityLimit v_max \[rad/s\] must hold real numbers"):
        qs.JointVelocityLimit(robot, v_max=v_max)
