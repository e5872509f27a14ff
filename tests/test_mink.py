"""qpservo inside mink: the visual task and the visibility limit through ``mink.solve_ik``.

- the camera frame: mink's body Jacobian of the vision-convention ``camera`` body is qpservo's camera
  Jacobian; a MuJoCo ``<camera>`` is converted to the same frame;
- the task Jacobian passes a central finite-difference check through ``Configuration.integrate`` for
  every feature family;
- the same state through mink and through ``QPLaw`` gives the same joint velocity (alpha = lambda dt,
  the same damping, cost^2 = weight), free and with the field-of-view, joint position and velocity
  limits active;
- a limit that reads the previous command (acceleration, an uncertain field of view) gets it from
  ``QPServoLimit.commanded`` and refuses to run on without it;
- a PBVS closed loop through ``mink.solve_ik`` leaves the image without the limit and converges with
  the points inside with it;
- example 07 runs briefly; the README's mink block runs.
"""

from __future__ import annotations

import importlib.util
import re
from pathlib import Path

import mink
import mujoco
import numpy as np
import pytest

import qpservo as qs
from qpservo.features import wrap_angle
from qpservo.mink import (
    FieldOfViewLimit,
    ImageFeatureTask,
    QPServoLimit,
    camera_jacobian,
    camera_pose,
)
from qpservo.spatial import inverse, pose_from_theta_u

ROOT = Path(__file__).resolve().parents[1]
CAMERA = qs.PinholeCamera()
SQUARE = np.array([[-0.06, -0.06, 0], [0.06, -0.06, 0], [0.06, 0.06, 0], [-0.06, 0.06, 0]])
CDMO = pose_from_theta_u([0.0, 0.0, 0.45], [0.0, 0.0, 0.0])  # desired target pose in the camera [m]


@pytest.fixture(scope="module")
def panda():
    path = qs.models.path("panda")
    return mujoco.MjModel.from_xml_path(str(path)), qs.Robot.from_mjcf(path, camera_frame="camera")


def _configuration(model, q) -> mink.Configuration:
    return mink.Configuration(model, np.asarray(q, dtype=float))


def _wMo(robot) -> np.ndarray:
    """The target, placed at CDMO in front of the camera at home [m]."""
    return robot.frame_pose(robot.q_home, "camera") @ CDMO


def _cMo(configuration, wMo, frame_type="body") -> np.ndarray:
    return inverse(camera_pose(configuration, "camera", frame_type)) @ wMo


# -- the camera frame ---------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5e", "pan_tilt"])
def test_camera_body_jacobian_is_qpservos_camera_jacobian(name):
    path = qs.models.path(name)
    model, robot = mujoco.MjModel.from_xml_path(str(path)), qs.Robot.from_mjcf(path, camera_frame="camera")
    rng = np.random.default_rng(1)
    for _ in range(3):
        q = np.clip(robot.q_home + rng.uniform(-0.4, 0.4, robot.nq), robot.q_min, robot.q_max)
        cfg = _configuration(model, q)
        # mink's body Jacobian: (v, w) of the frame origin, expressed in the frame (pinocchio LOCAL)
        np.testing.assert_allclose(camera_jacobian(cfg, "camera"), robot.camera_jacobian(q), atol=1e-12)
        np.testing.assert_allclose(cfg.get_frame_jacobian("camera", "body"), robot.camera_jacobian(q), atol=1e-12)
        np.testing.assert_allclose(camera_pose(cfg, "camera"), robot.frame_pose(q, "camera"), atol=1e-12)
        # the MuJoCo <camera> of the same name (-Z forward, Y up), converted: the same vision frame
        np.testing.assert_allclose(camera_pose(cfg, "camera", "camera"), robot.frame_pose(q, "camera"), atol=1e-12)
        np.testing.assert_allclose(camera_jacobian(cfg, "camera", "camera"), robot.camera_jacobian(q), atol=1e-12)


OFFSET_CAMERA = """
<mujoco>
  <worldbody>
    <body name="arm">
      <joint name="j1" type="hinge" axis="0 0 1"/>
      <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="1"/>
      <body name="forearm" pos="0.3 0 0">
        <joint name="j2" type="hinge" axis="0 1 0"/>
        <joint name="j3" type="hinge" axis="1 0 0"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0" mass="1"/>
        <camera name="mj_cam" pos="0.2 0.03 -0.05" xyaxes="0 1 0 -0.6 0 0.8"/>
        <site name="vision_cam" pos="0.2 0.03 -0.05" xyaxes="0 1 0 0.6 0 -0.8"/>
        <camera name="tracking" mode="track" pos="0 0 0.5"/>
      </body>
    </body>
  </worldbody>
</mujoco>
"""


