r"""``qpservo bench solvers``: every installed QP solver in the closed loops, and on the identical problems.

Three paths per (scenario, solver), every time in microseconds:

``adapter``
    The closed loop ``run_scenario(scenario, "qp", "geometric", solver)`` (MuJoCo physics with the
    actuators, geometric measurements) with ``QPLaw(solver=name)``: the direct adapters for daqp,
    proxqp and osqp, the generic qpsolvers adapter for the others. Per step the law's recorded
    ``solve_time`` (``solve_us_*``) and ``solve_time + build_time`` (``step_us_*``: the full step, the
    features' update excepted, which the loop's task builder does).
``qpsolvers``
    The same closed loop with ``"qpsolvers:<name>"`` (``qpsolvers.solve_problem`` for every backend).
``replay``
    Closed-loop trajectories diverge between solvers (each solver's command moves the robot its own
    way), so the per-step QPs of the reference runs (:data:`REFERENCE`, DAQP through its adapter) are
    recorded and solved again, identical, by every solver: ``replay_via="adapter"`` (the solver's
    adapter on the recorded :class:`~qpservo.qp.problem.QPProblem`) and ``replay_via="qpsolvers"``
    (``qpsolvers.solve_problem`` on its one-sided ``qpsolvers.Problem``, :func:`to_qpsolvers`, with the
    adapter's options, the conversion excluded: the form qpbenchmark solves). The problems are replayed
    in the loop's order (persistent solvers see the sequence they see in the loop); at each problem the
    solvers take turns in a random order.

Scenarios (:data:`SCENARIOS`): ``panda_ibvs`` (Panda eye-in-hand 4-point IBVS with every limit),
``panda_pbvs`` (PBVS), ``eye_to_hand`` (a fixed camera watching markers on the flange),
``pan_tilt_tracking`` (a pan-tilt unit tracking a moving target), and ``one step, 4 points`` (the step
suite's Panda state, :func:`~qpservo.bench.step.scene`, the same step timed over and over). The row
``all closed loops`` pools the four scenarios.

Per row: median, p90, p99 and max of the solve and full-step times; the shifted geometric mean of the
solve time (qpbenchmark's summary, with a shift of :data:`SHIFT_US` = 10 us where qpbenchmark shifts
runtimes in seconds by 10: :func:`~qpservo.bench.common.shifted_geomean`) with every failure counted
at its time limit, the control period of its scenario, or at its own time where it took longer
(qpbenchmark counts a failure at its time limit, which its solvers are given: these are not, so a
slow failure must not count as a fast one); ``time_limits_us`` lists a row's distinct limits, ``time_limit_us`` is the one limit of a
scenario's row, ``null`` in a pooled row whose scenarios' periods differ); ``success_rate`` in [0, 1], the
fraction of solves that found a solution with a primal residual at most :data:`PRIMAL_TOLERANCE`
(closed loop: the step's hard problem was solved, :func:`hard_solved`: a ``"relaxed"`` step after a
failed hard solve or a safe stop is a failure; replay and one step: and its cost within
:data:`OPTIMALITY_TOLERANCE` of the reference's, a feasible point is not an optimum), as qpbenchmark's
success rate asks for the optimality conditions; ``over_time_limit``
in [0, 1], the fraction of solves that took longer than the control period (a missed deadline: the
solvers are given no time limit of their own); ``max_violation`` the largest primal
residual of a found solution on its own problem [row units: rad/s, px]; ``max_objective_gap`` (replay
and one step) the largest relative excess of the cost over the reference's on the same problem
(:func:`objective_gap`); ``iterations_median`` / ``_max`` (replay via the adapter, where the backend
counts them); ``final_error_px`` (the largest over the runs) and
``converged`` (closed loop, from the run's metrics: every run converged), the steps with a point outside
the image or a joint past its limit (``fov_violation_steps``, ``joint_violation_steps``: summed over the
runs, and over the scenarios in a pooled row, as montecarlo and faults sum them); ``max_diff_vs_reference`` (replay)
the largest |q_dot - q_dot_daqp| [rad/s] over the replayed problems.

``--trials``: closed-loop runs per (scenario, solver, path), and replay passes (default 3; ``--quick`` 1
with :data:`QUICK_STEPS` steps per scenario). ``--export DIR`` writes the reference runs' problems as
qpsolvers ``Problem`` files (``<scenario>_<step>.npz``, ``--export-every K``: every K-th step), which
the qpbenchmark test set ``benchmarks/qpbenchmark/qpservo_replay.py`` reads. Runs are serial, in this
process (``--workers`` and ``--scheduler`` do not apply: timings on two shared cores would measure the
neighbours). Benchmarks report; they are not timed tests.
"""

