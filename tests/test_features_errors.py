"""Feature errors s - s* (angle wrapping, zero desired of pose features) and every bad-input raise."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

import qpservo as qs
from qpservo.errors import (
    InvalidDepthError,
    InvalidShapeError,
    InvalidValueError,
    NonFiniteError,
    QpServoError,
    UnknownOptionError,
)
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
    line_plane,
    plane_from_point_normal,
    polygon_plane,
    project_circle,
    project_line,
    project_polygon,
    two_half_d,
)
from qpservo.features.geometry import inverse_depth_plane
from qpservo.spatial import inverse, pose

PI = np.pi
CMO = pose(pin.exp3(np.array([0.1, 0.2, -0.3])), np.array([0.05, -0.02, 1.0]))
CDMO = pose(pin.exp3(np.array([-0.05, 0.1, 0.4])), np.array([0.0, 0.03, 0.8]))
POLYGON = np.array([[-0.1, -0.08, 0.0], [0.14, -0.05, 0.0], [0.09, 0.11, 0.0], [-0.06, 0.07, 0.0]])
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
PLANE = (0.0, 0.0, 1.0, -1.0)


# --- errors s - s* -----------------------------------------------------------------------
def test_image_point_error_is_difference():
    s = ImagePoint([0.1, -0.2], [0.3, 0.0], 1.0)
    sd = ImagePoint([0.0, -0.1], [0.1, 0.2], 2.0)
    np.testing.assert_allclose(s.error(sd), [0.1, 0.2, -0.1, -0.2])


@pytest.mark.parametrize(
    ("theta", "theta_d", "expected"),
    [(PI - 0.1, -PI + 0.1, -0.2), (-PI + 0.05, PI - 0.05, 0.1), (0.3, 0.1, 0.2)],
)
def test_polar_point_theta_wrapped(theta, theta_d, expected):
    e = PolarPoint([0.5, 0.2], [theta, 0.0], 1.0).error(PolarPoint([0.4, 0.2], [theta_d, 0.0], 1.0))
    np.testing.assert_allclose(e, [0.1, expected, 0.0, 0.0], atol=1e-12)


@pytest.mark.parametrize(
    ("theta", "theta_d", "expected"), [(PI - 0.1, -PI + 0.1, -0.2), (-PI + 0.05, PI - 0.05, 0.1)]
)
def test_line_theta_wrapped(theta, theta_d, expected):
    e = Line(0.2, theta, PLANE).error(Line(0.1, theta_d, PLANE))
    np.testing.assert_allclose(e, [0.1, expected], atol=1e-12)


def test_stacked_lines_wrap_every_theta():
    s = Line([0.2, 0.3], [PI - 0.1, PI - 0.2], PLANE)
    sd = Line([0.1, 0.3], [-PI + 0.1, -PI + 0.2], PLANE)
    np.testing.assert_allclose(s.error(sd), [0.1, -0.2, 0.0, -0.4], atol=1e-12)


def test_segment_alpha_wrapped_and_values():
    # alpha = atan2(y1 - y2, x1 - x2): endpoints chosen so that alpha is just below +pi / above -pi
    s = Segment(-0.1, 0.01, 1.0, 0.1, 0.0, 1.0)  # atan2(0.01, -0.2) = pi - 0.04996
    sd = Segment(-0.1, -0.01, 1.0, 0.1, 0.0, 1.0)  # atan2(-0.01, -0.2) = -pi + 0.04996
    a = np.arctan2(0.01, -0.2)
    np.testing.assert_allclose(s.value, [0.0, 0.005, np.hypot(0.2, 0.01), a])
    e = s.error(sd)
    np.testing.assert_allclose(e, [0.0, 0.01, 0.0, 2 * a - 2 * PI], atol=1e-12)
    assert abs(e[3]) < 0.2


def test_segment_normalized_value():
    s = Segment(0.3, 0.1, 1.0, 0.1, 0.1, 2.0, normalized=True)
    np.testing.assert_allclose(s.value, [0.2 / 0.2, 0.1 / 0.2, 1 / 0.2, 0.0])


def test_ellipse_error_is_difference():
    s = Ellipse(0.1, 0.2, 0.01, 0.002, 0.02, (0.0, 0.0, 1.0))
    sd = Ellipse(0.0, 0.0, 0.02, 0.0, 0.02, (0.0, 0.0, 1.0))
    np.testing.assert_allclose(s.error(sd), [0.1, 0.2, -0.01, 0.002, 0.0])


def test_depth_error_needs_no_desired():
    d = Depth([0.1, 0.0], [0.0, 0.2], [2.0, 1.0], [1.0, 1.0])
    np.testing.assert_allclose(d.error(), [np.log(2.0), 0.0])


@pytest.mark.parametrize("kind", ["cdMc", "cMcd"])
def test_translation_zero_desired(kind):
    M = pose(pin.exp3(np.array([0.3, 0.0, 0.1])), np.array([0.1, -0.2, 0.3]))
    t = Translation.from_pose(M, kind)
    np.testing.assert_allclose(t.zero_desired().value, 0.0)
    np.testing.assert_allclose(t.error(), [0.1, -0.2, 0.3])


def test_translation_cmo_needs_desired_and_subtracts_it():
    t = Translation.from_pose(CMO, kind="cMo")
    with pytest.raises(QpServoError, match="cdMo"):
        t.error()
    np.testing.assert_allclose(
        t.error(Translation.from_pose(CDMO, kind="cMo")), CMO[:3, 3] - CDMO[:3, 3]
    )


@pytest.mark.parametrize("kind", ["cdRc", "cRcd"])
def test_theta_u_zero_desired(kind):
    tu = np.array([0.2, -0.4, 0.1])
    f = ThetaU.from_pose(pose(pin.exp3(tu)), kind)
    np.testing.assert_allclose(f.zero_desired().value, 0.0, atol=1e-15)
    np.testing.assert_allclose(f.error(), tu, atol=1e-12)
    # a 3x3 rotation is accepted as well as the 4x4 pose
    np.testing.assert_allclose(ThetaU(pin.exp3(tu), kind).value, tu, atol=1e-12)


def test_theta_u_no_wrapping_near_pi():
    """theta u is not an angle pair: its components are not wrapped (as ViSP)."""
    tu = np.array([0.0, 0.0, PI - 0.01])
    e = ThetaU(pin.exp3(tu)).error(ThetaU(pin.exp3(-tu)))
    np.testing.assert_allclose(e, 2 * tu, atol=1e-9)


def test_two_half_d_error():
    oP = np.array([0.05, 0.02, 0.0])
    cur, des = two_half_d(CMO, CDMO, oP)
    cP = CMO[:3, :3] @ oP + CMO[:3, 3]
    cdP = CDMO[:3, :3] @ oP + CDMO[:3, 3]
    cdMc = CDMO @ inverse(CMO)
    expected = np.concatenate(
        [cP[:2] / cP[2] - cdP[:2] / cdP[2], [np.log(cP[2] / cdP[2])], pin.log3(cdMc[:3, :3])]
    )
    np.testing.assert_allclose(cur.error(des), expected, atol=1e-12)
    np.testing.assert_allclose(des.value[2:], 0.0, atol=1e-12)
    assert [type(f) for f in cur.features] == [ImagePoint, Depth, ThetaU]
    np.testing.assert_allclose(
        cur.interaction_matrix(), np.vstack([f.interaction_matrix() for f in cur.features])
    )


def test_moment_alpha_wrapped_in_error():
    m = ImageMoments.from_polygon(CMO, POLYGON)
    a = MomentAlpha(m)
    assert a.angle_mask().tolist() == [True]
    assert MomentCommon(m, m.area, 1.0).angle_mask().tolist() == [False] * 5 + [True]
    # rotating the camera about its optical axis by phi turns the image by -phi: alpha moves by -phi
    for phi in (0.4, 2.0, -2.5):
        turned = pose(pin.exp3(np.array([0.0, 0.0, -phi]))) @ CMO
        e = MomentAlpha(ImageMoments.from_polygon(turned, POLYGON), reference=m).error(a)
        np.testing.assert_allclose(e, [-phi], atol=1e-9)


def test_moment_features_at_desired():
    m = ImageMoments.from_polygon(CDMO, POLYGON)
    cur, des = MomentCommon.pair(m, m, 0.8)
    np.testing.assert_allclose(cur.error(des), 0.0, atol=1e-12)
    xg, yg = m.moment(1, 0) / m.moment(0, 0), m.moment(0, 1) / m.moment(0, 0)
    np.testing.assert_allclose(des.value[:3], [0.8 * xg, 0.8 * yg, 0.8])
    np.testing.assert_allclose(MomentArea(m, m.area, 0.8).value, [0.8])
    np.testing.assert_allclose(MomentCenter(m, m.area, 0.8).value, [0.8 * xg, 0.8 * yg])


def test_features_without_default_desired_raise():
    for f in (
        ImagePoint(0.1, 0.2, 1.0),
        Line(0.1, 0.2, PLANE),
        Ellipse(0, 0, 0.01, 0, 0.01, (0, 0, 1)),
    ):
        with pytest.raises(QpServoError, match="explicit desired"):
            f.error()


def test_error_against_other_feature_type_raises():
    with pytest.raises(InvalidShapeError, match="Line"):
        Line(0.1, 0.2, PLANE).error(PolarPoint(0.1, 0.2, 1.0))


# --- bad input -------------------------------------------------------------------------------
@pytest.mark.parametrize(
    "make",
    [
        lambda: ImagePoint(0.1, 0.2, -1.0),
        lambda: ImagePoint([0.1, 0.0], [0.2, 0.0], [1.0, 0.0]),
        lambda: PolarPoint(0.1, 0.2, 0.0),
        lambda: Depth(0.1, 0.2, -1.0, 1.0),
        lambda: Depth(0.1, 0.2, 1.0, -1.0),
        lambda: ImagePoint.from_points([[0.0, 0.0, -1.0]]),
        lambda: Segment(0.1, 0.0, -1.0, 0.2, 0.0, 1.0),
        lambda: Segment(0.1, 0.0, 1.0, 0.2, 0.0, 0.0),
        lambda: Segment.from_points([0.0, 0.0, 1.0], [0.1, 0.0, -1.0]),
        lambda: project_polygon(pose(t=[0.0, 0.0, 0.05]), POLYGON * 1.0 + [0, 0, -0.1]),
        lambda: project_circle(pose(t=[0.0, 0.0, 0.02]), [0, 0, 0], [1, 0, 0.2], 0.1),
        lambda: ImageMoments.from_points(pose(t=[0, 0, -1.0]), POLYGON),
        # a line entirely behind the camera, parallel to the image plane, and one crossing Z = 0
        lambda: Line.from_pose(np.eye(4), [-0.1, 0.05, -1.0], [0.1, 0.05, -1.0]),
        lambda: Line.from_pose(np.eye(4), [-0.1, 0.05, -1.0], [0.1, 0.05, 1.0]),
        lambda: Line.from_pose(pose(t=[0, 0, -1.0]), [-0.1, 0.0, 0.0], [0.1, 0.0, 0.0], PLANE),
        lambda: Line.from_pose(np.eye(4), [-0.1, 0.05, 0.0], [0.1, 0.05, 1.0]),
        lambda: Line.from_segments(pose(t=[0, 0, 0.05]), SQUARE, SQUARE + [0, 0, -0.1]),
    ],
)
def test_non_positive_depth_raises(make):
    with pytest.raises(InvalidDepthError, match=r"> 0|front"):
        make()


@pytest.mark.parametrize("cP", [[[1e300, 0.0, 1e-300]], [[1e200, 0.0, 1e-10]], [[0.1, 0.1, 1e-200]]])
def test_from_points_refuses_a_projection_that_overflows(cP):
    """Finite points whose X/Z (or whose 1/Z in the interaction matrix) overflows are refused, never
    returned as infinite features."""
    with pytest.raises(InvalidValueError, match="beyond"):
        ImagePoint.from_points(cP)


def test_polar_point_rho_zero_raises():
    with pytest.raises(InvalidValueError, match="rho"):
        PolarPoint([0.1, 0.0], [0.2, 0.3], 1.0)


def test_line_plane_through_center_raises():
    with pytest.raises(InvalidValueError, match="D = "):
        Line(0.1, 0.2, (0.0, 0.0, 1.0, 0.0))
    with pytest.raises(InvalidValueError, match="optical center"):
        line_plane([0.0, 0.0, 1.0], [0.0, 0.0, 2.0])
    with pytest.raises(InvalidValueError, match="D = 0"):
        inverse_depth_plane([0.0, 0.0, 1.0, 0.0])


def test_project_line_checks():
    with pytest.raises(InvalidValueError, match="does not contain"):
        project_line(CMO, [0, 0, 0], [0.1, 0, 0], plane=(0.0, 1.0, 0.0, -0.5))
    with pytest.raises(InvalidValueError, match="projects to a point"):
        project_line(pose(t=[0, 0, 1.0]), [0, 0, 0], [0, 0, 0.5])


@pytest.mark.parametrize(
    ("make", "error"),
    [
        (lambda: ImagePoint(np.nan, 0.0, 1.0), NonFiniteError),
        (lambda: Line(np.inf, 0.2, PLANE), NonFiniteError),
        (lambda: Line(0.1, 0.2, (0.0, np.nan, 1.0, 1.0)), NonFiniteError),
        (lambda: Segment(0.1, np.nan, 1.0, 0.2, 0.0, 1.0), NonFiniteError),
        (lambda: Ellipse(0.0, 0.0, np.nan, 0.0, 0.01, (0, 0, 1)), NonFiniteError),
        (lambda: Ellipse(0.0, 0.0, 0.01, 0.0, 0.01, (0, np.inf, 1)), NonFiniteError),
        (lambda: ImageMoments([0.0, 0.1, np.nan], [0.0, 0.0, 0.1], (0, 0, 1)), NonFiniteError),
        (lambda: Translation(np.full((4, 4), np.nan)), NonFiniteError),
        (lambda: ThetaU(np.full((3, 3), np.inf)), NonFiniteError),
        (lambda: TwoHalfD(0.1, np.nan, 1.0, 1.0, np.eye(3)), NonFiniteError),
        (lambda: MomentArea(ImageMoments.from_polygon(CMO, POLYGON), np.nan, 1.0), NonFiniteError),
    ],
)
def test_non_finite_input_raises(make, error):
    with pytest.raises(error, match="finite"):
        make()


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Line([0.1, 0.2], [0.3], PLANE), "same length"),
        (lambda: Line([0.1, 0.2], [0.3, 0.1], np.zeros((3, 4)) + [0, 0, 1, 1]), r"\(2, 4\)"),
        (lambda: Line(0.1, 0.2, (0.0, 1.0, 1.0)), r"\(4,\)"),
        (lambda: Line(np.zeros((2, 2)), 0.2, PLANE), "shape"),
        (lambda: Segment([0.1, 0.2], [0.0, 0.1, 0.2], 1.0, 0.3, 0.3, 1.0), "x1 has 2 entries"),
        (lambda: Segment.from_points(np.zeros((2, 3)) + 1, np.ones((3, 3))), r"\(2, 3\)"),
        (lambda: Ellipse(0.0, 0.0, 0.01, 0.0, 0.01, (0, 0, 1, 1)), r"\(3,?\)"),
        (lambda: ImageMoments([0.0, 0.1, 0.1], [0.0, 0.1], (0, 0, 1)), r"\(3,?\)"),
        (lambda: ImageMoments([0.0, 0.1], [0.0, 0.1], (0, 0, 1)), "at least 3"),
        (lambda: ImageMoments([[0.0, 0.1, 0.2]], [[0.0, 0.1, 0.0]], (0, 0, 1)), "dimension"),
        (lambda: Translation(np.eye(3)), r"\(4, 4\)"),
        (lambda: Translation(np.diag([1.0, 2.0, 1.0, 1.0])), "homogeneous"),
        (lambda: ThetaU(np.eye(2)), r"\(3, 3\)"),
        (lambda: ThetaU(np.diag([1.0, 1.0, -1.0])), "rotation"),
        (lambda: MomentInvariants("not moments"), "ImageMoments"),
        (lambda: polygon_plane(np.zeros((2, 3))), "at least 3"),
    ],
)
def test_wrong_shape_raises(make, match):
    with pytest.raises(InvalidShapeError, match=match):
        make()


@pytest.mark.parametrize(
    ("make", "what", "valid"),
    [
        (lambda: Translation(np.eye(4), kind="cMw"), "Translation kind", ("cdMc", "cMcd", "cMo")),
        (
            lambda: Translation.from_pose(np.eye(4), kind="cdRc"),
            "Translation kind",
            ("cdMc", "cMcd", "cMo"),
        ),
        (lambda: ThetaU(np.eye(3), kind="cdMc"), "ThetaU kind", ("cdRc", "cRcd")),
        (
            lambda: ImageMoments([0, 1, 0], [0, 0, 1], (0, 0, 1), kind="dense"),
            "moment object kind",
            ("polygon", "points"),
        ),
        (
            lambda: MomentInvariants(ImageMoments.from_polygon(CMO, POLYGON), kind="c4c6"),
            "moment invariant kind",
            ("sxsy", "pxpy"),
        ),
    ],
)
def test_unknown_kind_lists_valid_options(make, what, valid):
    with pytest.raises(UnknownOptionError) as info:
        make()
    assert info.value.valid == valid
    assert what in str(info.value)
    for name in valid:
        assert name in str(info.value)


@pytest.mark.parametrize(
    ("make", "match"),
    [
        (lambda: Segment(0.1, 0.2, 1.0, 0.1, 0.2, 2.0), "l = 0"),
        (lambda: Ellipse(0.0, 0.0, 0.01, 0.02, 0.01, (0, 0, 1)), "positive definite"),
        (lambda: Ellipse(0.0, 0.0, -0.01, 0.0, 0.01, (0, 0, 1)), "n20=-0.01"),
        (lambda: Ellipse(0.5, 0.0, 0.01, 0.0, 0.01, (-4.0, 0.0, 1.0)), "in front"),
        (lambda: project_circle(CMO, [0, 0, 0], [0, 0, 1], 0.0), "radius"),
        (lambda: project_circle(CMO, [0, 0, 0], [0, 0, 0], 0.1), "non-zero"),
        (lambda: plane_from_point_normal([0, 0, 0], [0, 0, 0]), "non-zero"),
        (lambda: ImageMoments([0, 1, 2], [0, 1, 2], (0, 0, 1)), "zero area"),
        (lambda: ImageMoments([0, 1, 0], [0, 0, 1], (0, 0, 1), order=-1), "order"),
        (lambda: ImageMoments([0, 1, 0], [0, 0, 1], (0, 0, 1), order=2).moment(2, 1), r"\(2, 1\)"),
        (lambda: MomentInvariants(ImageMoments.from_polygon(CMO, POLYGON, order=2)), "order 3"),
        (
            lambda: MomentInvariants(ImageMoments.from_polygon(pose(t=[0, 0, 1.0]), SQUARE)),
            "isotropic",
        ),
        (lambda: MomentArea(ImageMoments.from_polygon(CMO, POLYGON), 0.0, 1.0), "area_desired"),
        (lambda: MomentCenter(ImageMoments.from_polygon(CMO, POLYGON), 0.1, -1.0), "depth_desired"),
        (
            lambda: project_polygon(CMO, POLYGON + [[0, 0, 0], [0, 0, 0], [0, 0, 0.01], [0, 0, 0]]),
            "coplanar",
        ),
        (lambda: polygon_plane([[0, 0, 1.0], [1, 1, 1.0], [2, 2, 1.0]]), "collinear"),
    ],
)
def test_invalid_value_raises(make, match):
    with pytest.raises(InvalidValueError, match=match):
        make()


def _turned(phi_deg, t=(0.02, 0.01, 1.0)):
    return pose(pin.exp3(np.array([0.0, 0.0, np.radians(phi_deg)])), np.array(t))


_A = np.linspace(0, 2 * PI, 64, endpoint=False)
DISC = np.column_stack([0.1 * np.cos(_A), 0.1 * np.sin(_A), np.zeros(64)])


@pytest.mark.parametrize("phi", [0.0, 10.0, 20.0, 30.0])
@pytest.mark.parametrize(
    "make",
    [
        lambda cMo: MomentAlpha(ImageMoments.from_polygon(cMo, SQUARE * 2.0)),
        lambda cMo: MomentAlpha(ImageMoments.from_polygon(cMo, DISC)),
        lambda cMo: MomentAlpha(ImageMoments.from_points(cMo, SQUARE)),
        lambda cMo: MomentAlpha(
            ImageMoments.from_polygon(cMo, POLYGON), ImageMoments.from_polygon(cMo, SQUARE)
        ),
        lambda cMo: MomentCommon(ImageMoments.from_polygon(cMo, SQUARE), 0.04, 1.0, "pxpy"),
        lambda cMo: MomentCommon.pair(
            ImageMoments.from_polygon(CMO, POLYGON),
            ImageMoments.from_polygon(cMo, SQUARE),
            1.0,
            "pxpy",
        ),
    ],
)
def test_moment_alpha_of_an_isotropic_object_raises(make, phi):
    """A square or a disc has mu20 = mu02 and mu11 = 0: its orientation is 0.5 atan2(0, 0), noise
    (it read -16, 0 with a NaN row, 80, 77 degrees for a square turned by 0, 10, 20, 30 degrees)."""
    with pytest.raises(InvalidValueError, match=r"orientation alpha .* undefined.*isotropic"):
        make(_turned(phi))


@pytest.mark.parametrize("shape", [POLYGON, SQUARE * [1.0, 1.01, 0.0]])
def test_moment_alpha_of_an_elongated_object_is_unchanged(shape):
    """A real elongated object, even a square stretched by 1 %, keeps its
    alpha = 0.5 atan2(2 mu11, mu20 - mu02)."""
    for phi in (0.0, 10.0, 20.0, 30.0):
        m = ImageMoments.from_polygon(_turned(phi), shape)
        mu = m.centered_jets()
        expected = 0.5 * np.arctan2(2 * mu[(1, 1)].value, mu[(2, 0)].value - mu[(0, 2)].value)
        a = MomentAlpha(m)
        assert a.value[0] == expected
        assert np.isfinite(a.interaction_matrix()).all()
        assert np.isfinite(MomentCommon(m, m.area, 1.0, "pxpy").interaction_matrix()).all()


@pytest.mark.parametrize("kind", ["polygon", "points"])
def test_moments_of_an_object_behind_the_camera_raise(kind):
    """1/Z = A x + B y + C <= 0 is an object behind the camera (or at infinity), refused as Ellipse does."""
    x, y = [0.0, 0.1, 0.1, 0.0], [0.0, 0.0, 0.1, 0.1]
    for plane in ((0.0, 0.0, -1.0), (0.0, 0.0, 0.0), (-20.0, 0.0, 1.0)):
        with pytest.raises(InvalidValueError, match="in front of the camera"):
            ImageMoments(x, y, plane, kind)
    ImageMoments(x, y, (-5.0, 0.0, 1.0), kind)  # 1/Z = 0.5 at x = 0.1: in front


@pytest.mark.parametrize(
    "make",
    [
        lambda m: MomentArea(m, 0.1, 1.0).value,
        lambda m: MomentCenter(m, 0.1, 1.0).value,
        lambda m: MomentCommon(m, 0.1, 1.0, "pxpy").value,
        lambda m: MomentInvariants(m, "pxpy").value,
        lambda m: MomentInvariants(m, "sxsy").value,
        lambda m: MomentAlpha(m).value,
    ],
)
def test_point_moments_of_one_point_raise(make):
    """The area mu20 + mu02 of one point (or of coincident points) is 0: MomentArea divided by it."""
    with pytest.raises(InvalidShapeError, match="at least 2 distinct points, got 1"):
        make(ImageMoments([0.1], [0.1], (0, 0, 1), "points"))
    with pytest.raises(InvalidValueError, match="at least 2 distinct points: the 3 points coincide"):
        make(ImageMoments([0.1] * 3, [0.2] * 3, (0, 0, 1), "points"))
    ImageMoments([0.1], [0.1], (0, 0, 1), "points").interaction_matrix()  # raw moments stay defined


def test_square_invariants_fall_back_to_pxpy():
    """sx, sy are undefined for a square, px, py are not (and are 0 for I1 = 0)."""
    m = ImageMoments.from_polygon(pose(t=[0, 0, 1.0]), SQUARE)
    px, py = MomentInvariants(m, kind="pxpy").value
    assert abs(px) < 1e-12
    assert py >= 0.0


def test_point3d_accepts_any_depth_sign():
    np.testing.assert_allclose(Point3D(0.1, 0.2, -1.0).value, [0.1, 0.2, -1.0])


RECTANGLE = np.array([[-0.12, -0.05, 0.0], [0.12, -0.05, 0.0], [0.12, 0.05, 0.0], [-0.12, 0.05, 0.0]])


def _turned(alpha):
    """A rectangle 0.5 m in front of the camera, its long side at ``alpha`` [rad] in the image."""
    return pose(pin.exp3(np.array([0.0, 0.0, alpha])), np.array([0.0, 0.0, 0.5]))


def test_symmetric_moment_alpha_takes_the_short_way_modulo_pi():
    desired = ImageMoments.from_polygon(_turned(np.radians(85.0)), RECTANGLE)
    current = ImageMoments.from_polygon(_turned(np.radians(92.0)), RECTANGLE)
    a_star = MomentAlpha(desired)
    assert np.degrees(MomentAlpha(current).value[0]) == pytest.approx(-88.0, abs=1e-6)  # alpha mod pi
    # ViSP's wrap (the default): -173 deg, the long way round
    np.testing.assert_allclose(np.degrees(MomentAlpha(current, desired).error(a_star)), [-173.0], atol=1e-6)
    sym = MomentAlpha(current, desired, symmetric=True)
    np.testing.assert_allclose(np.degrees(sym.error(MomentAlpha(desired, symmetric=True))), [7.0], atol=1e-6)
    cur6, des6 = MomentCommon.pair(current, desired, 0.5, symmetric=True)
    np.testing.assert_allclose(np.degrees(cur6.error(des6)[5]), 7.0, atol=1e-6)
    assert abs(np.degrees(MomentCommon.pair(current, desired, 0.5)[0].error(des6)[5])) == pytest.approx(173.0)
    # a prediction (latency compensation) wraps as the feature does
    from qpservo.qp.prediction import ShiftedFeature
    shifted = ShiftedFeature(sym, np.array([np.radians(-100.0)]))  # 7 - 100 = -93 deg: +87 modulo pi
    np.testing.assert_allclose(np.degrees(shifted.error(a_star)), [87.0], atol=1e-6)


def test_a_symmetric_alpha_loop_turns_the_camera_the_short_way():
    """The classic law on alpha alone (a free camera turning about its optical axis): the symmetric
    feature turns it by 7 deg to the goal, ViSP's by -173 deg."""
    desired = ImageMoments.from_polygon(_turned(np.radians(85.0)), RECTANGLE)
    for symmetric, turn in ((True, 7.0), (False, -173.0)):
        total, cMo, law = 0.0, _turned(np.radians(92.0)), qs.ClassicLaw(gain=2.0)
        for _ in range(600):
            task = qs.VisualTask()
            task.add(MomentAlpha(ImageMoments.from_polygon(cMo, RECTANGLE), desired, symmetric=symmetric),
                     MomentAlpha(desired, symmetric=symmetric))
            v = law.camera_velocity(task)
            wz = np.clip(v[5], -1.0, 1.0)  # [rad/s]: the rotation about the optical axis only
            cMo = pose(pin.exp3(np.array([0.0, 0.0, -wz * 0.01]))) @ cMo  # the camera turns by wz dt
            total += wz * 0.01
        assert np.degrees(total) == pytest.approx(turn, abs=0.5), symmetric