def test_a_mujoco_camera_is_converted_to_the_vision_frame():
    # a MuJoCo camera (x right, y up, looking along -z) and a site at the same place in the vision
    # convention (x right, y down, looking along +z): x_v = x_mj, y_v = -y_mj, z_v = -z_mj
    model = mujoco.MjModel.from_xml_string(OFFSET_CAMERA)
    cfg = _configuration(model, [0.3, -0.5, 0.8])
    M = camera_pose(cfg, "mj_cam", "camera")
    np.testing.assert_allclose(M, camera_pose(cfg, "vision_cam", "site"), atol=1e-12)
    mujoco.mj_camlight(model, cfg.data)  # MuJoCo's own camera pose, converted by diag(1, -1, -1)
    np.testing.assert_allclose(M[:3, :3], cfg.data.cam_xmat[0].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0]), atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], cfg.data.cam_xpos[0], atol=1e-12)
    np.testing.assert_allclose(camera_jacobian(cfg, "mj_cam", "camera"), camera_jacobian(cfg, "vision_cam", "site"),
                               atol=1e-12)
    with pytest.raises(qs.ModelError, match="tracking"):  # not rigidly attached: no body Jacobian
        camera_jacobian(cfg, "tracking", "camera")
    with pytest.raises(qs.InvalidFrameError, match="mj_cam"):  # the message lists the valid cameras
        camera_jacobian(cfg, "nope", "camera")
    with pytest.raises(qs.UnknownOptionError, match="link"):
        camera_pose(cfg, "mj_cam", "link")


# -- the task Jacobian: finite differences through Configuration.integrate ---------------------


POLYGON = np.array([[-0.08, -0.05, 0], [0.09, -0.07, 0], [0.07, 0.06, 0], [-0.02, 0.09, 0], [-0.09, 0.03, 0]])


def _pairs(kind: str, cMo: np.ndarray) -> list[tuple]:
    """(feature, desired) pairs of one feature family for the target seen at cMo."""
    if kind == "points":
        return [(qs.ImagePoint(*qs.project_points(cMo, SQUARE)), qs.ImagePoint(*qs.project_points(CDMO, SQUARE)))]
    if kind == "lines":
        a, b = SQUARE, np.roll(SQUARE, -1, axis=0)
        return [(qs.Line.from_segments(cMo, a, b), qs.Line.from_segments(CDMO, a, b))]
    if kind == "ellipse":
        args = (np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.06)
        return [(qs.Ellipse.from_circle(cMo, *args), qs.Ellipse.from_circle(CDMO, *args))]
    if kind == "moments":
        desired = qs.ImageMoments.from_polygon(CDMO, POLYGON)
        return [qs.MomentCommon.pair(qs.ImageMoments.from_polygon(cMo, POLYGON), desired, CDMO[2, 3])]
    if kind == "pbvs":
        cdMc = CDMO @ inverse(cMo)
        return [(qs.Translation.from_pose(cdMc, "cdMc"), None), (qs.ThetaU.from_pose(cdMc, "cdRc"), None)]
    if kind == "2half":
        return [qs.two_half_d(cMo, CDMO, np.array([0.02, -0.01, 0.0]))]
    raise AssertionError(kind)


def _task(kind: str, cMo: np.ndarray) -> qs.VisualTask:
    task = qs.VisualTask()
    for feature, desired in _pairs(kind, cMo):
        task.add(feature, desired)
    return task


@pytest.mark.parametrize("frame_type", ["body", "camera"])
@pytest.mark.parametrize("kind", ["points", "lines", "ellipse", "moments", "pbvs", "2half"])
def test_task_jacobian_matches_finite_differences_through_integrate(panda, kind, frame_type):
    model, robot = panda
    wMo = _wMo(robot)
    rng = np.random.default_rng(7)
    h = 1e-6
    for _ in range(3):
        q = robot.q_home + rng.uniform(-0.15, 0.15, robot.nq)
        cfg = _configuration(model, q)
        task = ImageFeatureTask(_task(kind, _cMo(cfg, wMo, frame_type)), "camera", frame_type)
        J = task.compute_jacobian(cfg)
        assert J.shape == (task.visual_task.dim, model.nv)
        for dq in [rng.normal(size=model.nv), *np.eye(model.nv)]:  # random and every single joint
            errors = []
            for sign in (1.0, -1.0):
                moved = _configuration(model, cfg.integrate(sign * dq, h))  # q (+) +-h dq on the manifold
                task.visual_task = _task(kind, _cMo(moved, wMo, frame_type))
                errors.append(task.compute_error(moved))
            fd = wrap_angle(errors[0] - errors[1]) / (2 * h)
            np.testing.assert_allclose(fd, J @ dq, rtol=1e-6, atol=1e-7 * max(1.0, np.abs(J @ dq).max()))


