"""The Broyden estimator of the task Jacobian (qpservo.estimation): on known linear and slowly varying
maps, its guard along unexcited directions, its checks, and both laws servoing with the estimate."""

import numpy as np
import pytest

from qpservo import models
from qpservo.errors import (
    InvalidShapeError,
    InvalidValueError,
    NonFiniteError,
    QpServoError,
    UnknownOptionError,
)
from qpservo.estimation import BroydenJacobian, EstimatedInteraction, EstimatedTask
from qpservo.features import ImagePoint
from qpservo.laws.classic import ClassicLaw
from qpservo.laws.qp import QPLaw
from qpservo.qp import JointVelocityLimit
from qpservo.qp.context import StepContext
from qpservo.robot import Robot
from qpservo.spatial import inverse
from qpservo.task import VisualTask

K, N = 8, 7


def _maps(seed=0):
    rng = np.random.default_rng(seed)
    J_true = rng.normal(size=(K, N))
    J0 = J_true + 0.3 * rng.normal(size=(K, N))
    return rng, J_true, J0


def _relative(A, B):
    return np.linalg.norm(A - B) / np.linalg.norm(B)


@pytest.mark.parametrize("forgetting", [0.0, 0.5, 0.9, 1.0])
def test_converges_to_a_known_linear_map_under_full_excitation(forgetting):
    rng, J_true, J0 = _maps()
    est = BroydenJacobian(J0, forgetting=forgetting)
    errors = [_relative(est.J, J_true)]
    assert errors[0] > 0.2
    for _ in range(3):
        for _ in range(400):
            dq = 0.02 * rng.normal(size=N)
            assert est.update(J_true @ dq, dq)
        errors.append(_relative(est.J, J_true))
    assert est.updates == 1200 and est.skipped == 0
    assert errors[1] < 1e-3
    floor = 1e-12  # a relative error at rounding level: no further decrease to ask of it (BLAS's order)
    assert (errors[2] < errors[1] or errors[1] < floor) and (errors[3] < errors[2] or errors[2] < floor)
    # with forgetting the prior is forgotten too; without, it weighs as 1 / (number of samples)
    assert errors[3] < (1e-6 if forgetting < 1 else 1e-4)


def test_unexcited_directions_keep_their_estimate_and_information():
    rng, J_true, J0 = _maps(1)
    basis = np.linalg.qr(rng.normal(size=(N, N)))[0]
    excited, unexcited = basis[:, :3], basis[:, 3:]  # the motion spans only 3 of the 7 directions
    est = BroydenJacobian(J0, forgetting=0.8, prior=1e-4)
    for _ in range(200):
        dq = excited @ (0.02 * rng.normal(size=3))
        est.update(J_true @ dq, dq)
    # along the excited directions: the true map; along the others: exactly the initial estimate
    np.testing.assert_allclose(est.J @ excited, J_true @ excited, atol=1e-8)
    np.testing.assert_allclose(est.J @ unexcited, J0 @ unexcited, atol=1e-12)
    assert np.abs((est.J - J_true) @ unexcited).max() > 0.1  # (J0 was wrong there)
    # no wind-up: the information of the unexcited directions is the prior, not forgotten
    np.testing.assert_allclose(est.information @ unexcited, 1e-4 * unexcited, atol=1e-15)


def test_directional_forgetting_bounds_the_information_of_a_repeated_direction():
    _, J_true, J0 = _maps(2)
    dq = np.zeros(N)
    dq[2] = 0.01
    lam = 0.9
    est = BroydenJacobian(J0, forgetting=lam, prior=1e-4)
    for _ in range(400):
        est.update(J_true @ dq, dq)
    # along e_3 the information tends to |dq|^2 / (1 - lambda); elsewhere it stays the prior
    assert est.information[2, 2] == pytest.approx(dq @ dq / (1 - lam), rel=1e-9)
    others = np.delete(np.delete(est.information, 2, 0), 2, 1)
    np.testing.assert_allclose(others, 1e-4 * np.eye(N - 1), atol=1e-18)
    assert np.all(np.isfinite(est.J))


