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


def test_work_buffer_views_are_contiguous_and_disjoint(setup):
    """H, c, G, upper and lower are handed to DAQP as they are: each a contiguous view of ``work``."""
    from qpservo.qp.fast import PointServoQP, split_work, work_size

    robot, camera, wP, desired = setup
    n, k = robot.nq, 8
    work = np.zeros(work_size(n, k))
    views = split_work(work, n, k)
    assert [v.shape for v in views] == [(k, n), (n, n), (n,), (k, n), (n + k,), (n + k,)]
    for i, v in enumerate(views):
        assert v.flags.c_contiguous and np.shares_memory(v, work)
        v[...] = i + 1
    assert np.all(work > 0)  # the views cover the buffer, and (values i + 1 kept) do not overlap
    assert sorted(np.unique(work).tolist()) == list(range(1, 7))
    point_qp = PointServoQP(robot, 4, *make_law(robot, camera)._fast_limits)
    for array in (point_qp.H, point_qp.c, point_qp.G, point_qp.upper, point_qp.lower):
        assert np.shares_memory(array, point_qp.work)


@pytest.mark.parametrize("compiled", [True, False])
def test_fast_bounds_are_the_dampers_the_box_and_the_image(setup, compiled):
    """The one bound form min(a - b z, cap), max(l - b z, -cap) of the constant block gives the
    formulas of the module docstring, row by row."""
    from qpservo.qp.fast import PointServoQP

    robot, camera, wP, desired = setup
    position, velocity, fov = make_law(robot, camera)._fast_limits
    dt = 0.01
    kernel = PointServoQP(robot, 4, position, velocity, fov, gain=40.0, dt=dt, compiled=compiled)
    kernel.set_desired(desired.x, desired.y)
    q = robot.q_home + 0.05
    point = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
    kernel.step(q, point.value, point.Z)
    n, kq = robot.nq, position.gain / dt
    np.testing.assert_allclose(kernel.upper[:n], np.minimum(velocity.v_max, kq * (position.q_max - q)))
    np.testing.assert_allclose(kernel.lower[:n], np.maximum(-velocity.v_max, kq * (position.q_min - q)))
    pixels = point.pixels(camera).reshape(-1)
    np.testing.assert_allclose(kernel.upper[n:], fov.gain * (np.tile(fov.upper, 4) - pixels))
    np.testing.assert_allclose(kernel.lower[n:], fov.gain * (np.tile(fov.lower, 4) - pixels))
    np.testing.assert_allclose(kernel.s_desired, desired.value)


def test_fast_step_command_is_a_copy_and_the_problem_is_built_on_access(setup):
    robot, camera, wP, desired = setup
    law = make_law(robot, camera)
    q = robot.q_home + 0.05
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)), desired)
    step = law.step(task, robot, q)
    assert step.fast_path and step.status == "optimal" and step.slack.size == 0
    assert step._problem is None  # nothing built in the step itself
    kept = law.q_dot_prev.copy()
    step.q_dot[:] = 1e3  # the caller edits its command: the law's memory of it does not change
    np.testing.assert_array_equal(law.q_dot_prev, kept)
    q[:] = 0.0  # nor does editing q after the step change the rebuilt problem's state
    np.testing.assert_allclose(step.state.q, robot.q_home + 0.05)
    assert step.problem.H.shape == (robot.nq, robot.nq)


# -- the per-step feature update (ImagePoint.from_points, VisualTask.update) ---------------------

def test_from_points_is_the_projection_and_warns_for_nothing(setup):
    import warnings

    cP = np.array([[0.1, -0.2, 0.5], [0.0, 0.3, 2.0], [-0.4, 0.1, 1e-3]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        point = qs.ImagePoint.from_points(cP)
    np.testing.assert_array_equal(point.x, cP[:, 0] / cP[:, 2])
    np.testing.assert_array_equal(point.y, cP[:, 1] / cP[:, 2])
    np.testing.assert_array_equal(point.Z, cP[:, 2])
    cP[0, 2] = 7.0  # the feature keeps its own depths
    assert point.Z[0] == 0.5
    with pytest.raises(ValueError):
        point.value[0] = 1.0  # read-only


@pytest.mark.parametrize(
    "bad, error, match",
    [(lambda P: P.__setitem__((1, 2), 0.0), qs.InvalidDepthError, "Z must be > 0"),
     (lambda P: P.__setitem__((2, 2), -1.0), qs.InvalidDepthError, "Z must be > 0"),
     (lambda P: P.__setitem__((0, 0), np.nan), qs.NonFiniteError, "cP must be finite"),
     (lambda P: P.__setitem__((0, 2), np.inf), qs.NonFiniteError, "cP must be finite"),
     (lambda P: P.__setitem__((1, 1), -np.inf), qs.NonFiniteError, "cP must be finite")],
)
def test_from_points_raises_the_precise_error_without_warning(bad, error, match):
    import warnings

    cP = np.array([[0.1, -0.2, 0.5], [0.0, 0.3, 2.0], [-0.4, 0.1, 1.0]])
    bad(cP)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(error, match=match):
            qs.ImagePoint.from_points(cP)


def test_from_points_without_a_point_raises():
    with pytest.raises(qs.InvalidShapeError, match="no point"):
        qs.ImagePoint.from_points(np.zeros((0, 3)))


def test_task_update_checks_kind_and_size_without_the_error():
    task = qs.VisualTask()
    desired = qs.ImagePoint([0.0, 0.1], [0.0, 0.1], 1.0)
    task.add(qs.ImagePoint([0.2, 0.1], [0.0, 0.3], 1.0), desired)
    with pytest.raises(qs.InvalidShapeError, match="desired ImagePoint has shape"):
        task.update(0, qs.ImagePoint([0.2], [0.0], 1.0))
    with pytest.raises(qs.InvalidShapeError, match="must be a PolarPoint, got ImagePoint"):
        task.update(0, qs.PolarPoint([0.2, 0.1], [0.0, 0.3], 1.0))
    current = qs.ImagePoint([0.3, 0.1], [0.0, 0.2], 1.0)
    task.update(0, current)
    assert task.pairs[0] == (current, desired)
    np.testing.assert_allclose(task.error(), [0.3, 0.0, 0.0, 0.1])


def test_fast_path_follows_a_gain_changed_after_construction(setup):
    robot, camera, wP, desired = setup
    fast, generic = make_law(robot, camera), make_law(robot, camera, fast_path=False)
    q = robot.q_home + 0.05
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)), desired)
    fast.step(task, robot, q)
    fast.gain = generic.gain = 5.0  # the kernel built at gain 40 must not be reused
    a, b = fast.step(task, robot, q), generic.step(task, robot, q)
    assert a.fast_path
    np.testing.assert_allclose(a.q_dot, b.q_dot, atol=1e-7)