# -- the same step through mink and through QPLaw ------------------------------------------------


def _state(model, robot, q, q_goal=None):
    """Four world points, the goal their image from the camera at q_goal (home by default) [rad], seen
    from q [rad]."""
    cP_goal = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    q_goal = robot.q_home if q_goal is None else q_goal
    wP = qs.transform_points(robot.frame_pose(q_goal, "camera"), cP_goal)
    cfg = _configuration(model, q)
    task = qs.VisualTask()
    seen = qs.ImagePoint.from_points(qs.transform_points(inverse(camera_pose(cfg, "camera")), wP))
    task.add(seen, qs.ImagePoint.from_points(cP_goal))
    return cfg, task, seen


def _mink_step(model, robot, cfg, task, seen, dt, lam, mu, gamma, cost=1.0, margin=20.0):
    image_task = ImageFeatureTask(task, "camera", gain=lam * dt, cost=cost)
    fov = FieldOfViewLimit(CAMERA, "camera", margin=margin, gain=gamma)
    fov.track(seen)
    limits = [mink.ConfigurationLimit(model, gain=gamma),
              mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max))), fov]
    return mink.solve_ik(cfg, [image_task], dt, "daqp", damping=mu, limits=limits), limits


_J7 = np.array([0, 0, 0, 0, 0, 0, 1.0])
# (name, start and goal offsets from home [rad], cost C, the limit expected active)
CASES = [
    ("free", np.array([0.05, 0, 0, 0, 0, 0, 0.1]), 0 * _J7, 1.0, None),
    ("weighted rows", np.array([0.05, 0, 0, 0, 0, 0, 0.1]), 0 * _J7, 3.0, None),
    ("field of view", np.array([0.6, 0, 0, 0, 0, 0, 0.2]), 0 * _J7, 1.0, "FieldOfViewLimit"),
    ("joint position", 2.1 * _J7, 2.6 * _J7, 1.0, "JointPositionLimit"),  # the goal is past q7's limit
    ("joint velocity", np.array([0.3, 0, 0, 0, 0, 0, 1.5]), 0 * _J7, 1.0, "JointVelocityLimit"),
]


@pytest.mark.parametrize("name, offset, goal, cost, active", CASES, ids=[c[0] for c in CASES])
def test_mink_and_qplaw_give_the_same_joint_velocity(panda, name, offset, goal, cost, active):
    model, robot = panda
    dt, lam, mu, gamma = 0.02, 2.0, 1e-4, 0.5  # [s], [1/s], [-], [-]
    q = np.clip(robot.q_home + offset, robot.q_min, robot.q_max)
    cfg, task, seen = _state(model, robot, q, robot.q_home + goal)
    law = qs.QPLaw(gain=lam, dt=dt, damping=mu, weight=cost**2, limits=[
        qs.JointPositionLimit(robot, gain=gamma), qs.JointVelocityLimit(robot),
        qs.FieldOfViewLimit(CAMERA, margin=20.0, gain=gamma)])
    step = law.step(task, robot, q)
    assert step.status == "optimal"
    kinds = {a.split("[")[0] for a in step.active}
    assert kinds == set() if active is None else active in kinds  # the case tests what it says
    v, _ = _mink_step(model, robot, cfg, task, seen, dt, lam, mu, gamma, cost)
    scale = max(1.0, np.abs(step.q_dot).max())
    np.testing.assert_allclose(v, step.q_dot, atol=1e-8 * scale)  # [rad/s]


