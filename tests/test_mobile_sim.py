"""Closed loops of the mobile base on the floor line (MuJoCo physics, real wheels): the line's feature
error converges to a band, the forward speed holds its set value, the limits hold at every step; image
mode on rendered frames; the demo and example 12."""

import argparse
import dataclasses
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest

from qpservo.errors import InvalidValueError
from qpservo.sim import demo
from qpservo.sim.config import Drift
from qpservo.sim.mobile_loop import MobileMetrics
from qpservo.sim.scenarios import SCENARIOS, run_runs, run_trial
from qpservo.sim.scenarios_broyden import Broyden
from qpservo.sim.scenarios_mobile import NAME
from qpservo.sim.sweep import run_trials
from qpservo.sim.tasks import PointsTask
from qpservo.uncertainty import Uncertainty

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"
WALL = "mobile_wall_following"
SPEED = 0.3  # v* [m/s] of the scenario
WHEEL_MAX = 10.0  # [rad/s], models/mobile_base.xml


@pytest.fixture(scope="module")
def geometric():
    records, metrics = run_runs([(NAME, "redundancy"), (NAME, "qp")], "geometric")
    return dict(zip(("redundancy", "qp"), zip(records, metrics)))


def test_registered_with_its_own_loop():
    sc = SCENARIOS[NAME]
    assert sc.speed == SPEED and sc.camera_name == "camera" and sc.steps == 375


@pytest.mark.parametrize("law", ["redundancy", "qp"])
def test_feature_error_converges_to_a_band(geometric, law):
    rec, m = geometric[law]
    assert m.steps == 375 and m.lost_steps == 0
    e = np.array([np.abs(x).max() for x in rec.error])
    assert e[0] > 0.5  # the start: 0.3 m off the line, turned 0.3 rad
    assert e[-100:].max() < 5e-3  # the last 4 s: within the band
    assert m.converged and m.final_error_px < 0.1
    assert abs(m.final_lateral_error_m) < 2e-3 and abs(m.final_heading_error_rad) < 5e-3
    assert m.distance_m > 3.5


def test_qp_holds_the_forward_speed_and_every_limit(geometric):
    rec, m = geometric["qp"]
    v_cmd = rec.arrays("q_dot_cmd")[:, 0]
    v = rec.arrays("forward_speed")
    after = np.asarray(rec.t) >= 0.2  # the wheels' velocity loop needs a few steps from rest
    assert np.abs(v_cmd[after] - SPEED).max() < 0.05  # commanded at v* from the start on
    assert np.abs(v[np.asarray(rec.t) >= 0.5] - SPEED).max() < 0.01  # and driven at it
    assert m.wheel_speed_violations == 0
    assert np.abs(rec.arrays("wheel_speed_cmd")).max() <= WHEEL_MAX + 1e-6
    assert m.fov_violations == 0 and m.worst_fov_margin_px >= 20.0 - 1.0  # the limit's 20 px margin
    assert m.joint_violations == 0 and m.worst_joint_margin_rad > 0.0  # pan within its range
    assert set(m.statuses) == {"optimal"}
    assert m.converged_at < 6.0


def test_redundancy_law_asks_the_wheels_too_much_and_slows_down(geometric):
    """Eqs. 9-10 have no limit: the minimum-norm primary task uses the translation while the error is
    large (the wheels are commanded past 10 rad/s, the actuators clip it), and the projected forward
    speed falls far below v* before the error has converged."""
    rec, m = geometric["redundancy"]
    assert m.wheel_speed_violations > 10
    assert m.steps_violated >= m.wheel_speed_violations > m.fov_violations + m.joint_violations  # counted
    v = rec.arrays("forward_speed")
    assert v.min() < 0.5 * SPEED < SPEED - 0.01 < v[-50:].min()  # back at v* once on the line
    qp = geometric["qp"][1]
    assert qp.converged_at < m.converged_at and qp.mean_speed_mps > m.mean_speed_mps


