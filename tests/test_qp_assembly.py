"""The in-place assembly equals a plain dense reference assembly for every combination of the shipped
terms, and the law's solution equals the reference problem's solution, active sets included."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
import qpsolvers

import qpservo as qs
from qpservo.features.projection import transform_points
from qpservo.qp import QPAssembly, StepContext

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def state(robot, seed):
    """A seeded start: points near the image border, joints near a limit, a previous command."""
    rng = np.random.default_rng(seed)
    q = robot.q_home + rng.uniform(-0.3, 0.3, robot.nq)
    near_limit = np.where(np.arange(robot.nq) % 2 == 0, robot.q_max - 0.002, robot.q_min + 0.002)
    q = np.where(rng.random(robot.nq) < 0.5, near_limit, q)  # some joints 2 mrad from a limit
    Z = rng.uniform(0.4, 0.7, 4)
    xy = np.array([[-0.4, -0.3], [0.42, -0.3], [0.42, 0.32], [-0.4, 0.32]]) + rng.normal(0, 0.01, (4, 2))
    current = qs.ImagePoint(xy[:, 0], xy[:, 1], Z)
    desired = qs.ImagePoint(1.5 * xy[:, 0] + 0.05, 1.5 * xy[:, 1], np.full(4, 0.5))  # outward: FoV binds
    task = qs.VisualTask()
    task.add(current, desired)
    q_dot_prev = rng.uniform(-0.3, 0.3, robot.nq)
    return q, task, q_dot_prev


def reference(robot, q, task, q_dot_prev, law, limits, objectives, soften=False):
    """Dense numpy assembly straight from docs/conventions.md ("QP law"), written independently;
    ``soften``: the relaxed retry (every relaxable limit soft)."""
    n = robot.nq
    e = task.error()
    L = task.interaction_matrix()
    Jc = robot.cVe @ robot.eJe(q)
    J = L @ Jc
    W = np.broadcast_to(np.asarray(law.weight, dtype=float), e.shape)
    lam = law.gain
    H = J.T @ np.diag(W) @ J
    c = J.T @ np.diag(W) @ (lam * e)
    for objective in objectives:
        if isinstance(objective, qs.PostureObjective):
            H += objective.weight * np.eye(n)
            c -= objective.weight * objective.rate * (objective.q_ref - q)
        elif isinstance(objective, qs.LinearObjective):
            H += objective.J.T @ objective.J * objective.weight
            c -= objective.J.T @ objective.b * objective.weight
    H += law.damping * np.eye(n)
    lb, ub = np.full(n, -np.inf), np.full(n, np.inf)
    rows, lower, upper, soft_rho = [], [], [], []
    for limit in limits:
        soft = limit.soft or (soften and limit.relaxable)
        if isinstance(limit, qs.FieldOfViewLimit):
            point = task.pairs[0][0]
            pix = np.column_stack([CAMERA.u0 + CAMERA.px * point.x, CAMERA.v0 + CAMERA.py * point.y]).ravel()
            scale = np.tile([CAMERA.px, CAMERA.py], point.n)
            lo_b, up_b = np.tile(CAMERA.bounds(limit.margin)[0], point.n), np.tile(CAMERA.bounds(limit.margin)[1], point.n)
            G, lo, up = DT * scale[:, None] * J, limit.gain * (lo_b - pix), limit.gain * (up_b - pix)
        else:
            if isinstance(limit, qs.JointPositionLimit):
                lo, up = limit.gain * (limit.q_min - q) / DT, limit.gain * (limit.q_max - q) / DT
            elif isinstance(limit, qs.JointVelocityLimit):
                lo, up = -limit.v_max, limit.v_max
            else:  # acceleration
                lo, up = q_dot_prev - limit.a_max * DT, q_dot_prev + limit.a_max * DT
            if not soft:
                lb, ub = np.maximum(lb, lo), np.minimum(ub, up)
                continue
            G = np.eye(n)
        rows.append((G, soft))
        lower.append(lo)
        upper.append(up)
        soft_rho += [limit.slack_weight] * (G.shape[0] if soft else 0)
    n_w = len(soft_rho)
    nx = n + n_w
    H_all = np.zeros((nx, nx))
    H_all[:n, :n] = H
    H_all[n:, n:] = np.diag(soft_rho)
    c_all = np.concatenate([c, np.zeros(n_w)])
    G_all, w = [], n
    for G, soft in rows:
        block = np.zeros((G.shape[0], nx))
        block[:, :n] = G
        if soft:
            block[:, w : w + G.shape[0]] = -np.eye(G.shape[0])
            w += G.shape[0]
        G_all.append(block)
    G_all = np.vstack(G_all) if G_all else np.zeros((0, nx))
    h_lower = np.concatenate(lower) if lower else np.zeros(0)
    h = np.concatenate(upper) if upper else np.zeros(0)
    lb_all = np.concatenate([lb, np.full(n_w, -np.inf)])
    ub_all = np.concatenate([ub, np.full(n_w, np.inf)])
    return H_all, c_all, G_all, h_lower, h, lb_all, ub_all


def solve_reference(H, c, G, h_lower, h, lb, ub):
    """The reference QP through plain qpsolvers (quadprog, one-sided rows, finite bounds as rows)."""
    finite = np.isfinite(lb) | np.isfinite(ub)
    n = H.shape[0]
    low, up = np.isfinite(h_lower), np.isfinite(h)
    G1 = np.vstack([G[up], -G[low]])
    h1 = np.concatenate([h[up], -h_lower[low]])
    return qpsolvers.solve_qp(H, c, G1 if G1.size else None, h1 if h1.size else None,
                              lb=np.where(finite, lb, -1e20), ub=np.where(finite, ub, 1e20), solver="quadprog",
                              initvals=np.zeros(n))


LIMIT_KINDS = ("position", "velocity", "fov", "acceleration")
COMBINATIONS = [
    (kinds, soft_fov, objectives)
    for r in range(len(LIMIT_KINDS) + 1)
    for kinds in itertools.combinations(LIMIT_KINDS, r)
    for soft_fov in ((False, True) if "fov" in kinds else (False,))
    for objectives in ("none", "posture", "linear")
]


def make_terms(robot, kinds, soft_fov, objectives):
    make = {
        "position": lambda: qs.JointPositionLimit(robot, gain=0.8),
        "velocity": lambda: qs.JointVelocityLimit(robot),
        "fov": lambda: qs.FieldOfViewLimit(CAMERA, margin=20.0, gain=0.6, soft=soft_fov, slack_weight=50.0),
        "acceleration": lambda: qs.JointAccelerationLimit(a_max=5.0, soft=kinds == ("acceleration",)),
    }
    limits = [make[k]() for k in kinds]
    J = np.zeros((2, robot.nq))
    J[0, 0] = J[1, 6] = 1.0
    objective = {"none": [], "posture": [qs.PostureObjective(robot.q_home, rate=2.0, weight=0.05)],
                 "linear": [qs.LinearObjective(J, [0.2, -0.1], weight=0.3)]}[objectives]
    return limits, objective


@pytest.mark.parametrize(("kinds", "soft_fov", "objectives"), COMBINATIONS)
def test_assembly_equals_dense_reference(robot, kinds, soft_fov, objectives):
    n_active = 0
    for seed in range(3):
        q, task, q_dot_prev = state(robot, seed)
        limits, objective = make_terms(robot, kinds, soft_fov, objectives)
        law = qs.QPLaw(gain=20.0, dt=DT, solver="daqp", limits=limits, objectives=objective, damping=1e-3,
                       weight=np.linspace(0.5, 1.5, 8))
        law.q_dot_prev = q_dot_prev
        step = law.step(task, robot, q)
        P = step.problem
        relaxed_retry = step.hard_status != "optimal"  # the hard problem was infeasible
        H, c, G, h_lower, h, lb, ub = reference(robot, q, task, q_dot_prev, law, limits, objective,
                                                soften=relaxed_retry)
        for got, want in ((P.H, H), (P.c, c), (P.G, G), (P.h_lower, h_lower), (P.h, h), (P.lb, lb), (P.ub, ub)):
            np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-9)
        assert step.status in ("optimal", "relaxed")
        x = solve_reference(H, c, G, h_lower, h, lb, ub)
        np.testing.assert_allclose(step.x, x, atol=1e-6)
        # the same active set: the reference solution's bounds and row sides, in the law's labels
        tol = 1e-6

        def near(value, side, tol=tol):
            return np.flatnonzero(np.isfinite(side) & (np.abs(value - side) <= tol * (1 + np.abs(side))))

        want = set()
        for limit, lo, up in P.box_parts:
            want |= {limit.row_label(int(j), None, "upper") for j in near(x[: robot.nq], up)}
            want |= {limit.row_label(int(j), None, "lower") for j in near(x[: robot.nq], lo)}
        Gx = G @ x
        for block in P.rows:
            r = slice(block.start, block.stop)
            want |= {block.limit.row_label(int(i), None, "upper") for i in near(Gx[r], h[r])}
            want |= {block.limit.row_label(int(i), None, "lower") for i in near(Gx[r], h_lower[r])}
        assert set(qs.qp.result.active_constraints(P, step.x, tol=tol)) == want
        n_active += bool(want)
    if kinds and kinds != ("velocity",):
        assert n_active > 0  # the seeded starts do reach the limits: active sets are compared


def test_layout_follows_the_number_of_tracked_points(robot):
    """A new point count is a new layout (sizes once per configuration), and back."""
    q, task, _ = state(robot, 0)
    assembly = QPAssembly([qs.qp.VisualObjective()], [qs.FieldOfViewLimit(CAMERA)])
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    assert assembly.build(ctx).G.shape == (8, robot.nq)
    layout = assembly.layout
    three = qs.VisualTask()
    p = task.pairs[0][0]
    three.add(qs.ImagePoint(p.x[:3], p.y[:3], p.Z[:3]), qs.ImagePoint(p.x[:3], p.y[:3], p.Z[:3]))
    assert assembly.build(StepContext(robot, q, three, dt=DT, gain=1.0)).G.shape == (6, robot.nq)
    assert assembly.layout is not layout
    assert assembly.build(ctx).G.shape == (8, robot.nq)


def test_step_problem_is_a_snapshot(robot):
    """``step.problem`` keeps the step's own QP: the next step does not overwrite it."""
    q, task, _ = state(robot, 1)
    law = qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointPositionLimit(robot), qs.FieldOfViewLimit(CAMERA)])
    first = law.step(task, robot, q)
    c_first = first.problem.c.copy()
    law.step(task, robot, q + 0.05)
    np.testing.assert_array_equal(first.problem.c, c_first)
    second = law.step(task, robot, q + 0.05)
    assert np.abs(second.problem.c - c_first).max() > 1e-6


