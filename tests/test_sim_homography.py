"""Model-free 2-1/2D servoing from the homography (qpservo.sim.tasks_homography): its feature is the
model-based one on exact points, its interaction matrix matches finite differences of the re-measured
feature, its rotation agrees with the marker pose's on rendered images, and the closed loop converges
with every constraint held."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest

from qpservo import models
from qpservo.camera import PinholeCamera
from qpservo.cli import build_parser
from qpservo.errors import InvalidValueError, NonFiniteError
from qpservo.features.two_half_d import TwoHalfD
from qpservo.robot import Robot
from qpservo.sim import demo
from qpservo.sim.loop import Actuation
from qpservo.sim.measurement import GeometricMeasurement, ImageMeasurement, Observation
from qpservo.sim.scenarios import run_scenario, scenario
from qpservo.sim.scenarios_homography import NAME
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


def test_builder_options_are_checked():
    with pytest.raises(InvalidValueError, match="non-zero"):
        HomographyTwoHalfDTask(CAMERA, reference_normal=(0.0, 0.0, 0.0))
    with pytest.raises(NonFiniteError):
        HomographyTwoHalfDTask(CAMERA, reference_normal=(0.0, np.nan, 1.0))
    with pytest.raises(InvalidValueError, match="min_conditioning"):
        HomographyTwoHalfDTask(CAMERA, min_conditioning=0.0)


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


# ---- closed loop: the scenario panda_2half_homography -------------------------------------------------


def _assert_converged_in_bounds(rec, m):
    assert m.converged and m.final_error_px < 1.0
    assert m.fov_violations == 0 and m.joint_violations == 0 and m.steps_violated == 0 and m.lost_steps == 0
    assert min(rec.fov_margin) > 20.0 - 1e-6  # the QP's 20 px margin held at every step [px]
    assert min(rec.joint_margin) > 0.0  # every joint inside its range at every step [rad]
    error = np.asarray(rec.error_norm)
    assert error[-1] < 1e-2 * error[0]


def test_closed_loop_geometric_converges_like_the_model_based_2half():
    """On exact points the homography's features are the pose's: the QP law follows panda_2half's path
    joint for joint, converges and keeps every corner 20 px inside the image and every joint in range."""
    rec, m = run_scenario(NAME, "qp", "geometric")
    _assert_converged_in_bounds(rec, m)
    assert set(m.statuses) == {"optimal"}
    model, _ = run_scenario("panda_2half", "qp", "geometric")
    assert np.abs(np.asarray(rec.q) - np.asarray(model.q)).max() < 1e-4  # [rad]


def test_closed_loop_image_mode_converges_with_every_constraint_held():
    """Rendered images, ArUco corners detected by OpenCV, the homography at every frame: converged
    within 1 px at 5.96 s (of 6.2 s run here), no frame without a task."""
    rec, m = run_scenario(NAME, "qp", "image", steps=310)
    _assert_converged_in_bounds(rec, m)
    assert m.converged_at < 6.1  # [s]


def test_example_11_runs_briefly_in_image_mode_and_writes_its_metrics(tmp_path):
    path = Path(__file__).resolve().parents[1] / "examples" / "11_panda_2half_homography.py"
    spec = importlib.util.spec_from_file_location("example_11", path)
    example = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(example)
    metrics = example.main(["--out", str(tmp_path), "--steps", "12"])
    assert [m.name for m in metrics] == ["2-1/2D pose QP", "2-1/2D homography QP", "2-1/2D homography classic",
                                         "homography classic, Z*/2", "homography QP, Z*/2"]
    for m in metrics:  # the marker detected in every frame, every constraint held, the error going down
        assert m.steps == 12 and m.lost_steps == 0 and m.steps_violated == 0
        assert m.final_error_px < (372.0 if "Z*/2" in m.name else 340.0)  # 375 px at the start; 308 px,
        # 369 px with Z* / 2, after 12 steps
    saved = json.loads((tmp_path / f"11_{NAME}_metrics.json").read_text())
    assert [row["name"] for row in saved] == [m.name for m in metrics]
    assert {"converged", "final_error_px", "fov_violations", "joint_violations", "steps_violated"} <= set(saved[1])
    assert (tmp_path / f"11_{NAME}.png").stat().st_size > 0


def test_z_star_half_the_true_depth_the_classic_law_loses_the_marker_the_qp_law_converges():
    """Z* = 0.225 m for 0.45 m: the translational columns of L are doubled, the camera translates too
    little while it turns, and the classic law's marker corners leave the image 0.86 s in (then the run
    stops, 1 s without a measurement). The QP law keeps them inside the image (its field-of-view rows
    predict with the same wrong depths: 1.9 px of margin left instead of 20) and converges, later."""
    classic, mc = run_scenario(NAME, "classic", "geometric", depth_scale=0.5, steps=700)
    assert mc.fov_violations > 0 and mc.lost_steps > 0 and not mc.converged
    rec, m = run_scenario(NAME, "qp", "geometric", depth_scale=0.5, steps=700)
    assert m.converged and m.final_error_px < 1.0 and m.converged_at < 13.0  # [s], 6.04 s with Z* exact
    assert m.fov_violations == 0 and m.joint_violations == 0 and m.lost_steps == 0
    assert min(rec.fov_margin) > 0.0


def test_intrinsics_error_still_converges_to_the_taught_image():
    """Focal lengths 10 % long: the desired image is taught through the same wrong intrinsics, so H = I
    exactly at the desired image whatever the intrinsics (the rotation is only biased on the way) and
    the servo still reaches it (the solvePnP-based panda_2half, whose desired pose comes from the model,
    stops 11 px away, where its biased pose estimate says the goal is)."""
    rec, m = run_scenario(NAME, "qp", "geometric", intrinsics_scale=1.1)
    assert m.converged and m.final_error_px < 1.0 and m.steps_violated == 0


def test_demo_runs_the_scenario_and_writes_its_metrics(tmp_path):
    """Geometric here; example 11 runs the same runner in image mode."""
    args = build_parser().parse_args(["demo", "--scenario", NAME, "--mode", "geometric", "--steps", "6", "--no-video",
                                      "--out", str(tmp_path)])
    assert demo.main(args) == 0
    saved = json.loads((tmp_path / f"{NAME}_metrics.json").read_text())
    assert [(row["name"], row["steps"], row["lost_steps"], row["steps_violated"]) for row in saved] == \
        [("classic", 6, 0, 0), ("qp", 6, 0, 0)]
    assert (tmp_path / f"{NAME}.png").stat().st_size > 0


def test_four_disc_target_works_too():
    """The builder on another target: the four disc centres of panda_ibvs (start turned 132 deg about
    the optical axis), geometric; the QP law converges (8.36 s) with every disc in the image."""
    sc = scenario("panda_ibvs").replace(task=HomographyTwoHalfDTask, task_options=dict(kind="four_points"),
                                        steps=300)
    rec, m = run_scenario(sc, "qp", "geometric")
    assert m.converged and m.final_error_px < 1.0 and m.steps_violated == 0 and m.lost_steps == 0
    # a disc starts 7.9 px from the border; the damper brings it 20 px inside within 0.16 s and keeps it
    assert rec.fov_margin[0] < 20.0 and min(rec.fov_margin[4:]) > 20.0 - 1e-6


@pytest.mark.parametrize("builder", ["PoseTask", "TwoHalfDTask"])
@pytest.mark.parametrize("focal", [1.0, 1.2])
def test_a_marker_corner_out_of_the_image_is_kept_in_view_where_the_pose_puts_it(builder, focal):
    """Geometric mode: a corner not found (out of the image) used to drop the tracked points, so the
    field-of-view limit had no rows until every corner was back; its projection by the pose the task
    is built from stands for it now (the limit pushes it back), through the true camera to pixels and
    the law's camera back, as the corners found (a law whose focal length is 20 % off sees all four
    as it would see them measured)."""
    from dataclasses import replace

    from qpservo.sim import tasks

    law_camera = replace(CAMERA, px=CAMERA.px * focal, py=CAMERA.py * focal)
    b = getattr(tasks, builder)(law_camera, true_camera=CAMERA)
    b.set_desired(CD_M_O, MARKER)
    cMo = pose_from_theta_u([0.19, 0.0, 0.45], [0.0, 0.0, 0.3])  # a corner beyond the right border
    obs = _observation(cMo)
    outside = ~((obs.uv[:, 0] >= 0) & (obs.uv[:, 0] < CAMERA.width))
    assert outside.tolist() == [False, True, False, False]
    uv = obs.uv.copy()
    uv[outside] = np.nan
    task, points = b.build(Observation(uv=uv, found=~outside, cMo=cMo), cMo)
    seen = np.column_stack(law_camera.pixel_to_normalized(obs.uv[:, 0], obs.uv[:, 1]))  # every corner measured
    np.testing.assert_allclose(points.value.reshape(-1, 2), seen, atol=1e-12)
    assert law_camera.normalized_to_pixel(points.x[1], points.y[1])[0] > CAMERA.width  # out, and said so


def test_no_point_to_keep_at_a_step_is_an_empty_list_and_the_limit_does_not_warn():
    """A marker corner behind the camera leaves a PBVS step no point to keep in view: the builder says
    so with [] (not None, which means the task's own image points), and the law's field-of-view limit
    then neither constrains nor warns that the task has no image point."""
    import warnings

    import qpservo as qs
    from qpservo.sim.tasks import PoseTask

    b = PoseTask(CAMERA)
    b.set_desired(CD_M_O, MARKER)
    cMo = pose_from_theta_u([0.0, 0.0, 0.03], [0.0, 1.4, 0.0])  # tilted 80 deg, 3 cm ahead: two corners behind
    P = MARKER @ cMo[:3, :3].T + cMo[:3, 3]
    assert (P[:, 2] <= 0).any() and (P[:, 2] > 0).any()
    found = P[:, 2] > 0
    uv = np.full((4, 2), np.nan)
    uv[found] = np.column_stack(CAMERA.normalized_to_pixel(P[found, 0] / P[found, 2], P[found, 1] / P[found, 2]))
    task, keep = b.build(Observation(uv=uv, found=found, cMo=cMo), cMo)
    assert keep == []
    robot = Robot.from_mjcf(models.path("panda"), camera_frame="camera")
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(CAMERA)])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        step = law.step(task, robot, robot.q_home, keep_visible=keep)
    assert step.problem.G.shape[0] == 0
