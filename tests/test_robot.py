"""Robot Jacobians against MuJoCo and finite differences; twist transforms; argument checks."""

import warnings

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
from qpservo.features import ImagePoint
from qpservo.robot import Robot
from qpservo.spatial import inverse, log6, twist_transform

CAMERA_ROBOTS = ("panda", "ur5e", "pan_tilt")


@pytest.fixture(scope="module")
def robots():
    return {name: Robot.from_mjcf(models.path(name)) for name in (*CAMERA_ROBOTS, "panda_eye_to_hand")}


def configurations(robot, n=25, seed=0):
    rng = np.random.default_rng(seed)
    return [robot.q_home] + [rng.uniform(robot.q_min, robot.q_max) for _ in range(n)]


def mujoco_local_jacobian(m, d, body):
    """Body twist Jacobian (6, nv) in the body frame from MuJoCo.

    mj_jacBody gives the world-axes velocity of the body origin (jacp) and the world angular
    velocity (jacr); rotating both by R^T gives the twist of the frame in the frame itself.
    """
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacBody(m, d, jacp, jacr, body)
    R = d.xmat[body].reshape(3, 3)
    return np.vstack([R.T @ jacp, R.T @ jacr])


@pytest.mark.parametrize("name", CAMERA_ROBOTS)
def test_camera_jacobian_equals_mujoco(robots, name):
    robot = robots[name]
    m = mujoco.MjModel.from_xml_path(str(models.path(name)))
    d = mujoco.MjData(m)
    body = m.body("camera").id
    for q in configurations(robot):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        np.testing.assert_allclose(robot.camera_jacobian(q), mujoco_local_jacobian(m, d, body), atol=1e-9)


def test_site_frame_jacobian_equals_mujoco_site_jacobian(robots):
    robot = robots["panda_eye_to_hand"]
    m = mujoco.MjModel.from_xml_path(str(models.path("panda_eye_to_hand")))
    d = mujoco.MjData(m)
    site = m.site("marker2").id
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    for q in configurations(robot, n=10, seed=5):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        mujoco.mj_jacSite(m, d, jacp, jacr, site)
        J = robot.frame_jacobian(q, "marker2", "local_world_aligned")
        np.testing.assert_allclose(J, np.vstack([jacp, jacr]), atol=1e-9)


def pose_fd_jacobian(robot, q, frame, h=1e-6):
    """Central differences of the frame pose on SE(3): column i = log6(M0^-1 M(q +- h e_i)) / 2h."""
    M0inv = inverse(robot.frame_pose(q, frame))
    J = np.zeros((6, robot.nq))
    for i in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[i] = h
        plus = log6(M0inv @ robot.frame_pose(q + dq, frame))
        minus = log6(M0inv @ robot.frame_pose(q - dq, frame))
        J[:, i] = (plus - minus) / (2 * h)
    return J


@pytest.mark.parametrize("name", CAMERA_ROBOTS)
def test_camera_jacobian_equals_finite_differences_of_the_pose(robots, name):
    robot = robots[name]
    for q in configurations(robot, n=8, seed=2):
        np.testing.assert_allclose(robot.camera_jacobian(q), pose_fd_jacobian(robot, q, "camera"),
                                   atol=1e-7)


def test_world_jacobian_is_fVe_eJe_and_camera_jacobian_is_cVe_eJe(robots):
    robot = robots["panda"]
    for q in configurations(robot, n=5, seed=3):
        eJe = robot.eJe(q)
        np.testing.assert_allclose(robot.frame_jacobian(q, "flange", "local"), eJe, atol=1e-14)
        np.testing.assert_allclose(robot.frame_jacobian(q, "flange", "world"), robot.fVe(q) @ eJe,
                                   atol=1e-12)
        np.testing.assert_allclose(robot.camera_jacobian(q), robot.cVe @ eJe, atol=1e-12)
    np.testing.assert_allclose(robot.cVe, twist_transform(inverse(robot.eMc)))


def test_hand_eye_transform_is_constant_and_matches_poses(robots):
    for name in CAMERA_ROBOTS:
        robot = robots[name]
        for q in configurations(robot, n=3, seed=4):
            np.testing.assert_allclose(inverse(robot.fMe(q)) @ robot.fMc(q), robot.eMc, atol=1e-12)


