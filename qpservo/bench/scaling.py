r"""``qpservo bench scaling``: how one control step grows with the image points and with the joints.

Two sweeps, each measured in one :func:`~qpservo.bench.common.interleaved` call (every row of a sweep
alternates with the others in blocks, so that a drift of the shared machine hits them alike):

``points``
    The Panda (7 dof) with N = 4, 16, 64, 256, 1024 image points (square grids 0.5 m ahead,
    :func:`~qpservo.bench.step.scene`), three laws per N: ``classic`` (feature update +
    ``ClassicLaw.joint_velocity``, Chaumette 2014, eq. 8: the SVD of the (2N, 7) Jacobian), ``qp, joint
    limits`` (feature update + ``QPLaw.step`` with the joint position dampers and the joint velocity
    box only) and ``qp`` (the same plus the field-of-view limit: its 2N two-sided visibility rows
    ``u_min + margin <= u + dt px L_x J q_dot <= u_max - margin``, one per coordinate of every point).
``dof``
    4 points on the pan-tilt unit (2 dof), the UR5e (6) and the Panda (7), ``classic`` and ``qp``.

The growth of the cost is fitted on the medians of the ``points`` sweep (:func:`fit_growth`): the
exponent :math:`\alpha` of :math:`t \approx c N^\alpha` (least squares in log-log, over all N and over
N >= 64 where the fixed cost matters less) and the line :math:`t \approx t_0 + b N` (fixed cost
:math:`t_0` [us], cost per point b [us]). ``scaling.md`` states them; ``scaling.png`` plots both sweeps.

``--trials``: timed calls per row (default 2000; ``--quick`` 40 and shorter time budgets), after a
first warm-up of at least :data:`~qpservo.qp.composed.COMPOSE_AFTER` + 1 calls of each row (the
composed step's compile starts and ends there, not in the timed calls:
:func:`~qpservo.bench.common.warm_up`). Times are per call in microseconds (median, p90, p99, max,
shifted geometric mean with a 10 us shift). A sweep whose process fails raises
:class:`SweepFailedError` with the end of its standard error. Each
sweep runs in a fresh Python process with one BLAS thread (``OPENBLAS_NUM_THREADS=1``,
:data:`BLAS_ENV`), as a control loop that shares its cores should run: with the default two threads on
a loaded two-core machine the classic law's SVD of the 2048 x 7 Jacobian took 0.1 s instead of 0.2 ms
(``benchmarks/README.md``). The sweeps run one after the other (``--workers`` and ``--scheduler`` do
not apply: parallel timing on two cores would measure the neighbours). Benchmarks report; they are
not timed tests.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
import warnings
from pathlib import Path

import numpy as np

from ..errors import QpServoError
from .common import (
    _load,
    int_option,
    interleaved,
    markdown_table,
    output_path,
    report,
    summary,
    write_outputs,
)
from .step import GAIN, classic_step_fn, qp_law, qp_step_fn, scene

POINTS = (4, 16, 64, 256, 1024)
#: (model name, degrees of freedom) of the ``dof`` sweep.
ROBOTS = (("pan_tilt", 2), ("ur5e", 6), ("panda", 7))
#: The laws of the ``points`` sweep (the ``dof`` sweep uses the first and the last).
LAWS = ("classic", "qp, joint limits", "qp")
_COLORS = {"classic": "tab:blue", "qp, joint limits": "tab:orange", "qp": "tab:green"}
DEFAULT_TRIALS, QUICK_TRIALS = 2000, 40
#: The environment of the sweeps' processes: one BLAS / OpenMP thread.
BLAS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


class _Case:
    """One robot and point set: the task, the laws' step functions and the QP's size."""

    def __init__(self, robot_name: str, points: int):
        import qpservo as qs

        from ..laws.classic import ClassicLaw

        self.robot_name, self.points = robot_name, points
        robot, camera, q, cP, desired = scene(points, robot_name)
        self.robot = robot
        self.task = qs.VisualTask()
        self.task.add(qs.ImagePoint.from_points(cP), desired)
        self.fns = {
            "classic": classic_step_fn(ClassicLaw(GAIN), self.task, robot, q, cP),
            "qp, joint limits": qp_step_fn(qp_law(robot, camera, field_of_view=False), self.task, robot, q, cP),
            "qp": qp_step_fn(qp_law(robot, camera), self.task, robot, q, cP),
        }
        self.steps = {law: fn() for law, fn in self.fns.items() if law != "classic"}

    def row(self, axis: str, law: str, times) -> dict:
        step = self.steps.get(law)
        fov = law == "qp"
        return {"axis": axis, "robot": self.robot_name, "dof": int(self.robot.nq), "points": self.points,
                "law": law, "solver": None if step is None else "daqp",
                "visibility_rows": 2 * self.points if fov else 0,
                "qp_rows": None if step is None else int(step.problem.G.shape[0]),
                "variables": None if step is None else int(step.problem.nx),
                "status": "ok" if step is None else step.status, **summary(times)}


def sweep_points(calls: int, budget_s: float, points=POINTS) -> list[dict]:
    """The ``points`` sweep: every (N, law) row in one interleaved measurement."""
    cases = {n: _Case("panda", n) for n in points}
    fns = {(n, law): cases[n].fns[law] for n in points for law in LAWS}
    t = interleaved(fns, calls, warmup=10, budget_s=budget_s)
    return [cases[n].row("points", law, t[(n, law)]) for n in points for law in LAWS]


def sweep_dof(calls: int, budget_s: float, robots=ROBOTS) -> list[dict]:
    """The ``dof`` sweep: 4 points, classic and QP on every robot, in one interleaved measurement."""
    cases = {name: _Case(name, 4) for name, _ in robots}
    laws = ("classic", "qp")
    fns = {(name, law): cases[name].fns[law] for name, _ in robots for law in laws}
    t = interleaved(fns, calls, warmup=10, budget_s=budget_s)
    return [cases[name].row("dof", law, t[(name, law)]) for name, _ in robots for law in laws]


def fit_growth(points, times_us) -> dict:
    r"""The growth of the step time t [us] with the number of points N.

    Returns ``{"exponent", "exponent_from_64", "fixed_us", "per_point_us"}``: the slope of
    :math:`\log t` against :math:`\log N` (least squares) over all N and over N >= 64 (``None`` with
    fewer than two such N), and the least-squares line :math:`t = t_0 + b N` (:math:`t_0` the fixed
    cost [us], b the cost per point [us]).
    """
    n, t = np.asarray(points, dtype=float), np.asarray(times_us, dtype=float)
    exponent = float(np.polyfit(np.log(n), np.log(t), 1)[0])
    big = n >= 64
    exponent_64 = float(np.polyfit(np.log(n[big]), np.log(t[big]), 1)[0]) if big.sum() >= 2 else None
    per_point, fixed = np.polyfit(n, t, 1)
    return {"exponent": exponent, "exponent_from_64": exponent_64, "fixed_us": float(fixed),
            "per_point_us": float(per_point)}


def fits(rows: list[dict]) -> dict:
    """:func:`fit_growth` of each law's medians in the ``points`` sweep."""
    out = {}
    for law in LAWS:
        pts = sorted((r["points"], r["median_us"]) for r in rows if r["axis"] == "points" and r["law"] == law)
        if len(pts) >= 2:
            out[law] = fit_growth(*zip(*pts))
    return out


