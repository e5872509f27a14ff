"""Time one QP control step for every solver beside the classic law (thin wrapper over ``qpservo bench``).

Usage: ``python benchmarks/bench_step.py [--repeats 2000] [--out benchmarks/results]``
"""

import argparse
import sys
from pathlib import Path

from qpservo.bench import main

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--repeats", type=int, default=2000, help="timed control steps per row")
    parser.add_argument("--out", default=str(Path(__file__).resolve().parent / "results"), help="output folder")
    sys.exit(main(parser.parse_args()))