def world_points_in_front(robot, q, n=4, depth=0.6, seed=0):
    rng = np.random.default_rng(seed)
    cP = np.column_stack([rng.uniform(-0.15, 0.15, (n, 2)), depth + rng.uniform(-0.1, 0.1, n)])
    fMc = robot.fMc(q)
    return (fMc[:3, :3] @ cP.T).T + fMc[:3, 3]


def image_points(cMf, fP):
    cP = (cMf[:3, :3] @ fP.T).T + cMf[:3, 3]
    return ImagePoint.from_points(cP)


@pytest.mark.parametrize("name", CAMERA_ROBOTS)
def test_eye_in_hand_feature_jacobian_by_finite_differences(robots, name):
    robot = robots[name]
    rng = np.random.default_rng(6)
    h = 1e-6
    for q in configurations(robot, n=4, seed=7):
        fP = world_points_in_front(robot, q)
        L = image_points(inverse(robot.fMc(q)), fP).interaction_matrix()
        J = robot.eye_in_hand_jacobian(L, q)
        assert J.shape == (8, robot.nq)
        dq = rng.normal(size=robot.nq)
        s_plus = image_points(inverse(robot.fMc(q + h * dq)), fP).value
        s_minus = image_points(inverse(robot.fMc(q - h * dq)), fP).value
        np.testing.assert_allclose(J @ dq, (s_plus - s_minus) / (2 * h), atol=1e-6)


def test_eye_to_hand_feature_jacobian_by_finite_differences(robots):
    robot = robots["panda_eye_to_hand"]
    rng = np.random.default_rng(8)
    h = 1e-6
    for _ in range(6):  # near home, where the markers face the fixed camera
        q = robot.q_home + rng.uniform(-0.2, 0.2, robot.nq)
        fMc = robot.frame_pose(q, "fixed_camera")  # fixed: independent of q
        np.testing.assert_allclose(robot.frame_jacobian(q, "fixed_camera"), 0.0)
        cMf = inverse(fMc)

        def markers(qq, cMf=cMf):
            fP = np.array([robot.frame_pose(qq, f"marker{i}")[:3, 3] for i in range(4)])
            return image_points(cMf, fP)

        L = markers(q).interaction_matrix()
        J = robot.eye_to_hand_jacobian(L, q, fMc)
        dq = rng.normal(size=robot.nq)
        fd = (markers(q + h * dq).value - markers(q - h * dq).value) / (2 * h)
        np.testing.assert_allclose(J @ dq, fd, atol=1e-6)
        cVf, fVe, eJe = robot.cVf(fMc), robot.fVe(q), robot.eJe(q)
        np.testing.assert_allclose(J, -L @ cVf @ fVe @ eJe, atol=1e-12)


def test_frame_pose_of_markers_matches_mujoco(robots):
    robot = robots["panda_eye_to_hand"]
    m = mujoco.MjModel.from_xml_path(str(models.path("panda_eye_to_hand")))
    d = mujoco.MjData(m)
    for q in configurations(robot, n=5, seed=10):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        for i in range(4):
            M = robot.frame_pose(q, f"marker{i}")
            np.testing.assert_allclose(M[:3, 3], d.site_xpos[m.site(f"marker{i}").id], atol=1e-12)
            np.testing.assert_allclose(M[:3, :3], d.site_xmat[m.site(f"marker{i}").id].reshape(3, 3),
                                       atol=1e-12)


# -- arguments and errors ------------------------------------------------------------------------


def test_unknown_frame_lists_valid_frames(robots):
    robot = robots["panda"]
    for call in (
        lambda: robot.frame_pose(robot.q_home, "gripper"),
        lambda: robot.frame_jacobian(robot.q_home, "gripper"),
        lambda: Robot.from_mjcf(models.path("panda"), camera_frame="gripper"),
        lambda: Robot.from_mjcf(models.path("panda"), end_effector_frame="gripper"),
    ):
        with pytest.raises(InvalidFrameError, match="'gripper'") as info:
            call()
        assert "flange" in str(info.value) and "camera" in str(info.value)
        assert info.value.valid == robot.frame_names