def test_the_rows_are_the_qp_laws_in_displacements(panda):
    """G dq predicts the pixel change of a displacement dq [rad] (G in [px/rad]), and h is gamma times
    the distance to the shrunk image [px], independent of dt (as mink's ConfigurationLimit)."""
    model, robot = panda
    q = robot.q_home + np.array([0.4, 0, 0, 0, 0, 0, 0.2])
    cfg, task, seen = _state(model, robot, q)
    fov = FieldOfViewLimit(CAMERA, "camera", margin=20.0, gain=0.5)
    fov.track(seen)
    G, h = fov.compute_qp_inequalities(cfg, 0.02)
    n = 2 * seen.n
    assert G.shape == (2 * n, model.nv) and h.shape == (2 * n,)
    np.testing.assert_array_equal(G[n:], -G[:n])
    uv = seen.pixels(CAMERA).ravel()
    lo, up = np.tile([20.0, 20.0], seen.n), np.tile([619.0, 459.0], seen.n)
    np.testing.assert_allclose(h, np.concatenate([0.5 * (up - uv), 0.5 * (uv - lo)]), atol=1e-9)
    G2, h2 = fov.compute_qp_inequalities(cfg, 0.5)
    np.testing.assert_allclose(G2, G, rtol=1e-12)
    np.testing.assert_allclose(h2, h, rtol=1e-12)
    wP = qs.transform_points(camera_pose(cfg, "camera"), np.column_stack([seen.x * seen.Z, seen.y * seen.Z, seen.Z]))
    dq, eps = np.random.default_rng(3).normal(size=model.nv), 1e-6

    def pixels(qq):
        c = _configuration(model, qq)
        return CAMERA.project(qs.transform_points(inverse(camera_pose(c, "camera")), wP)).ravel()

    fd = (pixels(cfg.integrate(dq, eps)) - pixels(cfg.integrate(-dq, eps))) / (2 * eps)
    np.testing.assert_allclose(G[:n] @ dq, fd, rtol=1e-6)


def test_tracking_which_points(panda):
    model, robot = panda
    cfg, task, seen = _state(model, robot, robot.q_home)
    fov = FieldOfViewLimit(CAMERA, "camera")
    assert fov.compute_qp_inequalities(cfg, 0.02).inactive  # no point tracked yet
    fov.track([seen, qs.ImagePoint(0.1, 0.0, 0.6)])  # several ImagePoint features are stacked
    G, h = fov.compute_qp_inequalities(cfg, 0.02)
    assert G.shape == (4 * (seen.n + 1), model.nv) and fov.tracked[1].n == 1
    fov.track(None)
    assert fov.tracked is None and fov.compute_qp_inequalities(cfg, 0.02).inactive
    with pytest.raises(qs.InvalidShapeError, match="ImagePoint"):
        fov.track(task.pairs[0][1].value)
    with pytest.raises(qs.InvalidShapeError, match="Line"):
        fov.track([seen, qs.Line(0.1, 0.2, [0, 0, 1, -1])])


def test_any_qpservo_limit_reads_mink_frames_as_pinocchio_does(panda):
    """QPServoLimit's robot gives the poses and Jacobians (local, world, local-world-aligned) of
    bodies and sites that pinocchio gives, so any qpservo limit builds the same rows."""
    model, robot = panda
    q = robot.q_home + np.array([0.3, -0.2, 0.1, 0.2, -0.3, 0.1, 0.4])
    ctx = QPServoLimit(qs.FieldOfViewLimit(CAMERA), "camera").context(_configuration(model, q), 0.02)
    for frame in ("flange", "panda_link4", "end_effector", "camera"):
        np.testing.assert_allclose(ctx.frame_pose(frame), robot.frame_pose(q, frame), atol=1e-12)
        for ref in ("local", "world", "local_world_aligned"):
            np.testing.assert_allclose(ctx.frame_jacobian(frame, ref), robot.frame_jacobian(q, frame, ref),
                                       atol=1e-12, err_msg=f"{frame} {ref}")
    np.testing.assert_allclose(ctx.camera_jacobian, robot.camera_jacobian(q), atol=1e-12)
    np.testing.assert_array_equal(ctx.q, q)
    with pytest.raises(qs.InvalidFrameError, match="panda_link4"):
        ctx.frame_pose("gripper")

    class CameraHeight(qs.Barrier):
        """y = camera height z [m] in [0.3, inf): a user barrier through the frame Jacobians."""

        def barrier(self, context):
            z = context.frame_pose("camera")[2, 3]
            return np.array([z]), context.frame_jacobian("camera", "local_world_aligned")[2:3]

        def interval(self, context):
            return np.array([0.3]), np.array([np.inf])

    limit = QPServoLimit(CameraHeight(gain=0.5), "camera")
    G, h = limit.compute_qp_inequalities(_configuration(model, q), 0.02)  # only the lower side is finite
    z, J = robot.frame_pose(q, "camera")[2, 3], robot.frame_jacobian(q, "camera", "local_world_aligned")[2]
    np.testing.assert_allclose(G, -J[None], atol=1e-12)
    np.testing.assert_allclose(h, [0.5 * (z - 0.3)], atol=1e-12)


