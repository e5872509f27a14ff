r"""The result of one QP control step: command, status, slacks, times, the exact problem solved, and
the explanations a person reads when a step does not do what they expected.

The step itself stores only references (the command, the solver results, one copy of the problem's
buffer); every explanation is computed on first access from that copy and the step's context:

- :attr:`QPStep.solver_status` / :attr:`QPStep.hard_status`: one status vocabulary for every backend
  (:data:`~qpservo.qp.solvers.base.STATUSES`), the backend's own text in :attr:`QPStep.solver_raw_status`;
- :attr:`QPStep.violated_at_start`: the barrier rows whose quantity y was already outside its interval
  when the step started (the robot at rest would violate them: a start past a joint limit, points
  outside the image), and by how much;
- :attr:`QPStep.blocked`: whether the limits keep the task from its unconstrained rate, and which;
- :attr:`QPStep.message`: one sentence that says what happened and what to look at.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from .problem import QPProblem

#: Tolerance of :func:`active_constraints` (relative to 1 + |side|).
ACTIVE_TOLERANCE = 1e-7

#: A row is violated at the start when q_dot = 0 misses its side by more than this [row units].
START_TOLERANCE = 1e-9

#: The task is *blocked* when the limits take away more than this fraction of its unconstrained rate
#: along its direction (:attr:`TaskBlocking.progress` < 0.9).
BLOCKED_FRACTION = 0.1

#: Rows listed by name in a message before "and N more".
_LISTED = 3


class TaskBlocking:
    r"""Whether the limits block (or slow down) the task at this step.

    Attributes:
        achieved: the task rate the command gives, :math:`J \dot q` (k,) [task units / s].
        unconstrained: the rate of the same cost without any limit, :math:`J \dot q_{free}` (k,), with
            :math:`\dot q_{free} = -H^{-1} c` of the step's (level-1) cost.
        target: the rate the task asks for, :math:`-\lambda e + ff` (k,) (the damping and a rank
            deficient J keep ``unconstrained`` below it even without limits).
        shortfall: :math:`\|J \dot q - J \dot q_{free}\| / \|J \dot q_{free}\|` [-] (0 when the
            unconstrained rate is 0).
        progress: the part of the unconstrained rate achieved along its own direction,
            :math:`(J \dot q)^T (J \dot q_{free}) / \|J \dot q_{free}\|^2` [-]: 1 unhindered, 0 stopped,
            < 0 driven backwards (a limit violated at the start pushes the state back first).
        labels: the active rows (``QPStep.active`` labels) that the unconstrained command would cross,
            or every active row when it crosses none.
        blocked: ``progress < 1 - BLOCKED_FRACTION`` and some row is active; also ``bool(blocking)``. A
            limit that drives the task faster than it asks (progress > 1, e.g. a field-of-view damper
            pulling points back into the image) does not block it.
    """

    __slots__ = ("achieved", "unconstrained", "target", "shortfall", "progress", "labels", "blocked")

    def __init__(self, achieved, unconstrained, target, shortfall, progress, labels, blocked):
        self.achieved, self.unconstrained, self.target = achieved, unconstrained, target
        self.shortfall, self.progress = shortfall, progress
        self.labels, self.blocked = tuple(labels), bool(blocked)

    def __bool__(self) -> bool:
        return self.blocked

    def __repr__(self) -> str:
        return (f"TaskBlocking(blocked={self.blocked}, shortfall={self.shortfall:.3g}, "
                f"progress={self.progress:.3g}, labels={list(self.labels)})")


class QPStep:
    """Result of one :meth:`~qpservo.laws.qp.QPLaw.step`.

    Attributes:
        q_dot: joint velocity command (n,) [rad/s], always finite and inside the hard box limits.
        status: ``"optimal"`` (no slack used), ``"relaxed"`` (soft limits gave way, or the hard problem
            was infeasible and was solved with its relaxable limits soft) or ``"safe_stop"`` (no
            solution: last valid command decayed and clipped).
        slack: signed slack values (n_w,) of the soft rows (empty when none): > 0 where a row's upper
            side gave way, < 0 where its lower side did [units of the rows].
        solve_time: time spent in the solver(s) [s].
        build_time: time spent computing the context (features, Jacobians) and the QP [s].
        x: the solver's solution (joint velocities then slacks), ``None`` on a safe stop.
        context: the step's :class:`~qpservo.qp.context.StepContext` (error, L, J, tracked points).
        results: the :class:`~qpservo.qp.solvers.base.SolverResult` of each attempt, as
            ``(("hard", result), ("relaxed", result))`` (the second only after a failed hard solve).
        prediction: the :class:`~qpservo.qp.prediction.PredictionReport` of a law with latency
            compensation or uncertain limits (prediction error, innovation, widening), else ``None``.
        level2_failure: with strict priorities, the :class:`~qpservo.qp.solvers.base.SolverResult` of
            a second level the solver did not solve (the command is then level 1's: the secondary
            objectives and the damping are not served; ``message`` says so), else ``None``.

    Explanations (computed on first access): :attr:`solver_status`, :attr:`hard_status`,
    :attr:`solver_raw_status`, :attr:`active`, :attr:`slack_by_limit`, :attr:`violated_at_start`,
    :attr:`blocked`, :attr:`message`.
    """

    __slots__ = ("q_dot", "status", "slack", "solve_time", "build_time", "x", "context", "results",
                 "_problem", "_snapshot", "_level1", "_level2", "_active", "_violated", "_blocked", "_message",
                 "_command", "prediction", "level2_failure")

    def __init__(self, q_dot, status, slack, solve_time, build_time, x=None, context=None, results=(),
                 level2=None, snapshot=None):
        self.q_dot, self.status, self.slack = q_dot, status, slack
        self.solve_time, self.build_time = solve_time, build_time
        self.x, self.context, self.results = x, context, results
        self._level2, self._snapshot = level2, snapshot
        self._problem = self._level1 = self._active = self._violated = self._blocked = self._message = None
        self._command = self.prediction = self.level2_failure = None

    # -- the problem ----------------------------------------------------------------------------
    @property
    def level1_problem(self) -> QPProblem | None:
        """The (level-1) problem of the last attempt, hard or relaxed (its own copy): the limits'
        rows and bounds as the solver saw them. Equal to :attr:`problem` except with strict
        priorities, whose command comes from the second level."""
        if self._level1 is None and self._snapshot is not None:
            self._level1 = self._snapshot.problem()
        return self._level1

    @property
    def problem(self) -> QPProblem | None:
        """The :class:`~qpservo.qp.problem.QPProblem` that produced ``q_dot`` (its own copy: later
        steps do not change it); ``None`` for a step stopped before any solve (stale or lost
        measurements: no problem is built)."""
        if self._level2 is None:
            return self.level1_problem
        if self._problem is None:  # the second level's box parts are the assembly's: take the copy's
            level1, level2 = self.level1_problem, self._level2.problem()
            self._problem = level2 if level1 is None else replace(level2, box_parts=level1.box_parts)
        return self._problem

    # -- the solver's word ----------------------------------------------------------------------
    @property
    def solver_status(self) -> str:
        """Normalized status (:data:`~qpservo.qp.solvers.base.STATUSES`) of the solve that produced
        the command (of the last attempt on a safe stop)."""
        return self.results[-1][1].status if self.results else "failed"

    @property
    def hard_status(self) -> str:
        """Normalized status of the hard problem (``"optimal"`` unless it had to be relaxed)."""
        return self.results[0][1].status if self.results else "failed"

    @property
    def solver_raw_status(self) -> str:
        """The backends' own status texts, ``"hard: ...; relaxed: ..."``."""
        return "; ".join(f"{stage}: {result.raw_status}" for stage, result in self.results)

    # -- which rows ------------------------------------------------------------------------------
    @property
    def active(self) -> list[str]:
        """Labels of the limits active at ``q_dot`` (bounds reached or rows at a side, tolerance 1e-7;
        a soft row with its slack, :attr:`command_x`)."""
        if self._active is None:
            self._active = active_constraints(self.level1_problem, self.command_x, self.context)
        return self._active

    @property
    def command_x(self) -> np.ndarray | None:
        """The problem's variables for the command (nx,): ``q_dot`` [rad/s], then each soft row's signed
        slack at ``q_dot`` [the row's units] (``G q_dot - h`` above a row, ``G q_dot - h_lower`` below
        it, 0 inside). It is the solver's ``x`` unless the command was clipped (a relaxed step);
        ``None`` without a solution."""
        if self._command is None:
            self._command = (self._command_x(),)  # (computed once: a tuple, as it may be None)
        return self._command[0]

    def _command_x(self) -> np.ndarray | None:
        problem = self.level1_problem  # (strict priorities: the limits' rows as level 1 has them)
        if self.x is None or problem is None:
            return None
        x, n = np.array(self.x), self.q_dot.shape[0]
        x[:n] = self.q_dot
        for block in problem.rows:
            if block.slack >= 0:
                rows = slice(block.start, block.stop)
                g = problem.G[rows, :n] @ self.q_dot
                x[block.slack : block.slack + block.stop - block.start] = (
                    np.maximum(g - problem.h[rows], 0.0) + np.minimum(g - problem.h_lower[rows], 0.0))
        return x

    @property
    def slack_by_limit(self) -> dict[str, np.ndarray]:
        """Signed slack values per soft limit name (a class's second limit ``Name#2``, :func:`limit_names`):
        how far the command lies outside each row (in the row's units; :attr:`command_x`)."""
        out = {}
        x = self.command_x
        if x is None:
            return out
        names = limit_names(self.level1_problem)
        for block in self.level1_problem.rows:
            if block.slack >= 0:
                out[names[id(block.limit)]] = x[block.slack : block.slack + block.stop - block.start]
        return out

    @property
    def violated_at_start(self) -> dict[str, float]:
        """The barrier rows already violated when the step started: ``{label: amount}``, the amount by
        which the quantity y was outside its interval [units of y: rad for joint positions, px for the
        field of view], > 0. Empty when every barrier held.

        A barrier row is :math:`\\gamma (y_{min} - y) \\le dt\\, \\partial y/\\partial q\\, \\dot q
        \\le \\gamma (y_{max} - y)`: it excludes :math:`\\dot q = 0` exactly when y is outside
        :math:`[y_{min}, y_{max}]`; the amount is the excluded side divided by :math:`\\gamma` (and
        times dt for the joint position box, whose bounds are in rad/s). Other limits (velocity and
        acceleration boxes, user rows that are not barriers) have no state to violate and are not
        listed, nor are amounts below :data:`START_VIOLATION_FLOOR`. With an uncertainty, the interval
        is the tightened one: a point within the band it keeps from the margin is listed."""
        if self._violated is None:
            self._violated = start_violations(self.level1_problem, self.context)
        return self._violated

    @property
    def blocked(self) -> TaskBlocking | None:
        """:class:`TaskBlocking`: the task's achieved rate vs its unconstrained one and the rows that
        hold it back (true when the limits take more than :data:`BLOCKED_FRACTION` of it); ``None``
        without a problem or a context."""
        if self._blocked is None:
            self._blocked = task_blocking(self.level1_problem, self.q_dot, self.context, self.active)
        return self._blocked if self._blocked is not False else None

    @property
    def message(self) -> str:
        """What happened, in one sentence a person can act on (e.g. ``"relaxed: the hard problem was
        infeasible (hard: infeasible); JointPositionLimit[joint 3 'panda_joint4' upper] gave way by 0.3
        rad/s; already violated at the start: JointPositionLimit[joint 3 'panda_joint4' upper] by 0.12 rad
        (q outside its range?)"``)."""
        if self._message is None:
            self._message = explain(self)
        return self._message

    def __repr__(self) -> str:
        return (f"QPStep(status={self.status!r}, q_dot={np.array2string(self.q_dot, precision=4)}, "
                f"solve_time={self.solve_time:.2e} s)")


