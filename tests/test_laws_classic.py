"""Classic law: gains, feedforward, eye-in-hand / eye-to-hand Jacobians, redundancy, joint-limit avoidance."""

import numpy as np
import pytest

import qpservo as qs
from qpservo.laws import classic_projector, joint_limit_avoidance, large_projector, pseudo_inverse
from qpservo.spatial import pose_from_theta_u, twist_transform

rng = np.random.default_rng(7)


def random_pose(rng, scale=0.5):
    return pose_from_theta_u(rng.uniform(-scale, scale, 3), rng.uniform(-1.0, 1.0, 3))


def point_task(n_points=4, seed=0, interaction="current"):
    r = np.random.default_rng(seed)
    oP = np.column_stack([r.uniform(-0.2, 0.2, (n_points, 2)), np.zeros(n_points)])
    cMo = pose_from_theta_u([0.02, -0.03, 1.0], r.uniform(-0.3, 0.3, 3))
    cdMo = pose_from_theta_u([0.0, 0.0, 0.8], [0.0, 0.0, 0.0])
    task = qs.VisualTask(interaction)
    task.add(
        qs.ImagePoint(*qs.project_points(cMo, oP)), qs.ImagePoint(*qs.project_points(cdMo, oP))
    )
    return task


def test_adaptive_gain_formula_and_visp_norm():
    gain = qs.AdaptiveGain(4.0, 0.4, 30.0)
    assert gain(0.0) == pytest.approx(4.0)
    assert gain(1e6) == pytest.approx(0.4)
    x = 0.05
    assert gain(x) == pytest.approx(3.6 * np.exp(-30.0 / 3.6 * x) + 0.4)
    # slope at zero
    h = 1e-7
    assert (gain(h) - gain(0.0)) / h == pytest.approx(-30.0, rel=1e-5)
    # a vector is evaluated at its infinity norm, as ViSP
    assert gain(np.array([0.01, -0.05, 0.02])) == pytest.approx(gain(0.05))


def test_adaptive_gain_evaluated_on_pinv_times_error_as_visp():
    task = point_task()
    gain = qs.AdaptiveGain(2.0, 0.2, 10.0)
    law = qs.ClassicLaw(gain=gain)
    v = law.camera_velocity(task)
    e1 = np.linalg.pinv(task.interaction_matrix(), rcond=1e-6) @ task.error()
    np.testing.assert_allclose(v, -gain(np.max(np.abs(e1))) * e1, atol=1e-12)


@pytest.mark.parametrize("bad", [0.0, -1.0, np.nan, np.inf, "fast"])
def test_bad_gain_raises(bad):
    with pytest.raises(qs.QpServoError, match="gain"):
        qs.ClassicLaw(gain=bad)


@pytest.mark.parametrize(
    "args", [(0.4, 4.0, 1.0), (4.0, 0.0, 1.0), (4.0, 0.4, -1.0), (np.nan, 0.4, 1.0)]
)
def test_bad_adaptive_gain_raises(args):
    with pytest.raises(qs.InvalidValueError):
        qs.AdaptiveGain(*args)


@pytest.mark.parametrize("name, value", [("lambda0", 1.0), ("lambda_inf", 1.0), ("lambda_inf", -5.0),
                                         ("slope0", 0.0)])
def test_adaptive_gain_parameters_cannot_go_stale(name, value):
    # value() uses constants derived from the parameters at construction: an assignment that took
    # no effect (lambda0 = 1 and still value(0) = 4) or skipped the checks (lambda_inf = -5 and a
    # +5000 command for e = (1000, 0)) is refused
    gain = qs.AdaptiveGain(4.0, 0.4, 30.0)
    with pytest.raises(AttributeError, match=f"{name} is read-only.*new AdaptiveGain"):
        setattr(gain, name, value)
    assert (gain.lambda0, gain.lambda_inf, gain.slope0) == (4.0, 0.4, 30.0)
    assert gain.value(0.0) == gain.lambda0 and gain.value(1e9) == pytest.approx(gain.lambda_inf)
    assert (gain.value(1e-7) - gain.value(0.0)) / 1e-7 == pytest.approx(-gain.slope0, rel=1e-5)


def test_pseudo_inverse_threshold_as_visp():
    J = np.diag([1.0, 1e-3, 1e-7])
    J_pinv, rank, Vr = pseudo_inverse(J, 1e-6)
    assert rank == 2
    np.testing.assert_allclose(J_pinv, np.diag([1.0, 1e3, 0.0]))
    np.testing.assert_allclose(Vr @ Vr.T, np.diag([1.0, 1.0, 0.0]), atol=1e-12)


