"""Uncertainty: its validation, the pixel-rate bound checked by sampling truths inside the bounds, and the
tightened field-of-view rows keeping the sampled true points inside (linearised)."""

from __future__ import annotations

import math

import numpy as np
import pytest

import qpservo as qs
from qpservo.camera import PinholeCamera
from qpservo.errors import InvalidValueError
from qpservo.qp.context import StepContext
from qpservo.qp.prediction import TWIST_BOUND
from qpservo.spatial import exp6, twist_transform
from qpservo.uncertainty import Uncertainty, twist_bound

CAMERA = PinholeCamera()


@pytest.mark.parametrize("kwargs, match", [
    (dict(focal=-0.1), "focal"),
    (dict(focal=1.0), "focal"),
    (dict(depth=1.0), "depth"),
    (dict(depth=float("nan")), "depth"),
    (dict(principal_point=float("inf")), "principal_point"),
    (dict(rotation=4.0), "rotation"),
    (dict(translation=-0.01), "translation"),
    (dict(translation="2 cm"), "translation"),
])
def test_invalid_uncertainty_raises_a_clear_error(kwargs, match):
    with pytest.raises(InvalidValueError, match=match):
        Uncertainty(**kwargs)


def test_uncertainty_is_exported_and_validated_where_it_is_used():
    u = qs.Uncertainty(focal=0.2, principal_point=10, depth=0.5, rotation=0.1, translation=0.02)
    assert not u.is_zero and Uncertainty().is_zero
    wide = u.widened(2.0)
    assert wide.focal == 0.4 and wide.principal_point == 20 and wide.depth == 0.9  # capped at 0.9
    with pytest.raises(InvalidValueError, match="widening"):
        u.widened(0.5)
    with pytest.raises(InvalidValueError, match="uncertainty"):
        qs.FieldOfViewLimit(CAMERA, uncertainty=0.2)
    with pytest.raises(InvalidValueError, match="uncertainty"):
        qs.OcclusionLimit(CAMERA, [qs.SphereOccluder([0, 0, 1], 0.05)], uncertainty={"focal": 0.2})


@pytest.mark.parametrize("factor", [1.0, 1.05, 1.5, 2.0, 8.0, 1e3])
def test_a_widening_never_narrows_a_stated_bound(factor):
    # widened capped the relative bounds at 0.9 while the constructor allows up to < 1: a stated 0.95
    # "widened" x1.5 became 0.9, and the pixel-rate bound of the tightened rows shrank
    from qpservo.uncertainty import MAX_RELATIVE

    uv, Z, vbar = np.array([[500.0, 400.0], [100.0, 60.0]]), np.array([0.6, 1.5]), np.full(6, 0.3)
    for relative in (0.0, 0.1, 0.5, 0.85, 0.9, 0.95, 0.999):
        for rotation in (0.0, 0.3, 2.0, math.pi):
            u = Uncertainty(focal=relative, principal_point=5.0, depth=relative, rotation=rotation,
                            translation=0.01)
            w = u.widened(factor)
            for name, cap in (("focal", MAX_RELATIVE), ("depth", MAX_RELATIVE), ("rotation", math.pi)):
                stated, wide = getattr(u, name), getattr(w, name)
                assert wide >= stated, (name, stated, factor, wide)
                assert wide == (stated if stated >= cap else min(stated * factor, cap)), (name, stated, factor)
            assert (w.principal_point, w.translation) == pytest.approx((5.0 * factor, 0.01 * factor))
            # so the bounds the tightened rows use never shrink either
            assert np.all(w.pixel_rate_bound(CAMERA, uv, Z, vbar) >= u.pixel_rate_bound(CAMERA, uv, Z, vbar))
    with pytest.raises(InvalidValueError, match="widening"):
        Uncertainty(focal=0.95).widened(float("nan"))


def _rate_rows(px, py, u0, v0, uv, Z):
    """The pixel-rate coefficients (N, 2, 6) of points at pixels uv (N, 2) [px], depths Z (N,) [m]."""
    x, y = (uv[:, 0] - u0) / px, (uv[:, 1] - v0) / py
    L = np.zeros((len(Z), 2, 6))
    L[:, 0] = np.column_stack([-1 / Z, 0 * Z, x / Z, x * y, -(1 + x * x), y]) * px
    L[:, 1] = np.column_stack([0 * Z, -1 / Z, y / Z, 1 + y * y, -x * y, -x]) * py
    return L


def _random_rotation(rng, max_angle):
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return exp6(np.concatenate([np.zeros(3), axis * rng.uniform(0, max_angle)]))[:3, :3]


