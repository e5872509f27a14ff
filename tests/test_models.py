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


# -- joint limits, orientations and <frame> as MuJoCo compiles them --------------------------------

ARM = """<mujoco><compiler {compiler}/>{defaults}
<worldbody>
 <body name="l1" pos="0 0 0.1" {l1}><joint name="j1" {j1}/><geom type="capsule" size="0.02" fromto="0 0 0 0.3 0 0"/>
  <body name="l2" pos="0.3 0 0"><joint name="j2" {j2}/><geom type="capsule" size="0.02" fromto="0 0 0 0.2 0 0"/>
   <body name="flange" pos="0.2 0 0"><body name="camera" pos="0 0 0.03"/></body></body></body></worldbody>
<actuator><velocity joint="j1" kv="10" ctrllimited="true" ctrlrange="-1 1"/>
 <velocity joint="j2" kv="10" ctrllimited="true" ctrlrange="-1 1"/></actuator>
</mujoco>"""

LIMIT_CASES = {
    "ref shifts nothing": dict(j1='axis="0 0 1" range="-1 1" ref="0.5"', j2='axis="0 1 0" range="-0.5 0.5" ref="-0.2"'),
    "limited false, own and from a class": dict(
        defaults='<default><default class="free_spin"><joint limited="false"/></default></default>',
        j1='axis="0 0 1" range="-1 1" limited="false"', j2='class="free_spin" axis="0 1 0" range="-0.5 0.5"'),
    "range and limited through the childclass chain": dict(
        defaults='<default><default class="arm"><joint range="-2 2"/><default class="wide"><joint limited="false"/>'
                 '</default></default></default>',
        l1='childclass="arm"', j1='axis="0 0 1"', j2='class="wide" axis="0 1 0" range="-3 3"'),
    "degrees: hinge converted, slide not, ref too": dict(
        compiler='angle="degree"', j1='axis="0 0 1" range="-90 45" ref="10"', j2='type="slide" axis="1 0 0" range="-0.1 0.2"'),
    "default compiler angle is degree": dict(compiler="", j1='axis="0 0 1" range="-30 60"', j2='axis="0 1 0" range="-45 45"'),
    "autolimits false, limited explicit": dict(
        compiler='angle="radian" autolimits="false"', j1='axis="0 0 1" range="-1 1" limited="true"',
        j2='axis="0 1 0" range="-1 1" limited="false"'),
    "limited true from the main class": dict(
        compiler='angle="radian" autolimits="false"', defaults='<default><joint limited="true"/></default>',
        j1='axis="0 0 1" range="-1 1"', j2='axis="0 1 0" range="-0.4 0.3"'),
    "no range, empty range": dict(j1='axis="0 0 1"', j2='axis="0 1 0" range="0 0"'),
}


def arm_xml(compiler='angle="radian"', defaults="", l1="", j1="", j2=""):
    return ARM.format(compiler=compiler, defaults=defaults, l1=l1, j1=j1, j2=j2)


@pytest.mark.parametrize("case", list(LIMIT_CASES))
def test_joint_limits_are_mujocos(tmp_path, case):
    """q_min/q_max are MuJoCo's jnt_range where jnt_limited, +-inf elsewhere (pinocchio's limits are
    shifted by -ref and ignore limited="false"); q is MuJoCo's qpos (same poses)."""
    file = tmp_path / "arm.xml"
    file.write_text(arm_xml(**LIMIT_CASES[case]))
    m = mujoco.MjModel.from_xml_path(str(file))
    d = mujoco.MjData(m)
    robot = Robot.from_mjcf(file)
    limited = m.jnt_limited.astype(bool)
    np.testing.assert_allclose(robot.q_min, np.where(limited, m.jnt_range[:, 0], -np.inf), rtol=1e-15, atol=0)
    np.testing.assert_allclose(robot.q_max, np.where(limited, m.jnt_range[:, 1], np.inf), rtol=1e-15, atol=0)
    np.testing.assert_array_equal(robot.model.lowerPositionLimit, robot.q_min)  # the pinocchio model agrees
    np.testing.assert_array_equal(robot.model.upperPositionLimit, robot.q_max)
    for q in ([0.0, 0.0], [0.4, -0.05], [-1.2, 0.15]):
        d.qpos[:] = q
        mujoco.mj_kinematics(m, d)
        np.testing.assert_allclose(robot.fMc(q)[:3, 3], d.xpos[m.body("camera").id], atol=1e-12)


@pytest.mark.parametrize("joints, message", [
    (dict(j1='axis="0 0 1" limited="true"'), "j1.*lo < hi"),
    (dict(compiler='angle="radian" autolimits="false"', j1='axis="0 0 1" range="-1 1"'), "j1.*autolimits"),
    (dict(j1='axis="0 0 1" range="-1 1" limited="yes"'), "j1.*limited='yes'"),
    (dict(j1='axis="0 0 1" range="-1 a"'), "j1.*range='-1 a' must be 2 numbers"),
    (dict(j1='axis="0 0 1" range="0 1 2"'), "j1.*range='0 1 2' must be 2 numbers"),
])
def test_joint_limits_mujoco_refuses_are_refused(tmp_path, joints, message):
    file = tmp_path / "arm.xml"
    file.write_text(arm_xml(**{"j2": 'axis="0 1 0"', **joints}))
    with pytest.raises(ValueError):
        mujoco.MjModel.from_xml_path(str(file))
    with pytest.raises(ModelError, match=message):
        Robot.from_mjcf(file)