def test_feedforward_of_moving_desired_feature_cancels_its_motion():
    # one 3D point: L (3 x 6) has full row rank, so J J^+ = I and e_dot = -lambda e exactly
    feature, desired = qs.Point3D(0.1, -0.2, 1.0), qs.Point3D(0.0, 0.0, 0.8)
    task = qs.VisualTask()
    task.add(feature, desired)
    law = qs.ClassicLaw(gain=0.7)
    s_star_dot = np.array([0.05, -0.02, 0.01])
    v = law.camera_velocity(task, desired_rate=s_star_dot)
    e_dot = task.interaction_matrix() @ v - s_star_dot
    np.testing.assert_allclose(e_dot, -0.7 * task.error(), atol=1e-12)


def test_target_motion_is_compensated():
    task = qs.VisualTask()
    task.add(qs.Point3D(0.1, -0.2, 1.0), qs.Point3D(0.0, 0.0, 0.8))
    law = qs.ClassicLaw(gain=0.3)
    ds_dt = np.array([0.02, 0.03, -0.01])  # the target's own motion seen in the features
    v = law.camera_velocity(task, target_motion=ds_dt)
    e_dot = task.interaction_matrix() @ v + ds_dt
    np.testing.assert_allclose(e_dot, -0.3 * task.error(), atol=1e-12)


def test_feedforward_reduces_tracking_error_in_closed_loop():
    def track(use_feedforward):
        P = np.array([0.1, 0.0, 1.0])
        law, dt, errors = qs.ClassicLaw(gain=2.0), 0.01, []
        for k in range(400):
            t = k * dt
            s_star = np.array([0.1 * np.sin(t), 0.05 * np.cos(t), 0.9])
            s_star_dot = np.array([0.1 * np.cos(t), -0.05 * np.sin(t), 0.0])
            task = qs.VisualTask()
            task.add(qs.Point3D(*P), qs.Point3D(*s_star))
            v = law.camera_velocity(task, desired_rate=s_star_dot if use_feedforward else None)
            P = P + dt * (task.interaction_matrix() @ v)  # the point moves as the camera does
            errors.append(np.linalg.norm(task.error()))
        return np.mean(errors[200:])

    assert track(True) < 0.05 * track(False)


def test_eye_in_hand_joint_velocity_realises_the_camera_twist():
    task = point_task()
    cVe = twist_transform(random_pose(rng))
    eJe = rng.normal(size=(6, 6))
    law = qs.ClassicLaw(0.5)
    q_dot = law.joint_velocity(task, cVe, eJe)
    v = qs.ClassicLaw(0.5).camera_velocity(task)
    np.testing.assert_allclose(cVe @ eJe @ q_dot, v, atol=1e-10)


def test_eye_to_hand_sign_and_transforms():
    task = point_task()
    cVf = twist_transform(random_pose(rng))
    fVe = twist_transform(random_pose(rng))
    eJe = rng.normal(size=(6, 6))
    q_dot = qs.ClassicLaw(0.5).eye_to_hand_velocity(task, cVf, fVe, eJe)
    v = qs.ClassicLaw(0.5).camera_velocity(task)
    # the end-effector (carrying the target) moves opposite to the equivalent camera motion
    np.testing.assert_allclose(-cVf @ fVe @ eJe @ q_dot, v, atol=1e-10)


def test_joint_velocity_and_eye_to_hand_use_an_estimated_task_jacobian():
    # both built J from task.interaction_matrix() and ignored an EstimatedTask's joint_jacobian
    # (only step(context) used it)
    task = point_task()
    cVe, cVf, fVe = (twist_transform(random_pose(rng)) for _ in range(3))
    eJe = rng.normal(size=(6, 7))
    J_hat = rng.normal(size=(task.dim, 7))
    wrapped = qs.EstimatedTask(task, J_hat)
    e = task.error()
    expected = -0.5 * np.linalg.pinv(J_hat) @ e
    law = qs.ClassicLaw(0.5)
    np.testing.assert_allclose(law.joint_velocity(wrapped, cVe, eJe), expected, atol=1e-10)
    np.testing.assert_array_equal(law.J, J_hat)
    np.testing.assert_allclose(law.eye_to_hand_velocity(wrapped, cVf, fVe, eJe), expected, atol=1e-10)
    # the analytic Jacobians give another command: the estimate did change it
    assert np.abs(qs.ClassicLaw(0.5).joint_velocity(task, cVe, eJe) - expected).max() > 1e-3
    assert np.abs(qs.ClassicLaw(0.5).eye_to_hand_velocity(task, cVf, fVe, eJe) - expected).max() > 1e-3
    # the secondary task is projected on the estimate's null space
    e2 = rng.normal(size=7)
    q_dot = law.joint_velocity(wrapped, cVe, eJe, secondary=e2)
    np.testing.assert_allclose(J_hat @ (q_dot - expected), 0.0, atol=1e-10)
    with pytest.raises(qs.InvalidShapeError, match=r"joint_jacobian must have shape \(8, 6\)"):
        law.joint_velocity(wrapped, cVe, eJe[:, :6])
    with pytest.raises(qs.InvalidShapeError, match=r"joint_jacobian must have shape \(8, 6\)"):
        law.eye_to_hand_velocity(wrapped, cVf, fVe, eJe[:, :6])


