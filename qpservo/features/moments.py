r"""Image moments of a planar object and the moment-based features of Tahri & Chaumette 2005.

Moments :math:`m_{ij} = \iint x^i y^j\,dx\,dy` of a dense region (here a polygon, by Green's
theorem) or :math:`m_{ij} = \sum_k x_k^i y_k^j` of a set of points (discrete), the object lying on
the plane :math:`1/Z = A x + B y + C`. Their interaction matrices (Chaumette 2004, eq. 11 with
:math:`\delta = 1` dense, :math:`\delta = 0` discrete; ViSP ``vpFeatureMomentBasic``):

.. math::
    L_{m_{ij}} = \big[&-i(A m_{ij} + B m_{i-1,j+1} + C m_{i-1,j}) - \delta A m_{ij},\\
                      &-j(A m_{i+1,j-1} + B m_{ij} + C m_{i,j-1}) - \delta B m_{ij},\\
                      &(i+j+3\delta)(A m_{i+1,j} + B m_{i,j+1} + C m_{ij}) - \delta C m_{ij},\\
                      &(i+j+3\delta) m_{i,j+1} + j m_{i,j-1},\
                       -(i+j+3\delta) m_{i+1,j} - i m_{i-1,j},\
                       \ i m_{i-1,j+1} - j m_{i+1,j-1}\big]

Every feature below (centered moments, normalized center, normalized area, orientation,
invariants) is an algebraic function of the :math:`m_{ij}`, so its interaction matrix follows by
the chain rule. We carry each quantity as a value and its (6,) interaction row (forward-mode
differentiation, :class:`_Jet`), which gives exactly the matrices ViSP writes out by hand in
``vpFeatureMomentCentered``, ``vpFeatureMomentGravityCenterNormalized``,
``vpFeatureMomentAreaNormalized``, ``vpFeatureMomentAlpha`` and ``vpFeatureMomentCInvariant``.

Sources: Chaumette 2004, "Image moments: a general and useful set of features for visual
servoing", IEEE T-RO 20(4); Tahri & Chaumette 2005, "Point-based and region-based image moments
for visual servoing of planar objects", IEEE T-RO 21(6); ViSP 3.5 modules/core/src/tracking/moments
and modules/visual_features/src/visual-feature/vpFeatureMoment*.cpp.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from .._compiled import compiled
from .._validation import as_finite, flag, positive_depth, positive_number
from ..errors import InvalidShapeError, InvalidValueError, UnknownOptionError
from .base import Feature, wrap_angle
from .geometry import inverse_depth_plane, polygon_plane, project_polygon
from .points import _check_normalized
from .projection import transform_points


class _Jet:
    """A scalar and its interaction row (6,): ``value`` and ``rate`` with d(value)/dt = rate @ v."""

    __slots__ = ("value", "rate")

    def __init__(self, value: float, rate: np.ndarray):
        self.value = float(value)
        self.rate = rate

    @staticmethod
    def _lift(other) -> _Jet:
        return other if isinstance(other, _Jet) else _Jet(other, np.zeros(6))

    def __add__(self, other) -> _Jet:
        o = self._lift(other)
        return _Jet(self.value + o.value, self.rate + o.rate)

    __radd__ = __add__

    def __neg__(self) -> _Jet:
        return _Jet(-self.value, -self.rate)

    def __sub__(self, other) -> _Jet:
        return self + (-self._lift(other))

    def __rsub__(self, other) -> _Jet:
        return self._lift(other) - self

    def __mul__(self, other) -> _Jet:
        o = self._lift(other)
        return _Jet(self.value * o.value, self.rate * o.value + o.rate * self.value)

    __rmul__ = __mul__

    def __truediv__(self, other) -> _Jet:
        o = self._lift(other)
        q = self.value / o.value
        return _Jet(q, (self.rate - q * o.rate) / o.value)

    def __rtruediv__(self, other) -> _Jet:
        return self._lift(other) / self

    def __pow__(self, k: float) -> _Jet:
        if k == 0:  # x^0 = 1 everywhere, also at x = 0 (where k x^(k-1) is 0 * inf)
            return _Jet(1.0, np.zeros(6))
        return _Jet(self.value**k, k * self.value ** (k - 1) * self.rate)

    def sqrt(self) -> _Jet:
        r = math.sqrt(self.value)
        return _Jet(r, 0.5 * self.rate / r)


def _atan2(y: _Jet, x: _Jet) -> _Jet:
    d = x.value**2 + y.value**2
    return _Jet(math.atan2(y.value, x.value), (x.value * y.rate - y.value * x.rate) / d)


def polygon_moments(x, y, order: int) -> np.ndarray:
    r"""Moments :math:`m_{pq}` (order+1, order+1) of the filled polygon with vertices (x, y) (N,), p+q <= order.

    Green's theorem in Steger's closed form (1996), for vertices :math:`k` and :math:`k-1`:

    .. math::
        m_{pq} = \frac{1}{(p+q+2)(p+q+1)\binom{p+q}{p}} \sum_k (x_{k-1} y_k - x_k y_{k-1})
        \sum_{i=0}^{p}\sum_{j=0}^{q} \binom{i+j}{i}\binom{p+q-i-j}{p-i}
        x_k^i x_{k-1}^{p-i} y_k^j y_{k-1}^{q-j}

    The sign is fixed so that :math:`m_{00}` (the area) is positive for either vertex order.
    Entries with p+q > order are 0.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    xp, yp = np.roll(x, 1), np.roll(y, 1)
    cross = xp * y - x * yp
    xk = x[None, :] ** np.arange(order + 1)[:, None]  # xk[i] = x_k^i
    xl = xp[None, :] ** np.arange(order + 1)[:, None]
    yk = y[None, :] ** np.arange(order + 1)[:, None]
    yl = yp[None, :] ** np.arange(order + 1)[:, None]
    m = np.zeros((order + 1, order + 1))
    for p in range(order + 1):
        for q in range(order + 1 - p):
            acc = np.zeros_like(x)
            for i in range(p + 1):
                for j in range(q + 1):
                    acc += (
                        math.comb(i + j, i)
                        * math.comb(p + q - i - j, p - i)
                        * (xk[i] * xl[p - i] * yk[j] * yl[q - j])
                    )
            m[p, q] = (cross @ acc) / ((p + q + 2) * (p + q + 1) * math.comb(p + q, p))
    return m if m[0, 0] >= 0.0 else -m


