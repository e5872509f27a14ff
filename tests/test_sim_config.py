"""The simulator's configuration objects and the one runner: a trial is a pure function of
(configuration, seed); bad values raise clear errors; the kinematic integration integrates the command."""

import pickle

import numpy as np
import pytest

from qpservo.errors import InvalidValueError, NonFiniteError, QpServoError, UnknownOptionError
from qpservo.sim import tasks
from qpservo.sim.config import (
    ControllerConfig,
    Drift,
    Lissajous,
    SceneConfig,
    TargetConfig,
)
from qpservo.sim.scenarios import (
    SCENARIOS,
    Scenario,
    register_scenario,
    run_scenario,
    run_trial,
    scenario,
)

STEPS = 40


def test_same_config_and_seed_same_record_other_seed_other_noise():
    config = scenario("panda_ibvs").replace(law="qp", steps=STEPS, noise_px=1.0, drop_rate=0.1)
    rec_a, m_a = run_trial(config, seed=3)
    rec_b, m_b = run_trial(pickle.loads(pickle.dumps(config)), seed=3)  # as a worker receives it
    rec_c, _ = run_trial(config, seed=4)
    assert np.array_equal(rec_a.arrays("q"), rec_b.arrays("q"))
    assert np.array_equal(rec_a.arrays("uv_measured"), rec_b.arrays("uv_measured"), equal_nan=True)
    assert (m_a.final_error_px, m_a.steps, m_a.lost_steps) == (m_b.final_error_px, m_b.steps, m_b.lost_steps)
    assert not np.array_equal(rec_a.arrays("uv_measured"), rec_c.arrays("uv_measured"), equal_nan=True)


def test_run_scenario_is_the_runner_with_fields_replaced():
    sc = scenario("panda_ibvs")
    rec_wrapper, _ = run_scenario(sc, "classic", "geometric", steps=20, noise_px=0.5, seed=1)
    rec_runner, _ = run_trial(sc.replace(law="classic", steps=20, noise_px=0.5), seed=1)
    assert np.array_equal(rec_wrapper.arrays("q_dot_cmd"), rec_runner.arrays("q_dot_cmd"))



def test_run_scenario_keeps_the_scenarios_own_faults_unless_given():
    faulty = scenario("panda_ibvs").replace(focal_scale=1.2, noise_px=0.5)
    kept, _ = run_scenario(faulty, "qp", steps=5, seed=2)
    same, _ = run_trial(faulty.replace(steps=5), seed=2)
    nominal, _ = run_scenario(faulty, "qp", steps=5, seed=2, intrinsics_scale=1.0, noise_px=0.0)
    assert np.array_equal(kept.arrays("q_dot_cmd"), same.arrays("q_dot_cmd"))
    assert not np.allclose(kept.arrays("q_dot_cmd"), nominal.arrays("q_dot_cmd"))

def test_replace_routes_each_field_to_its_part():
    sc = scenario("panda_pbvs")
    new = sc.replace(law="classic", noise_px=2.0, integration="kinematic", kind="aruco", steps=7,
                     principal_point_offset=(10, -5))
    assert (new.controller.law, new.sensor.noise_px, new.scene.integration, new.steps) == ("classic", 2.0,
                                                                                           "kinematic", 7)
    assert new.sensor.principal_point_offset == (10.0, -5.0)
    assert sc.controller.law == "qp" and sc.sensor.noise_px == 0.0  # frozen: the original is unchanged
    assert new.replace(scene="panda_four_points").scene.scene == "panda_four_points"
    with pytest.raises(UnknownOptionError, match="colour"):
        sc.replace(colour="red")
    with pytest.raises(AttributeError):
        sc.steps = 3  # frozen


