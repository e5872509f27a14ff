"""Latency compensation: the prediction over the measurement age equals the true features for a known
motion, the law servoes on the predicted features, the innovation monitor widens the stated bounds when
the measurements disagree with them, and in MuJoCo the delayed PBVS loop keeps the marker in the image."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.camera import PinholeCamera
from qpservo.features.lines import Line
from qpservo.qp.prediction import LatencyPredictor, ShiftedFeature
from qpservo.sim.scenarios import run_trial, scenario
from qpservo.spatial import exp6, inverse, log6, pose_from_theta_u

CAMERA = PinholeCamera()
DT = 0.02


class _Camera6:
    """A free-flying camera as a 6-joint robot: the joint velocities are the camera twist."""

    nq = 6
    v_max = np.full(6, 5.0)
    q_min, q_max = np.full(6, -50.0), np.full(6, 50.0)

    def camera_jacobian(self, q):
        return np.eye(6)


OBJECT = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])  # [m]


def _points(cMo, depth_scale=1.0):
    P = OBJECT @ cMo[:3, :3].T + cMo[:3, 3]
    return qs.ImagePoint(P[:, 0] / P[:, 2], P[:, 1] / P[:, 2], P[:, 2] * depth_scale)


def test_prediction_equals_the_true_future_features_for_a_constant_command():
    v = np.array([0.10, -0.05, 0.08, 0.3, -0.2, 0.5])  # [m/s, rad/s]
    cMo = pose_from_theta_u([0.02, -0.03, 0.6], [0.1, -0.2, 0.05])
    predictor = LatencyPredictor()
    for k in range(6):
        predictor.record(k * DT, np.eye(6), k * DT * v)
    t, age = 6 * DT, 3 * DT
    mMn = predictor.displacement(t, age, 6 * DT * v)
    np.testing.assert_allclose(mMn, exp6(v * age), atol=1e-12)
    cnMo = inverse(exp6(v * age)) @ cMo  # the camera moved by exp6(v age) since the image
    predicted = predictor.predict_points(_points(cMo), inverse(mMn))
    truth = _points(cnMo)
    np.testing.assert_allclose(predicted.value, truth.value, atol=1e-12)
    np.testing.assert_allclose(predicted.Z, truth.Z, atol=1e-12)
    # PBVS pose features compose exactly; other features move to first order
    cdMc = pose_from_theta_u([0.1, 0.0, -0.05], [0.0, 0.4, 1.0])
    task = qs.VisualTask()
    task.add(qs.Translation.from_pose(cdMc, "cdMc"))
    task.add(qs.ThetaU.from_pose(cdMc, "cdRc"))
    line = Line(np.array([0.1]), np.array([0.3]), np.array([0.0, 0.0, 1.0, -0.6]))
    task.add(line, Line(np.array([0.0]), np.array([0.0]), np.array([0.0, 0.0, 1.0, -0.6])))
    new, keep, _ = predictor.predict(task, _points(cMo), t, age, 6 * DT * v)
    (tr, _), (tu, _), (shifted, _) = new.pairs
    np.testing.assert_allclose(tr.M, cdMc @ exp6(v * age), atol=1e-12)
    np.testing.assert_allclose(tu.R, (cdMc @ exp6(v * age))[:3, :3], atol=1e-12)
    assert isinstance(shifted, ShiftedFeature)
    np.testing.assert_allclose(shifted.value, line.value + line.interaction_matrix() @ (v * age), atol=1e-14)
    np.testing.assert_allclose(keep.value, truth.value, atol=1e-12)
    assert task.pairs[0][0] is not tr  # the caller's task is untouched


def _kinematic_loop(law, steps, latency, depth_scale=1.0):
    """A free-flying camera (``wMc <- wMc exp6(q_dot dt)``) servoing 4 points; the law gets the image of
    ``latency`` frames ago with its age. Returns the steps and the true errors at each step."""
    robot = _Camera6()
    wMo = pose_from_theta_u([0.0, 0.0, 0.7], [0.0, 0.0, 0.0])
    wMc = pose_from_theta_u([0.08, -0.05, 0.0], [0.05, -0.1, 0.6])
    desired = _points(inverse(pose_from_theta_u([0.0, 0.0, 0.0], [0.0, 0.0, 0.0])) @ wMo)
    q = np.zeros(6)
    images, out = [], []
    for k in range(steps):
        images.append(_points(inverse(wMc) @ wMo, depth_scale))
        seen = images[max(0, k - latency)]
        task = qs.VisualTask()
        task.add(seen, desired)
        truth = qs.VisualTask()
        truth.add(_points(inverse(wMc) @ wMo, depth_scale), desired)
        step = law.step(task, robot, q, measurement_age=min(k, latency) * DT)
        out.append((step, truth.error()))
        wMc = wMc @ exp6(step.q_dot * DT)
        q = q + step.q_dot * DT
    return out


def test_the_law_servoes_on_the_features_predicted_over_the_measurement_age():
    fov = qs.FieldOfViewLimit(CAMERA)
    for compensate in (True, False):
        law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(_Camera6()), fov], compensate_latency=compensate)
        out = _kinematic_loop(law, 40, latency=3)
        gaps = [np.abs(step.context.error - truth).max() for step, truth in out[3:20]]
        if compensate:
            assert max(gaps) < 1e-9  # the exact camera motion: the predicted error is the true one
            assert all(step.prediction.compensated and step.prediction.shift_px > 0.1 for step, _ in out[3:20])
            # the innovation (the last pixels moved by the measured motion, linearised, vs the image of
            # that time when it arrives) is the linearisation's second order only: 0.05 px here
            errors = [step.prediction.prediction_error_px for step, _ in out[6:40]]
            assert np.isfinite(errors).all() and np.max(errors) < 0.2
        else:
            assert min(gaps) > 1e-3  # servoing on the delayed image
            assert out[10][0].prediction is None


def test_the_innovation_monitor_widens_the_margins_when_the_truth_leaves_the_stated_bounds():
    """The believed depths are half the true ones: a stated 10 % depth error is contradicted by the
    measurements (margins widened, status says so), a stated 60 % one is not."""
    robot = _Camera6()
    reports = {}
    for stated in (0.1, 0.6):
        fov = qs.FieldOfViewLimit(CAMERA, uncertainty=qs.Uncertainty(depth=stated))
        law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(robot), fov], compensate_latency=True)
        out = _kinematic_loop(law, 40, latency=2, depth_scale=0.5)
        reports[stated] = [step.prediction for step, _ in out]
    wide = reports[0.1]
    assert max(r.widening for r in wide) > 1.5
    assert any("widened" in r.status for r in wide)
    assert all(r.widening == 1.0 and r.status == "nominal" for r in reports[0.6])
    finite = [r for r in reports[0.6] if np.isfinite(r.prediction_error_px)]
    assert finite and all(r.prediction_error_px <= r.allowed_px for r in finite)


def test_the_innovation_monitor_is_nominal_for_an_exact_model_without_compensation():
    """Delayed images, no compensation, an exact model: the monitor compares each image with the
    prediction made for that image's time (it once compared it with the prediction for the step's own
    time, and widened the margins of an exact model)."""
    fov = qs.FieldOfViewLimit(CAMERA, uncertainty=qs.Uncertainty(depth=0.01))
    law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(_Camera6()), fov])
    reports = [step.prediction for step, _ in _kinematic_loop(law, 30, latency=3)]
    assert all(not r.compensated and r.widening == 1.0 and r.status == "nominal" for r in reports)
    errors = [r.prediction_error_px for r in reports if np.isfinite(r.prediction_error_px)]
    assert len(errors) > 20 and max(errors) < 0.2  # the linearisation's second order only


def test_compensation_keeps_an_estimated_interaction_matrix():
    from qpservo.estimation import EstimatedInteraction

    robot = _Camera6()
    task = qs.VisualTask()
    cMo = pose_from_theta_u([0.02, -0.03, 0.6], [0.1, -0.2, 0.05])
    task.add(_points(cMo), _points(pose_from_theta_u([0.0, 0.0, 0.6], [0.0, 0.0, 0.0])))
    L_hat = 2.0 * task.interaction_matrix()
    law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(robot)], compensate_latency=True)
    for k in range(3):  # some motion on record
        step = law.step(EstimatedInteraction(task, L_hat), robot, np.full(6, 0.01 * k), measurement_age=2 * DT)
    assert step.prediction.compensated and np.abs(step.prediction.displacement).max() > 0
    np.testing.assert_array_equal(step.context.interaction_matrix, L_hat)


def test_a_measurement_older_than_the_latency_horizon_is_not_compensated():
    fov = qs.FieldOfViewLimit(CAMERA)
    runs = {}
    for horizon in (0.03, 1.0):
        law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(_Camera6()), fov], compensate_latency=True,
                       latency_horizon=horizon)
        runs[horizon] = [step.prediction for step, _ in _kinematic_loop(law, 12, latency=4)]  # 0.08 s old
    assert all(r.compensated for r in runs[1.0][1:])
    late = runs[0.03][6:]  # once the history has dropped the steps needed for 0.08 s
    assert all(not r.compensated and "latency_horizon of 0.03 s" in r.status for r in late)
    with pytest.raises(qs.InvalidValueError, match="latency_horizon"):
        qs.QPLaw(latency_horizon=0.0)


def test_delayed_pbvs_loop_keeps_the_marker_in_the_image_with_compensation():
    """panda_pbvs (MuJoCo, geometric) with the image 6 frames late: the uncompensated QP law lets the
    marker corners leave the image (6 steps, 9 px out: a corner out of sight stays a tracked point where
    the pose puts it, so its rows bring it back); predicting over the age keeps them inside."""
    sc = scenario("panda_pbvs").replace(steps=120, latency_frames=6)
    _, late = run_trial(sc)
    _, compensated = run_trial(sc.replace(compensate_latency=True))
    assert late.fov_violations > 2 and late.worst_fov_margin_px < -5
    assert compensated.fov_violations == 0 and compensated.joint_violations == 0
    assert compensated.worst_fov_margin_px > 10.0


@pytest.mark.parametrize("frames", [1, 3])
def test_compensated_loops_hold_every_constraint_under_short_latency(frames):
    for name in ("panda_ibvs", "eye_to_hand"):
        _, m = run_trial(scenario(name).replace(steps=100, latency_frames=frames, compensate_latency=True))
        assert m.fov_violations == 0 and m.joint_violations == 0
        assert m.final_error_px < 0.2 * 432.0  # the error decreases (panda_ibvs starts 432 px off)


def test_a_delayed_observation_reaches_the_law_with_the_depths_of_its_own_frame():
    """With 3 frames of latency the task's depths are the true depths of the frame its pixels come
    from, not of the current pose (a real depth estimate is as old as the pixels)."""
    from qpservo.sim.loop import run_servo
    from qpservo.sim.measurement import Sensor, make_measurement
    from qpservo.sim.scenarios import law_camera, make_controller, prepare

    latency = 3
    sc = scenario("panda_ibvs").replace(steps=12, latency_frames=latency)
    setup = prepare(sc)
    try:
        ctrl, sens = sc.controller, sc.sensor
        builder = ctrl.task(law_camera(setup.camera, sens), **ctrl.task_options, depth=sens.depth,
                            depth_scale=sens.depth_scale, true_camera=setup.camera)
        builder.set_desired(setup.cdMo, setup.truth.oP)
        measurement = make_measurement(sens.mode, setup.scene, sc.kind, setup.camera)
        sensor = Sensor(measurement, latency_frames=latency, period=1.0 / sc.control_rate)
        law = make_controller(sc, setup)
        seen, truth = [], []

        def controller(task, robot, q, **options):
            seen.append(task.pairs[0][0].Z.copy())
            truth.append(setup.truth.project(setup.truth.true_pose())[1])  # the current true depths
            return law(task, robot, q, **options)

        run_servo(setup.scene, setup.robot, controller, sensor, builder, setup.q0, sc.steps, sc.control_rate,
                  truth=setup.truth)
    finally:
        setup.scene.close()
    moved = max(np.abs(truth[k] - truth[k - latency]).max() for k in range(latency, len(truth)))
    assert moved > 1e-3  # [m]: the depths change over 3 frames, so the test can tell them apart
    for k in range(latency, len(seen)):
        np.testing.assert_allclose(seen[k], truth[k - latency], atol=1e-12)


def _latency_case(rng, full):
    """One of the reviewer's random cases (review_lim/latency_bound.py): a stated uncertainty, a truth inside
    it, a pixel, a believed depth and a displacement of 0.12 s at <= 0.3 m/s, 1 rad/s. ``full``: all five
    fields (principal point, hand-eye rotation and translation too). Returns the uncertainty, the believed
    predicted pixel (2,), its depth, |log6(mMn)| (6,) and the true error of the prediction (2,) [px]."""
    d, fo = rng.uniform(0.05, 0.6), rng.uniform(0, 0.3)
    c, rot, tr = (rng.uniform(0, 10), rng.uniform(0, 0.1), rng.uniform(0, 0.02)) if full else (0.0, 0.0, 0.0)
    U = qs.Uncertainty(focal=fo, depth=d, principal_point=c, rotation=rot, translation=tr)
    eps_f, eps_d = rng.uniform(-fo, fo), rng.choice([-d, d]) * rng.uniform(0.5, 1)
    true = PinholeCamera(px=600 / (1 + eps_f), py=600 / (1 + eps_f), u0=320 + rng.uniform(-c, c), v0=240 + rng.uniform(-c, c))
    cMb = np.eye(4)
    if full:
        axis, t = rng.normal(size=3), rng.normal(size=3)
        cMb = exp6(np.concatenate([np.zeros(3), axis / np.linalg.norm(axis) * rng.uniform(0, rot)]))
        cMb[:3, 3] = t / np.linalg.norm(t) * rng.uniform(0, tr)
    u = np.array([rng.uniform(40, 600), rng.uniform(40, 440)])
    Zb = rng.uniform(0.3, 1.0)
    xi = rng.uniform(-1, 1, 6) * np.array([0.036, 0.036, 0.036, 0.12, 0.12, 0.12])
    return U, *_predicted_and_true(U, true, cMb, u, Zb, Zb / (1 + eps_d), xi)


def _predicted_and_true(U, true, cMb, u, Zb, Zt, xi):
    """The believed prediction of the point measured at pixel u (believed depth Zb, true Zt) over the
    displacement exp6(xi), and the true camera's pixel of it (true intrinsics, hand-eye error cMb)."""
    mMn = exp6(np.asarray(xi, dtype=float))
    x, y = CAMERA.pixel_to_normalized(u[0], u[1])
    believed = LatencyPredictor.predict_points(qs.ImagePoint([x], [y], [Zb]), inverse(mMn))
    xt, yt = true.pixel_to_normalized(u[0], u[1])
    nMm = inverse(cMb @ mMn @ inverse(cMb))  # the true displacement, in the true camera frame
    P = nMm[:3, :3] @ (Zt * np.array([xt, yt, 1.0])) + nMm[:3, 3]
    u_pred = believed.pixels(CAMERA)[0]
    u_true = np.array([true.u0 + true.px * P[0] / P[2], true.v0 + true.py * P[1] / P[2]])
    return u_pred, believed.Z, np.abs(log6(mMn)), np.abs(u_pred - u_true)


