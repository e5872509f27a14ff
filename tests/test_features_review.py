"""Defects found in review of the visual features, each checked through the public API: line planes
through the optical centre, desired features of another parametrisation, the scale of MomentAlpha's
sign test for point sets, and inputs that gave silent infinities or wrong values."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from qpservo.errors import InvalidValueError
from qpservo.features import (
    Line,
    project_line,
    transform_plane,
)
from qpservo.spatial import exp6, inverse, pose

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