@compiled
def _touching_edges(x, y, tol) -> tuple:
    """``(i, j)`` of the first pair of non-adjacent edges of the closed polygon (x, y) (N,) that cross
    or touch (edge k joins vertices k and k+1; an orientation within ``tol`` counts as on the line),
    ``(-1, -1)`` for a simple polygon, whose non-adjacent edges never meet. One pass over the pairs,
    no temporaries."""
    n = x.shape[0]
    for i in range(n):
        ax, ay = x[i], y[i]
        bx, by = x[(i + 1) % n], y[(i + 1) % n]
        for j in range(i + 2, n):
            if i == 0 and j == n - 1:  # edges 0 and N-1 share vertex 0
                continue
            cx, cy = x[j], y[j]
            dx, dy = x[(j + 1) % n], y[(j + 1) % n]
            o1 = (bx - ax) * (cy - ay) - (by - ay) * (cx - ax)
            o2 = (bx - ax) * (dy - ay) - (by - ay) * (dx - ax)
            o3 = (dx - cx) * (ay - cy) - (dy - cy) * (ax - cx)
            o4 = (dx - cx) * (by - cy) - (dy - cy) * (bx - cx)
            s1 = 0 if abs(o1) <= tol else (1 if o1 > 0 else -1)
            s2 = 0 if abs(o2) <= tol else (1 if o2 > 0 else -1)
            s3 = 0 if abs(o3) <= tol else (1 if o3 > 0 else -1)
            s4 = 0 if abs(o4) <= tol else (1 if o4 > 0 else -1)
            if s1 * s2 > 0 or s3 * s4 > 0:
                continue
            if s1 == 0 and s2 == 0:  # collinear: they meet where their extents overlap
                if (max(ax, bx) < min(cx, dx) or max(cx, dx) < min(ax, bx)
                        or max(ay, by) < min(cy, dy) or max(cy, dy) < min(ay, by)):
                    continue
            return i, j
    return -1, -1


def _crossing_edges(x: np.ndarray, y: np.ndarray) -> tuple[int, int] | None:
    """The first pair ``(i, j)`` of non-adjacent edges of the closed polygon (x, y) (N,) that cross
    or touch (edge k joins vertices k and k+1; within 1e-12 of the polygon's squared size), or None
    for a simple polygon."""
    if x.shape[0] < 4:
        return None  # a triangle's edges are all adjacent
    size = max(float(np.ptp(x)), float(np.ptp(y)))
    i, j = _touching_edges(np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(y, dtype=float),
                           1e-12 * size * size)
    return None if i < 0 else (int(i), int(j))


def point_moments(x, y, order: int) -> np.ndarray:
    r"""Discrete moments :math:`m_{pq} = \sum_k x_k^p y_k^q` (order+1, order+1), p+q <= order."""
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    powers = np.arange(order + 1)
    m = (x[None, :] ** powers[:, None]) @ (y[None, :] ** powers[:, None]).T
    return np.where(np.add.outer(powers, powers) <= order, m, 0.0)


