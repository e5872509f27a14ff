r"""``qpservo bench peers``: the same 4-point step in qpservo and in its peers, in one process.

Two pairs, each measured in one :func:`~qpservo.bench.common.interleaved` call (the two rows of a
pair alternate in blocks, so that a drift of the shared machine hits both alike):

``free camera IBVS``
    One iteration of image-based visual servoing of a free-flying camera on 4 points (the square of
    :func:`~qpservo.bench.step.scene`: 0.2 m side, 0.5 m ahead of the goal camera, the camera started
    0.5 rad about its optical axis), exact depths, gain :data:`IBVS_GAIN`: project the points, build
    the interaction matrix, :math:`v = -\lambda L^+ e` (Chaumette 2014, eq. 8), move the camera.
    ``qpservo`` = ``transform_points`` + ``ImagePoint.from_points`` + ``VisualTask.update`` +
    ``ClassicLaw.camera_velocity`` + ``FreeFlyingCamera.apply`` (the exponential map, dt = 1 s), against
    the Machine Vision Toolbox for Python's ``IBVS.step`` (``machinevisiontoolbox``, P. Corke: pixel
    coordinates, ``CentralCamera.visjac_p``, ``numpy.linalg.pinv``, ``SE3.Delta``; no graphics).
    Agreement: the first velocity of both from the same state (MVTB's from its own ``visjac_p`` and
    pseudo-inverse: in pixels with px = py it is the same twist).
``Panda QP step``
    One QP control step of the Panda (7 dof) on the same 4 points: ``qpservo`` = feature update +
    ``QPLaw.step`` (joint position dampers, joint velocity box, field of view 20 px inside, DAQP;
    pinocchio kinematics), against ``mink.solve_ik`` with ``qpservo.mink.ImageFeatureTask`` and
    ``FieldOfViewLimit`` beside mink's ``ConfigurationLimit`` and ``VelocityLimit`` (the same limits,
    gains and damping; ``Configuration.update(q)``: MuJoCo kinematics, inside the timed call).
    Agreement: max |q_dot_mink - q_dot_qpservo| [rad/s] (``tests/test_mink.py`` proves them equal).

A peer that is not installed (``pip install qpservo[peers]``) gets a row whose ``status`` says "not
installed" and whose times are ``null``, never an error. ``--trials``: timed calls per row (default
2000; ``--quick`` 50). Benchmarks report; they are not timed tests.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import time
import warnings
from importlib import metadata
from pathlib import Path

import numpy as np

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
from .step import DT, GAIN, grid_points, scene

#: Gain of the free-camera IBVS pair [1/s] with dt = 1 s, i.e. the fraction of the error removed per
#: iteration (MVTB's ``lmbda`` default).
IBVS_GAIN = 0.08
#: Damping of the Panda pair (QPLaw's ``damping`` = mink's ``damping``) and the dampers' gain [-].
DAMPING, BARRIER_GAIN = 1e-6, 0.5
DEFAULT_TRIALS, QUICK_TRIALS = 2000, 50
#: peer -> (module to import, distribution for its version).
PEERS = {"mvtb": ("machinevisiontoolbox", "machinevision-toolbox-python"), "mink": ("mink", "mink")}


def installed(peer: str) -> bool:
    """Whether the peer's package imports here (found on the path)."""
    return importlib.util.find_spec(PEERS[peer][0]) is not None


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _row(pair: str, implementation: str, package: str, times=None, status: str = "ok", **extra) -> dict:
    row = {"pair": pair, "implementation": implementation, "package": package, "version": _version(package),
           "status": status}
    keys = ("calls", "median_us", "shifted_geomean_us", "p90_us", "p99_us", "min_us", "max_us")
    row.update(summary(times) if times is not None else dict.fromkeys(keys))
    return {**row, **extra}


# -- free-flying camera IBVS -------------------------------------------------------------------------