from __future__ import annotations

import argparse
import contextlib
import os
import random
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .common import (
    _load,
    interleaved,
    markdown_table,
    output_path,
    report,
    shifted_geomean,
    write_outputs,
)

SCENARIOS = ("panda_ibvs", "panda_pbvs", "eye_to_hand", "pan_tilt_tracking")
ONE_STEP = "one step, 4 points"
POOLED = "all closed loops"
PATHS = ("adapter", "qpsolvers")
REFERENCE = "daqp"
#: A found solution counts as a success when its largest constraint violation is at most this [row
#: units: rad/s for the joint rows, px for the image rows].
PRIMAL_TOLERANCE = 1e-6
#: On a replayed problem a found solution counts as a success when its cost exceeds the reference's
#: by at most this, relative (:func:`objective_gap`): feasible is not enough, it must be the optimum.
OPTIMALITY_TOLERANCE = 1e-6
SHIFT_US = 10.0
DEFAULT_TRIALS = 3
QUICK_STEPS = 15


# -- observing the law's steps ---------------------------------------------------------------------


@contextlib.contextmanager
def observed_steps():
    """Inside the ``with`` block every :class:`~qpservo.qp.result.QPStep` that ``QPLaw.step`` returns is
    appended to the yielded list (the closed loops build their law inside ``run_scenario``; the step,
    its problem and its times are the law's own, unchanged)."""
    from ..laws.qp import QPLaw

    steps: list = []
    original = QPLaw.step

    def step(self, *args, **kwargs):
        result = original(self, *args, **kwargs)
        steps.append(result)
        return result

    QPLaw.step = step
    try:
        yield steps
    finally:
        QPLaw.step = original


# -- the problems ----------------------------------------------------------------------------------


def to_qpsolvers(problem):
    """The :class:`~qpservo.qp.problem.QPProblem` as a ``qpsolvers.Problem`` (``G x <= h`` one-sided:
    :meth:`~qpservo.qp.problem.QPProblem.one_sided`; empty blocks as ``None``)."""
    import qpsolvers

    G, h = problem.one_sided()
    m, p = G.shape[0], problem.A.shape[0]
    return qpsolvers.Problem(problem.H, problem.c, G if m else None, h if m else None,
                             problem.A if p else None, problem.b if p else None, problem.lb, problem.ub)


@dataclass
class Recorded:
    """A reference run's problems, in the loop's order: ``problems[k]`` (a
    :class:`~qpservo.qp.problem.QPProblem` copy) and the reference's solution ``x[k]`` (``None``
    where it found none)."""

    scenario: str
    control_period: float  # [s]
    problems: list = field(default_factory=list)
    x: list = field(default_factory=list)


@dataclass
class Samples:
    """What one row summarizes (pooled over trials, and over scenarios in the pooled rows): per solve
    its time [us], the full step's time [us] (empty on replay), success, its violation (``nan`` when
    no solution), its difference to the reference [rad/s] and its time limit [us] (its scenario's
    control period: a pooled row's solves keep each their own); the statuses and the runs' metrics."""

    solve_us: list = field(default_factory=list)
    step_us: list = field(default_factory=list)
    success: list = field(default_factory=list)
    violation: list = field(default_factory=list)
    diff: list = field(default_factory=list)
    gap: list = field(default_factory=list)
    late: list = field(default_factory=list)
    iterations: list = field(default_factory=list)  # the backend's count, where it reports one
    statuses: dict = field(default_factory=dict)
    metrics: list = field(default_factory=list)
    limit_us: list = field(default_factory=list)  # per solve: the time limit its failure counts at [us]
    wall_us: list = field(default_factory=list)  # one-step rows: the whole call (feature update included)

    def extend(self, other: Samples) -> None:
        for key in ("solve_us", "step_us", "success", "violation", "diff", "gap", "late", "iterations", "metrics",
                    "limit_us"):
            getattr(self, key).extend(getattr(other, key))
        for k, v in other.statuses.items():
            self.statuses[k] = self.statuses.get(k, 0) + v


