"""Finite-difference checks of every feature's interaction matrix, L v = ds/dt.

Each feature is re-measured from the scene (object geometry + pose ``cMo``) after the camera moves
by a body twist: c' = c exp6(v h), i.e. ``cMo' = exp6(v h)^-1 cMo`` (and so ``cdMc' = cdMc exp6(v h)``,
``cMcd' = exp6(v h)^-1 cMcd`` for the pose features built from ``cdMo`` and ``cMo``). The central
difference (s(h) - s(-h)) / 2h has error O(h^2) + O(eps/h), about 1e-10 here.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from qpservo.features import (
    Depth,
    Ellipse,
    ImageMoments,
    ImagePoint,
    Line,
    MomentAlpha,
    MomentArea,
    MomentCenter,
    MomentCommon,
    MomentInvariants,
    Point3D,
    PolarPoint,
    Segment,
    ThetaU,
    Translation,
    TwoHalfD,
    transform_points,
    wrap_angle,
)
from qpservo.spatial import exp6, inverse, pose

H = 1e-6
RTOL = 1e-6
SEEDS = range(8)
TWISTS_PER_STATE = 3

# --- object geometry (object frame, metres) --------------------------------------------------
POINTS = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.12, 0.1, 0.02], [-0.1, 0.1, -0.03]])
# non-symmetric planar quadrilateral in z = 0 (so alpha, sx, sy are well defined)
POLYGON = np.array([[-0.1, -0.08, 0.0], [0.14, -0.05, 0.0], [0.09, 0.11, 0.0], [-0.06, 0.07, 0.0]])
# dense-enough planar point set for discrete moments
PLANAR_POINTS = np.vstack([POLYGON, [[0.02, 0.0, 0.0], [0.05, 0.04, 0.0], [-0.03, -0.02, 0.0]]])
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
LINE_P1, LINE_P2 = np.array([-0.2, 0.05, 0.0]), np.array([0.2, 0.1, 0.0])
OBJECT_PLANE = np.array([0.0, 0.0, 1.0, 0.0])  # z = 0 in the object frame
CIRCLE = dict(center=np.array([0.02, -0.01, 0.0]), normal=np.array([0.1, -0.2, 1.0]), radius=0.08)
CDMO = pose(pin.exp3(np.array([0.1, -0.15, 0.2])), np.array([0.02, -0.03, 0.9]))
ZD = np.array([0.9, 1.0, 1.1, 1.2])
DESIRED_POLYGON = ImageMoments.from_polygon(CDMO, POLYGON)


def random_state(rng: np.random.Generator) -> np.ndarray:
    """A camera looking at the object: cMo with the object 0.7-1.4 m ahead, near the optical axis,
    seen under a tilt up to about 0.5 rad."""
    R = pin.exp3(rng.uniform(-0.45, 0.45, size=3))
    t = np.array([rng.uniform(-0.1, 0.1), rng.uniform(-0.1, 0.1), rng.uniform(0.7, 1.4)])
    return pose(R, t)


# --- feature factories: cMo -> feature ------------------------------------------------------
def _cp(cMo):
    return transform_points(cMo, POINTS)


FACTORIES = {
    "ImagePoint": lambda cMo: ImagePoint.from_points(_cp(cMo)),
    "PolarPoint": lambda cMo: PolarPoint.from_points(_cp(cMo)),
    "Point3D": lambda cMo: Point3D.from_points(_cp(cMo)),
    "Depth": lambda cMo: Depth(
        *ImagePoint.from_points(_cp(cMo)).value.reshape(-1, 2).T, _cp(cMo)[:, 2], ZD
    ),
    "Line": lambda cMo: Line.from_pose(cMo, LINE_P1, LINE_P2),
    "Line(object plane)": lambda cMo: Line.from_pose(cMo, LINE_P1, LINE_P2, plane=OBJECT_PLANE),
    "Line(square edges)": lambda cMo: Line.from_segments(cMo, SQUARE, np.roll(SQUARE, -1, axis=0)),
    "Segment": lambda cMo: Segment.from_pose(cMo, SQUARE, np.roll(SQUARE, -1, axis=0)),
    "Segment(normalized)": lambda cMo: Segment.from_pose(
        cMo, SQUARE, np.roll(SQUARE, -1, axis=0) + [0, 0, 0.05], normalized=True
    ),
    "Ellipse": lambda cMo: Ellipse.from_circle(cMo, **CIRCLE),
    "ImageMoments(polygon)": lambda cMo: ImageMoments.from_polygon(cMo, POLYGON, order=4),
    "ImageMoments(points)": lambda cMo: ImageMoments.from_points(cMo, PLANAR_POINTS, order=4),
    "MomentArea": lambda cMo: MomentArea(
        ImageMoments.from_polygon(cMo, POLYGON), DESIRED_POLYGON.area, 0.9
    ),
    "MomentCenter": lambda cMo: MomentCenter(
        ImageMoments.from_polygon(cMo, POLYGON), DESIRED_POLYGON.area, 0.9
    ),
    "MomentAlpha(reference)": lambda cMo: MomentAlpha(
        ImageMoments.from_polygon(cMo, POLYGON), reference=DESIRED_POLYGON
    ),
    "MomentInvariants(sxsy)": lambda cMo: MomentInvariants(ImageMoments.from_polygon(cMo, POLYGON)),
    "MomentInvariants(pxpy)": lambda cMo: MomentInvariants(
        ImageMoments.from_polygon(cMo, POLYGON), kind="pxpy"
    ),
    "MomentCommon(polygon)": lambda cMo: MomentCommon.pair(
        ImageMoments.from_polygon(cMo, POLYGON), DESIRED_POLYGON, 0.9
    )[0],
    "MomentCommon(points)": lambda cMo: MomentCommon(
        ImageMoments.from_points(cMo, PLANAR_POINTS), 0.05, 0.9, invariants="pxpy"
    ),
    "Translation(cdMc)": lambda cMo: Translation.from_pose(CDMO @ inverse(cMo), kind="cdMc"),
    "Translation(cMcd)": lambda cMo: Translation.from_pose(cMo @ inverse(CDMO), kind="cMcd"),
    "Translation(cMo)": lambda cMo: Translation.from_pose(cMo, kind="cMo"),
    "ThetaU(cdRc)": lambda cMo: ThetaU.from_pose(CDMO @ inverse(cMo), kind="cdRc"),
    "ThetaU(cRcd)": lambda cMo: ThetaU.from_pose(cMo @ inverse(CDMO), kind="cRcd"),
    "TwoHalfD": lambda cMo: TwoHalfD.from_pose(cMo, CDMO, POINTS[2]),
}


def central_difference(make, cMo, v) -> np.ndarray:
    """(s(h) - s(-h)) / 2h for the camera moved by exp6(+-v h); angular components wrapped."""
    f = make(cMo)
    sp = make(inverse(exp6(v * H)) @ cMo).value
    sm = make(inverse(exp6(-v * H)) @ cMo).value
    d = sp - sm
    mask = f.angle_mask()
    d[mask] = wrap_angle(d[mask])
    return d / (2.0 * H)


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize("name", list(FACTORIES))
def test_interaction_matrix_matches_finite_differences(name, seed):
    make = FACTORIES[name]
    rng = np.random.default_rng(1000 * seed + len(name))
    cMo = random_state(rng)
    f = make(cMo)
    L = f.interaction_matrix()
    assert L.shape == (f.dim, 6)
    assert np.all(np.isfinite(L))
    for _ in range(TWISTS_PER_STATE):
        v = rng.normal(size=6) * np.array([0.2, 0.2, 0.2, 0.5, 0.5, 0.5])
        fd = central_difference(make, cMo, v)
        np.testing.assert_allclose(L @ v, fd, rtol=RTOL, atol=RTOL * (1.0 + np.abs(fd).max()))


@pytest.mark.parametrize("name", list(FACTORIES))
def test_interaction_matrix_columns_along_basis_twists(name):
    """Each column of L is the rate of s under one unit twist (catches a swapped column)."""
    make = FACTORIES[name]
    cMo = random_state(np.random.default_rng(7))
    L = make(cMo).interaction_matrix()
    J = np.column_stack([central_difference(make, cMo, e) for e in np.eye(6)])
    np.testing.assert_allclose(L, J, rtol=RTOL, atol=RTOL * (1.0 + np.abs(J).max()))
