r"""2-1/2D visual servoing features (Malis, Chaumette & Boudet 1999):
:math:`s = (x, y, \log(Z/Z^*), \theta u)` of one reference point and the rotation ``cdRc``.

The stacked interaction matrix is upper block-triangular, which decouples the rotation from the
translation:

.. math::
    L = \begin{bmatrix} L_{x,y} \\ [0,\ 0,\ -1/Z,\ -y,\ x,\ 0] \\ [0_3,\ L_\omega] \end{bmatrix}

built from :class:`~qpservo.features.points.ImagePoint`, :class:`~qpservo.features.points.Depth`
and :class:`~qpservo.features.pose.ThetaU` (kind ``cdRc``).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, positive_depth
from ..spatial import inverse
from .base import Feature
from .points import Depth, ImagePoint
from .pose import ThetaU
from .projection import transform_points


class TwoHalfD(Feature):
    r"""2-1/2D feature (6,) of one reference point: ``(x, y, log(Z/Z*), theta u of cdRc)``.

    Args:
        x, y: normalized coordinates of the reference point [-].
        Z: its current depth [m] > 0; Z_desired: its depth in the desired camera [m] > 0.
        cdRc: rotation (3, 3) of the current camera in the desired one (or the (4, 4) ``cdMc``).

    ``features`` gives the three parts (a task can add them one by one, with the desired image
    point for the first and no desired, s* = 0, for the other two).
    """

    def __init__(self, x: float, y: float, Z: float, Z_desired: float, cdRc):
        x, y, Z, Z_desired = as_finite("(x, y, Z, Z_desired)", [x, y, Z, Z_desired], shape=(4,))
        self.point = ImagePoint(x, y, Z)
        self.depth = Depth(x, y, Z, Z_desired)
        self.rotation = ThetaU(cdRc, kind="cdRc")

    @classmethod
    def from_pose(cls, cMo, cdMo, oP) -> TwoHalfD:
        """Current 2-1/2D feature of the object point ``oP`` (3,) [m] for poses ``cMo`` and ``cdMo`` (4, 4)."""
        oP = as_finite("oP", oP, shape=(3,))
        cP = transform_points(cMo, oP, ("cMo", "oP"))
        positive_depth("Z (the point's depth in the current camera cMo)", cP[2])  # before x = X/Z
        Zd = transform_points(cdMo, oP, ("cdMo", "oP"))[2]
        cdMc = cdMo @ inverse(cMo)
        return cls(cP[0] / cP[2], cP[1] / cP[2], cP[2], Zd, cdMc[:3, :3])

    @classmethod
    def desired_from_pose(cls, cdMo, oP) -> TwoHalfD:
        """Desired 2-1/2D feature ``(x*, y*, 0, 0)`` of the object point ``oP`` (3,) seen from ``cdMo``."""
        return cls.from_pose(cdMo, cdMo, oP)

    def _signature(self) -> dict[str, object]:
        return self.depth._signature()

    @property
    def features(self) -> list[Feature]:
        """The parts ``[ImagePoint, Depth, ThetaU]``."""
        return [self.point, self.depth, self.rotation]

    @property
    def value(self) -> np.ndarray:
        r"""``(x, y, log(Z/Z*), theta u)`` (6,)."""
        return np.concatenate([f.value for f in self.features])

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (6, 6)."""
        return np.vstack([f.interaction_matrix() for f in self.features])


def two_half_d(cMo, cdMo, oP) -> tuple[TwoHalfD, TwoHalfD]:
    """Current and desired 2-1/2D features of the object point ``oP`` (3,) [m] (Malis 1999)."""
    return TwoHalfD.from_pose(cMo, cdMo, oP), TwoHalfD.desired_from_pose(cdMo, oP)
