"""``qpservo bench``: time one full control step (features, interaction matrix, Jacobian, QP build, solve)
for 4 image points on the 7-dof Panda with joint position, joint velocity and field-of-view limits.

Rows: the classic law; ``QPLaw.step`` on its automatic fast path (DAQP, preallocated
:class:`~qpservo.qp.fast.PointServoQP`), the fast kernel alone and the feature update alone; the generic
``QPLaw.step`` (``fast_path=False``) for every installed solver (direct adapters) and through the
qpsolvers path; and the solve alone (our adapter vs ``qpsolvers.solve_qp``) on the same QP. Medians and shifted
geometric means (shift 10 us, as qpbenchmark) in microseconds, written as JSON and Markdown with the
machine, versions and date. Benchmarks report; they are not timed tests.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import platform
import time
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np

FAST_SOLVERS = ("daqp", "quadprog", "proxqp", "piqp", "osqp")
PACKAGES = ("numpy", "numba", "pin", "qpsolvers", "daqp", "proxsuite", "osqp", "clarabel", "piqp", "highspy", "quadprog")


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def machine() -> dict:
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "load_average": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "python": platform.python_version(),
        "packages": versions,
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def timings(fn, repeats: int, warmup: int = 50) -> np.ndarray:
    """Per-call wall times [us] of ``fn()`` (after ``warmup`` untimed calls)."""
    for _ in range(warmup):
        fn()
    out = np.empty(repeats)
    clock = time.perf_counter_ns
    for i in range(repeats):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out * 1e-3


def summary(t: np.ndarray, shift: float = 10.0) -> dict:
    return {
        "median_us": float(np.median(t)),
        "shifted_geomean_us": float(np.exp(np.mean(np.log(t + shift))) - shift),
        "p90_us": float(np.percentile(t, 90)),
        "min_us": float(np.min(t)),
    }


def scene():
    """Panda at a pose 0.5 rad (joint 7) from the goal, 4 points 0.5 m ahead, and the three limits."""
    import qpservo as qs
    from qpservo.features.projection import transform_points
    from qpservo.robot import Robot
    from qpservo.spatial import inverse

    robot = Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
    a, Z = 0.1, 0.5
    cP_goal = np.array([[-a, -a, Z], [a, -a, Z], [a, a, Z], [-a, a, Z]])
    wP = transform_points(robot.fMc(robot.q_home), cP_goal)
    q = robot.q_home.copy()
    q[6] += 0.5
    cP = transform_points(inverse(robot.fMc(q)), wP)  # the "measurement" of this step
    return robot, camera, q, cP, qs.ImagePoint.from_points(cP_goal)


def run(repeats: int) -> dict:
    import qpsolvers

    from .features.points import ImagePoint
    from .laws.classic import ClassicLaw
    from .laws.qp import QPLaw
    from .qp import (
        FieldOfViewLimit,
        JointPositionLimit,
        JointVelocityLimit,
        available_solvers,
        make_solver,
    )
    from .task import VisualTask

    warnings.simplefilter("ignore")
    robot, camera, q, cP, desired = scene()
    task = VisualTask()
    task.add(ImagePoint.from_points(cP), desired)
    rows = []

    def add(kind, solver, t, **extra):
        rows.append({"case": kind, "solver": solver, **summary(t), **extra})
        print(f"{kind:28s} {solver:18s} median {rows[-1]['median_us']:9.1f} us", flush=True)

    classic = ClassicLaw(0.5)

    def classic_step():
        task.update(0, ImagePoint.from_points(cP))
        return classic.joint_velocity(task, np.eye(6), robot.camera_jacobian(q))

    add("classic law step", "-", timings(classic_step, repeats))

    def limits():
        return [JointPositionLimit(robot), JointVelocityLimit(robot), FieldOfViewLimit(camera, margin=20.0)]

    fast = QPLaw(gain=0.5, dt=0.01, solver="daqp", limits=limits())
    if not fast.step(task, robot, q).fast_path:
        raise RuntimeError("the benchmark's QPLaw did not take the fast path: its structure changed")

    def fast_step():
        task.update(0, ImagePoint.from_points(cP))
        return fast.step(task, robot, q).q_dot

    add("QPLaw.step, fast path", "daqp (direct)", timings(fast_step, repeats))
    kernel = fast._kernel
    point = ImagePoint.from_points(cP)
    add("fast path kernel only", "daqp (direct)", timings(lambda: kernel.step(q, point.value, point.Z), repeats))
    add("feature update only", "-", timings(lambda: task.update(0, ImagePoint.from_points(cP)), repeats))

    for name in available_solvers():
        n_rep = repeats if name in FAST_SOLVERS else max(repeats // 10, 20)  # interior point: ms per call
        for label, solver_name in (("QPLaw.step, generic", name), ("QPLaw.step via qpsolvers", f"qpsolvers:{name}")):
            law = QPLaw(gain=0.5, dt=0.01, solver=solver_name, limits=limits(), fast_path=False)

            def qp_step(law=law):
                task.update(0, ImagePoint.from_points(cP))
                return law.step(task, robot, q)

            step = law.step(task, robot, q)
            add(label, solver_name, timings(qp_step, n_rep), status=step.status,
                max_diff_vs_fast=float(np.max(np.abs(step.q_dot - fast_step()))))
        problem = QPLaw(gain=0.5, dt=0.01, solver=name, limits=limits(), fast_path=False).step(task, robot, q).problem
        adapter = make_solver(name)
        add("solve only, adapter", name, timings(lambda a=adapter, p=problem: a.solve(p), n_rep))
        P = problem

        def generic(P=P, name=name):
            return qpsolvers.solve_qp(P.H, P.c, P.G, P.h, lb=P.lb, ub=P.ub, solver=name)

        add("solve only, qpsolvers.solve_qp", name, timings(generic, n_rep))
    return {"machine": machine(), "repeats": repeats, "problem": {
        "robot": "panda (7 dof)", "points": 4, "limits": ["JointPositionLimit", "JointVelocityLimit",
                                                           "FieldOfViewLimit(margin=20 px)"],
        "variables": 7, "inequalities": 16, "bounds": 7}, "results": rows}


def markdown(report: dict) -> str:
    m = report["machine"]
    lines = [
        "# One control step: 4 image points, Panda 7 dof, joint position + velocity + field of view",
        "",
        f"- date: {m['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores "
        f"(load average at start {m['load_average']})",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- {report['repeats']} timed calls per row (1/10 for the slow interior-point backends); times in microseconds",
        "",
        "| case | solver | median [us] | shifted geomean [us] | p90 [us] |",
        "|---|---|---:|---:|---:|",
    ]
    for r in report["results"]:
        lines.append(f"| {r['case']} | {r['solver']} | {r['median_us']:.1f} | {r['shifted_geomean_us']:.1f} | "
                     f"{r['p90_us']:.1f} |")
    return "\n".join(lines) + "\n"


def main(args: argparse.Namespace) -> int:
    """Run the benchmark, print the table, write ``step.json`` and ``step.md`` into ``args.out``."""
    repeats = int(getattr(args, "repeats", 2000))
    out = Path(getattr(args, "out", "benchmarks/results"))
    report = run(repeats)
    out.mkdir(parents=True, exist_ok=True)
    (out / "step.json").write_text(json.dumps(report, indent=2) + "\n")
    md = markdown(report)
    (out / "step.md").write_text(md)
    print(md)
    return 0
