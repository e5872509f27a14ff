"""Plots of runs (matplotlib, Agg backend, PNG): image-plane trajectories with the image border and
the field-of-view margin, error norm (log), camera and joint velocities, joints vs their limits.
Several runs (classic vs QP) are drawn side by side, one column each."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .loop import Record  # noqa: E402


def plot_runs(records: list[Record], path: str | Path, fov_margin: float = 20.0, title: str = "") -> Path:
    """One column per run, rows: image plane, pixel error [px] (log), camera twist, joints / limits.

    ``fov_margin`` [px] is the dashed rectangle inside the image border; returns the PNG's path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(records)
    fig, axes = plt.subplots(4, n, figsize=(5.2 * n, 15), squeeze=False)
    for c, rec in enumerate(records):
        t = np.asarray(rec.t)
        cam = rec.camera
        ax = axes[0, c]
        uv = np.asarray(rec.uv, dtype=float)
        W, H = (cam.width, cam.height) if cam is not None else (640, 480)
        ax.add_patch(plt.Rectangle((0, 0), W, H, fill=False, color="k", lw=1.5, label="image border"))
        ax.add_patch(plt.Rectangle((fov_margin, fov_margin), W - 2 * fov_margin, H - 2 * fov_margin,
                                   fill=False, color="tab:orange", ls="--", lw=1, label=f"{fov_margin:g} px margin"))
        for i in range(uv.shape[1]):
            ax.plot(uv[:, i, 0], uv[:, i, 1], lw=1.2)
            ax.plot(uv[0, i, 0], uv[0, i, 1], "o", ms=4, color="gray")
        if rec.uv_desired is not None:
            ax.plot(rec.uv_desired[:, 0], rec.uv_desired[:, 1], "k+", ms=10, mew=2, label="desired")
        ax.set_xlim(-0.25 * W, 1.25 * W)
        ax.set_ylim(1.25 * H, -0.25 * H)
        ax.set_aspect("equal")
        ax.set_title(f"{rec.name}: image trajectories [px]")
        ax.legend(loc="lower right", fontsize=7)
        ax = axes[1, c]
        err = np.asarray(rec.error_px, dtype=float)
        err = np.where(np.isfinite(err), err, np.nan)
        ax.semilogy(t, err)
        ax.axhline(1.0, color="gray", ls=":", lw=1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("max pixel error [px]")
        lost = np.array([s == "lost" for s in rec.status])
        if lost.any():
            ax.fill_between(t, 1e-3, 1e3, where=lost, color="tab:red", alpha=0.15, label="target lost")
            ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        ax = axes[2, c]
        v = np.asarray(rec.v_camera)
        for i, lab in enumerate(["vx", "vy", "vz", "wx", "wy", "wz"]):
            ax.plot(t, v[:, i], label=lab + (" [m/s]" if i < 3 else " [rad/s]"))
        ax.set_xlabel("t [s]")
        ax.set_title("camera twist (measured)")
        ax.legend(fontsize=7, ncol=2)
        ax.grid(alpha=0.3)
        ax = axes[3, c]
        q = np.asarray(rec.q)
        span = rec.q_max - rec.q_min
        qn = (q - rec.q_min) / span  # 0 and 1 are the limits
        for i in range(q.shape[1]):
            ax.plot(t, qn[:, i], label=f"q{i + 1}")
        ax.axhline(0.0, color="k", lw=1.5)
        ax.axhline(1.0, color="k", lw=1.5)
        ax.set_ylim(-0.1, 1.1)
        ax.set_xlabel("t [s]")
        ax.set_ylabel("(q - q_min) / (q_max - q_min)")
        ax.set_title("joints vs their limits")
        ax.legend(fontsize=7, ncol=4)
        ax.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def plot_tracking(records: list[Record], path: str | Path, title: str = "") -> Path:
    """Pixel tracking error [px] vs time of several runs on one axis (e.g. without / with feedforward)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, ax = plt.subplots(figsize=(7, 4))
    for rec in records:
        ax.plot(rec.t, rec.error_px, label=rec.name)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("max pixel error [px]")
    ax.set_title(title or "tracking error")
    ax.legend()
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
