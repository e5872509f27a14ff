"""Example 6: the QP law with a posture (joint-centering) objective at a lower priority vs the
redundancy law (Chaumette 2014, eqs. 9-10) without and with ViSP's joint-limit avoidance; gain
lambda = 1.0 [1/s], posture weight 1e-2, 50 Hz, geometric measurements by default.

The desired image needs joint 7 past its upper limit unless the arm's self-motion takes over the
rotation about the optical axis; the start is 0.21 rad from that limit (see ``panda_secondary`` in
qpservo/sim/scenarios.py). Prints the worst joint-limit margin [rad] of each law: the classic law runs
joint 7 into its limit and stalls, the joint-limit avoidance comes within 0.11 rad of it (half its
0.21 rad start margin), the QP law keeps its start margin."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402  (--out, --steps, --mode)

from qpservo.sim.metrics import format_table  # noqa: E402
from qpservo.sim.plots import plot_runs  # noqa: E402
from qpservo.sim.scenarios import run_runs, scenario  # noqa: E402

NAME = "panda_secondary"


def main(argv=None) -> list:
    args = parser(__doc__).parse_args(argv)
    sc = scenario(NAME)
    runs = [(sc, "classic", "classic"), (sc, "redundancy", "classic + joint-limit avoidance"),
            (sc, "qp", "QP + posture")]
    records, metrics = run_runs(runs, args.mode, args.steps)
    print(format_table(metrics))
    print("wrote", plot_runs(records, Path(args.out) / f"{NAME}.png", fov_margin=sc.fov_margin,
                             title=f"{NAME} ({args.mode})"))
    for m in metrics:
        print(f"{m.name}: worst joint-limit margin {m.worst_joint_margin_rad:.4f} rad")
    return metrics


if __name__ == "__main__":
    main()
