"""The per-step feature update: ImagePoint.from_points (one compiled pass: check and projection;
the interaction matrix at its first use), VisualTask.update, error and interaction matrix. Same floats as the formula,
compiled or not, never a stale matrix or error after an update, every bad input refused by name."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import qpservo as qs
from qpservo.features.points import (
    fill_point_interaction_matrix,
    image_points,
    project_points,
)

RNG = np.random.default_rng(7)


def cloud(n: int, rng=RNG) -> np.ndarray:
    """n camera-frame points (n, 3) [m] in front of the camera."""
    return np.column_stack([rng.uniform(-0.3, 0.3, (n, 2)), rng.uniform(0.2, 3.0, n)])


def formula(x, y, Z) -> np.ndarray:
    """The (2N, 6) interaction matrix entry by entry, on Python floats (x/Z as x (1/Z))."""
    rows = []
    for xi, yi, zi in zip(np.asarray(x).tolist(), np.asarray(y).tolist(), np.asarray(Z).tolist()):
        iz = 1.0 / zi
        rows.append([-iz, 0.0, xi * iz, xi * yi, -(1.0 + xi * xi), yi])
        rows.append([0.0, -iz, yi * iz, 1.0 + yi * yi, -(xi * yi), -xi])
    return np.array(rows)


@pytest.mark.parametrize("n", [1, 4, 17, 1024])
def test_from_points_is_the_division_and_the_formula(n):
    cP = cloud(n)
    p = qs.ImagePoint.from_points(cP)
    np.testing.assert_array_equal(p.value, (cP[:, :2] / cP[:, 2:3]).ravel())
    np.testing.assert_array_equal(p.Z, cP[:, 2])
    L = p.interaction_matrix()
    np.testing.assert_array_equal(L, formula(p.x, p.y, p.Z))
    # the constructor's matrix and the kernel run as plain numpy: the same floats
    q = qs.ImagePoint(p.x, p.y, p.Z)
    np.testing.assert_array_equal(q.interaction_matrix(), L)
    out = np.full((2 * n, 6), np.nan)
    fill_point_interaction_matrix.py_func(p.value, p.Z, out)
    np.testing.assert_array_equal(out, L)


@pytest.mark.parametrize("n", [1, 4, 50])
def test_project_points_compiled_equals_plain_numpy(n):
    cP = cloud(n)
    runs = []
    for kernel in (project_points, project_points.py_func):
        buffer = np.full(3 * n, np.nan)
        assert kernel(cP, buffer) is True
        runs.append(buffer)
    np.testing.assert_array_equal(runs[0], runs[1])
    p = qs.ImagePoint.from_points(cP)
    np.testing.assert_array_equal(runs[0], np.concatenate([p.value, p.Z]))
    bad = cP.copy()
    bad[-1, 2] = 0.0
    for kernel in (project_points, project_points.py_func):
        assert not kernel(bad, np.empty(3 * n))


@pytest.mark.parametrize("n", [1, 4, 50])
def test_image_points_compiled_equals_plain_numpy(n):
    rng = np.random.default_rng(n)
    x, y, Z = rng.uniform(-0.5, 0.5, n), rng.uniform(-0.5, 0.5, n), rng.uniform(0.3, 2.0, n)
    for depths in (Z, Z[:1]):  # one depth per point, or one shared
        runs = []
        for kernel in (image_points, image_points.py_func):
            buffer = np.full(3 * n, np.nan)
            assert kernel(x, y, depths, buffer) == 0
            runs.append(buffer)
        np.testing.assert_array_equal(runs[0], runs[1])
        p = qs.ImagePoint(x, y, depths[0] if depths.shape[0] == 1 else depths)
        np.testing.assert_array_equal(runs[0], np.concatenate([p.value, p.Z]))
        np.testing.assert_array_equal(p.interaction_matrix(), formula(x, y, np.broadcast_to(depths, (n,))))
    for bad_x, bad_Z, status in ((np.nan, 1.0, 1), (0.1, 0.0, 1), (0.1, np.inf, 1), (11.0, 1.0, 2), (-11.0, 1.0, 2)):
        xb, Zb = x.copy(), Z.copy()
        xb[-1], Zb[-1] = bad_x, bad_Z
        for kernel in (image_points, image_points.py_func):
            assert kernel(xb, y, Zb, np.empty(3 * n)) == status


def test_from_points_values_and_matrix_are_read_only():
    p = qs.ImagePoint.from_points(cloud(4))
    for arr in (p.value, p.Z, p.x, p.y, p.interaction_matrix()):
        assert not arr.flags.writeable
        with pytest.raises(ValueError):
            arr[0] = 1.0
    with pytest.raises(ValueError):  # the buffer behind value and Z cannot be made writable again
        p.value.setflags(write=True)
    with pytest.raises(AttributeError):
        p.Z = np.ones(4)
    assert p.interaction_matrix() is p.interaction_matrix()  # computed once


def test_from_points_accepts_any_float_layout_and_copies():
    cP = cloud(6)
    expected = qs.ImagePoint.from_points(cP)
    for variant in (np.asfortranarray(cP), cP.T.copy().T, cP.tolist(), [tuple(row) for row in cP]):
        p = qs.ImagePoint.from_points(variant)
        np.testing.assert_array_equal(p.value, expected.value)
        np.testing.assert_array_equal(p.interaction_matrix(), expected.interaction_matrix())
    strided = np.zeros((6, 5))
    strided[:, ::2] = cP
    np.testing.assert_array_equal(qs.ImagePoint.from_points(strided[:, ::2]).value, expected.value)
    readonly = cP.copy()
    readonly.setflags(write=False)
    np.testing.assert_array_equal(qs.ImagePoint.from_points(readonly).value, expected.value)
    source = cP.copy()
    p = qs.ImagePoint.from_points(source)
    source[:] = 1.0  # the feature holds its own numbers
    np.testing.assert_array_equal(p.value, expected.value)
    np.testing.assert_array_equal(p.Z, expected.Z)


@pytest.mark.parametrize("n", [4, 40])  # few points and many: the same one-pass check
def test_from_points_bad_input_raises_without_warning(n):
    base = cloud(n)
    cases = []
    for value, error, match in ((np.nan, qs.NonFiniteError, "cP must be finite"),
                                (np.inf, qs.NonFiniteError, "cP must be finite"),
                                (-np.inf, qs.NonFiniteError, "cP must be finite")):
        for col in range(3):
            cP = base.copy()
            cP[n // 2, col] = value
            cases.append((cP, error, match))
    for z in (0.0, -0.5, -0.0):
        cP = base.copy()
        cP[-1, 2] = z
        cases.append((cP, qs.InvalidDepthError, "in front of the camera"))
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # nothing divided by a bad depth
        for cP, error, match in cases:
            with pytest.raises(error, match=match):
                qs.ImagePoint.from_points(cP)
    for shape, match in (((n, 2), r"\(N, 3\)"), ((2, n, 3), r"\(N, 3\)"), ((0, 3), "no point"), ((4,), r"\(1, 4\)")):
        with pytest.raises(qs.InvalidShapeError, match=match):
            qs.ImagePoint.from_points(np.ones(shape))


@pytest.mark.parametrize("kind", ["current", "desired", "mean"])
def test_update_never_leaves_a_stale_matrix_or_error(kind):
    desired = qs.ImagePoint.from_points(cloud(4))
    task = qs.VisualTask(kind)
    task.add(qs.ImagePoint.from_points(cloud(4)), desired)
    task.interaction_matrix(), task.error()  # computed (and cached where anything caches) before
    for _ in range(3):
        cP = cloud(4)
        task.update(0, qs.ImagePoint.from_points(cP))
        fresh = qs.VisualTask(kind)
        fresh.add(qs.ImagePoint(*(cP[:, :2] / cP[:, 2:3]).T, cP[:, 2]), qs.ImagePoint(desired.x, desired.y, desired.Z))
        np.testing.assert_array_equal(task.error(), fresh.error())
        np.testing.assert_array_equal(task.interaction_matrix(), fresh.interaction_matrix())
        Lc = formula(cP[:, 0] / cP[:, 2], cP[:, 1] / cP[:, 2], cP[:, 2])
        Ld = formula(desired.x, desired.y, desired.Z)
        expected = {"current": Lc, "desired": Ld, "mean": 0.5 * (Lc + Ld)}[kind]
        np.testing.assert_array_equal(task.interaction_matrix(), expected)
        np.testing.assert_array_equal(task.error(), (cP[:, :2] / cP[:, 2:3]).ravel() - desired.value)


def test_update_with_a_new_desired_and_several_pairs_is_fresh():
    d0, d1 = qs.ImagePoint.from_points(cloud(3)), qs.ImagePoint.from_points(cloud(2))
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cloud(3)), d0)
    task.add(qs.ImagePoint.from_points(cloud(2)), d1)
    task.add(qs.Depth(0.1, 0.2, 1.5, 1.0))
    task.error(), task.interaction_matrix()
    f0, f1, d0_new = qs.ImagePoint.from_points(cloud(3)), qs.ImagePoint.from_points(cloud(2)), qs.ImagePoint.from_points(cloud(3))
    task.update(0, f0, d0_new)
    task.update(1, f1)
    depth = qs.Depth(0.1, 0.2, 1.5, 1.0)
    np.testing.assert_array_equal(task.error(), np.concatenate([f0.value - d0_new.value, f1.value - d1.value,
                                                                depth.error()]))
    np.testing.assert_array_equal(task.interaction_matrix(), np.vstack([
        f0.interaction_matrix(), f1.interaction_matrix(), depth.interaction_matrix()]))


@pytest.mark.parametrize("kind", ["current", "desired", "mean"])
def test_update_with_visibility_masks_follows_the_points_and_the_desired(kind):
    rng = np.random.default_rng(3)
    desired = qs.ImagePoint.from_points(cloud(4, rng))
    task = qs.VisualTask(kind)
    task.add(qs.ImagePoint.from_points(cloud(4, rng)), desired)
    task.error(), task.interaction_matrix()
    # the same mask twice (its desired points kept), a new desired object under the same mask, a new
    # mask, all seen, dropped, then the first mask again
    masks = [[True, False, True, True], [True, False, True, True], [True, False, True, True],
             [False, True, True, False], [True] * 4, False, [True, False, True, True]]
    kept = None
    for step, mask in enumerate(masks):
        if step == 2:
            desired = qs.ImagePoint.from_points(cloud(4, rng))
        cP = cloud(4, rng)
        if mask is False:
            task.update(0, qs.ImagePoint.from_points(cP), visible=False)
            assert task.pairs == [] and not task.complete
            continue
        mask = np.array(mask)
        seen = qs.ImagePoint.from_points(cP[mask])
        task.update(0, seen, desired if step == 2 else None, visible=mask)
        if step == 1:  # the same desired object under the same mask: its subset is kept
            assert task.pairs[0][1] is kept
        kept = task.pairs[0][1]
        fresh = qs.VisualTask(kind)
        fresh.add(qs.ImagePoint(seen.x, seen.y, seen.Z), qs.ImagePoint(desired.x, desired.y, desired.Z), visible=mask)
        selected = desired.value.reshape(4, 2)[mask].ravel()
        np.testing.assert_array_equal(task.error(), seen.value - selected)
        np.testing.assert_array_equal(task.error(), fresh.error())
        np.testing.assert_array_equal(task.interaction_matrix(), fresh.interaction_matrix())
        Lc = formula(seen.x, seen.y, seen.Z)
        Ld = formula(selected[0::2], selected[1::2], desired.Z[mask])
        expected = {"current": Lc, "desired": Ld, "mean": 0.5 * (Lc + Ld)}[kind]
        np.testing.assert_array_equal(task.interaction_matrix(), expected)
        assert task.complete == bool(mask.all())
        if mask.all():
            assert task.visible == [None]
        else:
            np.testing.assert_array_equal(task.visible[0], mask)


def test_masked_update_of_a_mutable_desired_feature_reads_it_again():
    desired = qs.Point3D.from_points(cloud(3))
    task = qs.VisualTask()
    mask = np.array([True, False, True])
    task.add(qs.Point3D.from_points(cloud(2)), desired, visible=mask)
    desired.P[:] = cloud(3)  # Point3D's points are a public array: nothing may keep an old subset
    current = qs.Point3D.from_points(cloud(2))
    task.update(0, current, visible=mask)
    np.testing.assert_array_equal(task.error(), current.value - desired.P[mask].ravel())


def test_error_against_a_wrong_desired_still_raises():
    p = qs.ImagePoint.from_points(cloud(4))
    with pytest.raises(qs.InvalidShapeError, match="shape"):
        p.error(qs.ImagePoint.from_points(cloud(3)))
    with pytest.raises(qs.InvalidShapeError, match="must be a ImagePoint"):
        p.error(qs.Point3D.from_points(cloud(4)))
    with pytest.raises(qs.QpServoError, match="explicit desired"):
        p.error()
    with pytest.raises(qs.InvalidShapeError, match="shape"):
        p.check_desired(qs.ImagePoint.from_points(cloud(5)))
    task = qs.VisualTask()
    task.add(p, qs.ImagePoint.from_points(cloud(4)))
    with pytest.raises(qs.InvalidShapeError, match="shape"):
        task.update(0, qs.ImagePoint.from_points(cloud(3)))
