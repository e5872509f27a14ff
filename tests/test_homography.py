"""Partial pose from the homography (qpservo.vision.homography) on synthetic points, no MuJoCo: exact
recovery of cRc*, t/d*, n* and the depth ratios, the choice of the physical solution, graceful
degradation with pixel noise, and clear errors on degenerate input."""

import cv2
import numpy as np
import pinocchio as pin
import pytest

from qpservo.errors import InvalidShapeError, InvalidValueError, NonFiniteError, QpServoError
from qpservo.vision.homography import (
    decompose_homography,
    estimate_homography,
    partial_pose,
    visible_solutions,
)

SQUARE = np.array([[-0.06, -0.06, 0.0], [0.06, -0.06, 0.0], [0.06, 0.06, 0.0], [-0.06, 0.06, 0.0]])  # [m]
FOCAL = 600.0  # [px], to express normalized noise in pixels


def _pose(R, t):
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = R, t
    return M


def _project(M, oP):
    P = oP @ M[:3, :3].T + M[:3, 3]
    return P[:, :2] / P[:, 2:], P[:, 2]


def _scenes(count, seed=0, oP=SQUARE, tilt=0.4):
    """Seeded (cdMo, cMcd, oP): the target 0.45 m ahead of the desired camera, tilted up to ``tilt``
    [rad] about each axis; the current camera turned up to 1 rad about each axis and moved up to 0.1 m;
    every point 0.1 m or more ahead and inside a 90 deg field of view."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        cdMo = _pose(pin.exp3(rng.uniform(-tilt, tilt, 3)), [*rng.normal(0.0, 0.03, 2), 0.45])
        cMcd = _pose(pin.exp3(rng.uniform(-1.0, 1.0, 3)), rng.uniform(-0.1, 0.1, 3))
        xy, Z = _project(cMcd @ cdMo, oP)
        if np.all(Z > 0.1) and np.abs(xy).max() < 1.0:
            out.append((cdMo, cMcd, oP))
    return out


def _truth(cdMo, cMcd, oP):
    """True (cRc*, ctc*/d*, n*, Z/Z*) with the plane n*^T X* = d* > 0 of the target (z = 0)."""
    n = cdMo[:3, :3] @ [0.0, 0.0, 1.0]
    d = float(n @ cdMo[:3, 3])
    if d < 0:
        n, d = -n, -d
    _, Z = _project(cMcd @ cdMo, oP)
    _, Zd = _project(cdMo, oP)
    return cMcd[:3, :3], cMcd[:3, 3] / d, n, Z / Zd


def _angle_deg(Ra, Rb):
    return float(np.degrees(np.linalg.norm(pin.log3(Ra.T @ Rb))))


def _plane_points(count, seed):
    rng = np.random.default_rng(seed)
    return np.column_stack([rng.uniform(-0.08, 0.08, (count, 2)), np.zeros(count)])


@pytest.mark.parametrize("points", [SQUARE, _plane_points(8, 3)], ids=["square", "8_points"])
def test_exact_points_recover_the_partial_pose_to_1e9(points):
    for cdMo, cMcd, oP in _scenes(20, seed=1, oP=points):
        xy, _ = _project(cMcd @ cdMo, oP)
        xy_d, _ = _project(cdMo, oP)
        R, t_d, n, ratio = _truth(cdMo, cMcd, oP)
        est = partial_pose(xy, xy_d, reference_normal=n)
        assert np.abs(est.cRcd - R).max() < 1e-9
        assert np.abs(est.cdRc - R.T).max() < 1e-9
        assert np.abs(est.depth_ratio - ratio).max() < 1e-9
        assert np.abs(est.t_over_d - t_d).max() < 1e-9
        assert np.abs(est.normal - n).max() < 1e-9
        assert not est.rotation_only


def test_homography_is_the_euclidean_one_and_both_depth_ratio_forms_agree():
    for cdMo, cMcd, oP in _scenes(10, seed=2):
        xy, Z = _project(cMcd @ cdMo, oP)
        xy_d, Zd = _project(cdMo, oP)
        R, t_d, n, ratio = _truth(cdMo, cMcd, oP)
        H = estimate_homography(xy, xy_d)
        assert np.abs(H - (R + np.outer(t_d, n))).max() < 1e-9  # H = cRc* + (ctc*/d*) n*^T
        assert np.linalg.svd(H, compute_uv=False)[1] == pytest.approx(1.0, abs=1e-12)
        m = np.column_stack([xy, np.ones(4)])
        md = np.column_stack([xy_d, np.ones(4)])
        # Z/Z* = e3^T H m* = det(H) (n*^T m*) / (n^T m), n = R n*, det(H) = d/d*
        np.testing.assert_allclose(md @ H[2], ratio, atol=1e-9)
        np.testing.assert_allclose(np.linalg.det(H) * (md @ n) / (m @ (R @ n)), ratio, atol=1e-9)
        assert np.linalg.det(H) == pytest.approx(1.0 + n @ R.T @ t_d, abs=1e-9)


def test_transfer_maps_desired_points_to_current_ones():
    cdMo, cMcd, _ = _scenes(1, seed=4)[0]
    oP = _plane_points(5, 5)
    xy, Z = _project(cMcd @ cdMo, oP)
    xy_d, Zd = _project(cdMo, oP)
    est = partial_pose(*(_project(cMcd @ cdMo, SQUARE)[0], _project(cdMo, SQUARE)[0]))
    mapped, ratio = est.transfer(xy_d)  # points not used to estimate H, on the same plane
    np.testing.assert_allclose(mapped, xy, atol=1e-12)
    np.testing.assert_allclose(ratio, Z / Zd, atol=1e-12)
    one, r = est.transfer(xy_d[0])
    assert one.shape == (2,) and r == pytest.approx(Z[0] / Zd[0], abs=1e-12)


def test_opencv_find_homography_agrees_to_its_single_precision():
    """cv2.findHomography works on 32-bit points: it agrees to ~1e-7, which is why qpservo solves the
    DLT in double precision."""
    for cdMo, cMcd, oP in _scenes(5, seed=6):
        xy, _ = _project(cMcd @ cdMo, oP)
        xy_d, _ = _project(cdMo, oP)
        H = estimate_homography(xy, xy_d)
        H_cv, _ = cv2.findHomography(xy_d, xy, 0)
        H_cv = H_cv / np.linalg.svd(H_cv, compute_uv=False)[1] * np.sign(H_cv[2, 2] * H[2, 2])
        assert np.abs(H_cv - H).max() < 1e-5


def test_visibility_keeps_one_of_each_pair_and_matches_opencv_filter():
    counts = []
    for cdMo, cMcd, oP in _scenes(20, seed=7):
        xy, _ = _project(cMcd @ cdMo, oP)
        xy_d, _ = _project(cdMo, oP)
        solutions = decompose_homography(estimate_homography(xy, xy_d))
        assert len(solutions) == 4
        R, t_d, n, _ = _truth(cdMo, cMcd, oP)
        keep = visible_solutions(solutions, xy, xy_d)
        # the solutions come as (R, t, n), (R, -t, -n): at most one of each pair stays, and the true one
        assert len(set(k // 2 for k in keep)) == len(keep) >= 1
        assert any(np.abs(solutions[k][0] - R).max() < 1e-9 and np.abs(solutions[k][2] - n).max() < 1e-9
                   for k in keep)
        counts.append(len(keep))
        cv_keep = cv2.filterHomographyDecompByVisibleRefpoints(
            [s[0] for s in solutions], [s[2].reshape(3, 1) for s in solutions],
            xy_d.reshape(-1, 1, 2).astype(np.float32), xy.reshape(-1, 1, 2).astype(np.float32))
        assert sorted(cv_keep.ravel().tolist()) == keep
    assert 1 in counts and 2 in counts  # the current image alone sometimes settles it


def test_the_choice_picks_the_true_solution():
    """The reference normal decides between the two visible solutions: the prior (0, 0, 1) when the
    target nearly faces the desired camera (tilted up to 0.15 rad about each axis), and the previous
    image's normal (the true one off by 3 deg, for targets tilted up to 0.4 rad)."""
    rng = np.random.default_rng(8)
    two = 0  # cases where two solutions pass the visibility test and the normal decides
    for tilt, prior in ((0.15, True), (0.4, False)):
        for cdMo, cMcd, oP in _scenes(40, seed=8, tilt=tilt):
            xy, _ = _project(cMcd @ cdMo, oP)
            xy_d, _ = _project(cdMo, oP)
            R, _, n, _ = _truth(cdMo, cMcd, oP)
            axis = np.cross(n, rng.normal(size=3))
            previous = pin.exp3(np.radians(3.0) * axis / np.linalg.norm(axis)) @ n
            est = partial_pose(xy, xy_d, reference_normal=(0.0, 0.0, 1.0) if prior else previous)
            assert np.abs(est.cRcd - R).max() < 1e-9
            assert est.chosen in est.visible
            for k in est.visible:
                if k != est.chosen:  # the other visible solution is a different rotation
                    assert _angle_deg(est.solutions[k][0], R) > 0.5
                    two += 1
    assert two >= 40


