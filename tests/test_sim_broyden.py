"""Scenario panda_broyden (MuJoCo physics with the actuators): both laws servo on the Broyden estimate
with unknown depth and intrinsics off by 20 %, its true Jacobian checked by finite differences, the
harness controller's handling of lost measurements, the example and the demo."""

import importlib.util
import json
from pathlib import Path

import numpy as np
import pytest

from qpservo.errors import InvalidValueError, UnknownOptionError
from qpservo.estimation import EstimatedInteraction, EstimatedTask
from qpservo.features import ImagePoint
from qpservo.sim import scenarios_broyden as sb
from qpservo.sim.controllers import Command
from qpservo.sim.scenarios import SCENARIOS, law_camera, prepare, run_trial
from qpservo.task import VisualTask

EXAMPLES = Path(__file__).resolve().parents[1] / "examples"


@pytest.fixture(scope="module")
def comparison():
    """Both laws, analytic then Broyden, geometric measurements, the scenario's 200 steps."""
    return {m.name: (rec, m, je) for rec, m, je in sb.compare("geometric")}


def test_the_scenario_is_registered_with_unknown_depth_and_intrinsics():
    sc = SCENARIOS[sb.NAME]
    assert sc is sb.PANDA_BROYDEN
    assert sc.sensor.depth == "desired" and sc.sensor.focal_scale == pytest.approx(1.2)
    assert isinstance(sc.controller.jacobian, sb.Broyden) and sc.controller.jacobian.space == "camera"
    assert isinstance(sc.replace(law="classic"), sb.BroydenScenario)  # replace keeps the scenario's figure


def test_true_jacobian_matches_central_differences_of_the_simulated_features():
    """The law's normalized coordinates of the true pixels (MuJoCo's camera, the law's intrinsics)
    differentiated over q against true_task_jacobian (pinocchio and the formula)."""
    sc = sb.PANDA_BROYDEN
    setup = prepare(sc)
    try:
        law = law_camera(setup.camera, sc.sensor)
        scene, truth = setup.scene, setup.truth
        joints = [scene.model.joint(name).qposadr[0] for name in setup.robot.joint_names]

        def features(q):
            scene.data.qpos[joints] = q
            scene.forward()
            uv, _, _ = truth.project(truth.true_pose())
            return np.column_stack(law.pixel_to_normalized(uv[:, 0], uv[:, 1])).ravel()

        rng = np.random.default_rng(0)
        h = 1e-6
        for _ in range(3):
            q = setup.q0 + 0.05 * rng.normal(size=setup.robot.nq)
            fd = np.column_stack([(features(q + h * d) - features(q - h * d)) / (2 * h)
                                  for d in np.eye(setup.robot.nq)])
            J = sb.true_task_jacobian(setup, sc.sensor, q)
            np.testing.assert_allclose(J, fd, atol=2e-6 * np.abs(J).max())
    finally:
        setup.scene.close()


@pytest.mark.parametrize("law", ["classic", "qp"])
def test_both_laws_converge_on_the_estimate_and_it_predicts_the_motion_better(comparison, law):
    rec, m, je = comparison[f"{law} Broyden"]
    _, m_analytic, je_analytic = comparison[f"{law} analytic"]
    assert m.converged and m.final_error_px < 0.2 and m.steps_violated == 0 and m.lost_steps == 0
    assert m.converged_at < m_analytic.converged_at  # converges sooner than on the guessed model
    err = rec.arrays("error_norm")
    windows = err[: len(err) // 20 * 20].reshape(-1, 20).mean(axis=1)
    assert np.all(np.diff(windows) < 0)  # the error decreases, window after window
    # the Jacobian the law used: the estimate replaced the analytic one from the second step
    np.testing.assert_allclose(rec.task_jacobian[0], comparison[f"{law} analytic"][0].task_jacobian[0])
    assert np.abs(rec.task_jacobian[5] - comparison[f"{law} analytic"][0].task_jacobian[5]).max() > 1e-3
    # predicts the commanded feature rate 3 times better (median over the run) than the analytic
    # Jacobian at the guessed depth and intrinsics, which is 19 % off
    assert je_analytic.summary()["rate_median"] > 0.15
    assert je.summary()["rate_median"] < je_analytic.summary()["rate_median"] / 3
    assert m.max_command_jump < 0.1  # no burst (camera space keeps the rank of L J_c)


def test_the_joint_space_estimate_bursts_with_the_classic_law_but_not_the_qp():
    """Documented behaviour (qpservo.estimation, "Joint or camera space"): with actuator dynamics the
    joint-space estimate gains a tiny spurious singular value along the arm's self-motion, which the
    classic law's pseudo-inverse turns into a command burst; the QP law's damping bounds it."""
    sc = sb.PANDA_BROYDEN.replace(jacobian=sb.Broyden(space="joint"), steps=40)
    results = {m.name: (rec, m) for rec, m, _ in sb.compare("geometric", scenario=sc)}
    rec, m = results["classic Broyden"]
    assert m.max_command_jump > 1.0
    assert np.linalg.svd(rec.task_jacobian[-1], compute_uv=False)[-1] > 1e-6
    assert results["qp Broyden"][1].max_command_jump < 0.1
    assert results["classic analytic"][1].max_command_jump < 0.1


def test_broyden_configuration_is_checked():
    with pytest.raises(UnknownOptionError, match="joint, camera"):
        sb.Broyden(space="world")
    with pytest.raises(InvalidValueError, match="forgetting"):
        sb.Broyden(forgetting=2.0)
    with pytest.raises(InvalidValueError, match="min_excitation"):
        sb.Broyden(min_excitation=-1.0)


class _Recorder:
    """A harness controller that records the task it was given and answers a fixed Jacobian."""

    name = "recorder"

    def __init__(self, J):
        self.J, self.tasks = J, []

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None):
        self.tasks.append(task)
        return Command(np.zeros(7), "ok", J=self.J)


