"""VisualTask: stacking, interaction kinds, errors and bad input."""

import numpy as np
import pytest

import qpservo as qs


def test_interaction_kinds():
    f, d = (
        qs.ImagePoint([0.1, -0.2], [0.05, 0.1], [1.0, 1.2]),
        qs.ImagePoint([0.0, 0.1], [0.0, 0.0], 0.8),
    )
    Lc, Ld = f.interaction_matrix(), d.interaction_matrix()
    for kind, expected in (("current", Lc), ("desired", Ld), ("mean", 0.5 * (Lc + Ld))):
        task = qs.VisualTask(kind)
        task.add(f, d)
        np.testing.assert_allclose(task.interaction_matrix(), expected)


def test_interaction_kind_assigned_later_is_validated_and_takes_effect():
    # the kind was validated only by the constructor: t.interaction = "Desired" (a wrong case) was
    # accepted and interaction_matrix() gave the mean matrix
    f, d = qs.ImagePoint([0.1, -0.1], [0.05, 0.1], [0.6, 0.7]), qs.ImagePoint([0.0, -0.05], [0.0, 0.05], 0.5)
    g = qs.ImagePoint(0.2, 0.1, 0.9)  # a second pair: the stacked branch
    for pairs in ([(f, d)], [(f, d), (g, g)]):
        task = qs.VisualTask()
        for pair in pairs:
            task.add(*pair)
        for bad in ("Desired", "average", None, 1):
            with pytest.raises(qs.UnknownOptionError, match="interaction matrix kind.*current, desired, mean"):
                task.interaction = bad
            assert task.interaction == "current"  # a refused name leaves the kind unchanged
        Lc = np.vstack([a.interaction_matrix() for a, _ in pairs])
        Ld = np.vstack([b.interaction_matrix() for _, b in pairs])
        for kind, expected in (("desired", Ld), ("mean", 0.5 * (Lc + Ld)), ("current", Lc)):
            task.interaction = kind
            assert task.interaction == kind
            np.testing.assert_allclose(task.interaction_matrix(), expected)


def test_stacking_and_update():
    task = qs.VisualTask()
    i = task.add(qs.ImagePoint(0.1, 0.2, 1.0), qs.ImagePoint(0.0, 0.0, 1.0))
    j = task.add(qs.Depth(0.1, 0.2, 1.5, 1.0))  # log-depth: s* = 0 by default
    assert (i, j, task.dim) == (0, 1, 3)
    np.testing.assert_allclose(task.error(), [0.1, 0.2, np.log(1.5)])
    task.update(0, qs.ImagePoint(0.3, 0.2, 1.0))
    np.testing.assert_allclose(task.error()[:2], [0.3, 0.2])
    assert task.interaction_matrix().shape == (3, 6)
    assert len(task.features(qs.ImagePoint)) == 1


def test_bad_task_input():
    with pytest.raises(qs.UnknownOptionError, match="current, desired, mean"):
        qs.VisualTask("average")
    task = qs.VisualTask()
    with pytest.raises(qs.QpServoError, match="no feature"):
        task.error()
    with pytest.raises(qs.QpServoError, match="explicit desired"):
        task.add(qs.ImagePoint(0.1, 0.2, 1.0))
    with pytest.raises(qs.InvalidShapeError, match="ImagePoint"):
        task.add(qs.ImagePoint(0.1, 0.2, 1.0), qs.Point3D(0.0, 0.0, 1.0))
    with pytest.raises(qs.InvalidShapeError, match="shape"):
        task.add(qs.ImagePoint(0.1, 0.2, 1.0), qs.ImagePoint([0.0, 0.1], [0.0, 0.0], 1.0))
    with pytest.raises(qs.InvalidShapeError):
        task.add(np.zeros(2), None)
    with pytest.raises(qs.QpServoError, match="out of range"):
        task.update(3, qs.ImagePoint(0.1, 0.2, 1.0))