def test_zero_forgetting_is_broydens_rank_one_update():
    rng, J_true, J0 = _maps(3)
    est = BroydenJacobian(J0, forgetting=0.0)
    for _ in range(3):  # any information matrix: the secant holds exactly after each update
        J_before = est.J.copy()
        dq = 0.05 * rng.normal(size=N)
        ds = J_true @ dq + 0.01 * rng.normal(size=K)  # a noisy secant
        est.update(ds, dq)
        np.testing.assert_allclose(est.J @ dq, ds, atol=1e-12)
        np.testing.assert_allclose(est.J, J_before + np.outer(ds - J_before @ dq, dq) / (dq @ dq), atol=1e-12)


def test_follows_a_slowly_varying_map_and_forgetting_helps():
    """J(t) = A + (t / T) B drifts by 50 % over the run: with forgetting the estimate follows it; without
    (lambda = 1, every sample counts forever) it lags behind, averaging the past."""
    rng = np.random.default_rng(4)
    A, B = rng.normal(size=(K, N)), 0.5 * rng.normal(size=(K, N))
    steps = 600
    errors = {}
    for lam in (0.0, 0.8, 1.0):
        est = BroydenJacobian(A, forgetting=lam)
        rng_run = np.random.default_rng(5)
        for i in range(steps):
            dq = 0.02 * rng_run.normal(size=N)
            est.update((A + (i / steps) * B) @ dq, dq)
        errors[lam] = _relative(est.J, A + ((steps - 1) / steps) * B)
    # the drift is 47 % of the final map; the lag grows with the memory, about 7 / (1 - lambda) samples
    # (each sample renews one direction of seven)
    assert errors[0.0] < errors[0.8] < 0.05
    assert errors[1.0] > 0.2 > 5 * errors[0.8]


def test_small_motions_are_skipped():
    _, J_true, J0 = _maps(6)
    est = BroydenJacobian(J0, min_excitation=1e-3)
    dq = np.full(N, 1e-4)  # |dq| = 2.6e-4 rad < 1e-3
    assert not est.update(J_true @ dq, dq)
    assert not est.update(np.zeros(K), np.zeros(N))
    assert est.skipped == 2 and est.updates == 0
    np.testing.assert_array_equal(est.J, J0)
    assert est.update(J_true @ (10 * dq), 10 * dq)


def test_observe_takes_the_secant_between_complete_observations():
    _, J_true, J0 = _maps(7)
    est = BroydenJacobian(J0, forgetting=0.0)
    q0, q1, q2 = np.zeros(N), np.full(N, 0.01), np.full(N, 0.01) + 0.02 * np.arange(N)
    assert not est.observe(J_true @ q0, q0)  # the first observation is only stored
    assert est.observe(J_true @ q1, q1)
    assert not est.observe(np.zeros(3), q1 + 1.0, complete=False)  # incomplete: neither used nor stored
    assert est.observe(J_true @ q2, q2)  # the secant from q1 over the gap
    np.testing.assert_allclose(est.J @ (q2 - q1), J_true @ (q2 - q1), atol=1e-12)
    est.reset()
    assert est.updates == 0 and not est.observe(J_true @ q0, q0)


@pytest.mark.parametrize("bad", [-0.1, 1.5, float("nan"), "high"])
def test_forgetting_factor_is_checked(bad):
    with pytest.raises(InvalidValueError, match="forgetting"):
        BroydenJacobian(np.eye(2), forgetting=bad)
    est = BroydenJacobian(np.eye(2))
    with pytest.raises(InvalidValueError, match="forgetting"):
        est.forgetting = bad
    assert est.forgetting == 0.5


