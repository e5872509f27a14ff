r"""Point features: image point (x, y), polar point (rho, theta), 3D point (X, Y, Z), depth log(Z/Z*).

All accept N points at once (scalars or arrays of shape (N,)) and stack the values point after
point, ``(x1, y1, x2, y2, ...)``, with the (2N, 6) interaction matrix built without Python loops.
Source: Chaumette & Hutchinson 2006 (eq. 11), Chaumette 2014, eqs. 6-7; ViSP ``vpFeaturePoint``,
``vpFeaturePointPolar``, ``vpFeaturePoint3D``, ``vpFeatureDepth``.
"""

from __future__ import annotations

import numpy as np

from .._compiled import compiled
from .._validation import as_finite, as_vector, positive_depth
from ..errors import InvalidShapeError, InvalidValueError
from ..linalg import difference
from .base import Feature


def _same_length(**arrays) -> int:
    sizes = {name: a.shape[0] for name, a in arrays.items()}
    if len(set(sizes.values())) != 1:
        raise InvalidShapeError(f"arguments must hold the same number of points, got {sizes}")
    return next(iter(sizes.values()))


#: Largest |x| or |y| [-] that ``ImagePoint(x, y, Z)`` accepts: 10 is 84.3 deg off the optical axis,
#: far beyond any pinhole image (the default 640 x 480 camera with px = 600 sees |x| <= 0.53), while
#: pixel coordinates passed by mistake are tens to thousands. Convert pixels with
#: ``PinholeCamera.pixel_to_normalized(u, v)``.
MAX_NORMALIZED = 10.0
_FLOAT = np.dtype(float)

#: Largest |x|, |y| and 1/Z that :meth:`ImagePoint.from_points` accepts from 3D points (their
#: squares and products in the interaction matrix stay finite): only absurd inputs reach it.
MAX_PROJECTED = 1e150


@compiled
def point_rows(x, y, Z):
    r"""The two rows (12 entries, row after row) of the interaction matrix of the image point (x, y)
    [-] at depth Z [m], as the formula :math:`[-1/Z,\ 0,\ x/Z,\ xy,\ -(1+x^2),\ y]`,
    :math:`[0,\ -1/Z,\ y/Z,\ 1+y^2,\ -xy,\ -x]` (x/Z computed as x (1/Z)): the one formula of
    :func:`fill_point_interaction_matrix` and of a QP step's task Jacobian."""
    iZ = 1.0 / Z
    x_y = x * y
    return (-iZ, 0.0, x * iZ, x_y, -(1.0 + x * x), y,
            0.0, -iZ, y * iZ, 1.0 + y * y, -x_y, -x)


@compiled
def fill_point_interaction_matrix(s, Z, L):
    """Write into L (2N, 6) the interaction matrix of N points ``s = (x1, y1, ...)`` (2N,) with
    depths Z (N,) [m], rows (x1, y1, x2, ...), entry by entry (:func:`point_rows`).

    One index loop, a point's two rows at a time: with numba it writes the matrix in one pass (4.5x
    faster than twelve column writes at 1024 points, and it compiles in a fraction of the time)."""
    for i in range(Z.shape[0]):
        rows = point_rows(s[2 * i], s[2 * i + 1], Z[i])
        for c in range(6):
            L[2 * i, c] = rows[c]
            L[2 * i + 1, c] = rows[6 + c]


@compiled
def project_points(cP, buffer):
    """Image points of camera-frame points ``cP`` (N, 3) [m], written into ``buffer`` (3N,):
    ``(x1, y1, ..., xN, yN)`` with x = X/Z, y = Y/Z [-], then the depths ``(Z1, ..., ZN)`` [m].

    Returns False, before any division, unless every coordinate is finite and every Z > 0, and
    False after it when x, y or 1/Z exceed :data:`MAX_PROJECTED` in magnitude (a division that
    overflows, or products in the interaction matrix that would): the check and the projection in
    one pass (the caller words the error)."""
    n = cP.shape[0]
    for i in range(n):
        X, Y, Z = cP[i, 0], cP[i, 1], cP[i, 2]
        if not (abs(X) < np.inf and abs(Y) < np.inf and 0.0 < Z < np.inf):  # a NaN fails the comparisons
            return False
    for i in range(n):
        Z = cP[i, 2]
        x, y = cP[i, 0] / Z, cP[i, 1] / Z
        if not (abs(x) < MAX_PROJECTED and abs(y) < MAX_PROJECTED and Z > 1.0 / MAX_PROJECTED):
            return False
        buffer[2 * i], buffer[2 * i + 1], buffer[2 * n + i] = x, y, Z
    return True


