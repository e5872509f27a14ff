"""The mobile base: its camera Jacobian (central differences of the camera pose along the unicycle
motion, and MuJoCo's body velocity), the wheel map, the wheel-speed limit, the forward-speed objective,
the line's field-of-view rows (central differences), the floor line measured on rendered images, and every raise."""

import mujoco
import numpy as np
import pytest

import qpservo as qs
from qpservo import models
from qpservo.errors import (
    InvalidFrameError,
    InvalidShapeError,
    InvalidValueError,
    ModelError,
    NonFiniteError,
    UnknownOptionError,
)
from qpservo.mobile import MobileRobot
from qpservo.qp.context import StepContext
from qpservo.qp.limits.line_field_of_view import LineFieldOfViewLimit
from qpservo.qp.limits.wheel_speed import WheelSpeedLimit
from qpservo.qp.objectives.forward_speed import ForwardSpeedObjective
from qpservo.sim.mobile_loop import FloorLine, LineMeasurement, MobileBase, line_from_crossings
from qpservo.sim.scene import Scene
from qpservo.spatial import exp6, inverse, log6
from qpservo.vision.line import floor_line, line_parameters

PATH = models.path("mobile_base")


@pytest.fixture(scope="module")
def pan():
    return MobileRobot.from_mjcf(PATH)


@pytest.fixture(scope="module")
def fixed():
    return MobileRobot.from_mjcf(PATH, camera_frame="base_camera")


def test_model_parameters_from_the_mjcf(pan, fixed):
    assert pan.nq == 3 and pan.joint_names == ("distance", "heading", "pan")
    assert fixed.nq == 2 and fixed.pan_joint is None
    assert pan.wheel_radius == pytest.approx(0.05) and pan.track == pytest.approx(0.26)
    assert pan.wheel_speed_max == pytest.approx(10.0)
    np.testing.assert_allclose(pan.v_max, [0.5, 2 * 0.05 * 10 / 0.26, 1.5])
    np.testing.assert_array_equal(pan.q_min[2:], [-1.5])
    assert np.isinf(pan.q_min[:2]).all() and np.isinf(pan.q_max[:2]).all()
    # camera 0.35 m above the floor on the pan head, 0.25 m for the chassis camera (models/mobile_base.xml)
    assert pan.floor_plane(np.zeros(3))[3] == pytest.approx(0.35)
    assert fixed.floor_plane(np.zeros(2))[3] == pytest.approx(0.25)
    # a scene including the base reads the same robot
    scene_robot = MobileRobot.from_mjcf(models.path("scenes/mobile_line_following"))
    np.testing.assert_allclose(scene_robot.camera_jacobian([0, 0, 0.4]), pan.camera_jacobian([0, 0, 0.4]))


def _fd_camera_twist(robot, q, u, h=1e-6):
    """Central difference of the camera pose along the unicycle motion: the base moves by the body
    twist (v, 0, 0, 0, 0, omega) held for +-h, the pan by +-h pan_rate."""
    bMc = robot.bMc(q)
    base_twist = np.array([u[0], 0, 0, 0, 0, u[1]])
    twists = []
    for s in (1.0, -1.0):
        q2 = np.array(q, dtype=float)
        if robot.nq == 3:
            q2[2] += s * h * u[2]
        cMc2 = inverse(bMc) @ exp6(s * h * base_twist) @ robot.bMc(q2)
        twists.append(log6(cMc2))
    return (twists[0] - twists[1]) / (2 * h)


@pytest.mark.parametrize("camera", ["camera", "base_camera"])
def test_camera_jacobian_central_differences(camera):
    robot = MobileRobot.from_mjcf(PATH, camera_frame=camera)
    rng = np.random.default_rng(3)
    for _ in range(8):
        q = np.array([rng.uniform(-5, 5), rng.uniform(-3, 3), rng.uniform(-1.4, 1.4)])[:robot.nq]
        J = robot.camera_jacobian(q)
        assert J.shape == (6, robot.nq)
        for u in [*np.eye(robot.nq), *rng.normal(size=(3, robot.nq))]:
            np.testing.assert_allclose(J @ u, _fd_camera_twist(robot, q, u), atol=1e-8)