def test_the_latency_error_bound_holds_over_the_reviewers_random_search():
    """The predicted points' error bound was first order (the pixel-rate bound at the predicted point
    times |xi|): the true error exceeded it, 10.44 px against 10.03 px for a point moved 3.6 cm towards a
    target believed 1.5 times too far, 18.5 against 17.3 px in the reviewer's random search. The bound of
    Uncertainty.latency_bound (a validated integration over the path's interval hull) holds for all of
    them, and for random cases with all five fields stated."""
    exact = np.eye(4)
    cases = [  # (U, true camera, pixel, believed depth, true depth, xi): the reviewer's
        (qs.Uncertainty(depth=0.5), CAMERA, (560.0, 240.0), 0.5, 0.5 / 1.5, [0, 0, 0.036, 0, 0, 0]),
        (qs.Uncertainty(depth=0.5), CAMERA, (560.0, 240.0), 0.5, 0.5 / 1.5, [0.036, 0, 0.036, 0, 0, 0]),
        (qs.Uncertainty(depth=0.5), CAMERA, (600.0, 420.0), 0.4, 0.4 / 1.45, [0.03, 0.03, 0.03, 0, 0, 0]),
        (qs.Uncertainty(focal=0.0012318283038615374, depth=0.4829166641187036),
         PinholeCamera(px=600 / 1.00027540869993616, py=600 / 1.00027540869993616), (201.8293337, 247.65564083),
         0.3978786934634787, 0.3978786934634787 / (1 - 0.46793992419725117),
         [-0.02517147, -0.02516927, -0.0284191, 0.05108325, -0.11845857, 0.04792998]),
    ]
    first_order_missed = 0
    for U, true, u, Zb, Zt, xi in cases:
        u_pred, Z, displacement, error = _predicted_and_true(U, true, exact, np.array(u), Zb, Zt, xi)
        bound = U.latency_bound(CAMERA, u_pred[None], Z, displacement).error[0]
        assert np.all(error <= bound), (u, error, bound)
        first_order_missed += np.any(error > U.pixel_rate_bound(CAMERA, u_pred[None], Z, displacement)[0])
    assert first_order_missed >= 2  # the old bound: 10.44 > 10.03 px, 18.5 > 17.3 px
    rng = np.random.default_rng(1)
    for full in (False, True):
        ratio = 0.0
        for _ in range(1000):
            U, u_pred, Z, displacement, error = _latency_case(rng, full)
            bound = U.latency_bound(CAMERA, u_pred[None], Z, displacement).error[0]
            assert np.all(error <= bound), (U, u_pred, Z, displacement, error, bound)
            if error.max() > 3.0:
                ratio = max(ratio, float((error / bound).max()))
        assert ratio > 0.5  # not vacuous: some sampled truths reach more than half of it