def test_q_of_wrong_size_or_not_finite(robots):
    robot = robots["panda"]
    for method in (robot.camera_jacobian, robot.eJe, robot.fMe, robot.fMc, robot.fVe):
        with pytest.raises(InvalidShapeError, match=r"\(7,\).*\(6,\)"):
            method(np.zeros(6))
        with pytest.raises(InvalidShapeError, match=r"\(1, 7\)"):
            method(np.zeros((1, 7)))
        with pytest.raises(NonFiniteError, match="nan"):
            method(np.r_[np.nan, np.zeros(6)])
    with pytest.raises(InvalidShapeError, match="L"):
        robot.eye_in_hand_jacobian(np.zeros((8, 5)), robot.q_home)
    with pytest.raises(InvalidShapeError, match="fMc"):
        robot.eye_to_hand_jacobian(np.zeros((8, 6)), robot.q_home, np.eye(3))


def test_checked_camera_jacobian_is_the_same_and_the_step_still_refuses_bad_q(robots):
    """A step's context checks q once and asks a Robot for its Jacobian without a second check: the
    same matrix, and a NaN or a wrong size still stops the step with the context's error."""
    import qpservo as qs

    robot = robots["panda"]
    for q in configurations(robot, n=5):
        assert np.array_equal(robot.camera_jacobian(q, checked=True), robot.camera_jacobian(q))
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    points = qs.ImagePoint.from_points(np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5]]))
    task = qs.VisualTask()
    task.add(points, points)
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(camera)])
    with pytest.raises(NonFiniteError, match="finite"):
        law.step(task, robot, np.r_[np.nan, robot.q_home[1:]])
    with pytest.raises(InvalidShapeError, match=r"\(7,\)"):
        law.step(task, robot, np.zeros(6))


def test_unknown_jacobian_reference(robots):
    robot = robots["panda"]
    with pytest.raises(UnknownOptionError, match="'body'.*local, world, local_world_aligned"):
        robot.frame_jacobian(robot.q_home, "flange", reference="body")


def test_camera_not_on_the_end_effector_or_absent():
    robot = Robot.from_mjcf(models.path("panda_eye_to_hand"), camera_frame="fixed_camera")
    with pytest.raises(ModelError, match="fixed_camera.*not rigidly attached"):
        _ = robot.eMc
    assert robot.camera_jacobian(robot.q_home) == pytest.approx(np.zeros((6, 7)))
    bare = Robot.from_mjcf(models.path("panda"), camera_frame=None)
    with pytest.raises(ModelError, match="camera_frame=None"):
        bare.camera_jacobian(bare.q_home)
    with pytest.raises(ModelError, match="camera_frame=None"):
        _ = bare.cVe


def test_bad_model_path():
    with pytest.raises(ModelError, match="no_such_robot.xml"):
        Robot.from_mjcf("/nonexistent/dir/no_such_robot.xml")


BASE = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1"><joint name="j1" axis="0 0 1" range="-1 1"/><geom size="0.1" mass="1"/>
      <body name="flange" pos="0 0 0.2"><site name="camera"/></body>
    </body>
  </worldbody>
  <actuator>{actuator}</actuator>
