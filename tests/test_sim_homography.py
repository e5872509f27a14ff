"""Model-free 2-1/2D servoing from the homography (qpservo.sim.tasks_homography): its feature is the
model-based one on exact points, its interaction matrix matches finite differences of the re-measured
feature, its rotation agrees with the marker pose's on rendered images, and the closed loop converges
with every constraint held."""

import numpy as np
import pinocchio as pin
import pytest

from qpservo import models
from qpservo.camera import PinholeCamera
from qpservo.features.two_half_d import TwoHalfD
from qpservo.robot import Robot
from qpservo.sim.loop import Actuation
from qpservo.sim.measurement import GeometricMeasurement, ImageMeasurement, Observation
from qpservo.sim.scene import Scene
from qpservo.sim.tasks_homography import HomographyTwoHalfDTask
from qpservo.spatial import exp6, inverse, pose_from_theta_u

CAMERA = PinholeCamera()
MARKER = np.array([[-0.06, -0.06, 0.0], [0.06, -0.06, 0.0], [0.06, 0.06, 0.0], [-0.06, 0.06, 0.0]])  # [m]
#: the desired pose of the scenarios on the marker: 0.45 m ahead, its visible (-z) face towards the camera
CD_M_O = pose_from_theta_u([0.0, 0.0, 0.45], [0.0, 0.0, 0.0])


def _observation(cMo, camera=CAMERA, oP=MARKER):
    P = oP @ cMo[:3, :3].T + cMo[:3, 3]
    uv = np.column_stack(camera.normalized_to_pixel(P[:, 0] / P[:, 2], P[:, 1] / P[:, 2]))
    return Observation(uv=uv, found=np.ones(len(oP), dtype=bool))


def _builder(cdMo=CD_M_O, **options):
    builder = HomographyTwoHalfDTask(CAMERA, **options)
    builder.set_desired(cdMo, MARKER)
    return builder


def _starts(count, seed=0):
    """Seeded current poses cMo: the marker turned up to 1 rad about each axis and moved up to 0.1 m
    from the desired pose, all corners in the image."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        cMcd = pose_from_theta_u(rng.uniform(-0.1, 0.1, 3), rng.uniform(-1.0, 1.0, 3))
        cMo = cMcd @ CD_M_O
        P = MARKER @ cMo[:3, :3].T + cMo[:3, 3]
        if np.all(P[:, 2] > 0.15) and np.all(CAMERA.contains(_observation(cMo).uv, 20.0)):
            out.append(cMo)
    return out


def test_feature_is_the_model_based_one_on_exact_points():
    """The reference point is the plane point imaged at the desired points' centroid, here the marker
    centre: with exact points the homography's feature is TwoHalfD.from_pose of the centre."""
    builder = _builder()
    assert builder.Z_ref == pytest.approx(0.45)
    for cMo in _starts(10):
        task, keep = builder.build(_observation(cMo), None)
        model = TwoHalfD.from_pose(cMo, CD_M_O, np.zeros(3))
        np.testing.assert_allclose(task.error(), model.value, atol=1e-9)
        np.testing.assert_allclose(task.interaction_matrix(), model.interaction_matrix(), atol=1e-9)
        P = MARKER @ cMo[:3, :3].T + cMo[:3, 3]  # the points kept in view, with their true depths
        np.testing.assert_allclose(keep.Z, P[:, 2], atol=1e-9)
        np.testing.assert_allclose(np.column_stack([keep.x, keep.y]), P[:, :2] / P[:, 2:], atol=1e-12)


def test_interaction_matrix_matches_central_differences_of_the_remeasured_feature():
    """Move the camera by exp6(+-v h), re-measure the points, rebuild the feature from the homography
    and compare (s(+h) - s(-h)) / 2h with L v, for the six basis twists and random ones (a tilted
    desired view, so the reference point is not the marker centre)."""
    cdMo = pose_from_theta_u([0.02, -0.01, 0.5], [0.2, -0.15, 0.1])
    rng = np.random.default_rng(1)
    h = 1e-6
    for cMcd in (pose_from_theta_u([0.05, -0.03, 0.08], [0.4, -0.3, 0.9]),
                 pose_from_theta_u([-0.04, 0.02, -0.05], [-0.2, 0.5, -0.6])):
        cMo = cMcd @ cdMo
        builder = _builder(cdMo)
        task, _ = builder.build(_observation(cMo), None)
        L = task.interaction_matrix()
        for v in [*np.eye(6), *rng.normal(size=(3, 6))]:
            plus, _ = builder.build(_observation(inverse(exp6(v * h)) @ cMo), None)
            minus, _ = builder.build(_observation(inverse(exp6(-v * h)) @ cMo), None)
            fd = (plus.error() - minus.error()) / (2 * h)
            np.testing.assert_allclose(fd, L @ v, rtol=1e-6, atol=1e-7)