def active_constraints(problem: QPProblem | None, x, context=None, tol: float = ACTIVE_TOLERANCE) -> list[str]:
    """Labels of the active bounds (per hard box limit) and active row sides at x."""
    if problem is None or x is None:
        return []
    labels = []
    q_dot = x[: problem.nv]
    names = limit_names(problem)

    def at(value, side):
        return np.flatnonzero(np.isfinite(side) & (np.abs(value - side) <= tol * (1 + np.abs(side))))

    for limit, lo, up in problem.box_parts:
        labels += [row_label(limit, int(j), context, "upper", names) for j in at(q_dot, up)]
        labels += [row_label(limit, int(j), context, "lower", names) for j in at(q_dot, lo)]
    if problem.G.shape[0]:
        Gx = problem.G @ x
        for block in problem.rows:
            rows = slice(block.start, block.stop)
            labels += [row_label(block.limit, int(r), context, "upper", names) for r in at(Gx[rows], problem.h[rows])]
            labels += [row_label(block.limit, int(r), context, "lower", names)
                       for r in at(Gx[rows], problem.h_lower[rows])]
    return labels


def limit_names(problem: QPProblem) -> dict[int, str]:
    """Each limit's name in the labels of ``problem``, by ``id``: :attr:`Limit.name
    <qpservo.qp.limits.base.Limit.name>`, numbered from the second limit of a name on, in the law's
    order (``FieldOfViewLimit``, ``FieldOfViewLimit#2``: two limits of a class are told apart)."""
    names: dict[int, str] = {}
    seen: dict[str, int] = {}
    for limit in problem.limits or [lim for lim, _, _ in problem.box_parts] + [block.limit for block in problem.rows]:
        if id(limit) not in names:
            count = seen[limit.name] = seen.get(limit.name, 0) + 1
            names[id(limit)] = limit.name if count == 1 else f"{limit.name}#{count}"
    return names


