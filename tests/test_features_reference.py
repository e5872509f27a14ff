"""Features against independent references: ViSP's own formulas (re-derived here from the ViSP 3.5
sources cited per test), closed forms, chain rules and the properties the features are designed for
(Tahri & Chaumette 2005 decoupling and invariance)."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from qpservo.features import (
    Ellipse,
    ImageMoments,
    ImagePoint,
    Line,
    MomentArea,
    MomentCommon,
    MomentInvariants,
    Segment,
    ThetaU,
    point_moments,
    polygon_moments,
    project_line,
    transform_plane,
    transform_points,
)
from qpservo.spatial import pose

POLYGON = np.array([[-0.1, -0.08, 0.0], [0.14, -0.05, 0.0], [0.09, 0.11, 0.0], [-0.06, 0.07, 0.0]])


def rot(tu) -> np.ndarray:
    return pin.exp3(np.asarray(tu, dtype=float))


def poses(n: int, seed: int = 3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        R = pin.exp3(rng.uniform(-0.5, 0.5, size=3))
        yield pose(R, [rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.7, 1.4)])


# --- ViSP vpCircle::projection (modules/core/src/tracking/forward-projection/vpCircle.cpp) ---
def visp_circle_projection(A, B, C, X0, Y0, Z0, r):
    """ViSP's conic coefficients K and ellipse parameters, re-derived from its source formulas."""
    s = X0 * X0 + Y0 * Y0 + Z0 * Z0 - r * r
    det = A * X0 + B * Y0 + C * Z0
    A, B, C = A / det, B / det, C / det
    K = [
        1 - 2 * A * X0 + A * A * s,
        1 - 2 * B * Y0 + B * B * s,
        -A * Y0 - B * X0 + A * B * s,
        -C * X0 - A * Z0 + A * C * s,
        -C * Y0 - B * Z0 + B * C * s,
        1 - 2 * C * Z0 + C * C * s,
    ]
    det = K[2] * K[2] - K[0] * K[1]
    xc = (K[1] * K[3] - K[2] * K[4]) / det
    yc = (K[0] * K[4] - K[2] * K[3]) / det
    c = np.sqrt((K[0] - K[1]) ** 2 + 4 * K[2] ** 2)
    s = 2 * (K[0] * xc * xc + 2 * K[2] * xc * yc + K[1] * yc * yc - K[5])
    E = (K[1] - K[0] + c) / (2 * K[2])
    if abs(E) > 1.0:
        a, b = np.sqrt(s / (K[0] + K[1] + c)), np.sqrt(s / (K[0] + K[1] - c))
    else:
        a, b = np.sqrt(s / (K[0] + K[1] - c)), np.sqrt(s / (K[0] + K[1] + c))
        E = -1.0 / E
    det = 4.0 * (1.0 + E * E)
    return np.array(
        [
            xc,
            yc,
            (a * a + (b * E) ** 2) / det,
            (a * a - b * b) * E / det,
            (b * b + (a * E) ** 2) / det,
        ]
    )


@pytest.mark.parametrize("cMo", list(poses(5)))
def test_ellipse_matches_visp_circle_projection(cMo):
    center, normal, radius = np.array([0.02, -0.01, 0.0]), np.array([0.1, -0.2, 1.0]), 0.08
    n = cMo[:3, :3] @ normal
    c = cMo[:3, :3] @ center + cMo[:3, 3]
    f = Ellipse.from_circle(cMo, center, normal, radius)
    np.testing.assert_allclose(
        f.value, visp_circle_projection(*n, *c, radius), rtol=1e-9, atol=1e-12
    )


