r"""``qpservo bench montecarlo``: seeded random starts and targets, three laws side by side.

Each trial draws (from its seed) a desired configuration near home, a target pose in front of the
desired camera (distance, lateral offset, tilt and turn about the optical axis) and a start
configuration from which the whole target is in view (30 px inside the image), then runs the same
trial with every law:

- ``classic``: Chaumette 2014, eq. 8; ``redundancy``: the classic law with ViSP's joint-limit
  avoidance (eqs. 9-10); ``qp``: the QP law with joint position, joint velocity and field-of-view
  limits (hard),

under three conditions: geometric measurements with MuJoCo physics, geometric measurements with the
``kinematic`` integration (q integrated from the command, :math:`q_{k+1} = q_k + \Delta t\,\dot q`:
no physics, no joint stops, no dynamics) and image measurements (rendered images + OpenCV) with
physics. Robots: the Panda with the four-point target (IBVS) and the UR5e with the disc (ellipse
moments). The trials of a row share their seeds with the other rows: every law sees the same starts.
Trial i of a run with seed s draws from seed s + i (runs whose seeds differ by less than the trial
count share starts: for disjoint sets, step it by the trial count).

A row summarizes the trials of one (scenario, law, mode, integration): ``converged`` (trials whose
error fell below the threshold and stayed there to the end), ``time_to_converge_s_median`` (over the
converged trials), ``final_error_px_median``, the steps with a tracked point outside the image
(``fov_violation_steps``) or a joint past its limit (``joint_violation_steps``) summed over the
trials, and the worst margins. ``final_error_px_median`` is over every trial with a final error: one
whose last error is infinite (a tracked point behind the camera at the end) counts as infinite, and
``final_error_px_infinite`` counts them (a median that is infinite is ``null`` in the JSON, ``-`` in
the table, beside a nonzero count). Image rows run an eighth of the trials (rendering costs ~60 ms a
step). ``--quick``: both robots, :data:`QUICK_TRIALS` trials each of :data:`QUICK_STEPS` steps
(geometric) and :data:`QUICK_IMAGE_STEPS` (image): a smoke test of the suite, not a convergence test.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .common import int_option, markdown_table, output_path, report, write_outputs

LAWS = ("classic", "redundancy", "qp")
#: (measurement mode, integration) of the rows
CONDITIONS = (("geometric", "physics"), ("geometric", "kinematic"), ("image", "physics"))
ROBOTS = ("panda", "ur5e")
#: steps of a trial in a --quick run (a smoke test of the suite, not a convergence test): geometric, image
QUICK_STEPS, QUICK_IMAGE_STEPS = 100, 20
#: trials per row: a full run's, a --quick run's (both robots in either)
DEFAULT_TRIALS, QUICK_TRIALS = 20, 2
#: what a reader of the rows should know
NOTES = {
    "ur5e_random_disc": "the ellipse moments do not observe the disc's turn about its own axis: convergence is "
                        "|s - s*| < 1e-3 and the pixel errors (of marks on the disc's rim) keep that turn",
    "kinematic": "q integrated from the command, no physics: no joint stops, so a command past a limit shows "
                 "as a joint violation",
}
#: start: every tracked point this far inside the image [px]
START_MARGIN = 30.0
#: corners of the target plates (models/targets/: 0.3 m squares) in the target frame [m]; a drawn target
#: keeps them 1 cm above the floor
PLATE_CORNERS = np.array([[sx * 0.15, sy * 0.15, 0.0085] for sx in (-1, 1) for sy in (-1, 1)])


def _ranges(robot: str) -> dict:
    """Sampling ranges (uniform, +-) of one robot: desired offset from home, start offset from the
    desired configuration (the last joint turns the camera about its optical axis) [rad], target
    distance [m], lateral offset [m], tilt and turn [rad]."""
    if robot == "panda":
        return dict(desired=(0.3,) * 6 + (0.5,), start=(0.3,) * 6 + (2.6,), distance=(0.35, 0.55),
                    lateral=0.05, tilt=0.25, turn=0.5)
    return dict(desired=(0.3,) * 6, start=(0.3,) * 5 + (1.2,), distance=(0.3, 0.45), lateral=0.04,
                tilt=0.2, turn=0.5)


def base_scenario(robot: str):
    """The scenario the random trials of ``robot`` start from: the Panda's 4-point IBVS
    (``panda_ibvs``'s gains, 10 s at 25 Hz) or the UR5e's ellipse moments (``ur5e_ellipse``, 6 s at
    50 Hz)."""
    from ..sim.scenarios import scenario

    if robot == "panda":
        return scenario("panda_ibvs").replace(name="panda_random_points", steps=250,
                                              description="Panda 4-point IBVS from random starts and targets")
    if robot == "ur5e":
        return scenario("ur5e_ellipse").replace(name="ur5e_random_disc", steps=300,
                                                description="UR5e ellipse moments from random starts and targets")
    from ..errors import UnknownOptionError

    raise UnknownOptionError("montecarlo robot", robot, ROBOTS)


class Sampler:
    """Draws random trials of one base scenario: ``sampler(seed) -> Scenario`` (deterministic in its seed).

    The target is redrawn until its plate is above the floor, the start until every tracked point
    projects :data:`START_MARGIN` px inside the image and 0.15 m in front of the camera; the start and
    the desired configuration are 0.05 rad inside the joint limits. For the disc the whole rim (64
    points) must be in view, not only the four rim marks: the QP law keeps the ends of the ellipse's
    axes in view, which lie anywhere on the rim's image.
    """

    def __init__(self, robot: str):
        from ..sim.scenarios import prepare

        self.robot_name = robot
        self.base = base_scenario(robot)
        setup = prepare(self.base)
        try:
            self.robot, self.camera, self.oP = setup.robot, setup.camera, setup.truth.oP.copy()
        finally:
            setup.scene.close()
        if self.base.kind == "disc":
            from ..sim.measurement import DISC_RADIUS

            a = np.linspace(0.0, 2.0 * np.pi, 64, endpoint=False)
            self.oP = np.column_stack([DISC_RADIUS * np.cos(a), DISC_RADIUS * np.sin(a), np.zeros(64)])
        self.ranges = _ranges(robot)

    def _inside(self, q) -> bool:
        return bool(np.all(q > self.robot.q_min + 0.05) and np.all(q < self.robot.q_max - 0.05))

    def visible(self, q0, q_desired, cdMo) -> bool:
        """The tracked points at ``q0`` seen from the camera, the target at ``cdMo`` of the camera at
        ``q_desired``: all in front and :data:`START_MARGIN` px inside the image."""
        from ..spatial import inverse

        cMo = inverse(self.robot.fMc(q0)) @ self.robot.fMc(q_desired) @ cdMo
        cP = self.oP @ cMo[:3, :3].T + cMo[:3, 3]
        if np.any(cP[:, 2] < 0.15):
            return False
        cam = self.camera
        u = cam.u0 + cam.px * cP[:, 0] / cP[:, 2]
        v = cam.v0 + cam.py * cP[:, 1] / cP[:, 2]
        m = START_MARGIN
        return bool(np.all((u > m) & (u < cam.width - m) & (v > m) & (v < cam.height - m)))

    def __call__(self, seed: int):
        from ..spatial import pose_from_theta_u

        r = self.ranges
        rng = np.random.default_rng([seed, ROBOTS.index(self.robot_name)])
        home = self.robot.q_home
        for _ in range(1000):
            q_desired = home + rng.uniform(-1, 1, home.shape) * np.asarray(r["desired"])
            if not self._inside(q_desired):
                continue
            t = (*rng.uniform(-r["lateral"], r["lateral"], 2), rng.uniform(*r["distance"]))
            theta_u = (*rng.uniform(-r["tilt"], r["tilt"], 2), rng.uniform(-r["turn"], r["turn"]))
            cdMo = pose_from_theta_u(t, theta_u)
            wMo = self.robot.fMc(q_desired) @ cdMo
            if np.any(PLATE_CORNERS @ wMo[2, :3] + wMo[2, 3] < 0.01):
                continue
            for _ in range(50):
                q0 = q_desired + rng.uniform(-1, 1, home.shape) * np.asarray(r["start"])
                if self._inside(q0) and self.visible(q0, q_desired, cdMo):
                    return self.base.replace(q_start=tuple(q0 - home), q_desired=tuple(q_desired - home),
                                             cdMo=cdMo)
        raise RuntimeError(f"no visible start found for seed {seed}")  # pragma: no cover


def summarize(metrics: list) -> dict:
    """The row measures of some trials' :class:`~qpservo.sim.metrics.Metrics` (empty: zero counts,
    null medians and margins)."""
    done = [m for m in metrics if m.converged]

    def median(values):  # an infinite value counts (the JSON's null if it is the median); None, NaN do not
        values = [float(v) for v in values if v is not None and not np.isnan(v)]
        return float(np.median(values)) if values else None

    hard = ("optimal", "ok", "lost")
    return {
        "trials": len(metrics),
        "converged": len(done),
        "convergence_rate": len(done) / len(metrics) if metrics else None,
        "time_to_converge_s_median": median([m.converged_at for m in done]),
        "final_error_px_median": median([m.final_error_px for m in metrics]),
        # trials whose last error is infinite (a tracked point behind the camera at the end)
        "final_error_px_infinite": int(sum(m.final_error_px is not None and np.isinf(m.final_error_px)
                                           for m in metrics)),
        "fov_violation_steps": int(sum(m.fov_violations for m in metrics)),
        "joint_violation_steps": int(sum(m.joint_violations for m in metrics)),
        "trials_with_fov_violation": int(sum(m.fov_violations > 0 for m in metrics)),
        "trials_with_joint_violation": int(sum(m.joint_violations > 0 for m in metrics)),
        "worst_fov_margin_px": min((m.worst_fov_margin_px for m in metrics), default=None),
        "worst_joint_margin_rad": min((m.worst_joint_margin_rad for m in metrics), default=None),
        "lost_steps": int(sum(m.lost_steps for m in metrics)),
        # steps where the QP did not return an optimal solution with every limit hard (relaxed, safe stop)
        "not_optimal_steps": int(sum(n for m in metrics for s, n in m.statuses.items() if s not in hard)),
        "steps": int(sum(m.steps for m in metrics)),
    }


def image_trials(trials: int) -> int:
    """Trials of an image-mode row: an eighth of the geometric rows', at least one (rendering and
    OpenCV cost ~60-160 ms a step here, 40 times a geometric step)."""
    return max(1, trials // 8)


def plan(trials: int, seed: int, quick: bool = False) -> list[tuple[dict, object, int]]:
    """``(row key, configuration, seed)`` of every trial: the same ``trials`` seeds (the first
    :func:`image_trials` of them in image mode) for every robot, law and condition. ``quick``: trials
    of :data:`QUICK_STEPS` (geometric) and :data:`QUICK_IMAGE_STEPS` (image) steps."""
    out = []
    for robot in ROBOTS:
        sampler = Sampler(robot)
        for i in range(trials):
            config = sampler(seed + i)
            for mode, integration in CONDITIONS:
                if mode == "image" and i >= image_trials(trials):
                    continue
                c = config.replace(mode=mode, integration=integration)
                if quick:
                    c = c.replace(steps=QUICK_IMAGE_STEPS if mode == "image" else QUICK_STEPS)
                for law in LAWS:
                    key = dict(scenario=c.name, robot=robot, law=law, mode=mode, integration=integration)
                    out.append((key, c.replace(law=law), seed + i))
    return out


def rows(planned, metrics) -> list[dict]:
    """One row per distinct key of ``planned``, in first-seen order, with :func:`summarize`."""
    groups: dict[tuple, list] = {}
    keys: dict[tuple, dict] = {}
    for (key, _, _), m in zip(planned, metrics):
        k = tuple(key.values())
        keys.setdefault(k, key)
        groups.setdefault(k, []).append(m)
    return [{**keys[k], **summarize(ms)} for k, ms in groups.items()]


COLUMNS = ["scenario", "law", "mode", "integration", "trials", "converged", "time_to_converge_s_median",
           "final_error_px_median", "final_error_px_infinite", "fov_violation_steps", "joint_violation_steps",
           "worst_fov_margin_px", "worst_joint_margin_rad", "not_optimal_steps"]
FORMATS = {"time_to_converge_s_median": ".2f", "final_error_px_median": ".3g", "worst_fov_margin_px": ".1f",
           "worst_joint_margin_rad": ".3f"}


def markdown(data: dict, columns: list[str] = COLUMNS, title: str = "montecarlo") -> str:
    """The report as Markdown: the machine line, the rows' table and the notes."""
    m = data["machine"]
    head = (f"# qpservo bench {title}\n\n{data['date']}, {m['cpu']} ({m['cores']} cores), Python {m['python']}, "
            f"seed {data['seed']}, {data['trials']} trials per row"
            + (f" ({data['image_trials']} in image mode)" if "image_trials" in data else "") + "\n\n")
    notes = "".join(f"\n- {k}: {v}" for k, v in (data.get("notes") or {}).items())
    return head + markdown_table(data["rows"], columns, FORMATS) + "\n" + (f"\nNotes:\n{notes}\n" if notes else "")