</mujoco>"""


@pytest.mark.parametrize("actuator, message", [
    ('<velocity joint="j1" kv="1" ctrlrange="0.5 1"/>', "lo < 0 < hi.*0.5"),
    ('<velocity joint="j_missing" kv="1" ctrlrange="-1 1"/>', "j_missing"),
])
def test_inconsistent_actuators(tmp_path, actuator, message):
    (tmp_path / "r.xml").write_text(BASE.format(actuator=actuator))
    with pytest.raises(ModelError, match=message):
        Robot.from_mjcf(tmp_path / "r.xml")


def test_joint_without_velocity_actuator_has_no_velocity_limit(tmp_path):
    (tmp_path / "r.xml").write_text(BASE.format(actuator='<motor joint="j1"/>'))
    robot = Robot.from_mjcf(tmp_path / "r.xml")
    assert robot.v_max.tolist() == [np.inf]
    assert robot.nq == 1 and robot.q_min.tolist() == [-1.0]


def test_limits_are_read_only(robots):
    robot = robots["panda"]
    with pytest.raises(ValueError):
        robot.q_min[0] = 0.0


def test_frames_are_fixed_at_construction(robots):
    """camera_frame / end_effector_frame / camera_fixed cannot be reassigned: the frame ids, eMc/cVe and
    camera_fixed derive from them (an assignment used to move fMc but leave camera_jacobian, eJe and
    eMc on the old frames)."""
    robot = robots["panda_eye_to_hand"]
    q = robot.q_home
    J, eMc = robot.camera_jacobian(q), robot.eMc
    for attr, value in (("camera_frame", "fixed_camera"), ("end_effector_frame", "marker0")):
        with pytest.raises(AttributeError, match=rf"from_mjcf\(path, {attr}={value!r}\)"):
            setattr(robot, attr, value)
    with pytest.raises(AttributeError, match="got True: it follows from camera_frame"):
        robot.camera_fixed = True  # no from_mjcf argument sets it
    assert (robot.camera_frame, robot.end_effector_frame, robot.camera_fixed) == ("camera", "flange", False)
    np.testing.assert_array_equal(robot.camera_jacobian(q), J)
    np.testing.assert_array_equal(robot.eMc, eMc)
    # the way to another camera: a new Robot, every derived quantity bound to it
    fixed = Robot.from_mjcf(models.path("panda_eye_to_hand"), camera_frame="fixed_camera")
    np.testing.assert_array_equal(fixed.camera_jacobian(q), fixed.frame_jacobian(q, "fixed_camera"))
    assert fixed.camera_fixed


def test_q_of_complex_numbers_or_strings_is_refused(robots):
    robot = robots["panda"]
    q = robot.q_home
    law = qs.QPLaw(limits=[qs.JointVelocityLimit(robot)])
    task = qs.VisualTask()
    task.add(ImagePoint(0.1, 0.0, 1.0), ImagePoint(0.0, 0.0, 1.0))
    for bad in (q + 0j, (q + 1e-3j).tolist(), ["a"] * 7, [str(v) for v in q], np.array([1j] * 7, dtype=object),
                [[0.0]] * 6 + [[0.0, 1.0]], q > 0, [True] * 7):
        for method in (robot.camera_jacobian, robot.eJe, robot.fMe, lambda q_: robot.frame_pose(q_, "flange"),
                       lambda q_: law.step(task, robot, q_)):  # the law's step too (it cast to float)
            with warnings.catch_warnings():
                warnings.simplefilter("error")  # no ComplexWarning on the way
                with pytest.raises(InvalidValueError, match=r"q (\[rad\] )?must hold real numbers"):
                    method(bad)
    # real numbers of any numeric dtype are still accepted
    for good in (q.tolist(), q.astype(np.float32), np.zeros(7, dtype=int), np.array(q, dtype=object)):
        np.testing.assert_allclose(robot.fMe(good), robot.fMe(np.asarray(good, dtype=float)))


@pytest.mark.parametrize("actuator, defaults", [
    ('<velocity name="drive" joint="j1" kv="1" gear="2" ctrlrange="-2 2"/>', ""),
    ('<velocity name="drive" joint="j1" kv="1" class="geared" ctrlrange="-2 2"/>',
     '<default><default class="geared"><general gear="2"/></default></default>'),
])
def test_velocity_actuator_with_a_gear_is_refused(tmp_path, actuator, defaults):
    """MuJoCo's joint tracks ctrl / gear (ctrl = 2 settles at 1 rad/s): v_max read from the ctrlrange
    and the simulator's ctrl = q_dot would both be off by the gear."""
    xml = BASE.format(actuator=actuator).replace("<worldbody>", defaults + "<worldbody>")
    (tmp_path / "r.xml").write_text(xml)
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "r.xml"))
    assert m.actuator_gear[0, 0] == 2.0
    with pytest.raises(ModelError, match="velocity actuator 'drive' of joint 'j1'.*gear 2"):
        Robot.from_mjcf(tmp_path / "r.xml")
    (tmp_path / "r.xml").write_text(BASE.format(actuator=actuator.replace('gear="2"', 'gear="1"')
                                                .replace(' class="geared"', "")))
    assert Robot.from_mjcf(tmp_path / "r.xml").v_max.tolist() == [2.0]
    (tmp_path / "r.xml").write_text(BASE.format(actuator='<motor joint="j1" gear="50"/>'))  # torque: no v_max
    assert Robot.from_mjcf(tmp_path / "r.xml").v_max.tolist() == [np.inf]


def test_a_rotation_pinocchio_misreads_is_refused(tmp_path, monkeypatch):
    """The last guard: without the pose rewrite, pinocchio builds a non-rotation from an axisangle with a
    non-unit axis (|R^T R - I| = 11.9); from_mjcf refuses it instead of returning wrong poses."""
    xml = BASE.format(actuator="").replace('<body name="flange" pos="0 0 0.2">',
                                           '<body name="flange" pos="0 0 0.2" axisangle="1 2 3 0.7">')
    (tmp_path / "r.xml").write_text(xml)
    R = Robot.from_mjcf(tmp_path / "r.xml").frame_pose([0.0], "flange")[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-14)
    monkeypatch.setattr(models, "explicit_poses", lambda *args, **kwargs: None)
    with pytest.raises(ModelError, match="not a rigid motion.*'flange.*11.9"):
        Robot.from_mjcf(tmp_path / "r.xml")


