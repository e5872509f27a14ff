"""Review of the simulator's scene and measurements: the pan-tilt target above the floor, ray casting
through planes, the geometric disc outside the image, pixel noise on the ellipse, and the hand-eye /
extrinsics error in the occlusion rows."""

from __future__ import annotations

import numpy as np
import pytest

from qpservo.qp import StepContext
from qpservo.qp.limits.occlusion import OcclusionLimit
from qpservo.sim.config import SensorConfig, matrix
from qpservo.sim.controllers import HandEyeError
from qpservo.sim.loop import Actuation
from qpservo.sim.measurement import CONTOUR_POINTS, Sensor, ellipse_pixels, make_measurement
from qpservo.sim.scenarios import make_controller, prepare, run_trial, scenario
from qpservo.sim.scene import Scene


def _at(setup, q):
    Actuation(setup.scene, setup.robot.joint_names).set_q(q)
    setup.scene.forward()


def test_pan_tilt_target_is_above_the_floor_and_image_mode_tracks_it():
    """The target was 1.2 m along the optical axis of the home tilt (0.3 rad down): 0.09-0.28 m under
    the floor, the render showed the floor only and image mode lost it at step 0 (every step of the
    run lost). Now the camera tilts 0.2 rad up: the plate stays over 0.1 m above the floor along the
    whole Lissajous curve, the rendered discs are the projected points, and image mode tracks it with
    the feedforward as geometric mode does."""
    sc = scenario("pan_tilt_tracking")
    setup = prepare(sc)
    try:
        corners = np.array([[x, y, 0.0] for x in (-0.15, 0.15) for y in (-0.15, 0.15)])  # the plate's
        for t in np.linspace(0.0, sc.target.motion.period, 41):
            wMo = sc.target.motion(t, setup.wMo)
            assert (corners @ wMo[:3, :3].T + wMo[:3, 3])[:, 2].min() > 0.1
        _at(setup, setup.q0)
        geometric = setup.truth.measure()
        image = make_measurement("image", setup.scene, sc.kind, setup.camera, sc.camera_name).measure()
        assert geometric.all_found and image.all_found
        np.testing.assert_allclose(image.uv, geometric.uv, atol=0.5)
        np.testing.assert_allclose(geometric.uv, setup.uv_desired, atol=1e-9)  # the start is the goal
    finally:
        setup.scene.close()
    base = sc.replace(mode="image", law="classic", steps=100)
    _, plain = run_trial(base)
    _, ff = run_trial(base.replace(feedforward=True))
    for m in (plain, ff):
        assert m.lost_steps == 0 and m.fov_violations == 0
    assert ff.tracking_error_px < 0.5 * plain.tracking_error_px


PLANE = """<mujoco><worldbody><geom name="floor" type="plane" size="3 3 0.05"/>
<body name="box" pos="0 0 1.5"><geom type="box" size="0.05 0.05 0.05"/></body></worldbody></mujoco>"""


def test_hidden_sees_a_plane_from_both_sides(tmp_path):
    """MuJoCo's ray-plane test is one-sided: the ray cast from a point under the floor to an eye above
    it passed through the floor (nothing hidden); the cast from the eye catches it."""
    file = tmp_path / "plane.xml"
    file.write_text(PLANE)
    scene = Scene(file)
    above = np.array([[0.5, 0.0, 0.5], [-0.3, 0.2, 0.01]])
    below = np.array([[0.5, 0.0, -0.5], [-0.3, 0.2, -0.01]])
    for eye, same, other in ((np.array([0.0, 0.0, 0.4]), above, below), (np.array([0.0, 0.0, -0.4]), below, above)):
        assert not scene.hidden(eye, same).any()
        assert scene.hidden(eye, other).all()
    # a geom between them either way; the eye's own surroundings (near) ignored
    assert scene.hidden(np.array([0.0, 0.0, 1.0]), np.array([[0.0, 0.0, 2.0]])).all()
    assert not scene.hidden(np.array([0.0, 0.0, 1.48]), np.array([[0.0, 0.0, 1.0]]), near=0.05).any()