def test_qp_brings_the_line_back_into_view_from_a_start_outside_it():
    """A start 0.45 m off, turned 0.45 rad, the pan turned 0.5 rad: the line crosses the row 380 px
    243 px outside the image. The QP law (its rows relaxed at the first step) brings both crossings
    inside within 5 steps and converges; the redundancy law leaves one outside for 25 steps."""
    sc = dataclasses.replace(SCENARIOS[NAME], q_start=(0.0, -0.45, 0.5), start_xy=(0.0, 0.45), steps=200)
    rec, m = run_trial(sc.replace(law="qp"))
    margin = rec.arrays("fov_margin")
    # the damper halves the distance to the margin band every step: in the image after 5 steps, then
    # 20 px inside (the limit's margin) to the end
    assert margin[0] < -200.0 and margin[5:].min() > 0.0 and margin[6:].min() >= 19.0
    assert m.statuses.get("relaxed", 0) <= 2 and "safe_stop" not in m.statuses
    assert m.converged and m.wheel_speed_violations == 0
    _, red = run_trial(sc.replace(law="redundancy"))
    assert red.fov_violations > 4 * m.fov_violations


def test_image_mode_tracks_the_line_on_rendered_frames():
    records, metrics = run_runs([(NAME, "redundancy"), (NAME, "qp")], "image", steps=40)
    for rec, m in zip(records, metrics):
        assert m.steps == 40 and m.lost_steps == 0
        err = rec.arrays("error_px")
        assert err[-1] < 0.6 * err[0]  # 240 px at the start, decreasing
        measured = np.asarray(rec.uv_measured)[:, :, 0]
        assert np.abs(measured - np.asarray(rec.uv)[:, :, 0]).max() < 3.0  # detector vs truth [px]
    assert metrics[1].wheel_speed_violations == 0 and metrics[1].fov_violations == 0


def test_chassis_camera_qp_weighs_the_speed_and_converges():
    sc = SCENARIOS[NAME].replace(camera_name="base_camera", q_start=(0.0, -0.3), law="qp", steps=250)
    rec, m = run_trial(sc)
    assert m.converged and abs(m.final_lateral_error_m) < 2e-3
    assert m.wheel_speed_violations == 0
    assert m.speed_error_last_half_mps < 0.01  # weighted against the task: v* once on the line
    with pytest.raises(InvalidValueError, match="free input"):
        run_trial(sc.replace(law="redundancy"))


def test_sensor_noise_latency_and_drops_still_converge_inside_the_limits():
    """1 px of noise on the line's crossings, 2 frames of latency and 10 % dropped frames (seeded)."""
    sc = SCENARIOS[NAME].replace(law="qp", noise_px=1.0, latency_frames=2, drop_rate=0.1, steps=250)
    rec, m = run_trial(sc, seed=3)
    assert m.converged and m.final_error_px < 3.0 and abs(m.final_lateral_error_m) < 5e-3
    assert m.wheel_speed_violations == 0 and m.fov_violations == 0
    measured = np.asarray(rec.uv_measured)[:, :, 0]
    assert 0.3 < np.std(measured[-50:] - np.asarray(rec.uv)[-50:, :, 0]) < 3.0  # the noise reached the law
    again, _ = run_trial(sc, seed=3)
    np.testing.assert_array_equal(again.arrays("q_dot_cmd"), rec.arrays("q_dot_cmd"))  # (config, seed) -> record


def test_sweeps_run_it_like_any_scenario():
    """run_trials (the sweeps' runner) on (config, seed) pairs: the seeds draw different noise."""
    sc = SCENARIOS[NAME].replace(law="qp", noise_px=2.0, steps=30)
    a, b = run_trials([(sc, 0), (sc, 1)], workers=1, progress=False)
    assert isinstance(a, MobileMetrics) and a.steps == b.steps == 30
    assert a.final_error_px != b.final_error_px


