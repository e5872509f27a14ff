"""Image-mode measurements (MuJoCo rendering + OpenCV) agree with the true projection."""

import numpy as np
import pytest

from qpservo import vision
from qpservo.errors import InvalidShapeError, InvalidValueError, ModelError, UnknownOptionError
from qpservo.sim.measurement import GeometricMeasurement, ImageMeasurement, Sensor, make_measurement
from qpservo.sim.scene import Scene
from qpservo.spatial import pose_from_theta_u

#: rotation by pi about the world x axis (not a camera-frame conversion: the mocap body ``camera`` of
#: models/scenes/free_camera.xml already is the vision camera frame, +Z forward)
ROT_X_PI = np.diag([1.0, -1.0, -1.0])


def _place(kind, camera_tu=(0.1, 0.2, 0.3), camera_t=(0.02, -0.01, 0.0), depth=0.6):
    scene = Scene(f"free_camera_{kind}")
    wMc = pose_from_theta_u(camera_t, camera_tu)
    wMc[:3, :3] = ROT_X_PI @ wMc[:3, :3]  # the camera's +Z looks down the world's -z
    scene.set_mocap_pose("camera", wMc)
    scene.set_mocap_pose("target", pose_from_theta_u([0.0, 0.0, -depth], [np.pi, 0.0, 0.0]))
    scene.forward()
    return scene, scene.camera_intrinsics()


@pytest.mark.parametrize("pose", [((0.1, 0.2, 0.3), 0.6), ((0.05, -0.05, -1.0), 0.7), ((0.0, 0.0, 0.0), 0.8)])
def test_four_points_image_within_a_pixel_of_geometric(pose):
    scene, cam = _place("four_points", camera_tu=pose[0], depth=pose[1])
    g = GeometricMeasurement(scene, "four_points", cam).measure()
    i = ImageMeasurement(scene, "four_points", cam).measure()
    assert g.all_found and i.all_found
    assert np.max(np.linalg.norm(g.uv - i.uv, axis=1)) < 1.0


@pytest.mark.parametrize("pose", [((0.1, 0.2, 0.3), 0.6), ((-0.1, 0.1, -0.8), 0.5)])
def test_marker_pose_within_millimetres(pose):
    scene, cam = _place("aruco", camera_tu=pose[0], depth=pose[1])
    g = GeometricMeasurement(scene, "aruco", cam).measure()
    i = ImageMeasurement(scene, "aruco", cam).measure()
    assert i.cMo is not None
    assert np.linalg.norm(g.cMo[:3, 3] - i.cMo[:3, 3]) < 3e-3  # [m]
    dR = g.cMo[:3, :3].T @ i.cMo[:3, :3]
    assert np.degrees(np.arccos(np.clip((np.trace(dR) - 1) / 2, -1, 1))) < 1.0
    assert np.max(np.linalg.norm(g.uv - i.uv, axis=1)) < 1.0


def test_marker_detected_in_every_view_of_the_panda_scene():
    """Random marker poses in front of the Panda's camera (floor behind, as in the PBVS scenarios):
    0.2-0.5 m, tilted up to 60 deg, any roll, fully inside the image. OpenCV's default grouping of
    nearby candidates (minMarkerDistanceRate 0.125) lost 5 % of these views (qpservo.vision.markers)."""
    from qpservo import models
    from qpservo.robot import Robot
    from qpservo.sim.loop import Actuation

    scene = Scene("panda_aruco")
    robot = Robot.from_mjcf(models.path("panda"), camera_frame="camera")
    Actuation(scene, robot.joint_names).set_q(robot.q_home)
    scene.forward()
    cam = scene.camera_intrinsics("camera")
    geo = GeometricMeasurement(scene, "aruco", cam)
    wMc = scene.camera_pose("camera")
    rng = np.random.default_rng(0)
    seen, n = [], 0
    while n < 40:
        Z, tilt, a = rng.uniform(0.2, 0.5), np.radians(rng.uniform(0, 60)), rng.uniform(0, 2 * np.pi)
        cMo = pose_from_theta_u([0, 0, 0], [tilt * np.cos(a), tilt * np.sin(a), 0])
        cMo = cMo @ pose_from_theta_u([0, 0, 0], [0, 0, rng.uniform(-np.pi, np.pi)])
        cMo[:3, 3] = np.array([rng.uniform(-0.35, 0.35), rng.uniform(-0.28, 0.28), 1.0]) * Z
        uv, _, inside = geo.project(cMo)
        wMo = wMc @ cMo
        if not np.all(inside) or np.min([uv.min(), (cam.width - uv[:, 0]).min(), (cam.height - uv[:, 1]).min()]) < 5:
            continue
        if np.min(geo.oP @ wMo[2, :3] + wMo[2, 3]) < 0.01:  # under the floor
            continue
        scene.set_mocap_pose("target", wMo)
        scene.forward()
        n += 1
        c = vision.detect_marker(scene.render("camera", cam.width, cam.height))
        seen.append(c is not None)
        if c is not None:
            assert np.max(np.linalg.norm(c + 0.5 - uv, axis=1)) < 1.5
    assert all(seen), f"missed {seen.count(False)} of {len(seen)} views"