def test_occlusion_limit_through_mink_has_the_qp_laws_rows(panda):
    """qpservo's OcclusionLimit (a world ball, a ball carried by link 4, a capsule carried by the
    flange) through QPServoLimit: the rows of QPLaw's step context on pinocchio, divided by dt."""
    model, robot = panda
    q = robot.q_home + np.array([0.2, -0.1, 0.1, 0.2, -0.2, 0.1, 0.3])
    cfg, task, seen = _state(model, robot, q)
    wMc = robot.frame_pose(q, "camera")
    occluders = [qs.SphereOccluder(qs.transform_points(wMc, [[0.05, 0.02, 0.3]])[0], 0.03),
                 qs.SphereOccluder([0.0, 0.0, 0.1], 0.05, frame="panda_link4"),
                 qs.CapsuleOccluder([0.0, -0.1, 0.05], [0.1, -0.1, 0.05], 0.01, frame="flange")]
    limit = qs.OcclusionLimit(CAMERA, occluders, margin=10.0, gain=0.5)
    dt = 0.02
    G, h, lower = limit.compute_qp_inequalities(qs.StepContext(robot, q, dt=dt, keep_visible=seen), dt)
    adapter = QPServoLimit(limit, "camera")
    adapter.track(seen)
    Gm, hm = adapter.compute_qp_inequalities(cfg, dt)
    up, lo = np.isfinite(h), np.isfinite(lower)
    # point-major rows: the world ball and the flange's capsule are in front of every point, link 4 behind
    np.testing.assert_array_equal(lo.reshape(seen.n, 3), np.tile([True, False, True], (seen.n, 1)))
    np.testing.assert_allclose(Gm, np.vstack([G[up], -G[lo]]) / dt, atol=1e-9)
    np.testing.assert_allclose(hm, np.concatenate([h[up], -lower[lo]]), atol=1e-9)


def test_acceleration_rows_bound_the_change_from_the_commanded_velocity(panda):
    """After commanded(v), JointAccelerationLimit's rows through QPServoLimit are
    |dq/dt - v| <= a_max dt in mink's displacement dq [rad]: G' = [I/dt; -I/dt], h' = [v + a dt; a dt - v]."""
    model, robot = panda
    cfg = _configuration(model, robot.q_home)
    dt, a_max = 0.02, 1.0  # [s], [rad/s^2]
    limit = QPServoLimit(qs.JointAccelerationLimit(a_max=a_max), "camera")
    assert limit.compute_qp_inequalities(cfg, dt).inactive  # the first rows: no previous command (QPLaw's first step)
    v = np.linspace(-1.0, 1.5, model.nv)  # [rad/s]
    limit.commanded(v)
    np.testing.assert_array_equal(limit.previous, v)
    G, h = limit.compute_qp_inequalities(cfg, dt)
    eye = np.eye(model.nv) / dt
    np.testing.assert_allclose(G, np.vstack([eye, -eye]), rtol=1e-12)
    np.testing.assert_allclose(h, np.concatenate([v + a_max * dt, a_max * dt - v]), rtol=1e-12)
    rng = np.random.default_rng(5)
    for _ in range(200):  # the rows hold exactly where |dq/dt - v| <= a_max dt
        dq = (v + rng.uniform(-2.0, 2.0, model.nv) * a_max * dt) * dt
        assert np.all(G @ dq <= h + 1e-12) == np.all(np.abs(dq / dt - v) <= a_max * dt + 1e-12)