def test_a_target_under_the_floor_is_not_found_geometrically():
    sc = scenario("pan_tilt_tracking")
    setup = prepare(sc)
    try:
        q = setup.robot.q_home  # the former scenario: tilt 0.3 rad down, the target 0.09-0.28 m under the floor
        _at(setup, q)
        setup.scene.set_mocap_pose("target", setup.robot.fMc(q) @ setup.cdMo)
        setup.scene.forward()
        _, _, inside = setup.truth.project(setup.truth.true_pose())
        assert inside.all()
        assert setup.truth.hidden().all() and not setup.truth.measure().found.any()
    finally:
        setup.scene.close()


def test_geometric_disc_ellipse_only_when_the_image_measurement_measures_one():
    """ur5e_ellipse, the disc moved sideways at 0.4 m depth: the geometric ellipse was reported for a
    disc wholly outside the image (0.5 m off: 750 px). Now it is reported exactly when the rendered disc
    does not touch the image border, and not when a rim mark is hidden."""
    sc = scenario("ur5e_ellipse")
    setup = prepare(sc)
    s = setup.scene
    try:
        _at(setup, setup.robot.q_home)
        wMc = s.camera_pose(sc.camera_name)
        geometric = make_measurement("geometric", s, "disc", setup.camera, sc.camera_name)
        image = make_measurement("image", s, "disc", setup.camera, sc.camera_name)
        cam = setup.camera
        for shift in (0.0, 0.05, 0.1, 0.112, 0.118, 0.125, 0.15, 0.2, 0.5):
            cMo = np.array(setup.cdMo)
            cMo[0, 3] += shift
            s.set_mocap_pose("target", wMc @ cMo)
            s.forward()
            g, i = geometric.measure(), image.measure()
            right = cam.u0 + cam.px * (cMo[0, 3] + 0.06) / cMo[2, 3]  # the disc's right edge [px]
            if abs(right - (cam.width - 0.5)) > 1.0:  # away from the border's pixel centres
                assert (g.ellipse is None) == (i.ellipse is None), (shift, right)
            assert (g.ellipse is None) == (right >= cam.width - 0.5), (shift, right)
            if g.ellipse is not None:
                np.testing.assert_allclose(g.ellipse, i.ellipse, atol=2e-3)
        assert g.ellipse is None  # 0.5 m off
    finally:
        s.close()


def test_a_hidden_rim_mark_gives_no_geometric_ellipse(monkeypatch):
    sc = scenario("ur5e_ellipse")
    setup = prepare(sc)
    try:
        _at(setup, setup.robot.q_home)
        assert setup.truth.measure().ellipse is not None
        monkeypatch.setattr(Scene, "hidden", lambda self, eye, points, *a, **k: np.arange(len(points)) == 1)
        obs = setup.truth.measure()
        assert obs.ellipse is None and obs.found.tolist() == [True, False, True, True]
    finally:
        setup.scene.close()