class ImageMoments(Feature):
    r"""Raw image moments :math:`m_{ij}`, i+j <= ``order``, of a planar object and their interaction matrices.

    As a :class:`Feature` its value is every :math:`m_{ij}` with i + j <= order in the order
    (0,0), (1,0), (0,1), (2,0), (1,1), (0,2), ... The higher-level features take it as input.

    Args:
        x, y: normalized image coordinates (N,) of the polygon vertices (``kind="polygon"``, N >= 3,
            in order around the contour, either direction: a self-intersecting polygon, whose edges
            cross, raises :class:`InvalidValueError`) or of the points (``kind="points"``).
        plane: ``(A, B, C)`` [1/m] of the object's plane :math:`1/Z = Ax + By + C`; the object must
            be in front of the camera, 1/Z > 0 at every vertex or point (:class:`InvalidValueError`).
        kind: ``"polygon"`` (dense region, ViSP ``DENSE_POLYGON``) or ``"points"`` (``DISCRETE``).
        order: highest moment order exposed (>= 3 for the invariants; one more is computed for L).
    """

    KINDS: ClassVar[tuple[str, ...]] = ("polygon", "points")

    def __init__(self, x, y, plane, kind: str = "polygon", order: int = 3):
        self._build(x, y, plane, kind, order)

    def _build(self, x, y, plane, kind: str, order: int, bounded: bool = True) -> None:
        """Check and store (``bounded``: x, y beyond any image are refused first, as pixels given by
        mistake; not for geometry, :meth:`_of_geometry`)."""
        if kind not in self.KINDS:
            raise UnknownOptionError("moment object kind", kind, self.KINDS)
        if int(order) != order or order < 0:
            raise InvalidValueError(f"moment order must be a non-negative integer, got {order}")
        self.x = as_finite("x", x, ndim=1).copy()
        self.y = as_finite("y", y, shape=self.x.shape).copy()
        if bounded:  # a measurement in pixels, by mistake
            _check_normalized(np.column_stack([self.x, self.y]).reshape(-1), "ImageMoments", ("x", "y"),
                              "vertex" if kind == "polygon" else "point")
        self.plane = as_finite("plane", plane, shape=(3,)).copy()
        need = 3 if kind == "polygon" else 1
        if self.x.shape[0] < need:
            raise InvalidShapeError(
                f"a {kind} moment object needs at least {need} vertices, got {self.x.shape[0]}"
            )
        self.kind = kind
        self.order = int(order)
        self.delta = 1 if kind == "polygon" else 0
        if kind == "polygon":
            crossing = _crossing_edges(self.x, self.y)
            if crossing is not None:
                i, j = crossing
                n = self.x.shape[0]
                raise InvalidValueError(
                    f"polygon edges {i} (vertices {i}-{(i + 1) % n}) and {j} (vertices {j}-{(j + 1) % n}) "
                    f"cross: a self-intersecting polygon has no filled-region moments (Green's theorem "
                    f"counts its loops with opposite signs); give the vertices in order around the "
                    f"contour, x = {self.x}, y = {self.y}"
                )
        compute = polygon_moments if kind == "polygon" else point_moments
        self.m = compute(self.x, self.y, self.order + 1)
        if kind == "polygon" and self.m[0, 0] <= 0.0:
            raise InvalidValueError(
                f"polygon has zero area (its vertices are collinear or repeated): x = {self.x}, y = {self.y}"
            )
        inv_z = self.plane[0] * self.x + self.plane[1] * self.y + self.plane[2]
        if np.any(inv_z <= 0.0):
            what = "vertices" if kind == "polygon" else "points"
            raise InvalidValueError(
                f"the object must be in front of the camera: 1/Z = A x + B y + C must be > 0 at "
                f"every one of its {what}, got {inv_z} for plane (A, B, C) = {self.plane}"
            )
        self._L = self._moment_rates()
        self._mu: dict[tuple[int, int], _Jet] | None = None

    @classmethod
    def from_polygon(cls, cMo, oP, order: int = 3) -> ImageMoments:
        """Dense moments of the planar polygon with object-frame vertices ``oP`` (N, 3) [m] seen from ``cMo``."""
        x, y, plane = project_polygon(cMo, oP)
        return cls._of_geometry(x, y, plane, "polygon", order)

    @classmethod
    def from_points(cls, cMo, oP, order: int = 3) -> ImageMoments:
        """Discrete moments of coplanar object points ``oP`` (N >= 3, 3) [m] seen from ``cMo``."""
        cP = transform_points(cMo, as_finite("oP", oP, shape=(None, 3)), ("cMo", "oP"))
        Z = positive_depth("Z", cP[:, 2])
        plane = inverse_depth_plane(polygon_plane(cP))  # raises if the plane holds the optical center
        return cls._of_geometry(cP[:, 0] / Z, cP[:, 1] / Z, plane, "points", order)

    def _moment_rates(self) -> np.ndarray:
        """Interaction rows ``L[i, j]`` (6,) of :math:`m_{ij}` for i+j <= order (Chaumette 2004, eq. 11)."""
        A, B, C = self.plane
        d = self.delta
        n = self.order + 1
        mm = self.m

        def m(i: int, j: int) -> float:
            return mm[i, j] if i >= 0 and j >= 0 else 0.0

        L = np.zeros((n, n, 6))
        for i in range(n):
            for j in range(n - i):
                k = i + j + 3 * d
                L[i, j] = (
                    -i * (A * m(i, j) + B * m(i - 1, j + 1) + C * m(i - 1, j)) - d * A * m(i, j),
                    -j * (A * m(i + 1, j - 1) + B * m(i, j) + C * m(i, j - 1)) - d * B * m(i, j),
                    k * (A * m(i + 1, j) + B * m(i, j + 1) + C * m(i, j)) - d * C * m(i, j),
                    k * m(i, j + 1) + j * m(i, j - 1),
                    -k * m(i + 1, j) - i * m(i - 1, j),
                    i * m(i - 1, j + 1) - j * m(i + 1, j - 1),
                )
        return L

    def _indices(self) -> list[tuple[int, int]]:
        return [(s - j, j) for s in range(self.order + 1) for j in range(s + 1)]

    def moment(self, i: int, j: int) -> float:
        r""":math:`m_{ij}` for i + j <= order."""
        if i < 0 or j < 0 or i + j > self.order:
            raise InvalidValueError(f"moment ({i}, {j}) outside orders 0..{self.order}")
        return float(self.m[i, j])

    def jet(self, i: int, j: int) -> _Jet:
        r""":math:`m_{ij}` with its interaction row (6,)."""
        self.moment(i, j)
        return _Jet(self.m[i, j], self._L[i, j].copy())

    def centered_jets(self) -> dict[tuple[int, int], _Jet]:
        r"""Centered moments :math:`\mu_{pq} = \sum_{k,l}\binom{p}{k}\binom{q}{l}(-x_g)^{p-k}(-y_g)^{q-l} m_{kl}`, p+q <= order.

        Returned with their interaction rows, keyed by (p, q); :math:`x_g = m_{10}/m_{00}`.
        """
        if self._mu is not None:
            return self._mu
        m00 = self.jet(0, 0)
        nxg = -self.jet(1, 0) / m00
        nyg = -self.jet(0, 1) / m00
        mu = {}
        for p, q in self._indices():
            acc = _Jet(0.0, np.zeros(6))
            for k in range(p + 1):
                for l in range(q + 1):
                    coef = math.comb(p, k) * math.comb(q, l)
                    acc = acc + coef * (nxg ** (p - k)) * (nyg ** (q - l)) * self.jet(k, l)
            mu[(p, q)] = acc
        self._mu = mu
        return mu

    def area_jet(self) -> _Jet:
        r"""Area a: :math:`m_{00}` (polygon) or :math:`\mu_{20} + \mu_{02}` (points), as ViSP."""
        if self.kind == "polygon":
            return self.jet(0, 0)
        mu = self.centered_jets()
        return mu[(2, 0)] + mu[(0, 2)]

    @property
    def area(self) -> float:
        """Area a [-] (see :meth:`area_jet`): pass it as ``area_desired`` of the desired object."""
        return self.area_jet().value

    def _signature(self) -> dict[str, object]:
        return {"kind": self.kind}

    @property
    def value(self) -> np.ndarray:
        """Every :math:`m_{ij}`, i + j <= order, shape ((order+1)(order+2)/2,)."""
        return np.array([self.m[i, j] for i, j in self._indices()])

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrices of the moments, stacked as ``value`` (k, 6)."""
        return np.array([self._L[i, j] for i, j in self._indices()])


def _check_moments(moments, need: int) -> ImageMoments:
    if not isinstance(moments, ImageMoments):
        raise InvalidShapeError(f"expected ImageMoments, got {type(moments).__name__}")
    if moments.order < need:
        raise InvalidValueError(
            f"this feature needs moments up to order {need}, got order {moments.order}"
        )
    return moments


_ISOTROPY_TOL = 1e-12  # relative: I1 <= tol * I3^2 means isotropic second-order moments
_SPREAD_TOL = 1e-12  # relative: mu20 + mu02 <= tol * (m20 + m02) means coincident points


def _check_spread(moments: ImageMoments, what: str) -> None:
    """Refuse discrete moments of fewer than 2 distinct points: their area mu20 + mu02 is 0 and the
    normalized area, center, orientation and invariants divide by it."""
    if moments.kind != "points":
        return  # a polygon of positive area (checked by ImageMoments) has mu20 + mu02 > 0
    n = moments.x.shape[0]
    if n < 2:
        raise InvalidShapeError(
            f"{what} of kind='points' moments needs at least 2 distinct points, got {n} point"
        )
    spread = moments.m[2, 0] + moments.m[0, 2]
    if moments.area <= _SPREAD_TOL * spread:
        raise InvalidValueError(
            f"{what} of kind='points' moments needs at least 2 distinct points: the {n} points "
            f"coincide (area mu20 + mu02 = {moments.area:.3g})"
        )


def _check_oriented(moments: ImageMoments, what: str) -> None:
    r"""Refuse an isotropic object (:math:`\mu_{20} = \mu_{02}`, :math:`\mu_{11} = 0`: a disc, a
    square, a regular polygon), whose orientation alpha is undefined."""
    mu = moments.centered_jets()
    I1 = (mu[(2, 0)].value - mu[(0, 2)].value) ** 2 + 4.0 * mu[(1, 1)].value ** 2
    I3 = mu[(2, 0)].value + mu[(0, 2)].value
    if I1 <= _ISOTROPY_TOL * I3**2:
        raise InvalidValueError(
            f"the orientation alpha of {what} is undefined: its second-order moments are isotropic "
            f"(mu20 = mu02 and mu11 = 0, I1 = (mu20 - mu02)^2 + 4 mu11^2 = {I1:.3g}, as for a disc "
            f"or a square); control the rotation about the optical axis with another feature"
        )


def _positive(name: str, value: float) -> float:
    value = float(as_finite(name, value, shape=()))
    if value <= 0.0:
        raise InvalidValueError(f"{name} must be > 0, got {value}")
    return value


class _JetFeature(Feature):
    """A feature whose components are jets (value + interaction row), computed once: a control step
    asks for both ``value`` (the error) and ``interaction_matrix``, and the moments do not change."""

    _cache: list[_Jet] | None = None

    def _jets(self) -> list[_Jet]:
        raise NotImplementedError

    def _computed(self) -> list[_Jet]:
        if self._cache is None:
            self._cache = self._jets()
        return self._cache

    @property
    def value(self) -> np.ndarray:
        """Feature value (k,) (see the class docstring)."""
        return np.array([j.value for j in self._computed()])

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrix (k, 6), chain rule of Chaumette 2004 eq. 11 (see the module docstring)."""
        return np.array([j.rate for j in self._computed()])


