r"""Scene helpers: project object-frame lines, circles and planar polygons into the camera image, so
that features can be built (and re-measured in finite-difference tests) from a pose ``cMo``.

Planes are written two ways, as ViSP does:

- ``(A, B, C, D)`` with :math:`A X + B Y + C Z + D = 0` in the camera frame (``vpFeatureLine``);
- ``(A, B, C)`` with :math:`1/Z = A x + B y + C` over the image (``vpFeatureEllipse``, moments).

They are related by :math:`(A, B, C)_{1/Z} = -(A, B, C)_{4} / D` (D != 0: the plane does not contain
the optical center).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, as_pose, positive_number
from ..errors import InvalidDepthError, InvalidShapeError, InvalidValueError
from .points import MAX_PROJECTED
from .projection import transform_points

_PLANE_TOL = 1e-9

#: Smallest sine of the angle between the plane ``(A, B, C, D)`` given for a line and the line's
#: interpretation plane (the plane through the line and the optical centre) that a line feature
#: accepts. A plane holding the line meets the interpretation plane at that angle, and its distance to
#: the optical centre is that sine times the line's distance: the test is the scale-free form of
#: ViSP's ``|D| < 1e-6`` (``vpFeatureLine``), the same at a 1 m range.
LINE_PLANE_TOL = 1e-6


def plane_from_point_normal(point, normal) -> np.ndarray:
    r"""Plane ``(A, B, C, D)`` (4,) through ``point`` (3,) [m] with ``normal`` (3,): :math:`n^\top X - n^\top p = 0`.

    The normal is normalized; a zero normal raises :class:`InvalidValueError`.
    """
    p = as_finite("point", point, shape=(3,))
    n = as_finite("normal", normal, shape=(3,))
    norm = np.linalg.norm(n)
    if norm == 0.0:
        raise InvalidValueError(f"plane normal must be non-zero, got {n}")
    n = n / norm
    return np.append(n, -n @ p)


def transform_plane(aMb, plane) -> np.ndarray:
    r"""Plane ``(A, B, C, D)`` (4,) given in frame b, re-expressed in frame a.

    With :math:`n_a = {}^aR_b n_b` and :math:`D_a = D_b - n_a^\top\,{}^at_b`.
    """
    aMb = as_pose("aMb", aMb)
    plane = as_finite("plane", plane, shape=(4,))
    n = aMb[:3, :3] @ plane[:3]
    return np.append(n, plane[3] - n @ aMb[:3, 3])


def check_line_plane(plane, interpretation, where: str = "Line") -> None:
    r"""Refuse camera-frame planes ``(A, B, C, D)`` (N, 4) that cannot carry the depths along the
    lines whose interpretation planes have normals ``interpretation`` (N, 3) (:math:`P_1 \times P_2`,
    or :math:`(\cos\theta, \sin\theta, -\rho)` from the image line), raising
    :class:`InvalidValueError`:

    - a zero normal (A, B, C) (no plane);
    - D = 0, or a plane closer to the optical centre than 1 / :data:`MAX_PROJECTED` [m] (1/D in the
      interaction matrix would overflow);
    - a plane at less than :data:`LINE_PLANE_TOL` (the sine of the angle) from the interpretation plane:
      it holds the line only by passing (up to rounding) through the optical centre, where
      :math:`\lambda = (A\rho\cos\theta + B\rho\sin\theta + C)/D` is 0/0 (rounding noise, e.g.
      D = 4e-18 and an interaction matrix off by a factor of 2), or it does not hold the line at all.
    """
    plane = np.atleast_2d(plane)
    m = np.atleast_2d(interpretation)
    n, D = plane[:, :3], plane[:, 3]
    norm = np.linalg.norm(n, axis=1)
    label = (lambda i: f"{where} plane") if plane.shape[0] == 1 else (lambda i: f"{where} {i} plane")
    for i in np.flatnonzero(norm == 0.0):
        raise InvalidValueError(
            f"{label(i)} (A, B, C, D) = {plane[i]} has a zero normal (A, B, C): it is no plane; give the "
            "camera-frame plane A X + B Y + C Z + D = 0 holding the 3D line (or build the line with "
            "Line.from_pose, which picks one)"
        )
    for i in np.flatnonzero(~(np.abs(D) * MAX_PROJECTED > norm)):
        raise InvalidValueError(
            f"{label(i)} (A, B, C, D) = {plane[i]} passes through the optical centre: D = {D[i]:.3g}, "
            f"distance |D| / |(A, B, C)| = {abs(D[i]) / norm[i]:.3g} m (at least {1.0 / MAX_PROJECTED:g} m "
            "needed, or 1/D overflows); the depths along the line are undefined there: give the plane "
            "of the object's face holding the line, or none"
        )
    sine = np.linalg.norm(np.cross(n, m), axis=1) / (norm * np.linalg.norm(m, axis=1))
    for i in np.flatnonzero(~(sine > LINE_PLANE_TOL)):
        raise InvalidValueError(
            f"{label(i)} (A, B, C, D) = {plane[i]} is the line's interpretation plane (the plane through "
            f"the line and the optical centre; sine of the angle between them {sine[i]:.3g} <= "
            f"{LINE_PLANE_TOL:g}): it holds the line only by passing through the optical centre (up to "
            f"rounding: distance |D| / |(A, B, C)| = {abs(D[i]) / norm[i]:.3g} m), where the depths along "
            "the line are undefined (ViSP refuses |D| < 1e-6); give another plane holding the line, e.g. "
            "the object's face, or none (Line.from_pose picks one orthogonal to the interpretation plane)"
        )


def inverse_depth_plane(plane) -> np.ndarray:
    r"""Coefficients ``(A, B, C)`` (3,) [1/m] of :math:`1/Z = A x + B y + C` for a camera-frame plane
    ``(A, B, C, D)``: :math:`-(A, B, C)/D`. Raises :class:`InvalidValueError` if D = 0."""
    plane = as_finite("plane", plane, shape=(4,))
    if plane[3] == 0.0:
        raise InvalidValueError(f"plane {plane} passes through the optical center (D = 0)")
    return -plane[:3] / plane[3]


def line_plane(cP1, cP2) -> np.ndarray:
    r"""A plane ``(A, B, C, D)`` (4,) holding the camera-frame line through ``cP1``, ``cP2`` with D != 0.

    Every plane containing the line gives the same line interaction matrix (it only depends on the
    depths along the line). We pick the one orthogonal to the interpretation plane (the plane of the
    line and the optical center): normal :math:`n = d \times (P_1 \times d)`, so that
    :math:`D = -n^\top P_1 = -\|P_1 \times d\|^2 \neq 0` unless the line passes through the center.
    """
    P1 = as_finite("cP1", cP1, shape=(3,))
    P2 = as_finite("cP2", cP2, shape=(3,))
    d = P2 - P1
    m = np.cross(P1, d)
    if np.linalg.norm(d) == 0.0 or np.linalg.norm(m) <= _PLANE_TOL * max(1.0, np.linalg.norm(d)):
        raise InvalidValueError(
            f"line through {P1} and {P2} is degenerate or passes through the optical center"
        )
    n = np.cross(d, m)
    n = n / np.linalg.norm(n)
    return np.append(n, -n @ P1)


def project_line(cMo, oP1, oP2, plane=None) -> tuple[float, float, np.ndarray]:
    r"""Image line :math:`x\cos\theta + y\sin\theta = \rho` of the 3D line through object points ``oP1``,
    ``oP2`` (3,) [m], and a camera-frame plane ``(A, B, C, D)`` (4,) holding it.

    Orientation (the (rho, theta) ~ (-rho, theta + pi) ambiguity): :math:`(\cos\theta, \sin\theta)`
    is the normal :math:`m = P_1 \times P_2` of the interpretation plane, i.e. the image direction
    from point 1 to point 2 rotated by +90 degrees; rho is signed. The parameters stay continuous
    while the line moves across the principal point, and a current and a desired line built from
    the same 3D points share the branch.

    Args:
        cMo: object pose in the camera frame (4, 4).
        oP1, oP2: two distinct points of the line, object frame [m].
        plane: optional object-frame plane ``(A, B, C, D)`` containing the line (e.g. the face of
            the object it bounds); by default :func:`line_plane` is used. Refused
            (:class:`InvalidValueError`, :func:`check_line_plane`) when its normal is zero or, in the
            camera frame, it passes through the optical centre: within a sine of
            :data:`LINE_PLANE_TOL` of the interpretation plane.

    Returns:
        ``(rho, theta, plane_c)``: rho [-], theta [rad] in (-pi, pi], plane_c (4,) in the camera frame.
    """
    cMo = as_pose("cMo", cMo)
    R, t = cMo[:3, :3], cMo[:3, 3]
    P1 = R @ as_finite("oP1", oP1, shape=(3,)) + t
    P2 = R @ as_finite("oP2", oP2, shape=(3,)) + t
    m = np.cross(P1, P2)
    norm = np.hypot(m[0], m[1])
    if norm <= _PLANE_TOL * max(1.0, np.linalg.norm(m)):
        raise InvalidValueError(f"line through {P1} and {P2} projects to a point or to infinity")
    if plane is None:
        plane_c = line_plane(P1, P2)
    else:
        plane_c = transform_plane(cMo, plane)
        check_line_plane(plane_c, m, "project_line camera-frame")
        scale = np.linalg.norm(plane_c[:3])
        off = np.abs(plane_c[:3] @ np.array([P1, P2]).T + plane_c[3]) / scale
        if np.any(off > 1e-9 * max(1.0, np.linalg.norm(P1), np.linalg.norm(P2))):
            raise InvalidValueError(f"plane {plane} does not contain the line (distances {off} m)")
    return float(-m[2] / norm), float(np.arctan2(m[1], m[0])), plane_c


def project_circle(cMo, center, normal, radius: float) -> tuple[np.ndarray, np.ndarray]:
    r"""Image ellipse ``(xc, yc, n20, n11, n02)`` of a 3D circle and its plane ``(A, B, C)`` (1/Z form).

    In the camera frame the circle (center c, unit normal n, radius r, plane :math:`n^\top X = d_0`)
    is seen along the cone :math:`m^\top Q m = 0`, :math:`m = (x, y, 1)`, with
    :math:`Q = d_0^2 I - d_0 (c n^\top + n c^\top) + (\|c\|^2 - r^2)\, n n^\top`. Writing
    :math:`Q = \begin{bmatrix} M & q \\ q^\top & k_5 \end{bmatrix}`, the center is
    :math:`p_c = -M^{-1} q` and the normalized centered moments of the filled ellipse are
    :math:`\begin{bmatrix} n_{20} & n_{11} \\ n_{11} & n_{02}\end{bmatrix} = \frac{k}{4} M^{-1}`,
    :math:`k = p_c^\top M p_c - k_5` (a unit disc has :math:`\mu_{20}/\mu_{00} = 1/4`). Same values
    as ViSP's ``vpCircle::projection`` (``n_ij = mu_ij / a``); :math:`(A, B, C) = n / d_0`.

    Args:
        cMo: object pose in the camera frame (4, 4).
        center: circle center (3,) [m], normal (3,) (any norm), radius [m] > 0, all in the object frame.
    """
    cMo = as_pose("cMo", cMo)
    radius = positive_number("circle radius [m]", radius)
    plane_c = transform_plane(cMo, plane_from_point_normal(center, normal))
    n, d0 = plane_c[:3], -plane_c[3]
    c = cMo[:3, :3] @ as_finite("center", center, shape=(3,)) + cMo[:3, 3]
    if d0 == 0.0:
        raise InvalidValueError(
            f"the circle's plane passes through the optical center (seen edge-on): camera-frame "
            f"plane {plane_c}, D = 0"
        )
    Q = (
        d0 * d0 * np.eye(3)
        - d0 * (np.outer(c, n) + np.outer(n, c))
        + (c @ c - radius**2) * np.outer(n, n)
    )
    M, q, k5 = Q[:2, :2], Q[:2, 2], Q[2, 2]
    # lowest point of the circle: c_z - r sqrt(1 - n_z^2) (n unit); the cone alone cannot tell a
    # circle behind the camera from its mirror image in front
    z_min = c[2] - radius * np.sqrt(max(0.0, 1.0 - n[2] * n[2]))
    det = np.linalg.det(M)
    k = -1.0
    if z_min > 0.0 and det > 0.0:
        Minv = np.linalg.inv(M)
        pc = -Minv @ q
        k = pc @ M @ pc - k5
    if k <= 0.0:
        raise InvalidDepthError(
            f"the circle (camera-frame center {c} [m], radius {radius} m, lowest depth {z_min:.3g} m) "
            f"is not entirely in front of the camera: its image is not an ellipse"
        )
    N = 0.25 * k * Minv
    return np.array([pc[0], pc[1], N[0, 0], N[0, 1], N[1, 1]]), n / d0


def polygon_plane(cP) -> np.ndarray:
    """Camera-frame plane ``(A, B, C, D)`` (4,) of coplanar points ``cP`` (N >= 3, 3) [m] (least squares)."""
    cP = as_finite("cP", cP, shape=(None, 3))
    if cP.shape[0] < 3:
        raise InvalidShapeError(f"a plane needs at least 3 points, got {cP.shape[0]}")
    mean = cP.mean(axis=0)
    _, sv, Vt = np.linalg.svd(cP - mean)
    scale = max(1.0, float(np.abs(cP - mean).max()))
    if sv[1] <= 1e-12 * scale:
        raise InvalidValueError("points are collinear: they do not define a plane")
    if sv[2] > 1e-9 * scale:
        raise InvalidValueError(f"points are not coplanar (off-plane singular value {sv[2]:.3g} m)")
    return np.append(Vt[2], -Vt[2] @ mean)


def project_polygon(cMo, oP) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""Image vertices and plane of a planar polygon with object-frame vertices ``oP`` (N, 3) [m].

    Returns ``(x, y, (A, B, C))``: normalized vertex coordinates (N,), (N,) and the plane written
    :math:`1/Z = A x + B y + C` (3,) [1/m]. Every vertex must be in front of the camera
    (:class:`InvalidDepthError`); a straight edge projects to a straight edge, so the image polygon
    is exact.
    """
    cP = transform_points(cMo, as_finite("oP", oP, shape=(None, 3)), ("cMo", "oP"))
    if np.any(cP[:, 2] <= 0.0):
        raise InvalidDepthError(
            f"polygon vertices must be in front of the camera, depths {cP[:, 2]}"
        )
    plane = polygon_plane(cP)
    return cP[:, 0] / cP[:, 2], cP[:, 1] / cP[:, 2], inverse_depth_plane(plane)