def plot(data: dict, path: Path) -> Path:
    """Convergence rate and hard-constraint violation steps of every law, per (scenario, mode,
    integration) (PNG, Agg)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    table = [r for r in data["rows"] if r["trials"]]
    labels = list(dict.fromkeys(_group_label(r) for r in table))
    laws = data.get("laws") or list(LAWS)
    fig, axes = plt.subplots(2, 1, figsize=(max(8.0, 1.1 * len(labels) + 2), 7.5), sharex=True)
    x = np.arange(len(labels))
    width = 0.8 / len(laws)
    for j, law in enumerate(laws):
        rate, bad = [], []
        for label in labels:
            rs = [r for r in table if r["law"] == law and _group_label(r) == label]
            n = sum(r["trials"] for r in rs)
            rate.append(sum(r["converged"] for r in rs) / n if n else np.nan)
            bad.append(sum(r["fov_violation_steps"] + r["joint_violation_steps"] for r in rs) if rs else np.nan)
        offset = (j - (len(laws) - 1) / 2) * width
        axes[0].bar(x + offset, rate, width, label=law)
        axes[1].bar(x + offset, bad, width, label=law)
    axes[0].set_ylabel("convergence rate")
    axes[0].set_ylim(0, 1.05)
    axes[0].legend(ncol=len(laws), loc="lower right", fontsize=8)
    axes[1].set_ylabel("steps with a point outside the\nimage or a joint past its limit")
    axes[1].set_yscale("symlog", linthresh=1.0)
    axes[1].set_xticks(x, labels, fontsize=8)
    for ax in axes:
        ax.grid(axis="y", alpha=0.3)
    fig.suptitle(f"qpservo bench {data['suite']}: seeded trials (seed {data['seed']}), all laws from the same starts")
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _group_label(row: dict) -> str:
    """``robot / mode / integration`` on three lines (the scenario's first word is its robot)."""
    return f"{row['scenario'].split('_')[0]}\n{row['mode']}\n{row['integration']}"


def run(trials: int, seed: int = 0, quick: bool = False, workers=None, scheduler=None, progress=True) -> dict:
    """Plan, run (:func:`qpservo.sim.sweep.run_trials`) and summarize the suite: the report dict."""
    from ..sim.sweep import run_trials

    planned = plan(trials, seed, quick)
    metrics = run_trials([(c, s) for _, c, s in planned], workers=workers, scheduler=scheduler,
                         progress=progress, desc="montecarlo")
    return report("montecarlo", rows(planned, metrics), seed=seed, trials=trials, quick=quick,
                  image_trials=image_trials(trials), laws=list(LAWS), notes=NOTES)


def main(args: argparse.Namespace) -> int:
    """Run the suite; write ``montecarlo.json``, ``.md`` and ``.png`` (``args.out``); print the table."""
    out = output_path(args, "montecarlo")  # checked before the run
    quick = bool(getattr(args, "quick", False))
    trials = int_option(args, "trials", QUICK_TRIALS if quick else DEFAULT_TRIALS)
    data = run(trials, int_option(args, "seed", 0, minimum=0), quick, getattr(args, "workers", None),
               getattr(args, "scheduler", None), progress=bool(getattr(args, "progress", True)))
    return write_outputs(data, out, markdown(data), plot)