class MomentArea(_JetFeature):
    r"""Normalized area :math:`a_n = Z^* \sqrt{a^*/a}` (1,), as ViSP ``vpFeatureMomentAreaNormalized``.

    Controls the depth: :math:`a_n = Z^*` at the desired pose.

    Args:
        moments: :class:`ImageMoments` of the current object.
        area_desired: desired area :math:`a^*` > 0 (``desired_moments.area``).
        depth_desired: desired depth :math:`Z^*` [m] > 0.
    """

    def __init__(self, moments: ImageMoments, area_desired: float, depth_desired: float):
        self.moments = _check_moments(moments, 0)
        if moments.kind == "points":
            _check_moments(moments, 2)
            _check_spread(moments, type(self).__name__)
        self.area_desired = _positive("area_desired", area_desired)
        self.depth_desired = _positive("depth_desired", depth_desired)

    def _signature(self) -> dict[str, object]:
        return {"moments kind": self.moments.kind, "area_desired": self.area_desired,
                "depth_desired [m]": self.depth_desired}

    def _jets(self) -> list[_Jet]:
        a = self.moments.area_jet()
        return [self.depth_desired * math.sqrt(self.area_desired) / a.sqrt()]


class MomentCenter(MomentArea):
    r"""Normalized center of gravity :math:`(x_n, y_n) = a_n (x_g, y_g)` (2,), as ViSP
    ``vpFeatureMomentGravityCenterNormalized``. Same arguments as :class:`MomentArea`."""

    def _jets(self) -> list[_Jet]:
        (an,) = super()._jets()
        return self._center(an)

    def _center(self, an: _Jet) -> list[_Jet]:
        """:math:`(a_n x_g, a_n y_g)` for the normalized area jet ``an``."""
        m00 = self.moments.jet(0, 0)
        return [an * self.moments.jet(1, 0) / m00, an * self.moments.jet(0, 1) / m00]