def free_camera_start():
    """``(wP (4, 3) [m], wMc0 (4, 4), cdP (4, 3) [m])``: the goal camera at the world origin, the 4 points
    0.5 m ahead of it, the start camera turned 0.5 rad about its optical axis."""
    from ..spatial import pose_from_theta_u

    cdP = grid_points(4)
    return cdP.copy(), pose_from_theta_u([0.0, 0.0, 0.0], [0.0, 0.0, 0.5]), cdP


def qpservo_ibvs():
    """``(step, first_twist)``: one free-camera IBVS iteration in qpservo and the twist (6,) of the first."""
    import qpservo as qs
    from qpservo.features.projection import transform_points
    from qpservo.laws.classic import ClassicLaw
    from qpservo.spatial import inverse

    wP, wMc0, cdP = free_camera_start()
    camera = qs.FreeFlyingCamera(wMc0, dt=1.0)
    law = ClassicLaw(gain=IBVS_GAIN)
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(transform_points(inverse(wMc0), wP)), qs.ImagePoint.from_points(cdP))
    first = law.camera_velocity(task)
    ImagePoint = qs.ImagePoint

    def step():
        task.update(0, ImagePoint.from_points(transform_points(inverse(camera.wMc), wP)))
        v = law.camera_velocity(task)
        camera.apply(v)
        return v

    return step, first


def mvtb_ibvs():
    """``(step, first_twist)``: MVTB's ``IBVS.step`` on the same camera, points and gain, and its first
    twist ``-lambda pinv(visjac_p(uv, Z)) (uv - uv*)`` computed with MVTB's own functions."""
    from machinevisiontoolbox import IBVS, CentralCamera
    from spatialmath import SE3

    wP, wMc0, cdP = free_camera_start()
    camera = CentralCamera(f=600.0, rho=1.0, imagesize=(640, 480), pp=(320.0, 240.0))
    P = wP.T  # MVTB takes (3, N)
    pose_0 = SE3(wMc0, check=False)
    ibvs = IBVS(camera, P=P, pose_0=pose_0, pose_d=SE3(), lmbda=IBVS_GAIN, graphics=False, eterm=0.0)
    ibvs.init()
    uv = camera.project_point(P, pose=pose_0)
    J = camera.visjac_p(uv, (pose_0.inv() * P)[2, :])
    first = -IBVS_GAIN * np.linalg.pinv(J) @ (uv - ibvs.p_star).flatten(order="F")
    ticks = [0]

    def step():
        ticks[0] += 1
        return ibvs.step(ticks[0])

    return step, first


# -- the Panda QP step -------------------------------------------------------------------------------


def _panda():
    import qpservo as qs

    robot, camera, q, cP, desired = scene(4, "panda")
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    return qs, robot, camera, q, cP, desired, task


def qpservo_qp_step():
    """``(step, q_dot)``: feature update + ``QPLaw.step`` on the Panda and the command (7,) [rad/s]."""
    qs, robot, camera, q, cP, _, task = _panda()
    law = qs.QPLaw(gain=GAIN, dt=DT, damping=DAMPING, solver="daqp", limits=[
        qs.JointPositionLimit(robot, gain=BARRIER_GAIN), qs.JointVelocityLimit(robot),
        qs.FieldOfViewLimit(camera, margin=20.0, gain=BARRIER_GAIN)])
    ImagePoint = qs.ImagePoint

    def step():
        task.update(0, ImagePoint.from_points(cP))
        return law.step(task, robot, q)

    return step, step().q_dot


