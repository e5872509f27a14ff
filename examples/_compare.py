"""Run several (scenario, law) pairs from their scenario's start, print the metrics table, write the plot."""

from __future__ import annotations

from pathlib import Path

from qpservo.sim.metrics import Metrics, format_table
from qpservo.sim.plots import plot_runs
from qpservo.sim.scenarios import run_scenario, scenario


def run_all(runs, args, png: str, title: str, plot=plot_runs, **plot_options) -> list[Metrics]:
    """Run ``runs``, print their table, write ``plot(records, args.out / png, title=...)``.

    Args:
        runs: ``(scenario name or Scenario, law, label or None, options of run_scenario)`` tuples; a
            ``None`` label keeps the run's own name (the law, ``+ff`` with feedforward).
        args: parsed options of :func:`_common.parser` (``mode``, ``steps``, ``out``).
    """
    records, metrics = [], []
    for sc, law, label, options in runs:
        rec, m = run_scenario(sc, law, args.mode, steps=args.steps, **options)
        if label is not None:
            rec.name = m.name = label
        records.append(rec)
        metrics.append(m)
    print(format_table(metrics))
    path = plot(records, Path(args.out) / png, title=title, **plot_options)
    print(f"wrote {path}")
    return metrics


def compare(name: str, args, laws=("classic", "qp")) -> list[Metrics]:
    """The classic and QP laws on scenario ``name``; the plot is ``<name>.png``."""
    return run_all([(name, law, None, {}) for law in laws], args, f"{name}.png", f"{name} ({args.mode})",
                   fov_margin=scenario(name).fov_margin)
