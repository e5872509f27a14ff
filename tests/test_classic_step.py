"""Classic law hot path: ClassicLaw.step from a StepContext, one SVD per step, ViSP's rank threshold,
the cached (read-only) ImagePoint interaction matrix, the single-pair task shortcuts, the lazily
built projectors and the cheap finiteness checks (same errors as before)."""

import numpy as np
import pytest

import qpservo as qs
from qpservo import linalg
from qpservo._validation import all_finite, as_finite
from qpservo.features.projection import transform_points
from qpservo.laws import classic_projector, large_projector, pseudo_inverse
from qpservo.laws.redundancy import large_projector_weight
from qpservo.qp.context import StepContext
from qpservo.spatial import inverse


@pytest.fixture(scope="module")
def panda():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def panda_task(robot, offset=0.5):
    """4 image points 0.5 m ahead at home, seen from a configuration ``offset`` rad away on joint 7."""
    a, Z = 0.1, 0.5
    cP_goal = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    wP = transform_points(robot.fMc(robot.q_home), cP_goal)
    q = robot.q_home.copy()
    q[6] += offset
    q[0] -= 0.1
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)),
             qs.ImagePoint.from_points(cP_goal))
    return task, q


@pytest.mark.parametrize("gain", [0.5, qs.AdaptiveGain(2.0, 0.2, 10.0)])
@pytest.mark.parametrize("projector", ["classic", "large"])
def test_step_from_context_equals_joint_velocity(panda, gain, projector):
    task, q = panda_task(panda)
    rng = np.random.default_rng(1)
    s_star_dot, target_motion = 0.01 * rng.normal(size=8), 0.01 * rng.normal(size=8)
    secondary = rng.normal(size=7)
    law, reference = qs.ClassicLaw(gain), qs.ClassicLaw(gain)
    # no feedforward, no secondary task
    q_dot = law.step(StepContext(panda, q, task, gain=gain))
    expected = reference.joint_velocity(task, panda.cVe, panda.eJe(q))
    np.testing.assert_allclose(q_dot, expected, rtol=0, atol=1e-12)
    # the context's feedforward is s*_dot - ds/dt: J^+ ff, as desired_rate and target_motion
    context = StepContext(panda, q, task, gain=gain, feedforward=s_star_dot - target_motion)
    q_dot = law.step(context, secondary=secondary, projector=projector)
    expected = reference.joint_velocity(task, panda.cVe, panda.eJe(q), secondary=secondary,
                                        projector=projector, desired_rate=s_star_dot,
                                        target_motion=target_motion)
    np.testing.assert_allclose(q_dot, expected, rtol=0, atol=1e-12)
    assert law.rank == reference.rank == 6  # L (8, 6): a 1-dimensional null space on 7 joints
    # the law's gain is ViSP's, on |J^+ e|_inf, not the context's (on |e|_inf)
    e1 = np.linalg.pinv(context.task_jacobian, rcond=1e-6) @ context.error
    lam = gain(np.abs(e1).max()) if callable(gain) else gain
    assert law.lambda_ == pytest.approx(lam, rel=1e-12)
    # and the step is velocity(...) on the context's quantities, bit for bit
    again = qs.ClassicLaw(gain).velocity(context.task_jacobian, context.error,
                                         desired_rate=context.feedforward, secondary=secondary,
                                         projector=projector)
    np.testing.assert_array_equal(q_dot, again)


def test_step_checks_the_context_quantities():
    class Context:
        task_jacobian = np.full((4, 7), np.nan)
        error = np.zeros(4)
        feedforward = None

    with pytest.raises(qs.NonFiniteError, match="task Jacobian J"):
        qs.ClassicLaw().step(Context())
    Context.task_jacobian, Context.feedforward = np.ones((4, 7)), np.zeros(3)
    with pytest.raises(qs.InvalidShapeError, match="desired_rate"):
        qs.ClassicLaw().step(Context())
    with pytest.raises(qs.UnknownOptionError, match="classic, large"):
        qs.ClassicLaw().step(Context(), projector="huge")


def test_one_svd_per_step_even_with_the_large_projector(panda, monkeypatch):
    task, q = panda_task(panda)
    law = qs.ClassicLaw(0.5)
    calls = []
    jacobi, svd = linalg.jacobi_solve, np.linalg.svd
    monkeypatch.setattr(linalg, "jacobi_solve", lambda *a: calls.append("jacobi") or jacobi(*a))
    monkeypatch.setattr(np.linalg, "svd", lambda *a, **k: calls.append("lapack") or svd(*a, **k))
    q_dot = law.joint_velocity(task, np.eye(6), panda.camera_jacobian(q), secondary=np.ones(7),
                               projector="large")
    law.joint_limit_avoidance(q, q_dot, panda.q_min, panda.q_max)
    assert calls == (["jacobi"] if linalg.uses_jacobi((8, 7)) else ["lapack"])


