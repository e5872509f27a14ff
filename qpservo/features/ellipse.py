r"""Ellipse feature :math:`s = (x_c, y_c, n_{20}, n_{11}, n_{02})`, :math:`n_{ij} = \mu_{ij}/a`.

Source: Chaumette 2004, "Image moments: a general and useful set of features for visual servoing",
IEEE T-RO 20(4), eqs. 14 and 26; ViSP 3.5 ``vpFeatureEllipse::interaction``
(modules/visual_features/src/visual-feature/vpFeatureEllipse.cpp).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite
from ..errors import InvalidValueError
from .base import Feature
from .geometry import project_circle
from .points import _check_normalized


class Ellipse(Feature):
    r"""Image ellipse: center :math:`(x_c, y_c)` and normalized centered moments of the filled ellipse.

    The 3D object (a circle, a disc) lies on the plane :math:`1/Z = A x + B y + C`. With
    :math:`1/Z_c = A x_c + B y_c + C`:

    .. math::
        L_{x_c} &= [-1/Z_c,\ 0,\ x_c/Z_c + 4(A n_{20} + B n_{11}),\ x_c y_c + 4 n_{11},
                   \ -(1 + x_c^2 + 4 n_{20}),\ y_c] \\
        L_{y_c} &= [0,\ -1/Z_c,\ y_c/Z_c + 4(A n_{11} + B n_{02}),\ 1 + y_c^2 + 4 n_{02},
                   \ -x_c y_c - 4 n_{11},\ -x_c] \\
        L_{n_{20}} &= [-2(A n_{20} + B n_{11}),\ 0,\ 2((1/Z_c + A x_c) n_{20} + B x_c n_{11}),
                      \ 2(y_c n_{20} + x_c n_{11}),\ -4 x_c n_{20},\ 2 n_{11}] \\
        L_{n_{11}} &= [-A n_{11} - B n_{02},\ -A n_{20} - B n_{11},
                      \ A y_c n_{20} + (3/Z_c - C) n_{11} + B x_c n_{02},
                      \ 3 y_c n_{11} + x_c n_{02},\ -y_c n_{20} - 3 x_c n_{11},\ n_{02} - n_{20}] \\
        L_{n_{02}} &= [0,\ -2(A n_{11} + B n_{02}),\ 2((1/Z_c + B y_c) n_{02} + A y_c n_{11}),
                      \ 4 y_c n_{02},\ -2(y_c n_{11} + x_c n_{02}),\ -2 n_{11}]

    Args:
        xc, yc: center [-] (normalized coordinates), |xc|, |yc| <=
            :data:`~qpservo.features.points.MAX_NORMALIZED` (pixels raise
            :class:`InvalidValueError`: convert them with ``camera.pixel_to_normalized(u, v)``).
        n20, n11, n02: :math:`\mu_{ij}/a` [-]; a real ellipse has n20 > 0, n02 > 0 and
            n20 n02 > n11^2 (:class:`InvalidValueError` otherwise).
        plane: ``(A, B, C)`` [1/m] of :math:`1/Z = Ax + By + C`; the center must be in front of the
            camera (1/Zc > 0).
    """

    def __init__(self, xc: float, yc: float, n20: float, n11: float, n02: float, plane):
        self._build(xc, yc, n20, n11, n02, plane)

    def _build(self, xc, yc, n20, n11, n02, plane, bounded: bool = True) -> None:
        """Check and store (``bounded``: a centre beyond any image is refused first, as pixels given by
        mistake; not for geometry, :meth:`from_circle`)."""
        s = as_finite("ellipse (xc, yc, n20, n11, n02)", [xc, yc, n20, n11, n02], shape=(5,))
        if bounded:
            _check_normalized(s[:2], "Ellipse", ("xc", "yc"), "ellipse")
        self.plane = as_finite("plane", plane, shape=(3,))
        if s[2] <= 0.0 or s[4] <= 0.0 or s[2] * s[4] - s[3] ** 2 <= 0.0:
            raise InvalidValueError(
                f"ellipse moments must be positive definite (n20 > 0, n02 > 0, n20 n02 > n11^2), "
                f"got n20={s[2]}, n11={s[3]}, n02={s[4]}"
            )
        A, B, C = self.plane
        if A * s[0] + B * s[1] + C <= 0.0:
            raise InvalidValueError(
                f"ellipse center must be in front of the camera: 1/Zc = A xc + B yc + C = "
                f"{A * s[0] + B * s[1] + C} <= 0"
            )
        self._s = s

    @classmethod
    def from_circle(cls, cMo, center, normal, radius: float) -> Ellipse:
        """Image of the circle (object-frame ``center`` (3,) [m], ``normal`` (3,), ``radius`` [m]) seen from ``cMo``."""
        s, plane = project_circle(cMo, center, normal, radius)
        return cls._of_geometry(*s, plane=plane)

    @property
    def value(self) -> np.ndarray:
        """``(xc, yc, n20, n11, n02)``, shape (5,)."""
        return self._s.copy()

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrix (5, 6)."""
        xc, yc, n20, n11, n02 = self._s
        A, B, C = self.plane
        iZ = A * xc + B * yc + C
        return np.array(
            [
                [
                    -iZ,
                    0.0,
                    xc * iZ + 4.0 * (A * n20 + B * n11),
                    xc * yc + 4.0 * n11,
                    -1.0 - xc * xc - 4.0 * n20,
                    yc,
                ],
                [
                    0.0,
                    -iZ,
                    yc * iZ + 4.0 * (A * n11 + B * n02),
                    1.0 + yc * yc + 4.0 * n02,
                    -xc * yc - 4.0 * n11,
                    -xc,
                ],
                [
                    -2.0 * (A * n20 + B * n11),
                    0.0,
                    2.0 * ((iZ + A * xc) * n20 + B * xc * n11),
                    2.0 * (yc * n20 + xc * n11),
                    -4.0 * n20 * xc,
                    2.0 * n11,
                ],
                [
                    -A * n11 - B * n02,
                    -A * n20 - B * n11,
                    A * yc * n20 + (3.0 * iZ - C) * n11 + B * xc * n02,
                    3.0 * yc * n11 + xc * n02,
                    -yc * n20 - 3.0 * xc * n11,
                    n02 - n20,
                ],
                [
                    0.0,
                    -2.0 * (A * n11 + B * n02),
                    2.0 * ((iZ + B * yc) * n02 + A * yc * n11),
                    4.0 * yc * n02,
                    -2.0 * (yc * n11 + xc * n02),
                    -2.0 * n11,
                ],
            ]
        )
