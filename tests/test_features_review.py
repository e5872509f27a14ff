"""Defects found in review of the visual features, each checked through the public API: line planes
through the optical centre, desired features of another parametrisation, the scale of MomentAlpha's
sign test for point sets, and inputs that gave silent infinities or wrong values."""

from __future__ import annotations

import warnings

import numpy as np
import pinocchio as pin
import pytest

from qpservo.errors import InvalidDepthError, InvalidShapeError, InvalidValueError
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
    PolarPoint,
    Segment,
    ThetaU,
    Translation,
    TwoHalfD,
    project_line,
    transform_plane,
)
from qpservo.features.points import MAX_NORMALIZED
from qpservo.spatial import exp6, inverse, pose
from qpservo.task import VisualTask

H = 1e-6  # finite-difference step [m, rad]


def central_difference_matrix(make, cMo) -> np.ndarray:
    """(k, 6) central differences of the re-measured feature ``make(cMo)`` along the six basis
    twists of the camera, c'Mo = exp6(v h)^-1 cMo, angular components wrapped."""
    f = make(cMo)
    mask = f.angle_mask()
    cols = []
    for v in np.eye(6):
        d = make(inverse(exp6(v * H)) @ cMo).value - make(inverse(exp6(-v * H)) @ cMo).value
        d[mask] = (d[mask] + np.pi) % (2.0 * np.pi) - np.pi
        cols.append(d / (2.0 * H))
    return np.column_stack(cols)


# --- 1, 6, 8: line planes ------------------------------------------------------------------------
OP1, OP2 = np.array([-0.2, 0.0, 0.0]), np.array([0.2, 0.0, 0.0])  # the object x axis
PLANE_Y0 = np.array([0.0, 1.0, 0.0, 0.0])  # an object plane holding it


def _camera_in_plane_y0(rng) -> np.ndarray:
    """cMo of a camera whose centre lies in the object plane y = 0, 1 m from the line, looking at it."""
    p = np.array([rng.uniform(-0.1, 0.1), 0.0, -1.0])
    z = -p / np.linalg.norm(p)
    x = np.cross([0.3, 1.0, 0.2], z)
    x /= np.linalg.norm(x)
    return inverse(pose(np.column_stack([x, np.cross(z, x), z]), p))


def test_line_plane_through_the_optical_centre_up_to_rounding_is_refused():
    """The plane y = 0 holds the line and, seen from these cameras, the optical centre: its camera-frame
    D is 0 or a rounding residue (4e-18), which passed the exact D == 0 test and gave an interaction
    matrix twice the true one (the 0/0 of lambda). Line, Line.from_pose and project_line refuse it."""
    rng = np.random.default_rng(1)
    cameras = [_camera_in_plane_y0(rng) for _ in range(20)]
    residues = [cMo for cMo in cameras if transform_plane(cMo, PLANE_Y0)[3] != 0.0]
    assert len(residues) >= 5  # most of these planes are not exactly D = 0 in the camera frame
    for cMo in residues + cameras:
        plane_c = transform_plane(cMo, PLANE_Y0)
        assert abs(plane_c[3]) < 1e-17
        with pytest.raises(InvalidValueError, match="optical centre"):
            Line.from_pose(cMo, OP1, OP2, plane=PLANE_Y0)
        with pytest.raises(InvalidValueError, match="optical centre"):
            project_line(cMo, OP1, OP2, PLANE_Y0)
        rho, theta, _ = project_line(cMo, OP1, OP2)  # the default plane is fine
        with pytest.raises(InvalidValueError, match="optical centre"):
            Line(rho, theta, plane_c)


