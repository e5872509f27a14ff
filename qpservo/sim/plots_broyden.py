"""Plots of the Jacobian estimate (scenario ``panda_broyden``, matplotlib Agg, PNG): how far the
Jacobian each law used is from the true one over time (relative Frobenius error and error on the
commanded feature rate), and a few entries of the estimate against the true and the analytic ones."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from .scenarios_broyden import JacobianErrors  # noqa: E402


def jacobian_figure(runs: list[tuple[str, JacobianErrors]], title: str = "", row: int = 0):
    """Three panels: the relative Frobenius error of the Jacobian the law used [-] and its relative error
    on the commanded feature rate [-] (log scales, one line per run), and the entries of one row
    (``row``: 0 is the x of the first point) of each joint [per rad]: the true Jacobian (thick, grey),
    the first run's (dotted) and the last run's (solid). ``runs``: ``(label, errors)`` pairs.
    Returns the matplotlib figure (close it after use)."""
    fig, axes = plt.subplots(3, 1, figsize=(8, 11), layout="constrained")
    for label, je in runs:
        axes[0].semilogy(je.t, je.frobenius, label=label)
        axes[1].semilogy(je.t, je.rate, label=label)
    axes[0].set_title(r"relative error $\|J_{used} - J\|_F / \|J\|_F$")
    axes[1].set_title(r"relative error on the commanded feature rate $\|(J_{used} - J)\dot q\| / \|J \dot q\|$")
    for ax in axes[:2]:
        ax.set_xlabel("t [s]")
        ax.grid(True, which="both", alpha=0.3)
        ax.legend(fontsize=8)
    ax = axes[2]
    (first_label, first), (last_label, last) = runs[0], runs[-1]
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for j in range(last.true.shape[2]):
        c = colors[j % len(colors)]
        ax.plot(last.t, last.true[:, row, j], color=c, lw=3, alpha=0.35, label="true" if j == 0 else None)
        ax.plot(first.t, first.used[:, row, j], color=c, ls=":", lw=1.2, label=f"{first_label}" if j == 0 else None)
        ax.plot(last.t, last.used[:, row, j], color=c, lw=1.2, label=f"{last_label}" if j == 0 else None)
    ax.set_title(f"row {row} of J (per joint, one colour each): true (thick), {first_label} (dotted), "
                 f"{last_label} (solid)", fontsize=9)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("dx/dq [1/rad]" if row % 2 == 0 else "dy/dq [1/rad]")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    if title:
        fig.suptitle(title, fontsize=10)
    return fig


def plot_jacobians(runs: list[tuple[str, JacobianErrors]], path: str | Path, title: str = "", row: int = 0) -> Path:
    """Write :func:`jacobian_figure` to the PNG ``path``; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig = jacobian_figure(runs, title, row)
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


__all__ = ["jacobian_figure", "plot_jacobians"]
