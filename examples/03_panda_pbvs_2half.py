"""Example 3: PBVS on the ArUco marker pose estimated by solvePnP on the rendered images, and 2-1/2D
servoing (Malis 1999), on the Panda with the QP law (gain lambda = 1.0 [1/s], 50 Hz)."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402

from qpservo.sim.metrics import format_table  # noqa: E402
from qpservo.sim.plots import plot_runs  # noqa: E402
from qpservo.sim.scenarios import run_scenario  # noqa: E402


def main(argv=None) -> list:
    args = parser(__doc__, mode="image").parse_args(argv)
    runs = [run_scenario(name, "qp", args.mode, steps=args.steps) for name in ("panda_pbvs", "panda_2half")]
    for (rec, _), name in zip(runs, ("PBVS", "2-1/2D")):
        rec.name = name
    metrics = [m for _, m in runs]
    for m, name in zip(metrics, ("PBVS", "2-1/2D")):
        m.name = name
    print(format_table(metrics))
    path = plot_runs([r for r, _ in runs], Path(args.out) / "03_panda_pbvs_2half.png")
    print(f"wrote {path}")
    return metrics


if __name__ == "__main__":
    main()