def test_line_face_plane_off_the_centre_gives_the_finite_difference_matrix():
    """A camera 5 cm off the plane y = 0: the same plane is accepted and its matrix is the finite
    difference of the re-measured line (and the default plane's matrix: every plane holding the line
    gives the same one)."""
    cMo = pose(pin.exp3(np.array([0.1, -0.2, 0.05])), np.array([0.02, 0.05, 1.0]))
    line = Line.from_pose(cMo, OP1, OP2, plane=PLANE_Y0)
    L_fd = central_difference_matrix(lambda M: Line.from_pose(M, OP1, OP2, plane=PLANE_Y0), cMo)
    np.testing.assert_allclose(line.interaction_matrix(), L_fd, atol=1e-7)
    np.testing.assert_allclose(Line.from_pose(cMo, OP1, OP2).interaction_matrix(), L_fd, atol=1e-7)


@pytest.mark.parametrize(
    ("plane", "match"),
    [
        ([0.0, 0.0, 0.0, 1.0], "zero normal"),  # no plane: L had no depth terms at all
        ([0.0, 0.0, 1.0, 1e-320], "optical centre"),  # 1/D overflowed to inf in L
        ([0.0, 0.0, 1.0, 0.0], "D = 0"),
    ],
)
def test_line_plane_without_normal_or_at_the_centre_is_refused(plane, match):
    with pytest.raises(InvalidValueError, match=match):
        Line(0.1, 0.2, plane)
    with pytest.raises(InvalidValueError, match=match):  # stacked: the bad row is named
        Line([0.1, 0.3], [0.2, -0.4], [[0.0, 0.0, 1.0, -1.0], plane])


# --- 2: a desired feature of another parametrisation ------------------------------------------------
POLYGON = np.array([[-0.1, -0.08, 0.0], [0.14, -0.05, 0.0], [0.09, 0.11, 0.0], [-0.06, 0.07, 0.0]])
CMO = pose(pin.exp3(np.array([0.1, 0.2, -0.3])), np.array([0.05, -0.02, 1.0]))
CDMO = pose(pin.exp3(np.array([-0.05, 0.1, 0.4])), np.array([0.0, 0.03, 0.8]))
R = pin.exp3(np.array([0.2, -0.1, 0.3]))
M = pose(R, [0.1, 0.2, 0.5])
POLY_C = ImageMoments.from_polygon(CMO, POLYGON)
POLY_D = ImageMoments.from_polygon(CDMO, POLYGON)
POINTS_D = ImageMoments.from_points(CDMO, POLYGON)

# (current, desired of the same class and size but another parametrisation, the same desired
# with the current's parametrisation); each mix used to give an error silently
MIXES = {
    "Segment raw vs normalized": (
        Segment(0.1, 0.0, 1.0, 0.3, 0.1, 1.2),
        Segment(0.1, 0.0, 1.0, 0.3, 0.1, 1.2, normalized=True),
        Segment(0.1, 0.0, 1.0, 0.3, 0.1, 1.2),
    ),
    "Translation cdMc vs cMo": (Translation(M, "cdMc"), Translation(M, "cMo"), Translation(M, "cdMc")),
    "ThetaU cdRc vs cRcd": (ThetaU(R, "cdRc"), ThetaU(R.T, "cRcd"), ThetaU(np.eye(3), "cdRc")),
    "MomentInvariants sxsy vs pxpy": (
        MomentInvariants(POLY_C), MomentInvariants(POLY_D, "pxpy"), MomentInvariants(POLY_D),
    ),
    "MomentInvariants polygon vs points": (
        MomentInvariants(POLY_C), MomentInvariants(POINTS_D), MomentInvariants(POLY_D),
    ),
    "ImageMoments polygon vs points": (POLY_C, POINTS_D, POLY_D),
    "MomentArea other a*": (
        MomentArea(POLY_C, POLY_D.area, 0.8), MomentArea(POLY_D, 2.0 * POLY_D.area, 0.8),
        MomentArea(POLY_D, POLY_D.area, 0.8),
    ),
    "MomentCenter other Z*": (
        MomentCenter(POLY_C, POLY_D.area, 0.8), MomentCenter(POLY_D, POLY_D.area, 1.0),
        MomentCenter(POLY_D, POLY_D.area, 0.8),
    ),
    "MomentAlpha polygon vs points": (MomentAlpha(POLY_C, POLY_D), MomentAlpha(POINTS_D), MomentAlpha(POLY_D)),
    "MomentCommon other a*": (
        MomentCommon(POLY_C, POLY_D.area, 0.8), MomentCommon(POLY_D, 2.0 * POLY_D.area, 0.8),
        MomentCommon(POLY_D, POLY_D.area, 0.8),
    ),
    "MomentCommon sxsy vs pxpy": (
        MomentCommon(POLY_C, POLY_D.area, 0.8), MomentCommon(POLY_D, POLY_D.area, 0.8, "pxpy"),
        MomentCommon(POLY_D, POLY_D.area, 0.8),
    ),
    "Depth other Z*": (Depth(0.1, 0.1, 1.0, 1.0), Depth(0.1, 0.1, 2.0, 2.0), Depth(0.1, 0.1, 1.0, 1.0)),
    "TwoHalfD other Z*": (
        TwoHalfD(0.1, 0.1, 1.2, 1.0, R), TwoHalfD(0.1, 0.1, 2.0, 2.0, np.eye(3)),
        TwoHalfD(0.1, 0.1, 1.0, 1.0, np.eye(3)),
    ),
}