def test_a_far_prior_can_pick_the_other_solution_whose_rotation_is_close_when_its_normal_is():
    """The limit of the prior: with (0, 0, 1) and targets tilted up to 0.4 rad about each axis (up to 30
    deg in all), a few percent of views pick the other visible solution; its rotation then differs from
    the true one by less than half the normals' angle."""
    wrong = 0
    scenes = _scenes(200, seed=10)
    for cdMo, cMcd, oP in scenes:
        xy, _ = _project(cMcd @ cdMo, oP)
        xy_d, _ = _project(cdMo, oP)
        R, _, n, _ = _truth(cdMo, cMcd, oP)
        est = partial_pose(xy, xy_d)
        if np.abs(est.cRcd - R).max() > 1e-9:
            wrong += 1
            normals = np.degrees(np.arccos(np.clip(est.normal @ n, -1.0, 1.0)))
            assert _angle_deg(est.cRcd, R) < 0.5 * normals
    assert 0 < wrong < 0.1 * len(scenes)


def test_pure_rotation_is_one_solution_completed_with_the_reference_normal():
    cdMo = _pose(np.eye(3), [0.0, 0.0, 0.45])
    for tu in ([0.0, 0.0, 0.0], [0.2, -0.1, 0.4]):
        cMcd = _pose(pin.exp3(np.array(tu)), np.zeros(3))
        xy, Z = _project(cMcd @ cdMo, SQUARE)
        xy_d, Zd = _project(cdMo, SQUARE)
        est = partial_pose(xy, xy_d, reference_normal=(0.0, 0.0, 2.0))
        assert est.rotation_only and len(est.solutions) == 1
        np.testing.assert_allclose(est.normal, [0.0, 0.0, 1.0], atol=1e-15)  # the reference, unit
        assert np.abs(est.t_over_d).max() < 1e-12
        assert np.abs(est.cRcd - cMcd[:3, :3]).max() < 1e-9
        np.testing.assert_allclose(est.depth_ratio, Z / Zd, atol=1e-12)
    # without a reference the decomposition is OpenCV's: t = n = 0
    R, t, n = decompose_homography(estimate_homography(xy, xy_d))[0]
    assert not np.any(t) and not np.any(n) and np.abs(R - cMcd[:3, :3]).max() < 1e-9