SWEEPS = {"points": sweep_points, "dof": sweep_dof}


def _sweep_child() -> None:  # pragma: no cover - run in a subprocess by run_sweep
    warnings.simplefilter("ignore")
    name, calls, budget = sys.argv[1], int(sys.argv[2]), float(sys.argv[3])
    print(json.dumps(SWEEPS[name](calls, budget)))


class SweepFailedError(QpServoError, RuntimeError):
    """A sweep's process failed: it exited with an error, timed out or printed no rows (the message
    holds the tail of its standard error)."""


#: Lines of a failed sweep's standard error its :class:`SweepFailedError` quotes.
STDERR_TAIL_LINES = 15
SWEEP_TIMEOUT_S = 1800.0


def _tail(text: str | bytes | None) -> str:
    if isinstance(text, bytes):
        text = text.decode(errors="replace")
    lines = (text or "").strip().splitlines()[-STDERR_TAIL_LINES:]
    return "\n".join(lines) if lines else "(nothing on its standard error)"


def run_sweep(name: str, calls: int, budget_s: float, env: dict | None = None) -> list[dict]:
    """Sweep ``name`` (``"points"`` or ``"dof"``) in a fresh Python process whose environment is this
    one's updated with ``env`` (default :data:`BLAS_ENV`); returns its rows.

    Raises:
        SweepFailedError: the process exited with an error, took over :data:`SWEEP_TIMEOUT_S` or
            printed no rows; the message quotes the end of its standard error (the child's traceback).
    """
    child_env = {**os.environ, **(BLAS_ENV if env is None else env)}
    child_env.setdefault("MUJOCO_GL", "egl")
    code = "from qpservo.bench.scaling import _sweep_child; _sweep_child()"
    try:
        out = subprocess.run([sys.executable, "-c", code, name, str(calls), str(budget_s)], env=child_env,
                             capture_output=True, text=True, timeout=SWEEP_TIMEOUT_S)
    except subprocess.TimeoutExpired as exc:
        raise SweepFailedError(f"the scaling sweep {name!r} took over {SWEEP_TIMEOUT_S:.0f} s in its process; "
                               f"its standard error ended with:\n{_tail(exc.stderr)}") from None
    if out.returncode != 0:
        raise SweepFailedError(f"the scaling sweep {name!r} failed in its process (exit status {out.returncode}); "
                               f"its standard error ended with:\n{_tail(out.stderr)}")
    try:
        return json.loads(out.stdout.strip().splitlines()[-1])
    except (IndexError, json.JSONDecodeError):
        raise SweepFailedError(f"the scaling sweep {name!r} printed no rows; its standard error ended "
                               f"with:\n{_tail(out.stderr)}") from None