@pytest.mark.parametrize("name", list(MIXES))
def test_a_desired_feature_of_another_parametrisation_is_refused(name):
    current, other, same = MIXES[name]
    assert current.value.shape == other.value.shape  # the old check (class and shape) let it through
    with pytest.raises(InvalidShapeError, match="not comparable"):
        current.error(other)
    with pytest.raises(InvalidShapeError, match="not comparable"):
        VisualTask().add(current, other)
    # the same desired object with the current's parametrisation is accepted
    task = VisualTask()
    task.add(current, same)
    np.testing.assert_allclose(task.error(), current.error(same))
    assert np.isfinite(current.error(same)).all()


# --- 3, 11: MomentAlpha's sign test for point sets ---------------------------------------------------
def _near_symmetric_points(d: float) -> np.ndarray:
    """A rectangle of points and an inner pair off the centre by d [m]: third-order moments ~ d."""
    return np.array([[-0.15, -0.05, 0.0], [0.15, -0.05, 0.0], [0.15, 0.05, 0.0], [-0.15, 0.05, 0.0],
                     [0.1, 0.0, 0.0], [-0.1 - d, 0.0, 0.0]])


def _alpha_error_deg(points: np.ndarray, Z: float, phi: float) -> float:
    """alpha - alpha* [deg] of the point set turned by phi about the optical axis, both at depth Z."""
    ref = ImageMoments.from_points(pose(np.eye(3), [0.0, 0.0, Z]), points)
    cur = ImageMoments.from_points(pose(pin.exp3(np.array([0.0, 0.0, phi])), [0.0, 0.0, Z]), points)
    return float(np.degrees(MomentAlpha(cur, reference=ref).error(MomentAlpha(ref))[0]))


def test_moment_alpha_decision_for_points_does_not_depend_on_depth():
    """The sign test's threshold was applied to mu3 / a^(5/2), which for points grows as Z^2: with
    d = 1e-6 to 2e-6 the same point set turned by 150 deg read +150 deg at 5 m and -30 deg at 0.2 m.
    With mu3 / a^(3/2) the decision is the same at every depth, on both sides of the threshold."""
    phi = np.radians(150.0)
    decisions = []
    for d in (5e-7, 1e-6, 2e-6, 4e-6, 1e-5, 1e-3):
        near, far = (_alpha_error_deg(_near_symmetric_points(d), Z, phi) for Z in (0.2, 5.0))
        assert near == pytest.approx(far, abs=1e-6), d
        decisions.append(round(near))
    # weak asymmetries read alpha modulo pi (-30 deg), strong ones the true +150 deg
    assert -30 in decisions and 150 in decisions
    assert decisions[-1] == 150