def test_unmodelled_faults_are_refused_not_ignored():
    with pytest.raises(InvalidValueError, match="no depth or hand-eye"):
        run_trial(SCENARIOS[NAME].replace(depth_scale=1.2, steps=2))
    with pytest.raises(InvalidValueError, match="no depth or hand-eye"):
        run_trial(SCENARIOS[NAME].replace(hand_eye_error=((1, 0, 0, 0.01), (0, 1, 0, 0), (0, 0, 1, 0), (0, 0, 0, 1)),
                                          steps=2))
    with pytest.raises(InvalidValueError, match="q_start"):
        run_trial(dataclasses.replace(SCENARIOS[NAME], q_start=(0.0, 0.0), steps=2))
    assert SCENARIOS[NAME].replace(speed=0.2, law="qp").speed == 0.2  # its own fields route too


UNUSED = {  # a setting the mobile loop does not apply -> the name its refusal gives
    "compensate_latency": (dict(compensate_latency=True), "compensate_latency"),
    "uncertainty": (dict(uncertainty=Uncertainty(focal=0.2)), "uncertainty"),
    "integration": (dict(integration="kinematic"), "integration='kinematic'"),
    "posture_weight": (dict(posture_weight=10.0), "posture_weight=10.0"),
    "feedforward": (dict(feedforward=True), "feedforward"),
    "jacobian": (dict(jacobian=Broyden()), "jacobian"),
    "task_options": (dict(task_options=dict(kind="ee_markers")), "task_options"),
    "task": (dict(task=PointsTask), "task=PointsTask"),
    "motion": (dict(motion=Drift(velocity=(0.0, 0.2, 0.0), duration=2.0)), "target motion"),
    "occluders": (dict(occluders=("pole",)), "occluders"),
    "occlusion_margin": (dict(occlusion_margin=25.0), "occlusion_margin=25.0"),
    "eye_to_hand": (dict(eye_to_hand=True), "eye_to_hand"),
    "cdMo": (dict(cdMo=np.eye(4)), "cdMo"),
    "threshold_feature": (dict(threshold_feature=0.01), "threshold_feature"),
}


@pytest.mark.parametrize("name", [NAME, WALL])
@pytest.mark.parametrize("setting", sorted(UNUSED))
def test_settings_the_loop_does_not_apply_are_refused(name, setting):
    """Each of these left the commands unchanged (it ran as if unset): each is refused by name."""
    changes, named = UNUSED[setting]
    with pytest.raises(InvalidValueError, match=rf"does not apply .*{re.escape(named)}.*as if unset"):
        run_trial(SCENARIOS[name].replace(law="qp", steps=2, **changes))


def test_several_unused_settings_are_named_together():
    with pytest.raises(InvalidValueError, match="compensate_latency .*feedforward .*target motion"):
        run_trial(SCENARIOS[NAME].replace(compensate_latency=True, feedforward=True, steps=2,
                                          motion=Drift(velocity=(0.0, 0.2, 0.0))))
    assert SCENARIOS[NAME].unused_settings() == [] and SCENARIOS[WALL].unused_settings() == []


def test_demo_writes_the_figure_and_the_metrics(tmp_path, capsys):
    args = argparse.Namespace(scenario=NAME, law="both", mode="geometric", out=str(tmp_path), steps=25,
                              video=False, solver="daqp")
    assert demo.main(args) == 0
    printed = capsys.readouterr().out
    assert "laws redundancy, qp" in printed and "wheel-speed limit exceeded [steps]" in printed  # its names, its table
    assert (tmp_path / f"{NAME}.png").stat().st_size > 0
    data = json.loads((tmp_path / f"{NAME}_metrics.json").read_text())
    assert [d["name"] for d in data] == ["redundancy", "qp"]
    assert data[1]["wheel_speed_violations"] == 0 and data[0]["wheel_speed_violations"] > 0
    assert all(d["steps"] == 25 for d in data)