@compiled
def image_points(x, y, Z, buffer):
    """N image points ``x``, ``y`` (N,) [-] with depths ``Z`` [m] ((N,), or (1,) shared by every
    point), written into ``buffer`` (3N,) as :func:`project_points`.

    Returns 0; 1 when a coordinate is not finite or a depth not > 0, 2 when a coordinate exceeds
    :data:`MAX_NORMALIZED` in magnitude, 3 when a depth is at most 1 / :data:`MAX_PROJECTED` (1/Z
    would overflow in the interaction matrix); the caller words the error."""
    n = x.shape[0]
    shared = Z.shape[0] == 1
    bad = far = near = False
    for i in range(n):  # every value written first: the caller words the error from the buffer
        xi, yi, Zi = x[i], y[i], Z[0] if shared else Z[i]
        buffer[2 * i], buffer[2 * i + 1], buffer[2 * n + i] = xi, yi, Zi
        if not (abs(xi) < np.inf and abs(yi) < np.inf and 0.0 < Zi < np.inf):  # a NaN fails the comparisons
            bad = True
        elif abs(xi) > MAX_NORMALIZED or abs(yi) > MAX_NORMALIZED:
            far = True
        elif not Zi > 1.0 / MAX_PROJECTED:
            near = True
    if bad:
        return 1
    if far:
        return 2
    if near:
        return 3
    return 0


def _check_normalized(s: np.ndarray, what: str = "ImagePoint", names: tuple[str, ...] = ("x", "y"),
                      item: str = "point", hint: str = "convert them with camera.pixel_to_normalized(u, v)") -> None:
    """Refuse interleaved normalized coordinates s (len(names) N,) (``(x1, y1, x2, y2, ...)`` for
    points) beyond :data:`MAX_NORMALIZED` in magnitude: pixels passed by mistake. ``what`` names the
    feature, ``names`` the coordinates of one ``item`` in the error message."""
    far = np.abs(s) > MAX_NORMALIZED
    if far.any():
        i = int(np.flatnonzero(far)[0])
        k = len(names)
        raise InvalidValueError(
            f"{what} {names[i % k]} of {item} {i // k} is {s[i]:.6g}: normalized coordinates x = X/Z, "
            f"y = Y/Z [-] beyond +-{MAX_NORMALIZED:g} are more than 84 deg off the optical axis, outside "
            f"any pinhole image (pixels? {hint})")


def _check_not_tiny(name: str, values: np.ndarray, what: str, unit: str, role: str) -> None:
    """Refuse positive ``values`` (N,) at most 1 / :data:`MAX_PROJECTED` (1e-150): their inverse
    ``role`` in the interaction matrix would overflow to inf. ``name`` and ``unit`` word the error."""
    tiny = ~(values > 1.0 / MAX_PROJECTED)
    if tiny.any():
        i = int(np.flatnonzero(tiny)[0])
        raise InvalidValueError(
            f"{what} {name} of point {i} is {values[i]:.3g} {unit}: it must exceed {1.0 / MAX_PROJECTED:g} "
            f"{unit}, or 1/{name} in the interaction matrix ({role}) overflows to inf")