def test_moment_alpha_keeps_its_branch_under_mild_perspective():
    """A mildly asymmetric quadrilateral tilted 5 deg and turned -23.4 deg: one scale-free third-order
    moment near zero changes sign under the tilt alone. Adding pi on any one sign change (ViSP's rule)
    read alpha = 161 deg and every law stalled 1.65 rad off; the branch whose moments are nearer the
    reference's reads the turn, as the same turn without tilt does."""
    oP = np.array([[-0.12, -0.08, 0], [0.1, -0.1, 0], [0.13, 0.09, 0], [-0.1, 0.1, 0]])
    cdMo = pose(np.eye(3), [0.0, 0.0, 0.5])
    desired = ImageMoments.from_polygon(cdMo, oP)
    flat = MomentAlpha(ImageMoments.from_polygon(pose(pin.exp3(-np.radians([0.0, 0.0, 23.4])), [0, 0, 0.5]), oP),
                       reference=desired)
    tilted = MomentAlpha(ImageMoments.from_polygon(pose(pin.exp3(-np.radians([5.0, 2.5, 23.4])), [0, 0, 0.5]), oP),
                         reference=desired)
    alpha_star = MomentAlpha(desired).value[0]
    assert np.degrees(flat.value[0] - alpha_star) == pytest.approx(-23.4, abs=0.1)
    assert abs(np.degrees(tilted.value[0] - flat.value[0])) < 5.0  # not 180 deg away


@pytest.mark.parametrize("threshold", [np.nan, -1e-6, np.inf, None])
def test_moment_alpha_threshold_must_be_finite_and_non_negative(threshold):
    m = ImageMoments([0.0, 0.2, 0.2, 0.0], [0.0, 0.0, 0.1, 0.1], [0.0, 0.0, 1.0])
    with pytest.raises(InvalidValueError, match="threshold"):
        MomentAlpha(m, reference=m, threshold=threshold)
    assert MomentAlpha(m, reference=m, threshold=0.0).threshold == 0.0


# --- 4, 5: how sx, sy and px, py behave (as the docs now say) -----------------------------------------
def test_sxsy_turns_against_the_image_as_documented():
    """Turning the object by phi about the optical axis turns alpha by +phi and (sx, sy) by -phi
    (sx + i sy = (c2 + i s2) conj((c1 + i s1)^2): 3 phi - 4 phi); the docs said +phi."""
    fronto = pose(t=[0.0, 0.0, 1.0])
    m0 = ImageMoments.from_polygon(fronto, POLYGON)
    s0, a0 = MomentInvariants(m0).value, MomentAlpha(m0).value[0]
    for phi in (0.3, 1.0, -0.7):
        m = ImageMoments.from_polygon(pose(pin.exp3(np.array([0.0, 0.0, phi]))) @ fronto, POLYGON)
        s, a = MomentInvariants(m).value, MomentAlpha(m).value[0]
        turn = np.angle((s[0] + 1j * s[1]) / (s0[0] + 1j * s0[1]))
        assert a - a0 == pytest.approx(phi, abs=1e-9)
        assert turn == pytest.approx(-phi, abs=1e-9)
        assert np.hypot(*s) == pytest.approx(np.hypot(*s0), rel=1e-9)


def test_pxpy_rows_vanish_at_a_fronto_parallel_pose_only_for_a_centred_symmetric_object():
    """The docs claimed px, py's rows of L vanish at any fronto-parallel pose: for the 4-vertex polygon
    centred 1 m ahead their wx, wy columns are 0.054 (finite differences agree), sx, sy's 0.13; they
    vanish for a rectangle centred on the optical axis."""
    rectangle = np.array([[-0.15, -0.05, 0.0], [0.15, -0.05, 0.0], [0.15, 0.05, 0.0], [-0.15, 0.05, 0.0]])
    for verts, vanish in ((POLYGON, False), (rectangle, True)):
        cMo = pose(t=np.array([0.0, 0.0, 1.0]) - verts.mean(axis=0))  # centroid on the axis, 1 m
        def make(M, verts=verts):
            return MomentInvariants(ImageMoments.from_polygon(M, verts), "pxpy")
        L, L_fd = make(cMo).interaction_matrix(), central_difference_matrix(make, cMo)
        np.testing.assert_allclose(L, L_fd, atol=1e-8)
        np.testing.assert_allclose(L[:, [0, 1, 2, 5]], 0.0, atol=1e-12)  # translation, scale, wz
        if vanish:
            np.testing.assert_allclose(L[:, 3:5], 0.0, atol=1e-12)
        else:
            sxsy = MomentInvariants(ImageMoments.from_polygon(cMo, verts)).interaction_matrix()
            assert 0.01 < np.abs(L[:, 3:5]).max() < np.abs(sxsy[:, 3:5]).max()