def mink_qp_step():
    """``(step, q_dot)``: ``mink.solve_ik`` with qpservo's visual task and field of view on the same
    Panda state (``Configuration.update(q)`` inside the step) and its command (7,) [rad/s]."""
    import mink

    from ..mink import FieldOfViewLimit, ImageFeatureTask
    from ..sim._mujoco import mujoco

    qs, robot, camera, q, cP, _, task = _panda()
    model = mujoco.MjModel.from_xml_path(str(qs.models.path("panda")))
    configuration = mink.Configuration(model, q)
    image_task = ImageFeatureTask(task, "camera", gain=GAIN * DT)  # mink's alpha = lambda dt
    fov = FieldOfViewLimit(camera, "camera", margin=20.0, gain=BARRIER_GAIN)
    limits = [mink.ConfigurationLimit(model, gain=BARRIER_GAIN),
              mink.VelocityLimit(model, dict(zip(robot.joint_names, robot.v_max))), fov]
    ImagePoint = qs.ImagePoint

    def step():
        configuration.update(q)
        seen = ImagePoint.from_points(cP)
        task.update(0, seen)
        fov.track(seen)
        return mink.solve_ik(configuration, [image_task], DT, "daqp", damping=DAMPING, limits=limits)

    return step, step()


# -- the suite ---------------------------------------------------------------------------------------

#: (pair, qpservo's implementation, its factory, the peer, the peer's implementation, its factory, unit
#: of the agreement).
PAIRS = (
    ("free camera IBVS", "qpservo ClassicLaw.camera_velocity + FreeFlyingCamera", qpservo_ibvs,
     "mvtb", "machinevisiontoolbox IBVS.step", mvtb_ibvs, "m/s, rad/s"),
    ("Panda QP step", "qpservo QPLaw.step", qpservo_qp_step,
     "mink", "mink.solve_ik + qpservo.mink tasks", mink_qp_step, "rad/s"),
)


def measure_pair(pair, ours_label, ours, peer, peer_label, theirs, unit, calls: int, budget_s: float) -> list[dict]:
    """The two rows of one pair (the peer's says "not installed" when it is not)."""
    ours_step, ours_first = ours()
    package = "qpservo"
    if not installed(peer):
        t = interleaved({"ours": ours_step}, calls, budget_s=budget_s)["ours"]
        return [_row(pair, ours_label, package, t),
                _row(pair, peer_label, PEERS[peer][1], None, "not installed",
                     note=f"pip install qpservo[peers] (package {PEERS[peer][1]})")]
    try:
        their_step, their_first = theirs()
    except Exception as exc:  # noqa: BLE001 - a peer's own failure is reported in its row, not raised
        t = interleaved({"ours": ours_step}, calls, budget_s=budget_s)["ours"]
        return [_row(pair, ours_label, package, t),
                _row(pair, peer_label, PEERS[peer][1], None, f"failed: {type(exc).__name__}: {exc}")]
    t = interleaved({"ours": ours_step, "theirs": their_step}, calls, budget_s=budget_s)
    diff = float(np.max(np.abs(np.asarray(their_first) - np.asarray(ours_first))))
    ratio = float(np.median(t["theirs"]) / np.median(t["ours"]))
    return [_row(pair, ours_label, package, t["ours"]),
            _row(pair, peer_label, PEERS[peer][1], t["theirs"], max_diff_vs_qpservo=diff, diff_unit=unit,
                 ratio_to_qpservo=ratio)]


def run(trials: int, quick: bool = False, progress: bool = True, seed: int = 0) -> dict:
    """Every pair; returns the report (the suites' contract)."""
    from tqdm import tqdm

    warnings.simplefilter("ignore")
    t0, load_start = time.perf_counter(), _load()
    rows: list[dict] = []
    budget = 1.0 if quick else 10.0
    with tqdm(PAIRS, desc="qpservo bench peers", unit="pair", disable=not progress) as bar:
        for spec in bar:
            bar.set_postfix_str(spec[0])
            rows += measure_pair(*spec, calls=trials, budget_s=budget)
    return report("peers", rows, seed, trials, quick=quick, load_average_start=load_start,
                  load_average_end=_load(), duration_s=round(time.perf_counter() - t0, 1),
                  problem={"points": 4, "ibvs_gain": IBVS_GAIN, "qp_gain": GAIN, "dt": DT, "damping": DAMPING,
                           "barrier_gain": BARRIER_GAIN, "margin_px": 20.0})