def _sample_truth(rng, u: Uncertainty, camera, n):
    """A true camera, true depth factors (n,) and a true-from-believed twist transform inside the bounds."""
    scale = lambda: 1.0 / (1.0 + rng.uniform(-u.focal, u.focal))  # believed = true (1 + eps)  # noqa: E731
    true = dict(px=camera.px * scale(), py=camera.py * scale(),
                u0=camera.u0 + rng.uniform(-1, 1) * u.principal_point,
                v0=camera.v0 + rng.uniform(-1, 1) * u.principal_point)
    depth = 1.0 / (1.0 + rng.uniform(-u.depth, u.depth, n))  # Z' = Z / (1 + eps)
    E = np.eye(4)
    E[:3, :3] = _random_rotation(rng, u.rotation)
    t = rng.normal(size=3)
    E[:3, 3] = t / np.linalg.norm(t) * rng.uniform(0, u.translation)
    return true, depth, twist_transform(E)


@pytest.mark.parametrize("u", [
    Uncertainty(focal=0.2),
    Uncertainty(principal_point=10.0),
    Uncertainty(depth=0.5),
    Uncertainty(rotation=math.radians(5), translation=0.02),
    Uncertainty(focal=0.2, principal_point=10.0, depth=0.5, rotation=math.radians(5), translation=0.02),
])
def test_sampled_truths_never_exceed_the_pixel_rate_bound(u):
    rng = np.random.default_rng(3)
    uv = rng.uniform([0, 0], [639, 479], (12, 2))
    Z = rng.uniform(0.3, 1.5, 12)
    vbar = np.array([0.3, 0.2, 0.25, 0.8, 1.0, 1.2])
    bound = u.pixel_rate_bound(CAMERA, uv, Z, vbar)  # (12, 2) [px/s]
    g = _rate_rows(CAMERA.px, CAMERA.py, CAMERA.u0, CAMERA.v0, uv, Z)
    worst = np.zeros_like(bound)
    for _ in range(400):
        v = rng.uniform(-1, 1, 6) * vbar
        true, depth, V = _sample_truth(rng, u, CAMERA, 12)
        g_true = _rate_rows(true["px"], true["py"], true["u0"], true["v0"], uv, Z * depth)
        error = np.abs(g_true @ (V @ v) - g @ v)
        worst = np.maximum(worst, error)
    assert np.all(worst <= bound * (1 + 1e-9) + 1e-9)
    # and the bound is not vacuous: sampled truths reach a good part of it
    assert worst.max() >= 0.25 * bound.max()


class _Camera6:
    """A free-flying camera as a 6-joint robot: the joint velocities are the camera twist."""

    nq = 6
    v_max = np.full(6, 2.0)
    q_min, q_max = np.full(6, -10.0), np.full(6, 10.0)

    def camera_jacobian(self, q):
        return np.eye(6)


def test_tightened_rows_keep_sampled_true_points_inside_the_image_margin():
    """One QP step near the image border with the uncertain limit: for every sampled truth inside the
    bounds, the true (linearised) next pixel of every point that started at least its tightening inside
    stays inside camera.bounds(margin), while the believed rows alone would let some truths out."""
    u = Uncertainty(focal=0.2, principal_point=10.0, depth=0.5, rotation=math.radians(5), translation=0.02)
    robot, dt, gamma, margin = _Camera6(), 0.04, 1.0, 20.0
    uv = np.array([[585.0, 240.0], [540.0, 300.0], [600.0, 150.0], [560.0, 420.0]])
    Z = np.array([0.6, 0.7, 0.5, 0.8])
    x, y = CAMERA.pixel_to_normalized(uv[:, 0], uv[:, 1])
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x, y, Z), qs.ImagePoint(x + 0.4, y, Z))  # the task pulls every point to the right
    fov = qs.FieldOfViewLimit(CAMERA, margin=margin, gain=gamma, uncertainty=u)
    plain = qs.FieldOfViewLimit(CAMERA, margin=margin, gain=gamma)
    results = {}
    for name, limit in (("uncertain", fov), ("plain", plain)):
        law = qs.QPLaw(gain=2.0, dt=dt, limits=[qs.JointVelocityLimit(robot), limit])
        step = law.step(task, robot, np.zeros(6))
        results[name] = step
    step = results["uncertain"]
    assert step.prediction is not None and step.prediction.certified
    q_dot = step.q_dot
    ctx = step.context
    vbar = ctx.memo.get(TWIST_BOUND, twist_bound(ctx.camera_jacobian, np.zeros(6)))
    assert np.all(np.abs(ctx.camera_jacobian @ q_dot) <= vbar * (1 + 1e-6) + 1e-9)
    b = fov.tightening(ctx).reshape(-1, 2)
    lower, upper = CAMERA.bounds(margin)
    start_inside = np.minimum(uv - lower, upper - uv) >= b  # (N, 2): rows that start b inside
    assert start_inside.any()
    rng = np.random.default_rng(11)
    escaped = {"uncertain": 0, "plain": 0}
    for _ in range(500):
        true, depth, V = _sample_truth(rng, u, CAMERA, 4)
        g_true = _rate_rows(true["px"], true["py"], true["u0"], true["v0"], uv, Z * depth)
        for name, s in results.items():
            nxt = uv + dt * (g_true @ (V @ s.q_dot))
            out = (nxt < lower - 1e-9) | (nxt > upper + 1e-9)
            if name == "uncertain":
                assert not np.any(out & start_inside)
            escaped[name] += int(out.any())
    assert escaped["uncertain"] == 0
    assert escaped["plain"] > 0  # the plain rows hold for the belief only