# --- 7, 8, 9, 12, 13: inputs that gave infinities, wrong values or a raw numpy error ------------------
def _no_warning(make):
    """``make()`` with warnings as errors (an overflow or a division by zero must not be how it fails)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        return make()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: ImagePoint(0.1, 0.1, 1e-310), "ImagePoint Z of point 0 is 1e-310 m"),  # L held -inf, inf
        (lambda: ImagePoint([0.1, 0.2], [0.1, 0.0], [1.0, 1e-200]), "point 1"),
        (lambda: PolarPoint(1e-320, 0.0, 1.0), "rho"),  # 1/rho overflowed in L
        (lambda: PolarPoint(0.1, 0.0, 1e-320), "PolarPoint Z"),
        (lambda: Depth(0.1, 0.1, 1e-320, 1.0), "Depth Z"),
        (lambda: Depth(0.1, 0.1, 1.0, 1e-320), "Z_desired"),
        (lambda: Segment(0.1, 0.1, 1e-320, 0.2, 0.1, 1.0), "Z1"),
    ],
)
def test_depths_and_radii_whose_inverse_overflows_are_refused(make, match):
    with pytest.raises(InvalidValueError, match=match):
        _no_warning(make)


def test_a_tiny_desired_depth_is_refused_only_where_its_log_ratio_overflows():
    # Z* enters only log(Z/Z*): Z* = 1e-200 gives a finite value (460.5) and was refused as if it
    # were in the interaction matrix
    d = _no_warning(lambda: Depth(0.1, 0.1, 1.0, 1e-200))
    assert np.isfinite(d.error(d)).all() and np.isfinite(d.interaction_matrix()).all()
    with pytest.raises(InvalidValueError, match=r"Z/Z\* in the feature log\(Z/Z\*\) overflows"):
        _no_warning(lambda: Depth(0.1, 0.1, 1.0, 1e-320))


def test_small_but_representable_depths_keep_a_finite_matrix():
    for f in (ImagePoint(0.1, 0.1, 1e-100), PolarPoint(1e-100, 0.3, 1e-100), Depth(0.1, 0.1, 1e-100, 1.0)):
        L = _no_warning(f.interaction_matrix)
        assert np.isfinite(L).all() and np.abs(L).max() >= 1e99


def test_polar_point_with_negative_rho_is_refused():
    """rho = |p|: (-0.1, 0) was accepted and read an error of (-0.2, -pi) against the same image point
    (0.1, pi) built from its Cartesian coordinates."""
    with pytest.raises(InvalidValueError, match="must be > 0"):
        PolarPoint(-0.1, 0.0, 1.0)
    with pytest.raises(InvalidValueError, match="must be > 0"):
        PolarPoint([0.1, -0.2], [0.0, 1.0], 1.0)
    same = PolarPoint.from_cartesian(-0.1, 0.0, 1.0)
    np.testing.assert_allclose(same.value, [0.1, np.pi])
    np.testing.assert_allclose(PolarPoint(0.1, np.pi, 1.0).error(same), 0.0, atol=1e-15)


def test_two_half_d_from_a_pose_at_zero_depth_is_refused_before_dividing():
    """Z = 0 divided first (a RuntimeWarning, then 'must be finite, got [inf nan 0 1]')."""
    with pytest.raises(InvalidDepthError, match="depth in the current camera"):
        _no_warning(lambda: TwoHalfD.from_pose(pose(t=[0.0, 0.0, 0.0]), pose(t=[0.0, 0.0, 1.0]), [0.1, 0.0, 0.0]))
    f = _no_warning(lambda: TwoHalfD.from_pose(pose(t=[0.0, 0.0, 0.5]), pose(t=[0.0, 0.0, 1.0]), [0.1, 0.0, 0.0]))
    np.testing.assert_allclose(f.value[:3], [0.2, 0.0, np.log(0.5)])


def test_circle_radius_is_validated_as_a_number():
    """A string radius raised numpy's TypeError ('ufunc isfinite not supported')."""
    cMo = pose(t=[0.0, 0.0, 1.0])
    with pytest.raises(InvalidValueError, match="circle radius"):
        Ellipse.from_circle(cMo, [0, 0, 0], [0, 0, 1], "a")
    for bad in (np.nan, 0.0, -0.1, None):
        with pytest.raises(InvalidValueError, match="circle radius"):
            Ellipse.from_circle(cMo, [0, 0, 0], [0, 0, 1], bad)
    np.testing.assert_array_equal(Ellipse.from_circle(cMo, [0, 0, 0], [0, 0, 1], "0.1").value,
                                  Ellipse.from_circle(cMo, [0, 0, 0], [0, 0, 1], 0.1).value)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Segment(300.0, 200.0, 1.0, 310.0, 200.0, 1.0), "Segment x1 of segment 0 is 300"),
        (lambda: Segment([0.1, 0.1], [0.0, 0.0], 1.0, [0.2, 0.2], [0.0, 480.0], 1.0), "y2 of segment 1"),
        (lambda: Depth(300.0, 200.0, 1.0, 1.0), "Depth x of point 0 is 300"),
        (lambda: PolarPoint(360.0, 0.5, 1.0), "PolarPoint"),
        (lambda: Ellipse(320.0, 240.0, 100.0, 0.0, 100.0, [0.0, 0.0, 1.0]), "Ellipse xc"),
    ],
)
def test_pixel_coordinates_passed_by_mistake_are_refused(make, match):
    """ImagePoint refused |x|, |y| > 10 (pixels, 84 deg off axis); these took them: Segment(300, ...)
    had a value (305, 200, 10, pi) and |L| up to 9.3e4."""
    with pytest.raises(InvalidValueError, match=match) as info:
        make()
    assert "pixel_to_normalized" in str(info.value)


