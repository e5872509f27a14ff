r"""``qpservo bench faults``: the classic law and the QP law under each defect of a real camera setup.

For every scenario of :data:`SCENARIOS` and every fault of :data:`FAULTS`, seeded trials (a start
drawn around the scenario's, the noise and dropped frames drawn from the same seed) run with the
classic law, the QP law, and (``qp+bounds``, for the faults of :data:`MATCHING`) the QP law given the
fault's bound (an :class:`~qpservo.uncertainty.Uncertainty`, or latency compensation); geometric
measurements and MuJoCo physics; a row holds the measures of :mod:`.montecarlo` (convergence,
time to converge, final error [px], steps outside the image or past a joint limit, worst margins).

Every (scenario, fault, law) has a row. A fault that does not reach a law's computation today is
reported ``applies: false`` with the reason and no trials (never run as if it were nominal): the table
is :data:`NOT_APPLICABLE`, the one place to update as faults reach more of the laws.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .common import int_option, output_path, report, write_outputs
from .montecarlo import COLUMNS, Sampler, markdown, summarize

LAWS = ("classic", "qp", "qp+bounds")
"""``qp+bounds``: the QP law told what it does not know: the :data:`MATCHING` controller fields of the
fault (an :class:`~qpservo.uncertainty.Uncertainty` that bounds it, or latency compensation); run only
for the faults :data:`MATCHING` lists."""
#: the scenarios: the montecarlo Panda trials (random start and target) and named scenarios with their
#: start moved by up to START_SPREAD per joint
SCENARIOS = ("panda_random_points", "panda_pbvs", "eye_to_hand", "ur5e_ellipse")
START_SPREAD = 0.05  # [rad]
QUICK_STEPS = 25


def _faults() -> dict:
    from ..sim.config import Drift, SensorConfig

    return {
        "none": {},
        "depth Z* for Z": dict(depth="desired"),
        "depth +50 %": dict(depth_scale=1.5),
        "depth -50 %": dict(depth_scale=0.5),
        "focal length +20 %": dict(focal_scale=1.2),
        "focal length -20 %": dict(focal_scale=0.8),
        "principal point 10 px": dict(principal_point_offset=(10.0, 10.0)),  # in u and in v
        # the believed camera frame 2 cm along x and turned 5 deg about y from the true one (eye-to-hand:
        # the fixed camera's extrinsics error)
        "hand-eye 5 deg / 2 cm": dict(hand_eye_error=SensorConfig.hand_eye((0.02, 0.0, 0.0),
                                                                           (0.0, np.deg2rad(5.0), 0.0))),
        "pixel noise 0.5 px": dict(noise_px=0.5),
        "pixel noise 2 px": dict(noise_px=2.0),
        "latency 1 frame": dict(latency_frames=1),
        "latency 3 frames": dict(latency_frames=3),
        "10 % dropped frames": dict(drop_rate=0.1),
        # 5 cm/s sideways (world y) from 0.5 s to 2.5 s: 10 cm the law is not told about
        "unexpected target motion": dict(motion=Drift((0.0, 0.05, 0.0), duration=2.0, start=0.5)),
    }


FAULTS = tuple(_faults())


def _matching() -> dict:
    from ..uncertainty import Uncertainty

    return {
        "depth +50 %": dict(uncertainty=Uncertainty(depth=0.5)),
        "depth -50 %": dict(uncertainty=Uncertainty(depth=0.5)),
        "focal length +20 %": dict(uncertainty=Uncertainty(focal=0.2)),
        "focal length -20 %": dict(uncertainty=Uncertainty(focal=0.2)),
        "principal point 10 px": dict(uncertainty=Uncertainty(principal_point=10.0)),
        "hand-eye 5 deg / 2 cm": dict(uncertainty=Uncertainty(rotation=np.deg2rad(5.0), translation=0.02)),
        "latency 1 frame": dict(compensate_latency=True),
        "latency 3 frames": dict(compensate_latency=True),
    }


#: fault -> the controller fields that state it to the QP law (law ``qp+bounds``): the bound of the fault
#: as an :class:`~qpservo.uncertainty.Uncertainty`, or latency compensation. The faults not listed (pixel
#: noise, dropped frames, the unexpected target motion, Z* for Z) have no bound to state.
MATCHING = _matching()


def fault_changes(fault: str) -> dict:
    """The scenario fields [sensor, target motion] that inject ``fault`` (one of :data:`FAULTS`)."""
    if fault not in FAULTS:
        from ..errors import UnknownOptionError

        raise UnknownOptionError("fault", fault, FAULTS)
    return _faults()[fault]

#: (scenario tag, fault) -> why the fault does not reach the laws today: a reason (every law) or
#: {law: reason}. The tag is ``eye_to_hand`` for a fixed camera, else the task builder's class name.
#: Geometric measurements (the suite's). What applies: the pixel noise and the intrinsics reach PBVS
#: through the pose the task estimates from the corners (solvePnP with the law's intrinsics); a hand-eye
#: error of a fixed camera is its extrinsics error (the law's fMc).
NOT_APPLICABLE = {
    ("eye_to_hand", "unexpected target motion"): "eye-to-hand: the target is the robot's own flange",
    ("PoseTask", "depth Z* for Z"): {"classic": "PBVS takes no depth; the depths reach only the QP's "
                                                "field-of-view rows"},
    ("PoseTask", "depth +50 %"): {"classic": "PBVS takes no depth; the depths reach only the QP's "
                                             "field-of-view rows"},
    ("PoseTask", "depth -50 %"): {"classic": "PBVS takes no depth; the depths reach only the QP's "
                                             "field-of-view rows"},
}


def tag(sc) -> str:
    """The scenario's key in :data:`NOT_APPLICABLE`."""
    return "eye_to_hand" if sc.eye_to_hand else sc.controller.task.__name__