@pytest.mark.parametrize("camera", ["camera", "base_camera"])
def test_camera_jacobian_equals_mujoco_body_velocity(camera):
    robot = MobileRobot.from_mjcf(PATH, camera_frame=camera)
    m = mujoco.MjModel.from_xml_path(str(PATH))
    d = mujoco.MjData(m)
    cam = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, camera)
    pan_dof = int(m.jnt_dofadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "pan")])
    pan_qpos = int(m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, "pan")])
    rng = np.random.default_rng(4)
    for _ in range(5):
        yaw, phi = rng.uniform(-3, 3), rng.uniform(-1.4, 1.4)
        u = rng.normal(size=robot.nq)
        d.qpos[:] = 0
        d.qpos[:3] = rng.uniform(-2, 2), rng.uniform(-2, 2), 0.05
        d.qpos[3:7] = np.cos(yaw / 2), 0, 0, np.sin(yaw / 2)
        d.qpos[pan_qpos] = phi if robot.nq == 3 else 0.0
        d.qvel[:] = 0
        d.qvel[:3] = u[0] * np.cos(yaw), u[0] * np.sin(yaw), 0.0  # free joint: world linear velocity
        d.qvel[5] = u[1]  # and the body-frame angular velocity
        if robot.nq == 3:
            d.qvel[pan_dof] = u[2]
        mujoco.mj_forward(m, d)
        res = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_XBODY, cam, res, 1)  # (angular, linear), body frame
        q = np.array([0.0, yaw, phi])[:robot.nq]
        np.testing.assert_allclose(robot.camera_jacobian(q) @ u, np.r_[res[3:], res[:3]], atol=1e-10)


def test_wheel_map_round_trip_and_limits(pan):
    u = np.array([0.3, 0.8, 0.1])
    w = pan.wheel_speeds(u)
    np.testing.assert_allclose(w, [(0.3 - 0.8 * 0.13) / 0.05, (0.3 + 0.8 * 0.13) / 0.05])
    np.testing.assert_allclose(pan.unicycle(w), u[:2])
    # the box v_max is where one wheel alone reaches its limit
    assert np.abs(pan.wheel_speeds([pan.v_max[0], 0, 0])).max() == pytest.approx(pan.wheel_speed_max)
    assert np.abs(pan.wheel_speeds([0, pan.v_max[1], 0])).max() == pytest.approx(pan.wheel_speed_max)


def test_wheel_speed_limit_rows(pan):
    limit = WheelSpeedLimit(pan)
    ctx = StepContext(pan, np.zeros(3))
    G, h, lower = limit.compute_qp_inequalities(ctx, 0.04)
    np.testing.assert_allclose(G[:, :2], pan.wheel_matrix)
    np.testing.assert_array_equal(G[:, 2], 0.0)
    np.testing.assert_array_equal(h, [10.0, 10.0])
    np.testing.assert_array_equal(lower, [-10.0, -10.0])
    assert limit.row_label(1, side="lower") == "WheelSpeedLimit[right wheel min]"
    limit.wheel_speed_max = 4.0
    assert limit.compute_qp_inequalities(ctx, 0.04).h.tolist() == [4.0, 4.0]
    assert not limit.relaxable


def test_wheel_speed_limit_bounds_the_qp_command(pan):
    """A task asking a fast turn while driving: the QP's command keeps both wheels at the limit."""
    law = qs.QPLaw(gain=1.0, dt=0.04, limits=[qs.JointVelocityLimit(pan), WheelSpeedLimit(pan)],
                   objectives=[ForwardSpeedObjective(0.45, weight=10.0)])
    free = qs.QPLaw(gain=1.0, dt=0.04, limits=[qs.JointVelocityLimit(pan)],
                    objectives=[ForwardSpeedObjective(0.45, weight=10.0)])
    task = qs.VisualTask()
    plane = pan.floor_plane(np.zeros(3))
    task.add(qs.Line(0.3, -0.5, plane), qs.Line(0.0, 0.0, plane))
    q = np.zeros(3)
    unbounded = free.step(task, pan, q).q_dot
    assert np.abs(pan.wheel_speeds(unbounded)).max() > 10.5  # without the limit a wheel goes past it
    step = law.step(task, pan, q)
    assert step.status == "optimal"
    assert np.abs(pan.wheel_speeds(step.q_dot)).max() <= 10.0 + 1e-6