def markdown(data: dict) -> str:
    """The report as Markdown."""
    m, rows = data["machine"], data["rows"]
    fmt = {k: ".1f" for k in ("median_us", "p90_us", "p99_us", "shifted_geomean_us")}
    fmt.update(max_diff_vs_qpservo=".1e", ratio_to_qpservo=".2f")
    lines = [
        "# The same 4-point step in qpservo and in its peers",
        "",
        f"- date: {data['date']}; machine: {m['platform']}, {m['cpu']}, {m['cores']} cores; load average "
        f"{data['load_average_start']} at start, {data['load_average_end']} at end; run {data['duration_s']} s",
        f"- Python {m['python']}; " + ", ".join(f"{k} {v}" for k, v in m["packages"].items() if v),
        f"- {data['trials']} timed calls per row{' (quick run)' if data['quick'] else ''}, fewer where the "
        "time budget cuts them (`calls`); the two rows of a pair alternate in blocks; times in microseconds",
        "- `free camera IBVS`: one iteration (projection, interaction matrix, pseudo-inverse, pose update); "
        "`Panda QP step`: feature update + kinematics + QP build + DAQP solve (joint position dampers, "
        "joint velocity box, field of view 20 px inside)",
        "- `max_diff_vs_qpservo`: largest difference of the first command from the same state (twist "
        "[m/s, rad/s] or joint velocity [rad/s]); `ratio_to_qpservo`: median over qpservo's median",
        "",
        markdown_table(rows, ["pair", "implementation", "version", "status", "calls", "median_us", "p90_us",
                              "p99_us", "shifted_geomean_us", "ratio_to_qpservo", "max_diff_vs_qpservo"], fmt),
    ]
    return "\n".join(lines) + "\n"


def plot(data: dict, path: Path) -> Path:
    """``peers.png``: median and p90 of every measured row, grouped by pair."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = data["rows"]
    fig, axes = plt.subplots(1, len(PAIRS), figsize=(5.5 * len(PAIRS), 3.8))
    for ax, (pair, *_rest) in zip(np.atleast_1d(axes), PAIRS):
        mine = [r for r in rows if r["pair"] == pair]
        labels = [r["implementation"].replace(" + ", "\n+ ") for r in mine]
        med = [r["median_us"] or 0.0 for r in mine]
        p90 = [r["p90_us"] or 0.0 for r in mine]
        y = np.arange(len(mine))
        ax.barh(y, p90, color="0.85", label="p90")
        ax.barh(y, med, color=["tab:blue" if r["package"] == "qpservo" else "tab:orange" for r in mine],
                label="median")
        for i, r in enumerate(mine):
            text = f"{r['median_us']:.0f} us" if r["median_us"] is not None else r["status"]
            ax.text(max(med[i], p90[i]) * 1.02 + 1, i, text, va="center", fontsize=8)
        ax.set_yticks(y, labels, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("time per step [us]")
        ax.set_title(pair, fontsize=9)
        ax.set_xlim(right=max(p90 + [1.0]) * 1.35)
        ax.legend(fontsize=7, loc="lower right")
    m = data["machine"]
    fig.suptitle(f"4 points, one process, {m['date'][:10]}, {m['cpu'][:40]}", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def main(args: argparse.Namespace) -> int:
    """Run every pair; write ``args.out`` (JSON), ``peers.md`` and ``peers.png`` beside it."""
    out = output_path(args, "peers")  # checked before the run
    os.environ.setdefault("MUJOCO_GL", "egl")
    quick = bool(getattr(args, "quick", False))
    trials = int_option(args, "trials", QUICK_TRIALS if quick else DEFAULT_TRIALS)
    data = run(trials, quick, progress=bool(getattr(args, "progress", True)),
               seed=int_option(args, "seed", 0, minimum=0))
    return write_outputs(data, out, markdown(data), plot)