def not_applicable(sc, fault: str, law: str) -> str | None:
    """Why ``fault`` does not reach ``law`` in scenario ``sc`` today, or ``None`` when it does."""
    if fault not in FAULTS:
        from ..errors import UnknownOptionError

        raise UnknownOptionError("fault", fault, FAULTS)
    reason = NOT_APPLICABLE.get((tag(sc), fault))
    return reason.get(law) if isinstance(reason, dict) else reason


class Starts:
    """Seeded trials of one scenario: ``starts(seed) -> Scenario``."""

    def __init__(self, name: str):
        from ..sim.scenarios import scenario

        self.name = name
        self.sampler = Sampler("panda") if name == "panda_random_points" else None
        self.base = None if self.sampler else scenario(name)

    def __call__(self, seed: int):
        if self.sampler is not None:
            return self.sampler(seed)
        rng = np.random.default_rng([seed, SCENARIOS.index(self.name)])
        q = np.asarray(self.base.q_start) + rng.uniform(-START_SPREAD, START_SPREAD, len(self.base.q_start))
        return self.base.replace(q_start=tuple(q))


def plan(trials: int, seed: int, quick: bool = False) -> tuple[list, list]:
    """``(row keys in order, [(row key, configuration, seed) of every trial])``; ``quick``: at most
    :data:`QUICK_STEPS` steps a trial (a smoke test of the suite, not a convergence test)."""
    faults = _faults()
    keys, planned = [], []
    for name in SCENARIOS:
        starts = Starts(name)
        configs = [starts(seed + i) for i in range(trials)]
        if quick:
            configs = [c.replace(steps=min(c.steps, QUICK_STEPS)) for c in configs]
        for fault, changes in faults.items():
            for law in LAWS:
                stated = MATCHING.get(fault) if law == "qp+bounds" else {}
                if stated is None:
                    continue  # nothing to state: the qp row is that run
                reason = not_applicable(configs[0], fault, "qp" if law == "qp+bounds" else law)
                key = dict(scenario=name, fault=fault, law=law, mode="geometric", integration="physics",
                           applies=reason is None, note=reason)
                keys.append(key)
                if reason is None:
                    planned += [(key, c.replace(law="qp" if law == "qp+bounds" else law, **changes, **stated),
                                 seed + i) for i, c in enumerate(configs)]
    return keys, planned


