"""spatial (twist transforms, exp map), PinholeCamera and FreeFlyingCamera."""

import numpy as np
import pytest

import qpservo as qs
from qpservo import spatial
from qpservo.camera import PinholeCamera
from qpservo.errors import InvalidValueError


def test_twist_transform_matches_conventions_formula():
    rng = np.random.default_rng(1)
    aMb = spatial.pose_from_theta_u(rng.normal(size=3), rng.normal(size=3))
    R, t = aMb[:3, :3], aMb[:3, 3]
    expected = np.block([[R, spatial.skew(t) @ R], [np.zeros((3, 3)), R]])
    np.testing.assert_allclose(spatial.twist_transform(aMb), expected, atol=1e-12)
    np.testing.assert_allclose(spatial.inverse(aMb) @ aMb, np.eye(4), atol=1e-12)


def test_twist_transform_maps_body_velocities():
    # the velocity of frame b seen from a fixed frame a: (aMb exp(v h) - aMb)/h -> a-frame twist = aVb v
    rng = np.random.default_rng(2)
    aMb = spatial.pose_from_theta_u(rng.normal(size=3), rng.normal(size=3))
    v, h = rng.normal(size=6), 1e-6
    left = spatial.log6(spatial.integrate_twist(aMb, v, h) @ spatial.inverse(aMb)) / h
    np.testing.assert_allclose(left, spatial.twist_transform(aMb) @ v, atol=1e-5)


def test_free_camera_saturation_scales_the_whole_twist():
    cam = qs.FreeFlyingCamera(np.eye(4), dt=0.1, max_translation=0.2, max_rotation=0.7)
    v = np.array([0.4, 0.0, 0.0, 0.0, 0.0, 0.35])
    np.testing.assert_allclose(cam.saturate(v), v / 2.0)
    cam.apply(v)
    np.testing.assert_allclose(cam.wMc, spatial.exp6(v / 2.0 * 0.1), atol=1e-12)


def test_free_camera_bad_input():
    with pytest.raises(qs.InvalidValueError):
        qs.FreeFlyingCamera(np.eye(4), dt=0.0)
    with pytest.raises(qs.InvalidShapeError):
        qs.FreeFlyingCamera(np.eye(3))
    with pytest.raises(qs.NonFiniteError):
        qs.FreeFlyingCamera().apply([np.nan] * 6)


def test_pinhole_camera_round_trip_and_bounds():
    cam = qs.PinholeCamera()
    assert cam.fovy == pytest.approx(np.degrees(2 * np.arctan(240 / 600)))
    uv = cam.project(np.array([[0.1, -0.05, 1.0], [0.0, 0.0, 2.0]]))
    np.testing.assert_allclose(uv, [[380.0, 210.0], [320.0, 240.0]])
    x, y = cam.pixel_to_normalized(uv[:, 0], uv[:, 1])
    np.testing.assert_allclose(x, [0.1, 0.0])
    lower, upper = cam.bounds(20.0)
    np.testing.assert_allclose(lower, [20.0, 20.0])
    np.testing.assert_allclose(upper, [619.0, 459.0])
    np.testing.assert_array_equal(
        cam.contains([[10.0, 100.0], [300.0, 300.0]], margin=20.0), [False, True]
    )


def test_pinhole_camera_bad_input():
    with pytest.raises(qs.InvalidValueError, match="px"):
        qs.PinholeCamera(px=0.0)
    with pytest.raises(qs.InvalidValueError, match="margin"):
        qs.PinholeCamera().bounds(-1.0)
    with pytest.raises(qs.InvalidDepthError):
        qs.PinholeCamera().project([[0.0, 0.0, -1.0]])


def test_transform_points_keeps_the_shape_of_one_point():
    import qpservo as qs
    from qpservo.spatial import pose_from_theta_u

    M = pose_from_theta_u([0.1, -0.2, 0.3], [0.0, 0.2, 0.4])
    one = qs.transform_points(M, [0.5, 0.1, 1.0])
    many = qs.transform_points(M, [[0.5, 0.1, 1.0], [0.0, 0.0, 0.0]])
    assert one.shape == (3,) and many.shape == (2, 3)
    np.testing.assert_allclose(one, many[0])
    np.testing.assert_allclose(many[1], M[:3, 3])


def _mirrored(R=None):
    """A pose whose rotation block is orthonormal with determinant -1 (a reflection)."""
    import pinocchio as pin

    M = np.eye(4)
    M[:3, :3] = (pin.exp3(np.array([0.0, 0.0, 0.5])) if R is None else R) @ np.diag([1.0, 1.0, -1.0])
    M[:3, 3] = [0.1, 0.0, 0.2]
    return M


