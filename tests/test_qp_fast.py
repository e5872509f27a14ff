"""The fast path is chosen automatically by QPLaw and solves the same QP as the generic builder."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.features.projection import transform_points
from qpservo.spatial import inverse


@pytest.fixture(scope="module")
def setup():
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera()
    a, Z = 0.1, 0.5
    goal = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    wP = transform_points(robot.fMc(robot.q_home), goal)
    return robot, camera, wP, qs.ImagePoint.from_points(goal)


def make_law(robot, camera, fast_path=True, gain=40.0, **kwargs):
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
              qs.FieldOfViewLimit(camera, margin=20.0)]
    return qs.QPLaw(gain=gain, dt=0.01, solver="daqp", limits=limits, fast_path=fast_path, **kwargs)


@pytest.mark.parametrize("gain", [40.0, qs.AdaptiveGain(80.0, 20.0, 400.0)])
def test_fast_path_matches_generic_path_including_active_limits(setup, gain):
    robot, camera, wP, desired = setup
    fast, generic = make_law(robot, camera, gain=gain), make_law(robot, camera, gain=gain, fast_path=False)
    rng = np.random.default_rng(0)
    n_active = n_tested = 0
    while n_tested < 12:
        q = np.clip(robot.q_home + rng.normal(0, 0.15, robot.nq), robot.q_min + 1e-3, robot.q_max - 1e-3)
        cP = transform_points(inverse(robot.fMc(q)), wP)
        if np.any(cP[:, 2] < 0.05):
            continue
        current = qs.ImagePoint.from_points(cP)
        if not camera.contains(current.pixels(camera), margin=20.0).all():
            continue  # hard FoV infeasible at this draw: both relax (tested elsewhere)
        n_tested += 1
        task = qs.VisualTask()
        task.add(current, desired)
        a, b = fast.step(task, robot, q), generic.step(task, robot, q)
        assert a.fast_path and not b.fast_path
        assert a.status == b.status == "optimal"
        np.testing.assert_allclose(a.q_dot, b.q_dot, atol=1e-7)
        # the fast step's problem, rebuilt on demand, is the generic one
        np.testing.assert_allclose(a.problem.H, b.problem.H, atol=1e-12)
        assert a.active == b.active
        n_active += bool(b.active)
    assert n_active > 0  # some draws do hit a limit, so the comparison covers active sets


def test_fast_kernel_interaction_matrix_equals_feature(setup):
    robot, camera, wP, desired = setup
    law = make_law(robot, camera)
    cP = transform_points(inverse(robot.fMc(robot.q_home + 0.05)), wP)
    current = qs.ImagePoint.from_points(cP)
    task = qs.VisualTask()
    task.add(current, desired)
    law.step(task, robot, robot.q_home + 0.05)
    np.testing.assert_allclose(law._kernel.interaction_matrix(current.x, current.y, current.Z),
                               current.interaction_matrix(), atol=1e-14)


@pytest.mark.parametrize(
    "kwargs, task_kind",
    [({"solver": "proxqp"}, "current"), ({"damping": 0.0}, "current"), ({}, "mean"),
     ({"limits_soft": True}, "current")],
)
def test_fast_path_not_taken_outside_its_structure(setup, kwargs, task_kind):
    robot, camera, wP, desired = setup
    soft = kwargs.pop("limits_soft", False)
    limits = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(camera, soft=soft)]
    args = {"gain": 0.5, "dt": 0.01, "solver": "daqp", **kwargs}
    law = qs.QPLaw(limits=limits, **args)
    cP = transform_points(inverse(robot.fMc(robot.q_home)), wP)
    task = qs.VisualTask(task_kind)
    task.add(qs.ImagePoint.from_points(cP), desired)
    assert not law.step(task, robot, robot.q_home).fast_path


@pytest.mark.parametrize("kwargs", [{"weight": 1e-7}, {"weight": np.linspace(0.5, 2.0, 8)},
                                    {"solver_options": {"primal_tol": 1e-3}}])
def test_weight_and_solver_options_leave_the_fast_path(setup, kwargs):
    """The kernel solves the unit-weight QP with DAQP's defaults: any other law takes the generic path,
    so the answer is the same with and without ``fast_path`` (it was not, for a weight, before)."""
    robot, camera, wP, desired = setup
    q = robot.q_home.copy()
    q[6] += 0.3
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)), desired)
    a = make_law(robot, camera, gain=0.5, **kwargs).step(task, robot, q)
    b = make_law(robot, camera, gain=0.5, fast_path=False, **kwargs).step(task, robot, q)
    assert not a.fast_path and a.status == b.status == "optimal"
    np.testing.assert_array_equal(a.q_dot, b.q_dot)
    if np.ndim(kwargs.get("weight")) == 0 and "weight" in kwargs:  # W = 1e-7 against damping 1e-6
        unit = make_law(robot, camera, gain=0.5).step(task, robot, q)
        assert np.max(np.abs(unit.q_dot - b.q_dot)) > 1e-2  # so the fast path's answer was wrong


def test_infeasible_fast_step_falls_back_to_relaxed(setup):
    robot, camera, wP, desired = setup
    law = make_law(robot, camera)
    q = robot.q_home.copy()
    q[0] = robot.q_max[0] + 0.5  # past its limit: the damper asks for more than v_max, the hard box is empty
    cP = transform_points(inverse(robot.fMc(q)), wP)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    step = law.step(task, robot, q)
    assert not step.fast_path and step.status in ("relaxed", "safe_stop")
    assert np.all(np.isfinite(step.q_dot)) and np.all(np.abs(step.q_dot) <= robot.v_max + 1e-9)


def test_non_finite_q_on_the_fast_path_raises_the_generic_error(setup):
    robot, camera, wP, desired = setup
    law = make_law(robot, camera)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(robot.q_home)), wP)), desired)
    q = robot.q_home.copy()
    q[2] = np.nan
    with pytest.raises(qs.NonFiniteError):
        law.step(task, robot, q)
    with pytest.raises(qs.InvalidShapeError):
        law.step(task, robot, q[:5])


def test_compiled_and_numpy_builds_are_the_same_qp(setup):
    from qpservo.qp.fast import PointServoQP, compiled_fill

    if compiled_fill() is None:
        pytest.fail("numba is a dependency of qpservo (pyproject.toml): the compiled build must be importable")
    robot, camera, wP, desired = setup
    law = make_law(robot, camera)
    limits = law._fast_limits
    compiled = PointServoQP(robot, 4, *limits, gain=40.0, dt=0.01, compiled=True)
    numpy_build = PointServoQP(robot, 4, *limits, gain=40.0, dt=0.01, compiled=False)
    for kernel in (compiled, numpy_build):
        kernel.set_desired(desired.x, desired.y)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = robot.q_home + rng.normal(0, 0.1, robot.nq)
        point = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
        x1 = compiled.step(q, point.value, point.Z)
        x2 = numpy_build.step(q, point.value, point.Z)
        assert compiled.exitflag == numpy_build.exitflag >= 1
        np.testing.assert_allclose(compiled.upper, numpy_build.upper, atol=1e-12)
        np.testing.assert_allclose(compiled.lower, numpy_build.lower, atol=1e-12)
        np.testing.assert_allclose(compiled.G, numpy_build.G, atol=1e-12)
        np.testing.assert_allclose(x1, x2, atol=1e-9)