def row_label(limit, row: int, context, side: str, names: dict[int, str]) -> str:
    """``limit.row_label(row, context, side)`` with the limit's name of ``names`` (:func:`limit_names`): in
    place of the name the label starts with, else before the label (a limit's own ``row_label``)."""
    label, unique = limit.row_label(row, context, side), names.get(id(limit), limit.name)
    if unique == limit.name:
        return label
    return unique + label[len(limit.name):] if label.startswith(limit.name + "[") else f"{unique}: {label}"


def crossed_rows(problem: QPProblem, q_dot: np.ndarray, context=None, tol: float = START_TOLERANCE,
                 limits=None) -> list[tuple[str, object, float, bool]]:
    """The bounds and row sides that the joint velocity ``q_dot`` (n,) [rad/s] (slacks 0) violates:
    ``(label, limit, excess [row units], box)`` per side, ``box`` when the side is a bound. Only the
    ``limits`` given (all when ``None``)."""
    out = []
    n = problem.nv
    names = limit_names(problem)
    for limit, lo, up in problem.box_parts:
        if limits is not None and limit not in limits:
            continue
        for j in np.flatnonzero(q_dot > up + tol):
            out.append((row_label(limit, int(j), context, "upper", names), limit, float(q_dot[j] - up[j]), True))
        for j in np.flatnonzero(q_dot < lo - tol):
            out.append((row_label(limit, int(j), context, "lower", names), limit, float(lo[j] - q_dot[j]), True))
    if problem.G.shape[0]:
        Gq = problem.G[:, :n] @ q_dot
        for block in problem.rows:
            if limits is not None and block.limit not in limits:
                continue
            rows = slice(block.start, block.stop)
            g, up, lo = Gq[rows], problem.h[rows], problem.h_lower[rows]
            for r in np.flatnonzero(g > up + tol):
                out.append((row_label(block.limit, int(r), context, "upper", names), block.limit, float(g[r] - up[r]),
                            False))
            for r in np.flatnonzero(g < lo - tol):
                out.append((row_label(block.limit, int(r), context, "lower", names), block.limit, float(lo[r] - g[r]),
                            False))
    return out


