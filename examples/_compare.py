"""Run one scenario with several laws from the same start, print the table, write the plot."""

from __future__ import annotations

from pathlib import Path

from qpservo.sim.metrics import format_table
from qpservo.sim.plots import plot_runs
from qpservo.sim.scenarios import run_scenario, scenario


def compare(name: str, args, laws=("classic", "qp")) -> list:
    runs = [run_scenario(name, law, args.mode, steps=args.steps) for law in laws]
    metrics = [m for _, m in runs]
    print(format_table(metrics))
    path = plot_runs([r for r, _ in runs], Path(args.out) / f"{name}.png",
                     fov_margin=scenario(name).fov_margin, title=f"{name} ({args.mode})")
    print(f"wrote {path}")
    return metrics