def test_bad_arguments_raise_qpservo_errors():
    with pytest.raises(InvalidShapeError, match="J0"):
        BroydenJacobian(np.ones(3))
    with pytest.raises(InvalidShapeError, match="J0"):
        BroydenJacobian(np.ones((0, 3)))
    with pytest.raises(NonFiniteError, match="J0"):
        BroydenJacobian(np.array([[1.0, np.nan]]))
    with pytest.raises(InvalidValueError, match="prior"):
        BroydenJacobian(np.eye(2), prior=0.0)
    with pytest.raises(InvalidValueError, match="min_excitation"):
        BroydenJacobian(np.eye(2), min_excitation=-1.0)
    est = BroydenJacobian(np.ones((K, N)))
    with pytest.raises(InvalidShapeError, match=r"ds \(k,\)"):
        est.update(np.ones(K + 1), np.ones(N))
    with pytest.raises(InvalidShapeError, match=r"du \(m,\)"):
        est.update(np.ones(K), np.ones((N, 1)))
    with pytest.raises(NonFiniteError, match="du"):
        est.update(np.ones(K), np.full(N, np.inf))
    with pytest.raises(InvalidShapeError, match=r"s \(k,\)"):
        est.observe(np.ones(K - 1), np.ones(N))
    with pytest.raises(InvalidShapeError):
        EstimatedTask(_points_task(), np.ones((K + 2, N)))  # the task has 8 rows
    with pytest.raises(InvalidShapeError, match="J"):
        EstimatedTask(_points_task(), np.ones(K))
    with pytest.raises(QpServoError):
        est.update(np.ones(K), np.ones(N + 1))
    assert est.updates == 0 and est.skipped == 0
    with pytest.raises(UnknownOptionError, match="valid options: joint, camera"):
        BroydenJacobian(np.eye(2), space="cartesian")
    with pytest.raises(InvalidShapeError, match=r"interaction matrix \(k, 6\)"):
        BroydenJacobian(np.ones((K, N)), space="camera")
    camera = BroydenJacobian(np.ones((K, 6)), space="camera")
    with pytest.raises(InvalidValueError, match="camera_jacobian"):
        camera.observe(np.ones(K), np.ones(N))
    with pytest.raises(InvalidShapeError, match=r"camera_jacobian \(6, n\)"):
        camera.observe(np.ones(K), np.ones(N), np.ones((N, 6)))
    with pytest.raises(InvalidShapeError, match=r"L \(k, 6\)"):
        EstimatedInteraction(_points_task(), np.ones((K, N)))
    with pytest.raises(InvalidShapeError, match="keep the estimate's shape"):
        camera.reset(np.ones((K, 5)))


# -- the estimate in the laws (through the step's context) --------------------------------------

def _rank(J, tolerance=1e-9):
    """Numerical rank of J: its singular values above ``tolerance`` times the largest."""
    s = np.linalg.svd(J, compute_uv=False)
    return int(np.sum(s > tolerance * s[0]))


def test_the_rank_check_tells_a_rank_6_from_a_lower_rank_composition(panda):
    # the closed loop's rank check: s[-1] < 1e-12 alone held for any (8, 6) @ (6, 7) product (its 7th
    # singular value is structurally 0), a rank-1 estimate included; the rank must be exactly 6
    q = panda.q_home
    L = _points_task().interaction_matrix()
    J = StepContext(panda, q, EstimatedInteraction(_points_task(), L)).task_jacobian
    s = np.linalg.svd(J, compute_uv=False)
    assert _rank(J) == 6 and s[-2] > 1e-9 * s[0]
    for low in (np.outer(np.ones(K), np.r_[1.0, 0, 0, 0, 0, 0]), L[:, :3] @ np.ones((3, 6))):
        J_low = StepContext(panda, q, EstimatedInteraction(_points_task(), low)).task_jacobian
        assert np.linalg.svd(J_low, compute_uv=False)[-1] < 1e-12  # the old check passes it
        assert _rank(J_low) < 6


def _points_task(visible=None):
    xy = np.array([[-0.1, -0.1], [0.1, -0.12], [0.12, 0.1], [-0.1, 0.1]])
    desired = ImagePoint(0.8 * xy[:, 0], 0.8 * xy[:, 1], np.full(4, 0.5))
    task = VisualTask()
    if visible is None:
        task.add(ImagePoint(xy[:, 0], xy[:, 1], np.full(4, 0.6)), desired)
    else:
        m = np.asarray(visible)
        task.add(ImagePoint(xy[m, 0], xy[m, 1], np.full(m.sum(), 0.6)), desired, visible=m)
    return task


