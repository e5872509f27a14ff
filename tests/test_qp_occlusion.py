"""OcclusionLimit: the distance rows' Jacobian against finite differences (world and link-carried
occluders, eye-in-hand and eye-to-hand), which occluders count, and closed loops that keep the points
clear of an occluder."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import QpServoError
from qpservo.features.projection import transform_points
from qpservo.qp import StepContext
from qpservo.spatial import inverse

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
SQUARE = np.array([[-0.08, -0.08, 0.6], [0.08, -0.08, 0.6], [0.08, 0.08, 0.6], [-0.08, 0.08, 0.6]])


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def eye_in_hand(robot, q0):
    """World points 0.6 m in front of the camera at q0, and a function q -> context with them seen."""
    wP = transform_points(robot.fMc(q0), SQUARE)

    def context(q):
        points = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
        task = qs.VisualTask()
        task.add(points, points)
        return StepContext(robot, q, task, dt=0.01, gain=1.0)

    return wP, context


def fd_check(limit, context, q, rng, h=1e-6):
    y0, J, active = limit._rows(context(q))
    assert active.any()
    for _ in range(3):
        v = rng.standard_normal(q.shape[0])
        y_plus = limit._rows(context(q + h * v))[0]
        y_minus = limit._rows(context(q - h * v))[0]
        fd = (y_plus - y_minus) / (2 * h)
        np.testing.assert_allclose((J @ v)[active], fd[active], rtol=1e-5, atol=1e-4)


def test_jacobian_world_occluders_eye_in_hand(robot):
    rng = np.random.default_rng(4)
    q0 = robot.q_home + np.array([0.1, -0.1, 0.1, 0.1, -0.1, 0.1, 0.2])
    wP, context = eye_in_hand(robot, q0)
    fMc = robot.fMc(q0)
    between = transform_points(fMc, np.array([[0.02, 0.01, 0.3]]))[0]  # half way to the target
    end0 = transform_points(fMc, np.array([[-0.2, 0.05, 0.35]]))[0]
    end1 = transform_points(fMc, np.array([[0.2, -0.03, 0.4]]))[0]
    limit = qs.OcclusionLimit(CAMERA, [qs.SphereOccluder(between, 0.02), qs.CapsuleOccluder(end0, end1, 0.01)])
    for _ in range(3):
        q = q0 + rng.uniform(-0.05, 0.05, robot.nq)
        fd_check(limit, context, q, rng)


def test_jacobian_link_occluder_and_clipped_capsule(robot):
    """A capsule carried by link 7 and a pole crossing the camera plane (one end clipped)."""
    rng = np.random.default_rng(5)
    q0 = robot.q_home + np.array([0.0, 0.1, 0.0, -0.1, 0.0, 0.2, 0.1])
    wP, context = eye_in_hand(robot, q0)
    fMc = robot.fMc(q0)
    behind = transform_points(fMc, np.array([[0.05, -0.3, -0.2]]))[0]
    ahead = transform_points(fMc, np.array([[0.03, 0.3, 0.45]]))[0]
    link = qs.CapsuleOccluder([0.0, 0.0, -0.05], [0.0, 0.0, 0.05], 0.03, frame="panda_link5")
    limit = qs.OcclusionLimit(CAMERA, [qs.CapsuleOccluder(behind, ahead, 0.01), link])
    for _ in range(3):
        fd_check(limit, context, q0 + rng.uniform(-0.05, 0.05, robot.nq), rng)


def test_jacobian_eye_to_hand_self_occlusion(robot):
    """Fixed camera, markers on the flange, the forearm (link 5) as a capsule: both move with q."""
    rng = np.random.default_rng(6)
    q0 = robot.q_home
    fMe = robot.fMe(q0)
    fMc = fMe.copy()
    fMc[:3, 3] += fMe[:3, :3] @ np.array([0.0, 0.0, 0.7])
    fMc[:3, :3] = fMe[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    eP = np.array([[0.04, 0.04, 0.0], [-0.04, 0.04, 0.0], [-0.04, -0.04, 0.0], [0.04, -0.04, 0.0]])

    def context(q):
        points = qs.ImagePoint.from_points(transform_points(inverse(fMc) @ robot.fMe(q), eP))
        task = qs.VisualTask()
        task.add(points, points)
        return StepContext(robot, q, task, dt=0.01, gain=1.0, fMc=fMc)

    # a capsule on link 7 sticking out towards the camera: in front of the markers
    limit = qs.OcclusionLimit(CAMERA, [qs.CapsuleOccluder([0.05, 0.0, 0.2], [0.05, 0.0, 0.35], 0.02,
                                                          frame="panda_link7")])
    ctx = context(q0)
    assert limit._rows(ctx)[2].any()
    for _ in range(3):
        fd_check(limit, context, q0 + rng.uniform(-0.05, 0.05, robot.nq), rng)


def test_which_occluders_count(robot):
    q0 = robot.q_home
    _, context = eye_in_hand(robot, q0)
    fMc = robot.fMc(q0)
    ctx = context(q0)
    behind_target = transform_points(fMc, np.array([[0.0, 0.0, 1.2]]))[0]
    behind_camera = transform_points(fMc, np.array([[0.0, 0.0, -0.3]]))[0]
    between = transform_points(fMc, np.array([[0.0, 0.0, 0.3]]))[0]
    limit = qs.OcclusionLimit(CAMERA, [qs.SphereOccluder(behind_target, 0.05), qs.SphereOccluder(behind_camera, 0.05),
                                       qs.SphereOccluder(between, 0.02)], margin=5.0)
    d = limit.distances(ctx)
    assert d.shape == (4, 3)
    assert np.isnan(d[:, 0]).all() and np.isnan(d[:, 1]).all()  # behind the points, behind the camera
    # the square's corners at (+-80, +-80) px from the centre: their lines of sight at atan(0.08 sqrt(2) / 0.6)
    # from the axis, the ball's cone at asin(0.02 / 0.3), in pixels of the focal length (600 px)
    angular = 600 * (np.arctan(np.hypot(0.08, 0.08) / 0.6) - np.arcsin(0.02 / 0.3))
    np.testing.assert_allclose(d[:, 2], angular, rtol=1e-9)
    # at most the pixel distance to the ball's true image (a circle of radius f R / sqrt(Z^2 - R^2) here)
    assert np.all(d[:, 2] <= np.hypot(80.0, 80.0) - 600 * 0.02 / np.sqrt(0.3 ** 2 - 0.02 ** 2))
    G, h, lower = limit.compute_qp_inequalities(ctx, 0.01)
    assert G.shape == (12, robot.nq)
    assert np.isinf(lower[[0, 1, 3, 4]]).all() and np.all(np.isfinite(lower[2::3]))


def test_bad_occluders_are_refused():
    with pytest.raises(QpServoError, match="radius"):
        qs.SphereOccluder([0, 0, 1], -0.1)
    with pytest.raises(QpServoError, match="p1"):
        qs.CapsuleOccluder([0, 0, 1], [0, 0], 0.1)
    with pytest.raises(QpServoError, match="SphereOccluder"):
        qs.OcclusionLimit(CAMERA, [])
    with pytest.raises(QpServoError, match="margin"):
        qs.OcclusionLimit(CAMERA, [qs.SphereOccluder([0, 0, 1], 0.1)], margin=-1.0)


def run_loop(robot, limits, q0, wP, goal, steps=200, gain=2.0):
    """Kinematic closed loop of the QP law (joint integration), returns the joints and points seen."""
    law = qs.QPLaw(gain=gain, dt=0.02, limits=limits, damping=1e-4)
    task = qs.VisualTask()
    q, history = q0.copy(), []
    for _ in range(steps):
        seen = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
        if not task.pairs:
            task.add(seen, goal)
        task.update(0, seen)
        step = law.step(task, robot, q)
        assert np.isfinite(step.q_dot).all() and np.all(np.abs(step.q_dot) <= robot.v_max + 1e-9)
        history.append((q.copy(), step))
        q = q + step.q_dot * law.dt
    return history


def test_closed_loop_keeps_the_points_clear_of_a_sphere(robot):
    """A translation of the camera sweeps the image points across a ball's image: without the limit a
    point passes behind the ball, with it every point stays ``margin`` px clear at every step and the
    task still converges (the ball is off the straight path's end)."""
    q0 = robot.q_home.copy()
    fMc0 = robot.fMc(q0)
    wP = transform_points(fMc0, SQUARE)
    goal = qs.ImagePoint.from_points(SQUARE + [0.12, 0.0, 0.0])  # the points move right by ~120 px
    ball = qs.SphereOccluder(transform_points(fMc0, np.array([[-0.07, -0.04, 0.3]]))[0], 0.01)
    limit = qs.OcclusionLimit(CAMERA, [ball], margin=5.0)
    base = [qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA)]

    def worst(history):
        out = []
        for q, _ in history:
            _, context = eye_in_hand(robot, q)
            seen = qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP))
            task = qs.VisualTask()
            task.add(seen, seen)
            out.append(np.nanmin(limit.distances(StepContext(robot, q, task))))
        return np.array(out)

    free = worst(run_loop(robot, base, q0, wP, goal))
    kept = run_loop(robot, [*base, limit], q0, wP, goal)
    d = worst(kept)
    assert free.min() < 0.0  # a point's line of sight crosses the ball without the limit
    assert d.min() >= 5.0 - 0.5  # the damper keeps the margin (to its first-order prediction)
    last = kept[-1][1]
    assert np.abs(last.context.error).max() * 600 < 2.0  # converged to 2 px