class ImagePoint(Feature):
    r"""Normalized image points :math:`s = (x, y)` with depth Z [m] (Chaumette 2014, eq. 6).

    .. math::
        L = \begin{bmatrix} -1/Z & 0 & x/Z & xy & -(1+x^2) & y \\
                            0 & -1/Z & y/Z & 1+y^2 & -xy & -x \end{bmatrix}

    The object is immutable (``value``, ``x``, ``y``, ``Z`` are read-only), so its interaction
    matrix is computed once, at its first use, and shared (read-only) by every call (a QP step's
    task Jacobian :math:`L J_c` is computed from the points directly:
    :func:`~qpservo.qp.context.point_task_into`).

    Args:
        x, y: normalized coordinates :math:`x = X/Z,\ y = Y/Z` [-], scalars or (N,), with |x|, |y| <=
            :data:`MAX_NORMALIZED` (10, 84 deg off axis; pixels raise
            :class:`~qpservo.errors.InvalidValueError` "pixels?": convert them with
            ``camera.pixel_to_normalized(u, v)``). :meth:`from_points` takes 3-D points instead and
            does not bound the angle (geometry, not a measurement).
        Z: depths [m], > 1e-150 (1 / :data:`MAX_PROJECTED`: 1/Z in L stays finite), scalar (shared)
            or (N,).
    """

    __slots__ = ("_s", "_Z", "_n", "_L")  # created at every control step: no per-object dict

    def __init__(self, x, y, Z):
        x = np.asarray(x, dtype=float).reshape(-1) if np.ndim(x) == 0 else np.asarray(x, dtype=float)
        y = np.asarray(y, dtype=float).reshape(-1) if np.ndim(y) == 0 else np.asarray(y, dtype=float)
        Z = np.asarray(Z, dtype=float).reshape(-1) if np.ndim(Z) == 0 else np.asarray(Z, dtype=float)
        n = x.shape[0]
        if n == 0 or x.ndim != 1 or y.shape != x.shape or Z.ndim != 1 or Z.shape[0] not in (1, n):
            raise InvalidShapeError(
                f"ImagePoint needs x, y of shape (N,), N >= 1, and Z of shape (N,) or a scalar, got "
                f"{x.shape}, {y.shape}, {Z.shape}"
            )
        buffer = np.empty(3 * n)  # s (2N), Z (N)
        status = image_points(x, y, Z, buffer)
        if status:  # raise the precise error
            if status == 1:
                as_finite("x", x), as_finite("y", y), positive_depth("Z", buffer[2 * n : 3 * n])
            _check_normalized(buffer[: 2 * n])
            _check_not_tiny("Z", buffer[2 * n : 3 * n], "ImagePoint", "m", "x/Z, -1/Z")
        self._set(buffer, n)

    def _set(self, buffer: np.ndarray, n: int) -> None:
        """Store N checked points from ``buffer`` (3N,), filled by :func:`project_points` or
        :func:`image_points`: the interleaved values s (2N,), then the depths Z (N,). The buffer
        becomes read-only, and ``value`` and ``Z`` are views of it."""
        buffer.setflags(False)  # write=False (positional: half the call), before the views inherit it
        self._s, self._Z, self._n, self._L = buffer[: 2 * n], buffer[2 * n :], n, None

    @property
    def n(self) -> int:
        """Number of points N."""
        return self._n

    @property
    def dim(self) -> int:
        """Number of components k = 2N."""
        return 2 * self._n

    @property
    def Z(self) -> np.ndarray:
        """Depths (N,) [m], > 0 (read-only)."""
        return self._Z

    @property
    def x(self) -> np.ndarray:
        """Normalized abscissae (N,) [-] (a read-only view of ``value``)."""
        return self._s[0::2]

    @property
    def y(self) -> np.ndarray:
        """Normalized ordinates (N,) [-] (a read-only view of ``value``)."""
        return self._s[1::2]

    @classmethod
    def _from_checked(cls, x, y, Z) -> ImagePoint:
        """Image points (N,) of another ``ImagePoint``'s checked values (a subset of its points): not
        checked again, so far points that :meth:`from_points` took stay."""
        n = x.shape[0]
        buffer = np.empty(3 * n)
        buffer[0 : 2 * n : 2], buffer[1 : 2 * n : 2], buffer[2 * n :] = x, y, Z
        point = cls.__new__(cls)
        point._set(buffer, n)
        return point

    @classmethod
    def from_points(cls, cP) -> ImagePoint:
        r"""Image points :math:`x = X/Z,\ y = Y/Z` of camera-frame 3D points ``cP`` (N, 3) [m],
        all in front of the camera (Z > 0).

        The check and the projection are one compiled pass (:func:`project_points`); the interaction
        matrix is made at its first use."""
        if cP.__class__ is not np.ndarray or cP.dtype != _FLOAT:  # (the loop's arrays pass as they are)
            cP = np.asarray(cP, dtype=float)
        if cP.ndim == 1:
            cP = cP[None]
        if cP.ndim != 2 or cP.shape[1] != 3:
            raise InvalidShapeError(f"cP must have shape (N, 3), got {cP.shape}")
        if cP.shape[0] == 0:
            raise InvalidShapeError("cP holds no point: it must have shape (N, 3) with N >= 1")
        n = cP.shape[0]
        buffer = np.empty(3 * n)  # s (2N), Z (N)
        if not project_points(cP, buffer):  # checked before dividing: no warning for a bad Z
            as_finite("cP", cP), positive_depth("Z", cP[:, 2])  # raise the precise error
            raise InvalidValueError(
                f"cP projects to image coordinates x = X/Z, y = Y/Z or inverse depths 1/Z beyond "
                f"{MAX_PROJECTED:g} in magnitude (the interaction matrix would not be finite): "
                f"depths Z from {cP[:, 2].min():.3g} m, coordinates up to {np.abs(cP[:, :2]).max():.3g} m")
        point = cls.__new__(cls)
        point._set(buffer, n)
        return point

    @property
    def value(self) -> np.ndarray:
        """Stacked ``(x1, y1, ..., xN, yN)``, shape (2N,) (read-only)."""
        return self._s

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (2N, 6), rows (x1, y1, x2, y2, ...) (read-only, computed at the
        first call by the one compiled :func:`fill_point_interaction_matrix`)."""
        L = self._L
        if L is None:
            L = np.empty((2 * self._n, 6))
            fill_point_interaction_matrix(self._s, self._Z, L)
            L.setflags(write=False)
            self._L = L
        return L

    def check_desired(self, desired: Feature) -> None:
        """As :meth:`Feature.check_desired` (a desired ``ImagePoint`` of as many points), on the
        point counts: this runs at every update of a task."""
        if type(desired) is not type(self) or desired._n != self._n:
            super().check_desired(desired)  # raises, naming the kind or the shapes

    def error(self, desired: Feature | None = None) -> np.ndarray:
        r"""Error :math:`s - s^*` (2N,) [-] to a desired ``ImagePoint`` of as many points (as
        :meth:`Feature.error`, which raises for any other ``desired``)."""
        if type(desired) is not type(self) or desired._n != self._n:
            return super().error(desired)
        return difference(self._s, desired._s)

    def pixels(self, camera) -> np.ndarray:
        """Pixel coordinates (N, 2) [px] through a :class:`~qpservo.camera.PinholeCamera`."""
        u, v = camera.normalized_to_pixel(self.x, self.y)
        return np.column_stack([u, v])


class PolarPoint(Feature):
    r"""Polar image points :math:`s = (\rho, \theta)`, :math:`x = \rho\cos\theta,\ y = \rho\sin\theta` (Chaumette 2014, eq. 7).

    .. math::
        L_\rho = [-c/Z,\ -s/Z,\ \rho/Z,\ (1+\rho^2) s,\ -(1+\rho^2) c,\ 0], \quad
        L_\theta = [s/(\rho Z),\ -c/(\rho Z),\ 0,\ c/\rho,\ s/\rho,\ -1]

    Args:
        rho: radius :math:`\rho = \|p\|` [-], > 0 (theta is undefined at the principal point;
            ``(-rho, theta)`` is the point ``(rho, theta + pi)``: refused, as it would read an error of
            pi against the same point) and > 1e-150 (1/rho in L stays finite); scalars or (N,). The
            point must lie in the image, :math:`|x|, |y| \le` :data:`MAX_NORMALIZED` (pixels raise
            :class:`~qpservo.errors.InvalidValueError`).
        theta: angle [rad].
        Z: depths [m], > 1e-150.
    """

    angle_indices = (1,)
    angle_period = 2

    def __init__(self, rho, theta, Z):
        self._setup(rho, theta, Z, bounded=True)

    def _setup(self, rho, theta, Z, bounded: bool) -> None:
        """The checked points; ``bounded``: refuse points beyond :data:`MAX_NORMALIZED` (a measurement's
        normalized coordinates: pixels by mistake)."""
        self.rho = as_vector("rho", rho)
        self.theta = as_vector("theta", theta)
        Z = as_vector("Z", Z)
        if Z.shape[0] == 1 and self.rho.shape[0] > 1:
            Z = np.full(self.rho.shape[0], Z[0])
        self.Z = positive_depth("Z", Z)
        self.n = _same_length(rho=self.rho, theta=self.theta, Z=self.Z)
        if np.any(self.rho == 0.0):
            raise InvalidValueError(
                f"PolarPoint rho must be != 0 (theta undefined at the center), got {self.rho}"
            )
        if np.any(self.rho < 0.0):
            raise InvalidValueError(
                f"PolarPoint rho is the distance |p| to the principal point [-] and must be > 0, got "
                f"{self.rho}: give (|rho|, theta + pi) for (rho < 0, theta), or use "
                "PolarPoint.from_cartesian(x, y, Z)"
            )
        _check_not_tiny("rho", self.rho, "PolarPoint", "[-]", "theta's row, 1/(rho Z)")
        _check_not_tiny("Z", self.Z, "PolarPoint", "m", "1/Z")
        if bounded:
            _check_normalized(np.column_stack([self.rho * np.cos(self.theta), self.rho * np.sin(self.theta)])
                              .reshape(-1), "PolarPoint", ("rho cos(theta)", "rho sin(theta)"))

    @classmethod
    def from_cartesian(cls, x, y, Z) -> PolarPoint:
        """Polar points of normalized image points (x, y) with depths Z [m]."""
        x, y = as_vector("x", x), as_vector("y", y)
        return cls(np.hypot(x, y), np.arctan2(y, x), Z)

    @classmethod
    def from_points(cls, cP) -> PolarPoint:
        """Polar image points of camera-frame 3D points ``cP`` (N, 3) [m], in front of the camera. As
        :meth:`ImagePoint.from_points`, the angle off the optical axis is not bounded (geometry, not a
        measurement): only by the finiteness of the interaction matrix."""
        p = ImagePoint.from_points(cP)
        x, y = p.x, p.y
        return cls._from_checked(np.hypot(x, y), np.arctan2(y, x), p.Z)

    @classmethod
    def _from_checked(cls, rho, theta, Z) -> PolarPoint:
        """Polar points (N,) of values already checked (a 3-D point's projection, a subset of another
        ``PolarPoint``): not refused beyond :data:`MAX_NORMALIZED`, so far points that
        :meth:`from_points` took stay."""
        point = cls.__new__(cls)
        point._setup(rho, theta, Z, bounded=False)
        return point

    @property
    def value(self) -> np.ndarray:
        """Stacked ``(rho1, theta1, ..., rhoN, thetaN)``, shape (2N,)."""
        return np.column_stack([self.rho, self.theta]).reshape(-1)

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (2N, 6)."""
        r, iZ = self.rho, 1.0 / self.Z
        c, s = np.cos(self.theta), np.sin(self.theta)
        L = np.zeros((self.n, 2, 6))
        L[:, 0, 0] = -c * iZ
        L[:, 0, 1] = -s * iZ
        L[:, 0, 2] = r * iZ
        L[:, 0, 3] = (1.0 + r * r) * s
        L[:, 0, 4] = -(1.0 + r * r) * c
        L[:, 1, 0] = s * iZ / r
        L[:, 1, 1] = -c * iZ / r
        L[:, 1, 3] = c / r
        L[:, 1, 4] = s / r
        L[:, 1, 5] = -1.0
        return L.reshape(2 * self.n, 6)