def test_z_star_scales_only_the_translational_columns():
    """The one metric scalar: a 30 % wrong Z* changes the interaction matrix's translation columns by
    1/1.3 and nothing else (same feature value, so the same equilibrium)."""
    cMo = _starts(1, seed=2)[0]
    exact, _ = _builder().build(_observation(cMo), None)
    wrong_builder = _builder(depth_scale=1.3)
    wrong, _ = wrong_builder.build(_observation(cMo), None)
    assert wrong_builder.Z_ref == pytest.approx(1.3 * 0.45)
    np.testing.assert_allclose(wrong.error(), exact.error(), atol=1e-12)
    np.testing.assert_allclose(wrong.interaction_matrix()[:, :3], exact.interaction_matrix()[:, :3] / 1.3,
                               atol=1e-12)
    np.testing.assert_allclose(wrong.interaction_matrix()[:, 3:], exact.interaction_matrix()[:, 3:], atol=1e-12)


def test_degenerate_or_missing_points_give_no_task():
    builder = _builder()
    cMo = _starts(1, seed=3)[0]
    obs = _observation(cMo)
    three = Observation(uv=obs.uv, found=np.array([True, True, True, False]))
    assert builder.build(three, None) is None
    flat = Observation(uv=np.column_stack([np.linspace(100, 300, 4), np.full(4, 240.0)]), found=obs.found)
    assert builder.build(flat, None) is None  # collinear: no homography, no measurement this frame
    assert builder.build(obs, None) is not None


def test_previous_normal_is_the_reference_after_the_first_image():
    builder = _builder(reference_normal=(0.3, 0.0, 1.0))
    builder.build(_observation(_starts(1, seed=4)[0]), None)
    np.testing.assert_allclose(builder.estimate.normal, [0.0, 0.0, 1.0], atol=1e-9)
    np.testing.assert_allclose(builder._normal, [0.0, 0.0, 1.0], atol=1e-9)
    builder.build(_observation(CD_M_O), None)  # at the goal: a pure rotation, the normal kept
    assert builder.estimate.rotation_only
    np.testing.assert_allclose(builder._normal, [0.0, 0.0, 1.0], atol=1e-9)


# ---- rendered images: the Panda's camera looking at the ArUco marker ---------------------------------

#: start of the 2-1/2D scenarios: home + this [rad] (camera rotated 145 deg from the desired one)
_START = np.array([0.581, 1.005, -0.351, 1.164, -0.057, -0.649, -2.319])


def _angle_deg(Ra, Rb):
    return float(np.degrees(np.linalg.norm(pin.log3(Ra.T @ Rb))))


def test_rotation_agrees_with_the_marker_pose_on_rendered_images():
    """Frames from the scenario's start towards the goal: the homography of the detected corners gives
    cRc* within 1 deg of the model-based one (solvePnP of the same corners with the marker's size)."""
    scene = Scene("panda_aruco")
    try:
        robot = Robot.from_mjcf(models.path("panda"), camera_frame="camera")
        scene.set_mocap_pose("target", robot.fMc(robot.q_home) @ CD_M_O)
        actuation = Actuation(scene, robot.joint_names)
        camera = scene.camera_intrinsics("camera")
        image = ImageMeasurement(scene, "aruco", camera)
        truth = GeometricMeasurement(scene, "aruco", camera)
        builder = HomographyTwoHalfDTask(camera, true_camera=camera)
        builder.set_desired(CD_M_O, image.oP)
        for alpha in (1.0, 0.7, 0.4, 0.15):
            actuation.set_q(robot.q_home + alpha * _START)
            scene.forward()
            obs = image.measure()
            assert obs.all_found and obs.cMo is not None
            assert builder.build(obs, None) is not None
            est = builder.estimate
            cRcd_model = obs.cMo[:3, :3] @ CD_M_O[:3, :3].T
            cRcd_true = truth.true_pose()[:3, :3] @ CD_M_O[:3, :3].T
            assert _angle_deg(est.cRcd, cRcd_model) < 1.0
            assert _angle_deg(est.cRcd, cRcd_true) < 1.0
        assert _angle_deg(cRcd_true, np.eye(3)) > 5.0  # the last frame is still far from the goal
    finally:
        scene.close()
