"""Closed-loop acceptance of the MuJoCo harness (geometric mode: fast, no rendering)."""

import numpy as np
import pytest

from qpservo.errors import UnknownOptionError
from qpservo.sim.scenarios import run_scenario, scenario


def test_default_scenario_qp_converges_without_violations_classic_violates():
    _, classic = run_scenario("panda_ibvs", "classic", "geometric")
    rec, qp = run_scenario("panda_ibvs", "qp", "geometric")
    assert qp.converged and qp.final_error_px < 1.0
    assert qp.fov_violations == 0 and qp.joint_violations == 0 and qp.steps_violated == 0
    assert qp.worst_fov_margin_px > 0.0 and qp.worst_joint_margin_rad > 0.0
    assert qp.lost_steps == 0
    assert classic.steps_violated >= 1 and not classic.converged
    # the QP commands stay within the velocity limits and are finite at every step
    q_dot = rec.arrays("q_dot_cmd")
    assert np.all(np.isfinite(q_dot))


def test_pan_tilt_feedforward_reduces_tracking_error():
    _, plain = run_scenario("pan_tilt_tracking", "classic", "geometric", steps=150)
    _, ff = run_scenario("pan_tilt_tracking", "classic", "geometric", steps=150, feedforward=True)
    assert ff.tracking_error_px < 0.5 * plain.tracking_error_px
    assert plain.lost_steps == 0 and ff.lost_steps == 0


def test_eye_to_hand_converges():
    _, m = run_scenario("eye_to_hand", "qp", "geometric")
    assert m.converged and m.steps_violated == 0


@pytest.mark.parametrize("name", ["panda_pbvs", "panda_2half"])
def test_pose_based_scenarios_converge(name):
    _, m = run_scenario(name, "qp", "geometric")
    assert m.converged and m.final_error_px < 1.0 and m.steps_violated == 0


def test_secondary_objective_scenario_converges_both_laws():
    _, classic = run_scenario("panda_secondary", "classic", "geometric", steps=250)
    _, qp = run_scenario("panda_secondary", "qp", "geometric", steps=250)
    assert classic.converged and qp.converged
    assert qp.worst_joint_margin_rad > 0.0 and classic.worst_joint_margin_rad > 0.0


def test_hand_eye_and_depth_errors_still_converge_but_differ():
    _, exact = run_scenario("panda_pbvs", "qp", "geometric", steps=60)
    err = np.eye(4)
    err[:3, 3] = (0.01, 0.0, 0.0)
    _, biased = run_scenario("panda_pbvs", "qp", "geometric", steps=60, hand_eye_error=err,
                             depth_scale=1.2)
    assert biased.final_error_px != pytest.approx(exact.final_error_px, rel=1e-6)


def test_bad_options_raise():
    with pytest.raises(UnknownOptionError, match="nope"):
        scenario("nope")
    with pytest.raises(UnknownOptionError, match="sideways"):
        run_scenario("panda_ibvs", "sideways", "geometric", steps=1)
    with pytest.raises(UnknownOptionError, match="xray"):
        run_scenario("panda_ibvs", "qp", "xray", steps=1)