class Point3D(Feature):
    r"""3D points :math:`s = (X, Y, Z)` [m] in the camera frame: :math:`L = [-I_3,\ [P]_\times]`.

    Args:
        X, Y, Z: coordinates [m], scalars or (N,). Z may be any sign (no projection is involved).
    """

    def __init__(self, X, Y, Z):
        X, Y, Z = as_vector("X", X), as_vector("Y", Y), as_vector("Z", Z)
        self.n = _same_length(X=X, Y=Y, Z=Z)
        self.P = np.column_stack([X, Y, Z])

    @classmethod
    def from_points(cls, cP) -> Point3D:
        """3D point features of camera-frame points ``cP`` (N, 3) [m]."""
        cP = as_finite("cP", np.atleast_2d(cP), shape=(None, 3))
        return cls(cP[:, 0], cP[:, 1], cP[:, 2])

    @property
    def value(self) -> np.ndarray:
        """Stacked ``(X1, Y1, Z1, ...)`` [m], shape (3N,)."""
        return self.P.reshape(-1)

    def interaction_matrix(self) -> np.ndarray:
        """Stacked interaction matrix (3N, 6)."""
        X, Y, Z = self.P.T
        L = np.zeros((self.n, 3, 6))
        L[:, 0, 0] = L[:, 1, 1] = L[:, 2, 2] = -1.0
        # [P]x
        L[:, 0, 4], L[:, 0, 5] = -Z, Y
        L[:, 1, 3], L[:, 1, 5] = Z, -X
        L[:, 2, 3], L[:, 2, 4] = -Y, X
        return L.reshape(3 * self.n, 6)