def _barriers(problem: QPProblem) -> set:
    from .limits.barrier import Barrier  # noqa: PLC0415 (the limits import this module's package)

    limits = [lim for lim, _, _ in problem.box_parts] + [block.limit for block in problem.rows]
    return {lim for lim in limits if isinstance(lim, Barrier)}


#: Amounts [units of y: rad, px] below which a barrier row is not listed as violated at the start.
START_VIOLATION_FLOOR = 1e-5


def start_violations(problem: QPProblem | None, context=None) -> dict[str, float]:
    """``{label: amount [units of y]}`` of the barrier rows that exclude q_dot = 0 (see
    :attr:`QPStep.violated_at_start`)."""
    if problem is None:
        return {}
    barriers = _barriers(problem)
    if not barriers:
        return {}
    from .limits.base import BoxLimit  # noqa: PLC0415

    dt = getattr(context, "dt", None) or 1.0
    out = {}
    for label, limit, excess, box in crossed_rows(problem, np.zeros(problem.nv), context, limits=barriers):
        gain = getattr(limit, "gain", 1.0) or 1.0
        # a box barrier's bounds and rows are q_dot [rad/s], gamma (y_side - y) / dt; others gamma (y_side - y)
        amount = excess * (dt if box or isinstance(limit, BoxLimit) else 1.0) / gain
        if amount > START_VIOLATION_FLOOR:  # (a row held at its side ends a linearisation's residue past it)
            out[label] = amount
    return out