# -- bodies with several joints ------------------------------------------------------------------------

SEVERAL = """
<mujoco>
  <compiler angle="radian"/>
  <option gravity="0 0 0" timestep="0.002" integrator="implicitfast"/>
  <default><joint armature="0.01"/><default class="wrist"><joint range="-2 2"/></default></default>
  <worldbody>
    <body name="base" pos="0 0 0.1">
      <joint name="lift" type="slide" axis="0 0 1" range="-0.2 0.3" ref="0.05"/>
      <geom type="box" size="0.05 0.05 0.05" mass="2"/>
      <body name="wrist" pos="0 0 0.2" euler="0.2 0 0" childclass="wrist">
        <joint name="yaw" axis="0 0 1" ref="0.3"/>
        <joint name="pitch" axis="0 1 0" range="-1.5 1.5" pos="0 0 0.02" ref="-0.2"/>
        <joint name="roll" axis="1 0 0"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0 0 0.3" mass="1"/>
        <body name="flange" pos="0 0 0.3">
          <joint name="tip" axis="0 1 0" range="-1 1"/>
          <geom type="sphere" size="0.03" mass="0.5"/>
          <site name="camera" pos="0.05 0 0.02" euler="0 0.3 0"/>
        </body>
      </body>
    </body>
  </worldbody>
  <actuator>{actuators}</actuator>
  <keyframe><key name="home" qpos="0.01 0.4 -0.3 0.2 0.1"/></keyframe>
</mujoco>"""


def _several(tmp_path, driven):
    file = tmp_path / "several.xml"
    file.write_text(SEVERAL.format(actuators="".join(
        f'<velocity joint="{j}" kv="5" ctrlrange="-1 1"/>' for j in driven)))
    return file


def mujoco_site_jacobian(m, d, site):
    """Site twist Jacobian (6, nv) in the site frame from MuJoCo."""
    jacp, jacr = np.zeros((3, m.nv)), np.zeros((3, m.nv))
    mujoco.mj_jacSite(m, d, jacp, jacr, site)
    R = d.site_xmat[site].reshape(3, 3)
    return np.vstack([R.T @ jacp, R.T @ jacr])


def _site_pose(m, d, name):
    i = m.site(name).id
    return qs.spatial.pose(d.site_xmat[i].reshape(3, 3), d.site_xpos[i])


def test_a_body_with_several_joints_moves_as_in_mujoco(tmp_path):
    """A body with three hinges (the first two with a ``ref``; default classes through a childclass)
    between a slide and a hinge: the robot's joints are MuJoCo's, in its order, with its limits and
    home key, and every frame pose and the camera Jacobian equal MuJoCo's at random configurations
    (pinocchio's composite joint, which it makes of such a body, was off by the first joint's ref:
    0.3 m/rad), the Jacobian also the finite differences of the pose."""
    file = _several(tmp_path, ("lift", "yaw", "pitch", "roll", "tip"))
    robot = Robot.from_mjcf(file, camera_frame="camera")
    m = mujoco.MjModel.from_xml_path(str(file))
    d = mujoco.MjData(m)
    assert robot.joint_names == tuple(m.joint(i).name for i in range(m.njnt))
    np.testing.assert_array_equal(robot.q_min, m.jnt_range[:, 0])
    np.testing.assert_array_equal(robot.q_home, m.key("home").qpos)
    np.testing.assert_array_equal(robot.v_max, np.ones(5))
    assert set(robot.frame_names) == {"world", "base", "wrist", "flange", "camera"}
    site = m.site("camera").id
    for q in configurations(robot, n=10, seed=4):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        mujoco.mj_comPos(m, d)
        for body in ("base", "wrist", "flange"):
            i = m.body(body).id
            np.testing.assert_allclose(robot.frame_pose(q, body), qs.spatial.pose(d.xmat[i].reshape(3, 3), d.xpos[i]),
                                       atol=1e-12, err_msg=body)
        np.testing.assert_allclose(robot.fMc(q), _site_pose(m, d, "camera"), atol=1e-12)
        np.testing.assert_allclose(robot.camera_jacobian(q), mujoco_site_jacobian(m, d, site), atol=1e-9)
        np.testing.assert_allclose(robot.camera_jacobian(q), pose_fd_jacobian(robot, q, "camera"), atol=1e-6)