def test_pixel_noise_reaches_the_ellipse_with_the_points_statistics():
    """The sensor's pixel noise was added to the rim marks only: ur5e_ellipse with 5 px of noise ran
    identically to the noise-free run. Now the ellipse is fitted again to CONTOUR_POINTS contour points
    each moved by the noise: the fitted centre's standard deviation is that of a least-squares circle's
    centre, sigma sqrt(2 / K) per axis, unbiased; the rim marks keep sigma."""
    sc = scenario("ur5e_ellipse")
    setup = prepare(sc)
    sigma, n = 3.0, 1500
    try:
        _at(setup, setup.robot.q_home)  # the desired pose: the disc seen face on, a circle
        exact = setup.truth.measure()
        sensor = Sensor(setup.truth, noise_px=sigma, seed=3)
        reads = [sensor.read() for _ in range(n)]
        quiet = Sensor(setup.truth, noise_px=0.0).read()
    finally:
        setup.scene.close()
    np.testing.assert_array_equal(quiet.ellipse, exact.ellipse)
    c0, N0 = ellipse_pixels(exact.ellipse, setup.camera)
    fits = [ellipse_pixels(o.ellipse, setup.camera) for o in reads]
    centres = np.array([c for c, _ in fits])
    expected = sigma * np.sqrt(2.0 / CONTOUR_POINTS)
    np.testing.assert_allclose(centres.std(axis=0), expected, rtol=0.1)
    assert np.all(np.abs(centres.mean(axis=0) - c0) < 4.0 * expected / np.sqrt(n))
    radius = np.array([np.sqrt(2.0 * np.trace(N)) for _, N in fits])  # sqrt(a^2 + b^2) / sqrt(2)
    r0 = np.sqrt(2.0 * np.trace(N0))
    assert abs(radius.mean() - r0) < 0.01 * r0 and 0.3 * sigma / np.sqrt(CONTOUR_POINTS) < radius.std() < 3 * sigma
    rim = np.array([o.uv for o in reads]) - exact.uv
    np.testing.assert_allclose(rim.std(axis=0), sigma, rtol=0.1)


def test_pixel_noise_changes_the_ellipse_run_and_is_seeded():
    base = scenario("ur5e_ellipse").replace(law="classic", steps=30)
    quiet, _ = run_trial(base)
    noisy, _ = run_trial(base.replace(noise_px=5.0), 1)
    again, _ = run_trial(base.replace(noise_px=5.0), 1)
    dq = np.abs(np.asarray(noisy.q) - np.asarray(quiet.q)).max()
    assert dq > 1e-4
    np.testing.assert_array_equal(np.asarray(noisy.q), np.asarray(again.q))


HAND_EYE = SensorConfig.hand_eye((0.03, 0.0, 0.0), (0.0, 0.1, 0.0))


@pytest.mark.parametrize("reference", ["local", "world", "local_world_aligned"])
def test_hand_eye_error_robot_believes_the_camera_frame_everywhere(reference):
    """frame_pose, fMc, eMc, cVe and the camera frame's Jacobians are those of the believed camera (the
    Jacobians checked by finite differences of the believed pose); other frames are the true ones."""
    from qpservo import models
    from qpservo.robot import Robot
    from qpservo.spatial import inverse, log6

    robot = Robot.from_mjcf(models.path("panda"), camera_frame="camera")
    he = matrix(HAND_EYE)
    believed = HandEyeError(robot, he)
    q = robot.q_home + 0.1
    np.testing.assert_allclose(believed.frame_pose(q, "camera"), robot.fMc(q) @ he, atol=1e-12)
    np.testing.assert_allclose(believed.fMc(q), robot.fMc(q) @ he, atol=1e-12)
    np.testing.assert_allclose(believed.eMc, robot.eMc @ he, atol=1e-12)
    np.testing.assert_allclose(believed.frame_pose(q, "panda_link4"), robot.frame_pose(q, "panda_link4"))
    np.testing.assert_allclose(believed.camera_jacobian(q), believed.frame_jacobian(q, "camera"), atol=1e-12)
    np.testing.assert_allclose(believed.cVe @ robot.eJe(q), believed.camera_jacobian(q), atol=1e-9)
    J = believed.frame_jacobian(q, "camera", reference)
    h = 1e-6
    for j in range(robot.nq):
        dq = np.zeros(robot.nq)
        dq[j] = h
        M0, M1 = believed.frame_pose(q - dq, "camera"), believed.frame_pose(q + dq, "camera")
        if reference == "local":
            twist = log6(inverse(M0) @ M1) / (2 * h)
        else:
            w = log6(M1 @ inverse(M0))[3:] / (2 * h)  # angular velocity, base axes
            v = (M1[:3, 3] - M0[:3, 3]) / (2 * h)  # the believed origin's velocity
            twist = np.r_[v - np.cross(w, M0[:3, 3] / 2 + M1[:3, 3] / 2), w] if reference == "world" else np.r_[v, w]
        np.testing.assert_allclose(J[:, j], twist, atol=1e-6)