def _count(statuses: dict, status: str) -> None:
    statuses[status] = statuses.get(status, 0) + 1


def hard_solved(step) -> bool:
    """Whether the step's first attempt, the hard problem, was solved (a ``"relaxed"`` step whose hard
    solve failed, or a safe stop, is a failure of the solver; the scenarios' limits are all hard)."""
    return bool(step.results) and bool(step.results[0][1].found) and step.x is not None


def objective_gap(problem, x, x_ref) -> float:
    r"""The cost's excess over the reference's on the same problem, relative:
    :math:`(f(x) - f(x_{ref})) / (1 + |f(x_{ref})|)` [-] with :math:`f = \tfrac12 x^T H x + c^T x`. A
    flat cost direction (the damping alone, e.g. the null space of a 6-row task on 7 joints) lets
    solutions differ in x by far more than in cost."""
    ref = problem.objective(x_ref)
    return float((problem.objective(x) - ref) / (1.0 + abs(ref)))


def _violation(problem, x) -> float:
    return float(problem.primal_residual(x)) if x is not None else float("nan")


def closed_loop(scenario: str, solver: str, steps: int | None, seed: int, record: Recorded | None = None):
    """One closed loop of ``scenario`` with the QP law on ``solver`` (a name or ``"qpsolvers:<name>"``):
    its :class:`Samples` (and, with ``record``, the problems and solutions appended to it)."""
    from ..sim.scenarios import run_scenario
    from ..sim.scenarios import scenario as get_scenario

    period = 1.0 / get_scenario(scenario).control_rate
    with observed_steps() as seen:
        _, metrics = run_scenario(scenario, "qp", "geometric", solver, steps=steps, seed=seed)
    out = Samples()
    for s in seen:
        found = s.status != "safe_stop" and s.x is not None
        out.solve_us.append(s.solve_time * 1e6)
        out.limit_us.append(period * 1e6)
        out.step_us.append((s.solve_time + s.build_time) * 1e6)
        violation = _violation(s.problem, s.x) if found else float("nan")
        out.violation.append(violation)
        out.success.append(hard_solved(s) and violation <= PRIMAL_TOLERANCE)
        out.late.append(s.solve_time > period)
        _count(out.statuses, s.status)
        if record is not None:
            record.problems.append(s.problem)
            record.x.append(None if s.x is None else np.array(s.x))
    out.metrics.append(metrics)
    return out