class Depth(Feature):
    r"""Log-depth :math:`s = \log(Z/Z^*)` of image points, :math:`L = [0,\ 0,\ -1/Z,\ -y,\ x,\ 0]`.

    Its desired value is 0 (Z = Z*), so ``error()`` needs no desired feature.

    Args:
        x, y: normalized coordinates [-] of the points, scalars or (N,), with |x|, |y| <=
            :data:`MAX_NORMALIZED` (pixels raise :class:`~qpservo.errors.InvalidValueError`).
        Z: current depths [m], > 1e-150 (1/Z in L stays finite), scalar (shared) or (N,).
        Z_desired: desired depths Z* [m], > 1e-150, scalar (shared) or (N,).
    """

    def __init__(self, x, y, Z, Z_desired):
        self.x = as_vector("x", x)
        self.y = as_vector("y", y)
        n = self.x.shape[0]
        Z = positive_depth("Z", as_vector("Z", Z))
        Z_desired = positive_depth("Z_desired", as_vector("Z_desired", Z_desired))
        # a scalar depth is shared by every point, as in ImagePoint and PolarPoint
        self.Z = np.full(n, Z[0]) if Z.shape[0] == 1 else Z
        self.Z_desired = np.full(n, Z_desired[0]) if Z_desired.shape[0] == 1 else Z_desired
        self.n = _same_length(x=self.x, y=self.y, Z=self.Z, Z_desired=self.Z_desired)
        _check_normalized(np.column_stack([self.x, self.y]).reshape(-1), "Depth")
        _check_not_tiny("Z", self.Z, "Depth", "m", "-1/Z")
        with np.errstate(over="ignore"):
            ratio = self.Z / self.Z_desired  # Z* enters only the value log(Z/Z*), not L
        if not np.isfinite(ratio).all():
            i = int(np.flatnonzero(~np.isfinite(ratio))[0])
            raise InvalidValueError(f"Depth Z_desired of point {i} is {self.Z_desired[i]:.3g} m: Z/Z* in the "
                                    f"feature log(Z/Z*) overflows to inf (Z = {self.Z[i]:.3g} m)")

    def _signature(self) -> dict[str, object]:
        return {"Z_desired [m]": self.Z_desired}

    @property
    def value(self) -> np.ndarray:
        """``log(Z / Z*)`` [-], shape (N,)."""
        return np.log(self.Z / self.Z_desired)

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrix (N, 6)."""
        L = np.zeros((self.n, 6))
        L[:, 2] = -1.0 / self.Z
        L[:, 3] = -self.y
        L[:, 4] = self.x
        return L

    def zero_desired(self) -> Depth:
        """The desired log-depth 0: the same points at their desired depths."""
        return Depth(self.x, self.y, self.Z_desired, self.Z_desired)
