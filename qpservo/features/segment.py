r"""Segment feature :math:`s = (x_c, y_c, l, \alpha)` or its normalized form
:math:`(x_c/l, y_c/l, 1/l, \alpha)`.

Source: Corke & Hutchinson / Chaumette's segment features as implemented by ViSP
``vpFeatureSegment::interaction`` (modules/visual_features/src/visual-feature/vpFeatureSegment.cpp).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, as_vector, flag, positive_depth
from ..errors import InvalidShapeError, InvalidValueError
from .base import Feature
from .points import MAX_NORMALIZED, MAX_PROJECTED, _check_normalized, _check_not_tiny
from .projection import transform_points


class Segment(Feature):
    r"""Image segments between normalized endpoints :math:`(x_1, y_1)`, :math:`(x_2, y_2)` at depths Z1, Z2.

    :math:`x_c = (x_1 + x_2)/2`, :math:`y_c = (y_1 + y_2)/2`, :math:`l = \|p_1 - p_2\|`,
    :math:`\alpha = \operatorname{atan2}(y_1 - y_2, x_1 - x_2)` (wrapped to [-pi, pi) in the error).
    With :math:`\lambda_1 = (Z_1 - Z_2)/(Z_1 Z_2)` and :math:`\lambda_2 = (Z_1 + Z_2)/(2 Z_1 Z_2)`:

    .. math::
        L_{x_c} &= [-\lambda_2,\ 0,\ \lambda_2 x_c - \lambda_1 l c/4,\ x_c y_c + l^2 cs/4,
                   \ -(1 + x_c^2 + l^2c^2/4),\ y_c] \\
        L_{y_c} &= [0,\ -\lambda_2,\ \lambda_2 y_c - \lambda_1 l s/4,\ 1 + y_c^2 + l^2s^2/4,
                   \ -x_c y_c - l^2cs/4,\ -x_c] \\
        L_l &= [\lambda_1 c,\ \lambda_1 s,\ \lambda_2 l - \lambda_1(x_c c + y_c s),
               \ l(x_c cs + y_c(1+s^2)),\ -l(x_c(1+c^2) + y_c cs),\ 0] \\
        L_\alpha &= [-\lambda_1 s/l,\ \lambda_1 c/l,\ \lambda_1(x_c s - y_c c)/l,
                    \ -x_c s^2 + y_c cs,\ x_c cs - y_c c^2,\ -1]

    (c, s = cos, sin alpha); the normalized form follows by the chain rule and matches ViSP's
    ``normalized`` branch. Vectorized over N segments: values stacked segment after segment (4N,).

    Args:
        x1, y1, x2, y2: normalized endpoint coordinates [-], scalars or (N,); endpoints distinct;
            |x|, |y| <= :data:`~qpservo.features.points.MAX_NORMALIZED` (pixels raise
            :class:`~qpservo.errors.InvalidValueError`: convert them with
            ``camera.pixel_to_normalized(u, v)``).
        Z1, Z2: endpoint depths [m], > 1e-150 (1/Z in L stays finite).
        normalized: use :math:`(x_c/l, y_c/l, 1/l, \alpha)` (Tahri's decoupled form).
    """

    angle_indices = (3,)
    angle_period = 4

    def __init__(self, x1, y1, Z1, x2, y2, Z2, normalized: bool = False):
        self._setup(x1, y1, Z1, x2, y2, Z2, normalized, bounded=True)

    def _setup(self, x1, y1, Z1, x2, y2, Z2, normalized, bounded: bool) -> None:
        """The checked segments; ``bounded``: refuse endpoints beyond
        :data:`~qpservo.features.points.MAX_NORMALIZED` (a measurement's normalized coordinates:
        pixels by mistake)."""
        vals = {k: as_vector(k, v) for k, v in dict(x1=x1, y1=y1, x2=x2, y2=y2).items()}
        n = max(a.shape[0] for a in vals.values())
        Z1 = positive_depth("Z1", as_vector("Z1", Z1))
        Z2 = positive_depth("Z2", as_vector("Z2", Z2))
        vals.update(Z1=Z1, Z2=Z2)
        for k, a in vals.items():
            if a.shape[0] not in (1, n):
                raise InvalidShapeError(f"Segment {k} has {a.shape[0]} entries, expected 1 or {n}")
            vals[k] = np.broadcast_to(a, (n,)).copy()
        self.x1, self.y1, self.x2, self.y2 = vals["x1"], vals["y1"], vals["x2"], vals["y2"]
        self.Z1, self.Z2 = vals["Z1"], vals["Z2"]
        if bounded:
            _check_normalized(np.column_stack([self.x1, self.y1, self.x2, self.y2]).reshape(-1), "Segment",
                              ("x1", "y1", "x2", "y2"), "segment")
        _check_not_tiny("Z1", self.Z1, "Segment", "m", "lambda1, lambda2")
        _check_not_tiny("Z2", self.Z2, "Segment", "m", "lambda1, lambda2")
        self.l = np.hypot(self.x1 - self.x2, self.y1 - self.y2)
        if np.any(self.l == 0.0):
            raise InvalidValueError(
                f"Segment endpoints must be distinct (length l = 0), got l = {self.l}"
            )
        self.xc = 0.5 * (self.x1 + self.x2)
        self.yc = 0.5 * (self.y1 + self.y2)
        self.alpha = np.arctan2(self.y1 - self.y2, self.x1 - self.x2)
        self.normalized = flag("normalized", normalized)
        self.n = n

    @classmethod
    def from_points(cls, cP1, cP2, normalized: bool = False) -> Segment:
        """Segments between camera-frame points ``cP1``, ``cP2`` (3,) or (N, 3) [m], in front of the
        camera. As :meth:`ImagePoint.from_points <qpservo.features.points.ImagePoint.from_points>`,
        the angle off the optical axis is not bounded (geometry, not a measurement) beyond the
        finiteness of the interaction matrix (|x|, |y| below 1e150), except in the ``normalized`` form,
        whose matrix grows as x^2 / l: it keeps the measurement's bound."""
        cP1 = as_finite("cP1", np.atleast_2d(cP1), shape=(None, 3))
        cP2 = as_finite("cP2", np.atleast_2d(cP2), shape=(cP1.shape[0], 3))
        Z1 = positive_depth("Z1", cP1[:, 2])
        Z2 = positive_depth("Z2", cP2[:, 2])
        _check_not_tiny("Z1", Z1, "Segment", "m", "lambda1, lambda2")
        _check_not_tiny("Z2", Z2, "Segment", "m", "lambda1, lambda2")
        with np.errstate(over="ignore"):  # an overflow is refused below, by name
            xy = np.column_stack([cP1[:, 0] / Z1, cP1[:, 1] / Z1, cP2[:, 0] / Z2, cP2[:, 1] / Z2])
        far = ~(np.abs(xy) < MAX_PROJECTED)
        if far.any():
            i, j = (int(k[0]) for k in np.nonzero(far))
            raise InvalidValueError(
                f"Segment endpoint {1 + j // 2} of segment {i} projects to {'xy'[j % 2]} = {xy[i, j]:.3g} "
                f"(X/Z, Y/Z) beyond {MAX_PROJECTED:g}: the interaction matrix would not be finite")
        if flag("normalized", normalized):
            wide = np.abs(xy) > MAX_NORMALIZED
            if wide.any():
                i, j = (int(k[0]) for k in np.nonzero(wide))
                end = xy[i, 2 * (j // 2) : 2 * (j // 2) + 2]
                raise InvalidValueError(
                    f"Segment endpoint {1 + j // 2} of segment {i} is {np.degrees(np.arctan(np.hypot(*end))):.1f} deg "
                    f"off the optical axis ({'xy'[j % 2]} = {'XY'[j % 2]}/Z = {xy[i, j]:.3g}, beyond +-{MAX_NORMALIZED:g}): "
                    "the normalized form's interaction matrix grows as x^2 / l and is kept to |x|, |y| <= 10 (84 "
                    "deg off the axis along each); use normalized=False (xc, yc, l, alpha), which takes any angle")
        segment = cls.__new__(cls)
        segment._setup(xy[:, 0], xy[:, 1], Z1, xy[:, 2], xy[:, 3], Z2, normalized, bounded=False)
        return segment

    @classmethod
    def from_pose(cls, cMo, oP1, oP2, normalized: bool = False) -> Segment:
        """Segments between object points ``oP1``, ``oP2`` (3,) or (N, 3) [m] seen from ``cMo`` (4, 4)."""
        cP1 = transform_points(cMo, oP1, ("cMo", "oP1"))
        cP2 = transform_points(cMo, oP2, ("cMo", "oP2"))
        return cls.from_points(cP1, cP2, normalized)

    def _signature(self) -> dict[str, object]:
        return {"normalized": self.normalized}

    @property
    def value(self) -> np.ndarray:
        """Stacked ``(xc, yc, l, alpha)`` or ``(xc/l, yc/l, 1/l, alpha)`` per segment, shape (4N,)."""
        if self.normalized:
            cols = [self.xc / self.l, self.yc / self.l, 1.0 / self.l, self.alpha]
        else:
            cols = [self.xc, self.yc, self.l, self.alpha]
        return np.column_stack(cols).reshape(-1)

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (4N, 6), as ViSP ``vpFeatureSegment::interaction``."""
        Z1, Z2 = self.Z1, self.Z2
        lam1 = (Z1 - Z2) / (Z1 * Z2)
        lam2 = (Z1 + Z2) / (2.0 * Z1 * Z2)
        c, s = np.cos(self.alpha), np.sin(self.alpha)
        L = np.zeros((self.n, 4, 6))
        if self.normalized:
            xn, yn, ln = self.xc / self.l, self.yc / self.l, 1.0 / self.l
            lam = -lam1 * ln
            zn_inv = lam2 * ln
            lc, ls = c / ln, s / ln
            xna = xn * c + yn * s
            L[:, 0] = np.column_stack(
                [
                    -zn_inv + lam * xn * c,
                    lam * xn * s,
                    lam1 * (xn * xna - c / 4.0),
                    s * c / 4.0 / ln - xn * xna * s / ln,
                    -ln * (1.0 + lc * lc / 4.0) + xn * xna * c / ln,
                    yn,
                ]
            )
            L[:, 1] = np.column_stack(
                [
                    lam * yn * c,
                    -zn_inv + lam * yn * s,
                    lam1 * (yn * xna - s / 4.0),
                    ln * (1.0 + ls * ls / 4.0) - yn * xna * s / ln,
                    -s * c / 4.0 / ln + yn * xna * c / ln,
                    -xn,
                ]
            )
            L[:, 2] = np.column_stack(
                [
                    lam * c * ln,
                    lam * s * ln,
                    -(zn_inv + lam * xna),
                    -yn - xna * s,
                    xn + xna * c,
                    np.zeros(self.n),
                ]
            )
            L[:, 3] = np.column_stack(
                [
                    -lam1 * s * ln,
                    lam1 * c * ln,
                    lam1 * (xn * s - yn * c),
                    (-xn * s * s + yn * c * s) / ln,
                    (xn * c * s - yn * c * c) / ln,
                    -np.ones(self.n),
                ]
            )
        else:
            xc, yc, l = self.xc, self.yc, self.l
            L[:, 0] = np.column_stack(
                [
                    -lam2,
                    np.zeros(self.n),
                    lam2 * xc - lam1 * l * c / 4.0,
                    xc * yc + l * l * c * s / 4.0,
                    -(1.0 + xc * xc + l * l * c * c / 4.0),
                    yc,
                ]
            )
            L[:, 1] = np.column_stack(
                [
                    np.zeros(self.n),
                    -lam2,
                    lam2 * yc - lam1 * l * s / 4.0,
                    1.0 + yc * yc + l * l * s * s / 4.0,
                    -xc * yc - l * l * c * s / 4.0,
                    -xc,
                ]
            )
            L[:, 2] = np.column_stack(
                [
                    lam1 * c,
                    lam1 * s,
                    lam2 * l - lam1 * (xc * c + yc * s),
                    l * (xc * c * s + yc * (1.0 + s * s)),
                    -l * (xc * (1.0 + c * c) + yc * c * s),
                    np.zeros(self.n),
                ]
            )
            L[:, 3] = np.column_stack(
                [
                    -lam1 * s / l,
                    lam1 * c / l,
                    lam1 * (xc * s - yc * c) / l,
                    -xc * s * s + yc * c * s,
                    xc * c * s - yc * c * c,
                    -np.ones(self.n),
                ]
            )
        return L.reshape(4 * self.n, 6)