def test_forward_speed_objective_terms_and_alone(pan):
    obj = ForwardSpeedObjective(0.3, weight=2.0)
    ctx = StepContext(pan, np.zeros(3))
    H, c = obj.compute_qp_objective(ctx, 0.04)
    expected_H = np.zeros((3, 3))
    expected_H[0, 0] = 2.0
    np.testing.assert_array_equal(H, expected_H)
    np.testing.assert_array_equal(c, [-0.6, 0, 0])
    # the same as the LinearObjective e_1^T q_dot = v*
    lin = qs.LinearObjective(np.array([[1.0, 0, 0]]), np.array([0.3]), weight=2.0).compute_qp_objective(ctx, 0.04)
    np.testing.assert_allclose(H, lin.H)
    np.testing.assert_allclose(c, lin.c)
    obj.speed = -0.2
    assert obj.compute_qp_objective(ctx, 0.04).c[0] == pytest.approx(0.4)
    with pytest.raises(InvalidValueError, match="scalar"):
        ForwardSpeedObjective(0.3, weight=[1.0, 2.0])
    with pytest.raises(NonFiniteError):
        ForwardSpeedObjective(np.nan)


def test_qp_law_strict_forward_speed_in_the_task_null_space(pan):
    """At the desired line the task's rows do not see v: the strict QP drives at exactly v* with the
    task held (the redundancy of Chaumette 2014, eqs. 9-10)."""
    plane = pan.floor_plane(np.zeros(3))
    task = qs.VisualTask()
    task.add(qs.Line(0.0, 0.0, plane), qs.Line(0.0, 0.0, plane))
    law = qs.QPLaw(gain=1.0, dt=0.04, objectives=[ForwardSpeedObjective(0.3)], priorities="strict")
    step = law.step(task, pan, np.zeros(3))
    np.testing.assert_allclose(step.q_dot, [0.3, 0, 0], atol=1e-6)
    J = task.interaction_matrix() @ pan.camera_jacobian(np.zeros(3))
    np.testing.assert_allclose(J[:, 0], 0.0, atol=1e-12)  # moving along the line does not move its image


def test_floor_line_on_rendered_images():
    """The detected line matches the true projection of the scene's line within 2e-3, and its
    crossings of the rows within 1 px."""
    scene = Scene("mobile_line_following")
    try:
        robot = MobileRobot.from_mjcf(scene.path)
        camera = scene.camera_intrinsics("camera")
        rows = (120.0, 380.0)
        meas = LineMeasurement(scene, FloorLine(scene), camera, "camera", "image", rows)
        truth = LineMeasurement(scene, FloorLine(scene), camera, "camera", "geometric", rows)
        base = MobileBase(scene, robot)
        for start in [(0.0, 0.3, -0.3, 0.0), (1.0, -0.1, 0.2, 0.3), (2.0, 0.05, 0.0, -0.2)]:
            base.place(*start, settle=20)
            scene.forward()
            obs, true = meas.measure(), truth.measure()
            assert obs.found.all() and obs.image is not None
            np.testing.assert_allclose(obs.uv, true.uv, atol=1.0)
            measured = line_from_crossings(obs.uv, rows, camera)
            np.testing.assert_allclose(measured, truth.true_line(), atol=2e-3)
            np.testing.assert_allclose(line_from_crossings(true.uv, rows, camera), truth.true_line(), atol=1e-9)
            points = floor_line(obs.image)
            assert points[0, 1] > points[1, 1]  # the near (lower) point first
            np.testing.assert_allclose(line_parameters(points, camera), measured, atol=1e-9)
        base.place(0.0, 1.2, 1.2, 0.0, settle=5)  # facing the wall: no line in view
        scene.forward()
        for m in (meas, truth):
            lost = m.measure()
            assert not lost.found.any() and np.isnan(lost.uv).all()
        with pytest.raises(InvalidValueError, match="rows_px"):
            LineMeasurement(scene, FloorLine(scene), camera, "camera", "image", (120.0,))
    finally:
        scene.close()