def task_blocking(problem: QPProblem | None, q_dot, context, active) -> TaskBlocking | bool:
    """:class:`TaskBlocking` of a step (``False`` without the data to tell)."""
    if problem is None or context is None or getattr(context, "task", None) is None:
        return False
    n = problem.nv
    H, c = problem.H[:n, :n], problem.c[:n]
    try:
        q_free = np.linalg.solve(H, -c)
    except np.linalg.LinAlgError:
        q_free = np.linalg.lstsq(H, -c, rcond=None)[0]
    J = context.task_jacobian
    achieved, unconstrained = J @ q_dot, J @ q_free
    target = -context.gain * context.error
    if context.feedforward is not None:
        target = target + context.feedforward
    scale = float(np.linalg.norm(unconstrained))
    if scale > 1e-12:
        shortfall = float(np.linalg.norm(achieved - unconstrained)) / scale
        progress = float(achieved @ unconstrained) / (scale * scale)
    else:
        shortfall, progress = 0.0, 1.0
    crossing = [label for label, *_ in crossed_rows(problem, q_free, context, tol=1e-9)]
    labels = [label for label in active if label in crossing] or list(active)
    return TaskBlocking(achieved, unconstrained, target, shortfall, progress, labels,
                        progress < 1.0 - BLOCKED_FRACTION and bool(active))


def _y_unit(limit) -> str:
    """Unit of a limit's quantity y (``Limit.unit``, else rad for joint positions, px for the field
    of view, "" when unknown)."""
    from .limits.field_of_view import FieldOfViewLimit  # noqa: PLC0415
    from .limits.joint_position import JointPositionLimit  # noqa: PLC0415

    unit = getattr(limit, "unit", "")
    if unit:
        return unit
    return "rad" if isinstance(limit, JointPositionLimit) else "px" if isinstance(limit, FieldOfViewLimit) else ""


def _row_unit(limit) -> str:
    """Unit of a limit's rows: rad/s for a box (its rows are ``q_dot``), the unit of y for a barrier."""
    from .limits.base import BoxLimit  # noqa: PLC0415

    return "rad/s" if isinstance(limit, BoxLimit) else _y_unit(limit)


def _amount(value: float, unit: str) -> str:
    return f"{value:.3g} {unit}" if unit else f"{value:.3g}"


def _hint(limit) -> str:
    from .limits.field_of_view import FieldOfViewLimit  # noqa: PLC0415
    from .limits.joint_position import JointPositionLimit  # noqa: PLC0415

    if isinstance(limit, JointPositionLimit):
        return " (q outside its range?)"
    if isinstance(limit, FieldOfViewLimit):
        if limit.uncertainty is not None and not limit.uncertainty.is_zero:
            return (" (points within the band the stated uncertainty keeps from the margin, or outside the "
                    "image, at the start?)")
        return " (points outside the image at the start?)"
    return ""


def _listed(items: list[str]) -> str:
    more = f" and {len(items) - _LISTED} more" if len(items) > _LISTED else ""
    return ", ".join(items[:_LISTED]) + more


def _gave_way(step: QPStep) -> list[str]:
    """``"<label> gave way by <amount> <unit>"`` for the largest slack of each soft limit."""
    problem, x = step.level1_problem, step.command_x
    if problem is None or x is None:
        return []
    from .fallback import SLACK_TOLERANCE  # noqa: PLC0415

    out, names = [], limit_names(problem)
    for block in problem.rows:
        if block.slack < 0:
            continue
        w = x[block.slack : block.slack + block.stop - block.start]
        if not w.size or float(np.max(np.abs(w))) <= SLACK_TOLERANCE:
            continue
        r = int(np.argmax(np.abs(w)))
        label = row_label(block.limit, r, step.context, "upper" if w[r] > 0 else "lower", names)
        used = int(np.sum(np.abs(w) > SLACK_TOLERANCE))
        more = f" ({used} rows gave way)" if used > 1 else ""
        out.append(f"{label} gave way by {_amount(abs(w[r]), _row_unit(block.limit))}{more}")
    return out


def _raw(result) -> str:
    """`` (the solver said '...')`` when the backend's text says more than the normalized status."""
    return "" if result.raw_status == result.status else f" (the solver said {result.raw_status!r})"