@pytest.fixture(scope="module")
def panda():
    return Robot.from_mjcf(models.path("panda"))


def test_the_context_hands_the_estimate_to_every_term(panda):
    J = np.random.default_rng(8).normal(size=(K, N))
    task = _points_task()
    ctx = StepContext(panda, panda.q_home, EstimatedTask(task, J))
    np.testing.assert_array_equal(ctx.task_jacobian, J)
    assert ctx.tracked_points.jacobian is ctx.task_jacobian  # the field-of-view rows of the points too
    np.testing.assert_array_equal(ctx.error, task.error())
    analytic = StepContext(panda, panda.q_home, task).task_jacobian
    np.testing.assert_allclose(analytic, task.interaction_matrix() @ panda.camera_jacobian(panda.q_home))
    assert np.abs(analytic - J).max() > 0.1


def test_lost_points_keep_their_rows_of_the_estimate(panda):
    J = np.arange(K * N, dtype=float).reshape(K, N)
    visible = [True, False, True, True]
    wrapped = EstimatedTask(_points_task(visible), J)
    np.testing.assert_array_equal(wrapped.joint_jacobian, J[[0, 1, 4, 5, 6, 7]])
    ctx = StepContext(panda, panda.q_home, wrapped)
    assert ctx.task_jacobian.shape == (6, N) and ctx.error.shape == (6,)


def _rows_of(J, width):
    """The row indices of an np.arange-filled (k, width) matrix's rows."""
    return (np.asarray(J)[:, 0] / width).astype(int).tolist()


def test_a_wrapped_estimate_follows_the_visibility_of_each_read(panda):
    # the rows were selected once at wrap time: after a mask of the same size (another point lost) the
    # estimate's rows no longer matched the error's, silently
    J = np.arange(K * N, dtype=float).reshape(K, N)
    L = np.arange(K * 6, dtype=float).reshape(K, 6)
    xy = np.array([[-0.1, -0.1], [0.1, -0.12], [0.12, 0.1], [-0.1, 0.1]])
    desired = ImagePoint(0.8 * xy[:, 0], 0.8 * xy[:, 1], 0.5)

    def measured(mask):
        m = np.asarray(mask)
        return ImagePoint(xy[m, 0], xy[m, 1], 0.6)

    task = VisualTask()
    task.add(measured([True, False, True, True]), desired, visible=[True, False, True, True])
    wrapped, wrapped_L = EstimatedTask(task, J), EstimatedInteraction(task, L)  # wrapped once
    for mask, rows in (([True, False, True, True], [0, 1, 4, 5, 6, 7]),
                       ([True, True, True, False], [0, 1, 2, 3, 4, 5]),
                       ([False, True, False, False], [2, 3]),
                       ([True] * 4, list(range(K)))):
        task.update(0, measured(mask), visible=mask)
        assert _rows_of(wrapped.joint_jacobian, N) == rows
        assert _rows_of(wrapped_L.interaction_matrix(), 6) == rows
        ctx = StepContext(panda, panda.q_home, wrapped)
        assert _rows_of(ctx.task_jacobian, N) == rows and ctx.error.shape == (len(rows),)
        ctx = StepContext(panda, panda.q_home, wrapped_L)
        np.testing.assert_allclose(ctx.task_jacobian, L[rows] @ panda.camera_jacobian(panda.q_home))
    # a pair dropped whole keeps its rows' place in the complete task
    task.add(measured([True] * 4), desired)
    wrapped = EstimatedTask(task, np.arange(2 * K * N, dtype=float).reshape(2 * K, N))
    task.update(0, measured([True] * 4), visible=False)
    assert task.complete_dim == 2 * K and _rows_of(wrapped.joint_jacobian, N) == list(range(K, 2 * K))
    task.update(0, measured([True] * 4))
    task.update(1, measured([False, True, True, True]), visible=[False, True, True, True])
    assert _rows_of(wrapped.joint_jacobian, N) == list(range(K)) + list(range(K + 2, 2 * K))
    task.update(1, measured([True] * 4), visible=False)
    assert _rows_of(wrapped.joint_jacobian, N) == list(range(K))
    # the complete task's row count is still checked, at wrap time and at each read
    with pytest.raises(InvalidShapeError, match="complete task has 16"):
        EstimatedTask(task, J)
    task.add(measured([True] * 4), desired)
    with pytest.raises(InvalidShapeError, match="complete task has 24"):
        _ = wrapped.joint_jacobian