def _half_turn(e: np.ndarray, index: int, symmetric: bool) -> np.ndarray:
    """``e`` with its alpha component ``e[index]`` [rad] wrapped to [-pi/2, pi/2) when ``symmetric``
    (an orientation defined modulo pi: :func:`~qpservo.features.base.wrap_angle` of twice the angle)."""
    if symmetric:
        e[index] = 0.5 * wrap_angle(2.0 * e[index])
    return e


class MomentAlpha(_JetFeature):
    r"""Orientation :math:`\alpha = \tfrac12 \operatorname{atan2}(2\mu_{11}, \mu_{20} - \mu_{02})` (1,) [rad].

    As ViSP ``vpMomentAlpha`` / ``vpFeatureMomentAlpha``: alone it lies in (-pi/2, pi/2]; with a
    ``reference`` (the desired object) it is extended to (-pi, pi] by comparing the third-order
    centered moments rotated by :math:`\alpha - \alpha_{ref}` with the reference ones and adding pi
    where they match them better negated (their dot product is negative; ViSP adds pi on any one sign
    change, which perspective alone does to a moment near zero): a third-order moment takes part when
    it exceeds ``threshold`` (finite, >= 0) in magnitude, in the reference and rotated. Unlike ViSP's absolute
    1e-6 on :math:`\mu_{pq}` (``vpMomentAlpha``, for dense and discrete objects alike), the
    threshold is applied to the scale-free :math:`\mu_3 / a^{5/2}` for a polygon
    (:math:`\mu_{pq} \sim s^{p+q+2}`, :math:`a = m_{00} \sim s^2`) and :math:`\mu_3 / a^{3/2}` for
    points (:math:`\mu_{pq} \sim s^{p+q}`, :math:`a = \mu_{20} + \mu_{02} \sim s^2`), so the
    decision does not depend on the object's image size, i.e. its depth.
    Wrapped to [-pi, pi) in the error (ViSP).

    ``symmetric=True`` is for a centrally symmetric object (a rectangle, an ellipse, a parallelogram):
    its orientation is defined modulo pi only, so the error is wrapped to [-pi/2, pi/2) and the
    reference's sign test is not applied (its third-order moments vanish: noise would decide it).
    With the default, ViSP's, an object at alpha = -88 deg servoed to 85 deg reads an error of
    -173 deg and turns the long way; with ``symmetric=True`` it reads +7 deg.

    Alpha is undefined for an isotropic object (:math:`\mu_{20} = \mu_{02}` and
    :math:`\mu_{11} = 0` within a relative 1e-12, :math:`I_1 \le 10^{-12} I_3^2` as in
    :class:`MomentInvariants`: a disc, a square) and for discrete moments of fewer than 2 distinct
    points, current or reference: :class:`InvalidValueError` (:class:`InvalidShapeError` for a
    single point).
    """

    angle_indices = (0,)

    def __init__(
        self, moments: ImageMoments, reference: ImageMoments | None = None, threshold: float = 1e-6,
        symmetric: bool = False,
    ):
        self.symmetric = flag("symmetric", symmetric)
        if self.symmetric:
            reference = None  # alpha modulo pi: nothing to extend
        self.moments = _check_moments(moments, 3 if reference is not None else 2)
        self.reference = None if reference is None else _check_moments(reference, 3)
        self.threshold = positive_number("MomentAlpha threshold [-] (on the normalized mu3)", threshold,
                                         allow_zero=True)
        _check_spread(self.moments, "MomentAlpha")
        _check_oriented(self.moments, "the object")
        if self.reference is not None:
            _check_spread(self.reference, "the MomentAlpha reference")
            _check_oriented(self.reference, "the reference object")

    def _signature(self) -> dict[str, object]:
        # not symmetric: it sets how the current error is wrapped, the values compare either way
        return {"moments kind": self.moments.kind}

    def wrap_error(self, e: np.ndarray) -> np.ndarray:
        """``alpha - alpha*`` (1,) [rad] wrapped to [-pi, pi) (to [-pi/2, pi/2) when ``symmetric``)."""
        return _half_turn(super().wrap_error(e), 0, self.symmetric)

    @staticmethod
    def _alpha(mu) -> _Jet:
        return 0.5 * _atan2(2.0 * mu[(1, 1)], mu[(2, 0)] - mu[(0, 2)])

    @staticmethod
    def _mu3(moments: ImageMoments, mu) -> np.ndarray:
        r"""Scale-free third-order moments (4,): :math:`\mu_{30}, \mu_{21}, \mu_{12}, \mu_{03}` over
        :math:`a^{5/2}` (polygon: :math:`\mu_3 \sim s^5`) or :math:`a^{3/2}` (points: :math:`s^3`)."""
        scale = moments.area ** (2.5 if moments.kind == "polygon" else 1.5)
        return (
            np.array([mu[(3, 0)].value, mu[(2, 1)].value, mu[(1, 2)].value, mu[(0, 3)].value])
            / scale
        )

    def _jets(self) -> list[_Jet]:
        mu = self.moments.centered_jets()
        alpha = self._alpha(mu)
        if self.reference is None:
            return [alpha]
        mu_ref = self.reference.centered_jets()
        alpha_ref = self._alpha(mu_ref).value
        ref3 = self._mu3(self.reference, mu_ref)
        cur3 = self._mu3(self.moments, mu)
        # third-order moments of the current object rotated by alpha - alpha_ref (ViSP vpMomentAlpha)
        c, s = math.cos(alpha.value - alpha_ref), math.sin(alpha.value - alpha_ref)
        r11, r12, r21, r22 = c, s, -s, c
        mu3 = dict(zip([(3, 0), (2, 1), (1, 2), (0, 3)], cur3))
        rot = []
        for i, j in [(3, 0), (2, 1), (1, 2), (0, 3)]:
            acc = 0.0
            for k in range(i + 1):
                for l in range(j + 1):
                    acc += (
                        math.comb(i, k)
                        * math.comb(j, l)
                        * r11**k
                        * r21**l
                        * r12 ** (i - k)
                        * r22 ** (j - l)
                        * mu3[(k + l, i + j - k - l)]
                    )
            rot.append(acc)
        rot = np.array(rot)
        # alpha + pi negates every third-order moment: the branch whose moments are nearer the
        # reference's is kept (least squares over the moments above the threshold in both). ViSP adds
        # pi when any one of them changes sign, which perspective alone does to a moment near zero.
        used = (np.abs(rot) > self.threshold) & (np.abs(ref3) > self.threshold)
        flip = float(np.dot(rot[used], ref3[used])) < 0.0
        if flip:
            alpha = alpha + (np.pi if alpha.value < 0.0 else -np.pi)
        return [alpha]