@pytest.mark.parametrize("space", ["joint", "camera"])
def test_the_controller_skips_lost_measurements_and_serves_the_rows_it_has(space):
    sc = sb.PANDA_BROYDEN
    setup = prepare(sc)
    try:
        robot = setup.robot
        builder = sc.controller.task(law_camera(setup.camera, sc.sensor), depth="desired", true_camera=setup.camera)
        builder.set_desired(setup.cdMo, setup.truth.oP)
        inner = _Recorder(np.ones((8, 7)))
        ctrl = sb.Broyden(space=space).wrap(inner, setup)

        def task_at(q, visible=None):
            uv = setup.truth.project(np.linalg.inv(robot.fMc(q)) @ setup.wMo)[0]
            xy = np.column_stack(builder.camera.pixel_to_normalized(uv[:, 0], uv[:, 1]))
            task = VisualTask()
            if visible is None:
                task.add(ImagePoint(xy[:, 0], xy[:, 1], builder.Z_desired), builder.desired)
            else:
                m = np.asarray(visible)
                task.add(ImagePoint(xy[m, 0], xy[m, 1], builder.Z_desired[m]), builder.desired, visible=m)
            return task

        q = setup.q0.copy()
        ctrl(task_at(q), robot, q)  # the first step: the analytic law, the estimate starts
        assert inner.tasks[-1].__class__ is VisualTask
        est = ctrl.estimator
        J0 = est.J.copy()
        if space == "joint":
            np.testing.assert_array_equal(J0, inner.J)  # started from the Jacobian the law used
        q1 = q + 0.01
        ctrl(task_at(q1), robot, q1)
        assert est.updates == 1
        q2 = q1 + 0.01
        ctrl(task_at(q2, [True, False, True, True]), robot, q2)  # a point lost: no update
        assert est.updates == 1
        served = inner.tasks[-1]
        assert isinstance(served, EstimatedInteraction if space == "camera" else EstimatedTask)
        rows = [0, 1, 4, 5, 6, 7]
        if space == "camera":
            np.testing.assert_array_equal(served.interaction_matrix(), est.J[rows])
        else:
            np.testing.assert_array_equal(served.joint_jacobian, est.J[rows])
        q3 = q2 + 0.01
        ctrl(task_at(q3), robot, q3)  # the secant over the gap, from q1
        assert est.updates == 2
    finally:
        setup.scene.close()


def test_example_10_writes_its_plots_and_metrics(tmp_path):
    spec = importlib.util.spec_from_file_location("ex10", EXAMPLES / "10_panda_broyden.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    rows = module.main(["--out", str(tmp_path), "--steps", "30"])
    assert [r["name"] for r in rows] == ["classic analytic", "classic Broyden", "qp analytic", "qp Broyden"]
    for r in rows:
        assert r["steps"] == 30 and r["steps_violated"] == 0 and r["lost_steps"] == 0
        assert np.isfinite(r["final_error_px"]) and r["final_error_px"] < 170.0  # from about 170 px
    saved = json.loads((tmp_path / "10_panda_broyden_metrics.json").read_text())
    assert saved[1]["jacobian"]["rate_median"] < saved[0]["jacobian"]["rate_median"]
    for name in ("10_panda_broyden.png", "10_panda_broyden_jacobian.png"):
        assert (tmp_path / name).stat().st_size > 10_000


def test_demo_runs_the_scenario_in_image_mode_briefly(tmp_path):
    from qpservo.sim import demo

    args = demo.argparse.Namespace(scenario=sb.NAME, law="both", solver="daqp", mode="image",
                                   out=str(tmp_path), steps=8, video=False)
    assert demo.main(args) == 0
    metrics = json.loads((tmp_path / f"{sb.NAME}_metrics.json").read_text())
    assert [m["name"] for m in metrics] == ["classic", "qp"]
    for m in metrics:
        assert m["steps"] == 8 and m["lost_steps"] == 0 and m["steps_violated"] == 0
    for name in (f"{sb.NAME}.png", f"{sb.NAME}_jacobian.png"):  # the scenario's figure adds the Jacobians
        assert (tmp_path / name).stat().st_size > 10_000


@pytest.mark.parametrize("space", ["joint", "camera"])
def test_eye_to_hand_servoes_on_the_estimate_too(space):
    """The hook is the scenario's controller configuration: the fixed camera's eye-to-hand Jacobian
    (through the context, with the scenario's fMc) is what the camera-space estimate is composed with."""
    sc = SCENARIOS["eye_to_hand"].replace(law="qp", focal_scale=1.2)
    rec_a, m_a = run_trial(sc)
    rec, m = run_trial(sc.replace(jacobian=sb.Broyden(space=space)))
    assert m.converged and m.steps_violated == 0 and m.lost_steps == 0
    assert m.converged_at < m_a.converged_at
    np.testing.assert_allclose(rec.task_jacobian[0], rec_a.task_jacobian[0])
    assert np.abs(rec.task_jacobian[10] - rec_a.task_jacobian[10]).max() > 1e-3