@pytest.mark.parametrize("cMo", list(poses(3)))
def test_ellipse_equals_moments_of_the_sampled_circle(cMo):
    """vpFeatureEllipse (n_ij = mu_ij / a, Chaumette 2004 eqs. 14, 26) agrees with the general moment
    interaction matrices applied to a 1500-gon inscribed in the circle."""
    center, normal, radius = np.array([0.02, -0.01, 0.0]), np.array([0.0, 0.0, 1.0]), 0.08
    phi = np.linspace(0.0, 2 * np.pi, 1500, endpoint=False)
    ring = center + radius * np.column_stack([np.cos(phi), np.sin(phi), np.zeros_like(phi)])
    m = ImageMoments.from_polygon(cMo, ring, order=2)
    mu = m.centered_jets()
    m00 = m.jet(0, 0)
    jets = [
        m.jet(1, 0) / m00,
        m.jet(0, 1) / m00,
        mu[(2, 0)] / m00,
        mu[(1, 1)] / m00,
        mu[(0, 2)] / m00,
    ]
    f = Ellipse.from_circle(cMo, center, normal, radius)
    np.testing.assert_allclose([j.value for j in jets], f.value, rtol=1e-5, atol=1e-9)
    np.testing.assert_allclose(
        np.array([j.rate for j in jets]), f.interaction_matrix(), rtol=1e-4, atol=1e-7
    )


# --- ViSP vpLine::projection (modules/core/src/tracking/forward-projection/vpLine.cpp) ---------
def visp_line_projection(plane1, plane2):
    A1, B1, C1, D1 = plane1
    A2, B2, C2, D2 = plane2
    a, b, c = A2 * D1 - A1 * D2, B2 * D1 - B1 * D2, C2 * D1 - C1 * D2
    return -c / np.hypot(a, b), np.arctan2(b, a)


@pytest.mark.parametrize("cMo", list(poses(5)))
def test_line_matches_visp_and_is_plane_independent(cMo):
    P1, P2 = np.array([-0.2, 0.05, 0.0]), np.array([0.2, 0.1, 0.0])
    plane_a = np.array([0.0, 0.0, 1.0, 0.0])  # z = 0 holds the line
    d = P2 - P1
    nb = np.cross(d, [0.3, -0.2, 1.0])
    plane_b = np.append(nb, -nb @ P1)  # a second plane through the same line
    rho, theta, _ = project_line(cMo, P1, P2)
    rho_v, theta_v = visp_line_projection(
        transform_plane(cMo, plane_a), transform_plane(cMo, plane_b)
    )
    # same line, up to the (rho, theta) ~ (-rho, theta + pi) ambiguity
    same = np.isclose(rho, rho_v) and np.isclose(np.cos(theta - theta_v), 1.0)
    flipped = np.isclose(rho, -rho_v) and np.isclose(np.cos(theta - theta_v), -1.0)
    assert same or flipped
    # every plane holding the line gives the same interaction matrix (ViSP picks the largest |D|)
    L = Line(rho, theta, transform_plane(cMo, plane_a)).interaction_matrix()
    for plane in (plane_b, None):
        other = Line.from_pose(cMo, P1, P2, plane=plane).interaction_matrix()
        np.testing.assert_allclose(other, L, rtol=1e-9, atol=1e-12)


def test_line_value_is_the_image_line():
    cMo = next(poses(1, seed=11))
    P = np.array(
        [[-0.2, 0.05, 0.0], [0.2, 0.1, 0.0], [0.05, 0.08125, 0.0]]
    )  # third point on the line
    f = Line.from_pose(cMo, P[0], P[1])
    p = ImagePoint.from_points(transform_points(cMo, P))
    np.testing.assert_allclose(p.x * np.cos(f.theta) + p.y * np.sin(f.theta), f.rho[0], atol=1e-12)
    # orientation: (cos, sin) theta is the image direction point 1 -> point 2 rotated by +90 degrees
    d = np.array([p.x[1] - p.x[0], p.y[1] - p.y[0]])
    np.testing.assert_allclose(
        [np.cos(f.theta[0]), np.sin(f.theta[0])], [-d[1], d[0]] / np.linalg.norm(d)
    )


