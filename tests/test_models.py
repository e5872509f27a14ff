"""Shipped MJCF models: names, loading in MuJoCo and pinocchio alike, DH kinematics, composition."""

import mujoco
import numpy as np
import pytest

import qpservo as qs
from qpservo import models
from qpservo.camera import PinholeCamera
from qpservo.errors import ModelError, UnknownOptionError
from qpservo.robot import Robot

ROBOTS = ("panda", "ur5e", "pan_tilt", "panda_eye_to_hand")


def rotx(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def rotz(a):
    c, s = np.cos(a), np.sin(a)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def trans(x=0.0, y=0.0, z=0.0):
    M = np.eye(4)
    M[:3, 3] = (x, y, z)
    return M


# conventions.md, Robot data
PANDA_MDH = [  # (a_{i-1}, d_i, alpha_{i-1})
    (0, 0.333, 0), (0, 0, -np.pi / 2), (0, 0.316, np.pi / 2), (0.0825, 0, np.pi / 2),
    (-0.0825, 0.384, -np.pi / 2), (0, 0, np.pi / 2), (0.088, 0, np.pi / 2),
]
PANDA_Q_MIN = [-2.8973, -1.7628, -2.8973, -3.0718, -2.8973, -0.0175, -2.8973]
PANDA_Q_MAX = [2.8973, 1.7628, 2.8973, -0.0698, 2.8973, 3.7525, 2.8973]
PANDA_V_MAX = [2.175] * 4 + [2.61] * 3
PANDA_HOME = [0, -np.pi / 4, 0, -3 * np.pi / 4, 0, np.pi / 2, np.pi / 4]
UR5E_SDH = [  # (d_i, a_i, alpha_i)
    (0.1625, 0, np.pi / 2), (0, -0.425, 0), (0, -0.3922, 0), (0.1333, 0, np.pi / 2),
    (0.0997, 0, -np.pi / 2), (0.0996, 0, 0),
]


def panda_flange_dh(q):
    """Modified DH (Craig): T = prod RotX(alpha_{i-1}) TransX(a_{i-1}) RotZ(q_i) TransZ(d_i), flange d = 0.107."""
    T = np.eye(4)
    for (a, d, alpha), qi in zip(PANDA_MDH, q):
        T = T @ rotx(alpha) @ trans(x=a) @ rotz(qi) @ trans(z=d)
    return T @ trans(z=0.107)


def ur5e_flange_dh(q):
    """Standard DH: T = prod RotZ(q_i) TransZ(d_i) TransX(a_i) RotX(alpha_i)."""
    T = np.eye(4)
    for (d, a, alpha), qi in zip(UR5E_SDH, q):
        T = T @ rotz(qi) @ trans(z=d) @ trans(x=a) @ rotx(alpha)
    return T


def mj_model(name):
    return mujoco.MjModel.from_xml_path(str(models.path(name)))


# -- names and paths ---------------------------------------------------------------------------


def test_names_and_paths():
    names = models.names()
    for name in ROBOTS:
        assert name in names
        p = models.path(name)
        assert p.is_file() and p.suffix == ".xml" and p.parent.name == "models"
    assert qs.models.path("panda") == models.path("panda")


def test_unknown_model_name_lists_the_valid_ones():
    with pytest.raises(UnknownOptionError, match="robot_that_does_not_exist") as info:
        models.path("robot_that_does_not_exist")
    assert "panda" in str(info.value) and "ur5e" in str(info.value)


# -- MuJoCo and pinocchio read the same robot ----------------------------------------------------


@pytest.mark.parametrize("name", ROBOTS)
def test_same_joints_limits_home_in_mujoco_and_pinocchio(name):
    m = mj_model(name)
    robot = Robot.from_mjcf(models.path(name))
    mj_joints = [m.joint(i).name for i in range(m.njnt)]
    assert list(robot.joint_names) == mj_joints
    assert robot.nq == m.nq == m.nu
    np.testing.assert_array_equal(robot.q_min, m.jnt_range[:, 0])
    np.testing.assert_array_equal(robot.q_max, m.jnt_range[:, 1])
    # velocity limits: the ctrlrange of the velocity actuator of each joint
    for i in range(m.nu):
        j = m.actuator_trnid[i, 0]
        assert m.actuator_ctrllimited[i]
        assert robot.v_max[j] == pytest.approx(m.actuator_ctrlrange[i, 1])
        assert -robot.v_max[j] == pytest.approx(m.actuator_ctrlrange[i, 0])
        assert m.actuator_biasprm[i, 2] < 0  # velocity actuator: bias -kv * qdot
    np.testing.assert_array_equal(robot.q_home, m.key("home").qpos)
    assert np.all(robot.q_min <= robot.q_home) and np.all(robot.q_home <= robot.q_max)
    # every moving body is gravity compensated (velocity actuators then track without bias)
    moving = [b for b in range(1, m.nbody) if m.body_weldid[b] != 0]
    assert moving and all(m.body_gravcomp[b] == 1.0 for b in moving)


def test_panda_data_of_conventions():
    robot = Robot.from_mjcf(models.path("panda"))
    np.testing.assert_array_equal(robot.q_min, PANDA_Q_MIN)
    np.testing.assert_array_equal(robot.q_max, PANDA_Q_MAX)
    np.testing.assert_array_equal(robot.v_max, PANDA_V_MAX)
    np.testing.assert_allclose(robot.q_home, PANDA_HOME, atol=1e-15)
    np.testing.assert_allclose(robot.eMc, qs.spatial.pose(t=[0.07, 0.0, 0.03]), atol=1e-15)


def test_ur5e_data_of_conventions():
    robot = Robot.from_mjcf(models.path("ur5e"))
    np.testing.assert_allclose(robot.q_min, -2 * np.pi)
    np.testing.assert_allclose(robot.q_max, 2 * np.pi)
    np.testing.assert_allclose(robot.v_max, np.pi)


@pytest.mark.parametrize("name, camera", [
    ("panda", "camera"), ("ur5e", "camera"), ("pan_tilt", "camera"),
    ("panda_eye_to_hand", "camera"), ("panda_eye_to_hand", "fixed_camera"),
])
def test_mujoco_camera_is_the_vision_frame_turned_by_diag_1_m1_m1(name, camera):
    m = mj_model(name)
    d = mujoco.MjData(m)
    d.qpos[:] = np.random.default_rng(3).uniform(m.jnt_range[:, 0], m.jnt_range[:, 1])
    mujoco.mj_kinematics(m, d)
    mujoco.mj_camlight(m, d)
    robot = Robot.from_mjcf(models.path(name))
    M = robot.frame_pose(d.qpos.copy(), camera)
    cam = m.camera(camera).id
    np.testing.assert_allclose(d.cam_xpos[cam], M[:3, 3], atol=1e-12)
    np.testing.assert_allclose(d.cam_xmat[cam].reshape(3, 3), M[:3, :3] @ np.diag([1.0, -1.0, -1.0]),
                               atol=1e-12)
    assert m.cam_fovy[cam] == pytest.approx(PinholeCamera().fovy, abs=1e-9)


# -- forward kinematics against the DH tables ---------------------------------------------------


def random_configurations(robot, n, seed):
    rng = np.random.default_rng(seed)
    return [robot.q_home] + [rng.uniform(robot.q_min, robot.q_max) for _ in range(n)]


def test_panda_forward_kinematics_matches_modified_dh():
    robot = Robot.from_mjcf(models.path("panda"))
    for q in random_configurations(robot, 20, seed=0):
        np.testing.assert_allclose(robot.fMe(q), panda_flange_dh(q), atol=1e-12)
    # a known value: at home the flange points down, 0.5903 m above the base, 0.307 m in front
    M = robot.fMe(robot.q_home)
    np.testing.assert_allclose(M[:3, 2], [0, 0, -1], atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], [0.3069, 0.0, 0.5903], atol=1e-4)