@pytest.mark.parametrize("space", ["joint", "camera"])
def test_a_wrapped_estimate_can_be_copied_and_pickled(space):
    # __getattr__ read self.task before copy / pickle had set it: RecursionError
    import copy
    import pickle

    J = np.arange(K * (N if space == "joint" else 6), dtype=float).reshape(K, -1)
    task = _points_task([True, False, True, True])
    wrapped = EstimatedTask(task, J) if space == "joint" else EstimatedInteraction(task, J)
    read = (lambda w: w.joint_jacobian) if space == "joint" else (lambda w: w.interaction_matrix())
    for clone in (copy.copy(wrapped), copy.deepcopy(wrapped), pickle.loads(pickle.dumps(wrapped))):
        assert type(clone) is type(wrapped)
        np.testing.assert_array_equal(read(clone), read(wrapped))
        np.testing.assert_array_equal(clone.error(), task.error())  # still delegated
    with pytest.raises(AttributeError, match="no_such_attribute"):
        _ = wrapped.no_such_attribute


def test_an_estimated_interaction_matrix_is_composed_with_the_kinematics(panda):
    L = np.random.default_rng(11).normal(size=(K, 6))
    q = panda.q_home
    task = _points_task([True, True, False, True])
    ctx = StepContext(panda, q, EstimatedInteraction(task, L))
    rows = [0, 1, 2, 3, 6, 7]
    np.testing.assert_allclose(ctx.interaction_matrix, L[rows])
    np.testing.assert_allclose(ctx.task_jacobian, L[rows] @ panda.camera_jacobian(q), atol=1e-12)
    assert np.linalg.matrix_rank(ctx.task_jacobian) == 6  # 7 joints, a camera twist of 6
    est = BroydenJacobian.from_context(StepContext(panda, q, _points_task()), space="camera")
    np.testing.assert_array_equal(est.J, _points_task().interaction_matrix())
    assert isinstance(est.task(task), EstimatedInteraction)


def test_a_wrong_shaped_joint_jacobian_is_refused_by_the_context(panda):
    class Task(VisualTask):
        joint_jacobian = np.ones((K, N - 1))

    task = Task()
    task.add(*_points_task().pairs[0])
    with pytest.raises(InvalidShapeError, match=r"joint_jacobian must have shape \(8, 7\)"):
        _ = StepContext(panda, panda.q_home, task).task_jacobian


def test_both_laws_use_the_estimate(panda):
    rng = np.random.default_rng(9)
    q = panda.q_home
    task = _points_task()
    analytic = StepContext(panda, q, task).task_jacobian
    J = analytic + 0.2 * rng.normal(size=analytic.shape)
    wrapped = EstimatedTask(task, J)
    e = task.error()
    expected = -0.5 * np.linalg.pinv(J) @ e
    classic = ClassicLaw(0.5)
    np.testing.assert_allclose(classic.step(StepContext(panda, q, wrapped)), expected, atol=1e-10)
    np.testing.assert_array_equal(classic.J, J)
    # the QP law (no active limit, strict priorities: the minimum-norm least-squares step)
    qp = QPLaw(0.5, dt=0.04, damping=0.0, limits=[JointVelocityLimit(panda)])
    step = qp.step(wrapped, panda, q)
    assert step.status == "optimal"
    np.testing.assert_allclose(step.q_dot, expected, atol=1e-6)
    assert np.abs(step.q_dot - (-0.5 * np.linalg.pinv(analytic) @ e)).max() > 1e-3


# -- closed loop (kinematic: q += q_dot dt) with unknown depth and intrinsics off by 20 % ------

