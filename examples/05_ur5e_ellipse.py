"""Example 5: ellipse-moment servoing (xc, yc, n20, n11, n02, ViSP vpFeatureEllipse) on the disc with the
UR5e; classic vs QP law, gain lambda = 1.0 [1/s], 50 Hz. The disc's rotation about its own axis is not
observable, so convergence is judged on |s - s*| < 1e-3."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402
from _compare import compare  # noqa: E402


def main(argv=None) -> list:
    return compare("ur5e_ellipse", parser(__doc__).parse_args(argv))


if __name__ == "__main__":
    main()