def replay(recorded: list[Recorded], solvers, trials: int, seed: int, progress=None) -> dict:
    """Every recorded problem solved by every solver, through its adapter and through
    ``qpsolvers.solve_problem``: ``{(scenario, solver, via): Samples}``."""
    import qpsolvers

    from ..qp import make_solver
    from ..qp.solvers.qpsolvers_solver import DEFAULT_OPTIONS

    rng = random.Random(seed)
    clock = time.perf_counter_ns
    out: dict = {}
    for rec in recorded:
        limit_us = rec.control_period * 1e6
        converted = [to_qpsolvers(P) for P in rec.problems]
        for _ in range(trials):
            adapters = {name: make_solver(name) for name in solvers}  # fresh persistent state per pass
            keys = [(name, via) for name in solvers for via in ("adapter", "qpsolvers")]
            for k, P in enumerate(rec.problems):
                rng.shuffle(keys)
                for name, via in keys:
                    samples = out.setdefault((rec.scenario, name, via), Samples())
                    if via == "adapter":
                        t0 = clock()
                        result = adapters[name].solve(P)
                        dt = (clock() - t0) * 1e-3
                        x = result.x if result.found else None
                        status = result.status
                        if result.iterations >= 0:
                            samples.iterations.append(result.iterations)
                    else:
                        t0 = clock()
                        try:
                            sol = qpsolvers.solve_problem(converted[k], solver=name, **DEFAULT_OPTIONS.get(name, {}))
                        except Exception as exc:  # noqa: BLE001 - a backend's failure is a failed solve here
                            sol, status = None, f"raised {type(exc).__name__}"
                        dt = (clock() - t0) * 1e-3
                        x = None if sol is None or not sol.found or sol.x is None else np.asarray(sol.x, dtype=float)
                        status = status if sol is None else ("optimal" if x is not None else "not found")
                        if x is not None and not np.all(np.isfinite(x)):
                            x, status = None, "non_finite"
                    violation = _violation(P, x)
                    samples.solve_us.append(dt)
                    samples.limit_us.append(limit_us)
                    samples.violation.append(violation)
                    ref = rec.x[k]
                    both = x is not None and ref is not None
                    gap = objective_gap(P, x, ref) if both else float("nan")
                    samples.success.append(x is not None and violation <= PRIMAL_TOLERANCE
                                           and (ref is None or gap <= OPTIMALITY_TOLERANCE))
                    samples.late.append(dt > limit_us)
                    samples.diff.append(float(np.max(np.abs(x[: P.nv] - ref[: P.nv]))) if both else float("nan"))
                    samples.gap.append(gap)
                    _count(samples.statuses, status)
                if progress is not None:
                    progress.update(1)
    return out


def one_step_samples(solvers, repeats: int, budget_s: float) -> dict:
    """The step suite's 4-point Panda step (:func:`~qpservo.bench.step.scene`) timed over and over for
    every solver and path, all in one interleaved measurement: ``{(solver, path): Samples}``, each of
    the steps the timed calls returned (:func:`~qpservo.bench.common.interleaved`'s ``results``; the
    warm-up calls' steps, slower, are not kept)."""
    import qpservo as qs

    from .step import DT, qp_law, qp_step_fn, scene

    robot, camera, q, cP, desired = scene(4, "panda")
    fns, laws, tasks = {}, {}, {}
    for name in solvers:
        for path in PATHS:
            task = qs.VisualTask()
            task.add(qs.ImagePoint.from_points(cP), desired)
            law = qp_law(robot, camera, name if path == "adapter" else f"qpsolvers:{name}")
            fns[(name, path)], laws[(name, path)], tasks[(name, path)] = qp_step_fn(law, task, robot, q, cP), law, task
    reference = fns[(REFERENCE, "adapter")]()
    steps: dict = {}  # (solver, path) -> the QPStep of every timed call, in order (no warm-up call's)
    t = interleaved(fns, repeats, warmup=5, budget_s=budget_s, results=steps)
    out = {}
    for key, wall in t.items():
        s = Samples()
        recorded = steps[key]
        if len(recorded) != len(wall):  # pragma: no cover - interleaved's contract
            raise RuntimeError(f"{key}: {len(recorded)} steps kept for {len(wall)} timed calls")
        for st in recorded:
            found = st.status != "safe_stop" and st.x is not None
            violation = _violation(st.problem, st.x) if found else float("nan")
            s.solve_us.append(st.solve_time * 1e6)
            s.limit_us.append(DT * 1e6)
            s.step_us.append((st.solve_time + st.build_time) * 1e6)
            s.violation.append(violation)
            gap = objective_gap(st.problem, st.x, reference.x) if found else float("nan")
            s.success.append(hard_solved(st) and violation <= PRIMAL_TOLERANCE and gap <= OPTIMALITY_TOLERANCE)
            s.late.append(st.solve_time > DT)
            s.diff.append(float(np.max(np.abs(st.q_dot - reference.q_dot))))
            s.gap.append(gap)
            _count(s.statuses, st.status)
        s.wall_us = list(wall)
        out[key] = s
    return out


# -- rows ------------------------------------------------------------------------------------------