DT, STEPS = 0.04, 250
SCALE = 1 / 1.2  # the controller's focal lengths are 1.2 times the true ones: x_ctrl = x / 1.2


def _scene(robot):
    fMc_star = robot.fMc(robot.q_home)
    cP_star = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
    fP = cP_star @ fMc_star[:3, :3].T + fMc_star[:3, 3]

    def camera_points(q):
        cMf = inverse(robot.fMc(q))
        return fP @ cMf[:3, :3].T + cMf[:3, 3]

    def measured(q):  # through the controller's intrinsics, at the desired depth (unknown depth)
        P = camera_points(q)
        return ImagePoint(SCALE * P[:, 0] / P[:, 2], SCALE * P[:, 1] / P[:, 2], np.full(4, 0.5))

    def true_jacobian(q):  # d(x_ctrl)/dq with the true depths
        P = camera_points(q)
        return SCALE * ImagePoint.from_points(P).interaction_matrix() @ robot.camera_jacobian(q)

    return measured, true_jacobian


def test_true_jacobian_of_the_closed_loop_matches_finite_differences(panda):
    measured, true_jacobian = _scene(panda)
    rng = np.random.default_rng(10)
    h = 1e-6
    for _ in range(3):
        q = panda.q_home + 0.1 * rng.normal(size=N)
        fd = np.column_stack([(measured(q + h * d).value - measured(q - h * d).value) / (2 * h) for d in np.eye(N)])
        np.testing.assert_allclose(true_jacobian(q), fd, atol=1e-7)


@pytest.mark.parametrize("space", ["joint", "camera"])
@pytest.mark.parametrize("law", ["classic", "qp"])
def test_closed_loop_with_the_estimate_converges(panda, law, space):
    measured, true_jacobian = _scene(panda)
    desired = measured(panda.q_home)
    q = panda.q_home + np.array([0.1, -0.1, -0.1, 0.15, 0.1, -0.1, 0.5])
    controller = ClassicLaw(1.0) if law == "classic" else QPLaw(1.0, dt=DT, limits=[JointVelocityLimit(panda)])
    est = None
    norms, predicted, guessed = [], [], []
    for _ in range(STEPS):
        task = VisualTask()
        task.add(measured(q), desired)
        ctx = StepContext(panda, q, task)
        if est is None:
            est = BroydenJacobian.from_context(ctx, space=space, forgetting=0.5)
        est.observe(task.error(), q, ctx.camera_jacobian if space == "camera" else None)
        wrapped = est.task(task)
        if law == "classic":
            q_dot = controller.step(StepContext(panda, q, wrapped))
        else:
            q_dot = controller.step(wrapped, panda, q).q_dot
        # how well each Jacobian predicts the feature rate of the command
        rate = true_jacobian(q) @ q_dot
        if np.linalg.norm(rate) > 1e-4:
            J_used = StepContext(panda, q, wrapped).task_jacobian
            predicted.append(np.linalg.norm(J_used @ q_dot - rate) / np.linalg.norm(rate))
            analytic = StepContext(panda, q, task).task_jacobian
            guessed.append(np.linalg.norm(analytic @ q_dot - rate) / np.linalg.norm(rate))
        norms.append(np.linalg.norm(task.error()))
        assert np.all(np.abs(q_dot) <= panda.v_max + 1e-9)
        q = q + q_dot * DT
    norms = np.array(norms)
    assert norms[0] > 0.2 and norms[-1] < 1e-4
    assert np.all(np.diff(norms) < 0.0)  # the error decreases at every step
    assert est.updates > 50
    # after the first steps the estimate predicts the commanded feature rate far better than the model
    # at the guessed depth and intrinsics
    assert np.median(predicted[10:]) < 0.05 < 0.15 < np.median(guessed[10:])
    # camera space: the estimate composed with J_c keeps the rank of L J_c (6 for the 7 joints); in
    # joint space the rank holds here only because q += q_dot dt moves exactly in the row space of the
    # estimate (with actuator dynamics, tests/test_sim_broyden.py, it does not)
    if space == "camera":
        assert _rank(StepContext(panda, q, est.task(task)).task_jacobian) == 6