def _hidden(P0, P1, R, xy, depth):
    """Whether the line of sight of normalized point xy (2,) meets the capsule P0-P1 (camera frame) before
    the depth ``depth`` (ray sampled densely)."""
    ray = np.array([xy[0], xy[1], 1.0])
    s = np.linspace(0.0, depth, 40001)[:, None] * ray
    ab = P1 - P0
    t = np.clip(((s - P0) @ ab) / max(ab @ ab, 1e-300), 0.0, 1.0)
    return bool((np.linalg.norm(s - (P0 + t[:, None] * ab), axis=1) < R).any())


def _limit_in_camera_frame(robot, q, occluders_c, points_c, margin=10.0):
    """An OcclusionLimit of occluders given in the camera frame at q, and the context of points_c (N, 3)."""
    fMc = robot.fMc(q)
    occ = []
    for o in occluders_c:
        if len(o) == 2:
            occ.append(qs.SphereOccluder(transform_points(fMc, np.array([o[0]]))[0], o[1]))
        else:
            occ.append(qs.CapsuleOccluder(*transform_points(fMc, np.array(o[:2])), o[2]))
    points = qs.ImagePoint.from_points(np.asarray(points_c, dtype=float))
    task = qs.VisualTask()
    task.add(points, points)
    return qs.OcclusionLimit(CAMERA, occ, margin=margin), StepContext(robot, q, task, dt=0.02, gain=1.0)