def test_geometry_far_off_axis_is_taken_by_from_points_as_image_points_take_it():
    """3-D points 87 deg off the optical axis (x = 20) are geometry, not pixels by mistake:
    ``PolarPoint.from_points`` and ``Segment.from_points`` take them, as ``ImagePoint.from_points``
    does (they raised "pixels?"), with the interaction matrix of the re-measured points."""
    oP = np.array([[20.0, 0.1, 0.0], [0.1, 0.2, 0.0]])  # object frame; the camera 1 m behind its plane
    cMo = np.eye(4)
    cMo[2, 3] = 1.0
    cP = transform(cMo, oP)
    assert cP[0, 0] / cP[0, 2] > MAX_NORMALIZED  # beyond the measurement's bound
    for make in (lambda M: PolarPoint.from_points(transform(M, oP)),
                 lambda M: Segment.from_points(*transform(M, oP))):
        f = make(cMo)
        np.testing.assert_allclose(f.interaction_matrix(), central_difference_matrix(make, cMo), rtol=1e-5, atol=1e-6)
    with pytest.raises(InvalidValueError, match="pixel_to_normalized"):  # the measurement form still refuses it
        PolarPoint.from_cartesian(20.0, 0.1, 1.0)
    # the normalized segments (their matrix grows as x^2 / l) keep the 84 deg bound, said as geometry
    with pytest.raises(InvalidValueError, match=r"endpoint 1 of segment 0 is 87\.1 deg off .*normalized=False") as info:
        Segment.from_points(*cP, normalized=True)
    assert "pixel" not in str(info.value)
    with pytest.raises(InvalidValueError, match=r"endpoint 2 of segment 0 is 87\.4 deg off the optical axis \(y = Y/Z = 20"):
        Segment.from_points([0.0, 0.0, 1.0], [9.0, 20.0, 1.0], normalized=True)  # the angle of both coordinates
    for kind in (ImagePoint, PolarPoint):  # a point lost from such a task: the others are kept as made
        three = np.vstack([cP, [[0.0, 0.1, 1.0]]])
        task = VisualTask()
        task.add(kind.from_points(three + 0.01), kind.from_points(three))
        task.update(0, kind.from_points(three[1:] + 0.01), visible=[False, True, True])
        np.testing.assert_allclose(task.error(), kind.from_points(three[1:] + 0.01).error(kind.from_points(three[1:])),
                                   rtol=0, atol=1e-15)