def test_nearly_pure_rotation_is_exact_with_the_true_normal():
    """t/d* = 2e-4, inside OpenCV's rotation test (which returns R = H, 1e-4 rad off): with the true
    normal as reference, R and t/d* are exact; with a normal 20 deg off, R stays within |t|/d* rad."""
    cdMo = _pose(pin.exp3(np.array([0.15, -0.1, 0.0])), [0.01, 0.0, 0.45])
    cMcd = _pose(pin.exp3(np.array([0.1, 0.2, -0.3])), [6e-5, -5e-5, 4e-5])
    xy, _ = _project(cMcd @ cdMo, SQUARE)
    xy_d, _ = _project(cdMo, SQUARE)
    R, t_d, n, _ = _truth(cdMo, cMcd, SQUARE)
    exact = partial_pose(xy, xy_d, reference_normal=n)
    assert exact.rotation_only
    assert np.abs(exact.cRcd - R).max() < 1e-9 and np.abs(exact.t_over_d - t_d).max() < 1e-9
    off = pin.exp3(np.array([np.radians(20.0), 0.0, 0.0])) @ n
    rough = partial_pose(xy, xy_d, reference_normal=off)
    np.testing.assert_allclose(rough.cRcd @ rough.cRcd.T, np.eye(3), atol=1e-12)
    assert 1e-9 < np.radians(_angle_deg(rough.cRcd, R)) < np.linalg.norm(t_d)