def test_pseudo_inverse_keeps_visp_threshold_semantics():
    # singular values 1, 2e-6, 1e-6: with a 1e-6 threshold the last equals the cut and is dropped
    J = np.diag([1.0, 1e-6, 2e-6])
    J_pinv, rank, Vr = pseudo_inverse(J, 1e-6)
    assert rank == 2
    np.testing.assert_allclose(J_pinv, np.diag([1.0, 0.0, 5e5]))
    np.testing.assert_allclose(Vr @ Vr.T, np.diag([1.0, 0.0, 1.0]), atol=1e-12)
    # full rank: J^+ as numpy's pinv; rank 0 for a zero matrix or a threshold >= 1
    A = np.random.default_rng(0).normal(size=(8, 7))
    A_pinv, rank, Vr = pseudo_inverse(A)
    assert rank == 7 and Vr.shape == (7, 7)
    np.testing.assert_allclose(A_pinv, np.linalg.pinv(A, rcond=1e-6), atol=1e-12)
    for M, threshold in ((np.zeros((4, 7)), 1e-6), (A, 1.0)):
        M_pinv, rank, Vr = pseudo_inverse(M, threshold)
        assert rank == 0 and Vr.shape == (7, 0)
        np.testing.assert_array_equal(M_pinv, np.zeros((7, M.shape[0])))


def _formula(x, y, Z):
    rows = []
    for xi, yi, zi in zip(x, y, Z):
        iz = 1 / zi
        rows.append([-iz, 0.0, xi * iz, xi * yi, -(1 + xi * xi), yi])
        rows.append([0.0, -iz, yi * iz, 1 + yi * yi, -xi * yi, -xi])
    return np.array(rows)


@pytest.mark.parametrize("n", [1, 3, 50])
def test_image_point_interaction_matrix_is_the_formula_cached_and_read_only(n):
    rng = np.random.default_rng(n)
    cP = np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(0.2, 3.0, n)])
    p = qs.ImagePoint.from_points(cP)
    L = p.interaction_matrix()
    np.testing.assert_array_equal(L, _formula(p.x, p.y, p.Z))  # the same floats entry by entry
    assert L.shape == (2 * n, 6) and p.dim == 2 * n and p.n == n
    assert p.interaction_matrix() is L  # computed once
    with pytest.raises(ValueError):
        L[0, 0] = 1.0
    with pytest.raises(AttributeError):
        p.Z = np.ones(n)  # the point is immutable, so its cached matrix stays right
    shared = qs.ImagePoint([0.1, -0.2], [0.0, 0.3], 0.8)  # one depth for every point
    np.testing.assert_array_equal(shared.interaction_matrix(), _formula([0.1, -0.2], [0.0, 0.3], [0.8, 0.8]))


def test_single_pair_task_returns_the_feature_matrices():
    f = qs.ImagePoint([0.1, -0.2], [0.05, 0.1], [1.0, 1.2])
    d = qs.ImagePoint([0.0, 0.1], [0.0, 0.0], 0.8)
    for kind, expected in (("current", f.interaction_matrix()), ("desired", d.interaction_matrix())):
        task = qs.VisualTask(kind)
        task.add(f, d)
        assert task.interaction_matrix() is expected  # no copy, no vstack
    task = qs.VisualTask("mean")
    task.add(f, d)
    np.testing.assert_array_equal(task.interaction_matrix(),
                                  0.5 * (f.interaction_matrix() + d.interaction_matrix()))
    np.testing.assert_array_equal(task.error(), f.value - d.value)
    task.add(qs.Depth(0.1, 0.2, 1.5, 1.0))
    assert task.interaction_matrix().shape == (5, 6) and task.error().shape == (5,)


def test_large_projector_builds_the_classic_one_only_when_blended():
    rng = np.random.default_rng(4)
    J = rng.normal(size=(4, 7))
    _, _, Vr = pseudo_inverse(J)
    classic = classic_projector(Vr)
    built = []

    def lazy():
        built.append(1)
        return classic

    big = np.full(4, 1.0)  # |e| = 2 > 0.7: fully the large operator
    P = large_projector(J, big, lazy)
    assert not built
    Jte = J.T @ big
    np.testing.assert_allclose(P, np.eye(7) - np.outer(Jte, Jte) / (Jte @ Jte), atol=1e-15)
    np.testing.assert_array_equal(P, large_projector(J, big, classic))
    mid = np.full(4, 0.2)  # |e| = 0.4: the sigmoid blend
    sig = large_projector_weight(0.4)
    assert 0.0 < sig < 1.0 and sig == pytest.approx(0.5)
    np.testing.assert_array_equal(large_projector(J, mid, lazy), large_projector(J, mid, classic))
    assert built == [1]