def test_a_zero_uncertainty_gives_the_plain_command():
    robot = _Camera6()
    uv = np.array([[600.0, 240.0], [540.0, 300.0], [500.0, 150.0], [560.0, 420.0]])
    x, y = CAMERA.pixel_to_normalized(uv[:, 0], uv[:, 1])
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x, y, 0.6), qs.ImagePoint(x - 0.4, y, 0.6))
    commands = []
    for u in (None, Uncertainty()):
        law = qs.QPLaw(gain=2.0, dt=0.04, limits=[qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA, uncertainty=u)])
        step = law.step(task, robot, np.zeros(6))
        commands.append(step.q_dot)
        assert (step.prediction is None) == (u is None)
    np.testing.assert_allclose(commands[0], commands[1], atol=1e-9)
    ctx = StepContext(robot, np.zeros(6), task, 0.04)
    assert qs.FieldOfViewLimit(CAMERA).tightening(ctx) is None


class _Watched(_Camera6):
    """The 6 joints move the target in front of a fixed camera (eye-to-hand form, J_c = I)."""

    def eye_to_hand_jacobian(self, L, q, fMc):
        return np.asarray(L, dtype=float) @ np.eye(6)


def test_uncertain_occlusion_rows_are_tightened_and_enforce_the_twist_bound():
    robot = _Watched()
    x, y = CAMERA.pixel_to_normalized(np.array([220.0, 400.0]), np.array([240.0, 250.0]))
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x, y, 1.0), qs.ImagePoint(x + 0.05, y, 1.0))
    occluder = [qs.SphereOccluder([0.0, 0.0, 0.5], 0.03)]  # at the optical axis, 0.5 m ahead ("world" = camera here)
    plain = qs.OcclusionLimit(CAMERA, occluder, margin=10.0)
    tight = qs.OcclusionLimit(CAMERA, occluder, margin=10.0, uncertainty=Uncertainty(focal=0.2, principal_point=5.0))
    ctx = StepContext(robot, np.zeros(6), task, 0.04, fMc=np.eye(4))
    assert tight.num_rows(ctx) == plain.num_rows(ctx) + 6
    y0, _, lower0, _ = plain.barrier_rows(ctx)
    y1, _, lower1, upper1 = tight.barrier_rows(ctx)
    np.testing.assert_allclose(y1[:2], y0)
    active = np.isfinite(lower0)
    assert active.any() and np.all(lower1[:2][active] > lower0[active])  # tightened, capped at the distance
    assert np.all(lower1[:2][active] <= np.maximum(y0[active], lower0[active]) + 1e-9)
    vbar = ctx.memo["uncertainty.twist_bound"]
    np.testing.assert_allclose(upper1[2:], vbar * 0.04 / tight.gain)  # the 6 twist rows


def test_a_point_in_the_uncertainty_band_is_not_said_to_be_outside_the_image():
    """3 px inside the margin, within the band a stated uncertainty keeps from it: the tightened row
    excludes q_dot = 0, and the message says why instead of "points outside the image?"."""
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = PinholeCamera()
    U = qs.Uncertainty(focal=0.2, principal_point=10.0, depth=0.3)
    uv = np.array([[camera.width - 1 - 20.0 - 3.0, 240.0], [300.0, 250.0]])
    x = (uv - [camera.u0, camera.v0]) / [camera.px, camera.py]
    cP = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), qs.ImagePoint.from_points(cP * [1.2, 1.2, 1.0]))
    fov = qs.FieldOfViewLimit(camera, margin=20.0, uncertainty=U)
    law = qs.QPLaw(gain=2.0, dt=0.01, limits=[fov, qs.JointVelocityLimit(robot)])
    step = law.step(task, robot, robot.q_home, keep_visible=qs.ImagePoint(x[:, 0], x[:, 1], np.array([0.5, 0.55])))
    assert "FieldOfViewLimit[point 0 u max]" in step.violated_at_start
    assert "within the band the stated uncertainty keeps" in step.message
    plain = qs.QPLaw(gain=2.0, dt=0.01, limits=[qs.FieldOfViewLimit(camera, margin=20.0), qs.JointVelocityLimit(robot)])
    assert not plain.step(task, robot, robot.q_home, keep_visible=qs.ImagePoint(x[:, 0], x[:, 1], np.array([0.5, 0.55]))).violated_at_start