def test_an_occluder_near_the_camera_plane_counts(robot):
    """A capsule 2.5 cm ahead of the lens (R = 2 cm: its axis within R + 1 cm of the camera plane) was
    ignored: distances NaN, every row's lower side -inf, though it hid 3 of the 4 points. A ball's
    distance jumped from -1049 px (centre R + 1.01 cm ahead) to 'does not count' (R + 0.99 cm). Now both
    count, with the exact silhouette: the hidden points are at negative distances, the one in sight at a
    positive one, and the ball's distances move continuously."""
    q = robot.q_home
    R = 0.02
    uv = np.array([[320.0, 300.0], [200.0, 400.0], [500.0, 350.0], [320.0, 100.0]])
    xy = (uv - [320.0, 240.0]) / 600.0
    points = np.column_stack([xy * 0.6, np.full(4, 0.6)])
    p0, p1 = np.array([-0.1, 0.02, 0.025]), np.array([0.1, 0.02, 0.025])
    limit, ctx = _limit_in_camera_frame(robot, q, [(p0, p1, R)], points)
    d = limit.distances(ctx)[:, 0]
    hidden = np.array([_hidden(p0, p1, R, p, 0.6) for p in xy])
    assert hidden.tolist() == [True, True, True, False]
    assert np.all(np.isfinite(d)) and np.all((d < 0) == hidden)
    _, _, lower = limit.compute_qp_inequalities(ctx, 0.02)
    assert np.all(np.isfinite(lower))
    previous = None
    for zc in np.linspace(R + 0.0201, R + 0.0001, 201):  # through R + 1 cm, until the lens nearly touches it
        limit, ctx = _limit_in_camera_frame(robot, q, [(np.array([0.0, 0.01, zc]), R)], points)
        d = limit.distances(ctx)[:, 0]
        assert np.all(np.isfinite(d)) and np.all(d < 0.0)  # the ball hides every point
        if previous is not None:
            assert np.abs(d - previous).max() < 8.0  # [px] per 0.1 mm: no jump
        previous = d