@pytest.mark.parametrize("driven", [("lift", "tip"), ("lift", "pitch", "tip"), ("yaw", "roll")])
def test_unactuated_joints_of_a_body_with_several_are_locked_at_qpos0(tmp_path, driven):
    """Any of a body's joints may be unactuated (all, some, or the robot's only joints elsewhere): each is
    locked at MuJoCo's qpos0 (its ref), and the camera pose is MuJoCo's there."""
    file = _several(tmp_path, driven)
    robot = Robot.from_mjcf(file, camera_frame="camera")
    assert robot.joint_names == driven
    m = mujoco.MjModel.from_xml_path(str(file))
    d = mujoco.MjData(m)
    columns = [m.joint(j).qposadr[0] for j in driven]
    for q in configurations(robot, n=5, seed=5):
        d.qpos[:] = m.qpos0
        d.qpos[columns] = q
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(robot.fMc(q), _site_pose(m, d, "camera"), atol=1e-12)


def test_a_body_with_several_joints_servoes_in_mujoco(tmp_path):
    """Behaviour in MuJoCo physics (velocity actuators): 4 world points seen from the simulated camera
    site, the QP law with joint position and velocity limits on the five-joint model: the image error
    falls by 50x, every command is finite and within the velocity box."""
    from qpservo.sim.loop import Actuation
    from qpservo.sim.scene import Scene

    file = _several(tmp_path, ("lift", "yaw", "pitch", "roll", "tip"))
    robot = Robot.from_mjcf(file, camera_frame="camera")
    scene = Scene(file)
    act = Actuation(scene, robot.joint_names)
    q_goal = np.array([0.05, 0.3, -0.4, 0.2, 0.3])
    cP_goal = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    wP = cP_goal @ robot.fMc(q_goal)[:3, :3].T + robot.fMc(q_goal)[:3, 3]
    desired = ImagePoint.from_points(cP_goal)
    law = qs.QPLaw(gain=2.0, dt=0.02, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot)])
    act.set_q(q_goal + np.array([-0.05, 0.15, 0.1, -0.1, 0.1]))
    scene.forward()
    errors = []
    for _ in range(150):
        cMw = inverse(scene.site_pose("camera"))  # the simulator's camera, not the model's
        task = qs.VisualTask()
        task.add(ImagePoint.from_points(wP @ cMw[:3, :3].T + cMw[:3, 3]), desired)
        step = law.step(task, robot, act.q())
        assert np.all(np.isfinite(step.q_dot)) and np.all(np.abs(step.q_dot) <= robot.v_max + 1e-9)
        errors.append(np.abs(step.context.error).max())
        for _ in range(10):  # 10 physics steps of 2 ms per control period
            act.apply(step.q_dot, scene.model.opt.timestep)
            mujoco.mj_step(scene.model, scene.data)
    scene.close()
    assert errors[-1] < errors[0] / 50


# -- MuJoCo <camera> elements as camera frames ----------------------------------------------------------

CAMERAS = """
<mujoco>
  <compiler angle="radian"/>
  <default><default class="cams"><camera euler="0.1 -0.2 0.3" pos="0.01 0.02 0.03"/></default></default>
  <worldbody>
    <camera name="overhead" pos="0.5 0 1.5" xyaxes="0 -1 0 1 0 0.4"/>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-2 2"/>
      <geom type="capsule" size="0.03" fromto="0 0 0 0 0 0.3" mass="1"/>
      <body name="l2" pos="0 0 0.3">
        <joint name="j2" axis="0 1 0" range="-1.5 1.5"/>
        <geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0" mass="0.5"/>
        <body name="flange" pos="0.3 0 0">
          <joint name="j3" axis="1 0 0" range="-2 2"/>
          <geom type="sphere" size="0.03" mass="0.2"/>
          <camera name="wrist" pos="0.05 0.02 0.04" xyaxes="0 -1 0 0.6 0 0.8"/>
          <camera name="classed" class="cams"/>
          <camera name="follower" mode="targetbody" target="l1"/>
          <camera name="j3" pos="0 0.03 0" zaxis="1 0 0"/>
        </body>
      </body>
    </body>
    <body name="box" pos="1 0 0.2"><freejoint/><geom type="box" size="0.05 0.05 0.05"/>
      <camera name="on_box" pos="0 0 0.1"/>
    </body>
  </worldbody>
  <actuator>
    <velocity joint="j1" kv="5"/><velocity joint="j2" kv="5"/><velocity joint="j3" kv="5"/>
  </actuator>
</mujoco>"""