def _angular_distance(xy, Z_unused, C, R, f):
    """f (angle(line of sight of xy (N, 2), C) - asin(R / |C|)) (N,) [px]: a point's distance to a ball's image."""
    rays = np.column_stack([xy, np.ones(len(xy))])
    cos = rays @ C / (np.linalg.norm(rays, axis=1) * np.linalg.norm(C))
    return f * (np.arccos(np.clip(cos, -1.0, 1.0)) - np.arcsin(R / np.linalg.norm(C)))


def test_occlusion_tightening_holds_for_sampled_truths():
    """The tightening of the angular occlusion rows: for sampled truths inside all five bounds, the true
    distance is at least the believed one less the position part e_i + e_j, and the true rate (to first
    order) within the rate part of the believed one, for every command within the step's twist bound."""
    from qpservo.spatial import twist_transform

    u = Uncertainty(focal=0.1, principal_point=5.0, depth=0.3, rotation=math.radians(3), translation=0.01)
    robot, gamma, dt = _Watched(), 0.5, 0.04
    uv = np.array([[250.0, 200.0], [420.0, 260.0], [330.0, 330.0], [150.0, 380.0]])
    Z = np.array([0.9, 1.0, 0.8, 1.1])
    x, y = CAMERA.pixel_to_normalized(uv[:, 0], uv[:, 1])
    task = qs.VisualTask()
    task.add(qs.ImagePoint(x, y, Z), qs.ImagePoint(x, y, Z))
    C, R = np.array([0.03, 0.02, 0.5]), 0.03
    limit = qs.OcclusionLimit(CAMERA, [qs.SphereOccluder(C, R)], margin=5.0, gain=gamma, uncertainty=u)
    b = {}
    for step in (dt, 1e-12):
        ctx = StepContext(robot, np.zeros(6), task, step, fMc=np.eye(4))
        d_believed, dd_dq, _, _ = limit.barrier_rows(ctx)
        b[step] = limit.tightening(ctx)
    d_believed, dd_dq = d_believed[:4], dd_dq[:4]
    np.testing.assert_allclose(d_believed, _angular_distance(np.column_stack([x, y]), Z, C, R, 600.0), atol=1e-9)
    position, rate = b[1e-12], (b[dt] - b[1e-12]) / (dt / gamma)
    assert np.all(position > 0) and np.all(rate > 0)
    vbar = ctx.memo[TWIST_BOUND]
    rng = np.random.default_rng(8)
    worst_position = worst_rate = 0.0
    for _ in range(400):
        eps = rng.uniform(-u.focal, u.focal, 2)
        true = PinholeCamera(px=600 / (1 + eps[0]), py=600 / (1 + eps[1]), u0=320 + rng.uniform(-5, 5), v0=240 + rng.uniform(-5, 5))
        E = np.eye(4)
        E[:3, :3] = _random_rotation(rng, u.rotation)
        t = rng.normal(size=3)
        E[:3, 3] = t / np.linalg.norm(t) * rng.uniform(0, u.translation)
        xt, yt = true.pixel_to_normalized(uv[:, 0], uv[:, 1])
        xy_t = np.column_stack([xt, yt])
        Ct = E[:3, :3] @ C + E[:3, 3]  # the occluder in the true camera frame
        d_true = _angular_distance(xy_t, None, Ct, R, 600.0)
        assert np.all(d_true >= d_believed - position - 1e-9)
        worst_position = max(worst_position, float(((d_believed - d_true) / position).max()))
        v = rng.uniform(-1, 1, 6) * vbar  # a command within the twist bound
        v_true = twist_transform(E) @ v
        Zt = Z / (1 + rng.uniform(-u.depth, u.depth, 4))
        L = np.zeros((4, 2, 6))
        L[:, 0] = np.column_stack([-1 / Zt, 0 * Zt, xt / Zt, xt * yt, -(1 + xt ** 2), yt])
        L[:, 1] = np.column_stack([0 * Zt, -1 / Zt, yt / Zt, 1 + yt ** 2, -xt * yt, -xt])
        h = 1e-6
        rate_true = (_angular_distance(xy_t + h * (L @ v_true), None, Ct, R, 600.0) - d_true) / h
        gap = np.abs(rate_true - dd_dq @ v)
        assert np.all(gap <= rate + 1e-3), (gap, rate)
        worst_rate = max(worst_rate, float((gap / rate).max()))
    assert worst_position > 0.25 and worst_rate > 0.05  # not vacuous