def _violations(step: QPStep) -> str:
    """``"already violated at the start: <label> by <amount> <unit>, ..."`` per limit, with a hint."""
    violated = step.violated_at_start
    if not violated:
        return ""
    problem = step.level1_problem
    groups: dict = {}
    names = limit_names(problem)
    for limit in [lim for lim, _, _ in problem.box_parts] + [b.limit for b in problem.rows]:
        name = names[id(limit)]
        items = sorted(((a, lab) for lab, a in violated.items() if lab.startswith((name + "[", name + ": "))),
                       reverse=True)
        if items and name not in groups:
            unit = _y_unit(limit)
            groups[name] = _listed([f"{lab} by {_amount(a, unit)}" for a, lab in items]) + _hint(limit)
    return "already violated at the start: " + "; ".join(groups.values())


def _non_finite_parts(problem: QPProblem | None) -> str:
    """Which parts of ``problem`` hold NaN or infinity: the cost, and each limit whose rows do
    (``""`` when none is found)."""
    if problem is None:
        return ""
    parts = [] if np.isfinite(problem.H).all() and np.isfinite(problem.c).all() else [
        "the cost H, c (the objectives', the task's error or Jacobian)"]
    names = limit_names(problem)
    for block in problem.rows:
        if not np.isfinite(problem.G[block.start:block.stop]).all():
            parts.append(f"the rows of {names[id(block.limit)]}")
    return ", ".join(parts)


def explain(step: QPStep) -> str:
    """The :attr:`QPStep.message` of a step."""
    results = [result for _, result in step.results]
    hard = results[0] if results else None
    if step.status == "safe_stop":
        if hard is not None and hard.status == "non_finite" and "problem data" in hard.raw_status:
            where = _non_finite_parts(step.level1_problem) or "the QP data"
            head = (f"safe_stop: NaN or infinity in {where} (a user limit's or objective's kernel, or a NaN "
                    "feature?); the command is the last valid one, decayed and clipped")
        elif step.results and step.results[0][0] == "stopped":  # refused before any solve
            head = (f"safe_stop: {hard.raw_status.removeprefix('not solved: ')} (not solved); the command is "
                    "the last valid one, decayed and clipped to the velocity box")
        elif hard is not None and hard.raw_status == "nonconvex":
            head = ("safe_stop: the solver found the cost nonconvex (H not positive semidefinite: a user "
                    "objective's H?); the command is the last valid one, decayed and clipped to the velocity box")
        else:
            tried = "; ".join(f"{stage}: {r.status}{_raw(r)}" for stage, r in step.results)
            head = (f"safe_stop: no solution ({tried}); the command is the last valid one, decayed and "
                    "clipped to the velocity box")
    elif step.status == "relaxed" and hard is not None and hard.status != "optimal":
        what = {"infeasible": "infeasible", "failed": "not solved (the backend gave no reason)"}.get(
            hard.status, f"not solved ({hard.status})")
        head = f"relaxed: the hard problem was {what}{_raw(hard)}; solved with its relaxable limits soft"
    elif step.status == "relaxed":
        head = "relaxed: soft limits gave way"
    else:
        head = step.status
    parts = [head, *_gave_way(step)]
    if step.status == "relaxed" and step.x is not None:
        n = step.q_dot.shape[0]
        clipped = float(np.max(np.abs(step.x[:n] - step.q_dot), initial=0.0))
        if clipped > 1e-9:  # the relaxed solution left the hard box where it is consistent
            parts.append(f"the command was clipped back to the hard box by up to {clipped:.3g} rad/s (the "
                         "joint limits' velocity bounds bind the command, relaxed or not, on every joint "
                         "not already past them)")
    failed = step.level2_failure
    if failed is not None and step.status != "safe_stop":
        parts.append(f"the second level (strict priorities) was not solved ({failed.status}{_raw(failed)}): the "
                     "command is level 1's, the secondary objectives and the damping not served")
    violated = _violations(step)
    if violated:
        parts.append(violated)
    if step.status != "safe_stop":
        blocking = step.blocked
        if blocking:
            gets = (f"it gets {blocking.progress:.0%} of its unconstrained rate" if blocking.progress >= 0 else
                    f"it moves against its unconstrained rate ({blocking.progress:.0%} of it)")
            parts.append(f"the task is blocked: {gets}, held by {_listed(list(blocking.labels))}")
    return "; ".join(parts)