def test_a_mujoco_camera_is_a_camera_frame_in_the_vision_convention(tmp_path):
    """``camera_frame`` may name a MuJoCo <camera> (posed by xyaxes, or by its default class's euler and
    pos; in a link, or fixed in the world): its pose is the simulator's camera in the vision convention
    (MuJoCo's cam_xmat turned by pi about X) at random configurations, and its Jacobian the finite
    differences of that pose."""
    from qpservo.sim.scene import Scene

    file = tmp_path / "cameras.xml"
    file.write_text(CAMERAS)
    scene = Scene(file)
    for name in ("wrist", "classed", "overhead", "j3"):  # (j3: also a joint's name, MuJoCo's namespaces apart)
        robot = Robot.from_mjcf(file, camera_frame=name)
        assert robot.camera_fixed == (name == "overhead")
        for q in configurations(robot, n=6, seed=7):
            scene.data.qpos[:3] = q
            scene.forward()
            np.testing.assert_allclose(robot.fMc(q), scene.camera_pose(name), atol=1e-12, err_msg=name)
            if name != "overhead":
                np.testing.assert_allclose(robot.camera_jacobian(q), pose_fd_jacobian(robot, q, name), atol=1e-6)
    scene.close()


def test_a_camera_that_tracks_a_target_or_rides_a_free_body_is_no_frame_and_the_error_says_why(tmp_path):
    file = tmp_path / "cameras.xml"
    file.write_text(CAMERAS)
    with pytest.raises(InvalidFrameError, match=r"'follower' not found \(given as camera_frame: the camera's mode is 'targetbody'"):
        Robot.from_mjcf(file, camera_frame="follower")
    with pytest.raises(InvalidFrameError, match=r"'on_box' not found \(given as camera_frame: the camera is on the free-floating body box, which the simulator"):
        Robot.from_mjcf(file, camera_frame="on_box")
    frames = Robot.from_mjcf(file, camera_frame="wrist").frame_names
    assert "follower" not in frames and "on_box" not in frames and "box" not in frames


NAMED_ALIKE = """
<mujoco>
  <compiler angle="radian"/>
  <worldbody>
    <body name="l1" pos="0 0 0.1">
      <joint name="j1" axis="0 0 1" range="-2 2"/>
      <geom type="sphere" size="0.05" mass="1"/>
      <body name="cam" pos="0.2 0 0.1" euler="0.3 0.2 0.1">{camera}</body>
      {site}
    </body>
  </worldbody>
  <actuator><velocity joint="j1" kv="5" ctrlrange="-1 1"/></actuator>
</mujoco>"""


@pytest.mark.parametrize("camera, site, error", [
    ('<camera name="cam" quat="0 1 0 0"/>', "", None),  # the shipped models' pattern: the body is the camera's frame
    ('<camera name="cam"/>', "", r"not the frame of the body 'cam' it is in: they differ by 0 m and 180 deg"),
    ('<camera name="cam" quat="0 1 0 0" pos="0 0.01 0"/>', "", r"differ by 0.01 m"),
    ('<camera name="eye" pos="0.01 0 0" xyaxes="0 1 0 -1 0 0"/><site name="eye" pos="0.01 0 0" xyaxes="0 1 0 1 0 0"/>',
     "", None),  # a site beside the camera, its vision frame
    ('<camera name="eye" xyaxes="0 1 0 -1 0 0"/>', '<site name="eye"/>', r"named like a body or site in another body"),
])
def test_a_camera_named_like_a_body_or_site_must_be_its_frame(tmp_path, camera, site, error):
    """A body (or site) and a <camera> of one name: the kinematics take the body's frame, MuJoCo renders
    from the camera. A camera posed otherwise than that frame turned by pi about X was taken silently
    (a 90 deg turn between the model's pixels and the rendered ones); it is refused as the camera
    frame, saying by how much (the model loads with another one)."""
    file = tmp_path / "alike.xml"
    file.write_text(NAMED_ALIKE.format(camera=camera, site=site))
    name = "eye" if "eye" in camera else "cam"
    if error is not None:
        with pytest.raises(ModelError, match=error):
            Robot.from_mjcf(file, camera_frame=name)
        assert Robot.from_mjcf(file, camera_frame=None).nq == 1  # refused where it is the camera frame only
        return
    from qpservo.sim.scene import Scene

    robot, scene = Robot.from_mjcf(file, camera_frame=name), Scene(file)
    m, d = scene.model, scene.data
    for q in ([0.0], [0.7]):
        d.qpos[:] = q
        scene.forward()
        i = m.camera(name).id
        rendered = np.eye(4)
        rendered[:3, :3], rendered[:3, 3] = d.cam_xmat[i].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0]), d.cam_xpos[i]
        np.testing.assert_allclose(robot.fMc(np.array(q)), rendered, atol=1e-12)
    scene.close()