def rows(keys, planned, metrics) -> list[dict]:
    """One row per key (a fault that does not apply: no trials, zero counts, null medians)."""
    groups: dict[int, list] = {id(k): [] for k in keys}
    for (key, _, _), m in zip(planned, metrics):
        groups[id(key)].append(m)
    return [{**k, **summarize(groups[id(k)])} for k in keys]


def table(data: dict) -> str:
    """The report as Markdown; a fault that does not apply shows ``applies: no`` and its reason below."""
    notes = {}
    for r in data["rows"]:
        if not r["applies"]:
            notes.setdefault(r["note"], []).append(f"{r['scenario']} / {r['fault']} / {r['law']}")
    shown = {**data, "rows": [{**r, "applies": "yes" if r["applies"] else "no"} for r in data["rows"]]}
    md = markdown(shown, ["fault", "applies", *COLUMNS], title="faults")
    if notes:
        md += "\nNot applicable today (no trials run):\n\n" + "".join(
            f"- {reason}: {', '.join(where)}\n" for reason, where in notes.items())
    return md


def plot(data: dict, path: Path) -> Path:
    """Per (fault, scenario and law): convergence rate (colour) and the steps with a point outside the
    image or a joint past its limit (number); hatched grey: not applicable (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    faults = list(dict.fromkeys(r["fault"] for r in data["rows"]))
    columns = list(dict.fromkeys((r["scenario"], r["law"]) for r in data["rows"]))
    rate = np.full((len(faults), len(columns)), np.nan)
    fig, ax = plt.subplots(figsize=(1.0 * len(columns) + 3.5, 0.42 * len(faults) + 2.2))
    for r in data["rows"]:
        i, j = faults.index(r["fault"]), columns.index((r["scenario"], r["law"]))
        if r["trials"]:
            rate[i, j] = r["converged"] / r["trials"]
            bad = r["fov_violation_steps"] + r["joint_violation_steps"]
            ax.text(j, i, str(bad), ha="center", va="center", fontsize=8, color="black",
                    fontweight="normal" if bad == 0 else "bold")
        else:
            ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, fill=False, hatch="///", color="0.6", lw=0))
    im = ax.imshow(rate, cmap="RdYlGn", vmin=0, vmax=1, aspect="auto", alpha=0.6)
    ax.set_xticks(range(len(columns)), [f"{sc}\n{law}" for sc, law in columns], fontsize=7, rotation=30, ha="right")
    ax.set_yticks(range(len(faults)), faults, fontsize=8)
    fig.colorbar(im, ax=ax, label="convergence rate", shrink=0.8)
    ax.set_title(f"qpservo bench faults: {data['trials']} seeded trials per cell (seed {data['seed']}); number: "
                 "steps outside the image or past a joint limit; hatched: not applicable", fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(trials: int, seed: int = 0, quick: bool = False, workers=None, scheduler=None, progress=True) -> dict:
    """Plan, run (:func:`qpservo.sim.sweep.run_trials`) and summarize the suite: the report dict."""
    from ..sim.sweep import run_trials

    keys, planned = plan(trials, seed, quick)
    metrics = run_trials([(c, s) for _, c, s in planned], workers=workers, scheduler=scheduler,
                         progress=progress, desc="faults")
    return report("faults", rows(keys, planned, metrics), seed=seed, trials=trials, quick=quick,
                  faults=list(FAULTS), laws=list(LAWS))


def main(args: argparse.Namespace) -> int:
    """Run the suite; write ``faults.json``, ``.md`` and ``.png`` (``args.out``); print the table."""
    out = output_path(args, "faults")  # checked before the run
    quick = bool(getattr(args, "quick", False))
    trials = int_option(args, "trials", 1 if quick else 5)
    data = run(trials, int_option(args, "seed", 0, minimum=0), quick, getattr(args, "workers", None),
               getattr(args, "scheduler", None), progress=bool(getattr(args, "progress", True)))
    return write_outputs(data, out, table(data), plot)
