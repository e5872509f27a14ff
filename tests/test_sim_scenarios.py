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
    # every step solved the QP with its limits hard: no relaxed limit, no safe stop (the loop clips and
    # cleans the command it records, so the record's q_dot alone could not show a failed solve)
    assert qp.statuses == {"optimal": qp.steps}
    assert rec.arrays("q_dot_cmd").shape == (qp.steps, 7)


def test_pan_tilt_feedforward_reduces_tracking_error():
    _, plain = run_scenario("pan_tilt_tracking", "classic", "geometric", steps=150)
    _, ff = run_scenario("pan_tilt_tracking", "classic", "geometric", steps=150, feedforward=True)
    assert ff.tracking_error_px < 0.5 * plain.tracking_error_px
    assert plain.lost_steps == 0 and ff.lost_steps == 0


def test_eye_to_hand_converges():
    _, m = run_scenario("eye_to_hand", "qp", "geometric")
    assert m.converged and m.steps_violated == 0


def test_pbvs_classic_loses_the_marker_qp_keeps_it_in_view():
    """The PBVS start (145 deg rotation, marker off-centre) was chosen for this difference.

    Shortened runs (50 Hz): the classic law's marker is outside the image from step 6 to 66, 100 steps
    see it; the QP law converges at 6.5 s and both 2-1/2D runs at 6.0 s, 360 and 350 steps (7.2 s, 7 s)
    hold them converged past it."""
    sc = scenario("panda_pbvs")
    _, classic = run_scenario("panda_pbvs", "classic", "geometric", steps=100)
    _, qp = run_scenario("panda_pbvs", "qp", "geometric", steps=360)
    assert classic.worst_fov_margin_px < -50.0 and classic.fov_violations >= 30
    assert qp.converged and qp.final_error_px < 1.0 and qp.steps_violated == 0
    assert qp.worst_fov_margin_px >= sc.fov_margin - 1.0  # the limit holds, up to the damper's lag
    # 2-1/2D servoes the image point of the marker centre: in view with both laws from the same start
    for law in ("classic", "qp"):
        _, half = run_scenario("panda_2half", law, "geometric", steps=350)
        assert half.converged and half.steps_violated == 0 and half.worst_fov_margin_px > sc.fov_margin


def test_secondary_objective_keeps_a_joint_margin_the_redundancy_law_does_not():
    """Joint 7 starts 0.21 rad from its upper limit; the desired pose needs it past the limit unless the
    self-motion helps (scenario panda_secondary). 250 of its 300 steps (50 Hz): both converging laws
    converge at 4.2 s, the classic law meets the limit at step 89 and stalls 7 px away at 5 s."""
    sc = scenario("panda_secondary")
    rec_c, classic = run_scenario(sc, "classic", "geometric", steps=250)
    _, jla = run_scenario(sc, "redundancy", "geometric", steps=250)
    rec_q, qp = run_scenario(sc, "qp", "geometric", steps=250)
    start_margin = rec_q.q_max[6] - rec_q.arrays("q")[0, 6]
    assert start_margin == pytest.approx(0.212, abs=2e-3)
    # the minimum-norm law runs joint 7 into its limit and stalls short of the goal
    assert classic.worst_joint_margin_rad < 0.005 and classic.joint_violations > 0 and not classic.converged
    assert np.argmin(np.min(rec_c.q_max - rec_c.arrays("q"), axis=0)) == 6
    # ViSP's joint-limit avoidance converges but comes much closer to the limit than the QP law
    assert jla.converged and jla.worst_joint_margin_rad < qp.worst_joint_margin_rad - 0.05
    # the QP law keeps its start margin and converges with no violation: the self-motion did the rest
    assert qp.converged and qp.steps_violated == 0
    assert qp.worst_joint_margin_rad > start_margin - 0.01


def test_hand_eye_and_depth_errors_still_reduce_the_error_but_differ():
    rec_exact, exact = run_scenario("panda_pbvs", "qp", "geometric", steps=60)
    err = np.eye(4)
    err[:3, 3] = (0.01, 0.0, 0.0)
    rec_biased, biased = run_scenario("panda_pbvs", "qp", "geometric", steps=60, hand_eye_error=err,
                                      depth_scale=1.2)
    for rec, m in ((rec_exact, exact), (rec_biased, biased)):
        e = rec.arrays("error_norm")
        assert e[-1] < 0.4 * e[0]  # 1.2 s at lambda = 1/s: e^-1.2 = 0.30
        assert m.steps_violated == 0 and m.lost_steps == 0
    assert biased.final_error_px != pytest.approx(exact.final_error_px, rel=1e-6)


def test_bad_options_raise():
    with pytest.raises(UnknownOptionError, match="nope"):
        scenario("nope")
    with pytest.raises(UnknownOptionError, match="sideways"):
        run_scenario("panda_ibvs", "sideways", "geometric", steps=1)
    with pytest.raises(UnknownOptionError, match="xray"):
        run_scenario("panda_ibvs", "qp", "xray", steps=1)
