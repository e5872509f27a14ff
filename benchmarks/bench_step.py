"""Time the QP law's control step beside the classic law (thin wrapper over ``qpservo bench``).

Usage: ``python benchmarks/bench_step.py [--repeats 2000] [--out benchmarks/results] [--quick]``
(the same as ``qpservo bench``; see benchmarks/README.md for the rows).
"""

import argparse
import sys
from pathlib import Path

from qpservo.bench.step import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=2000, help="timed control steps per row")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"), help="output folder")
    parser.add_argument("--quick", action="store_true", help="a run under a minute (at most 50 calls a row)")
    sys.exit(main(parser.parse_args()))