# --- Segment: ViSP's closed form equals the chain rule through the two endpoints ---------------
@pytest.mark.parametrize("normalized", [False, True])
@pytest.mark.parametrize("cMo", list(poses(4)))
def test_segment_equals_chain_rule_through_endpoints(cMo, normalized):
    cP = transform_points(cMo, np.array([[-0.1, 0.05, 0.0], [0.12, -0.03, 0.1]]))
    f = Segment.from_points(cP[0], cP[1], normalized=normalized)
    (x1, x2), (y1, y2) = cP[:, 0] / cP[:, 2], cP[:, 1] / cP[:, 2]
    dx, dy = x1 - x2, y1 - y2
    l2 = dx * dx + dy * dy
    l = np.sqrt(l2)
    xc, yc = (x1 + x2) / 2, (y1 + y2) / 2
    # rows: d(xc, yc, l, alpha) / d(x1, y1, x2, y2)
    J = np.array(
        [
            [0.5, 0, 0.5, 0],
            [0, 0.5, 0, 0.5],
            [dx / l, dy / l, -dx / l, -dy / l],
            [-dy / l2, dx / l2, dy / l2, -dx / l2],
        ]
    )
    if normalized:  # (xc/l, yc/l, 1/l, alpha)
        N = np.array(
            [[1 / l, 0, -xc / l2, 0], [0, 1 / l, -yc / l2, 0], [0, 0, -1 / l2, 0], [0, 0, 0, 1]]
        )
        J = N @ J
    L_points = ImagePoint.from_points(cP).interaction_matrix()
    np.testing.assert_allclose(f.interaction_matrix(), J @ L_points, rtol=1e-9, atol=1e-12)


# --- ThetaU: ViSP's Lw (vpFeatureThetaU.cpp) is pinocchio's Jlog3 -----------------------------
@pytest.mark.parametrize(
    "tu", [[0.3, -0.2, 0.5], [1e-8, 0.0, 0.0], [0.0, 2.5, 1.0], [0.0, 0.0, 0.0]]
)
def test_theta_u_interaction_is_jlog3(tu):
    R = pin.exp3(np.array(tu))
    L = ThetaU(R, "cdRc").interaction_matrix()
    np.testing.assert_allclose(L[:, :3], 0.0)
    np.testing.assert_allclose(L[:, 3:], pin.Jlog3(R), atol=1e-7)
    # cRcd = cdRc^T: theta u flips sign, so its rate is -Jlog3(cdRc) w
    np.testing.assert_allclose(
        ThetaU(R.T, "cRcd").interaction_matrix()[:, 3:], -pin.Jlog3(R), atol=1e-7
    )


# --- moments ----------------------------------------------------------------------------------
def test_polygon_moments_of_a_rectangle_and_orientation():
    x, y = np.array([0.1, 0.5, 0.5, 0.1]), np.array([-0.2, -0.2, 0.3, 0.3])
    m = polygon_moments(x, y, 5)
    for p in range(6):
        for q in range(6 - p):
            exact = (
                (0.5 ** (p + 1) - 0.1 ** (p + 1))
                / (p + 1)
                * (0.3 ** (q + 1) - (-0.2) ** (q + 1))
                / (q + 1)
            )
            assert m[p, q] == pytest.approx(exact, rel=1e-12, abs=1e-15)
    np.testing.assert_allclose(polygon_moments(x[::-1], y[::-1], 5), m, atol=1e-15)
    assert m[5, 1] == 0.0  # beyond the order


def test_polygon_moments_are_additive_over_a_triangle_fan():
    x, y = np.array([0.0, 0.3, 0.35, 0.1, -0.05]), np.array([0.0, -0.05, 0.2, 0.3, 0.15])
    whole = polygon_moments(x, y, 4)
    fan = sum(polygon_moments(x[[0, k, k + 1]], y[[0, k, k + 1]], 4) for k in range(1, 4))
    np.testing.assert_allclose(whole, fan, atol=1e-15)


def test_point_moments_are_sums():
    rng = np.random.default_rng(0)
    x, y = rng.normal(size=7), rng.normal(size=7)
    m = point_moments(x, y, 3)
    assert m[2, 1] == pytest.approx(np.sum(x**2 * y))
    assert m[0, 3] == pytest.approx(np.sum(y**3))
    assert m[0, 0] == 7