def _pnp_rotation(oP, xy):
    K = np.diag([FOCAL, FOCAL, 1.0])
    _, rvec, tvec = cv2.solvePnP(oP, xy * FOCAL, K, np.zeros(5), flags=cv2.SOLVEPNP_IPPE)
    rvec, _ = cv2.solvePnPRefineLM(oP, xy * FOCAL, K, np.zeros(5), rvec, tvec)
    return cv2.Rodrigues(rvec)[0]


def test_noise_degrades_the_estimate_gracefully():
    """Gaussian pixel noise on both images (focal 600 px, the square 90-300 px wide): the median
    rotation error grows about linearly with the noise (0.19 deg at 0.05 px, 2.4 at 0.5 px, 10 at 2 px). Four
    points determine H exactly, so nothing averages the noise out; the model-based rotation (solvePnP in
    both images, which knows the square's size) is about twice as accurate on the same points."""
    rng = np.random.default_rng(9)
    scenes = _scenes(60, seed=9)
    medians = {}
    for sigma_px in (0.05, 0.5, 2.0):
        rot, rot_pnp, ratio_err = [], [], []
        for cdMo, cMcd, oP in scenes:
            xy, _ = _project(cMcd @ cdMo, oP)
            xy_d, _ = _project(cdMo, oP)
            R, _, n, ratio = _truth(cdMo, cMcd, oP)
            noisy = xy + rng.normal(0.0, sigma_px / FOCAL, xy.shape)
            noisy_d = xy_d + rng.normal(0.0, sigma_px / FOCAL, xy.shape)
            try:
                est = partial_pose(noisy, noisy_d, reference_normal=n)
            except InvalidValueError:
                continue
            for Rk, _, _ in est.solutions:  # OpenCV's rotations of a noisy H are still rotations
                assert np.abs(Rk @ Rk.T - np.eye(3)).max() < 1e-12 and np.linalg.det(Rk) > 0.0
            rot.append(_angle_deg(est.cRcd, R))
            rot_pnp.append(_angle_deg(_pnp_rotation(oP, noisy) @ _pnp_rotation(oP, noisy_d).T, R))
            ratio_err.append(np.abs(est.depth_ratio / ratio - 1.0).max())
        assert len(rot) >= 0.9 * len(scenes)
        medians[sigma_px] = np.median(rot), np.median(rot_pnp), np.median(ratio_err)
    assert medians[0.05][0] < 0.4 and medians[0.5][0] < 4.0  # [deg]
    assert medians[0.05][0] < medians[0.5][0] < medians[2.0][0]
    assert medians[2.0][0] < 80 * medians[0.05][0]  # 40 times the noise: about linear, no blow-up
    for sigma_px, (homography, pnp, _) in medians.items():
        assert homography < 4.0 * pnp, sigma_px
    assert medians[0.5][2] < 0.02  # depth ratio within 2 % at 0.5 px