def test_the_end_effector_is_the_flange_else_the_camera_and_a_missing_frame_names_its_argument(tmp_path):
    """A robot of one's own without a 'flange' loaded with its camera only: e is the camera frame (it
    raised "frame 'flange' not found", an argument never given). A frame given that is not there
    names the argument."""
    file = tmp_path / "alike.xml"
    file.write_text(NAMED_ALIKE.format(camera='<camera name="cam" quat="0 1 0 0"/>', site=""))
    robot = Robot.from_mjcf(file, camera_frame="cam")
    assert robot.end_effector_frame == "cam"
    np.testing.assert_allclose(robot.cVe, np.eye(6), atol=1e-15)
    assert Robot.from_mjcf(file, camera_frame=None).end_effector_frame == "cam"  # the last frame
    assert Robot.from_mjcf(models.path("panda")).end_effector_frame == "flange"
    with pytest.raises(InvalidFrameError, match=r"frame 'tool' not found \(given as end_effector_frame\)"):
        Robot.from_mjcf(file, camera_frame="cam", end_effector_frame="tool")
    with pytest.raises(InvalidFrameError, match=r"frame 'lens' not found \(given as camera_frame\)"):
        Robot.from_mjcf(file, camera_frame="lens")


def test_an_unnamed_camera_is_no_frame_and_a_tracking_camera_named_like_its_body_is_refused(tmp_path):
    """An unnamed <camera> took the loader down (its name None matched the unnamed bodies: "camera None
    is not the frame of the body None"); a tracking camera named like the body it is in passed the
    frame check (the kinematics would take the fixed body while MuJoCo renders from the turning camera)."""
    file = tmp_path / "alike.xml"
    file.write_text(NAMED_ALIKE.format(camera='<camera name="cam" quat="0 1 0 0"/><camera/>', site="<body/>"))
    assert Robot.from_mjcf(file, camera_frame="cam").camera_frame == "cam"
    file.write_text(NAMED_ALIKE.format(camera='<camera name="cam" quat="0 1 0 0" mode="track"/>', site=""))
    with pytest.raises(ModelError, match=r"camera 'cam' .* tracks a target \(mode='track'\) and is named like a body"):
        Robot.from_mjcf(file, camera_frame="cam")
    assert Robot.from_mjcf(file, camera_frame="l1").camera_frame == "l1"  # another camera frame: loads


def test_a_mocap_body_is_the_simulators_not_a_robot_frame(tmp_path):
    """A mocap body (posed through data.mocap_pos) was a fixed frame of the robot at its MJCF pose: a camera
    on it was taken as fixed where the simulator moves it. Like a free-floating body it is no robot frame
    now, and an error says why; a model with no joint left is refused."""
    file = tmp_path / "mocap.xml"
    file.write_text(NAMED_ALIKE.format(camera='<camera name="cam" quat="0 1 0 0"/>', site="").replace(
        "</worldbody>", '<body name="rig" mocap="true" pos="1 0 1"><camera name="watcher" quat="0 1 0 0"/>'
                        '</body></worldbody>'))
    robot = Robot.from_mjcf(file, camera_frame="cam")
    assert "rig" not in robot.frame_names and "watcher" not in robot.frame_names
    with pytest.raises(InvalidFrameError, match=r"'watcher' not found \(given as camera_frame: the camera is on the "
                                                r"mocap body rig, which the simulator moves, not the robot\)"):
        Robot.from_mjcf(file, camera_frame="watcher")
    with pytest.raises(ModelError, match=r"has no joint for a robot"):
        Robot.from_mjcf(models.path("scenes/free_camera"), camera_frame=None)