@pytest.mark.parametrize("change, error, match", [
    (dict(law="sideways"), UnknownOptionError, "sideways"),
    (dict(mode="xray"), UnknownOptionError, "xray"),
    (dict(integration="euler"), UnknownOptionError, "euler"),
    (dict(noise_px=-1.0), InvalidValueError, "noise_px"),
    (dict(latency_frames=1.5), InvalidValueError, "latency_frames"),
    (dict(drop_rate=1.0), InvalidValueError, "drop_rate"),
    (dict(depth_scale=0.0), InvalidValueError, "depth_scale"),
    (dict(depth="guess"), UnknownOptionError, "guess"),
    (dict(focal_scale=float("nan")), InvalidValueError, "focal_scale"),
    (dict(principal_point_offset=(1.0, np.inf)), NonFiniteError, "principal_point_offset"),
    (dict(hand_eye_error=np.ones((4, 4))), QpServoError, "hand_eye_error"),
    (dict(control_rate=0.0), InvalidValueError, "control_rate"),
    (dict(control_rate=1.0), InvalidValueError, "above 1 Hz"),
    (dict(gain=-1.0), InvalidValueError, "gain"),
    (dict(fov_gain=1.5), InvalidValueError, "fov_gain"),
    (dict(fov_margin=-3.0), InvalidValueError, "fov_margin"),
    (dict(steps=0), InvalidValueError, "steps"),
    (dict(q_start=(0.0, np.nan)), NonFiniteError, "q_start"),
    (dict(cdMo=np.eye(3)), QpServoError, "cdMo"),
    # checked when the configuration is built, not inside run_trial (a sweep's worker)
    (dict(kind="bogus"), UnknownOptionError, "target kind 'bogus'.*four_points"),
    (dict(solver="nosuch"), UnknownOptionError, "QP solver 'nosuch'.*daqp"),
    (dict(control_rate=37.0), InvalidValueError, "control_rate 37 Hz.*timestep 0.002 s"),
    (dict(task_options=dict(interaction="nonsense")), UnknownOptionError, "interaction.*'nonsense'.*mean"),
    (dict(task_options=dict(bogus=1)), UnknownOptionError, "PointsTask 'bogus'.*interaction, kind"),
    (dict(task_options=dict(depth_scale=2.0)), InvalidValueError, "through the sensor"),
    (dict(external_view=dict(bogus=1)), InvalidValueError, "external_view.*lookat"),
    (dict(compensate_latency="False"), InvalidValueError, "compensate_latency must be True or False"),
    (dict(feedforward="no"), InvalidValueError, "feedforward must be True or False"),
    (dict(feedforward=1), InvalidValueError, "feedforward must be True or False"),
    (dict(eye_to_hand="yes"), InvalidValueError, "eye_to_hand must be True or False"),
    (dict(law="classic", compensate_latency=True), InvalidValueError, "compensate_latency applies to the QP law"),
    (dict(law="redundancy", uncertainty=object()), InvalidValueError, "uncertainty applies to the QP law"),
])
def test_bad_config_values_raise_clear_errors(change, error, match):
    with pytest.raises(error, match=match):
        scenario("panda_ibvs").replace(**change)


def test_faults_that_cannot_apply_raise_instead_of_running_nominal():
    sc = scenario("eye_to_hand").replace(steps=2)
    # (a hand-eye error applies to eye-to-hand as the fixed camera's extrinsics error:
    # tests/test_faults_reach_law.py)
    with pytest.raises(InvalidValueError, match="motion"):
        run_trial(sc.replace(motion=Drift()))
    with pytest.raises(InvalidValueError, match="joints"):
        run_trial(scenario("panda_ibvs").replace(q_start=(0.0, 0.0), steps=2))