def test_a_line_or_moments_in_pixels_are_refused_as_points_are():
    with pytest.raises(InvalidValueError, match=r"Line rho of line 1 is 150.*pixels"):
        qs.Line([0.1, 150.0], [0.2, 0.3], [0.0, 0.0, 1.0, -0.5])
    with pytest.raises(InvalidValueError, match=r"ImageMoments y of vertex 2 is 90.*pixels"):
        qs.ImageMoments(np.array([0.1, 0.2, 0.15]), np.array([0.1, 0.1, 90.0]), [0.0, 0.0, 2.0])
    assert qs.Line(9.9, 0.2, [0.0, 0.0, 1.0, -0.5]).rho[0] == 9.9  # far, not pixels: kept
    # geometry projected far off the axis is geometry, not a measurement (as ImagePoint.from_points)
    cMo = np.eye(4)
    cMo[:3, 3] = [6.0, 0.0, 0.5]
    assert abs(qs.Line.from_pose(cMo, np.array([0.0, -0.1, 0.0]), np.array([0.0, 0.1, 0.0])).rho[0]) == pytest.approx(12.0)
    square = np.array([[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]])
    assert qs.ImageMoments.from_polygon(cMo, square).x.min() > 10
    assert qs.Ellipse.from_circle(cMo, np.zeros(3), np.array([0.0, 0.0, 1.0]), 0.05).value[0] == pytest.approx(12.0)
    with pytest.raises(InvalidValueError, match=r"Ellipse xc of ellipse 0 is 300.*pixels"):
        qs.Ellipse(300.0, 2.0, 0.01, 0.0, 0.01, [0.0, 0.0, 2.0])