def run(trials: int, quick: bool = False, progress: bool = True, seed: int = 0) -> dict:
    """Both sweeps, each in its own process (:func:`run_sweep`); returns the report (the suites'
    contract, with the fits)."""
    from tqdm import tqdm

    warnings.simplefilter("ignore")
    t0, load_start = time.perf_counter(), _load()
    rows: list[dict] = []
    budget = 1.0 if quick else 10.0  # seconds of timed calls per sweep (the calls are cut to fit)
    jobs = (("points", 2 * budget), ("dof", budget))
    with tqdm(jobs, desc="qpservo bench scaling", unit="sweep", disable=not progress) as bar:
        for name, seconds in bar:
            bar.set_postfix_str(name)
            rows += run_sweep(name, trials, seconds)
    return report("scaling", rows, seed, trials, quick=quick, fits=fits(rows), blas_env=BLAS_ENV,
                  load_average_start=load_start,
                  load_average_end=_load(), duration_s=round(time.perf_counter() - t0, 1),
                  problem={"gain": GAIN, "limits": ["JointPositionLimit", "JointVelocityLimit",
                                                    "FieldOfViewLimit(margin=20 px)"],
                           "scene": "points 0.5 m ahead of the goal camera, the robot 0.5 rad off about "
                                    "the optical axis (pan-tilt: 0.1 / 0.05 rad)"})


def _find(rows, axis, law, **match):
    for r in rows:
        if r["axis"] == axis and r["law"] == law and all(r[k] == v for k, v in match.items()):
            return r
    return None


def growth_sentence(fit: dict, law: str) -> str:
    """One sentence on a law's growth with the points."""
    big = "" if fit["exponent_from_64"] is None else f" (N^{fit['exponent_from_64']:.2f} from 64 points on)"
    return (f"- `{law}`: t ~ N^{fit['exponent']:.2f} over 4-1024 points{big}; as a line, "
            f"{fit['fixed_us']:.0f} us + {fit['per_point_us']:.3f} us per point.")


def crossover_sentence(rows: list[dict]) -> str:
    """Where the QP step's median is below the classic law's in the ``points`` sweep."""
    cheaper = []
    for n in POINTS:
        qp, classic = _find(rows, "points", "qp", points=n), _find(rows, "points", "classic", points=n)
        if qp and classic and qp["median_us"] < classic["median_us"]:
            cheaper.append(n)
    if not cheaper:
        return "the QP step is the dearer at every count."
    if cheaper == [n for n in POINTS if n >= cheaper[0]]:
        return f"the QP step is the cheaper from {cheaper[0]} points on."
    return "the QP step is the cheaper at " + ", ".join(map(str, cheaper)) + " points."