def _base_pose(x, y, yaw, r):
    M = np.eye(4)
    c, s = np.cos(yaw), np.sin(yaw)
    M[:3, :3] = [[c, -s, 0], [s, c, 0], [0, 0, 1]]
    M[:3, 3] = x, y, r
    return M


def test_line_field_of_view_rows_central_differences(pan):
    """u at the rows of the line re-measured after the unicycle motion (+-h), against dy/dq u."""
    camera = qs.PinholeCamera()
    limit = LineFieldOfViewLimit(camera, rows_px=(120.0, 300.0, 380.0))
    P1, P2 = np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])  # a floor line along the world x axis
    rng = np.random.default_rng(5)

    def crossings(wMc):
        rho, theta, _ = qs.project_line(inverse(wMc), P1, P2)
        return camera.u0 + camera.px * (rho - limit._y * np.sin(theta)) / np.cos(theta)

    for _ in range(6):
        x, y, yaw, phi = -1.0 + rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.4)
        q = np.array([0.0, yaw, phi])
        wMb = _base_pose(x, y, yaw, pan.wheel_radius)
        rho, theta, _ = qs.project_line(inverse(wMb @ pan.bMc(q)), P1, P2)
        task = qs.VisualTask()
        task.add(qs.Line(rho, theta, pan.floor_plane(q)), qs.Line(0.0, 0.0, pan.floor_plane(q)))
        ctx = StepContext(pan, q, task)
        y0, dy_dq = limit.barrier(ctx)
        np.testing.assert_allclose(y0, crossings(wMb @ pan.bMc(q)), atol=1e-9)
        assert limit.num_rows(ctx) == 3 and dy_dq.shape == (3, 3)
        for u in [*np.eye(3), *rng.normal(size=(2, 3))]:
            h = 1e-6
            moved = [crossings(wMb @ exp6(s * h * np.array([u[0], 0, 0, 0, 0, u[1]]))
                               @ pan.bMc(q + s * h * np.array([0, 0, u[2]]))) for s in (1.0, -1.0)]
            np.testing.assert_allclose(dy_dq @ u, (moved[0] - moved[1]) / (2 * h), rtol=1e-6, atol=1e-4)


@pytest.mark.parametrize("camera", ["camera", "base_camera"])
def test_line_task_jacobian_central_differences(camera):
    """J = L J_c of the floor line (its floor plane from the robot) against the re-measured
    (rho, theta) after the unicycle motion (+-h)."""
    robot = MobileRobot.from_mjcf(PATH, camera_frame=camera)
    P1, P2 = np.array([0.0, 0.0, 0.0]), np.array([5.0, 0.0, 0.0])
    rng = np.random.default_rng(6)
    for _ in range(6):
        x, y, yaw = -1.0 + rng.uniform(-0.2, 0.2), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4)
        q = np.array([0.0, yaw, rng.uniform(-0.4, 0.4)])[:robot.nq]
        wMb = _base_pose(x, y, yaw, robot.wheel_radius)
        line = qs.project_line(inverse(wMb @ robot.bMc(q)), P1, P2)[:2]
        task = qs.VisualTask()
        task.add(qs.Line(*line, robot.floor_plane(q)), qs.Line(0.0, 0.0, robot.floor_plane(q)))
        J = task.interaction_matrix() @ robot.camera_jacobian(q)
        for u in [*np.eye(robot.nq), *rng.normal(size=(2, robot.nq))]:
            h = 1e-6
            pan = np.zeros(robot.nq)
            pan[2:] = u[2:]
            moved = [np.array(qs.project_line(inverse(wMb @ exp6(s * h * np.array([u[0], 0, 0, 0, 0, u[1]]))
                                                      @ robot.bMc(q + s * h * pan)), P1, P2)[:2])
                     for s in (1.0, -1.0)]
            np.testing.assert_allclose(J @ u, (moved[0] - moved[1]) / (2 * h), rtol=1e-6, atol=1e-8)


