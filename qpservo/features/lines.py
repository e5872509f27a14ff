r"""Straight-line feature :math:`s = (\rho, \theta)`, :math:`x\cos\theta + y\sin\theta = \rho`.

Source: Espiau, Chaumette & Rives 1992, section 5.3; ViSP ``vpFeatureLine::interaction``
(modules/visual_features/src/visual-feature/vpFeatureLine.cpp).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, as_pose, as_vector
from ..errors import InvalidDepthError, InvalidShapeError
from .base import Feature
from .geometry import check_line_plane, project_line
from .points import _check_normalized


def _check_in_front(cMo, oP1, oP2) -> None:
    """Refuse line points (3,) or (N, 3) [m] that are not in front of the camera seen from ``cMo``."""
    cMo = as_pose("cMo", cMo)
    oP1 = np.atleast_2d(as_finite("oP1", oP1))
    oP2 = np.atleast_2d(as_finite("oP2", oP2))
    if oP1.shape[-1] != 3 or oP2.shape[-1] != 3:
        return  # project_line names the bad shape
    Z1 = oP1 @ cMo[2, :3] + cMo[2, 3]
    Z2 = oP2 @ cMo[2, :3] + cMo[2, 3]
    if np.any(Z1 <= 0.0) or np.any(Z2 <= 0.0):
        raise InvalidDepthError(
            f"line points must be in front of the camera (camera-frame Z > 0), got depths "
            f"Z1 = {Z1 if Z1.size > 1 else Z1[0]}, Z2 = {Z2 if Z2.size > 1 else Z2[0]} [m]"
        )


class Line(Feature):
    r"""Image lines :math:`(\rho, \theta)` of 3D lines lying on planes :math:`AX + BY + CZ + D = 0`.

    With :math:`\lambda_\rho = (A\rho\cos\theta + B\rho\sin\theta + C)/D` and
    :math:`\lambda_\theta = (A\sin\theta - B\cos\theta)/D` (ViSP ``vpFeatureLine``):

    .. math::
        L_\rho = [\lambda_\rho c,\ \lambda_\rho s,\ -\lambda_\rho\rho,\ (1+\rho^2)s,\ -(1+\rho^2)c,\ 0]

        L_\theta = [\lambda_\theta c,\ \lambda_\theta s,\ -\lambda_\theta\rho,\ -\rho c,\ -\rho s,\ -1]

    The parametrization is ambiguous, (rho, theta) and (-rho, theta + pi) are the same line; the
    matrix holds for both. :meth:`from_pose` picks a signed rho with theta the image direction of
    the line rotated by +90 degrees (see :func:`~qpservo.features.geometry.project_line`), so give the
    current and desired lines the same point order. theta is wrapped to [-pi, pi) in the error.

    Args:
        rho: signed distance of the image line to the principal point [-], scalar or (N,).
        theta: angle of its normal [rad], scalar or (N,).
        plane: ``(A, B, C, D)`` (4,) or (N, 4), a camera-frame plane holding each 3D line [-, m].
            It must not contain the optical center (:class:`InvalidValueError`,
            :func:`~qpservo.features.geometry.check_line_plane`): a zero normal, D = 0 (or
            |D| / |(A, B, C)| <= 1e-150 m) and a plane within a sine of 1e-6 of the line's
            interpretation plane (normal :math:`(\cos\theta, \sin\theta, -\rho)`: a plane through
            the optical center up to rounding) are refused.
    """

    angle_indices = (1,)
    angle_period = 2

    def __init__(self, rho, theta, plane):
        self._build(rho, theta, plane)

    def _build(self, rho, theta, plane, bounded: bool = True) -> None:
        """Check and store (``bounded``: a rho beyond any image is refused first, as pixels given by
        mistake; not for geometry projected far off the optical axis, :meth:`from_pose`)."""
        self.rho = as_vector("rho", rho)
        if bounded:
            _check_normalized(self.rho, "Line", ("rho",), "line", "divide a distance in pixels by the focal length px")
        self.theta = as_vector("theta", theta)
        n = self.rho.shape[0]
        if self.theta.shape[0] != n:
            raise InvalidShapeError(
                f"rho and theta must have the same length, got {n} and {self.theta.shape[0]}"
            )
        plane = np.atleast_2d(as_finite("plane", plane))
        if plane.shape == (1, 4) and n > 1:
            plane = np.repeat(plane, n, axis=0)
        if plane.shape != (n, 4):
            raise InvalidShapeError(f"plane must have shape (4,) or ({n}, 4), got {plane.shape}")
        # interpretation plane x cos(theta) + y sin(theta) = rho: normal (cos, sin, -rho)
        check_line_plane(plane, np.column_stack([np.cos(self.theta), np.sin(self.theta), -self.rho]))
        self.plane = plane
        self.n = n

    @classmethod
    def from_pose(cls, cMo, oP1, oP2, plane=None) -> Line:
        """Line through object points ``oP1``, ``oP2`` (3,) [m] seen from ``cMo`` (4, 4); optional object-frame
        ``plane`` (4,) holding it. Both points must be in front of the camera (camera-frame Z > 0,
        :class:`InvalidDepthError`). For several lines use :meth:`from_segments`."""
        _check_in_front(cMo, oP1, oP2)
        rho, theta, plane_c = project_line(cMo, oP1, oP2, plane)
        return cls._of_geometry(rho, theta, plane_c)

    @classmethod
    def from_segments(cls, cMo, oP1, oP2) -> Line:
        """Stacked lines through the rows of ``oP1``, ``oP2`` (N, 3) [m] (e.g. the edges of a square);
        every point in front of the camera (camera-frame Z > 0, :class:`InvalidDepthError`)."""
        oP1 = as_finite("oP1", np.atleast_2d(oP1), shape=(None, 3))
        oP2 = as_finite("oP2", np.atleast_2d(oP2), shape=(oP1.shape[0], 3))
        _check_in_front(cMo, oP1, oP2)
        rows = [project_line(cMo, a, b) for a, b in zip(oP1, oP2)]
        return cls._of_geometry([r[0] for r in rows], [r[1] for r in rows], np.array([r[2] for r in rows]))

    @property
    def value(self) -> np.ndarray:
        """Stacked ``(rho1, theta1, ..., rhoN, thetaN)``, shape (2N,)."""
        return np.column_stack([self.rho, self.theta]).reshape(-1)

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (2N, 6)."""
        A, B, C, D = self.plane.T
        r = self.rho
        c, s = np.cos(self.theta), np.sin(self.theta)
        lr = (A * r * c + B * r * s + C) / D
        lt = (A * s - B * c) / D
        L = np.zeros((self.n, 2, 6))
        L[:, 0, 0] = lr * c
        L[:, 0, 1] = lr * s
        L[:, 0, 2] = -lr * r
        L[:, 0, 3] = (1.0 + r * r) * s
        L[:, 0, 4] = -(1.0 + r * r) * c
        L[:, 1, 0] = lt * c
        L[:, 1, 1] = lt * s
        L[:, 1, 2] = -lt * r
        L[:, 1, 3] = -r * c
        L[:, 1, 4] = -r * s
        L[:, 1, 5] = -1.0
        return L.reshape(2 * self.n, 6)