def test_ur5e_forward_kinematics_matches_standard_dh():
    robot = Robot.from_mjcf(models.path("ur5e"))
    for q in random_configurations(robot, 20, seed=1):
        np.testing.assert_allclose(robot.fMe(q), ur5e_flange_dh(q), atol=1e-12)


def test_eye_to_hand_markers_face_the_fixed_camera_at_home():
    robot = Robot.from_mjcf(models.path("panda_eye_to_hand"))
    q = robot.q_home
    cMf = qs.spatial.inverse(robot.frame_pose(q, "fixed_camera"))
    cP = np.array([(cMf @ robot.frame_pose(q, f"marker{i}"))[:3, 3] for i in range(4)])
    pixels = PinholeCamera().project(cP)  # raises if a marker were behind the camera
    assert PinholeCamera().contains(pixels, margin=20).all()
    # the markers sit on the flange plate, in the end-effector frame
    for i, (x, y) in enumerate([(0.03, 0.03), (-0.03, 0.03), (-0.03, -0.03), (0.03, -0.03)]):
        eMm = qs.spatial.inverse(robot.fMe(q)) @ robot.frame_pose(q, f"marker{i}")
        np.testing.assert_allclose(eMm[:3, 3], [x, y, 0.0075], atol=1e-12)


# -- composing a scene: include, free targets, keyframes, default classes ------------------------