def test_line_field_of_view_rows_and_open_rows(pan):
    camera = qs.PinholeCamera()
    limit = LineFieldOfViewLimit(camera, rows_px=(120.0, 380.0), margin=20.0)
    plane = pan.floor_plane(np.zeros(3))
    task = qs.VisualTask()
    task.add(qs.Line([0.1, 0.2], [-0.3, np.pi / 2], plane), qs.Line([0.0, 0.0], [0.0, 0.0], plane))  # 2nd: horizontal
    ctx = StepContext(pan, np.zeros(3), task)
    G, h, lower = limit.compute_qp_inequalities(ctx, 0.04)
    assert G.shape == (4, 3)
    np.testing.assert_array_equal(G[2:], 0.0)  # the horizontal line's rows are open
    np.testing.assert_allclose(lower[2:], 0.5 * (20.0 - camera.u0))  # gamma (m - u0)
    np.testing.assert_allclose(h[:2], 0.5 * (camera.width - 1 - 20.0 - limit.barrier(ctx)[0][:2]))
    assert limit.row_label(1) == "LineFieldOfViewLimit[line 0 row 380 px max]"
    # a task whose matrix is not the current lines' (here "desired") computes the lines' own rows
    desired_kind = qs.VisualTask(interaction="desired")
    desired_kind.add(*task.pairs[0])
    y2, dy2 = limit.barrier(StepContext(pan, np.zeros(3), desired_kind))
    y1, dy1 = limit.barrier(ctx)
    np.testing.assert_allclose(y2, y1)
    np.testing.assert_allclose(dy2, dy1, atol=1e-12)
    assert LineFieldOfViewLimit(camera).num_rows(StepContext(pan, np.zeros(3), qs.VisualTask())) == 0
    with pytest.raises(InvalidValueError, match="rows_px"):
        LineFieldOfViewLimit(camera, rows_px=(-5.0,))
    with pytest.raises(InvalidValueError):
        LineFieldOfViewLimit(camera, margin=-1.0)


def test_errors(pan):
    with pytest.raises(ModelError, match="not found"):
        MobileRobot.from_mjcf("/nonexistent/mobile.xml")
    with pytest.raises(InvalidFrameError, match="valid frames"):
        MobileRobot.from_mjcf(PATH, camera_frame="no_such_camera")
    with pytest.raises(InvalidFrameError):
        MobileRobot.from_mjcf(PATH, base_body="no_such_body")
    with pytest.raises(ModelError, match="pan joint"):
        MobileRobot.from_mjcf(PATH, camera_frame="camera", pan_joint="left_wheel")
    with pytest.raises(ModelError, match="cylinder"):
        MobileRobot.from_mjcf(PATH, wheels=("pan_link", "right_wheel"))
    with pytest.raises(InvalidShapeError, match=r"\(3,\)"):
        pan.camera_jacobian(np.zeros(2))
    with pytest.raises(NonFiniteError):
        pan.camera_jacobian([0, 0, np.nan])
    with pytest.raises(UnknownOptionError, match="local"):
        pan.frame_jacobian(np.zeros(3), "camera", "world")
    with pytest.raises(InvalidFrameError):
        pan.frame_pose(np.zeros(3), "flange")
    with pytest.raises(InvalidValueError, match="robot or"):
        WheelSpeedLimit()
    with pytest.raises(InvalidValueError, match="> 0"):
        WheelSpeedLimit(pan, wheel_speed_max=0.0)
    with pytest.raises(InvalidValueError, match="min_rows"):
        floor_line(np.zeros((4, 4, 3), np.uint8), min_rows=1)