def test_square_corners_and_lines_agree():
    scene, cam = _place("square")
    g = GeometricMeasurement(scene, "square", cam).measure()
    i = ImageMeasurement(scene, "square", cam).measure()
    assert np.max(np.linalg.norm(g.uv - i.uv, axis=1)) < 1.0
    xy = lambda uv: np.column_stack([(uv[:, 0] - cam.u0) / cam.px, (uv[:, 1] - cam.v0) / cam.py])  # noqa: E731
    lg, li = vision.lines_from_corners(xy(g.uv)), vision.lines_from_corners(xy(i.uv))
    assert np.allclose(lg, li, atol=3e-3)


def test_disc_ellipse_moments_agree():
    scene, cam = _place("disc")
    g = GeometricMeasurement(scene, "disc", cam).measure()
    i = ImageMeasurement(scene, "disc", cam).measure()
    assert np.allclose(g.ellipse[:2], i.ellipse[:2], atol=1.0 / cam.px)  # centre within a pixel
    assert np.allclose(g.ellipse[2:], i.ellipse[2:], rtol=0.03, atol=2e-5)


def test_sensor_latency_noise_and_drops():
    scene, cam = _place("four_points")
    geo = GeometricMeasurement(scene, "four_points", cam)
    clean = geo.measure().uv
    late = Sensor(geo, latency_frames=2)
    frames = [late.read().frame for _ in range(5)]
    assert frames == [0, 0, 0, 1, 2]
    noisy = Sensor(geo, noise_px=0.5, seed=1).read().uv
    assert 0.05 < np.std(noisy - clean) < 1.5
    dropping = Sensor(geo, drop_rate=0.5, seed=3)
    stale = [dropping.read().stale for _ in range(40)]
    assert 5 < sum(stale) < 35


def test_bad_inputs_raise():
    scene, cam = _place("four_points")
    with pytest.raises(UnknownOptionError, match="xray"):
        make_measurement("xray", scene, "four_points", cam)
    with pytest.raises(UnknownOptionError, match="triangle"):
        GeometricMeasurement(scene, "triangle", cam)
    with pytest.raises(InvalidValueError, match="-1"):
        Sensor(GeometricMeasurement(scene, "four_points", cam), noise_px=-1)
    with pytest.raises(InvalidValueError, match="1.5"):
        Sensor(GeometricMeasurement(scene, "four_points", cam), drop_rate=1.5)
    with pytest.raises(InvalidValueError, match="0.5"):
        Sensor(GeometricMeasurement(scene, "four_points", cam), latency_frames=0.5)
    with pytest.raises(ModelError, match="no_such_scene"):
        Scene("no_such_scene")
    with pytest.raises(InvalidShapeError, match="(480, 640)"):
        vision.colour_blobs(np.zeros((480, 640), np.uint8))
    with pytest.raises(UnknownOptionError, match="purple"):
        vision.colour_blobs(np.zeros((4, 4, 3), np.uint8), colours=("purple",))
    with pytest.raises(UnknownOptionError, match="DICT_9X9"):
        vision.detect_marker(np.zeros((4, 4, 3), np.uint8), dictionary="DICT_9X9")
    with pytest.raises(InvalidValueError, match="empty"):
        vision.ellipse_moments(np.zeros((cam.height, cam.width), bool), cam)
    assert vision.detect_marker(np.full((64, 64, 3), 255, np.uint8)) is None