def test_a_mirrored_frame_is_not_a_pose():
    # as_pose checked R R^T = I only: a reflection (det R = -1) passed twist_transform and a 4x4
    # ThetaU, whose theta-u then did not reproduce R (the 3x3 path refused it)
    M = _mirrored()
    assert np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3)) and np.linalg.det(M[:3, :3]) < 0
    with pytest.raises(qs.InvalidShapeError, match=r"aMb .*determinant \+1, got determinant -1"):
        spatial.twist_transform(M)
    with pytest.raises(qs.InvalidShapeError, match="determinant -1"):
        qs.ThetaU(M)
    with pytest.raises(qs.InvalidShapeError, match="det"):
        qs.ThetaU(M[:3, :3])
    with pytest.raises(qs.InvalidShapeError, match=r"wMc .*determinant -1"):
        spatial.integrate_twist(M, np.zeros(6), 0.1)
    with pytest.raises(qs.InvalidShapeError, match="determinant -1"):
        spatial.theta_u(M[:3, :3])  # gave (0, 0, 0) for diag(1, 1, -1)
    with pytest.raises(qs.InvalidShapeError, match="orthonormal"):
        spatial.theta_u(2.0 * np.eye(3))
    with pytest.raises(qs.NonFiniteError):
        spatial.theta_u(np.full((3, 3), np.nan))
    # a proper rotation, even a half turn, is accepted
    for theta_u in ([0.0, 0.0, 0.5], [np.pi, 0.0, 0.0], [0.3, -1.2, 2.0]):
        P = spatial.pose_from_theta_u([0.1, 0.0, 0.2], theta_u)
        assert spatial.twist_transform(P).shape == (6, 6)
        np.testing.assert_allclose(spatial.theta_u(qs.ThetaU(P).R), spatial.theta_u(P[:3, :3]))


@pytest.mark.parametrize("bad, error, match", [
    ({"dt": np.nan}, qs.NonFiniteError, "dt"),
    ({"dt": np.inf}, qs.NonFiniteError, "dt"),
    ({"dt": "fast"}, qs.InvalidValueError, "dt"),
    ({"wMc": np.full((4, 4), np.nan)}, qs.NonFiniteError, "wMc"),
    ({"wMc": np.eye(3)}, qs.InvalidShapeError, "wMc"),
    ({"wMc": 2.0 * np.eye(4)}, qs.InvalidShapeError, "wMc"),
    ({"v": [np.nan] * 6}, qs.NonFiniteError, "v"),
])
def test_integrate_twist_refuses_bad_input(bad, error, match):
    # only v was checked: a NaN dt or pose gave a NaN pose silently
    args = {"wMc": np.eye(4), "v": np.ones(6), "dt": 0.1, **bad}
    with pytest.raises(error, match=match):
        spatial.integrate_twist(**args)


def test_integrate_twist_integrates_forwards_and_backwards():
    rng = np.random.default_rng(3)
    wMc = spatial.pose_from_theta_u(rng.normal(size=3), rng.normal(size=3))
    v = rng.normal(size=6)
    ahead = spatial.integrate_twist(wMc, v, 0.1)
    np.testing.assert_allclose(ahead, wMc @ spatial.exp6(0.1 * v), atol=1e-12)
    np.testing.assert_allclose(spatial.integrate_twist(ahead, v, -0.1), wMc, atol=1e-12)


@pytest.mark.parametrize("function, bad, error", [
    (spatial.inverse, np.full((4, 4), np.nan), qs.NonFiniteError),
    (spatial.inverse, 2.0 * np.eye(4), qs.InvalidShapeError),
    (spatial.inverse, np.eye(3), qs.InvalidShapeError),
    (spatial.log6, np.full((4, 4), np.nan), qs.NonFiniteError),
    (spatial.log6, _mirrored(), qs.InvalidShapeError),
    (spatial.exp6, [np.nan] * 6, qs.NonFiniteError),
    (spatial.exp6, np.zeros(3), qs.InvalidShapeError),
    (spatial.skew, [0.0, np.inf, 0.0], qs.NonFiniteError),
    (spatial.skew, np.zeros(4), qs.InvalidShapeError),
])
def test_se3_helpers_refuse_bad_input(function, bad, error):
    # inverse, log6, exp6 and skew passed NaN through (a NaN pose, twist or matrix, silently)
    with pytest.raises(error):
        function(bad)


def test_inverse_log6_exp6_agree():
    rng = np.random.default_rng(5)
    for _ in range(20):
        aMb = spatial.pose_from_theta_u(rng.normal(size=3), rng.normal(size=3))
        np.testing.assert_allclose(spatial.inverse(aMb) @ aMb, np.eye(4), atol=1e-12)
        np.testing.assert_allclose(spatial.exp6(spatial.log6(aMb)), aMb, atol=1e-10)


def test_a_camera_from_its_vertical_field_of_view_is_the_one_mujoco_renders(tmp_path):
    """``PinholeCamera.from_fovy`` equals the simulator's reading of a MuJoCo camera of that fovy and
    resolution (the default camera's 600 px are a 43.6 deg fovy at 480 px only)."""
    from qpservo.sim.scene import Scene

    file = tmp_path / "cam.xml"
    file.write_text('<mujoco><worldbody><camera name="c" fovy="60" resolution="800 600"/></worldbody></mujoco>')
    scene = Scene(file)
    assert PinholeCamera.from_fovy(60.0, 800, 600) == scene.camera_intrinsics("c")
    scene.close()
    assert PinholeCamera.from_fovy(PinholeCamera().fovy) == PinholeCamera()
    for bad in (0.0, 180.0, float("nan"), -5.0):
        with pytest.raises(InvalidValueError, match="fovy must be in"):
            PinholeCamera.from_fovy(bad)
