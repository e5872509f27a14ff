"""``qpservo bench``: time the QP law's step (the one assembly path) beside the classic law, in one run.

Sections (every time in microseconds: median, p90 and shifted geometric mean with a 10 us shift, as
qpbenchmark; the machine, versions, load and date recorded with them):

``step``
    ``classic law step`` (feature update + ``ClassicLaw.joint_velocity(task, cVe, eJe(q))``),
    ``QP step, 4 points, 3 limits`` (feature update + ``QPLaw.step``, DAQP; joint position dampers,
    joint velocity box, field of view with a 20 px margin), the same with a ``PostureObjective`` and a
    ``JointAccelerationLimit`` (``QP step, 4 points, 4 limits + posture``), ``QP step, 1024 points,
    3 limits`` (a 32 x 32 grid, 2048 field-of-view rows) and ``feature update only``.
``scaling``
    ``scaling: QP step`` and ``scaling: classic law step`` for 4, 16, 64, 256 and 1024 points (square
    grids); also plotted to ``scaling.png``.
``solvers``
    per installed solver: ``QP step, adapter`` (``QPLaw(solver=name)``), ``QP step, via qpsolvers``
    (``"qpsolvers:<name>"``), and on the identical recorded problem of the DAQP step ``solve only,
    adapter`` vs ``solve only, qpsolvers.solve_qp`` (``problem.one_sided()`` then ``solve_qp`` with the
    adapter's options, both timed: each starts from the same ``QPProblem``). Each row records its status and ``max_diff_vs_daqp`` = max |q_dot - q_dot_daqp|.
``in-loop``
    the QP law inside a short MuJoCo closed loop (``panda_ibvs``, ``mode="geometric"``, no video): the
    recorded ``solve_time + build_time`` per step beside the micro-benchmark's same quantity (blocks of
    it alternated with the loop's runs), then the
    probes of the gap (first controller call after the physics vs the same call again at once, the
    loop's states replayed outside the loop with or without other work between the calls, image mode,
    fresh processes with the default and with one OpenBLAS thread). ``benchmarks/README.md`` reads them.

Rows compared with each other (the 4-point steps, each scaling pair, the loop and the micro-benchmark)
are measured in alternating blocks, so that a drift of the machine hits them alike. Benchmarks report;
they are not timed tests.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from .common import _load, interleaved, machine, summary, timings

#: Interior-point backends (milliseconds per call here): a tenth of the repeats.
SLOW_SOLVERS = ("clarabel", "highs")
SCALING_POINTS = (4, 16, 64, 256, 1024)
#: Franka Panda joint acceleration limits [rad/s^2] (datasheet) for the acceleration-limit row.
PANDA_A_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
LOOP_SCENARIO = "panda_ibvs"
GAIN, DT = 0.5, 0.01

# -- the problems ---------------------------------------------------------------------------


def grid_points(points: int, a: float = 0.1, Z: float = 0.5) -> np.ndarray:
    """(N, 3) points [m] of a square grid of side 2a at depth Z in front of the camera; N = 4 gives the
    corners in the order of :func:`scene` ((-a, -a), (a, -a), (a, a), (-a, a))."""
    if points == 4:
        return np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    side = math.isqrt(points)
    if side * side != points or side < 2:
        raise ValueError(f"points must be a square >= 4, got {points}")
    g = np.linspace(-a, a, side)
    X, Y = np.meshgrid(g, g)
    return np.column_stack([X.ravel(), Y.ravel(), np.full(points, Z)])


def scene(points: int = 4):
    """Panda at a pose 0.5 rad (joint 7) from the goal and ``points`` points 0.5 m ahead of the goal
    camera (4: the square's corners 0.2 m apart; else a square grid over the same square).

    Returns ``(robot, camera, q, cP, desired)``: cP (N, 3) the points in the camera at q (the step's
    "measurement"), desired the :class:`~qpservo.features.points.ImagePoint` at the goal.
    """
    import qpservo as qs
    from qpservo.features.projection import transform_points
    from qpservo.robot import Robot
    from qpservo.spatial import inverse

    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    cP_goal = grid_points(points)
    wP = transform_points(robot.fMc(robot.q_home), cP_goal)
    q = robot.q_home.copy()
    q[6] += 0.5
    cP = transform_points(inverse(robot.fMc(q)), wP)  # the "measurement" of this step
    return robot, camera, q, cP, qs.ImagePoint.from_points(cP_goal)


def three_limits(robot, camera) -> list:
    """Joint position dampers, joint velocity box, field of view with a 20 px margin."""
    from ..qp import FieldOfViewLimit, JointPositionLimit, JointVelocityLimit

    return [JointPositionLimit(robot), JointVelocityLimit(robot), FieldOfViewLimit(camera, margin=20.0)]


# -- the closed loop ----------------------------------------------------------------------


def loop_recorded_times(steps: int, mode: str = "geometric", runs: int = 1) -> dict:
    """The QP law in ``runs`` closed loops of ``panda_ibvs`` (``steps`` steps, no video, as
    ``run_scenario``): per step the recorded ``solve_time`` and ``build_time`` [us] and the statuses."""
    from ..sim.scenarios import prepare, run_scenario, scenario

    sc = scenario(LOOP_SCENARIO)
    solve, build, status, medians = [], [], [], []
    for _ in range(runs):
        setup = prepare(sc)
        try:
            rec, _ = run_scenario(sc, "qp", mode, "daqp", steps, setup=setup)
        finally:
            setup.scene.close()
        s, b = np.asarray(rec.solve_time) * 1e6, np.asarray(rec.build_time) * 1e6
        solve += s.tolist()
        build += b.tolist()
        status += list(rec.status)
        medians.append(float(np.median(s + b)))
    return {"solve_us": solve, "build_us": build, "status": status, "run_medians_us": medians}


def _loop_child() -> None:  # pragma: no cover - run in a subprocess by the in-loop section
    steps, runs = int(sys.argv[1]), int(sys.argv[2])
    print(json.dumps(loop_recorded_times(steps, runs=runs)))


def loop_in_subprocess(steps: int, runs: int, env: dict) -> dict:
    """:func:`loop_recorded_times` in a fresh Python process with environment ``env``."""
    code = "from qpservo.bench.step import _loop_child; _loop_child()"
    out = subprocess.run([sys.executable, "-c", code, str(steps), str(runs)], env=env, check=True,
                         capture_output=True, text=True, timeout=600)
    return json.loads(out.stdout.strip().splitlines()[-1])


#: Work done between two replayed calls (``probe_loop``): label -> key.
REPLAYS = {
    "back to back": "replay",
    "1 ms busy-wait": "replay_busy",
    "20 mj_step": "replay_physics",
    "measurement + task build": "replay_body",
    "2 MB written": "replay_2mb",
    "16 MB written": "replay_16mb",
    "1 ms sleep": "replay_sleep",
}


def probe_loop(steps: int, cycles: int, mode: str = "geometric", seed: int = 0) -> dict:
    """One instrumented closed loop of ``panda_ibvs`` (same wiring as ``run_scenario``), then replays
    of its states outside the loop.

    In the loop, at every step: the controller call as the loop makes it (wall time, right after the
    physics and the measurement) and its recorded solve + build, then the same call again at once (the
    law's previous command restored, so both see the same state); also the sensor read and the time
    from the end of one step's calls to the next step's first call. Replays (``cycles`` > 0): every
    recorded (task, q, previous command) once per cycle and per kind of :data:`REPLAYS`, the kinds in
    a random order at each state (so that all kinds share the machine's state of the moment), with
    that work done just before the timed call. Returns lists of times [us].
    """
    import random

    import mujoco

    from ..sim.loop import run_servo
    from ..sim.measurement import Sensor, make_measurement
    from ..sim.scenarios import make_controller, prepare, scenario

    sc = scenario(LOOP_SCENARIO)
    setup = prepare(sc)
    out: dict = {k: [] for k in ("first", "recorded", "again", "again_recorded", "read", "between")}
    states, statuses = [], []
    clock = time.perf_counter
    try:
        cam, truth = setup.camera, setup.truth
        builder = sc.builder(cam, **sc.builder_options, depth_scale=1.0, true_camera=cam)
        builder.set_desired(setup.cdMo, truth.oP)
        sensor = Sensor(make_measurement(mode, setup.scene, sc.kind, cam, sc.camera_name, sc.target_body))
        read = sensor.read

        def timed_read():
            t0 = clock()
            obs = read()
            out["read"].append(clock() - t0)
            return obs

        sensor.read = timed_read
        controller = make_controller(sc, setup, "qp")
        law = controller.law
        last_end = [None]

        def probed(task, robot, q, keep_visible=None, target_motion=None):
            prev = law.q_dot_prev
            t0 = clock()
            cmd = controller(task, robot, q, keep_visible=keep_visible, target_motion=target_motion)
            t1 = clock()
            mine = law.q_dot_prev
            law.q_dot_prev = prev
            t2 = clock()
            again = controller(task, robot, q, keep_visible=keep_visible, target_motion=target_motion)
            t3 = clock()
            law.q_dot_prev = mine
            if last_end[0] is not None:
                out["between"].append(t0 - last_end[0])
            last_end[0] = clock()
            out["first"].append(t1 - t0)
            out["recorded"].append(cmd.solve_time + cmd.build_time)
            out["again"].append(t3 - t2)
            out["again_recorded"].append(again.solve_time + again.build_time)
            statuses.append(cmd.status)
            states.append((task, q.copy(), prev))
            return cmd

        run_servo(setup.scene, setup.robot, probed, sensor, builder, setup.q0, steps, sc.control_rate,
                  truth=truth, uv_desired=setup.uv_desired, name="qp")
        sensor.read = read
        model, scratch = setup.scene.model, mujoco.MjData(setup.scene.model)
        mb2, mb16 = np.zeros(2 * 1024 * 1024 // 8), np.zeros(16 * 1024 * 1024 // 8)

        def busy():
            t0 = clock()
            while clock() - t0 < 1e-3:
                pass

        def physics():
            for _ in range(20):
                mujoco.mj_step(model, scratch)

        def body():
            builder.build(sensor.read(), truth.true_pose())

        def write(a):
            a += 1.0

        between = {"replay": None, "replay_busy": busy, "replay_physics": physics, "replay_body": body,
                   "replay_2mb": lambda: write(mb2), "replay_16mb": lambda: write(mb16),
                   "replay_sleep": lambda: time.sleep(1e-3)}
        for key in between:
            out[key], out[key + "_recorded"] = [], []
        robot, rng, keys = setup.robot, random.Random(seed), list(between)
        for _ in range(cycles if mode == "geometric" else 0):
            for task, q, prev in states:
                rng.shuffle(keys)
                for key in keys:
                    law.q_dot_prev = prev
                    if between[key] is not None:
                        between[key]()
                    t0 = clock()
                    cmd = controller(task, robot, q)
                    out[key].append(clock() - t0)
                    out[key + "_recorded"].append(cmd.solve_time + cmd.build_time)
    finally:
        setup.scene.close()
    return {"status": statuses, **{k: (np.asarray(v) * 1e6).tolist() for k, v in out.items()}}


# -- the suite ------------------------------------------------------------------------------


class Suite:
    """The rows of one run, planned up front (for the progress bar) and measured in order."""

    def __init__(self, repeats: int, quick: bool = False):
        import qpservo as qs

        from ..laws.classic import ClassicLaw

        self.repeats, self.quick = repeats, quick
        self.loop_steps = 100 if quick else 300
        self.loop_runs = 1 if quick else 5
        self.image_steps = 20 if quick else 100
        self.replay_cycles = 1 if quick else 3
        self.rows: list[dict] = []
        self.qs = qs
        self.robot, self.camera, self.q, self.cP, desired = scene()
        self.task = qs.VisualTask()
        self.task.add(qs.ImagePoint.from_points(self.cP), desired)
        self.classic = ClassicLaw(GAIN)
        self.law = self.qp_law("daqp")
        self.reference = self.law.step(self.task, self.robot, self.q)  # the DAQP step every row meets
        self.problem = self.reference.problem

    # the problems' pieces
    def qp_law(self, solver: str, extra: bool = False):
        from ..qp import JointAccelerationLimit, PostureObjective

        limits = three_limits(self.robot, self.camera)
        objectives = []
        if extra:
            limits.append(JointAccelerationLimit(a_max=np.array(PANDA_A_MAX)))
            objectives.append(PostureObjective())
        return self.qs.QPLaw(gain=GAIN, dt=DT, solver=solver, limits=limits, objectives=objectives)

    def qp_step(self, law, task=None, cP=None):
        task = self.task if task is None else task
        cP = self.cP if cP is None else cP
        ImagePoint, robot, q = self.qs.ImagePoint, self.robot, self.q

        def step():
            task.update(0, ImagePoint.from_points(cP))
            return law.step(task, robot, q)

        return step

    def classic_step(self, task=None, cP=None):
        task = self.task if task is None else task
        cP = self.cP if cP is None else cP
        ImagePoint, robot, q, classic = self.qs.ImagePoint, self.robot, self.q, self.classic

        def step():
            task.update(0, ImagePoint.from_points(cP))
            return classic.joint_velocity(task, robot.cVe, robot.eJe(q))

        return step

    def diff(self, q_dot) -> float:
        return float(np.max(np.abs(np.asarray(q_dot)[: self.problem.nv] - self.reference.q_dot)))

    def add(self, section, case, solver, times, points=4, **extra) -> dict:
        row = {"section": section, "case": case, "solver": solver, "points": points, **summary(times),
               **extra}
        self.rows.append(row)
        return row

    # the plan
    def plan(self) -> list[tuple[str, object]]:
        from ..qp import available_solvers

        jobs = [("4-point steps", self.rows_step), ("QP step, 1024 points", self.row_1024)]
        for n in SCALING_POINTS:
            jobs.append((f"scaling, {n} points", lambda n=n: self.row_scaling(n)))
        for name in available_solvers():
            jobs.append((f"solver {name}", lambda name=name: self.rows_solver(name)))
        jobs += [("in-loop vs micro, recorded", self.rows_loop), ("in-loop probes and replays", self.rows_probe),
                 ("in-loop, image mode", self.row_image), ("in-loop, fresh processes", self.rows_processes)]
        return jobs

    # step: the four 4-point rows measured in interleaved blocks (a drift of the machine hits all alike)
    def rows_step(self):
        extra_law = self.qp_law("daqp", extra=True)
        task, cP, ImagePoint = self.task, self.cP, self.qs.ImagePoint
        fns = {"classic": self.classic_step(), "qp": self.qp_step(self.law), "extra": self.qp_step(extra_law),
               "features": lambda: task.update(0, ImagePoint.from_points(cP))}
        t = interleaved(fns, self.repeats)
        self.add("step", "classic law step", "-", t["classic"], max_diff_vs_daqp=self.diff(fns["classic"]()))
        self.add("step", "QP step, 4 points, 3 limits", "daqp", t["qp"], status=fns["qp"]().status,
                 rows=int(self.problem.G.shape[0]))
        self.add("step", "QP step, 4 points, 4 limits + posture", "daqp", t["extra"], status=fns["extra"]().status,
                 ratio_to_3_limits=float(np.median(t["extra"]) / np.median(t["qp"])))
        self.add("step", "feature update only", "-", t["features"])

    def _grid(self, points):
        robot, camera, q, cP, desired = scene(points)
        task = self.qs.VisualTask()
        task.add(self.qs.ImagePoint.from_points(cP), desired)
        return task, cP

    def row_1024(self):
        task, cP = self._grid(1024)
        law = self.qp_law("daqp")
        step = self.qp_step(law, task, cP)
        s = step()
        self.add("step", "QP step, 1024 points, 3 limits", "daqp",
                 timings(step, self.repeats, warmup=10, budget_s=2.0 if self.quick else 10.0),
                 points=1024, status=s.status, rows=int(s.problem.G.shape[0]))

    # scaling
    def row_scaling(self, points):
        task, cP = self._grid(points)
        budget = 1.0 if self.quick else 8.0
        step = self.qp_step(self.qp_law("daqp"), task, cP)
        t = interleaved({"qp": step, "classic": self.classic_step(task, cP)}, self.repeats, warmup=10,
                        budget_s=budget)
        self.add("scaling", "scaling: QP step", "daqp", t["qp"], points=points, status=step().status)
        self.add("scaling", "scaling: classic law step", "-", t["classic"], points=points)

    # solvers
    def rows_solver(self, name):
        import qpsolvers

        from ..qp import make_solver
        from ..qp.solvers.qpsolvers_solver import DEFAULT_OPTIONS

        n_rep = max(self.repeats // 10, 20) if name in SLOW_SOLVERS else self.repeats
        n_rep = min(n_rep, self.repeats)
        warm = 5 if name in SLOW_SOLVERS else 50
        P = self.problem
        adapter = make_solver(name)
        A, b = (P.A, P.b) if P.A.shape[0] else (None, None)
        options = DEFAULT_OPTIONS.get(name, {})

        def plain():  # from the same QPProblem as the adapter: its one-sided form is part of the call
            G1, h1 = P.one_sided()
            return qpsolvers.solve_qp(P.H, P.c, G1, h1, A, b, P.lb, P.ub, solver=name, **options)

        fns = {"QP step, adapter": self.qp_step(self.qp_law(name)),
               "QP step, via qpsolvers": self.qp_step(self.qp_law(f"qpsolvers:{name}")),
               "solve only, adapter": lambda: adapter.solve(P), "solve only, qpsolvers.solve_qp": plain}
        steps = {case: fns[case]() for case in ("QP step, adapter", "QP step, via qpsolvers")}
        result, x = adapter.solve(P), plain()
        t = interleaved(fns, n_rep, warmup=warm)  # the four rows alternate (same machine state)
        for case, solver_name in (("QP step, adapter", name), ("QP step, via qpsolvers", f"qpsolvers:{name}")):
            self.add("solvers", case, solver_name, t[case], status=steps[case].status,
                     max_diff_vs_daqp=self.diff(steps[case].q_dot))
        self.add("solvers", "solve only, adapter", name, t["solve only, adapter"],
                 status="optimal" if result.found else f"not found: {result.status}",
                 max_diff_vs_daqp=self.diff(result.x) if result.found else float("inf"))
        self.add("solvers", "solve only, qpsolvers.solve_qp", name, t["solve only, qpsolvers.solve_qp"],
                 status="optimal" if x is not None else "not found",
                 max_diff_vs_daqp=self.diff(x) if x is not None else float("inf"))

    # in the loop
    def _loop_row(self, case, data, **extra):
        solve, build = np.asarray(data["solve_us"]), np.asarray(data["build_us"])
        statuses = sorted(set(data["status"]))
        return self.add("in-loop", case, "daqp", solve + build, status=statuses[0] if len(statuses) == 1
                        else ",".join(statuses), solve_median_us=float(np.median(solve)),
                        build_median_us=float(np.median(build)), run_medians_us=data["run_medians_us"],
                        **extra)

    def rows_loop(self):
        """The loop's runs alternated with blocks of the micro-benchmark's step (same definition: the
        recorded ``solve_time + build_time``), so that both share the machine's state."""
        step = self.qp_step(self.law)
        for _ in range(50):
            step()
        solve, build = [], []
        loop = {"solve_us": [], "build_us": [], "status": [], "run_medians_us": []}
        for _ in range(self.loop_runs):
            for _ in range(max(self.repeats // self.loop_runs, 1)):
                s = step()
                solve.append(s.solve_time)
                build.append(s.build_time)
            for k, v in loop_recorded_times(self.loop_steps).items():
                loop[k] += v
        self._loop_row("in-loop: recorded solve + build", loop, steps=self.loop_steps, runs=self.loop_runs)
        solve, build = np.asarray(solve) * 1e6, np.asarray(build) * 1e6
        self.add("in-loop", "micro: recorded solve + build", "daqp", solve + build, status="optimal",
                 solve_median_us=float(np.median(solve)), build_median_us=float(np.median(build)))

    def _probe_rows(self, p, mode, prefix, first_case):
        statuses = sorted(set(p["status"]))
        status = statuses[0] if len(statuses) == 1 else ",".join(statuses)
        context = {"mode": mode, "steps": len(p["first"]), "sensor_read_median_us": float(np.median(p["read"])),
                   "between_calls_median_us": float(np.median(p["between"])) if p["between"] else None}
        self.add("in-loop", f"{prefix}controller call, {first_case}", "daqp", p["first"], status=status,
                 recorded_median_us=float(np.median(p["recorded"])), **context)
        self.add("in-loop", f"{prefix}controller call, again at once", "daqp", p["again"], status=status,
                 recorded_median_us=float(np.median(p["again_recorded"])), **context)

    def rows_probe(self):
        p = probe_loop(self.loop_steps, self.replay_cycles)
        self._probe_rows(p, "geometric", "in-loop: ", "first after physics")
        for label, key in REPLAYS.items():
            self.add("in-loop", f"replay: loop states, {label}" + ("" if key == "replay" else " between calls"),
                     "daqp", p[key], status="optimal", recorded_median_us=float(np.median(p[key + "_recorded"])))

    def row_image(self):
        p = probe_loop(self.image_steps, 0, mode="image")
        statuses = sorted(set(p["status"]))
        self.add("in-loop", "in-loop: recorded, image mode", "daqp", p["recorded"],
                 status=statuses[0] if len(statuses) == 1 else ",".join(statuses), steps=self.image_steps)
        self._probe_rows(p, "image", "in-loop, image mode: ", "first after render")

    def rows_processes(self):
        env = {k: v for k, v in os.environ.items() if k not in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")}
        env.setdefault("MUJOCO_GL", "egl")
        cases = {"in-loop: recorded, fresh process": {},
                 "in-loop: recorded, fresh process, OPENBLAS_NUM_THREADS=1": {"OPENBLAS_NUM_THREADS": "1"}}
        data = {case: {"solve_us": [], "build_us": [], "status": [], "run_medians_us": []} for case in cases}
        for _ in range(self.loop_runs):  # alternated, so that both share the machine's state
            for case, extra_env in cases.items():
                one = loop_in_subprocess(self.loop_steps, 1, {**env, **extra_env})
                for k, v in one.items():
                    data[case][k] += v
        for case in cases:
            self._loop_row(case, data[case], steps=self.loop_steps, runs=self.loop_runs)

    def run(self, progress: bool = True) -> None:
        from tqdm import tqdm

        jobs = self.plan()
        with tqdm(jobs, desc="qpservo bench", unit="row", disable=not progress) as bar:
            for label, job in bar:
                bar.set_postfix_str(label)
                before = len(self.rows)
                job()
                for r in self.rows[before:]:
                    bar.write(f"{r['case']:58s} {r['solver']:18s} {r['points']:5d} pts  median "
                              f"{r['median_us']:9.1f} us")


def run(repeats: int, quick: bool = False, progress: bool = True) -> dict:
    """Measure every row; returns the report (machine, settings, problem, rows)."""
    warnings.simplefilter("ignore")
    os.environ.setdefault("MUJOCO_GL", "egl")
    info = machine()
    t0 = time.perf_counter()
    suite = Suite(repeats, quick)
    suite.run(progress)
    P = suite.problem
    return {
        "machine": info,
        "load_average_end": _load(),
        "duration_s": round(time.perf_counter() - t0, 1),
        "repeats": repeats,
        "quick": quick,
        "problem": {
            "robot": "panda (7 dof), joint 7 0.5 rad from the goal",
            "points": 4,
            "limits": ["JointPositionLimit", "JointVelocityLimit", "FieldOfViewLimit(margin=20 px)"],
            "extra": ["JointAccelerationLimit(a_max=Panda datasheet)", "PostureObjective()"],
            "gain": GAIN, "dt": DT, "damping": 1e-6,
            "variables": P.nx, "rows": int(P.G.shape[0]), "equalities": int(P.A.shape[0]),
            "loop": {"scenario": LOOP_SCENARIO, "mode": "geometric", "steps": suite.loop_steps,
                     "runs": suite.loop_runs, "image_steps": suite.image_steps,
                     "replay_cycles": suite.replay_cycles},
        },
        "results": suite.rows,
    }


# -- output ---------------------------------------------------------------------------------


def _find(rows, case, solver=None, points=None):
    for r in rows:
        if r["case"] == case and (solver is None or r["solver"] == solver) and (
                points is None or r["points"] == points):
            return r
    return None


def markdown(report: dict) -> str:
    """The report as Markdown tables."""
    m, rows = report["machine"], report["results"]
    lines = [
        "# One control step of the QP law (one assembly path) beside the classic law",
        "",
        f"- date: {m['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores; load average "
        f"{m['load_average']} at start, {report['load_average_end']} at end; run {report['duration_s']} s",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- {report['repeats']} timed calls per row{' (quick run)' if report['quick'] else ''}; a tenth "
        "for clarabel and highs, fewer where a row's time budget cuts them (column `calls`); times in "
        "microseconds; shifted geomean: shift 10 us",
        "- problem: Panda 7 dof, joint 7 0.5 rad from the goal, image points 0.5 m ahead; DAQP unless "
        "stated; limits: joint position dampers, joint velocity box, field of view (20 px margin)",
        "",
        "## Step",
        "",
        "| case | solver | points | calls | median [us] | shifted geomean [us] | p90 [us] | status |",
        "|---|---|---:|---:|---:|---:|---:|---|",
    ]
    for r in rows:
        if r["section"] == "step":
            lines.append(f"| {r['case']} | {r['solver']} | {r['points']} | {r['calls']} | {r['median_us']:.1f} "
                         f"| {r['shifted_geomean_us']:.1f} | {r['p90_us']:.1f} | {r.get('status', '-')} |")
    extra = _find(rows, "QP step, 4 points, 4 limits + posture")
    if extra:
        lines += ["", f"Adding the posture objective and the joint acceleration limit: "
                      f"{extra['ratio_to_3_limits']:.2f}x the 3-limit step (medians)."]
    lines += ["", "## Scaling with the number of points (median [us]; `scaling.png`)", "",
              "| points | QP step (DAQP) | p90 | classic law step | p90 | QP / classic |",
              "|---:|---:|---:|---:|---:|---:|"]
    for n in SCALING_POINTS:
        qp, cl = _find(rows, "scaling: QP step", points=n), _find(rows, "scaling: classic law step", points=n)
        if qp and cl:
            lines.append(f"| {n} | {qp['median_us']:.1f} | {qp['p90_us']:.1f} | {cl['median_us']:.1f} | "
                         f"{cl['p90_us']:.1f} | {qp['median_us'] / cl['median_us']:.2f} |")
    lines += ["", "## Solvers (4 points, 3 limits)", "",
              "`QP step` rows: feature update + `QPLaw.step`; `solve only` rows: the DAQP step's recorded "
              "problem, through the adapter or as `problem.one_sided()` + `qpsolvers.solve_qp` (same options); "
              "`max diff` = max abs(q_dot - q_dot_daqp) [rad/s]. The four rows of a solver alternate.", "",
              "| case | solver | calls | median [us] | shifted geomean [us] | p90 [us] | status | max diff |",
              "|---|---|---:|---:|---:|---:|---|---:|"]
    for r in rows:
        if r["section"] == "solvers":
            lines.append(f"| {r['case']} | {r['solver']} | {r['calls']} | {r['median_us']:.1f} | "
                         f"{r['shifted_geomean_us']:.1f} | {r['p90_us']:.1f} | {r['status']} | "
                         f"{r['max_diff_vs_daqp']:.1e} |")
    micro = _find(rows, "micro: recorded solve + build")
    loop = report["problem"]["loop"]
    lines += ["", f"## In the loop ({loop['scenario']}, geometric, {loop['steps']} steps x {loop['runs']} "
                  "runs) vs outside", "",
              "`recorded` = the step's `solve_time + build_time` (what the loop records); `call` rows: wall "
              "time of the whole controller call. Ratio: median / the micro-benchmark's recorded median.",
              "", "| case | calls | median [us] | p90 [us] | recorded median [us] | ratio | notes |",
              "|---|---:|---:|---:|---:|---:|---|"]
    for r in rows:
        if r["section"] != "in-loop":
            continue
        recorded = r.get("recorded_median_us", r["median_us"])
        notes = []
        if "build_median_us" in r:
            notes.append(f"build {r['build_median_us']:.1f} + solve {r['solve_median_us']:.1f}")
        if r.get("run_medians_us"):
            notes.append("runs' medians " + ", ".join(f"{x:.0f}" for x in r["run_medians_us"]))
        if r.get("between_calls_median_us") is not None:
            notes.append(f"loop work between calls {r['between_calls_median_us']:.0f}, of which sensor read "
                         f"{r['sensor_read_median_us']:.0f}")
        ratio = f"{recorded / micro['median_us']:.2f}" if micro else ""
        lines.append(f"| {r['case']} | {r['calls']} | {r['median_us']:.1f} | {r['p90_us']:.1f} | "
                     f"{recorded:.1f} | {ratio} | {'; '.join(notes)} |")
    return "\n".join(lines) + "\n"


def plot_scaling(report: dict, path: Path) -> Path:
    """Log-log plot of the step time vs the number of points (QP step and classic law, median and p90)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    rows = report["results"]
    fig, ax = plt.subplots(figsize=(6.4, 4.4))
    for case, label, style in (("scaling: QP step", "QP step (DAQP, 3 limits)", "o-"),
                               ("scaling: classic law step", "classic law step", "s--")):
        pts = [r for r in rows if r["case"] == case]
        n = [r["points"] for r in pts]
        med = [r["median_us"] for r in pts]
        p90 = [r["p90_us"] for r in pts]
        line, = ax.loglog(n, med, style, label=f"{label}, median")
        ax.fill_between(n, med, p90, color=line.get_color(), alpha=0.15, label=f"{label}, median to p90")
    ax.set_xlabel("image points (QP: 2 field-of-view rows each)")
    ax.set_ylabel("step time [us] (feature update + law)")
    ax.set_xticks(SCALING_POINTS, [str(n) for n in SCALING_POINTS])
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.ScalarFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    m = report["machine"]
    ax.set_title(f"Panda 7 dof, {m['date'][:10]}, {m['cpu'][:40]}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args: argparse.Namespace) -> int:
    """Run the benchmark, print the tables, write ``step.json``, ``step.md`` and ``scaling.png`` into
    ``args.out``. ``args.quick`` (optional): a run under about a minute (at most 50 calls per row,
    shorter loops)."""
    quick = bool(getattr(args, "quick", False))
    repeats = int(getattr(args, "repeats", 2000) or 2000)
    if quick:
        repeats = min(repeats, 50)
    out = Path(getattr(args, "out", None) or "benchmarks/results")
    if out.suffix == ".json":  # the contract's --out FILE.json: the other files go beside it
        out = out.parent
    report = run(repeats, quick, progress=bool(getattr(args, "progress", True)))
    out.mkdir(parents=True, exist_ok=True)
    (out / "step.json").write_text(json.dumps(report, indent=2) + "\n")
    md = markdown(report)
    (out / "step.md").write_text(md)
    plot_scaling(report, out / "scaling.png")
    print(md)
    print(f"wrote {out / 'step.json'}, {out / 'step.md'}, {out / 'scaling.png'}")
    return 0
