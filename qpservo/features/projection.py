"""Scene helpers: bring object-frame geometry into the camera frame so features can be built from a pose."""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, as_pose


def transform_points(aMb, bP, names: tuple[str, str] = ("aMb", "points")) -> np.ndarray:
    r"""Points ``bP`` (N, 3) or (3,) [m] expressed in frame b, re-expressed in frame a:
    :math:`{}^aP = {}^aR_b\,{}^bP + {}^at_b`, shape (N, 3). ``names`` label the pose and the points in
    error messages."""
    aMb = as_pose(names[0], aMb)
    bP = as_finite(names[1], np.atleast_2d(bP), shape=(None, 3))
    return bP @ aMb[:3, :3].T + aMb[:3, 3]


def project_points(cMo, oP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Normalized image coordinates and depths ``(x, y, Z)``, each (N,), of object points ``oP`` (N, 3) [m]
    seen from a camera at ``cMo`` (object pose in the camera frame). No depth check: see ``ImagePoint``."""
    cP = transform_points(cMo, oP)
    Z = cP[:, 2]
    return cP[:, 0] / Z, cP[:, 1] / Z, Z
