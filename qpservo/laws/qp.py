r"""The QP visual-servoing law: one quadratic program per control step (docs/conventions.md, "QP law").

.. math::
    \min_{\dot q,\, w}\ \tfrac12 \|J_s \dot q + \lambda e - ff\|^2_W + \tfrac12 \mu \|\dot q\|^2
        + \tfrac12 \rho \|w\|^2 \ (+ \text{secondary objectives})

subject to the limits (joint position dampers, joint velocity box, field of view of every tracked image
point, optionally joint accelerations and user limits), each hard or soft (slack :math:`w`).
:math:`J_s = L_s J_c` with :math:`J_c = {}^cV_e\,{}^eJ_e` (eye-in-hand, ``robot.camera_jacobian``) or
:math:`J_c = -{}^cV_f\,{}^fV_e\,{}^eJ_e` (eye-to-hand, fixed camera at ``eye_to_hand_fMc``), and
:math:`ff = \dot s^* - \widehat{\partial s/\partial t}` (Chaumette 2014, eq. 8). Without active limits
and with :math:`\mu = 0` the solution is the classic law :math:`-\lambda J_s^+ e` (minimum norm, made
exact by a second lexicographic level when J is rank deficient).

``QPLaw`` orchestrates: the per-step context (:mod:`qpservo.qp.context`), the one in-place assembly
(:mod:`qpservo.qp.assembly`), the solver adapter (:mod:`qpservo.qp.solvers`), the strict-priority
strategy (:mod:`qpservo.qp.lexicographic`) and the fallback policy (:mod:`qpservo.qp.fallback`): a
failed solve is retried with every relaxable limit soft, the joint velocity box staying hard (status
``"relaxed"``); if that fails too the command is the last valid one decayed and clipped (status
``"safe_stop"``). ``step`` never raises from a solver and never returns a non-finite command.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from time import perf_counter

import numpy as np

from .._validation import as_pose, flag, positive_number
from ..errors import InvalidValueError, ModelError, UnknownOptionError
from ..features.base import Feature
from ..qp.assembly import QPAssembly, intersect_boxes
from ..qp.context import StepContext, feedforward_term, measured_feedforward
from ..qp.fallback import clip_to_box, keep_hard_rows, safe_command, used_slack
from ..qp.lexicographic import SecondLevel, regularize_level1
from ..qp.limits.base import BoxLimit, Limit
from ..qp.objectives.base import Objective, as_weight
from ..qp.objectives.damping import DampingObjective
from ..qp.objectives.visual import VisualObjective
from ..qp.prediction import (
    CAPPED,
    DISPLACEMENT,
    TWIST_BOUND,
    WIDENING,
    InnovationMonitor,
    LatencyPredictor,
    PointPrediction,
    PredictionReport,
    tracked_xy,
    twist_bound,
)
from ..qp.result import QPStep, active_constraints
from ..qp.solvers import Solver, SolverResult, make_solver
from ..qp.solvers.base import PRIMAL_TOLERANCE
from ..spatial import log6
from ..task import VisualTask
from .gain import AdaptiveGain, as_gain

PRIORITIES = ("weighted", "strict")
#: The control period [s] from which ``dt`` is refused: a servo loop runs at a few Hz to kHz, and a
#: period of 1 or more is most likely one given in milliseconds.
MAX_DT = 1.0


class QPLaw:
    """QP visual-servoing law.

    Args:
        gain: :math:`\\lambda` [1/s], a float > 0 or an :class:`~qpservo.laws.gain.AdaptiveGain`
            (evaluated on the infinity norm of the error e).
        dt: control period [s], > 0 and < :data:`MAX_DT` (1 s) (used by the dampers and the visibility
            prediction).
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
        measurement_timeout: a step whose ``measurement_age`` exceeds this [s] is a safe stop (``None``:
            never).
        compensate_latency: predict the features and the tracked points from the time the measurement
            was taken (``step(..., measurement_age=)``) to the step, from the joint motion recorded at
            the law's steps since then (:mod:`qpservo.qp.prediction`).
        latency_horizon: how far back [s] the law keeps that record, > 0: an older measurement is not
            compensated (the report's ``status`` says so).
        innovation_noise_px: innovation [px] the monitor always allows (pixel noise), >= 0.

    With ``compensate_latency`` or a limit given an ``uncertainty``, every step carries a
    :class:`~qpservo.qp.prediction.PredictionReport` (``QPStep.prediction``): the prediction, its error once
    the matching measurement arrives, and the innovation monitor's widening of the stated uncertainty;
    the uncertain rows enforce the camera-twist bound they were tightened for (``certified``). Without
    either, the step is unchanged.

    Lost measurements (a task updated with ``visible=``, see :class:`~qpservo.task.VisualTask`): the
    step servoes on the measured rows while they constrain the camera motion as the whole task does
    (:meth:`~qpservo.task.VisualTask.observability`), and is a safe stop otherwise; the message says
    why.

    ``limits`` and ``objectives`` are tuples: assign a new sequence to change them (it takes effect at
    the next step). Every parameter (``gain``, ``dt``, ``damping``, ``weight``, ``priorities``, and the
    terms' own parameters) may be reassigned between steps; each is checked again.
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
        measurement_timeout: float | None = None,
        compensate_latency: bool = False,
        latency_horizon: float = 1.0,
        innovation_noise_px: float = 1.0,
    ):
        self.gain = gain
        self.dt = dt
        self.solver_options = dict(solver_options or {})
        self.solver = solver
        self.visual = VisualObjective(weight)
        self._damping_term = DampingObjective(0.0)
        self._limits: tuple[Limit, ...] = ()
        self._objectives: tuple[Objective, ...] = ()
        self._priorities = "weighted"
        self._strict = False
        self._assemblies = None
        self._level2 = SecondLevel()  # the strict mode's second level, in place step after step
        self.limits = limits
        self.objectives = objectives
        self.damping = damping
        self.priorities = priorities
        self.fMc = None if eye_to_hand_fMc is None else as_pose("eye_to_hand_fMc", eye_to_hand_fMc)
        self.relax = relax
        self.safe_decay = safe_decay
        self.pinv_threshold = pinv_threshold
        self.measurement_timeout = measurement_timeout
        self.compensate_latency = compensate_latency
        self.predictor = LatencyPredictor(1.0)
        self.monitor = InnovationMonitor(1.0)
        self.latency_horizon = latency_horizon
        self.innovation_noise_px = innovation_noise_px
        self._clock = 0.0  # the law's time [s]: dt per step (the steps' and predictions' timestamps)
        # the last step's context and the time [s] its tracked points show (the step's own time when it
        # compensated the latency, else its image's): the innovation monitor's prediction starts there
        self._previous, self._previous_time = None, 0.0
        self.q_dot_prev: np.ndarray | None = None
        self._seen = None  # (robot, fMc) of the last robot check (:meth:`_check_robot`)
        self._level2_failed: SolverResult | None = None  # the last solve's failed second level

    # -- configuration (checked; a change takes effect at the next step) ----------------------
    @property
    def gain(self) -> float | AdaptiveGain:
        """:math:`\\lambda` [1/s], a float or an :class:`~qpservo.laws.gain.AdaptiveGain`."""
        return self._gain

    @gain.setter
    def gain(self, value) -> None:
        self._gain = as_gain(value)

    @property
    def solver(self) -> Solver:
        """The solver adapter. Assign a name of ``qpservo.qp.available_solvers()`` (or
        ``"qpsolvers:<name>"``; made with ``solver_options``) or a :class:`~qpservo.qp.solvers.Solver`."""
        return self._solver

    @solver.setter
    def solver(self, value) -> None:
        if isinstance(value, Solver):
            self._solver, self._solver_name = value, value.name
        else:
            self._solver, self._solver_name = make_solver(value, **self.solver_options), value

    @property
    def solver_name(self) -> str:
        """The solver's name (assigning one sets :attr:`solver`)."""
        return self._solver_name

    @solver_name.setter
    def solver_name(self, value: str) -> None:
        self.solver = value

    @property
    def dt(self) -> float:
        """Control period [s]."""
        return self._dt

    @dt.setter
    def dt(self, value) -> None:
        dt = positive_number("dt [s]", value)
        if dt >= MAX_DT:
            raise InvalidValueError(
                f"dt is the control period in seconds, got {value!r}: a period of {MAX_DT:g} s or more is "
                f"refused (milliseconds? {dt:g} ms is dt={dt / 1000:g})")
        self._dt = dt

    @property
    def limits(self) -> tuple[Limit, ...]:
        """The limits (a tuple; assign a new sequence to change them)."""
        return self._limits

    @limits.setter
    def limits(self, value: Sequence[Limit]) -> None:
        if isinstance(value, Limit):
            raise InvalidValueError(f"limits must be a sequence of Limit objects: wrap the {type(value).__name__} "
                                    "in a list, limits=[...]")
        value = tuple(value)
        for limit in value:
            if not isinstance(limit, Limit):
                raise InvalidValueError(_not_a_term("limits", "Limit", limit))
        self._limits = value
        self._assemblies = None

    @property
    def objectives(self) -> tuple[Objective, ...]:
        """The secondary objectives (a tuple; assign a new sequence to change them)."""
        return self._objectives

    @objectives.setter
    def objectives(self, value: Sequence[Objective]) -> None:
        if isinstance(value, Objective):
            raise InvalidValueError(f"objectives must be a sequence of Objective objects: wrap the "
                                    f"{type(value).__name__} in a list, objectives=[...]")
        value = tuple(value)
        for objective in value:
            if not isinstance(objective, Objective):
                raise InvalidValueError(_not_a_term("objectives", "Objective", objective))
        self._objectives = value
        self._assemblies = None

    @property
    def damping(self) -> float:
        """:math:`\\mu` >= 0 (0: strict priorities)."""
        return self._damping_term.weight

    @damping.setter
    def damping(self, value: float) -> None:
        mu = positive_number("damping", value, allow_zero=True)
        strict_before = self.strict
        self._damping_term.weight = mu
        self._update_strict()
        if self._strict != strict_before:  # mu = 0 switches to two levels: other objectives per level
            self._assemblies = None

    @property
    def weight(self) -> float | np.ndarray:
        """W of the visual error rows, scalar or (k,)."""
        return self.visual.weight

    @weight.setter
    def weight(self, value) -> None:
        self.visual.weight = as_weight("QPLaw weight", value)

    @property
    def priorities(self) -> str:
        """``"weighted"`` or ``"strict"``."""
        return self._priorities

    @priorities.setter
    def priorities(self, value: str) -> None:
        if value not in PRIORITIES:
            raise UnknownOptionError("priorities", value, PRIORITIES)
        self._priorities = value
        self._update_strict()
        self._assemblies = None

    @property
    def pinv_threshold(self) -> float:
        """Relative singular-value threshold in (0, 1) of J's rank in the strict mode."""
        return self._pinv_threshold

    @pinv_threshold.setter
    def pinv_threshold(self, value) -> None:
        try:
            threshold = float(value)
        except (TypeError, ValueError):
            threshold = math.nan
        if not 0.0 < threshold < 1.0:  # NaN fails too
            raise InvalidValueError(f"pinv_threshold must be in (0, 1), got {value!r}")
        self._pinv_threshold = threshold

    @property
    def measurement_timeout(self) -> float | None:
        """A step whose ``measurement_age`` exceeds this [s], > 0, is a safe stop (``None``: never)."""
        return self._measurement_timeout

    @measurement_timeout.setter
    def measurement_timeout(self, value) -> None:
        self._measurement_timeout = None if value is None else positive_number("measurement_timeout [s]", value)

    @property
    def latency_horizon(self) -> float:
        """How far back [s], > 0, the law keeps the joint motion that latency compensation reads."""
        return self.predictor.horizon

    @latency_horizon.setter
    def latency_horizon(self, value) -> None:
        self.predictor.horizon = positive_number("latency_horizon [s]", value)

    @property
    def innovation_noise_px(self) -> float:
        """Innovation [px], >= 0, the monitor always allows (pixel noise)."""
        return self.monitor.noise_px

    @innovation_noise_px.setter
    def innovation_noise_px(self, value) -> None:
        self.monitor.noise_px = positive_number("innovation_noise_px", value, allow_zero=True)

    @property
    def relax(self) -> bool:
        """Retry an infeasible hard problem with every relaxable limit soft (True or False)."""
        return self._relax

    @relax.setter
    def relax(self, value) -> None:
        self._relax = flag("relax", value)

    @property
    def compensate_latency(self) -> bool:
        """Predict the features and tracked points over the measurement's age (True or False)."""
        return self._compensate_latency

    @compensate_latency.setter
    def compensate_latency(self, value) -> None:
        self._compensate_latency = flag("compensate_latency", value)

    @property
    def safe_decay(self) -> float:
        """Factor in [0, 1] of the last valid command on a safe stop."""
        return self._safe_decay

    @safe_decay.setter
    def safe_decay(self, value: float) -> None:
        decay = positive_number("safe_decay", value, allow_zero=True)
        if decay > 1.0:
            raise InvalidValueError(f"safe_decay must be in [0, 1], got {value!r}")
        self._safe_decay = decay

    def _update_strict(self) -> None:
        self._strict = self._priorities == "strict" or self._damping_term.weight == 0.0

    @property
    def strict(self) -> bool:
        """Whether the step solves two lexicographic levels (``priorities="strict"`` or ``damping=0``)."""
        return self._strict

    def _level1_objectives(self) -> tuple[Objective, ...]:
        if self.strict:
            return (self.visual,)
        return (self.visual, *self._objectives, self._damping_term)  # weighted: mu > 0

    def _assembly(self, soften: bool) -> QPAssembly:
        if self._assemblies is None:
            self._assemblies = {}
        found = self._assemblies.get(soften)
        if found is None:
            found = self._assemblies[soften] = QPAssembly(self._level1_objectives(), self._limits, soften)
        return found

    def reset(self) -> None:
        """Forget the previous command and the solver's warm start."""
        self.q_dot_prev = None
        self.solver.reset()
        self.predictor.reset()
        self.monitor.reset()
        self._clock = 0.0
        self._previous = None

    @property
    def tracks_predictions(self) -> bool:
        """Whether steps predict and monitor (``compensate_latency`` or a limit with an ``uncertainty``)."""
        if self._compensate_latency:
            return True
        for limit in self._limits:
            if limit.uncertainty is not None:
                return True
        return False

    # -- the step ----------------------------------------------------------------------------
    def context(self, task, robot, q, keep_visible=None, desired_rate=None, target_motion=None) -> StepContext:
        """The :class:`~qpservo.qp.context.StepContext` of a step (what every term reads)."""
        ctx = StepContext(robot, q, task, self._dt, self._gain, self.fMc, keep_visible, None, self.q_dot_prev)
        if desired_rate is not None or target_motion is not None:
            ctx.feedforward = feedforward_term(ctx.task_rows, *measured_feedforward(task, desired_rate, target_motion))
        return ctx

    def camera_jacobian(self, robot, q) -> np.ndarray:
        """(6, n) ``J_c``: ``robot.camera_jacobian(q)`` (eye-in-hand) or ``-cVf fVe eJe`` (eye-to-hand)."""
        return StepContext(robot, q, fMc=self.fMc).camera_jacobian

    def build(self, context: StepContext, soften: bool = False):
        """The (level-1) QP of a context; its arrays are the law's buffers (see
        :meth:`QPAssembly.build <qpservo.qp.assembly.QPAssembly.build>`)."""
        return self._assembly(soften).build(context)

    def step(self, task, robot, q, keep_visible=None, desired_rate=None, target_motion=None,
             measurement_age: float | None = None) -> QPStep:
        """One control step.

        Args:
            task: :class:`~qpservo.task.VisualTask`.
            robot: :class:`~qpservo.robot.Robot`, or any object with its interface (``nq``,
                ``camera_jacobian(q)``, ...): every kinematic quantity is read through it.
            q: joint positions (n,) [rad].
            keep_visible: an :class:`~qpservo.features.points.ImagePoint` (N points) or a list of them kept
                in view by the field-of-view limits instead of the task's own image points.
            desired_rate: :math:`\\dot s^*` (k,); target_motion: :math:`\\widehat{\\partial s/\\partial t}` (k,)
                [feature units / s], of the task's measured rows, or of every row of the complete task
                (``task.complete_dim``,) while measurements are lost (its measured rows are taken).
            measurement_age: time since the task's measurements were taken [s]; with
                ``measurement_timeout`` set, an older one stops the robot (safe stop).

        Returns:
            :class:`~qpservo.qp.result.QPStep` (its ``message``, ``violated_at_start`` and ``blocked``
            explain the step).

        Raises:
            InvalidValueError: a joint of q more than 0.5 rad outside the robot's range (radians
                expected, :data:`~qpservo.qp.context.Q_RANGE_TOLERANCE`); a ``measurement_age`` that
                is not a finite number >= 0.
            ModelError: at the first step with a robot, a camera frame that no joint moves used
                eye-in-hand (pass ``eye_to_hand_fMc`` for a fixed camera).
        """
        if task is None or (task.__class__ is not VisualTask and isinstance(task, Feature)):
            got = "None" if task is None else (f"a feature ({type(task).__name__}): put it in a task, task = "
                                               "qs.VisualTask(); task.add(feature, desired)")
            raise InvalidValueError(f"step needs a VisualTask (the features and their desired values), got {got}")
        if measurement_age is not None:
            measurement_age = positive_number("measurement_age [s]", measurement_age, allow_zero=True)
        if desired_rate is not None or target_motion is not None:  # of the measured rows, before any prediction
            desired_rate, target_motion = measured_feedforward(task, desired_rate, target_motion)
        if not self.tracks_predictions:
            return self._step(task, robot, q, keep_visible, desired_rate, target_motion, measurement_age)
        return self._predicted_step(task, robot, q, keep_visible, desired_rate, target_motion, measurement_age)

    def _predicted_step(self, task, robot, q, keep_visible, desired_rate, target_motion, measurement_age) -> QPStep:
        """:meth:`step` with latency compensation and the innovation monitor (module
        :mod:`qpservo.qp.prediction`)."""
        dt, now = self._dt, self._clock
        age = 0.0 if measurement_age is None else float(measurement_age)
        # the monitor's limit: the first that keeps the tracked points with a stated uncertainty, else
        # the first that keeps them (its camera gives the pixels)
        keepers = [limit for limit in self._limits if isinstance(limit, PointPrediction)]
        fov = next((limit for limit in keepers if limit.uncertainty is not None), keepers[0] if keepers else None)
        report = PredictionReport(age=age)
        previous = self._previous
        if previous is not None and fov is not None and previous.tracked_points is not None:
            # the pixels of the last step moved by the joint motion measured since: tests the model
            # (intrinsics, depths, calibration), not how closely the actuators followed the command
            q = np.asarray(q, dtype=float)
            start, end = self._previous_time, self._previous_time + dt  # the motion the image saw next
            q_start, q_end = self.predictor.joints_at(start, now, q), self.predictor.joints_at(end, now, q)
            if q_start is None or q_end is None:  # beyond the history: the last step's motion stands for it
                q_start, q_end = self.predictor.history[-1][1], q  # (recorded: a copy of the q passed)
            rate = (q_end - q_start) / dt
            self.monitor.expect(self._previous_time + dt, fov.predicted_pixels(previous, rate),
                                fov.prediction_bound(previous, rate), uncertain=fov.uncertainty is not None)
        xy = tracked_xy(task, keep_visible)
        if fov is not None and xy is not None:
            report.prediction_error_px, report.allowed_px, report.status = self.monitor.compare(
                now - age, fov.to_pixels(xy), dt)
        memo = {WIDENING: self.monitor.widening}
        if self.compensate_latency and age > 0 and not self.predictor.covers(now, age):
            why = (f"not compensated: the measurement is {age:.3g} s old, more than the latency_horizon of "
                   f"{self.predictor.horizon:g} s of history kept")
            report.status = why if report.status == "nominal" else f"{report.status}; {why}"
        elif self.compensate_latency and age > 0 and self._stop_reason(task, measurement_age) is None:
            task, keep_visible, mMn = self.predictor.predict(task, keep_visible, now, age, np.asarray(q, dtype=float))
            report.compensated, report.displacement = True, log6(mMn)
            memo[DISPLACEMENT] = np.abs(report.displacement)
            predicted_xy = tracked_xy(task, keep_visible)
            if fov is not None and xy is not None and predicted_xy is not None and predicted_xy.shape == xy.shape:
                report.shift_px = float(np.abs(fov.to_pixels(predicted_xy) - fov.to_pixels(xy)).max())
        report.widening = self.monitor.widening
        step = self._step(task, robot, q, keep_visible, desired_rate, target_motion, measurement_age, memo, report)
        ctx = step.context
        self.predictor.record(now, ctx.camera_jacobian, ctx.q)
        self._previous, self._previous_time = ctx, now if report.compensated else now - age
        self._clock = now + dt
        step.prediction = report
        return step

    def _step(self, task, robot, q, keep_visible, desired_rate, target_motion, measurement_age, memo=None,
              report=None) -> QPStep:
        t0 = perf_counter()
        ctx = self.context(task, robot, q, keep_visible)
        if (desired_rate is not None or target_motion is not None) and getattr(task, "pairs", True):
            ctx.feedforward = feedforward_term(ctx.task_rows, desired_rate, target_motion)  # (every pair lost: no rows)
        if memo is not None:
            ctx.memo.update(memo)
        seen = self._seen
        if seen is None or seen[0] is not robot or seen[1] is not self.fMc:  # once per robot and camera
            self._check_robot(robot, ctx)
        n = ctx.nv
        if measurement_age is not None or not getattr(task, "complete", True):  # else nothing to stop for
            stop = self._stop_reason(task, measurement_age)
            if stop is not None:
                return self._stopped(ctx, t0, stop)
        assembly, problem, result, solved, solve_time = self._attempt(ctx, soften=False)
        lb, ub = assembly.hard_box  # the command respects it
        results, status = ((_HARD, result),), "optimal"
        if not result.found and self.relax:  # the relaxed problem has its own buffer: lb, ub stay
            assembly, problem, result, solved, relaxed_time = self._attempt(ctx, soften=True)
            solve_time += relaxed_time
            results, status = (*results, (_RELAXED, result)), "relaxed"
        if report is not None and TWIST_BOUND in ctx.memo:  # an uncertain limit tightened its rows
            self._certify(ctx, report, result)
        if result.found:
            x = result.x
            q_dot, slack = x, _NO_SLACK
            if x.shape[0] > n:  # soft rows: their slacks follow the joint velocities
                q_dot, slack = x[:n], x[n:]
                if used_slack(slack):
                    status = "relaxed"
            q_dot, finite = clip_to_box(q_dot, lb, ub, status == "optimal")
            if results[-1][0] is _RELAXED:  # the clip may not break the rows that were never relaxed
                q_dot = keep_hard_rows(x, q_dot, problem)
            if not finite:  # defensive (an infinite bound): never hand out a NaN or an infinity
                q_dot, status = np.zeros(n), "safe_stop"
        else:
            x, slack, solved = None, _NO_SLACK, problem
            q_dot = safe_command(self.q_dot_prev, self._safe_decay, lb, ub)  # finite by construction
            status = "safe_stop"
        self.q_dot_prev = q_dot.copy()
        snapshot = assembly.snapshot()  # the (level-1) problem of the last attempt, copied when needed
        build_time = perf_counter() - t0 - solve_time
        level2 = None if solved is problem else self._level2.snapshot()  # the second level's, kept
        step = QPStep(q_dot, status, slack, solve_time, build_time, x, ctx, results, level2, snapshot)
        if self._level2_failed is not None:  # strict priorities: the command is level 1's
            step.level2_failure = self._level2_failed
        return step

    def _certify(self, ctx: StepContext, report: PredictionReport, result: SolverResult) -> None:
        """``report.certified``: the command's camera twist is within the bound the uncertain rows were
        tightened for (they enforce it as hard rows; a relaxed step may exceed it), and every
        tightening was applied whole (not where a limit capped it: ``CAPPED``, said in ``status``)."""
        if ctx.memo.get(CAPPED):
            why = ("not certified: a tightening exceeded its row's room (a field of view's above half the "
                   "image interval, an occlusion pair nearer the margin than it), so those rows do not "
                   "enforce the stated uncertainty")
            report.certified = False
            report.status = why if report.status == "nominal" else f"{report.status}; {why}"
        elif result.found:
            v, bound, dt = np.abs(ctx.camera_jacobian @ result.x[:ctx.nv]), twist_bound(ctx), ctx.dt
            # the rows (a barrier's: dt J_c q_dot within +-dt vbar) hold to the solver's tolerance,
            # relative to 1 + |side| as every answer is checked
            report.certified = bool(np.all(v <= bound + PRIMAL_TOLERANCE * (1.0 + dt * bound) / dt))
        else:
            report.certified = False

    def _stop_reason(self, task, measurement_age) -> str | None:
        """Why this step must not servo (stale or unobservable measurements), or ``None``."""
        timeout = self.measurement_timeout
        if timeout is not None and measurement_age is not None and measurement_age > timeout:
            return f"the measurement is {measurement_age:.3g} s old, more than measurement_timeout = {timeout:g} s"
        if not getattr(task, "complete", True):
            ok, why = task.observability()
            if not ok:
                return f"lost measurements: {why}"
        return None

    def _stopped(self, ctx: StepContext, t0: float, reason: str) -> QPStep:
        """The safe stop of a step that must not servo: the last command decayed and clipped to the
        hard box of this state, the intersection of the hard box limits' bounds (no problem is built
        or solved: the objectives may have nothing to build, every measurement lost)."""
        boxes = [limit.compute_bounds(ctx, self._dt) for limit in self._limits
                 if isinstance(limit, BoxLimit) and not limit.soft]
        lb, ub = np.full(ctx.nv, -np.inf), np.full(ctx.nv, np.inf)
        if boxes:
            intersect_boxes(np.array([lo for lo, _ in boxes]), np.array([up for _, up in boxes]), lb, ub)
        q_dot = safe_command(self.q_dot_prev, self._safe_decay, lb, ub)
        self.q_dot_prev = q_dot.copy()
        result = SolverResult(None, False, "failed", raw_status=f"not solved: {reason}")
        return QPStep(q_dot, "safe_stop", _NO_SLACK, 0.0, perf_counter() - t0, None, ctx,
                      (("stopped", result),), None, None)

    def _check_robot(self, robot, ctx: StepContext) -> None:
        """Refuse, at the first step with a robot, a camera that no joint moves used eye-in-hand
        (``robot.camera_fixed``; for robot objects without it, a camera Jacobian that is exactly
        zero): the law would command nothing, step after step, with status ``"optimal"``."""
        if self.fMc is None:
            fixed = getattr(robot, "camera_fixed", None)
            if fixed is None:
                fixed = not ctx.camera_jacobian.any()
            if fixed:
                frame = getattr(robot, "camera_frame", None)
                name = f"camera frame {frame!r}" if frame else "the camera frame"
                raise ModelError(
                    f"{name} is not moved by any joint (it is attached to the world), so its eye-in-hand "
                    "Jacobian is zero and the law would command nothing: for a fixed camera pass "
                    "eye_to_hand_fMc, its pose (4, 4) in the robot base frame (e.g. robot.fMc(q)), to QPLaw")
        self._seen = (robot, self.fMc)

    def _attempt(self, ctx: StepContext, soften: bool):
        """Build and solve the step's QP (relaxable limits soft when ``soften``): ``(assembly,
        problem, result, solved problem, solve time [s])``; with strict priorities, the solved problem
        is the second level's where it was solved."""
        assemblies = self._assemblies
        assembly = assemblies.get(soften) if assemblies is not None else None
        if assembly is None:
            assembly = self._assembly(soften)
        problem = assembly.build(ctx)
        strict = self._strict
        V = regularize_level1(problem, ctx.task_jacobian, self.pinv_threshold) if strict else None
        t = perf_counter()
        self._level2_failed = None
        if not assembly.is_finite():  # a NaN from a user limit or objective never reaches a backend
            result = SolverResult(None, False, "non_finite", raw_status="non-finite problem data (H, c or G)")
            return assembly, problem, result, problem, perf_counter() - t
        result = self._solver.solve(problem)
        if strict and result.found:
            level2 = self._second_level(problem, result.x, ctx, V)
            if level2 is not None:
                result2 = self._solver.solve(level2)
                if result2.found:
                    return assembly, problem, result2, level2, perf_counter() - t
                self._level2_failed = result2  # the step says so (QPStep.level2_failure, message)
        return assembly, problem, result, problem, perf_counter() - t

    def _second_level(self, problem, x1: np.ndarray, ctx: StepContext, V):
        n = problem.nv
        H2, c2 = np.zeros((n, n)), np.zeros(n)
        for objective in self._objectives:
            objective.fill(ctx, self._dt, H2, c2)
        mu = self.damping
        if mu == 0.0:  # strictly convex still: the minimum norm without objectives, a tie-breaker with them
            curvature = float(np.abs(np.diagonal(H2)).max(initial=0.0))
            mu = STRICT_TIE_BREAK * curvature if curvature > 0 else 1.0
        H2.flat[:: n + 1] += mu
        return self._level2.problem(problem, x1, V, H2, c2)


def _not_a_term(what: str, kind: str, value) -> str:
    """The message for a ``what`` entry that is not a ``kind`` object (a class passed for an instance:
    make one)."""
    if isinstance(value, type):
        example = f"e.g. {value.__name__}(robot)" if kind == "Limit" else f"{value.__name__}(...)"
        return f"{what} must be qpservo {kind} objects, got the class {value.__name__}: make one, {example}"
    return f"{what} must be qpservo {kind} objects, got {type(value).__name__}"


#: With ``damping = 0`` (strict priorities), the weight on every joint velocity at level 2 relative to
#: the secondary objectives' largest curvature: it breaks ties (minimum norm) without competing with
#: them (a weight of 1 swamped a posture objective of weight 1e-3).
STRICT_TIE_BREAK = 1e-6

_NO_SLACK = np.zeros(0)
_NO_SLACK.flags.writeable = False
_HARD, _RELAXED = "hard", "relaxed"

__all__ = ["QPLaw", "QPStep", "PRIORITIES", "as_weight", "active_constraints"]