class MomentInvariants(_JetFeature):
    r"""Two moment invariants (2,) for the out-of-plane rotations, as ViSP ``vpMomentCInvariant``
    (Tahri & Chaumette 2005).

    With :math:`c_1 = \mu_{20} - \mu_{02}`, :math:`s_1 = 2\mu_{11}`, :math:`c_2 = \mu_{03} - 3\mu_{21}`,
    :math:`s_2 = \mu_{30} - 3\mu_{12}`, :math:`c_3 = c_1^2 - s_1^2`, :math:`s_3 = 2 s_1 c_1`,
    :math:`I_1 = c_1^2 + s_1^2`, :math:`I_2 = c_2^2 + s_2^2`, :math:`I_3 = \mu_{20} + \mu_{02}`:

    - ``"sxsy"`` (default; the pair ViSP's planar tutorials ``servoMomentPolygon.cpp`` and
      ``servoMomentImage.cpp`` select, ``(1 << 10) | (1 << 11)``):
      :math:`s_x = (c_2 c_3 + s_2 s_3)/K`, :math:`s_y = (s_2 c_3 - c_2 s_3)/K`,
      :math:`K = I_1 I_3^{3/2} / \sqrt{a}`. Invariant to image translation and scale; under a
      rotation of the image by phi (alpha turns by +phi), :math:`(s_x, s_y)` turns by -phi like a
      2D vector: :math:`s_x + i s_y = (c_2 + i s_2)\,\overline{(c_1 + i s_1)^2}`, a third-order
      harmonic (3 phi) against the square of the second-order one (4 phi). So it couples with
      :math:`\omega_z`, which alpha controls.
    - ``"pxpy"``: :math:`p_x = I_1 / I_3^2`, :math:`p_y = a I_2 / I_3^3`, invariant to image
      translation, scale and rotation. At a fronto-parallel pose their rows of L are zero in v and
      :math:`\omega_z`; their :math:`\omega_x, \omega_y` columns vanish only for a centrally
      symmetric object (a rectangle) centred on the optical axis, and are otherwise not zero if
      often smaller than sxsy's (the 4-vertex test polygon 1 m ahead: 0.054 against 0.13). Where
      they vanish the servo ends slowly: prefer ``sxsy`` for a fronto-parallel goal, as ViSP's
      tutorials do.

    For ``kind="points"`` moments (:math:`\mu_{pq}` scaling as :math:`s^{p+q}`, not
    :math:`s^{p+q+2}`) we drop the area factor a (set a = 1) so that the features stay scale
    invariant; ViSP keeps :math:`a = \mu_{20} + \mu_{02}` there, which makes its discrete
    :math:`s_x, s_y, p_y` depend on the depth.

    ``sxsy`` is undefined for an object with :math:`I_1 = 0` (isotropic second-order moments, a disc
    or a square): :class:`InvalidValueError`. Both need discrete moments of at least 2 distinct
    points (:math:`I_3 > 0`).
    """

    KINDS: ClassVar[tuple[str, ...]] = ("sxsy", "pxpy")

    def __init__(self, moments: ImageMoments, kind: str = "sxsy"):
        if kind not in self.KINDS:
            raise UnknownOptionError("moment invariant kind", kind, self.KINDS)
        self.moments = _check_moments(moments, 3)
        self.kind = kind
        _check_spread(moments, "MomentInvariants")
        if kind == "sxsy":
            mu = moments.centered_jets()
            I1 = (mu[(2, 0)].value - mu[(0, 2)].value) ** 2 + 4.0 * mu[(1, 1)].value ** 2
            I3 = mu[(2, 0)].value + mu[(0, 2)].value
            if I1 <= _ISOTROPY_TOL * I3**2:
                raise InvalidValueError(
                    f"sx, sy are undefined for isotropic second-order moments (I1 = {I1:.3g}); use kind='pxpy'"
                )

    def _signature(self) -> dict[str, object]:
        return {"moments kind": self.moments.kind, "kind": self.kind}

    def _jets(self) -> list[_Jet]:
        mu = self.moments.centered_jets()
        a = self.moments.area_jet() if self.moments.kind == "polygon" else _Jet(1.0, np.zeros(6))
        c1 = mu[(2, 0)] - mu[(0, 2)]
        s1 = 2.0 * mu[(1, 1)]
        c2 = mu[(0, 3)] - 3.0 * mu[(2, 1)]
        s2 = mu[(3, 0)] - 3.0 * mu[(1, 2)]
        I1 = c1 * c1 + s1 * s1
        I3 = mu[(2, 0)] + mu[(0, 2)]
        if self.kind == "pxpy":
            I2 = c2 * c2 + s2 * s2
            return [I1 / I3**2, a * I2 / I3**3]
        c3 = c1 * c1 - s1 * s1
        s3 = 2.0 * s1 * c1
        K = I1 * I3**1.5 / a.sqrt()
        return [(c2 * c3 + s2 * s3) / K, (s2 * c3 - c2 * s3) / K]