@pytest.mark.parametrize("xy, xy_d, error, words", [
    (np.zeros((3, 2)), np.zeros((3, 2)), InvalidShapeError, "at least 4"),
    (np.zeros((4, 2)), np.zeros((5, 2)), InvalidShapeError, "point for point"),
    (np.zeros((4, 3)), np.zeros((4, 3)), InvalidShapeError, "(N, 2)"),
    (np.c_[np.linspace(-0.1, 0.1, 5), 0.5 * np.linspace(-0.1, 0.1, 5)],
     np.c_[np.linspace(-0.1, 0.1, 5), np.zeros(5)], InvalidValueError, "collinear"),
    (np.array([[0.0, 0.0], [0.1, 0.0], [0.2, 0.0], [0.1, 0.1]]),
     np.array([[0.0, 0.0], [0.1, 0.01], [0.2, 0.0], [0.1, 0.1]]), InvalidValueError, "three of four"),
    (np.zeros((4, 2)), np.zeros((4, 2)), InvalidValueError, "coincide"),
    (np.array([[0.0, 0.0], [0.1, 0.0], [np.nan, 0.1], [0.0, 0.1]]), np.zeros((4, 2)), NonFiniteError, "finite"),
    (np.zeros((4, 2)), np.array([[0.0, 0.0], [0.1, np.inf], [0.1, 0.1], [0.0, 0.1]]), NonFiniteError, "finite"),
])
def test_degenerate_input_raises_a_clear_error(xy, xy_d, error, words):
    with pytest.raises(error, match=words) as info:
        partial_pose(xy, xy_d)
    assert isinstance(info.value, QpServoError)


def test_points_behind_a_camera_and_bad_reference_normal_are_refused():
    cdMo = _pose(np.eye(3), [0.0, 0.0, 0.45])
    xy_d, _ = _project(cdMo, SQUARE)
    with pytest.raises(InvalidValueError, match="non-zero"):
        partial_pose(xy_d, xy_d, reference_normal=(0.0, 0.0, 0.0))
    with pytest.raises(InvalidValueError, match="min_conditioning"):
        partial_pose(xy_d, xy_d, min_conditioning=-1.0)
    # a mirrored point set: a point sent across the horizon has a negative depth ratio
    xy = xy_d.copy()
    xy[0] = [5.0, 5.0]
    xy[1] = [-4.0, 3.0]
    with pytest.raises(InvalidValueError, match="in front of both cameras"):
        partial_pose(xy, xy_d)


def test_a_facing_target_with_motions_in_coordinate_planes_is_decomposed():
    """The target facing the desired camera (n* = e3 exactly, as the homography scenario's desired pose)
    and the current camera turned about the optical axis and moved along it, or moved along y: OpenCV's
    decomposition gives NaN on many of these views (square roots of -1e-18) and partial_pose refused
    them; every one is now recovered."""
    rng = np.random.default_rng(5)
    cdMo = _pose(np.eye(3), [0.0, 0.0, 0.45])
    motions = [_pose(pin.exp3(np.array([0.0, 0.0, rng.uniform(-2.0, 2.0)])), [0.0, 0.0, rng.uniform(-0.1, 0.1)])
               for _ in range(60)]
    motions += [_pose(np.eye(3), [0.0, s, 0.0]) for s in np.linspace(0.005, 0.1, 20)]
    nan_views = 0
    for cMcd in motions:
        xy, _ = _project(cMcd @ cdMo, SQUARE)
        xy_d, _ = _project(cdMo, SQUARE)
        H = estimate_homography(xy, xy_d)
        _, Rs, _, _ = cv2.decomposeHomographyMat(H, np.eye(3))
        nan_views += any(np.isnan(R).any() for R in Rs)
        assert all(np.isfinite(R).all() and np.isfinite(t).all() for R, t, _ in decompose_homography(H))
        est = partial_pose(xy, xy_d)
        R, t, n, _ = _truth(cdMo, cMcd, SQUARE)
        assert _angle_deg(est.cRcd, R) < 1e-4
        if not est.rotation_only:
            np.testing.assert_allclose(est.t_over_d, t, atol=1e-6)
            np.testing.assert_allclose(est.normal, n, atol=1e-6)
    assert nan_views >= 10  # the case the test is about (OpenCV 4.x)
