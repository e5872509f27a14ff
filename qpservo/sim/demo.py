"""``qpservo demo``: run a scenario (default: Panda eye-in-hand 4-point IBVS, classic vs QP, image
measurements) headless, print the metrics of both laws, write plots, a video and the metrics JSON."""

from __future__ import annotations

import argparse

from tqdm import tqdm

from .._validation import positive_int
from ..bench.common import output_folder, write_json
from .metrics import format_table
from .plots import KIND_NOTES, plot_runs
from .scenarios import LAWS, SCENARIOS, run_runs, scenario
from .video import compose_frames, write_video

#: the laws of ``--law both``
BOTH = ("classic", "qp")
DEFAULTS = dict(scenario="panda_ibvs", law="both", solver="daqp", mode="image", out="out", steps=None,
                video=True, video_every=4)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The demo subcommand's options (also used by ``python -m qpservo.sim.demo``)."""
    parser.add_argument("--scenario", default=DEFAULTS["scenario"], choices=sorted(SCENARIOS),
                        help="scenario to run (default: panda_ibvs)")
    parser.add_argument("--law", default=DEFAULTS["law"], choices=["both", *LAWS],
                        help="control law: classic, qp, redundancy (classic + joint-limit avoidance) or "
                        "both (classic and qp, same start; the default)")
    parser.add_argument("--solver", default=DEFAULTS["solver"], help="QP solver backend (default: daqp)")
    parser.add_argument("--mode", default=DEFAULTS["mode"], choices=["geometric", "image"],
                        help="measurements: rendered images + OpenCV, or true projection (default: image)")
    parser.add_argument("--out", default=DEFAULTS["out"], help="output folder (default: ./out)")
    parser.add_argument("--steps", type=positive_int, default=None, help="control steps (default: the scenario's)")
    parser.add_argument("--no-video", dest="video", action="store_false", help="skip the video")


def main(args: argparse.Namespace | None = None) -> int:
    """Run the demo; returns 0 on success."""
    opts = dict(DEFAULTS)
    if args is not None:
        opts.update({k: v for k, v in vars(args).items() if k in DEFAULTS})
    sc = scenario(opts["scenario"])
    laws = list(BOTH) if opts["law"] == "both" else [opts["law"]]
    steps = sc.steps if opts["steps"] is None else opts["steps"]
    sc.replace(solver=opts["solver"], mode=opts["mode"], steps=steps)  # the run's settings checked before its banner
    out = output_folder(opts["out"])
    print(f"scenario {sc.name}: {sc.description}")
    law_name = getattr(sc, "law_name", str)  # a scenario may run a law under its own name (mobile_line_following)
    print(f"mode {opts['mode']}, laws {', '.join(law_name(law) for law in laws)}, solver {opts['solver']}, {steps} steps at "
          f"{sc.control_rate:g} Hz")
    video_every = opts["video_every"] if opts["video"] else 0
    with tqdm(total=steps * len(laws), unit="step", desc=sc.name) as bar:
        records, metrics = run_runs([(sc, law) for law in laws], opts["mode"], steps, opts["solver"],
                                    progress=bar.update, video_every=video_every)
    print()
    print(getattr(sc, "format_runs", format_table)(metrics))  # a scenario may add its own table
    plot = getattr(sc, "plot_runs", plot_runs)  # a scenario may draw its own figure (mobile_line_following)
    written = [plot(records, out / f"{sc.name}.png", fov_margin=sc.fov_margin,
                         title=f"{sc.name} ({opts['mode']} measurements)", note=KIND_NOTES.get(sc.kind, ""))]
    if video_every:
        frames = []
        for rec in records:
            frames += compose_frames(rec)
        written.append(write_video(frames, out / f"{sc.name}.mp4", fps=sc.control_rate / video_every))
    # JSON any parser reads: a non-finite value (converged_at of a run that did not converge) is null
    written.append(write_json([m.as_dict() for m in metrics], out / f"{sc.name}_metrics.json"))
    print()
    for p in written:
        print(f"wrote {p}")
    return 0


if __name__ == "__main__":
    p = argparse.ArgumentParser(description=__doc__)
    add_arguments(p)
    raise SystemExit(main(p.parse_args()))