class MomentCommon(_JetFeature):
    r"""The six moment features of Tahri & Chaumette 2005 for a planar object, stacked (6,):
    :math:`(x_n, y_n, a_n, i_1, i_2, \alpha)`, as ViSP ``vpFeatureMomentCommon`` used in
    ``servoMomentPolygon.cpp``: the normalized center and area control the translation, the two
    invariants (``"sxsy"`` or ``"pxpy"``) the out-of-plane rotations and alpha the rotation about
    the optical axis. Build the desired with the same ``area_desired``/``depth_desired`` (see
    :meth:`pair`). Undefined, as alpha, for an isotropic object (a disc, a square):
    :class:`InvalidValueError` with either invariants.
    """

    angle_indices = (5,)

    def __init__(
        self,
        moments: ImageMoments,
        area_desired: float,
        depth_desired: float,
        invariants: str = "sxsy",
        reference: ImageMoments | None = None,
        symmetric: bool = False,
    ):
        self.center = MomentCenter(moments, area_desired, depth_desired)
        self.invariants = MomentInvariants(moments, invariants)
        self.alpha = MomentAlpha(moments, reference, symmetric=symmetric)

    @classmethod
    def pair(
        cls,
        moments: ImageMoments,
        desired: ImageMoments,
        depth_desired: float,
        invariants: str = "sxsy",
        symmetric: bool = False,
    ) -> tuple[MomentCommon, MomentCommon]:
        """Current and desired features; the desired moments give a* and the alpha reference
        (``symmetric``: see :class:`MomentAlpha`)."""
        cur = cls(moments, desired.area, depth_desired, invariants, reference=desired, symmetric=symmetric)
        des = cls(desired, desired.area, depth_desired, invariants, reference=None, symmetric=symmetric)
        return cur, des

    def _signature(self) -> dict[str, object]:
        return {**self.center._signature(), "invariants": self.invariants.kind}

    def wrap_error(self, e: np.ndarray) -> np.ndarray:
        """An error (6,) with alpha wrapped as :class:`MomentAlpha`'s."""
        return _half_turn(super().wrap_error(e), 5, self.alpha.symmetric)

    def _jets(self) -> list[_Jet]:
        (an,) = MomentArea._jets(self.center)  # computed once for xn, yn and an
        return [*self.center._center(an), an, *self.invariants._jets(), *self.alpha._jets()]