ORIENTED = """<mujoco><compiler {compiler}/>
<default><default class="tool"><site pos="0.01 -0.02 0.005" {site_default}/></default></default>
<worldbody>
<body name="l1" pos="0.1 0.2 0.3" {spec}><joint name="j1" axis="0.3 0 1" pos="0.05 0 0" range="-1 1"/>
 <geom type="sphere" size="0.02" {spec}/><inertial pos="0 0 0.01" mass="1" diaginertia="0.01 0.02 0.03" {spec}/>
 <body name="flange" pos="0.3 0 0.1" {spec}><joint name="j2" type="slide" axis="1 1 0" range="-0.1 0.1"/>
  <geom type="box" size="0.02 0.01 0.01" pos="0 0.01 0" {spec}/>
  <site name="tip" pos="0.01 0.02 0.03" {spec}/><site name="tool" class="tool"/>
  <site name="rod" type="capsule" size="0.005" fromto="0.01 0.02 0.03 0.05 -0.01 0.1"/>
  <body name="camera" pos="0 0 0.03" {spec}/></body></body></worldbody>
<actuator><velocity joint="j1" kv="1" ctrlrange="-1 1"/><velocity joint="j2" kv="1" ctrlrange="-1 1"/></actuator></mujoco>"""

SPECS = ['quat="0.9 0.1 0.3 -0.2"', 'euler="0.3 -0.5 1.1"', 'axisangle="1 2 3 0.7"', 'xyaxes="1 1 0 -1 1 0.3"',
         'zaxis="0.2 0.5 1"']
COMPILERS = ['angle="radian"', 'angle="radian" eulerseq="zyx"', 'angle="degree"', 'angle="radian" eulerseq="XYZ"',
             'angle="radian" eulerseq="zXy"']


def mujoco_pose(d, kind, i):
    xpos, xmat = (d.xpos, d.xmat) if kind == "body" else (d.site_xpos, d.site_xmat)
    return qs.spatial.pose(xmat[i].reshape(3, 3), xpos[i])


@pytest.mark.parametrize("compiler", COMPILERS)
@pytest.mark.parametrize("spec", SPECS)
def test_every_orientation_specifier_reads_as_mujoco(tmp_path, compiler, spec):
    """Bodies and sites oriented by each MJCF specifier (on bodies, geoms, inertials and sites), with
    each angle unit and euler sequence (intrinsic, extrinsic, mixed), a site posed by its default class
    and a site given by fromto: frame_pose equals MuJoCo's xpos/xmat after mj_forward."""
    if "degree" in compiler:
        spec = spec.replace("0.3 -0.5 1.1", "17 -29 63").replace("1 2 3 0.7", "1 2 3 40")
    site_default = spec.replace("0.9 0.1 0.3 -0.2", "0.2 -0.7 0.1 0.4")
    file = tmp_path / "oriented.xml"
    file.write_text(ORIENTED.format(compiler=compiler, spec=spec, site_default=site_default))
    m = mujoco.MjModel.from_xml_path(str(file))
    d = mujoco.MjData(m)
    robot = Robot.from_mjcf(file)
    for q in ([0.3, 0.05], [-0.8, -0.07]):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        for kind, names in (("body", ("l1", "flange", "camera")), ("site", ("tip", "tool", "rod"))):
            for name in names:
                i = mujoco.mj_name2id(m, getattr(mujoco.mjtObj, f"mjOBJ_{kind.upper()}"), name)
                np.testing.assert_allclose(robot.frame_pose(q, name), mujoco_pose(d, kind, i), atol=1e-12,
                                           err_msg=f"{name} ({spec}, {compiler})")


def test_orientation_mujoco_refuses_is_refused(tmp_path):
    for spec, message in (('axisangle="0 0 0 1"', "axisangle axis is too small"),
                          ('quat="1 0 0 0" euler="0 0 1"', "multiple orientation specifiers")):
        file = tmp_path / "bad.xml"
        file.write_text(ORIENTED.format(compiler='angle="radian"', spec=spec, site_default=""))
        with pytest.raises(ValueError):
            mujoco.MjModel.from_xml_path(str(file))
        with pytest.raises(ModelError, match=message):
            Robot.from_mjcf(file)