@pytest.mark.parametrize("invariants", ["sxsy", "pxpy"])
@pytest.mark.parametrize("kind", ["polygon", "points"])
def test_moment_features_decouple_for_a_fronto_parallel_plane(kind, invariants):
    """Tahri & Chaumette 2005: a plane parallel to the image gives L[(xn, yn, an), v] = -I3 when
    an is the depth, and alpha and the invariants do not depend on the translation."""
    Zd = 0.9
    cdMo = pose(rot([0.0, 0.0, 0.4]), [0.03, -0.02, Zd])
    cMo = pose(rot([0.0, 0.0, -0.3]), [-0.02, 0.05, 1.3])
    verts = POLYGON if kind == "polygon" else np.vstack([POLYGON, [[0.02, 0.01, 0.0]]])
    build = ImageMoments.from_polygon if kind == "polygon" else ImageMoments.from_points
    cur, des = MomentCommon.pair(build(cMo, verts), build(cdMo, verts), Zd, invariants=invariants)
    for f, depth in ((cur, 1.3), (des, Zd)):
        L, s = f.interaction_matrix(), f.value
        assert s[2] == pytest.approx(depth)  # a_n is the depth of a fronto-parallel object
        np.testing.assert_allclose(L[:3, :3], -np.eye(3), atol=1e-12)
        np.testing.assert_allclose(L[3:, :3], 0.0, atol=1e-12)
        # omega_z: the center turns, the area does not change, alpha and (sx, sy) turn with the image
        wz = (
            [s[1], -s[0], 0.0, 0.0, 0.0, -1.0]
            if invariants == "pxpy"
            else [s[1], -s[0], 0.0, -s[4], s[3], -1.0]
        )
        np.testing.assert_allclose(L[:, 5], wz, atol=1e-12)


@pytest.mark.parametrize("kind", ["polygon", "points"])
@pytest.mark.parametrize("invariants", ["sxsy", "pxpy"])
def test_invariants_under_scale_and_image_rotation(kind, invariants):
    verts = POLYGON if kind == "polygon" else np.vstack([POLYGON, [[0.02, 0.01, 0.0]]])
    build = ImageMoments.from_polygon if kind == "polygon" else ImageMoments.from_points
    base = pose(rot([0.2, -0.1, 0.0]), [0.0, 0.0, 1.0])
    ref = MomentInvariants(build(base, verts), invariants).value
    for phi in (0.5, -2.0, 3.0):
        turned = pose(rot([0.0, 0.0, phi])) @ base  # object (so the image, and alpha) turned by +phi
        s = MomentInvariants(build(turned, verts), invariants).value
        if invariants == "pxpy":
            np.testing.assert_allclose(s, ref, rtol=1e-9)
        else:  # (sx, sy) turns by -phi, against the image (sx + i sy: 3 phi - 4 phi)
            c, si = np.cos(-phi), np.sin(-phi)
            np.testing.assert_allclose(
                s, [c * ref[0] - si * ref[1], si * ref[0] + c * ref[1]], rtol=1e-9
            )
    # scaling a fronto-parallel object's image: move the camera along the optical axis
    near = MomentInvariants(build(pose(t=[0.0, 0.0, 1.0]), verts), invariants).value
    far = MomentInvariants(build(pose(t=[0.0, 0.0, 2.3]), verts), invariants).value
    np.testing.assert_allclose(far, near, rtol=1e-9)


def test_area_normalized_closed_form():
    """an = Z* sqrt(a*/a) (ViSP vpMomentAreaNormalized.cpp), L_an = -an / (2a) L_a."""
    cMo = next(poses(1, seed=5))
    m = ImageMoments.from_polygon(cMo, POLYGON)
    f = MomentArea(m, 0.02, 0.8)
    a = m.moment(0, 0)
    assert f.value[0] == pytest.approx(0.8 * np.sqrt(0.02 / a))
    L_a = m.interaction_matrix()[0]
    np.testing.assert_allclose(f.interaction_matrix()[0], -f.value[0] / (2 * a) * L_a, rtol=1e-12)