def _spy_occlusion_contexts(monkeypatch):
    contexts = []
    rows = OcclusionLimit.barrier_rows

    def spy(self, context):
        contexts.append(context)
        return rows(self, context)

    monkeypatch.setattr(OcclusionLimit, "barrier_rows", spy)
    return contexts


@pytest.mark.parametrize("name", ["panda_occlusion", "eye_to_hand_self_occlusion"])
def test_hand_eye_error_reaches_the_occlusion_rows(monkeypatch, name):
    """The occlusion rows projected the occluders with the true camera pose under a hand-eye error
    (eye-in-hand: frame_pose fell through to the true robot, 0.10 off; eye-to-hand: the law got the
    true fMc, 0.074 off) while the task Jacobian used the believed one. Now the limit's camera pose is
    the believed one in both cases, and its distances differ from the true camera's."""
    sc = scenario(name).replace(law="qp", steps=2, hand_eye_error=HAND_EYE)
    he = matrix(HAND_EYE)
    contexts = _spy_occlusion_contexts(monkeypatch)
    run_trial(sc)
    assert contexts
    ctx = contexts[0]
    setup = prepare(sc)
    try:
        if sc.eye_to_hand:
            believed = setup.fMc @ he
            np.testing.assert_allclose(ctx.fMc, believed, atol=1e-12)
            for law in ("qp", "classic"):
                controller = make_controller(sc, setup, law)
                fMc = controller.law.fMc if law == "qp" else controller.fMc
                np.testing.assert_allclose(fMc, believed, atol=1e-12)
            true_ctx = StepContext(setup.robot, ctx.q, ctx.task, fMc=setup.fMc)
        else:
            believed = setup.robot.fMc(ctx.q) @ he
            np.testing.assert_allclose(ctx.frame_pose(ctx.robot.camera_frame), believed, atol=1e-12)
            np.testing.assert_allclose(ctx.camera_jacobian, HandEyeError(setup.robot, he).camera_jacobian(ctx.q))
            true_ctx = StepContext(setup.robot, ctx.q, ctx.task)
        (limit,) = [lim for lim in make_controller(sc, setup).law.limits if isinstance(lim, OcclusionLimit)]
        assert np.nanmax(np.abs(limit.distances(ctx) - limit.distances(true_ctx))) > 0.5
    finally:
        setup.scene.close()


def test_a_misspelled_occluder_is_named_with_the_scene_geoms():
    from qpservo.errors import InvalidFrameError

    with pytest.raises(InvalidFrameError, match=r"'pole_typo'.*pole"):
        run_trial(scenario("panda_occlusion").replace(occluders=("pole_typo",), steps=2), 0)


@pytest.mark.parametrize("kwargs", [dict(seed=-1), dict(seed=1.5), dict(seed=True), dict(video_every=-1),
                                    dict(video_every=1.5)])
def test_a_seed_or_video_period_that_is_no_count_is_named(kwargs):
    from qpservo.errors import InvalidValueError
    from qpservo.sim.scenarios import run_scenario

    name = next(iter(kwargs))
    with pytest.raises(InvalidValueError, match=rf"{name}.*integer >= 0.*{kwargs[name]!r}"):
        run_scenario("panda_ibvs", "qp", steps=2, **kwargs)


@pytest.mark.parametrize("Z", [0.0, -0.5])
def test_a_desired_pose_with_the_target_not_ahead_of_the_camera_is_named(Z):
    from qpservo.errors import InvalidValueError

    cdMo = np.eye(4)
    cdMo[2, 3] = Z
    with pytest.raises(InvalidValueError, match=r"cdMo puts the target's points at depths Z"):
        run_trial(scenario("panda_ibvs").replace(cdMo=cdMo, steps=2, mode="geometric"), 0)