def test_an_occluder_crossing_the_camera_plane_moves_out_continuously(robot):
    """A ball beside the camera moved from 20 cm ahead through the camera plane to behind it: its rows
    count until it is wholly behind (z + R <= 0), its distance changes continuously (no jump from
    'hides everything' to 'does not count'), and it is far above the margin when it stops counting."""
    q = robot.q_home
    points = np.array([[-0.05, -0.05, 0.5], [0.05, -0.05, 0.5], [0.05, 0.05, 0.5], [-0.05, 0.05, 0.5]])
    R, previous = 0.03, None
    for zc in np.linspace(0.2, -0.05, 251):
        limit, ctx = _limit_in_camera_frame(robot, q, [(np.array([0.12, 0.0, zc]), R)], points)
        d = limit.distances(ctx)[:, 0]
        assert np.all(np.isfinite(d)) == (zc + R > 0.0)
        if zc + R > 0.0:
            if previous is not None:
                assert np.abs(d - previous).max() < 10.0  # [px] per mm
            previous = d
        else:
            assert previous.min() > 200.0  # the last rows that counted were inactive
            break
    else:
        raise AssertionError("the ball never stopped counting")


def test_the_distance_is_the_exact_silhouettes_and_never_above_the_pixel_distance(robot):
    """A ball off the optical axis is seen as an ellipse, larger than the disc f R / (Z - R) the rows
    used: a hidden point was reported 4.7 px clear (review_lim/occ_silhouette_scan.py). The angle to
    the ball's cone is exact: a point is hidden exactly when its distance is negative, and the distance
    is at most the pixel distance to any hidden pixel."""
    q = robot.q_home
    rng = np.random.default_rng(0)
    f = 600.0
    for _ in range(25):
        uc, vc = rng.uniform(0, 640), rng.uniform(0, 480)
        Z = rng.uniform(0.25, 1.0)
        R = rng.uniform(0.01, 0.1) * Z
        C = np.array([(uc - 320) / f * Z, (vc - 240) / f * Z, Z])
        ang = rng.uniform(0, 2 * np.pi, 24)
        rad = f * R / (Z - R) + rng.uniform(-10, 20, 24)
        uv = np.column_stack([uc + rad * np.cos(ang), vc + rad * np.sin(ang)])
        xy = (uv - [320.0, 240.0]) / f
        limit, ctx = _limit_in_camera_frame(robot, q, [(C, R)], np.column_stack([xy * 3.0, np.full(24, 3.0)]))
        d = limit.distances(ctx)[:, 0]
        rays = np.column_stack([xy, np.ones(24)])
        rays /= np.linalg.norm(rays, axis=1)[:, None]
        miss = np.linalg.norm(C[None] - (rays @ C)[:, None] * rays, axis=1)  # the lines of sight's distance to C
        hidden = miss < R
        sure = np.abs(miss - R) > 1e-9
        assert np.all(((d < 0) == hidden)[sure])
        for k in np.flatnonzero(~hidden):  # no hidden pixel nearer than d
            assert np.all(np.linalg.norm(uv[hidden] - uv[k], axis=1) >= d[k] - 1e-9)


def test_jacobian_of_occluders_near_and_across_the_camera_plane(robot):
    """Finite differences where the rows used to clip the segment (ends within R + 1 cm of the camera
    plane) and for capsules across it (one end behind the camera)."""
    rng = np.random.default_rng(7)
    q0 = robot.q_home + np.array([0.05, -0.05, 0.05, 0.05, -0.05, 0.1, 0.1])
    wP, context = eye_in_hand(robot, q0)
    fMc = robot.fMc(q0)
    near = [qs.SphereOccluder(transform_points(fMc, np.array([[0.06, 0.02, 0.015]]))[0], 0.02),
            qs.CapsuleOccluder(*transform_points(fMc, np.array([[-0.1, 0.03, 0.02], [0.1, 0.02, 0.03]])), 0.015),
            qs.CapsuleOccluder(*transform_points(fMc, np.array([[0.1, -0.05, -0.1], [-0.05, 0.04, 0.3]])), 0.01)]
    limit = qs.OcclusionLimit(CAMERA, near)
    for _ in range(3):
        fd_check(limit, context, q0 + rng.uniform(-0.02, 0.02, robot.nq), rng)