def test_uncertain_fov_twist_bound_grows_from_the_commanded_velocity_as_in_qplaw(panda):
    """An uncertain FieldOfViewLimit's camera-twist bound through QPServoLimit is QPLaw's for the same
    previous command (not TWIST_FLOOR forever)."""
    from qpservo.qp.prediction import TWIST_FLOOR

    model, robot = panda
    cfg, _, seen = _state(model, robot, robot.q_home)
    dt, U = 0.02, qs.Uncertainty(focal=0.02)
    limit = QPServoLimit(qs.FieldOfViewLimit(CAMERA, uncertainty=U), "camera")
    limit.track(seen)
    G, h = limit.compute_qp_inequalities(cfg, dt)
    twist = slice(G.shape[0] // 2 - 6, G.shape[0] // 2)  # the last 6 upper rows: J_c dq <= vbar dt
    np.testing.assert_allclose(G[twist], robot.camera_jacobian(robot.q_home), atol=1e-12)
    np.testing.assert_allclose(h[twist] / dt, TWIST_FLOOR, rtol=1e-12)  # first step: the floor
    prev = np.r_[1.0, np.zeros(6)]  # [rad/s]
    limit.commanded(prev)
    G, h = limit.compute_qp_inequalities(cfg, dt)
    ctx = qs.StepContext(robot, robot.q_home, dt=dt, keep_visible=seen, q_dot_prev=prev)
    _, upper, _ = qs.FieldOfViewLimit(CAMERA, uncertainty=U).compute_qp_inequalities(ctx, dt)
    np.testing.assert_allclose(h[twist], upper[-6:], rtol=1e-9)
    assert h[twist][5] / dt == pytest.approx(2.0)  # 2 |omega_z| of the previous command, above the 0.5 floor


def test_a_mink_loop_with_commanded_keeps_the_acceleration_limit(panda):
    """10 solves of a posture task pulling 0.5 rad from home under JointAccelerationLimit (1 rad/s^2 at
    50 Hz): with commanded() after each solve (from rest) no command changes by more than a_max dt."""
    model, robot = panda
    dt, a_max = 0.02, 1.0
    cfg = _configuration(model, robot.q_home)
    posture = mink.PostureTask(model, cost=1.0)
    posture.set_target(robot.q_home + 0.5)
    limit = QPServoLimit(qs.JointAccelerationLimit(a_max=a_max), "camera")
    limit.commanded(np.zeros(model.nv))  # at rest
    previous, commands = np.zeros(model.nv), []
    for _ in range(10):
        v = mink.solve_ik(cfg, [posture], dt, "daqp", damping=1e-6, limits=[limit])
        limit.commanded(v)
        commands.append(np.abs(v - previous).max())
        previous = v
        cfg.integrate_inplace(v, dt)
    assert max(commands) <= a_max * dt + 1e-9
    assert np.abs(previous).max() > 0.15  # it did accelerate (10 steps of 0.02 rad/s)


def test_a_limit_that_reads_the_previous_command_refuses_to_run_without_it(panda):
    model, robot = panda
    cfg, _, seen = _state(model, robot, robot.q_home)
    dt = 0.02
    accel = QPServoLimit(qs.JointAccelerationLimit(a_max=1.0), "camera")
    accel.compute_qp_inequalities(cfg, dt)  # the first rows: a first step
    with pytest.raises(qs.InvalidValueError, match="commanded"):
        accel.compute_qp_inequalities(cfg, dt)  # would stay inactive forever
    accel.commanded(np.zeros(model.nv))
    accel.compute_qp_inequalities(cfg, dt)
    with pytest.raises(qs.InvalidValueError, match="commanded"):
        accel.compute_qp_inequalities(cfg, dt)  # the same (stale) command again
    accel.reset()
    assert accel.previous is None and accel.compute_qp_inequalities(cfg, dt).inactive
    fov = QPServoLimit(qs.FieldOfViewLimit(CAMERA, uncertainty=qs.Uncertainty(focal=0.02)), "camera")
    fov.track(seen)
    fov.compute_qp_inequalities(cfg, dt)
    with pytest.raises(qs.InvalidValueError, match="FieldOfViewLimit reads the previous command"):
        fov.compute_qp_inequalities(cfg, dt)
    for plain in (QPServoLimit(qs.JointVelocityLimit(v_max=np.ones(7)), "camera"),
                  FieldOfViewLimit(CAMERA, "camera")):  # limits that do not read it need no commanded()
        plain.track(seen)
        for _ in range(3):
            assert plain.compute_qp_inequalities(cfg, dt).G.shape[1] == model.nv
    accel.commanded(np.zeros(3))
    with pytest.raises(qs.InvalidShapeError, match="nv = 7"):
        accel.compute_qp_inequalities(cfg, dt)
    with pytest.raises(qs.InvalidShapeError, match="shape"):
        accel.commanded(np.zeros((7, 1)))
    with pytest.raises(qs.QpServoError, match="commanded"):
        accel.commanded(np.full(7, np.nan))


# -- closed loop ---------------------------------------------------------------------------------


def _pbvs_loop(model, robot, with_fov: bool, steps: int = 300, dt: float = 0.02, lam: float = 1.2):
    """Kinematic PBVS (cdMc translation + theta-u) from the panda_pbvs start (camera rotated 145 deg,
    marker off-centre); returns the worst margin of the marker corners to the image border [px], the
    final error and the final pixel error [px]."""
    wMo = _wMo(robot)
    q0 = np.clip(robot.q_home + np.array([0.581, 1.005, -0.351, 1.164, -0.057, -0.649, -2.319]),
                 robot.q_min, robot.q_max)
    cfg = _configuration(model, q0)
    task = _task("pbvs", _cMo(cfg, wMo))
    image_task = ImageFeatureTask(task, "camera", gain=lam * dt)
    posture = mink.PostureTask(model, cost=1e-3)
    posture.set_target(robot.q_home)
    fov = FieldOfViewLimit(CAMERA, "camera", margin=20.0, gain=0.5)
    limits = [mink.ConfigurationLimit(model, gain=0.5),
              mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max)))] + ([fov] if with_fov else [])
    worst = np.inf
    for _ in range(steps):
        cMo = _cMo(cfg, wMo)
        for i, (feature, _) in enumerate(_pairs("pbvs", cMo)):
            task.update(i, feature)
        corners = qs.ImagePoint(*qs.project_points(cMo, SQUARE))
        fov.track(corners)
        uv = corners.pixels(CAMERA)
        worst = min(worst, float(np.min(np.concatenate([uv[:, 0], 639 - uv[:, 0], uv[:, 1], 479 - uv[:, 1]]))))
        v = mink.solve_ik(cfg, [image_task, posture], dt, "daqp", damping=1e-4, limits=limits)
        cfg.integrate_inplace(v, dt)
    uv_goal = CAMERA.project(qs.transform_points(CDMO, SQUARE))
    final_px = np.abs(CAMERA.project(qs.transform_points(_cMo(cfg, wMo), SQUARE)) - uv_goal).max()
    return worst, float(np.linalg.norm(task.error())), float(final_px)


