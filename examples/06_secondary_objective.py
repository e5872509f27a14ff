"""Example 6: the QP law with a posture (joint-centering) objective at a lower priority vs the classic
law with ViSP's joint-limit avoidance (seed eqs. 9-10), start near joint 6's lower limit; gain
lambda = 1.0 [1/s], posture weight 1e-2, 50 Hz."""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402
from _compare import compare  # noqa: E402


def main(argv=None) -> list:
    return compare("panda_secondary", parser(__doc__).parse_args(argv))


if __name__ == "__main__":
    main()