SCENE = """
<mujoco model="scene">
  <worldbody>
    <geom name="floor" type="plane" size="2 2 0.1"/>
  </worldbody>
  {first}
  {second}
  <worldbody>
    <body name="hinged_target" pos="0.6 0.3 0">
      <joint name="door" type="hinge" axis="0 0 1"/>
      <geom type="box" size="0.01 0.1 0.1" mass="1"/>
      <site name="door_handle" pos="0 0.09 0"/>
    </body>
  </worldbody>
</mujoco>
"""
BOX = '<worldbody><body name="box" pos="0.5 0 0.1"><freejoint/><geom type="box" size="0.05 0.05 0.05"/></body></worldbody>'


def test_scene_including_a_robot_keeps_only_the_robot_joints(tmp_path):
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(first=f'<include file="{models.path("panda")}"/>', second=BOX))
    m = mujoco.MjModel.from_xml_path(str(scene))
    assert m.nq == 7 + 7 + 1  # Panda, free box, door
    robot = Robot.from_mjcf(scene)
    assert robot.nq == 7 and robot.joint_names == Robot.from_mjcf(models.path("panda")).joint_names
    np.testing.assert_array_equal(robot.q_home, PANDA_HOME)  # short keyframe padded as MuJoCo does
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    np.testing.assert_array_equal(d.qpos[:7], robot.q_home)
    mujoco.mj_kinematics(m, d)
    M = robot.frame_pose(robot.q_home, "camera")
    np.testing.assert_allclose(M[:3, 3], d.xpos[m.body("camera").id], atol=1e-12)
    # the unactuated door is locked at qpos0; its site is still a frame
    np.testing.assert_allclose(robot.frame_pose(robot.q_home, "door_handle")[:3, 3], [0.6, 0.39, 0])
    assert "box" not in robot.frame_names  # free-floating bodies are not part of the robot


def test_keyframe_is_read_in_mujoco_qpos_layout(tmp_path):
    # a jointed body before the robot shifts the robot's qpos: MuJoCo then applies the robot's
    # 7-value key to the box, and so does Robot (the README asks scenes to include robots first)
    scene = tmp_path / "scene.xml"
    scene.write_text(SCENE.format(first=BOX, second=f'<include file="{models.path("panda")}"/>'))
    m = mujoco.MjModel.from_xml_path(str(scene))
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    robot = Robot.from_mjcf(scene)
    np.testing.assert_array_equal(robot.q_home, d.qpos[7:14])


def test_velocity_limits_from_default_classes(tmp_path):
    xml = """
    <mujoco>
      <default>
        <velocity ctrlrange="-1 1"/>
        <default class="fast"><velocity ctrlrange="-3 3"/></default>
      </default>
      <worldbody>
        <body name="l1"><joint name="j1" axis="0 0 1" range="-1 1"/><geom size="0.1" mass="1"/>
          <body name="flange" pos="0 0 0.2"><joint name="j2" axis="0 1 0" range="-2 2"/>
            <geom size="0.1" mass="1"/><site name="camera"/></body>
        </body>
      </worldbody>
      <actuator>
        <velocity joint="j1" kv="1"/>
        <velocity joint="j2" kv="1" class="fast"/>
      </actuator>
    </mujoco>"""
    (tmp_path / "r.xml").write_text(xml)
    robot = Robot.from_mjcf(tmp_path / "r.xml")
    np.testing.assert_array_equal(robot.v_max, [1.0, 3.0])
    np.testing.assert_array_equal(robot.q_home, [0.0, 0.0])  # no home keyframe
    m = mujoco.MjModel.from_xml_path(str(tmp_path / "r.xml"))
    np.testing.assert_array_equal(m.actuator_ctrlrange[:, 1], robot.v_max)


# -- bad files -----------------------------------------------------------------------------------


def test_missing_file_raises_model_error_with_the_path(tmp_path):
    bad = tmp_path / "nope.xml"
    with pytest.raises(ModelError, match="nope.xml"):
        Robot.from_mjcf(bad)
    with pytest.raises(ModelError, match="nope.xml"):
        models.load_mjcf(bad)


def test_invalid_xml_wrong_root_and_bad_includes(tmp_path):
    (tmp_path / "broken.xml").write_text("<mujoco><worldbody></mujoco>")
    with pytest.raises(ModelError, match="broken.xml"):
        Robot.from_mjcf(tmp_path / "broken.xml")
    (tmp_path / "urdf.xml").write_text("<robot name='r'/>")
    with pytest.raises(ModelError, match="<robot>"):
        Robot.from_mjcf(tmp_path / "urdf.xml")
    (tmp_path / "loop.xml").write_text("<mujoco><include file='loop.xml'/></mujoco>")
    with pytest.raises(ModelError, match="recursive"):
        models.load_mjcf(tmp_path / "loop.xml")
    (tmp_path / "inc.xml").write_text("<mujoco><include file='missing_part.xml'/></mujoco>")
    with pytest.raises(ModelError, match="missing_part.xml"):
        Robot.from_mjcf(tmp_path / "inc.xml")