@pytest.mark.parametrize("kind", ["square", "disc"])
def test_a_region_cut_by_the_image_border_is_not_measured(kind):
    """The square's left edge (the disc's rim) at u = 10, 0, -10, -30 px: inside, the image measurement
    agrees with the geometric one; once the border cuts the region it is not measured (its corners
    there were the border's, at u = 0; the disc's n20 was 31 % off)."""
    scene = Scene(f"free_camera_{kind}")
    try:
        camera = scene.camera_intrinsics()
        geometric = GeometricMeasurement(scene, kind, camera)
        scene.set_mocap_pose("camera", np.eye(4))
        half, Z = (0.08 if kind == "square" else 0.06), 0.5
        for left in (10.0, 0.0, -10.0, -30.0):
            cMo = np.eye(4)
            cMo[:3, 3] = [(left - camera.u0) / camera.px * Z + half, 0.0, Z]
            scene.set_mocap_pose("target", cMo)
            scene.forward()
            seen = ImageMeasurement(scene, kind, camera).measure()  # (a new one: no corner order kept)
            truth = geometric.measure()
            measured = seen.found.any() if kind == "square" else seen.ellipse is not None
            assert measured == (left > 0.0)
            if measured and kind == "square":
                np.testing.assert_allclose(seen.uv, truth.uv, atol=1.0)
    finally:
        scene.close()


def test_a_disc_cut_by_the_image_border_gives_its_centre_or_is_missing():
    """The red disc's centre at u = 10 ... 0.5 px: the border cuts it, and the circle fitted to its
    outline gives the centre within 0.5 px (its centroid was up to 7 px off); centre outside the image:
    missing, as in the geometric measurement."""
    scene = Scene("free_camera_four_points")
    try:
        camera = scene.camera_intrinsics()
        image, geometric = ImageMeasurement(scene, "four_points", camera), GeometricMeasurement(scene, "four_points", camera)
        scene.set_mocap_pose("camera", np.eye(4))
        for u_red in (10.0, 5.0, 2.0, 0.5, -3.0, -10.0):
            cMo = np.eye(4)
            cMo[:3, 3] = [(u_red - camera.u0) / camera.px * 0.5 + 0.1, 0.0, 0.5]
            scene.set_mocap_pose("target", cMo)
            scene.forward()
            seen, truth = image.measure(), geometric.measure()
            assert seen.found[0] == truth.found[0] == (u_red > 0)
            if u_red > 0:
                np.testing.assert_allclose(seen.uv[0], truth.uv[0], atol=0.5)
    finally:
        scene.close()


def test_a_stripe_nearer_to_a_row_than_the_row_fit_can_measure_is_not_found():
    """A horizontal stripe inside the image: every row's run middle is its centre column, which the
    row-by-row fit read as a vertical line (90 deg off). It is not measured; a steep stripe is."""
    import cv2

    from qpservo.vision.line import floor_line

    flat = np.full((480, 640, 3), 255, np.uint8)
    cv2.line(flat, (100, 240), (540, 240), (0, 0, 0), 14)
    assert floor_line(flat) is None
    steep = np.full((480, 640, 3), 255, np.uint8)
    cv2.line(steep, (300, 470), (360, 10), (0, 0, 0), 14)
    ends = floor_line(steep)
    assert ends is not None
    direction = ends[1] - ends[0]
    assert abs(np.degrees(np.arctan2(direction[0], -direction[1])) - np.degrees(np.arctan2(60, 460))) < 1.0


def test_degenerate_corners_are_refused_with_a_clear_error():
    from qpservo.camera import PinholeCamera
    from qpservo.vision.line import line_parameters
    from qpservo.vision.lines import lines_from_corners

    square = np.array([[0.1, 0.1], [0.2, 0.1], [0.2, 0.2], [0.1, 0.2]])
    with pytest.raises(InvalidValueError, match="corners 1 and 2 coincide"):
        lines_from_corners(np.array([[0.1, 0.1], [0.2, 0.1], [0.2, 0.1], [0.1, 0.2]]))
    assert np.isfinite(lines_from_corners(square)).all()
    with pytest.raises(InvalidShapeError):
        line_parameters(np.array([[1.0, 2.0], [3.0, 4.0], [5.0, 6.0]]), PinholeCamera())  # used only 2 before
    with pytest.raises(InvalidValueError, match="coincide"):
        line_parameters(np.array([[300.0, 200.0], [300.0, 200.0]]), PinholeCamera())  # (nan, nan) before
    oP = np.array([[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]])
    with pytest.raises(InvalidValueError, match="no marker pose"):
        vision.marker_pose(np.full((4, 2), [300.0, 200.0]), oP, PinholeCamera())  # a NaN pose before
