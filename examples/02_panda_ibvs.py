"""Example 2 (the default scenario, also `qpservo demo`): Panda eye-in-hand 4-point IBVS from a start
rotated 132 deg about the optical axis; classic law vs QP law (same adaptive gain lambda(0) = 2.0,
lambda(inf) = 0.5 [1/s], slope 30), camera at 25 Hz, image measurements by default."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402
from _compare import compare  # noqa: E402


def main(argv=None) -> list:
    return compare("panda_ibvs", parser(__doc__, mode="image").parse_args(argv))


if __name__ == "__main__":
    main()