def test_step_problem_read_after_later_steps_is_its_own(robot):
    """The snapshot is copied when the next build would overwrite it: a problem first read after two
    more steps still holds its own step's values (equal to a step with a fresh law)."""
    q, task, _ = state(robot, 1)

    def law():
        return qs.QPLaw(gain=2.0, dt=DT, limits=[qs.JointPositionLimit(robot), qs.FieldOfViewLimit(CAMERA)])

    stepping = law()
    first = stepping.step(task, robot, q)
    stepping.step(task, robot, q + 0.05)
    stepping.step(task, robot, q - 0.05)
    reference = law().step(task, robot, q).problem
    np.testing.assert_array_equal(first.problem.c, reference.c)
    np.testing.assert_array_equal(first.problem.G, reference.G)
    np.testing.assert_array_equal(first.problem.h, reference.h)


def test_strict_step_problem_read_after_later_steps_is_its_own(robot):
    """With strict priorities the command's problem is the second level's, kept in place step after
    step: a step's problem read after two more steps still holds its own values (those of a fresh law),
    and the solver sees the same arrays at every step."""
    q, task, _ = state(robot, 1)

    def law():
        return qs.QPLaw(gain=2.0, dt=DT, damping=0.0, limits=[qs.JointPositionLimit(robot), qs.FieldOfViewLimit(CAMERA)])

    stepping = law()
    first = stepping.step(task, robot, q)
    assert first.problem.A.shape[0] > 0  # the second level: the task residual fixed by equalities
    second = stepping.step(task, robot, q + 0.05)
    stepping.step(task, robot, q - 0.05)
    reference = law().step(task, robot, q).problem
    for name in ("H", "c", "G", "h", "h_lower", "A", "b", "lb", "ub"):
        np.testing.assert_array_equal(getattr(first.problem, name), getattr(reference, name), err_msg=name)
    assert np.abs(second.problem.b - first.problem.b).max() > 1e-9
    np.testing.assert_array_equal(first.q_dot, law().step(task, robot, q).q_dot)