def test_pbvs_through_mink_keeps_the_marker_in_view_with_the_limit(panda):
    model, robot = panda
    worst_without, _, _ = _pbvs_loop(model, robot, with_fov=False)
    assert worst_without < -20.0  # the corners leave the image without the limit
    worst, error, final_px = _pbvs_loop(model, robot, with_fov=True)
    assert worst > 19.0  # kept (to first order) 20 px inside
    assert error < 5e-3 and final_px < 1.0  # and converged (6 s at lambda = 1.2 /s) [m, rad], [px]


# -- bad input -----------------------------------------------------------------------------------


def test_bad_input_names_the_bad_value(panda):
    model, robot = panda
    cfg, task, seen = _state(model, robot, robot.q_home)
    with pytest.raises(qs.InvalidValueError, match="1.5"):
        ImageFeatureTask(task, "camera", gain=1.5)
    with pytest.raises(qs.InvalidValueError, match="lm_damping"):
        ImageFeatureTask(task, "camera", lm_damping=-1.0)
    with pytest.raises(qs.InvalidValueError, match="cost"):
        ImageFeatureTask(task, "camera", cost=-2.0)
    with pytest.raises(qs.InvalidValueError, match="VisualTask"):
        ImageFeatureTask(seen, "camera")
    with pytest.raises(qs.UnknownOptionError, match="joint"):
        ImageFeatureTask(task, "camera", frame_type="joint")
    t = ImageFeatureTask(task, "camera", cost=[1.0, 2.0, 3.0])
    with pytest.raises(qs.InvalidShapeError, match="8 rows"):
        t.compute_qp_objective(cfg)
    t.cost = np.ones(8)
    assert t.compute_qp_objective(cfg).H.shape == (7, 7)
    with pytest.raises(qs.InvalidFrameError, match="panda_link7"):
        ImageFeatureTask(task, "no_such_body").compute_jacobian(cfg)
    fov = FieldOfViewLimit(CAMERA, "camera")
    with pytest.raises(qs.InvalidValueError, match="margin"):
        fov.margin = 400.0
    with pytest.raises(qs.InvalidValueError, match="gain"):
        FieldOfViewLimit(CAMERA, "camera", gain=0.0)
    fov.track(seen)
    with pytest.raises(qs.InvalidValueError, match="dt"):
        fov.compute_qp_inequalities(cfg, 0.0)
    with pytest.raises(qs.InvalidValueError, match="soft"):
        QPServoLimit(qs.FieldOfViewLimit(CAMERA, soft=True), "camera")
    with pytest.raises(qs.InvalidValueError, match="PinholeCamera"):
        FieldOfViewLimit("camera", "camera")


def test_a_mink_users_mistakes_are_named_not_servoed_on(panda):
    """A fixed frame (zero Jacobian: the servo commanded nothing), a NaN configuration (mink handed out
    NaN), a reassigned task that is no VisualTask, a frame of the wrong type, a line limit that a mink
    limit cannot feed (no rows): each raises, naming it; a frame id, as mink takes, works."""
    model, robot = panda
    cfg, task, seen = _state(model, robot, robot.q_home)
    with pytest.raises(qs.ModelError, match="'panda_link0'.*not moved by any joint"):
        ImageFeatureTask(task, "panda_link0").compute_jacobian(cfg)
    bad = _configuration(model, np.r_[0.0, np.nan, robot.q_home[2:]])
    for compute in (ImageFeatureTask(task, "camera").compute_error, ImageFeatureTask(task, "camera").compute_jacobian):
        with pytest.raises(qs.NonFiniteError, match="configuration's q must be finite"):
            compute(bad)
    t = ImageFeatureTask(task, "camera")
    with pytest.raises(qs.InvalidValueError, match="got ImagePoint: put it in a task"):
        t.visual_task = seen
    with pytest.raises(qs.InvalidFrameError, match="has a body and a camera called 'camera': pass frame_type='body'"):
        camera_jacobian(cfg, "camera", "site")
    by_id = camera_jacobian(cfg, model.body("camera").id, "body")
    np.testing.assert_array_equal(by_id, camera_jacobian(cfg, "camera", "body"))
    np.testing.assert_array_equal(ImageFeatureTask(task, model.body("camera").id).compute_jacobian(cfg),
                                  ImageFeatureTask(task, "camera").compute_jacobian(cfg))
    with pytest.raises(qs.InvalidValueError, match="lines in view.*no rows"):
        QPServoLimit(qs.LineFieldOfViewLimit(CAMERA), "camera")