def test_pan_tilt_and_ur5e_cameras_as_documented():
    pan_tilt = Robot.from_mjcf(models.path("pan_tilt"))
    R = np.array([[0, 0, 1], [-1, 0, 0], [0, -1, 0.0]])
    np.testing.assert_allclose(pan_tilt.eMc, qs.spatial.pose(R, [0.03, 0.0, 0.04]), atol=1e-15)
    fMc = pan_tilt.fMc(np.zeros(2))
    np.testing.assert_allclose(fMc[:3, 2], [1, 0, 0], atol=1e-15)  # optical axis = world +x
    np.testing.assert_allclose(fMc[:3, 1], [0, 0, -1], atol=1e-15)  # image Y down
    assert pan_tilt.fMc([0.0, 0.3])[2, 2] < 0  # positive tilt looks down
    ur5e = Robot.from_mjcf(models.path("ur5e"))
    np.testing.assert_allclose(ur5e.eMc, qs.spatial.pose(t=[0.07, 0.0, 0.03]), atol=1e-15)
    np.testing.assert_allclose(ur5e.fMe(ur5e.q_home)[:3, 2], [0, 0, -1], atol=1e-12)


# -- MuJoCo physics and rendering agree with the kinematic model ----------------------------------


@pytest.mark.parametrize("name", ["panda", "ur5e", "pan_tilt"])
def test_velocity_actuators_track_and_gravity_is_compensated(name):
    m = mj_model(name)
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    q0 = d.qpos.copy()
    for _ in range(250):  # 0.5 s at ctrl = 0: the arm holds its pose
        mujoco.mj_step(m, d)
    assert np.abs(d.qpos - q0).max() < 1e-6
    d.ctrl[:] = 0.3  # [rad/s]
    for _ in range(100):  # 0.2 s
        mujoco.mj_step(m, d)
    np.testing.assert_allclose(d.qvel, 0.3, atol=0.01)


def red_mask(img):
    img = img.astype(int)
    return (img[..., 0] > 60) & (img[..., 0] > 2 * np.maximum(img[..., 1], img[..., 2]))


def render_home(m, camera_name, camera):
    """RGB image (H, W, 3) of MuJoCo camera ``camera_name`` with the model at its ``home`` keyframe."""
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    with mujoco.Renderer(m, camera.height, camera.width) as renderer:
        renderer.update_scene(d, camera=camera_name)
        return renderer.render()


def test_rendered_fixed_camera_sees_each_marker_where_the_pinhole_model_projects_it():
    camera = PinholeCamera()
    img = render_home(mj_model("panda_eye_to_hand"), "fixed_camera", camera)
    robot = Robot.from_mjcf(models.path("panda_eye_to_hand"))
    cMf = qs.spatial.inverse(robot.frame_pose(robot.q_home, "fixed_camera"))
    colours = [(1, 0, 0), (0, 1, 0), (0, 0, 1), (1, 1, 0)]
    for i, colour in enumerate(colours):
        u, v = camera.project((cMf @ robot.frame_pose(robot.q_home, f"marker{i}"))[None, :3, 3])[0]
        pixel = img[int(round(v)), int(round(u))].astype(int)
        assert all((c > 150) if on else (c < 60) for c, on in zip(pixel, colour)), (i, pixel)


def test_rendered_eye_in_hand_camera_is_in_the_vision_convention(tmp_path):
    robot = Robot.from_mjcf(models.path("panda"))
    cP = np.array([0.08, -0.05, 0.4])  # right and up of the optical axis
    fP = (robot.fMc(robot.q_home) @ np.r_[cP, 1.0])[:3]
    scene = tmp_path / "scene.xml"
    scene.write_text(f"""
    <mujoco>
      <include file="{models.path('panda')}"/>
      <worldbody>
        <body name="ball" pos="{fP[0]} {fP[1]} {fP[2]}" mocap="true">
          <geom type="sphere" size="0.01" rgba="1 0 0 1" contype="0" conaffinity="0"/>
        </body>
      </worldbody>
    </mujoco>""")
    camera = PinholeCamera()
    img = render_home(mujoco.MjModel.from_xml_path(str(scene)), "camera", camera)
    u, v = camera.project(cP[None])[0]
    assert u > camera.u0 and v < camera.v0
    vs, us = np.nonzero(red_mask(img))
    assert len(us) > 300  # the ball (radius ~15 px) is in view
    # its image centre is where the pinhole model projects it (not mirrored, not flipped)
    assert abs(us.mean() - u) < 1.5 and abs(vs.mean() - v) < 1.5