def _stats(prefix: str, values) -> dict:
    keys = ("median", "p90", "p99", "max")
    if values is None or len(values) == 0:
        return {f"{prefix}_{k}": None for k in keys}
    v = np.asarray(values, dtype=float)
    return {f"{prefix}_median": float(np.median(v)), f"{prefix}_p90": float(np.percentile(v, 90)),
            f"{prefix}_p99": float(np.percentile(v, 99)), f"{prefix}_max": float(np.max(v))}


def summarize(scenario: str, solver: str, path: str, s: Samples, trials: int, replay_via: str | None = None) -> dict:
    """One row of the report (module docstring)."""
    solve = np.asarray(s.solve_us, dtype=float)
    success = np.asarray(s.success, dtype=bool)
    limits = np.asarray(s.limit_us, dtype=float)
    if limits.shape != solve.shape:  # pragma: no cover - every solve appends its limit
        raise ValueError(f"{len(s.limit_us)} time limits for {solve.size} solves")
    counted = np.where(success, solve, np.maximum(solve, limits))  # a failure: its time limit, or longer
    distinct = sorted({float(v) for v in limits})
    violation = np.asarray(s.violation, dtype=float)
    found = np.isfinite(violation)
    diff, gap = np.asarray(s.diff, dtype=float), np.asarray(s.gap, dtype=float)
    metrics = s.metrics
    row = {
        "scenario": scenario, "solver": solver, "path": path, "replay_via": replay_via, "trials": trials,
        "calls": int(solve.size),
        **_stats("solve_us", solve),
        "solve_us_shifted_geomean": shifted_geomean(counted, SHIFT_US) if solve.size else None,
        **_stats("step_us", s.step_us if path != "replay" else None),
        "success_rate": float(success.mean()) if success.size else None,
        "over_time_limit": float(np.mean(s.late)) if len(s.late) else None,
        "max_violation": float(violation[found].max()) if found.any() else None,
        "time_limit_us": distinct[0] if len(distinct) == 1 else None,  # None: the pooled solves' differ
        "time_limits_us": distinct,
        "statuses": dict(sorted(s.statuses.items())),
        "max_diff_vs_reference": float(np.nanmax(diff)) if diff.size and np.isfinite(diff).any() else None,
        "max_objective_gap": float(np.nanmax(gap)) if gap.size and np.isfinite(gap).any() else None,
        "iterations_median": float(np.median(s.iterations)) if s.iterations else None,
        "iterations_max": int(max(s.iterations)) if s.iterations else None,
    }
    if metrics:
        row.update(
            final_error_px=float(max(m.final_error_px for m in metrics)),
            converged=bool(all(m.converged for m in metrics)),
            fov_violation_steps=int(sum(m.fov_violations for m in metrics)),  # summed over the runs,
            joint_violation_steps=int(sum(m.joint_violations for m in metrics)),  # as montecarlo's
        )
    else:
        row.update(final_error_px=None, converged=None, fov_violation_steps=None, joint_violation_steps=None)
    return row


def export(recorded: list[Recorded], directory, every: int = 1) -> list[Path]:
    """Write every ``every``-th problem of the reference runs as a qpsolvers ``Problem`` file
    ``<scenario>_<step>.npz`` in ``directory`` (:func:`to_qpsolvers`); returns the paths. The files of
    an earlier export of the same scenarios there are removed first, so that the folder holds one test
    set (a re-export with another ``every`` left the old steps beside the new)."""
    directory = Path(directory)
    directory.mkdir(parents=True, exist_ok=True)
    for rec in recorded:
        for old in directory.glob(f"{rec.scenario}_[0-9][0-9][0-9][0-9].npz"):
            old.unlink()
    paths = []
    for rec in recorded:
        for k in range(0, len(rec.problems), max(int(every), 1)):
            path = directory / f"{rec.scenario}_{k:04d}.npz"
            to_qpsolvers(rec.problems[k]).save(str(path))
            paths.append(path)
    return paths


# -- the suite -------------------------------------------------------------------------------------


