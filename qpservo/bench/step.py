"""``qpservo bench``: time the QP law's step (the one assembly path) beside the classic law, in one run.

Sections (every time in microseconds: median, p90 and shifted geometric mean, qpbenchmark's summary
with a 10 us shift, :func:`~qpservo.bench.common.shifted_geomean`; the machine, versions, load and
date recorded with them):

``step``
    ``classic law step`` (feature update + ``ClassicLaw.joint_velocity(task, cVe, eJe(q))``),
    ``QP step, 4 points, 3 limits`` (feature update + ``QPLaw.step``, DAQP; joint position dampers,
    joint velocity box, field of view with a 20 px margin), the same with a ``PostureObjective`` and a
    ``JointAccelerationLimit`` (``QP step, 4 points, 4 limits + posture``), the 3-limit step with the
    camera Jacobian given (``QP step, 4 points, 3 limits, camera Jacobian given``: like for like with
    ViSP's step, which is given eJe; :class:`GivenJacobian`), ``QP step, 1024 points,
    3 limits`` (a 32 x 32 grid, 2048 field-of-view rows; in its own rounds alternated with ViSP's step,
    which its target ratio divides by) and ``feature update only``.
``in-loop``
    the QP law inside a short MuJoCo closed loop (``panda_ibvs``, ``mode="geometric"``, no video): the
    recorded ``solve_time + build_time`` per step beside the micro-benchmark's same quantity (blocks of
    it alternated with the loop's runs), then the
    probes of the gap (first controller call after the physics vs the same call again at once, the
    loop's states replayed outside the loop with or without other work between the calls, image mode,
    fresh processes with the default and with one OpenBLAS thread). ``benchmarks/README.md`` reads them.

The growth with the number of points and of joints is the ``scaling`` suite's
(:mod:`qpservo.bench.scaling`), every solver's step the ``solvers`` suite's
(:mod:`qpservo.bench.solvers`); both build their problems with this module's :func:`scene`,
:func:`qp_law`, :func:`qp_step_fn` and :func:`classic_step_fn`.

Rows compared with each other (the 4-point steps, the loop and the micro-benchmark) are measured in
alternating blocks, so that a drift of the machine hits them alike. Benchmarks report; they are not
timed tests. The JSON follows the suites' contract (:func:`qpservo.bench.common.report`: ``suite``,
``machine``, ``date``, ``seed``, ``trials``, ``rows``) with the problem's description beside the rows.
``--repeats``: timed calls per row (default 2000, ``--quick`` at most 50); ``--seed``: the random
order of the replays' kinds (:func:`probe_loop`); the suite has no trials (``trials`` is ``null``)
and refuses ``--trials``.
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

import numpy as np

from .common import _load, output_path, report, summary, write_outputs
from .visp import interleaved_with_visp, visp_unavailable_reason

#: Franka Panda joint acceleration limits [rad/s^2] (datasheet) for the acceleration-limit row.
PANDA_A_MAX = (15.0, 7.5, 10.0, 12.5, 15.0, 20.0, 20.0)
LOOP_SCENARIO = "panda_ibvs"
VISP_CASE = "ViSP C++ law step (vpServo)"
#: The 4-point QP step given the camera Jacobian, as ViSP's step is given eJe (:class:`GivenJacobian`).
GIVEN_CASE = "QP step, 4 points, 3 limits, camera Jacobian given"
#: The speed targets as multiples of ViSP's C++ step measured in the same run (ViSP took 8 us where
#: the targets were set: 4-point QP step 25 us, classic step 40 us, 1024-point QP step 150 us), and
#: the posture + acceleration-limit step as a multiple of the 3-limit step.
TARGETS = {"QP step, 4 points, 3 limits": 25 / 8, "classic law step": 40 / 8,
           "QP step, 1024 points, 3 limits": 150 / 8}
EXTRA_TARGET = 1.5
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


#: Start offset from the home pose [rad] per robot: the Panda turned 0.5 rad about the optical axis
#: (joint 7), the UR5e the same on its last wrist joint, the pan-tilt unit 0.1 / 0.05 rad off.
START_OFFSETS = {"panda": (0, 0, 0, 0, 0, 0, 0.5), "ur5e": (0, 0, 0, 0, 0, 0.5), "pan_tilt": (0.1, 0.05)}


def scene(points: int = 4, robot: str = "panda"):
    """``robot`` (a model name of :data:`START_OFFSETS`) at its start offset from the goal (home) and
    ``points`` points 0.5 m ahead of the goal camera (4: the square's corners 0.2 m apart; else a
    square grid over the same square).

    Returns ``(robot, camera, q, cP, desired)``: q (n,) [rad], cP (N, 3) [m] the points in the camera
    at q (the step's "measurement"), desired the :class:`~qpservo.features.points.ImagePoint` at the
    goal.
    """
    import qpservo as qs
    from qpservo.features.projection import transform_points
    from qpservo.robot import Robot
    from qpservo.spatial import inverse

    model = Robot.from_mjcf(qs.models.path(robot), camera_frame="camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    cP_goal = grid_points(points)
    wP = transform_points(model.fMc(model.q_home), cP_goal)
    q = model.q_home + np.asarray(START_OFFSETS[robot], dtype=float)
    cP = transform_points(inverse(model.fMc(q)), wP)  # the "measurement" of this step
    return model, camera, q, cP, qs.ImagePoint.from_points(cP_goal)


def three_limits(robot, camera, field_of_view: bool = True) -> list:
    """Joint position dampers, joint velocity box, field of view with a 20 px margin (omitted with
    ``field_of_view=False``)."""
    from ..qp import FieldOfViewLimit, JointPositionLimit, JointVelocityLimit

    limits = [JointPositionLimit(robot), JointVelocityLimit(robot)]
    return limits + [FieldOfViewLimit(camera, margin=20.0)] if field_of_view else limits


def qp_law(robot, camera, solver: str = "daqp", extra: bool = False, field_of_view: bool = True):
    """``QPLaw(gain=GAIN, dt=DT)`` with :func:`three_limits`; ``extra`` adds a ``PostureObjective`` and
    the Panda's ``JointAccelerationLimit``."""
    from ..laws.qp import QPLaw
    from ..qp import JointAccelerationLimit, PostureObjective

    limits = three_limits(robot, camera, field_of_view)
    objectives = []
    if extra:
        limits.append(JointAccelerationLimit(a_max=np.array(PANDA_A_MAX)))
        objectives.append(PostureObjective())
    return QPLaw(gain=GAIN, dt=DT, solver=solver, limits=limits, objectives=objectives)


def qp_step_fn(law, task, robot, q, cP):
    """One timed QP control step: the feature update from the points cP (N, 3) [m], then
    ``law.step(task, robot, q)`` (returns the :class:`~qpservo.qp.result.QPStep`)."""
    from ..features.points import ImagePoint

    def step():
        task.update(0, ImagePoint.from_points(cP))
        return law.step(task, robot, q)

    return step


class GivenJacobian:
    """``robot`` with its camera Jacobian ``J_c`` (6, n) [m/s, rad/s per rad/s] at ``q`` (n,) [rad]
    computed once and handed back by ``camera_jacobian`` whatever q it is given, as ViSP's timed step
    is given ``eJe`` (``set_eJe``): the like-for-like row of the step suite (one fixed state). The
    other attributes the law and the limits read are the robot's."""

    def __init__(self, robot, q):
        self.robot = robot
        self.nq, self.q_min, self.q_max, self.v_max = robot.nq, robot.q_min, robot.q_max, robot.v_max
        self.camera_fixed, self.camera_frame, self.joint_names = robot.camera_fixed, robot.camera_frame, robot.joint_names
        self._Jc = robot.camera_jacobian(q)
        self._Jc.flags.writeable = False

    def camera_jacobian(self, q):
        return self._Jc


def classic_step_fn(classic, task, robot, q, cP):
    """One timed classic control step: the feature update, then
    ``classic.joint_velocity(task, robot.cVe, robot.eJe(q))`` (Chaumette 2014, eq. 8; returns q_dot)."""
    from ..features.points import ImagePoint

    def step():
        task.update(0, ImagePoint.from_points(cP))
        return classic.joint_velocity(task, robot.cVe, robot.eJe(q))

    return step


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

    def __init__(self, repeats: int, quick: bool = False, seed: int = 0):
        import qpservo as qs

        from ..laws.classic import ClassicLaw

        self.repeats, self.quick, self.seed = repeats, quick, seed
        self.loop_steps = 100 if quick else 300
        self.loop_runs = 1 if quick else 5
        self.image_steps = 20 if quick else 100
        self.replay_cycles = 1 if quick else 3
        self.rows: list[dict] = []
        self.visp_reason: str | None = None  # why ViSP's row is missing (None: measured)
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
        return qp_law(self.robot, self.camera, solver, extra)

    def qp_step(self, law, task=None, cP=None):
        return qp_step_fn(law, self.task if task is None else task, self.robot, self.q,
                          self.cP if cP is None else cP)

    def classic_step(self, task=None, cP=None):
        return classic_step_fn(self.classic, self.task if task is None else task, self.robot, self.q,
                               self.cP if cP is None else cP)

    def diff(self, q_dot) -> float:
        return float(np.max(np.abs(np.asarray(q_dot)[: self.problem.nv] - self.reference.q_dot)))

    def add(self, section, case, solver, times, points=4, **extra) -> dict:
        row = {"section": section, "case": case, "solver": solver, "points": points, **summary(times),
               **extra}
        self.rows.append(row)
        return row

    # the plan
    def plan(self) -> list[tuple[str, object]]:
        jobs = [("4-point steps", self.rows_step), ("QP step, 1024 points", self.row_1024)]
        jobs += [("in-loop vs micro, recorded", self.rows_loop), ("in-loop probes and replays", self.rows_probe),
                 ("in-loop, image mode", self.row_image), ("in-loop, fresh processes", self.rows_processes)]
        return jobs

    # step: the four 4-point rows measured in interleaved blocks (a drift of the machine hits all alike)
    def rows_step(self):
        extra_law = self.qp_law("daqp", extra=True)
        task, cP, ImagePoint = self.task, self.cP, self.qs.ImagePoint
        given = qp_step_fn(self.qp_law("daqp"), self.task, GivenJacobian(self.robot, self.q), self.q, cP)
        fns = {"classic": self.classic_step(), "qp": self.qp_step(self.law), "extra": self.qp_step(extra_law),
               "given": given, "features": lambda: task.update(0, ImagePoint.from_points(cP))}
        t, visp = interleaved_with_visp(fns, self.repeats, rounds=5, quick=self.quick)
        self.visp_reason = visp_unavailable_reason()
        if visp is not None:
            self.add("step", VISP_CASE, "-", visp["times_us"], visp_version=visp["visp_version"],
                     lapack=visp["lapack"], pinv_median_us=visp["pinv_median_us"],
                     by_hand_median_us=visp["by_hand_median_us"], max_diff_vs_classic=visp["max_diff_vs_classic"])
        self.add("step", "classic law step", "-", t["classic"], max_diff_vs_daqp=self.diff(fns["classic"]()))
        self.add("step", "QP step, 4 points, 3 limits", "daqp", t["qp"], status=fns["qp"]().status,
                 rows=int(self.problem.G.shape[0]))
        self.add("step", "QP step, 4 points, 4 limits + posture", "daqp", t["extra"], status=fns["extra"]().status,
                 ratio_to_3_limits=float(np.median(t["extra"]) / np.median(t["qp"])))
        self.add("step", GIVEN_CASE, "daqp", t["given"], status=given().status, max_diff_vs_daqp=self.diff(given().q_dot))
        self.add("step", "feature update only", "-", t["features"])

    def _grid(self, points):
        robot, camera, q, cP, desired = scene(points)
        task = self.qs.VisualTask()
        task.add(self.qs.ImagePoint.from_points(cP), desired)
        return task, cP

    def row_1024(self):
        """The 1024-point step in rounds alternated with ViSP's step, as the 4-point rows: its target
        ratio divides by the ViSP median of these rounds (``visp_median_us``), not by one measured
        minutes apart (the machine's speed drifts by up to 2x)."""
        task, cP = self._grid(1024)
        law = self.qp_law("daqp")
        step = self.qp_step(law, task, cP)
        s = step()
        t, visp = interleaved_with_visp({"1024": step}, self.repeats, rounds=5, quick=self.quick)
        extra = {} if visp is None else {"visp_median_us": float(np.median(visp["times_us"]))}
        self.add("step", "QP step, 1024 points, 3 limits", "daqp", t["1024"], points=1024, status=s.status,
                 rows=int(s.problem.G.shape[0]), **extra)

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
        recorded ``solve_time + build_time``), so that both share the machine's state. A first short
        loop, untimed, composes the loop's layout (and waits for its compile: a loop measured right
        after a change of the sources would otherwise fill term by term for its first steps)."""
        from ..qp import composed

        if composed.COMPOSE_AFTER is not None:
            loop_recorded_times(composed.COMPOSE_AFTER + 1)
            composed.wait_for_compiles()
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
        p = probe_loop(self.loop_steps, self.replay_cycles, seed=self.seed)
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


def run(repeats: int, quick: bool = False, progress: bool = True, seed: int = 0) -> dict:
    """Measure every row; returns the report (the suites' contract, with the problem and settings).
    ``seed``: the random order of the replays' kinds at each state (:func:`probe_loop`), the suite's
    one random draw."""
    warnings.simplefilter("ignore")
    os.environ.setdefault("MUJOCO_GL", "egl")
    t0, load_start = time.perf_counter(), _load()
    suite = Suite(repeats, quick, seed)
    suite.run(progress)
    P = suite.problem
    problem = {
        "robot": "panda (7 dof), joint 7 0.5 rad from the goal",
        "points": 4,
        "limits": ["JointPositionLimit", "JointVelocityLimit", "FieldOfViewLimit(margin=20 px)"],
        "extra": ["JointAccelerationLimit(a_max=Panda datasheet)", "PostureObjective()"],
        "gain": GAIN, "dt": DT, "damping": 1e-6,
        "variables": P.nx, "rows": int(P.G.shape[0]), "equalities": int(P.A.shape[0]),
        "loop": {"scenario": LOOP_SCENARIO, "mode": "geometric", "steps": suite.loop_steps,
                 "runs": suite.loop_runs, "image_steps": suite.image_steps,
                 "replay_cycles": suite.replay_cycles},
    }
    return report("step", suite.rows, seed, None, load_average_start=load_start, load_average_end=_load(),
                  duration_s=round(time.perf_counter() - t0, 1), repeats=repeats, quick=quick,
                  problem=problem, visp_unavailable=suite.visp_reason)


# -- output ---------------------------------------------------------------------------------


def _find(rows, case, solver=None, points=None):
    for r in rows:
        if r["case"] == case and (solver is None or r["solver"] == solver) and (
                points is None or r["points"] == points):
            return r
    return None


def targets_table(rows, visp_unavailable: str | None) -> list[str]:
    """Markdown lines: each row of :data:`TARGETS` against ViSP's step of the same run."""
    visp = _find(rows, VISP_CASE)
    if visp is None:
        return ["", f"ViSP's C++ step was not measured ({visp_unavailable}): no target ratios."]
    lines = ["", f"## Targets (ViSP {visp.get('visp_version', '')} C++ step in this run: "
                 f"{visp['median_us']:.1f} us median beside the 4-point rows)", "",
             "| case | median [us] | ViSP beside it [us] | / ViSP | target / ViSP | met |",
             "|---|---:|---:|---:|---:|---|"]
    for case, target in TARGETS.items():
        r = _find(rows, case)
        if r is not None:
            beside = r.get("visp_median_us", visp["median_us"])  # the ViSP rounds alternated with this row
            ratio = r["median_us"] / beside
            lines.append(f"| {case} | {r['median_us']:.1f} | {beside:.1f} | {ratio:.2f} | {target:.2f} | "
                         f"{'yes' if ratio <= target else 'no'} |")
    given = _find(rows, GIVEN_CASE)
    if given is not None:
        lines.append(f"| {GIVEN_CASE} (like for like: ViSP's step is given eJe) | {given['median_us']:.1f} | "
                     f"{visp['median_us']:.1f} | {given['median_us'] / visp['median_us']:.2f} | - | - |")
    extra = _find(rows, "QP step, 4 points, 4 limits + posture")
    if extra:
        ratio = extra["ratio_to_3_limits"]
        lines.append(f"| posture + acceleration limit / 3-limit step | {extra['median_us']:.1f} | - | "
                     f"{ratio:.2f} (of the 3-limit step) | {EXTRA_TARGET:.2f} | {'yes' if ratio <= EXTRA_TARGET else 'no'} |")
    return lines


def markdown(report: dict) -> str:
    """The report as Markdown tables."""
    m, rows = report["machine"], report["rows"]
    lines = [
        "# One control step of the QP law (one assembly path) beside the classic law",
        "",
        f"- date: {m['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores; load average "
        f"{report['load_average_start']} at start, {report['load_average_end']} at end; run {report['duration_s']} s",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- {report['repeats']} timed calls per row{' (quick run)' if report['quick'] else ''}; "
        "fewer where a row's time budget cuts them (column `calls`); times in "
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
    lines += targets_table(rows, report.get("visp_unavailable"))
    lines += ["", "The growth with points and joints: `scaling.md`; every solver: `solvers.md`."]
    micro = _find(rows, "micro: recorded solve + build")
    loop = report["problem"]["loop"]
    lines += ["", f"## In the loop ({loop['scenario']}, geometric, {loop['steps']} steps x {loop['runs']} "
                  "runs) vs outside", "",
              "`recorded` = the step's `solve_time + build_time` (what the loop records); `call` rows: wall "
              "time of the whole controller call. Ratio: the row's recorded median / the micro-benchmark's "
              "recorded median (what the law records, compared like for like).",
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


def main(args: argparse.Namespace) -> int:
    """Run the suite, print the tables, write ``step.json`` and ``step.md`` (``args.out``: a JSON file,
    the Markdown beside it, or a folder). ``args.quick`` (optional): a run under about a minute (at
    most 50 calls per row, shorter loops); ``args.repeats``: timed calls per row (default 2000);
    ``args.seed``: the replays' random order. ``args.trials`` is refused (the suite has no trials: its
    count is ``--repeats``; the JSON's ``trials`` is ``null``)."""
    out = output_path(args, "step")  # checked before the run
    from ..errors import InvalidValueError
    from .common import int_option

    if getattr(args, "trials", None) is not None:
        raise InvalidValueError(f"qpservo bench step takes no --trials (got {args.trials!r}): its timed calls "
                                "per row are --repeats (default 2000, --quick at most 50)")
    quick = bool(getattr(args, "quick", False))
    repeats = int_option(args, "repeats", 2000)
    if quick:
        repeats = min(repeats, 50)
    data = run(repeats, quick, progress=bool(getattr(args, "progress", True)),
               seed=int_option(args, "seed", 0, minimum=0))
    return write_outputs(data, out, markdown(data))
