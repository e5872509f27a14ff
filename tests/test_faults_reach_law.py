"""Faults reach the law where they apply, and with the matching Uncertainty (or latency compensation) the
QP law holds the true field of view and the joint limits under each of them (MuJoCo, shortened runs)."""

from __future__ import annotations

import numpy as np
import pytest

from qpservo.bench.faults import MATCHING, fault_changes
from qpservo.sim.scenarios import run_trial, scenario
from qpservo.uncertainty import Uncertainty

#: fault -> (sensor fields, the matching controller fields): the fault suite's own (one place)
FAULTS = {fault: (fault_changes(fault), stated) for fault, stated in MATCHING.items()}
SCENARIOS = ("panda_pbvs", "panda_ibvs", "eye_to_hand")
STEPS = 80  # the constraints are at stake early: the PBVS marker leaves the classic law's image 0.12 s in


@pytest.mark.parametrize("name", SCENARIOS)
def test_matching_uncertainty_holds_the_true_field_of_view_and_joint_limits(name):
    base = scenario(name).replace(steps=STEPS)
    for fault, (sensor, fix) in FAULTS.items():
        rec, m = run_trial(base.replace(**sensor, **fix))
        assert m.fov_violations == 0 and m.joint_violations == 0, (name, fault, m.worst_fov_margin_px)
        assert m.lost_steps == 0, (name, fault)
        # closed loop, not a frozen robot: the task error decreases (PBVS's pixel error first grows)
        assert rec.error_norm[-1] < 0.8 * rec.error_norm[0], (name, fault)
        assert set(m.statuses) <= {"optimal", "relaxed"}, (name, fault, m.statuses)


@pytest.mark.parametrize("name, fault, steps", [
    ("panda_pbvs", "latency 3 frames", 40),
    ("panda_pbvs", "focal length +20 %", 40),
    ("eye_to_hand", "hand-eye 5 deg / 2 cm", 30),
    ("panda_ibvs", "depth -50 %", 30),
])
def test_matching_uncertainty_holds_the_true_field_of_view_in_image_mode(name, fault, steps):
    sensor, fix = FAULTS[fault]
    rec, m = run_trial(scenario(name).replace(mode="image", steps=steps, **sensor, **fix))
    assert m.fov_violations == 0 and m.joint_violations == 0 and m.lost_steps == 0
    assert rec.error_px[-1] < rec.error_px[0]


def _commands(sc):
    rec, _ = run_trial(sc)
    return rec.arrays("q_dot_cmd")


@pytest.mark.parametrize("name, changes", [
    ("panda_pbvs", dict(noise_px=2.0)),  # the pose is re-estimated from the noisy corners (geometric too)
    ("panda_pbvs", dict(focal_scale=1.2)),  # ... through the law's intrinsics
    ("panda_pbvs", dict(principal_point_offset=(10.0, 10.0))),
    ("eye_to_hand", fault_changes("hand-eye 5 deg / 2 cm")),  # the fixed camera's extrinsics error
    ("panda_ibvs", dict(focal_scale=1.2)),
])
@pytest.mark.parametrize("law", ["classic", "qp"])
def test_a_fault_that_applies_changes_the_run(name, changes, law):
    base = scenario(name).replace(steps=25, law=law)
    nominal, faulty = _commands(base), _commands(base.replace(**changes))
    assert nominal.shape == faulty.shape
    assert np.abs(nominal - faulty).max() > 1e-3


def test_pbvs_intrinsics_error_biases_the_estimated_pose_and_ibvs_still_converges_exactly():
    """PBVS servoes the pose solvePnP estimates through the wrong intrinsics: it converges to a biased
    pose (image error left); IBVS, whose desired image is taught in pixels through the same camera,
    reaches the true desired image."""
    _, pbvs = run_trial(scenario("panda_pbvs").replace(focal_scale=1.2))
    _, ibvs = run_trial(scenario("panda_ibvs").replace(focal_scale=1.2))
    assert pbvs.final_error_px > 10.0 and pbvs.fov_violations == 0
    assert ibvs.converged and ibvs.final_error_px < 1.0


def test_occlusion_rows_with_the_focal_uncertainty_keep_the_true_points_in_sight():
    """panda_occlusion with the law's focal lengths 20 % long: the pole's believed image is off, and the
    plain rows let a point pass behind it; the rows tightened for the stated focal error do not."""
    sc = scenario("panda_occlusion").replace(focal_scale=1.2)
    _, plain = run_trial(sc)
    _, tightened = run_trial(sc.replace(uncertainty=Uncertainty(focal=0.2)))
    assert plain.occluded_steps > 5
    assert tightened.occluded_steps == 0 and tightened.fov_violations == 0 and tightened.joint_violations == 0
    assert tightened.converged