def test_a_limit_that_reads_joint_positions_is_refused_where_q_is_not_the_tangent_space():
    """A free joint (nq = nv + 1): the wrapped limit was given q = 0 (a pan joint 0.1 rad from its limit
    was allowed 0.5 rad a step); a limit that reads only frames still runs."""
    xml = """<mujoco><worldbody><body name="base"><freejoint/><geom type="box" size=".1 .1 .1" mass="1"/>
      <body name="head" pos="0 0 .2"><joint name="pan" axis="0 0 1" range="-1 1"/><geom size=".03" mass=".1"/>
      <site name="cam" pos=".05 0 0" xyaxes="0 -1 0 0 0 -1"/></body></body></worldbody></mujoco>"""
    model = mujoco.MjModel.from_xml_string(xml)
    q = np.zeros(model.nq)
    q[2], q[3], q[7] = 0.3, 1.0, 0.9
    cfg = mink.Configuration(model, q)
    joints = QPServoLimit(qs.JointPositionLimit(q_min=-np.ones(model.nv), q_max=np.ones(model.nv)), "cam", "site")
    with pytest.raises(qs.InvalidValueError, match=r"reads joint positions.*nq = 8.*nv = 7.*ConfigurationLimit"):
        joints.compute_qp_inequalities(cfg, 0.02)
    speeds = QPServoLimit(qs.JointVelocityLimit(v_max=np.ones(model.nv)), "cam", "site")
    assert speeds.compute_qp_inequalities(cfg, 0.02).G.shape == (2 * model.nv, model.nv)


# -- example 07 and the README -------------------------------------------------------------------


def _example():
    spec = importlib.util.spec_from_file_location("example_07", ROOT / "examples" / "07_mink_fov.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_example_07_runs_briefly(tmp_path):
    metrics = _example().main(["--out", str(tmp_path), "--steps", "20", "--mode", "geometric"])
    without, with_fov = metrics
    assert without.steps == 20 and with_fov.steps == 20
    assert with_fov.lost_steps == 0 and with_fov.steps_violated == 0 and with_fov.worst_fov_margin_px > 19.0
    assert without.worst_fov_margin_px < with_fov.worst_fov_margin_px  # the limit is what keeps it in
    assert (tmp_path / "07_mink_fov.png").stat().st_size > 0
    assert any((tmp_path / f"07_mink_fov.{ext}").is_file() for ext in ("mp4", "gif"))


def test_example_07_collision_limit_keeps_the_camera_off_the_ball(monkeypatch):
    example = _example()

    class Args:
        mode, steps, video = "geometric", 45, False  # the closest approach is at about 0.7 s

    _, metrics, distance = example.run("with", True, Args)
    assert metrics.steps_violated == 0
    assert distance.min() > 0.015  # [m]: 2 cm kept, to the actuators' lag
    monkeypatch.setitem(example.COLLISION, "collision_detection_distance", 1e-6)  # the limit never acts
    monkeypatch.setitem(example.COLLISION, "minimum_distance_from_collisions", -1.0)
    _, _, free = example.run("without", True, Args)
    assert free.min() < 0.005  # the field-of-view detour runs the housing into the ball


def test_readme_mink_block_runs():
    text = (ROOT / "README.md").read_text()
    section = text.split("## mink", 1)[1].split("\n## ", 1)[0]
    (block,) = re.findall(r"```python\n(.*?)```", section, flags=re.S)
    ns: dict = {}
    exec(block, ns)
    assert np.linalg.norm(ns["task"].error()) < 1e-3  # converged
    assert ns["worst"] > 19.0  # [px], the corners stayed 20 px inside (to first order)
    without = block.replace("mink.VelocityLimit(model, v_max), fov]", "mink.VelocityLimit(model, v_max)]")
    assert without != block
    exec(without, ns)
    assert ns["worst"] < -50.0  # as the README says: 58 px out of the image without the limit