def test_register_scenario_extends_the_registry_and_refuses_a_taken_name():
    pan_tilt = scenario("pan_tilt_tracking")  # its desired and start tilts keep the target above the floor
    sc = Scenario("test_only_pan_tilt", "a pan-tilt scenario registered by a test",
                  SceneConfig("pan_tilt_four_points", "pan_tilt"),
                  TargetConfig("four_points", cdMo=pan_tilt.target.cdMo, q_desired=pan_tilt.target.q_desired),
                  ControllerConfig(tasks.PointsTask, gain=2.0),
                  q_start=tuple(np.add(pan_tilt.q_start, (0.1, -0.1))), steps=30)
    try:
        assert register_scenario(sc) is sc and scenario("test_only_pan_tilt") is sc
        with pytest.raises(InvalidValueError, match="already registered"):
            register_scenario(sc)
        rec, m = run_scenario("test_only_pan_tilt", "qp")
        assert m.steps == 30 and m.final_error_px < 0.5 * rec.error_px[0]
    finally:
        SCENARIOS.pop("test_only_pan_tilt", None)


def test_kinematic_integration_integrates_the_command_and_converges():
    sc = scenario("panda_ibvs").replace(integration="kinematic", law="qp")
    rec, m = run_trial(sc)
    q, cmd = rec.arrays("q"), rec.arrays("q_dot_cmd")
    np.testing.assert_allclose(q[1:], q[:-1] + rec.dt * cmd[:-1], atol=1e-12)
    np.testing.assert_allclose(rec.arrays("q_dot_meas")[1:], cmd[:-1], atol=1e-12)
    assert m.converged and m.steps_violated == 0


def test_target_motions_move_the_target():
    wMo0 = np.eye(4)
    assert Drift((0.0, 0.1, 0.0), duration=2.0)(5.0, wMo0)[1, 3] == pytest.approx(0.2)
    assert Lissajous(0.25, 4.0)(1.0, wMo0)[1, 3] == pytest.approx(0.25)
    with pytest.raises(InvalidValueError, match="period"):
        Lissajous(0.1, 0.0)
    # an unexpected drift of the target: the same law ends farther from the goal than without it
    sc = scenario("panda_pbvs")
    _, still = run_trial(sc)
    _, moved = run_trial(sc.replace(motion=Drift((0.0, 0.05, 0.0), duration=60.0)))
    assert still.converged and still.final_error_px < 1.0
    assert not moved.converged and moved.final_error_px > 5.0


@pytest.mark.parametrize("integration", ["physics", "kinematic"])
def test_each_measurement_shows_the_joints_the_controller_is_given(integration):
    """The recorded true pixels are the target projected from the recorded joint positions (after
    MuJoCo's steps the poses are brought to the state they reached: mj_step leaves them one physics
    step behind, 0.38 px on panda_ibvs)."""
    from qpservo.sim.scenarios import prepare
    from qpservo.spatial import inverse

    sc = scenario("panda_ibvs").replace(steps=12, law="qp", integration=integration)
    setup = prepare(sc)
    try:
        rec, _ = run_trial(sc, 0, setup=setup)
    finally:
        setup.scene.close()
    cam = setup.camera
    for q, uv in zip(rec.q, rec.uv):
        cMo = inverse(setup.robot.fMc(q)) @ setup.wMo
        P = setup.truth.oP @ cMo[:3, :3].T + cMo[:3, 3]
        expected = np.column_stack([cam.u0 + cam.px * P[:, 0] / P[:, 2], cam.v0 + cam.py * P[:, 1] / P[:, 2]])
        np.testing.assert_allclose(uv, expected, atol=1e-6)


def test_a_wrapped_controller_is_given_the_measurement_age(monkeypatch):
    """A controller wrapper taking ``**options`` (the Broyden one) forwards the age to the QP law, so
    compensate_latency takes effect there too."""
    from qpservo.sim import controllers

    ages = []
    call = controllers.QPController.__call__

    def spy(self, *args, **kwargs):
        ages.append(kwargs.get("measurement_age"))
        return call(self, *args, **kwargs)

    monkeypatch.setattr(controllers.QPController, "__call__", spy)
    run_trial(scenario("panda_broyden").replace(law="qp", steps=6, latency_frames=2, compensate_latency=True), 0)
    assert ages[2:] and all(a == pytest.approx(0.08) for a in ages[2:])


