"""Example 11: 2-1/2D visual servoing without a model of the target (Malis, Chaumette & Boudet 1999),
on the Panda looking at the ArUco marker, from the PBVS start (camera turned 145 deg, marker
off-centre; see ``panda_pbvs`` in qpservo/sim/scenarios.py), gain lambda = 1.0 [1/s] at 50 Hz.

The rotation c*Rc and the depth ratio Z/Z* come from the homography between the desired image and the
current image of the marker's four corners (qpservo.vision.homography: OpenCV's decomposition, the
solution in front of both cameras whose plane normal is nearest the previous one); the only metric
number the law is given is the desired depth Z* = 0.45 m of the marker centre. The model-based
``panda_2half`` computes the same features from the solvePnP marker pose.

Runs: the model-based QP law; the homography's QP and classic laws; the same two with Z* = 0.225 m,
half the true depth (700 steps). Writes the plot and the metrics JSON (converged, final error,
violations) to --out. Measured in image mode (rendered frames, OpenCV's ArUco corners):

- pose QP, homography QP and classic: converged at 5.98 s, 0.25 px, no frame lost, no
  field-of-view or joint violation (the corners 67.5 px inside the image at worst);
- Z* / 2: the translational columns of L are doubled, the camera translates too little while it turns;
  the classic law's corners reach the image border and the detector loses the marker 0.7 s in (the
  run stops after 1 s without it); the QP law keeps the corners in the image (2.2 px from the border
  at worst, not 20: its field-of-view rows predict with the same wrong depths; the detector misses 4
  frames there) and converges at 12.8 s.
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402  (--out, --steps, --mode)

from qpservo.bench.common import write_json  # noqa: E402
from qpservo.sim.metrics import format_table  # noqa: E402
from qpservo.sim.plots import plot_runs  # noqa: E402
from qpservo.sim.scenarios import run_runs, scenario  # noqa: E402
from qpservo.sim.scenarios_homography import NAME  # noqa: E402

#: the homography scenario with the law's Z* half the true depth (depth_scale 0.5 [-])
HALF_Z = scenario(NAME).replace(name=f"{NAME}_half_z", depth_scale=0.5, steps=700)
RUNS = (("panda_2half", "qp", "2-1/2D pose QP"), (NAME, "qp", "2-1/2D homography QP"),
        (NAME, "classic", "2-1/2D homography classic"), (HALF_Z, "classic", "homography classic, Z*/2"),
        (HALF_Z, "qp", "homography QP, Z*/2"))


def main(argv=None) -> list:
    args = parser(__doc__, mode="image").parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records, metrics = run_runs(RUNS, args.mode, args.steps)
    print(format_table(metrics))
    print("wrote", plot_runs(records, out / f"11_{NAME}.png",
                             title=f"2-1/2D from the marker pose and from the homography ({args.mode})"))
    print("wrote", write_json([m.as_dict() for m in metrics], out / f"11_{NAME}_metrics.json"))
    return metrics


if __name__ == "__main__":
    main()