def test_eye_to_hand_assembly_uses_the_fixed_camera_jacobian(robot):
    q = robot.q_home
    fMe = robot.fMe(q)
    fMc = fMe.copy()
    fMc[:3, 3] += fMe[:3, :3] @ np.array([0.0, 0.0, 0.6])
    fMc[:3, :3] = fMe[:3, :3] @ np.diag([1.0, -1.0, -1.0])
    eP = np.array([[0.03, 0.03, 0.0], [-0.03, 0.03, 0.0], [-0.03, -0.03, 0.0], [0.03, -0.03, 0.0]])
    points = qs.ImagePoint.from_points(transform_points(np.linalg.inv(fMc) @ fMe, eP))
    task = qs.VisualTask()
    task.add(points, qs.ImagePoint(points.x + 0.01, points.y, points.Z))
    law = qs.QPLaw(gain=1.0, dt=DT, eye_to_hand_fMc=fMc, limits=[qs.FieldOfViewLimit(CAMERA)])
    step = law.step(task, robot, q)
    J_ref = robot.eye_to_hand_jacobian(points.interaction_matrix(), q, fMc)
    np.testing.assert_allclose(step.context.task_jacobian, J_ref, atol=1e-12)
    np.testing.assert_allclose(step.problem.G[:, : robot.nq], DT * 600.0 * J_ref, atol=1e-9)
