"""Faults a review found in the simulator: the desired ellipse through the law's camera, the
feedforward estimate under latency and dropped frames, the Broyden update on dropped frames, depth
faults that did not reach the lines and 2-1/2D tasks, and configuration checked at construction."""

import numpy as np
import pytest

from qpservo.sim.loop import Actuation
from qpservo.sim.measurement import make_measurement
from qpservo.sim.scenarios import law_camera, prepare, run_trial, scenario


def _task_at_desired_pose(name, **changes):
    """The law's task error (k,) with the joints at the desired configuration (camera at the desired
    pose), geometric measurement."""
    sc = scenario(name).replace(**changes)
    setup = prepare(sc)
    try:
        sens = sc.sensor
        q = setup.robot.q_home + (0.0 if sc.target.q_desired is None else np.asarray(sc.target.q_desired))
        Actuation(setup.scene, setup.robot.joint_names).set_q(q)
        setup.scene.forward()
        builder = sc.controller.task(law_camera(setup.camera, sens), **sc.controller.task_options,
                                     depth=sens.depth, depth_scale=sens.depth_scale, true_camera=setup.camera)
        builder.set_desired(setup.cdMo, setup.truth.oP)
        obs = make_measurement("geometric", setup.scene, sc.kind, setup.camera, sc.camera_name,
                               sc.target_body).measure()
        task, _ = builder.build(obs, setup.truth.true_pose())
        return task.error()
    finally:
        setup.scene.close()


@pytest.mark.parametrize("intrinsics", [dict(focal_scale=1.2), dict(principal_point_offset=(10.0, -5.0))])
@pytest.mark.parametrize("name", ["ur5e_ellipse", "panda_ibvs", "panda_lines"])
def test_the_desired_features_are_taught_through_the_laws_camera(name, intrinsics):
    """At the desired pose every task's error is zero whatever the law's intrinsics error: the desired
    features are the true image read through the law's camera, as the measurement is (the ellipse's
    was in the true camera's coordinates: |e| 2.4e-3 at focal_scale 1.2, 1.9e-2 with (10, -5) px)."""
    assert np.abs(_task_at_desired_pose(name, **intrinsics)).max() < 1e-9


def test_the_feedforward_estimate_is_aligned_on_the_frames_under_latency_and_drops(monkeypatch):
    """pan_tilt_tracking (classic law, feedforward, 150 steps): the target-motion estimate divides by
    the time between the two frames' captures and subtracts the joint motion between them, and a
    dropped (repeated) frame holds the previous estimate. It took one period and the current joint
    velocity: 2 frames late the tracking error was 77 px (no feedforward: 70 px), with 20 % dropped
    frames too 66 px with 3.9 rad/s command jumps; now 12.0 and 12.9 px (6.1 px on time), 0.36 rad/s."""
    from qpservo.sim import scenarios

    motions = []
    make = scenarios.make_controller

    def spying(*args, **kwargs):
        controller = make(*args, **kwargs)

        def call(task, robot, q, keep_visible=None, target_motion=None, **options):
            motions.append(target_motion)
            return controller(task, robot, q, keep_visible=keep_visible, target_motion=target_motion, **options)
        return call

    monkeypatch.setattr(scenarios, "make_controller", spying)
    base = scenario("pan_tilt_tracking").replace(steps=150, law="classic", feedforward=True)
    _, on_time = run_trial(base)
    _, plain = run_trial(base.replace(feedforward=False))
    _, late = run_trial(base.replace(latency_frames=2))
    motions.clear()
    rec, late_dropped = run_trial(base.replace(latency_frames=2, drop_rate=0.2))
    for m in (late, late_dropped):
        assert m.tracking_error_px < 2.5 * on_time.tracking_error_px
        assert m.tracking_error_px < 0.3 * plain.tracking_error_px
        assert m.max_command_jump < 0.5
    uv = np.asarray(rec.uv_measured)
    stale = [k for k in range(1, len(uv)) if np.array_equal(uv[k], uv[k - 1]) and motions[k - 1] is not None]
    assert len(stale) > 15
    for k in stale:  # a repeated frame: the previous estimate, as it was
        assert motions[k] is not None and np.array_equal(motions[k], motions[k - 1])


@pytest.mark.parametrize("law", ["classic", "qp"])
def test_the_broyden_estimate_skips_dropped_frames(law):
    """panda_broyden with 20 % dropped frames: a repeated observation gives no secant (its error did
    not change while the joints moved), so the estimate stays as good as without drops. The update
    ran on them: median Frobenius error 0.41 (classic) / 0.43 (QP) against 0.26 without drops; now
    0.26 / 0.26."""
    from qpservo.sim.scenarios_broyden import jacobian_errors

    base = scenario("panda_broyden").replace(law=law)
    errors = {}
    for drop in (0.0, 0.2):
        sc = base.replace(drop_rate=drop)
        setup = prepare(sc)
        try:
            rec, m = run_trial(sc, 1, setup=setup)
            errors[drop] = jacobian_errors(rec, setup, sc.sensor).summary()["frobenius_median"]
        finally:
            setup.scene.close()
        assert m.converged
    assert errors[0.2] < errors[0.0] + 0.02


def _joint_path(sc):
    rec, _ = run_trial(sc, 0)
    return np.asarray(rec.q)


def test_depth_faults_reach_the_lines_and_the_2half_d_task():
    """The lines' plane is the desired one with depth="desired" (it was the true one: the run was
    identical to the true-depth one), and the 2-1/2D task's depth is scaled by depth_scale (it took the
    pose's depth: identical runs); its log(Z/Z*) keeps the estimated ratio, so the goal is unchanged."""
    from qpservo.errors import InvalidValueError

    lines = scenario("panda_lines").replace(law="classic", steps=40)
    assert np.abs(_joint_path(lines.replace(depth="desired")) - _joint_path(lines)).max() > 1e-2
    half = scenario("panda_2half").replace(law="classic", steps=40)
    assert np.abs(_joint_path(half.replace(depth_scale=0.5)) - _joint_path(half)).max() > 1e-2
    assert np.abs(_task_at_desired_pose("panda_2half", depth_scale=0.5)).max() < 1e-6
    # Z* for Z would make the 2-1/2D feature log(Z/Z*) zero whatever the distance: refused
    with pytest.raises(InvalidValueError, match="depth='desired'"):
        run_trial(half.replace(depth="desired"))
