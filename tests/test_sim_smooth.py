"""Smoothness of the QP command in the default scenario (panda_ibvs, geometric mode: fast).

The arm passes its elbow singularity (joint 4 at -0.47 rad) at t ~ 1 s. With the law's default damping
mu = 1e-6 the least-squares step there asks up to 27 rad/s of joint 4, the velocity box clips it and the
command flips between +-v_max every step; the scenario's damped least squares (mu = 3e-4) keeps it
smooth (scenarios.py, comment above ``SCENARIOS``).
"""


import numpy as np
import pytest

from qpservo.sim.loop import Record
from qpservo.sim.scenarios import prepare, run_scenario, scenario

#: bounds reached with mu = 3e-4 (16.0 rad/s, 0.25 rad/s); mu = 1e-6 gives 270 rad/s and 4.35 rad/s
TOTAL_VARIATION_MAX = 25.0  # [rad/s]
JUMP_MAX = 0.5  # [rad/s]


@pytest.fixture(scope="module")
def runs():
    sc = scenario("panda_ibvs")
    setup = prepare(sc)
    damped = run_scenario(sc, "qp", "geometric", setup=setup)
    undamped = run_scenario(sc.replace(damping=1e-6), "qp", "geometric", setup=setup)
    setup.scene.close()
    return damped, undamped


def test_qp_command_is_smooth_through_the_elbow_singularity(runs):
    (rec, m), _ = runs
    tv, jump = rec.command_variation()
    assert tv < TOTAL_VARIATION_MAX and jump < JUMP_MAX
    # the shoulder hides one target point for a few steps near t = 1.2 s (panda_self_occlusion avoids
    # it): the lost point is extrapolated for up to 5 frames, so losing and finding it again does not
    # jerk the command (without it: 0.56 and 0.50 rad/s at the two changes)
    seen = np.isfinite(rec.arrays("uv_measured")[:, :, 0]).sum(axis=1)
    jumps = np.abs(np.diff(rec.arrays("q_dot_cmd"), axis=0)).max(axis=1)
    changed = seen[1:] != seen[:-1]
    assert changed.sum() == 2 and jumps[changed].max() < 0.2
    assert m.converged and m.converged_at < 7.0 and m.steps_violated == 0 and m.lost_steps == 0
    # the arm still goes near the singularity, and the elbow command never reverses at its velocity limit
    q4 = rec.arrays("q")[:, 3]
    assert np.min(np.abs(q4 + 0.467)) < 0.1
    q4_dot = rec.arrays("q_dot_cmd")[:, 3]
    v_max = 2.175
    assert not np.any((np.abs(q4_dot[1:]) > 0.99 * v_max) & (q4_dot[1:] * q4_dot[:-1] < 0))


def test_the_old_damping_chatters_at_the_singularity(runs):
    """The bound above fails with the law's default damping: joint 4 bangs between +-v_max."""
    _, (rec, m) = runs
    tv, jump = rec.command_variation()
    assert tv > 10 * TOTAL_VARIATION_MAX and jump > 2 * 2.175 - 0.1
    q4_dot = rec.arrays("q_dot_cmd")[:, 3]
    flips = (np.abs(q4_dot[1:]) > 0.99 * 2.175) & (q4_dot[1:] * q4_dot[:-1] < 0)
    assert flips.sum() >= 10
    t_flips = rec.arrays("t")[1:][flips]
    assert 0.9 < t_flips.min() and t_flips.max() < 1.7
    assert m.converged  # it still converges: the chatter is the only defect


def test_command_variation_of_a_record():
    rec = Record(q_dot_cmd=[np.zeros(2), np.array([1.0, -0.5]), np.array([0.5, -0.5])])
    assert rec.command_variation() == pytest.approx((2.0, 1.0))
    assert Record(q_dot_cmd=[np.ones(2)]).command_variation() == (0.0, 0.0)