def run(trials: int, quick: bool = False, progress: bool = True, seed: int = 0, export_dir=None,
        export_every: int = 1, scenarios=SCENARIOS) -> dict:
    """Closed loops, replay and the one-step rows; returns the report (the suites' contract)."""
    from tqdm import tqdm

    from ..qp import available_solvers
    from ..sim.scenarios import run_scenario
    from ..sim.scenarios import scenario as get_scenario

    warnings.simplefilter("ignore")
    os.environ.setdefault("MUJOCO_GL", "egl")
    t0, load_start = time.perf_counter(), _load()
    solvers = available_solvers()
    steps = QUICK_STEPS if quick else None
    rng = random.Random(seed)
    loops = {(sc, name, path): Samples() for sc in scenarios for name in solvers for path in PATHS}
    recorded = {sc: None for sc in scenarios}
    jobs = [(trial, sc, name, path) for trial in range(trials) for sc in scenarios
            for name, path in rng.sample(sorted((n, p) for n in solvers for p in PATHS), len(solvers) * len(PATHS))]
    from ..qp import composed

    if not quick and composed.COMPOSE_AFTER is not None:  # each loop's layout composed before the timed loops
        for sc in scenarios:  # (a quick loop's 15 steps never reach the compose)
            run_scenario(sc, "qp", "geometric", REFERENCE, steps=composed.COMPOSE_AFTER + 1, seed=seed)
        composed.wait_for_compiles()
    with tqdm(total=len(jobs), desc="qpservo bench solvers: closed loops", unit="run", disable=not progress) as bar:
        for trial, sc, name, path in jobs:
            rec = None
            if trial == 0 and name == REFERENCE and path == "adapter":
                rec = recorded[sc] = Recorded(sc, 1.0 / get_scenario(sc).control_rate)
            bar.set_postfix_str(f"{sc}, {name}, {path}")
            loops[(sc, name, path)].extend(closed_loop(sc, name if path == "adapter" else f"qpsolvers:{name}",
                                                       steps, seed, rec))
            bar.update(1)
    records = [recorded[sc] for sc in scenarios]
    total = trials * sum(len(r.problems) for r in records)
    with tqdm(total=total, desc="qpservo bench solvers: replay", unit="problem", disable=not progress) as bar:
        replays = replay(records, solvers, trials, seed, bar)
    one = one_step_samples(solvers, 20 if quick else 1000, 0.5 if quick else 20.0)
    rows = []
    for name in solvers:
        for path in PATHS:
            pooled = Samples()
            for sc in scenarios:
                rows.append(summarize(sc, name, path, loops[(sc, name, path)], trials))
                pooled.extend(loops[(sc, name, path)])
            rows.append(summarize(POOLED, name, path, pooled, trials))
        for via in ("adapter", "qpsolvers"):
            pooled = Samples()
            for sc in scenarios:
                rows.append(summarize(sc, name, "replay", replays[(sc, name, via)], trials, via))
                pooled.extend(replays[(sc, name, via)])
            rows.append(summarize(POOLED, name, "replay", pooled, trials, via))
        for path in PATHS:
            s = one[(name, path)]
            row = summarize(ONE_STEP, name, path, s, None)
            row.update(call_us_median=float(np.median(s.wall_us)), call_us_p90=float(np.percentile(s.wall_us, 90)))
            rows.append(row)
    exported = []
    if export_dir is not None:
        exported = [str(p) for p in export(records, export_dir, export_every)]
    from ..qp.solvers import DIRECT_SOLVERS

    return report("solvers", rows, seed, trials, quick=quick, solvers=list(solvers), reference=REFERENCE,
                  direct_adapters=sorted(n for n in DIRECT_SOLVERS if n in solvers),
                  scenarios=list(scenarios), steps=steps, primal_tolerance=PRIMAL_TOLERANCE,
                  optimality_tolerance=OPTIMALITY_TOLERANCE, shift_us=SHIFT_US,
                  replayed_problems={r.scenario: len(r.problems) for r in records}, exported=len(exported),
                  load_average_start=load_start, load_average_end=_load(),
                  duration_s=round(time.perf_counter() - t0, 1))


# -- output ----------------------------------------------------------------------------------------

