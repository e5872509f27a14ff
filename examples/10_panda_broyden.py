"""Example 10: the 4-point IBVS of the Panda with unknown depth (the desired depth Z* = 0.5 m is used
for every point) and focal lengths 20 % too long (720 px for 600), gain lambda = 1.0 [1/s], camera at
25 Hz. Each law (classic, QP) runs twice from the same start: on the analytic task Jacobian L J_c at
those guesses, and on its Broyden estimate (qpservo.estimation, camera space: the interaction matrix
estimated from the measured feature and camera displacements, forgetting factor 0.5, started from the
analytic guess; see the scenario ``panda_broyden`` in qpservo/sim/scenarios_broyden.py).

Writes to --out: the runs' plot, the Jacobian plot (relative errors of the Jacobian each law used
against the true one over time, and one row of it) and the metrics JSON (converged, final error,
violations, and the Jacobian errors' medians).
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402  (--out, --steps, --mode)

from qpservo.bench.common import write_json  # noqa: E402
from qpservo.sim.metrics import format_table  # noqa: E402
from qpservo.sim.plots import plot_runs  # noqa: E402
from qpservo.sim.plots_broyden import plot_jacobians  # noqa: E402
from qpservo.sim.scenarios_broyden import NAME, compare  # noqa: E402


def main(argv=None) -> list[dict]:
    args = parser(__doc__).parse_args(argv)
    out = Path(args.out)
    results = compare(args.mode, args.steps)
    records = [rec for rec, _, _ in results]
    metrics = [m for _, m, _ in results]
    print(format_table(metrics))
    rows = []
    for _, m, je in results:
        rows.append(dict(m.as_dict(), jacobian=je.summary()))
        print(f"{m.name:>16}: Jacobian error median {je.summary()['frobenius_median']:.3f} (Frobenius), "
              f"{je.summary()['rate_median']:.3f} (commanded feature rate)")
    print("wrote", plot_runs(records, out / f"10_{NAME}.png", title=f"{NAME} ({args.mode})"))
    print("wrote", plot_jacobians([(m.name, je) for _, m, je in results], out / f"10_{NAME}_jacobian.png",
                                  title=f"{NAME}: the Jacobian each law used vs the true one ({args.mode})"))
    print("wrote", write_json(rows, out / f"10_{NAME}_metrics.json"))
    return rows


if __name__ == "__main__":
    main()