def test_a_joint_driven_by_a_motor_is_refused():
    import mujoco

    from qpservo import models
    from qpservo.errors import ModelError
    from qpservo.robot import Robot
    from qpservo.sim.loop import Actuation
    from qpservo.sim.scene import Scene

    scene = Scene("panda_four_points")
    spec = mujoco.MjSpec.from_file(str(scene.path))
    spec.actuators[0].set_to_motor()  # a torque for a rad/s command
    scene.model = spec.compile()
    scene.data = mujoco.MjData(scene.model)
    with pytest.raises(ModelError, match="neither a <velocity> nor a <position>"):
        Actuation(scene, Robot.from_mjcf(models.path("panda")).joint_names)


@pytest.mark.parametrize("actuator", [0, 1])  # a <velocity> and, made so, a <position> actuator
def test_a_geared_actuator_is_refused(actuator):
    import mujoco

    from qpservo import models
    from qpservo.errors import ModelError
    from qpservo.robot import Robot
    from qpservo.sim.loop import Actuation
    from qpservo.sim.scene import Scene

    scene = Scene("panda_four_points")
    spec = mujoco.MjSpec.from_file(str(scene.path))
    if actuator:
        spec.actuators[actuator].set_to_position(kp=100.0)
    spec.actuators[actuator].gear[0] = 2.0  # the joint would follow half the command
    scene.model = spec.compile()
    scene.data = mujoco.MjData(scene.model)
    with pytest.raises(ModelError, match="has gear 2"):
        Actuation(scene, Robot.from_mjcf(models.path("panda")).joint_names)


def test_settings_that_need_two_parts_are_checked_together():
    """config.check_parts: the joint margin against the robot's joint ranges, the field-of-view margin
    against the camera's image, the sensor's depth against what the task builder applies (the
    scenario's construction is where it belongs; each failed only inside run_trial)."""
    from qpservo.sim.config import check_parts

    def check(sc):
        check_parts(sc.scene, sc.target, sc.sensor, sc.controller)

    for sc in SCENARIOS.values():
        check(sc)
    sc = scenario("panda_ibvs")
    # the scenario's construction checks them (they failed only inside run_trial, in a sweep's worker)
    with pytest.raises(InvalidValueError, match="joint_margin 5 .*joint 'panda_joint1'.*less than half"):
        sc.replace(joint_margin=5.0)
    with pytest.raises(InvalidValueError, match=r"fov_margin 1000 .*640 x 480.*\[0, 239.5\)"):
        sc.replace(fov_margin=1000.0)
    with pytest.raises(InvalidValueError, match="depth='desired'"):
        scenario("panda_2half").replace(depth="desired")
    with pytest.raises(InvalidValueError, match="HomographyTwoHalfDTask does not model depth='desired'"):
        scenario("panda_2half_homography").replace(depth="desired")  # it ran as with the true depth


def test_run_scenario_keeps_the_scenarios_law_mode_and_solver_unless_given():
    # its defaults ("qp", "geometric", "daqp") replaced a scenario's own, against its docstring
    own = scenario("panda_ibvs").replace(law="classic", steps=5)
    kept, _ = run_scenario(own)
    classic, _ = run_trial(own, seed=0)
    qp, _ = run_scenario(own, "qp")
    assert np.array_equal(kept.arrays("q_dot_cmd"), classic.arrays("q_dot_cmd"))
    assert not np.allclose(kept.arrays("q_dot_cmd"), qp.arrays("q_dot_cmd"))


def test_a_numpy_switch_or_rate_is_read_as_a_plain_value():
    sc = scenario("panda_ibvs").replace(feedforward=np.bool_(True), drop_rate=np.float32(0.25))
    assert sc.controller.feedforward is True and sc.sensor.drop_rate == 0.25
