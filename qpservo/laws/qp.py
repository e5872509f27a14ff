r"""The QP visual-servoing law: one quadratic program per control step (conventions.md, "QP law").

.. math::
    \min_{\dot q,\, w}\ \tfrac12 \|J_s \dot q + \lambda e - ff\|^2_W + \tfrac12 \mu \|\dot q\|^2
        + \tfrac12 \rho \|w\|^2 \ (+ \text{secondary objectives})

subject to the limits (joint position dampers, joint velocity box, field of view of every tracked image
point, optionally joint accelerations), each hard or soft (slack :math:`w \ge 0`). :math:`J_s = L_s J_c`
with :math:`J_c = {}^cV_e\,{}^eJ_e` (eye-in-hand, ``robot.camera_jacobian``) or
:math:`J_c = -{}^cV_f\,{}^fV_e\,{}^eJ_e` (eye-to-hand, fixed camera at ``eye_to_hand_fMc``), and
:math:`ff = \dot s^* - \widehat{\partial s/\partial t}` (seed eq. 8). Without active limits and with
:math:`\mu = 0` the solution is the classic law :math:`-\lambda J_s^+ e` (minimum norm, made exact by a
second lexicographic level when J is rank deficient).

A failed solve is retried with every relaxable limit soft, the joint velocity box staying hard
(status ``"relaxed"``); if that fails too the command is
the last valid one decayed and clipped to the joint limits (status ``"safe_stop"``). ``step`` never
raises from a solver and never returns a non-finite command.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from functools import partial

import numpy as np

from .._validation import as_finite, as_pose
from ..errors import InvalidValueError, UnknownOptionError
from ..features.points import ImagePoint
from ..qp.builder import build_qp
from ..qp.fast import PointServoQP, compiled_fill
from ..qp.lexicographic import row_space, second_level
from ..qp.limits.base import Limit
from ..qp.limits.field_of_view import FieldOfViewLimit
from ..qp.limits.joint_position import JointPositionLimit
from ..qp.limits.joint_velocity import JointVelocityLimit
from ..qp.objectives.base import Objective, as_weight
from ..qp.objectives.damping import DampingObjective
from ..qp.objectives.visual import VisualObjective
from ..qp.problem import QPProblem
from ..qp.solvers import SolverResult, make_solver
from ..qp.state import ServoState
from ..task import VisualTask
from .gain import AdaptiveGain, as_gain, gain_value

PRIORITIES = ("weighted", "strict")
#: Slack values above this [units of the limit's rows] mark a step as "relaxed".
SLACK_TOLERANCE = 1e-6
#: Level-1 null-space weight of the strict mode, relative to the largest squared singular value of J.
LEVEL1_NULL_WEIGHT = 1e-6


class QPStep:
    """Result of one :meth:`QPLaw.step`.

    Attributes:
        q_dot: joint velocity command (n,) [rad/s], always finite and inside the hard box limits.
        status: ``"optimal"`` (no slack used), ``"relaxed"`` (soft limits gave way, or the hard problem
            was infeasible and was solved with its relaxable limits soft) or ``"safe_stop"`` (no solution: last
            valid command decayed and clipped).
        slack: slack values (n_w,) of the soft rows (empty when none).
        solve_time: time spent in the solver(s) [s].
        build_time: time spent computing features, Jacobians and the QP [s].
        problem: the QP that produced ``q_dot`` (inspect it in tests and benchmarks). On the fast path
            it is rebuilt by the generic builder on first access, so the hot loop does not pay for it.
        x: the solver's solution (joint velocities then slacks), ``None`` on a safe stop.
        state: the step's :class:`~qpservo.qp.state.ServoState` (rebuilt on first access on the fast path).
        message: the solver's status text(s).
        fast_path: whether the preallocated fast path (:class:`~qpservo.qp.fast.PointServoQP`) solved it.
    """

    def __init__(self, q_dot, status, slack, solve_time, build_time, problem=None, x=None, state=None,
                 message="", fast_path=False, rebuild=None):
        self.q_dot = q_dot
        self.status = status
        self.slack = slack
        self.solve_time = solve_time
        self.build_time = build_time
        self.x = x
        self.message = message
        self.fast_path = fast_path
        self._problem, self._state, self._rebuild = problem, state, rebuild
        self._active = None

    @classmethod
    def fast(cls, q_dot, solve_time, build_time, message, rebuild) -> QPStep:
        """An optimal fast-path step: no slack, ``x`` is ``q_dot``, ``problem`` and ``state`` come
        from ``rebuild()`` on first access (positional call: keywords cost ~0.7 us per step)."""
        return cls(q_dot, "optimal", _NO_SLACK, solve_time, build_time, None, q_dot, None, message,
                   True, rebuild)

    def _materialize(self) -> None:
        if self._problem is None and self._rebuild is not None:
            self._problem, self._state = self._rebuild()
            self._rebuild = None

    @property
    def problem(self) -> QPProblem | None:
        """The :class:`~qpservo.qp.problem.QPProblem` that produced ``q_dot`` (see the class docstring)."""
        self._materialize()
        return self._problem

    @property
    def state(self) -> ServoState | None:
        """The step's :class:`~qpservo.qp.state.ServoState` (error, L, J, tracked points)."""
        self._materialize()
        return self._state

    @property
    def active(self) -> list[str]:
        """Labels of the limits active at ``q_dot`` (bounds reached or rows ``G x = h``, tolerance 1e-7)."""
        if self._active is None:
            self._active = active_constraints(self.problem, self.x, self.state)
        return self._active

    @property
    def slack_by_limit(self) -> dict[str, np.ndarray]:
        """Slack values per soft limit name."""
        out = {}
        if self.problem is None or self.x is None:
            return out
        for limit, start, stop, w0 in self.problem.rows:
            if w0 >= 0:
                out[limit.name] = self.x[w0 : w0 + stop - start]
        return out

    def __repr__(self) -> str:
        return (f"QPStep(status={self.status!r}, q_dot={np.array2string(self.q_dot, precision=4)}, "
                f"solve_time={self.solve_time:.2e} s, fast_path={self.fast_path})")