def test_the_compensated_rows_bound_the_true_error_of_the_predicted_points():
    """In a loop 6 frames (0.12 s) late with the depths believed 1.5 times the true ones and depth=0.5
    stated, the error the field of view allows the predicted points (its prediction_bound for a zero
    command: the latency part of its tightening) covers their distance to the true current pixels."""
    fov = qs.FieldOfViewLimit(CAMERA, uncertainty=qs.Uncertainty(depth=0.5))
    law = qs.QPLaw(gain=4.0, dt=DT, limits=[qs.JointVelocityLimit(_Camera6()), fov], compensate_latency=True)
    latency = 6
    out = _kinematic_loop(law, 30, latency=latency, depth_scale=1.5)
    desired = _points(pose_from_theta_u([0.0, 0.0, 0.7], [0.0, 0.0, 0.0])).value
    worst = 0.0
    for step, truth in out[latency:]:
        ctx = step.context
        true_uv = fov.to_pixels(truth + desired)  # the true current pixels
        gap = np.abs(true_uv - fov.pixels(ctx))
        allowed = fov.prediction_bound(ctx, np.zeros(6))
        assert np.all(gap <= allowed + 1e-9), (gap, allowed)
        worst = max(worst, float((gap / allowed).max()))
    assert step.prediction.compensated and worst > 0.2