FRAMED = """<mujoco><compiler angle="radian"/>
<default><default class="arm"><joint axis="1 0 0" range="-0.7 0.9"/><site pos="0 0 0.05"/></default></default>
<worldbody>
 <frame pos="0 0 0.1" euler="0 0 0.3">
  <body name="l1"><geom type="sphere" size="0.02"/>
   <frame pos="0 0.1 0" zaxis="1 0 0"><joint name="j1" pos="0 0 0.02" axis="0 1 1" range="-1 1"/></frame>
   <frame pos="0.3 0 0.1" quat="0.8 0.6 0 0" childclass="arm">
    <frame pos="0 0.05 0" axisangle="0 1 1 0.4">
     <body name="l2"><joint name="j2"/><geom type="capsule" size="0.01" fromto="0 0 0 0.1 0 0"/><site name="s2"/>
      <body name="flange" pos="0.1 0 0"><body name="camera" pos="0 0 0.03"/></body>
     </body>
    </frame>
    <site name="s1" quat="0 0 0 1"/>
   </frame>
  </body>
 </frame>
</worldbody>
<actuator><velocity joint="j1" kv="1" ctrlrange="-1 1"/><velocity joint="j2" kv="1" ctrlrange="-1 1"/></actuator>
</mujoco>"""


def test_frame_elements_are_composed_as_mujoco_does(tmp_path):
    """<frame> (at the world and in bodies, nested, with a childclass, around a joint): pinocchio drops
    what is inside; the reader composes each frame into its children. Joints (order, limits from the
    frame's childclass) and every body and site pose equal MuJoCo's."""
    file = tmp_path / "framed.xml"
    file.write_text(FRAMED)
    m = mujoco.MjModel.from_xml_path(str(file))
    d = mujoco.MjData(m)
    robot = Robot.from_mjcf(file)
    assert robot.joint_names == tuple(m.joint(i).name for i in range(m.njnt))
    np.testing.assert_array_equal(robot.q_min, m.jnt_range[:, 0])
    np.testing.assert_array_equal(robot.q_max, m.jnt_range[:, 1])
    bodies = [m.body(i).name for i in range(1, m.nbody)]
    sites = [m.site(i).name for i in range(m.nsite)]
    rng = np.random.default_rng(3)
    for q in [np.zeros(2)] + [rng.uniform(robot.q_min, robot.q_max) for _ in range(4)]:
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        for kind, names in (("body", bodies), ("site", sites)):
            for i, name in enumerate(names, start=1 if kind == "body" else 0):
                np.testing.assert_allclose(robot.frame_pose(q, name), mujoco_pose(d, kind, i), atol=1e-12,
                                           err_msg=name)


# -- the mobile base reads its actuators and pan limits as Robot does ---------------------------------


def mobile_variant(tmp_path, *replacements):
    text = models.path("mobile_base").read_text()
    for old, new in replacements:
        assert old in text
        text = text.replace(old, new)
    file = tmp_path / "mobile.xml"
    file.write_text(text)
    return file


def test_mobile_base_actuators_and_pan_limits_as_mujoco_reads_them(tmp_path):
    from qpservo.mobile import MobileRobot

    wheels = ('<velocity name="left_wheel" joint="left_wheel" kv="2" ctrlrange="-10 10" forcerange="-4 4"/>\n'
              '    <velocity name="right_wheel" joint="right_wheel" kv="2" ctrlrange="-10 10" forcerange="-4 4"/>')
    classed = ('<velocity name="left_wheel" joint="left_wheel" class="wheel"/>\n'
               '    <velocity name="right_wheel" joint="right_wheel" class="wheel"/>')
    wheel_class = '<default class="wheel"><velocity kv="2" ctrlrange="-8 8" forcerange="-4 4"/></default>\n  </default>'
    pan = '<joint name="pan" type="hinge" axis="0 0 1" range="-1.5 1.5" armature="0.01"/>'
    # the wheels' ctrlrange from a default class (was: "need <velocity> actuators with a ctrlrange")
    file = mobile_variant(tmp_path, (wheels, classed), ("</default>\n  </default>", "</default>\n  " + wheel_class))
    robot = MobileRobot.from_mjcf(file)
    assert robot.wheel_speed_max == 8.0
    np.testing.assert_allclose(robot.v_max[:2], [8 * 0.05, 2 * 8 * 0.05 / 0.26])
    # a wheel gear: MuJoCo's wheel turns at ctrl / 2, the loop sends the wheel speed as ctrl
    file = mobile_variant(tmp_path, ('joint="right_wheel" kv="2"', 'joint="right_wheel" kv="2" gear="2"'))
    with pytest.raises(ModelError, match="'right_wheel'.*gear 2"):
        MobileRobot.from_mjcf(file)
    # the pan range is MuJoCo's (pinocchio shifts it by -ref, ignores limited="false")
    for joint in (pan.replace('range=', 'ref="0.4" range='), pan.replace('range=', 'limited="false" range=')):
        file = mobile_variant(tmp_path, (pan, joint))
        m = mujoco.MjModel.from_xml_path(str(file))
        robot = MobileRobot.from_mjcf(file)
        j = m.joint("pan").id
        lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-np.inf, np.inf)
        assert (robot.q_min[2], robot.q_max[2]) == (lo, hi)