def test_secondary_task_is_projected_on_the_null_space():
    task = point_task(n_points=2)  # 4 rows on 7 dofs: 3-dimensional null space
    cVe, eJe = np.eye(6), rng.normal(size=(6, 7))
    law = qs.ClassicLaw(0.5)
    q0 = law.joint_velocity(task, cVe, eJe)
    de2dt = rng.normal(size=7)
    q1 = law.joint_velocity(task, cVe, eJe, secondary=de2dt)
    J = law.J
    np.testing.assert_allclose(J @ q1, J @ q0, atol=1e-10)  # the main task is untouched
    assert np.linalg.norm(q1 - q0) > 0.1 * np.linalg.norm(de2dt)
    P = law.projector("classic")
    np.testing.assert_allclose(P @ P, P, atol=1e-10)
    np.testing.assert_allclose(P, P.T, atol=1e-12)


def test_large_projector_keeps_error_norm_decrease_when_task_uses_every_dof():
    task = point_task(n_points=4)  # 8 rows, rank 6 on 6 dofs: the classic projector is zero
    J = task.interaction_matrix()
    e = 3.0 * task.error() / np.linalg.norm(task.error())  # |e| > 0.7: fully the large operator
    _, _, Vr = pseudo_inverse(J)
    classic = classic_projector(Vr)
    np.testing.assert_allclose(classic, 0.0, atol=1e-10)
    P = large_projector(J, e, classic)
    assert np.linalg.matrix_rank(P) == 5
    np.testing.assert_allclose(e @ J @ P, 0.0, atol=1e-10)  # d|e|^2/dt unchanged by P e2_dot


def test_large_projector_switches_to_classic_for_small_errors():
    J = rng.normal(size=(4, 7))
    _, _, Vr = pseudo_inverse(J)
    classic = classic_projector(Vr)
    e = np.full(4, 0.01)
    np.testing.assert_allclose(large_projector(J, e, classic), classic)


def test_joint_limit_avoidance_pushes_away_from_limits():
    q_min, q_max = -np.ones(3), np.ones(3)
    q = np.array([0.95, 0.0, -0.95])  # joint 0 near its upper limit, joint 2 near its lower one
    q_dot = np.array([0.2, 0.1, -0.2])
    term = joint_limit_avoidance(q, q_dot, q_min, q_max, np.eye(3))
    assert term[0] < 0 and term[2] > 0 and term[1] == 0.0
    # inside the safe band nothing happens
    np.testing.assert_array_equal(
        joint_limit_avoidance(np.zeros(3), q_dot, q_min, q_max, np.eye(3)), 0.0
    )


def test_joint_limit_avoidance_departs_from_visp_carry_over():
    # the docstring's example: ViSP adds joint 0's term again for joint 1 (past q_l0, b = 2 >= 1),
    # giving (-0.68, 0, 0); here joint 1 contributes 0
    q_min, q_max = -np.ones(3), np.ones(3)
    term = joint_limit_avoidance([0.95, 0.95, 0.0], [0.2, 2.0, 0.0], q_min, q_max, np.eye(3))
    np.testing.assert_allclose(term, [-(1 + 0.7) * 0.2, 0.0, 0.0], atol=1e-15)
    alone = joint_limit_avoidance([0.95, 0.0, 0.0], [0.2, 2.0, 0.0], q_min, q_max, np.eye(3))
    np.testing.assert_allclose(term, alone, atol=1e-15)  # joint 1 adds nothing


def test_joint_limit_avoidance_bad_input():
    with pytest.raises(qs.InvalidBoundsError):
        joint_limit_avoidance(np.zeros(2), np.zeros(2), [1.0, 0.0], [0.0, 1.0], np.eye(2))
    with pytest.raises(qs.InvalidShapeError):
        joint_limit_avoidance(np.zeros(3), np.zeros(2), [-1.0, -1.0], [1.0, 1.0], np.eye(2))
    with pytest.raises(qs.InvalidValueError, match="rho"):
        joint_limit_avoidance(
            np.zeros(2), np.zeros(2), [-1.0, -1.0], [1.0, 1.0], np.eye(2), rho=0.7
        )


def test_law_bad_shapes_and_options():
    task = point_task()
    law = qs.ClassicLaw()
    with pytest.raises(qs.InvalidShapeError):
        law.joint_velocity(task, np.eye(5), np.eye(6))
    with pytest.raises(qs.InvalidShapeError):
        law.camera_velocity(task, desired_rate=np.zeros(3))
    with pytest.raises(qs.NonFiniteError):
        law.camera_velocity(task, target_motion=np.full(8, np.nan))
    with pytest.raises(qs.InvalidShapeError):
        law.joint_velocity(task, np.eye(6), np.eye(6), secondary=np.zeros(4))
    with pytest.raises(qs.UnknownOptionError, match="classic, large"):
        law.projector("huge")
    with pytest.raises(qs.InvalidValueError, match="no control step"):
        qs.ClassicLaw().projector()