def transform(cMo, oP):
    return oP @ cMo[:3, :3].T + cMo[:3, 3]


def test_normalized_coordinates_up_to_the_bound_are_accepted():
    x = 0.999 * MAX_NORMALIZED
    for f in (Segment(x, -x, 1.0, 0.0, 0.0, 1.2), Depth(x, -x, 1.0, 1.2), PolarPoint(x, 0.0, 1.0),
              Ellipse(x, -x, 0.01, 0.0, 0.01, [0.0, 0.0, 1.0])):
        assert np.isfinite(f.interaction_matrix()).all()


# --- 10: self-intersecting polygons --------------------------------------------------------------------
def test_self_intersecting_polygon_is_refused_even_with_a_nonzero_net_area():
    """The bow-tie (0, 0), (0.1, 0.1), (0, 0.1), (0.12, 0) was accepted with m00 = 0.001 (its two loops
    counted with opposite signs) though it covers 0.00555: only a net area of 0 was refused."""
    with pytest.raises(InvalidValueError, match="edges 0 .* and 2 .* cross"):
        ImageMoments([0.0, 0.1, 0.0, 0.12], [0.0, 0.1, 0.1, 0.0], [0.0, 0.0, 1.0])
    with pytest.raises(InvalidValueError, match="cross"):  # its image, from an object-frame polygon
        ImageMoments.from_polygon(CMO, np.array([[0, 0, 0], [0.1, 0.1, 0], [0, 0.1, 0], [0.12, 0, 0.0]]))
    # a crossing through a vertex (exactly, or within rounding) was missed by the strict test: m00 =
    # 0.0003 for a covered area of 0.0005
    for eps in (0.0, 1e-13):
        with pytest.raises(InvalidValueError, match="cross"):
            ImageMoments([0.0, 0.01, 0.03, 0.03, 0.0], [0.0, 0.01 + eps, 0.03, -0.01, 0.02], [0.0, 0.0, 1.0])
    # simple polygons (convex, concave, either direction) still pass, their area that of a fan of triangles
    concave = np.array([[0.0, 0.0], [0.3, -0.05], [0.25, 0.2], [0.1, 0.08], [-0.05, 0.22]])
    for verts in (concave, concave[::-1], POLYGON[:, :2]):
        m = ImageMoments(verts[:, 0], verts[:, 1], [0.0, 0.0, 1.0])
        u, w = verts[1:-1] - verts[0], verts[2:] - verts[0]
        fan = 0.5 * np.sum(u[:, 0] * w[:, 1] - u[:, 1] * w[:, 0])
        assert m.moment(0, 0) == pytest.approx(abs(fan), rel=1e-12)
    moments = ImageMoments.from_polygon(CMO, POLYGON)
    np.testing.assert_allclose(moments.interaction_matrix(),
                               central_difference_matrix(lambda M: ImageMoments.from_polygon(M, POLYGON), CMO),
                               atol=1e-8)
