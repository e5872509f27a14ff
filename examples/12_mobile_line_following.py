"""Example 12: a differential-drive base follows a floor line (Chaumette 2014, fig. 4 and eqs. 9-10):
the line's (rho, theta) in the pan camera's image drives the rotations (base yaw rate and pan rate),
the odometry's constant forward speed v* = 0.3 m/s is the secondary task. The redundancy law of
eqs. 9-10 vs the QP law (same gain lambda = 1.0 [1/s], the forward speed in the task's remaining
freedom, under the wheel-speed limit 10 rad/s, the input box, the pan range and the field of view of
the line where it crosses two image rows), camera at 25 Hz, real wheels in MuJoCo physics. Writes the
figure (path from above, lateral and heading errors, speeds) and the metrics JSON."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402  (--out, --steps, --mode)

from qpservo.bench.common import write_json  # noqa: E402
from qpservo.sim.metrics import format_table  # noqa: E402
from qpservo.sim.mobile_loop import format_mobile_table  # noqa: E402
from qpservo.sim.scenarios import run_runs, scenario  # noqa: E402

NAME = "mobile_line_following"


def main(argv=None) -> list:
    args = parser(__doc__).parse_args(argv)
    sc = scenario(NAME)
    records, metrics = run_runs([(sc, "redundancy"), (sc, "qp")], args.mode, args.steps)  # each from the start
    print(format_table(metrics))
    print()
    print(format_mobile_table(metrics))
    out = Path(args.out)
    print("wrote", sc.plot_runs(records, out / f"{NAME}.png", title=f"{NAME} ({args.mode})"))
    print("wrote", write_json([m.as_dict() for m in metrics], out / f"{NAME}_metrics.json"))
    return metrics


if __name__ == "__main__":
    main()