def test_finiteness_checks_accept_huge_finite_values_and_name_the_bad_array():
    huge = np.array([[1e200, -1e200], [3.0, 1e180]])  # squares overflow: checked entry by entry
    assert all_finite(huge) and not all_finite(np.array([1.0, np.nan])) and not all_finite(np.array([-np.inf]))
    np.testing.assert_array_equal(as_finite("huge", huge), huge)
    law = qs.ClassicLaw(0.5)
    J = 1e160 * np.random.default_rng(2).normal(size=(3, 3))
    q_dot = law.velocity(J, np.ones(3))
    np.testing.assert_allclose(J @ q_dot, -0.5 * np.ones(3), rtol=1e-9)
    with pytest.raises(qs.NonFiniteError, match="task Jacobian J"):
        law.velocity(np.full((3, 3), np.inf), np.ones(3))
    with pytest.raises(qs.NonFiniteError, match="task error e"):
        law.velocity(np.eye(3), [0.0, np.nan, 0.0])
    with pytest.raises(qs.InvalidShapeError, match="task error e"):
        law.velocity(np.eye(3), np.ones(2))
    with pytest.raises(qs.InvalidShapeError, match="task Jacobian J"):
        law.velocity(np.ones(3), np.ones(3))
    with pytest.raises(qs.NonFiniteError, match="eJe"):
        law.joint_velocity(qs.VisualTask(), np.eye(6), np.full((6, 7), np.nan))
    with pytest.raises(qs.InvalidShapeError, match=r"eJe must have shape \(6, N\)"):
        law.joint_velocity(qs.VisualTask(), np.eye(6), np.ones((5, 7)))


def test_pseudo_inverse_is_computed_on_demand_and_kept_per_step(panda):
    task, q = panda_task(panda)
    law = qs.ClassicLaw(0.5)
    assert law.J_pinv is None and law._Vr is None  # before the first step
    law.joint_velocity(task, panda.cVe, panda.eJe(q))
    J = law.J
    np.testing.assert_allclose(law.J_pinv, np.linalg.pinv(J, rcond=1e-6), rtol=0, atol=1e-12)
    first = law.J_pinv
    assert law.J_pinv is first  # computed once per step
    np.testing.assert_allclose(law.projector(), np.eye(7) - first @ J, atol=1e-12)
    # the next step (same shape, same workspace) leaves the array read before unchanged
    kept = first.copy()
    task2, q2 = panda_task(panda, offset=0.2)
    law.joint_velocity(task2, panda.cVe, panda.eJe(q2))
    np.testing.assert_array_equal(first, kept)
    assert law.J_pinv is not first
    np.testing.assert_allclose(law.J_pinv, np.linalg.pinv(law.J, rcond=1e-6), rtol=0, atol=1e-12)
    # a failed step keeps the last one's state
    with pytest.raises(qs.NonFiniteError, match="task error e"):
        law.velocity(law.J, np.full(8, np.nan))
    np.testing.assert_allclose(law.J_pinv, np.linalg.pinv(law.J, rcond=1e-6), rtol=0, atol=1e-12)


def test_any_array_layout_gives_the_same_velocity():
    rng = np.random.default_rng(8)
    J, e = rng.normal(size=(8, 7)), rng.normal(size=8)
    expected = qs.ClassicLaw(0.5).velocity(J, e)
    read_only = J.copy()
    read_only.flags.writeable = False
    for J_in, e_in in ((np.asfortranarray(J), e), (read_only, e), (J.tolist(), e.tolist()),
                       (np.hstack([J, J])[:, :7], np.repeat(e, 2)[::2])):
        np.testing.assert_array_equal(qs.ClassicLaw(0.5).velocity(J_in, e_in), expected)
    # joint_velocity: cVe, eJe in any layout or dtype give the same J
    robot_cVe, eJe = np.eye(6), rng.normal(size=(6, 7))
    task = qs.VisualTask()
    task.add(qs.ImagePoint([0.1, -0.1, 0.05, 0.2], [0.0, 0.1, -0.1, 0.05], 0.8),
             qs.ImagePoint([0.0, 0.0, 0.1, 0.1], [0.0, 0.1, 0.0, 0.1], 0.8))
    law = qs.ClassicLaw(0.5)
    q_dot = law.joint_velocity(task, robot_cVe, eJe)
    np.testing.assert_allclose(law.J, task.interaction_matrix() @ eJe, rtol=1e-14, atol=1e-14)
    again = qs.ClassicLaw(0.5).joint_velocity(task, robot_cVe.astype(np.float32).tolist(), np.asfortranarray(eJe))
    np.testing.assert_allclose(again, q_dot, rtol=1e-14, atol=1e-14)