def test_the_monitor_reads_the_joints_it_recorded_not_the_callers_array():
    """Images half a period old (taken between two steps): the monitor's joint motion over the
    interval between two images is the recorded joints interpolated. It took the last step's whole
    motion instead (2.2 px of innovation at the second step of an exact model: margins widened), and
    read it from the caller's q array, so a loop that updates q in place (or passes a view of the
    simulator's qpos) saw no motion at all (5.8 px). In place or not, the reports and commands are now
    the same, and the exact model is nominal at every step."""
    runs = []
    for in_place in (False, True):
        robot = _Camera6()
        fov = qs.FieldOfViewLimit(CAMERA, uncertainty=qs.Uncertainty(depth=0.01))
        law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointVelocityLimit(robot), fov])
        wMo = pose_from_theta_u([0.0, 0.0, 0.7], [0.0, 0.0, 0.0])
        wMc = pose_from_theta_u([0.08, -0.05, 0.0], [0.05, -0.1, 0.6])
        desired = _points(wMo)
        q, q_dot, out = np.zeros(6), np.zeros(6), []
        for _ in range(25):
            task = qs.VisualTask()
            task.add(_points(inverse(wMc @ exp6(-q_dot * 0.5 * DT)) @ wMo), desired)  # taken dt/2 ago
            step = law.step(task, robot, q, measurement_age=0.5 * DT)
            out.append(step)
            q_dot = step.q_dot
            wMc = wMc @ exp6(q_dot * DT)
            if in_place:
                q += q_dot * DT
            else:
                q = q + q_dot * DT
        runs.append(out)
    for a, b in zip(*runs):
        np.testing.assert_array_equal(a.q_dot, b.q_dot)
        assert a.prediction.status == b.prediction.status and a.prediction.widening == b.prediction.widening
        np.testing.assert_equal(a.prediction.prediction_error_px, b.prediction.prediction_error_px)
    assert all(step.prediction.widening == 1.0 and step.prediction.status == "nominal" for step in runs[1])