def test_example_12_briefly(tmp_path):
    spec = importlib.util.spec_from_file_location("ex12", EXAMPLES / "12_mobile_line_following.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    redundancy, qp = mod.main(["--out", str(tmp_path), "--steps", "30"])
    assert redundancy.steps == qp.steps == 30 and qp.lost_steps == 0 and qp.steps_violated == 0
    assert qp.final_error_px < 0.8 * 240.0 and redundancy.final_error_px < 0.8 * 240.0  # 240 px at the start
    assert (tmp_path / f"{NAME}.png").stat().st_size > 0
    assert json.loads((tmp_path / f"{NAME}_metrics.json").read_text())[1]["name"] == "qp"




@pytest.mark.parametrize("mode, steps", [("geometric", 375), ("image", 25)])
def test_wall_line_followed_at_its_offset(mode, steps):
    """The wall-foot line 0.3 m to the left, the camera panned 0.6 rad: both laws reach the desired
    path (the taught line); the QP at v* inside the wheel limit. On rendered frames both laws' pixel
    error is below 0.6 of its start from step 13 on (0.39 and 0.34 of it at step 25)."""
    records, metrics = run_runs([(WALL, "redundancy"), (WALL, "qp")], mode, steps=steps)
    for rec, m in zip(records, metrics):
        assert m.lost_steps == 0 and m.fov_violations == 0
        lat = rec.arrays("lateral_error")
        assert lat[0] == pytest.approx(-0.1, abs=2e-3)  # 0.4 m from the line, 0.1 m off the path
        if mode == "geometric":
            assert m.converged and m.worst_lateral_error_last_half_m < 2e-3
            assert rec.follow_offset == 0.3 and np.asarray(rec.pose)[-1, 1] == pytest.approx(0.0, abs=2e-3)
        else:
            err = rec.arrays("error_px")
            assert err[-1] < 0.6 * err[0]
    qp = metrics[1]
    assert qp.wheel_speed_violations == 0
    if mode == "geometric":
        v = records[1].arrays("forward_speed")
        assert np.abs(v[np.asarray(records[1].t) >= 0.5] - SPEED).max() < 0.01
        assert qp.converged_at < metrics[0].converged_at and qp.mean_speed_mps > metrics[0].mean_speed_mps + 0.03


@pytest.mark.parametrize("name, fault, bound", [
    (WALL, dict(focal_scale=1.2), 1.0),
    (NAME, dict(principal_point_offset=(10.0, 0.0)), 8.0),
])
def test_desired_line_is_taught_in_the_laws_intrinsics(name, fault, bound):
    """The desired line is taught by showing: the true camera's crossings of the rows at the desired
    pose, normalized with the law's intrinsics (as every measurement), so the QP law converges to the
    taught image. Focal lengths 1.2 times the true ones on the wall line: 0.43 px off at the end (4.22 /
    3.57 px at the rows 120 / 380 when the desired line was the true normalized one); the principal
    point 10 px off on the centre line: 5.3 px (15.4 px), what remains being the steady state of the
    believed Jacobian at the forward speed. The record's desired image is the taught one whatever the
    law believes."""
    sc = SCENARIOS[name].replace(law="qp")
    rec, m = run_trial(sc.replace(**fault))
    assert m.steps == 375 and m.final_error_px < bound
    exact, _ = run_trial(sc.replace(steps=1))
    np.testing.assert_allclose(rec.uv_desired, exact.uv_desired, atol=1e-9)  # the true taught pixels


def test_run_mobile_servo_checks_the_desired_image():
    from qpservo.sim.measurement import Sensor
    from qpservo.sim.mobile_loop import FloorLine, LineMeasurement, run_mobile_servo
    from qpservo.sim.scene import Scene

    sc = SCENARIOS[NAME]
    scene = Scene(sc.scene.scene)
    try:
        robot = sc.robot(scene)
        camera = scene.camera_intrinsics(sc.camera_name)
        sensor = Sensor(LineMeasurement(scene, FloorLine(scene, sc.target.body), camera, sc.camera_name,
                                        "geometric", sc.rows_px))
        controller = sc.make_controller(robot, camera, "redundancy")
        with pytest.raises(InvalidValueError, match="uv_desired"):
            run_mobile_servo(scene, robot, controller, sensor, (0.0, 0.3, -0.3, 0.0), 1, SPEED,
                             uv_desired=np.zeros((3, 2)))
    finally:
        scene.close()
