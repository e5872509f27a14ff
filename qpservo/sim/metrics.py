"""Metrics of a run (a :class:`~.loop.Record`): convergence, errors, constraint margins, solve times."""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np

from .loop import Record


@dataclass
class Metrics:
    """Summary of one run.

    Attributes:
        converged: the pixel error fell below ``threshold_px`` and stayed there to the end.
        converged_at: time [s] from which it stayed below (NaN if not converged).
        final_error_px: max pixel error of the tracked points at the last step [px].
        worst_fov_margin_px: smallest distance of a tracked point to the image border over the run [px]
            (negative: a point left the image).
        worst_joint_margin_rad: smallest distance of a joint to its limit [rad] (negative: past it).
        fov_violations, joint_violations: steps with a point outside the image / a joint past its limit.
        occluded_steps: steps with a tracked point hidden from the true camera by a geom (ray casting).
        max_command_jump: largest step-to-step change of one joint's command [rad/s].
        steps_violated: steps with any constraint violated.
        tracking_error_px: mean pixel error over the second half of the run [px] (the tracking error of a
            moving target).
        step_time_median_us, step_time_p95_us, step_time_max_us: time of one control-law step [us]
            (Jacobians, QP build and solve, or the classic law's pseudo-inverse), steps with a lost
            target left out.
        lost_steps: steps where the measurement gave no task (target lost).
        statuses: count of each controller status.
    """

    name: str
    steps: int
    converged: bool
    converged_at: float
    final_error_px: float
    worst_fov_margin_px: float
    worst_joint_margin_rad: float
    fov_violations: int
    joint_violations: int
    steps_violated: int
    tracking_error_px: float
    step_time_median_us: float
    step_time_p95_us: float
    step_time_max_us: float
    lost_steps: int
    statuses: dict
    occluded_steps: int = 0
    max_command_jump: float = 0.0

    def as_dict(self) -> dict:
        return asdict(self)


def compute_metrics(rec: Record, threshold_px: float = 1.0, joint_tolerance: float = 0.0,
                    threshold_feature: float | None = None, other_violations=None) -> Metrics:
    """Metrics of a record; a joint counts as violated when its margin is below ``-joint_tolerance`` [rad].

    With ``threshold_feature`` convergence is judged on the task error norm |s - s*| instead of the
    pixels (features that leave some motion unobservable, e.g. the rotation of a disc about its axis).
    ``other_violations``: (steps,) bool, the steps where another constraint of the run was violated (a
    mobile base's wheel speeds): they count in ``steps_violated``.
    """
    n = len(rec.t)
    err = rec.arrays("error_px") if rec.error_px else np.full(n, np.nan)
    fov = rec.arrays("fov_margin") if rec.fov_margin else np.full(n, np.inf)
    jm = rec.arrays("joint_margin")
    below = err < threshold_px
    if threshold_feature is not None:
        below = np.nan_to_num(rec.arrays("error_norm"), nan=np.inf) < threshold_feature
    converged = bool(n and below[-1])
    at = np.nan
    if converged:
        above = np.flatnonzero(~below)
        first = 0 if above.size == 0 else above[-1] + 1
        at = float(rec.t[first])
    fov_bad = fov < 0.0
    joint_bad = jm < -joint_tolerance
    st = (np.asarray(rec.solve_time, dtype=float) + np.asarray(rec.build_time, dtype=float)) * 1e6
    st = st[np.asarray(rec.status) != "lost"] if n else st
    statuses: dict[str, int] = {}
    for s in rec.status:
        statuses[s] = statuses.get(s, 0) + 1
    half = err[n // 2:]
    return Metrics(
        name=rec.name,
        steps=n,
        converged=converged,
        converged_at=at,
        final_error_px=float(err[-1]) if n else np.nan,
        worst_fov_margin_px=float(np.min(fov)) if n else np.nan,
        worst_joint_margin_rad=float(np.min(jm)) if n else np.nan,
        fov_violations=int(fov_bad.sum()),
        joint_violations=int(joint_bad.sum()),
        steps_violated=int((fov_bad | joint_bad | (False if other_violations is None else
                                                   np.asarray(other_violations, dtype=bool))).sum()),
        tracking_error_px=float(np.mean(half[np.isfinite(half)])) if np.isfinite(half).any() else np.inf,
        step_time_median_us=float(np.median(st)) if st.size else np.nan,
        step_time_p95_us=float(np.percentile(st, 95)) if st.size else np.nan,
        step_time_max_us=float(np.max(st)) if st.size else np.nan,
        lost_steps=int(sum(s == "lost" for s in rec.status)),
        statuses=statuses,
        occluded_steps=int(sum(rec.occluded)),
        max_command_jump=rec.command_variation()[1],
    )


def format_table(metrics: list[Metrics]) -> str:
    """Plain-text table of several runs' metrics (one column per run)."""
    rows = [
        ("converged", lambda m: "yes" if m.converged else "no"),
        ("converged at [s]", lambda m: f"{m.converged_at:.2f}"),
        ("final error [px]", lambda m: f"{m.final_error_px:.3g}"),
        ("worst FoV margin [px]", lambda m: f"{m.worst_fov_margin_px:.1f}"),
        ("worst joint margin [rad]", lambda m: f"{m.worst_joint_margin_rad:.4f}"),
        ("steps violated", lambda m: f"{m.steps_violated} / {m.steps}"),
        ("  FoV / joint", lambda m: f"{m.fov_violations} / {m.joint_violations}"),
        ("target lost [steps]", lambda m: str(m.lost_steps)),
        ("occluded [steps]", lambda m: str(m.occluded_steps)),
        ("largest command jump [rad/s]", lambda m: f"{m.max_command_jump:.3g}"),
        ("mean error, 2nd half [px]", lambda m: f"{m.tracking_error_px:.3g}"),
        ("law step time median [us]", lambda m: f"{m.step_time_median_us:.0f}"),
        ("law step time p95 [us]", lambda m: f"{m.step_time_p95_us:.0f}"),
        ("statuses", lambda m: ", ".join(f"{k}:{v}" for k, v in m.statuses.items())),
    ]
    head = ["metric"] + [m.name for m in metrics]
    body = [[label] + [f(m) for m in metrics] for label, f in rows]
    widths = [max(len(r[i]) for r in [head] + body) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(head), "  ".join("-" * w for w in widths)] + [line(r) for r in body])