def markdown(data: dict) -> str:
    """The report as Markdown: the two sweeps and the fitted growth."""
    m, rows = data["machine"], data["rows"]
    fmt = {k: ".1f" for k in ("median_us", "p90_us", "p99_us", "shifted_geomean_us")}
    lines = [
        "# Scaling of one control step with the image points and the joints",
        "",
        f"- date: {data['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores; load average "
        f"{data['load_average_start']} at start, {data['load_average_end']} at end; run {data['duration_s']} s",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- {data['trials']} timed calls per row{' (quick run)' if data['quick'] else ''}, fewer where the "
        "sweep's time budget cuts them (`calls`); every row of a sweep alternates with the others in "
        "blocks; times in microseconds (feature update + law step); shifted geomean: shift 10 us; each "
        "sweep in a fresh process with one BLAS thread (`OPENBLAS_NUM_THREADS=1`)",
        "- `qp`: joint position dampers, joint velocity box and the field of view (2 two-sided rows per "
        "point, 20 px margin), DAQP; `qp, joint limits`: without the field of view; `classic`: "
        "Chaumette 2014, eq. 8 (pseudo-inverse by SVD)",
        "",
        "## Image points (Panda, 7 dof)",
        "",
        markdown_table([r for r in rows if r["axis"] == "points"],
                       ["points", "law", "visibility_rows", "qp_rows", "calls", "median_us", "p90_us", "p99_us",
                        "shifted_geomean_us", "status"], fmt),
        "",
        "Growth of the median with the number of points N (least squares on the medians above):",
        "",
    ]
    for law, fit in data.get("fits", {}).items():
        lines.append(growth_sentence(fit, law))
    qp1024, cl1024 = _find(rows, "points", "qp", points=1024), _find(rows, "points", "classic", points=1024)
    qp4, cl4 = _find(rows, "points", "qp", points=4), _find(rows, "points", "classic", points=4)
    if qp4 and cl4 and qp1024 and cl1024:
        lines += ["", f"QP / classic: {qp4['median_us'] / cl4['median_us']:.2f}x at 4 points, "
                      f"{qp1024['median_us'] / cl1024['median_us']:.2f}x at 1024 points (medians); "
                      + crossover_sentence(rows)]
    lines += ["", "## Joints (4 points)", "",
              markdown_table([r for r in rows if r["axis"] == "dof"],
                             ["robot", "dof", "law", "qp_rows", "calls", "median_us", "p90_us", "p99_us",
                              "shifted_geomean_us", "status"], fmt)]
    return "\n".join(lines) + "\n"


def plot(data: dict, path: Path) -> Path:
    """``scaling.png``: step time vs points (log-log, median and median-to-p90 band, the fitted
    exponents in the legend) and vs degrees of freedom."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.ticker

    rows, fitted = data["rows"], data.get("fits", {})
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(11, 4.4))
    for law, style in zip(LAWS, ("s--", "d:", "o-")):
        pts = sorted((r for r in rows if r["axis"] == "points" and r["law"] == law), key=lambda r: r["points"])
        if not pts:
            continue
        n = [r["points"] for r in pts]
        med, p90 = [r["median_us"] for r in pts], [r["p90_us"] for r in pts]
        label = law + (f" (~N^{fitted[law]['exponent']:.2f})" if law in fitted else "")
        ax.loglog(n, med, style, color=_COLORS[law], label=f"{label}, median")
        ax.fill_between(n, med, p90, color=_COLORS[law], alpha=0.15)
    ax.set_xlabel("image points N (qp: 2N two-sided visibility rows)")
    ax.set_ylabel("step time [us] (feature update + law)")
    ax.set_xticks(POINTS, [str(n) for n in POINTS])
    ax.yaxis.set_major_formatter(matplotlib.ticker.ScalarFormatter())
    ax.yaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8, title="Panda 7 dof; band: median to p90", title_fontsize=8)
    for law, style in (("classic", "s--"), ("qp", "o-")):
        pts = sorted((r for r in rows if r["axis"] == "dof" and r["law"] == law), key=lambda r: r["dof"])
        if pts:
            dof = [r["dof"] for r in pts]
            ax2.plot(dof, [r["median_us"] for r in pts], style, color=_COLORS[law], label=f"{law}, median")
            ax2.fill_between(dof, [r["median_us"] for r in pts], [r["p90_us"] for r in pts], color=_COLORS[law],
                             alpha=0.15)
            for r in pts:
                ax2.annotate(r["robot"], (r["dof"], r["median_us"]), fontsize=7, xytext=(3, 3),
                             textcoords="offset points")
    ax2.set_xlabel("degrees of freedom (4 points)")
    ax2.set_ylabel("step time [us]")
    ax2.set_xticks([d for _, d in ROBOTS])
    ax2.set_ylim(bottom=0)
    ax2.grid(True, alpha=0.3)
    ax2.legend(fontsize=8)
    m = data["machine"]
    fig.suptitle(f"One control step, {m['date'][:10]}, {m['cpu'][:40]}, {m['cores']} cores", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args: argparse.Namespace) -> int:
    """Run both sweeps; write ``args.out`` (JSON), ``scaling.md`` and ``scaling.png`` beside it."""
    out = output_path(args, "scaling")  # checked before the run
    os.environ.setdefault("MUJOCO_GL", "egl")
    quick = bool(getattr(args, "quick", False))
    trials = int_option(args, "trials", QUICK_TRIALS if quick else DEFAULT_TRIALS)
    data = run(trials, quick, progress=bool(getattr(args, "progress", True)),
               seed=int_option(args, "seed", 0, minimum=0))
    return write_outputs(data, out, markdown(data), plot)