def active_constraints(problem: QPProblem | None, x, state: ServoState | None, tol: float = 1e-7) -> list[str]:
    """Labels of the active bounds (per hard box limit) and active inequality rows at x."""
    if problem is None or x is None:
        return []
    labels = []
    q_dot = x[: problem.nv]
    for limit, lo, up in problem.box_parts:
        for j in np.flatnonzero(np.abs(q_dot - up) <= tol * (1 + np.abs(up))):
            labels.append(f"{limit.name}[joint {j} upper]")
        for j in np.flatnonzero(np.abs(q_dot - lo) <= tol * (1 + np.abs(lo))):
            labels.append(f"{limit.name}[joint {j} lower]")
    if problem.G.shape[0]:
        slack = problem.h - problem.G @ x
        for limit, start, stop, _ in problem.rows:
            for r in np.flatnonzero(np.abs(slack[start:stop]) <= tol * (1 + np.abs(problem.h[start:stop]))):
                labels.append(limit.row_label(int(r), state))
    return labels


class QPLaw:
    """QP visual-servoing law.

    Args:
        gain: :math:`\\lambda` [1/s], a float > 0 or an :class:`~qpservo.laws.gain.AdaptiveGain`
            (evaluated on the infinity norm of the error e).
        dt: control period [s], > 0 (used by the dampers and the visibility prediction).
        solver: name of a backend in ``qpservo.qp.available_solvers()`` (``"qpsolvers:<name>"`` forces
            the generic qpsolvers path).
        limits: :class:`~qpservo.qp.limits.base.Limit` objects (hard or soft).
        objectives: secondary :class:`~qpservo.qp.objectives.base.Objective` terms (posture, user tasks).
        damping: :math:`\\mu` >= 0 of :math:`\\tfrac12 \\mu \\|\\dot q\\|^2`. ``0`` makes the law solve a
            second, lexicographic level (minimum norm), as ``priorities="strict"``. Near a singularity
            of J the undamped step along the weak direction u grows as :math:`\\lambda |u^T e| / \\sigma`
            and the velocity box turns it into bang-bang commands; damped least squares bounds it by
            :math:`\\lambda |u^T e| / (2\\sqrt{\\mu})`, so choose :math:`\\mu \\approx (\\lambda |e| / 2
            \\dot q_{max})^2` when the path crosses one (the Panda demo uses 3e-4).
        weight: W, scalar or (k,) weights of the visual error rows.
        priorities: ``"weighted"`` (one QP, every term summed) or ``"strict"`` (level 1: visual task under
            the limits; level 2: damping and secondary objectives in the remaining freedom).
        eye_to_hand_fMc: pose (4, 4) of a fixed camera in the robot base frame; ``None`` = eye-in-hand.
        relax: retry an infeasible hard problem with every relaxable limit soft (``Limit.relaxable``;
            the joint velocity box is not).
        safe_decay: factor in [0, 1] applied to the last valid command on a safe stop.
        solver_options: keyword options of the solver adapter.
        pinv_threshold: relative singular-value threshold of J's rank in the strict mode (ViSP: 1e-6).
        fast_path: use the preallocated :class:`~qpservo.qp.fast.PointServoQP` whenever the step has its
            structure (solver ``"daqp"`` without ``solver_options``, exactly one hard joint position,
            joint velocity and field-of-view limit, no secondary objective, weighted priorities,
            damping > 0, unit ``weight``, eye-in-hand,
            a task of one ``ImagePoint`` pair with the current interaction matrix, no ``keep_visible`` or
            feedforward). Same QP, same answer (tested); a failed fast solve falls back to the generic path.
    """

    def __init__(
        self,
        gain: float | AdaptiveGain = 0.5,
        dt: float = 0.01,
        solver: str = "daqp",
        limits: Sequence[Limit] = (),
        objectives: Sequence[Objective] = (),
        damping: float = 1e-6,
        weight=1.0,
        priorities: str = "weighted",
        eye_to_hand_fMc=None,
        relax: bool = True,
        safe_decay: float = 0.5,
        solver_options: dict | None = None,
        pinv_threshold: float = 1e-6,
        fast_path: bool = True,
    ):
        self.gain = as_gain(gain)
        try:
            dt_ok = np.isfinite(dt) and dt > 0
        except TypeError:
            dt_ok = False
        if not dt_ok:
            raise InvalidValueError(f"dt must be a finite number > 0 [s], got {dt!r}")
        self.dt = float(dt)
        self.solver_options = dict(solver_options or {})
        self.solver = make_solver(solver, **self.solver_options)
        self.solver_name = solver
        for limit in limits:
            if not isinstance(limit, Limit):
                raise InvalidValueError(f"limits must be qpservo Limit objects, got {type(limit).__name__}")
        for objective in objectives:
            if not isinstance(objective, Objective):
                raise InvalidValueError(
                    f"objectives must be qpservo Objective objects, got {type(objective).__name__}"
                )
        self.limits = list(limits)
        self.objectives = list(objectives)
        if not np.isfinite(damping) or damping < 0:
            raise InvalidValueError(f"damping must be finite and >= 0, got {damping}")
        self.damping = float(damping)
        self.visual = VisualObjective(weight)
        if priorities not in PRIORITIES:
            raise UnknownOptionError("priorities", priorities, PRIORITIES)
        self.priorities = priorities
        self.fMc = None if eye_to_hand_fMc is None else as_pose("eye_to_hand_fMc", eye_to_hand_fMc)
        self.relax = bool(relax)
        if not 0.0 <= safe_decay <= 1.0:
            raise InvalidValueError(f"safe_decay must be in [0, 1], got {safe_decay}")
        self.safe_decay = float(safe_decay)
        self._fov = [lim for lim in self.limits if isinstance(lim, FieldOfViewLimit)]
        self.q_dot_prev: np.ndarray | None = None
        if not 0.0 < pinv_threshold < 1.0:
            raise InvalidValueError(f"pinv_threshold must be in (0, 1), got {pinv_threshold}")
        self.pinv_threshold = float(pinv_threshold)
        self._fast_limits = self._fast_structure() if fast_path else None
        if self._fast_limits is not None:
            compiled_fill()  # compile the fast build now (or load numba's cache), not in the first step
        self._kernel: PointServoQP | None = None
        self._kernel_desired = None

    def _fast_structure(self):
        """The (position, velocity, field-of-view) limits when the law has the fast path's structure."""
        # the kernel solves |J q_dot + lambda e|^2 with W = 1 and DAQP's default settings
        unit_weight = np.ndim(self.visual.weight) == 0 and self.visual.weight == 1.0
        if (self.solver_name != "daqp" or self.strict or self.objectives or self.fMc is not None
                or not unit_weight or self.solver_options or len(self.limits) != 3
                or any(limit.soft for limit in self.limits)):
            return None
        by_type = {type(limit): limit for limit in self.limits}
        kinds = (JointPositionLimit, JointVelocityLimit, FieldOfViewLimit)
        if set(by_type) != set(kinds):
            return None
        return tuple(by_type[kind] for kind in kinds)

    @property
    def strict(self) -> bool:
        """Whether the step solves two lexicographic levels."""
        return self.priorities == "strict" or self.damping == 0.0

    def reset(self) -> None:
        """Forget the previous command and the solver's warm start."""
        self.q_dot_prev = None
        self.solver.reset()

    # -- state -------------------------------------------------------------------------------
    def camera_jacobian(self, robot, q) -> np.ndarray:
        """(6, n) ``J_c``: ``robot.camera_jacobian(q)`` (eye-in-hand) or ``-cVf fVe eJe`` (eye-to-hand)."""
        if self.fMc is None:
            return np.asarray(robot.camera_jacobian(q))
        return np.asarray(robot.eye_to_hand_jacobian(np.eye(6), q, self.fMc))

    def servo_state(self, task, robot, q, keep_visible=None, desired_rate=None, target_motion=None) -> ServoState:
        """The :class:`ServoState` of a step (error, L, J, tracked points), computed once."""
        q = np.asarray(q, dtype=float)
        e = task.error()
        L = task.interaction_matrix()
        J_c = self.camera_jacobian(robot, q)
        J = L @ J_c
        ff = None
        if desired_rate is not None:
            ff = as_finite("desired_rate", desired_rate, shape=e.shape)
        if target_motion is not None:
            tm = as_finite("target_motion", target_motion, shape=e.shape)
            ff = -tm if ff is None else ff - tm
        state = ServoState(q=q, robot=robot, J_c=J_c, error=e, L=L, J=J, gain=gain_value(self.gain, e),
                           feedforward=ff, q_dot_prev=self.q_dot_prev)
        if self._fov:
            self._tracked_points(state, task, keep_visible)
        return state

    @staticmethod
    def _tracked_points(state: ServoState, task, keep_visible) -> None:
        if keep_visible is not None:
            points = [keep_visible] if isinstance(keep_visible, ImagePoint) else list(keep_visible)
            reuse = False
        else:
            points = [f for f, _ in task.pairs if isinstance(f, ImagePoint)]
            # the task's own rows are these points' current interaction matrix: reuse J
            reuse = task.interaction == "current" and len(points) == len(task.pairs)
        if not points:
            return
        xy = np.vstack([np.column_stack([p.x, p.y]) for p in points])
        if reuse:
            J = state.J
        else:
            J = np.vstack([p.interaction_matrix() for p in points]) @ state.J_c
        state.points_xy, state.points_J = xy, J

    # -- the step ----------------------------------------------------------------------------
    def build(self, state: ServoState, soften: bool = False) -> QPProblem:
        """The (level-1) QP of a state."""
        objectives: list[Objective] = [self.visual]
        if not self.strict:
            objectives += self.objectives
            if self.damping > 0:
                objectives.append(DampingObjective(self.damping))
        problem = build_qp(objectives, self.limits, state, self.dt, soften=soften)
        if self.strict:
            V, N, s_max = row_space(state.J, self.pinv_threshold)
            state.row_space = V
            if N.shape[1]:
                eps = LEVEL1_NULL_WEIGHT * max(s_max * s_max, 1e-12)
                problem.H[: problem.nv, : problem.nv] += eps * (N @ N.T)
        return problem

    def _second_level(self, problem: QPProblem, x1: np.ndarray, state: ServoState) -> QPProblem | None:
        n = problem.nv
        H2 = np.eye(n) * (self.damping if self.damping > 0 else 1.0)
        c2 = np.zeros(n)
        for objective in self.objectives:
            Hi, ci = objective.compute_qp_objective(state, self.dt)
            H2 += Hi
            c2 += ci
        return second_level(problem, x1, state.row_space, H2, c2)

    def _solve(self, problem: QPProblem, state: ServoState):
        if not _finite(problem):  # a NaN from a user limit or objective never reaches a backend
            return SolverResult(None, False, "non-finite problem data"), problem
        result = self.solver.solve(problem)
        if result.found and self.strict:
            problem2 = self._second_level(problem, result.x, state)
            if problem2 is not None:
                result2 = self.solver.solve(problem2)
                if result2.found:
                    return result2, problem2
        return result, problem

    def step(self, task, robot, q, keep_visible=None, desired_rate=None, target_motion=None) -> QPStep:
        """One control step.

        Args:
            task: :class:`~qpservo.task.VisualTask`.
            robot: :class:`~qpservo.robot.Robot` (``camera_jacobian`` or ``eye_to_hand_jacobian``).
            q: joint positions (n,) [rad].
            keep_visible: an :class:`~qpservo.features.points.ImagePoint` (N points) or a list of them kept
                in view by the field-of-view limits instead of the task's own image points.
            desired_rate: :math:`\\dot s^*` (k,); target_motion: :math:`\\widehat{\\partial s/\\partial t}` (k,).

        Returns:
            :class:`QPStep`.
        """
        if (self._fast_limits is not None and keep_visible is None and desired_rate is None
                and target_motion is None):
            fast = self._fast_step(task, robot, q)
            if fast is not None:
                return fast
        t0 = time.perf_counter()
        state = self.servo_state(task, robot, q, keep_visible, desired_rate, target_motion)
        problem = self.build(state)
        t1 = time.perf_counter()
        result, solved = self._solve(problem, state)
        messages = [result.status]
        status = "optimal"
        if not result.found and self.relax:
            t2 = time.perf_counter()
            relaxed = self.build(state, soften=True)
            t1 += time.perf_counter() - t2
            result, solved = self._solve(relaxed, state)
            messages.append(f"relaxed: {result.status}")
            status = "relaxed"
        t3 = time.perf_counter()
        n = state.nv
        lb, ub = problem.lb[:n], problem.ub[:n]  # the hard box (never softened: see build_qp)
        if result.found:
            x = result.x
            slack = x[n:]
            if slack.size and np.max(slack) > SLACK_TOLERANCE:
                status = "relaxed"
            # clip to the hard box where it is consistent (a joint past its limit has lb > ub: there the
            # relaxed problem kept the non-relaxable velocity box hard and x already respects it)
            q_dot = np.where(lb <= ub, np.clip(x[:n], lb, ub), x[:n])
        else:
            x, slack, solved = None, np.zeros(0), problem
            q_dot = self.safe_command(lb, ub, n)
            status = "safe_stop"
        if not np.all(np.isfinite(q_dot)):  # defensive: never hand out a NaN
            q_dot = np.zeros(n)
            status = "safe_stop"
        self.q_dot_prev = q_dot.copy()
        return QPStep(q_dot, status, slack, solve_time=t3 - t1, build_time=t1 - t0, problem=solved, x=x,
                      state=state, message="; ".join(messages))

    def _fast_step(self, task, robot, q) -> QPStep | None:
        """The step on the fast path, or ``None`` when this task or q does not fit it (or DAQP failed)."""
        pairs = task.pairs
        if len(pairs) != 1 or task.interaction != "current":
            return None
        feature, desired = pairs[0]
        if type(feature) is not ImagePoint:
            return None
        q = np.asarray(q, dtype=float)
        if q.shape != (robot.nq,):
            return None  # the generic path raises the precise error
        # a non-finite q gives a non-finite x below, which falls back to the generic path (and its error)
        t0 = time.perf_counter()
        kernel = self._kernel
        if (kernel is None or kernel.robot is not robot or kernel.n_points != feature.n
                or kernel.gain is not self.gain or kernel.dt != self.dt or kernel.damping != self.damping):
            if robot.nq < 2:
                return None  # pinocchio gives a one-joint Jacobian as (6,): the kernel wants (6, n)
            kernel = self._kernel = PointServoQP(robot, feature.n, *self._fast_limits, gain=self.gain,
                                                 dt=self.dt, damping=self.damping)
            self._kernel_desired = None
        if desired is not self._kernel_desired:
            kernel.set_desired(desired.x, desired.y)
            self._kernel_desired = desired
        q_dot = kernel.step(q, feature.value, feature.Z)  # clipped to the joint bounds, or None
        t1 = time.perf_counter()
        if q_dot is None:
            return None
        self.q_dot_prev = q_dot.copy()  # the caller may edit step.q_dot in place
        rebuild = partial(self._rebuild, pairs[0], robot, q.copy())
        solve = kernel.solve_time
        message = _EXIT_FAST.get(kernel.exitflag, _EXIT_FAST[1])
        return QPStep.fast(q_dot, solve, t1 - t0 - solve, message, rebuild)

    def _rebuild(self, pair, robot, q) -> tuple[QPProblem, ServoState]:
        """The generic problem and state of a fast-path step (for inspection)."""
        task = VisualTask("current")
        task.pairs.append(pair)
        state = self.servo_state(task, robot, q)
        return self.build(state), state

    def safe_command(self, lb: np.ndarray, ub: np.ndarray, n: int) -> np.ndarray:
        """Last valid command times ``safe_decay``, clipped to the hard box bounds (zero if none)."""
        q_dot = np.zeros(n) if self.q_dot_prev is None else self.safe_decay * self.q_dot_prev
        ok = lb <= ub
        q_dot = np.where(ok, np.clip(q_dot, lb, ub), 0.0)
        return np.where(np.isfinite(q_dot), q_dot, 0.0)


def _finite(problem: QPProblem) -> bool:
    """No NaN anywhere and no infinity outside the bounds (one sum per array: cheap)."""
    total = problem.H.sum() + problem.c.sum() + problem.G.sum() + problem.h.sum()
    return bool(np.isfinite(total)) and not (np.isnan(problem.lb).any() or np.isnan(problem.ub).any())


_EXIT_FAST = {1: "optimal (fast path)", 2: "soft optimal (fast path)"}  # DAQP exit flags
_NO_SLACK = np.zeros(0)
_NO_SLACK.flags.writeable = False


__all__ = ["QPLaw", "QPStep", "PRIORITIES", "as_weight"]
