"""A copied law (``copy.deepcopy``, pickle) is an independent law that commands what the original
would: the assemblies, the second level and the solvers' setups are made again at its first step
(numpy copies the buffer's views as separate arrays, and DAQP's C structs cannot be copied)."""

from __future__ import annotations

import copy
import pickle

import numpy as np
import pytest

import qpservo as qs
from qpservo.qp import available_solvers, composed

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def task():
    cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    d = qs.ImagePoint.from_points(cP)
    t = qs.VisualTask()
    t.add(qs.ImagePoint(d.x + 0.05, d.y - 0.025, d.Z), d)
    return t


def law(robot, solver, damping):
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, margin=20.0)]
    return qs.QPLaw(gain=4.0, dt=0.01, solver=solver, limits=limits, damping=damping)


CASES = [(solver, 1e-6) for solver in available_solvers()] + [("daqp", 0.0), ("quadprog", 0.0)]


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
@pytest.mark.parametrize(("solver", "damping"), CASES)  # weighted; strict priorities (two levels)
def test_a_copied_law_commands_what_the_original_does(robot, solver, how, damping, monkeypatch):
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)  # the copied law was composed
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", False)
    original, t = law(robot, solver, damping), task()
    for i in range(3):
        original.step(t, robot, robot.q_home + 0.01 * i)
    twin = copy.deepcopy(original) if how == "deepcopy" else pickle.loads(pickle.dumps(original))
    for i in range(3):  # a new state: the copy's problem is its own, filled from this step
        q = robot.q_home + 0.2 + 0.02 * i
        a, b = twin.step(t, robot, q), original.step(t, robot, q)
        # OSQP and ProxQP start cold in the copy: their answers move within their tolerance along
        # directions the damping barely weighs
        np.testing.assert_allclose(a.q_dot, b.q_dot, atol=1e-4 if solver in ("osqp", "proxqp") else 1e-12)
        assert a.status == b.status
    twin.limits[1].v_max = np.full(robot.nq, 1e-3)  # the copy's terms are its own
    assert np.abs(twin.step(t, robot, robot.q_home).q_dot).max() <= 1e-3 + 1e-12
    assert np.abs(original.step(t, robot, robot.q_home).q_dot).max() > 1e-2