_FMT = {**{f"{p}_{k}": ".1f" for p in ("solve_us", "step_us") for k in ("median", "p90", "p99", "max")},
        "solve_us_shifted_geomean": ".1f", "success_rate": ".3f", "over_time_limit": ".3f", "max_violation": ".1e",
        "final_error_px": ".2f", "iterations_median": ".0f", "max_diff_vs_reference": ".1e", "max_objective_gap": ".1e",
        "call_us_median": ".1f"}


def _label(r: dict) -> str:
    return r["path"] if r["replay_via"] is None else f"replay via {r['replay_via']}"


def markdown(data: dict) -> str:
    """The report as Markdown: the pooled table, then one table per scenario."""
    m, rows = data["machine"], data["rows"]
    for r in rows:
        r["path_label"] = _label(r)
    lines = [
        "# Every QP solver in the closed loops and on the identical problems",
        "",
        f"- date: {data['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores; load average "
        f"{data['load_average_start']} at start, {data['load_average_end']} at end; run {data['duration_s']} s",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- solvers: {', '.join(data['solvers'])}; {data['trials']} closed-loop runs per (scenario, solver, "
        f"path) and as many replay passes{' (quick run: ' + str(data['steps']) + ' steps per scenario)' if data['quick'] else ''}; "
        f"replayed problems (the {data['reference']} adapter's runs): "
        + ", ".join(f"{k} {v}" for k, v in data["replayed_problems"].items()),
        f"- direct adapters: {', '.join(data['direct_adapters'])}; the others' adapter is qpservo's qpsolvers "
        "adapter, so their `adapter` and `qpsolvers` rows run the same code (the difference is noise)",
        "- times in microseconds: `solve_us` the solver (the law's `solve_time`; replay: the solve call), "
        "`step_us` the law's full step (`solve_time + build_time`); shifted geomean: shift "
        f"{data['shift_us']:g} us (qpbenchmark's shifts seconds by 10), a failure counted at its time limit "
        "(its scenario's control period; `time_limits_us`: a pooled row's distinct periods) or at its own "
        "time where that is longer",
        f"- `success_rate`: solution found with primal residual <= {data['primal_tolerance']:g} (closed loop: "
        "of the step's hard problem; a `relaxed` step after a failed hard solve is a failure; replay and one "
        f"step: and a cost within {data['optimality_tolerance']:g} of DAQP's, relative); `over_time_limit`: fraction of solves longer than the control period (no solver "
        "is given a time limit); `max_violation`: largest primal residual of a found solution "
        "[rad/s, px]; `max_diff_vs_reference`: largest |q_dot - q_dot_daqp| [rad/s] on the same problem; "
        "`max_objective_gap`: largest (f(x) - f(x_daqp)) / (1 + |f(x_daqp)|) on the same problem",
        "",
        f"## {POOLED} (the four scenarios pooled)",
        "",
        markdown_table([r for r in rows if r["scenario"] == POOLED],
                       ["solver", "path_label", "calls", "solve_us_median", "solve_us_p90", "solve_us_p99",
                        "solve_us_max", "solve_us_shifted_geomean", "step_us_median", "success_rate",
                        "over_time_limit", "max_violation", "max_diff_vs_reference", "max_objective_gap",
                        "iterations_median", "iterations_max"], _FMT),
    ]
    for sc in data["scenarios"]:
        lines += ["", f"## {sc}", "",
                  markdown_table([r for r in rows if r["scenario"] == sc],
                                 ["solver", "path_label", "calls", "solve_us_median", "solve_us_p90", "solve_us_p99",
                                  "solve_us_shifted_geomean", "step_us_median", "step_us_p99", "success_rate",
                                  "max_violation", "final_error_px", "converged", "fov_violation_steps",
                                  "joint_violation_steps", "max_diff_vs_reference", "max_objective_gap"], _FMT)]
    lines += ["", f"## {ONE_STEP} (the step suite's Panda state, the same step repeated)", "",
              "`call_us_median`: the whole call as the caller sees it (feature update + `QPLaw.step`).", "",
              markdown_table([r for r in rows if r["scenario"] == ONE_STEP],
                             ["solver", "path_label", "calls", "solve_us_median", "solve_us_p90",
                              "solve_us_shifted_geomean", "step_us_median", "call_us_median", "success_rate",
                              "max_violation", "max_diff_vs_reference", "max_objective_gap"], _FMT)]
    for r in rows:
        del r["path_label"]
    return "\n".join(lines) + "\n"


def plot(data: dict, path: Path) -> Path:
    """``solvers.png``: the pooled shifted geometric mean of the solve time per solver and path (log
    scale), and each solver's success rate on the replayed problems."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in data["rows"] if r["scenario"] == POOLED]
    solvers = data["solvers"]
    labels = ["adapter", "qpsolvers", "replay via adapter", "replay via qpsolvers"]
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(12, 4.6), gridspec_kw={"width_ratios": [3, 1.3]})
    width = 0.8 / len(labels)
    y = np.arange(len(solvers))
    for j, label in enumerate(labels):
        vals = []
        for name in solvers:
            r = next((r for r in rows if r["solver"] == name and _label(r) == label), None)
            vals.append(r["solve_us_shifted_geomean"] if r and r["solve_us_shifted_geomean"] else np.nan)
        ax.barh(y + (j - 1.5) * width, vals, height=width, label=label)
    ax.set_xscale("log")
    ax.set_yticks(y, solvers)
    ax.invert_yaxis()
    ax.set_xlabel(f"solve time, shifted geometric mean [us] (shift {data['shift_us']:g} us, failures at the time limit or longer)")
    ax.grid(True, axis="x", which="both", alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"{POOLED}: " + ", ".join(data["scenarios"]), fontsize=9)
    for j, via in enumerate(("adapter", "qpsolvers")):
        rates = []
        for name in solvers:
            r = next((r for r in rows if r["solver"] == name and _label(r) == f"replay via {via}"), None)
            rates.append(r["success_rate"] if r and r["success_rate"] is not None else np.nan)
        ax2.barh(y + (j - 0.5) * 0.4, rates, height=0.4, color=("tab:green", "tab:red")[j], label=f"via {via}")
        for i, v in enumerate(rates):
            ax2.text(min(v, 1.0) if np.isfinite(v) else 0.0, i + (j - 0.5) * 0.4, f" {v:.3f}", va="center",
                     fontsize=7)
    ax2.legend(fontsize=7, loc="lower right")
    ax2.set_yticks(y, solvers)
    ax2.invert_yaxis()
    ax2.set_xlim(0, 1.25)
    ax2.set_xlabel("success rate on the replayed problems")
    m = data["machine"]
    fig.suptitle(f"QP solvers in the servo loops, {m['date'][:10]}, {m['cpu'][:40]}, {m['cores']} cores", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The suite's own options: ``--export DIR`` and ``--export-every K``."""
    parser.add_argument("--export", default=None, metavar="DIR",
                        help="solvers suite: write the reference runs' QPs as qpsolvers Problem files into DIR")
    from .._validation import positive_int

    parser.add_argument("--export-every", type=positive_int, default=None, metavar="K",
                        help="solvers suite: with --export, every K-th step's problem (an integer >= 1; default 1: all)")


def main(args: argparse.Namespace) -> int:
    """Run the suite; write ``args.out`` (JSON), ``solvers.md`` and ``solvers.png`` beside it."""
    out = output_path(args, "solvers")  # checked before the run
    from .common import int_option

    quick = bool(getattr(args, "quick", False))
    trials = int_option(args, "trials", 1 if quick else DEFAULT_TRIALS)
    seed = int_option(args, "seed", 0, minimum=0)
    export_every = int_option(args, "export_every", 1)
    if getattr(args, "export", None) is None and getattr(args, "export_every", None) is not None:
        from ..errors import InvalidValueError

        raise InvalidValueError(f"--export-every {args.export_every} needs --export DIR, the folder to write "
                                "the problems in (without it nothing is exported)")
    data = run(trials, quick, progress=bool(getattr(args, "progress", True)), seed=seed,
               export_dir=getattr(args, "export", None), export_every=export_every)
    return write_outputs(data, out, markdown(data), plot,
                         f"; {data['exported']} problems in {args.export}" if data["exported"] else "")
