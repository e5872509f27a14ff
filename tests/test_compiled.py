"""The step's small numeric kernels give the same numbers compiled (numba) and as plain numpy, and
the whole QP step is the same without numba installed."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from qpservo._compiled import COMPILED
from qpservo._validation import _finite_entries, _pose_defects
from qpservo.features.points import fill_point_interaction_matrix
from qpservo.linalg import _difference_into, _jacobi_svd_into, _product_into
from qpservo.qp.assembly import intersect_boxes
from qpservo.qp.context import _within
from qpservo.qp.fallback import _clip_into
from qpservo.qp.lexicographic import add_null_space_projector, fill_second_level
from qpservo.qp.limits.barrier import damped_bounds, damped_rows
from qpservo.qp.limits.base import copy_bounds, identity_rows
from qpservo.qp.limits.field_of_view import pixel_barrier, pixel_rows
from qpservo.qp.limits.joint_acceleration import acceleration_bounds
from qpservo.qp.limits.occlusion import _nearest_ball_into
from qpservo.qp.limits.wheel_speed import wheel_rows
from qpservo.qp.objectives.base import add_diagonal, add_least_squares, diagonal_kernel
from qpservo.qp.objectives.forward_speed import add_forward_speed
from qpservo.qp.objectives.linear import add_linear
from qpservo.qp.objectives.posture import add_posture
from qpservo.qp.objectives.visual import add_tracking
from qpservo.qp.solvers.daqp_solver import _copy_checked

RNG = np.random.default_rng(11)


def outputs(kernel, *args):
    """Run ``kernel`` on copies of ``args``; return its result and the arrays it wrote."""
    args = [a.copy() if isinstance(a, np.ndarray) else a for a in args]
    out = kernel(*args)
    return [out] + [a for a in args if isinstance(a, np.ndarray)]


CASES = {
    "fill_point_interaction_matrix": (fill_point_interaction_matrix, lambda: (RNG.normal(size=10), RNG.uniform(0.3, 2, 5),
                                                                          np.zeros((10, 6)))),
    "add_least_squares": (add_least_squares, lambda: (RNG.normal(size=(8, 7)), RNG.uniform(0, 2, 8), RNG.normal(size=8),
                                                      RNG.normal(size=(7, 7)), RNG.normal(size=7))),
    "add_diagonal": (add_diagonal, lambda: (RNG.normal(size=(7, 7)), RNG.uniform(size=7))),
    "damped_rows": (damped_rows, lambda: (np.zeros((8, 7)), np.zeros(8), np.zeros(8), RNG.normal(size=8),
                                          RNG.normal(size=(8, 7)), 0.01, RNG.normal(size=8), RNG.normal(size=8), 0.5)),
    "damped_bounds": (damped_bounds, lambda: (np.zeros(7), np.zeros(7), RNG.normal(size=7), RNG.normal(size=7),
                                              RNG.normal(size=7), 50.0)),
    "pixel_barrier": (pixel_barrier, lambda: (RNG.normal(size=(4, 2)), RNG.normal(size=(8, 7)), np.full(8, 600.0),
                                              np.tile([320.0, 240.0], 4), np.zeros(8), np.zeros((8, 7)))),
    "pixel_rows": (pixel_rows, lambda: (np.zeros((8, 7)), np.zeros(8), np.zeros(8), RNG.normal(size=(4, 2)),
                                        RNG.normal(size=(8, 7)), RNG.normal(size=8), RNG.normal(size=8),
                                        np.full(8, 600.0), np.tile([320.0, 240.0], 4), 0.01, 0.5)),
    "product, by loops": (_product_into, lambda: (RNG.normal(size=(8, 6)), np.asfortranarray(RNG.normal(size=(6, 7))),
                                                  np.zeros((8, 7)))),
    "product, by BLAS": (_product_into, lambda: (RNG.normal(size=(40, 6)), RNG.normal(size=(6, 7)), np.zeros((40, 7)))),
    "identity_rows": (identity_rows, lambda: (RNG.normal(size=(7, 7)),)),
    "copy_bounds": (copy_bounds, lambda: (np.zeros(7), np.zeros(7), -RNG.uniform(size=7), RNG.uniform(size=7))),
    "acceleration_bounds": (acceleration_bounds, lambda: (np.zeros(7), np.zeros(7), RNG.normal(size=7), True,
                                                          RNG.uniform(size=7))),
    "acceleration_bounds, first step": (acceleration_bounds, lambda: (np.zeros(7), np.zeros(7), np.zeros(7), False,
                                                                      RNG.uniform(size=7))),
    "diagonal_kernel": (diagonal_kernel, lambda: (RNG.normal(size=(7, 7)), RNG.normal(size=7), RNG.uniform(size=7))),
    "add_posture": (add_posture, lambda: (RNG.normal(size=(7, 7)), RNG.normal(size=7), RNG.uniform(size=7),
                                          RNG.uniform(size=7), RNG.normal(size=7), RNG.normal(size=7))),
    "intersect_boxes": (intersect_boxes, lambda: (RNG.normal(size=(3, 7)), RNG.normal(size=(3, 7)) + 3, np.zeros(7),
                                                  np.zeros(7))),
    "add_tracking": (add_tracking, lambda: (RNG.normal(size=(7, 7)), RNG.normal(size=7), RNG.normal(size=(8, 7)),
                                            RNG.uniform(0, 2, 8), RNG.normal(size=8), 0.5, RNG.normal(size=8), False)),
    "add_tracking without feedforward": (add_tracking, lambda: (RNG.normal(size=(7, 7)), RNG.normal(size=7),
                                                                RNG.normal(size=(8, 7)), np.ones(8), RNG.normal(size=8),
                                                                0.5, None, True)),
    "clip": (_clip_into, lambda: (RNG.normal(size=7), -RNG.uniform(size=7), RNG.uniform(size=7), True, np.zeros(7))),
    "clip, a box past a limit": (_clip_into, lambda: (RNG.normal(size=7), np.r_[0.5, -RNG.uniform(size=6)],
                                                      np.r_[0.2, RNG.uniform(size=6)], False, np.zeros(7))),
    "finite entries": (_finite_entries, lambda: (RNG.normal(size=(8, 7)),)),
    "finite entries, a NaN": (_finite_entries, lambda: (np.r_[RNG.normal(size=5), np.nan],)),
    "finite entries, an infinity in a view": (_finite_entries, lambda: (np.c_[RNG.normal(size=(3, 2)), [1, np.inf, 2]][:, 1:],)),
    "pose defects": (_pose_defects, lambda: (np.r_[np.c_[np.linalg.qr(RNG.normal(size=(3, 3)))[0], RNG.normal(size=3)],
                                               [[1e-3, 0.0, 0.0, 1.0]]],)),
    "null-space projector": (add_null_space_projector, lambda: (RNG.normal(size=(9, 9)),
                                                                np.linalg.qr(RNG.normal(size=(7, 4)))[0], 1e-6)),
    "difference": (_difference_into, lambda: (RNG.normal(size=8), RNG.normal(size=8), np.zeros(8))),
    "jacobi svd": (_jacobi_svd_into, lambda: (RNG.normal(size=(8, 7)), np.zeros((8, 7)), np.zeros(7), np.zeros((7, 7)))),
    "add_linear": (add_linear, lambda: (RNG.normal(size=(7, 7)), RNG.normal(size=7), RNG.normal(size=(2, 7)),
                                        RNG.uniform(0, 2, 2), RNG.normal(size=2), False)),
    "add_forward_speed": (add_forward_speed, lambda: (RNG.normal(size=(3, 3)), RNG.normal(size=3), 0.5, 0.2)),
    "wheel_rows": (wheel_rows, lambda: (RNG.normal(size=(2, 3)), np.zeros(2), np.zeros(2), RNG.normal(size=(2, 2)), 10.0)),
    "copy and check DAQP's answer": (_copy_checked, lambda: (np.r_[RNG.normal(size=7), np.inf], np.zeros(8),
                                                             np.r_[np.ones(2), np.inf], -np.ones(3))),
    "copy and check, a NaN in x": (_copy_checked, lambda: (np.r_[RNG.normal(size=4), np.nan, 1.0, 2.0], np.zeros(7),
                                                           np.ones(3), -np.ones(3))),
    "copy and check, a NaN side": (_copy_checked, lambda: (RNG.normal(size=7), np.zeros(7), np.r_[1.0, np.nan, 1.0],
                                                           -np.ones(3))),
    "fill_second_level": (fill_second_level, lambda: (np.zeros((9, 9)), np.zeros(9), np.zeros((6, 9)), np.zeros(15),
                                                      np.zeros(15), RNG.normal(size=(9, 9)), RNG.normal(size=9),
                                                      RNG.normal(size=13), RNG.normal(size=13), RNG.normal(size=(4, 9)),
                                                      RNG.normal(size=(7, 7)), RNG.normal(size=7),
                                                      np.linalg.qr(RNG.normal(size=(7, 2)))[0], RNG.normal(size=9))),
    "nearest ball of a capsule": (_nearest_ball_into, lambda: (
        np.array([[0.1, -0.2, 1.0], [0.0, 0.0, 1.0], [-0.3, 0.1, 1.0]]) / np.linalg.norm(
            [[0.1, -0.2, 1.0], [0.0, 0.0, 1.0], [-0.3, 0.1, 1.0]], axis=1)[:, None],
        np.array([[-0.2, 0.1, 0.5], [0.1, 0.1, 0.02], [0.0, 0.3, 0.8]]),
        np.array([[0.3, -0.1, 0.7], [0.1, 0.1, 0.02], [0.2, -0.4, -0.1]]),
        np.array([0.03, 0.05, 0.02]), 33, 60, np.zeros((3, 3)))),
    "within": (_within, lambda: (RNG.uniform(-1, 1, 7), np.full(7, -1.0), np.full(7, 1.0))),
    "within, a NaN": (_within, lambda: (np.r_[RNG.uniform(-1, 1, 6), np.nan], np.full(7, -1.0), np.full(7, 1.0))),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_kernel_compiled_equals_plain_numpy(name):
    kernel, make = CASES[name]
    args = make()
    for a, b in zip(outputs(kernel, *args), outputs(kernel.py_func, *args)):
        if a is None or isinstance(a, bool):
            assert a is b or a == b
        else:
            np.testing.assert_allclose(a, b, rtol=1e-14, atol=1e-14)


def test_kernels_are_compiled_when_numba_is_installed():
    pytest.importorskip("numba")
    assert COMPILED and hasattr(damped_rows, "signatures")


STEP = """
import json, sys
import numpy as np
import qpservo as qs
robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
camera = qs.PinholeCamera()
cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.5], [-0.1, 0.1, 0.5]])
q = robot.q_home.copy(); q[3] = robot.q_max[3] - 0.002
task = qs.VisualTask()
task.add(qs.ImagePoint.from_points(cP + [0.05, 0.0, 0.0]), qs.ImagePoint.from_points(cP))
law = qs.QPLaw(gain=40.0, dt=0.01, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
               qs.FieldOfViewLimit(camera)], objectives=[qs.PostureObjective()])
step = law.step(task, robot, q)
import qpservo._compiled as c
print(json.dumps({"compiled": c.COMPILED, "q_dot": step.q_dot.tolist(), "active": step.active}))
"""


def test_the_step_is_the_same_without_numba():
    runs = []
    for block in (False, True):
        prelude = "import sys; sys.modules['numba'] = None\n" if block else ""
        out = subprocess.run([sys.executable, "-c", prelude + STEP], capture_output=True, text=True, check=True)
        runs.append(json.loads(out.stdout.strip().splitlines()[-1]))
    assert runs[1]["compiled"] is False
    np.testing.assert_allclose(runs[0]["q_dot"], runs[1]["q_dot"], rtol=0, atol=1e-12)
    assert runs[0]["active"] == runs[1]["active"] and runs[0]["active"]  # limits bind: same active set


def test_null_space_projector_is_i_minus_v_vt():
    """``add_null_space_projector`` adds w (I - V V^T) to the leading block of H (and nothing else)."""
    V = np.linalg.qr(RNG.normal(size=(7, 3)))[0]
    H = RNG.normal(size=(9, 9))
    expected = H.copy()
    expected[:7, :7] += 0.25 * (np.eye(7) - V @ V.T)
    add_null_space_projector(H, V, 0.25)
    np.testing.assert_allclose(H, expected, rtol=1e-14, atol=1e-14)


def test_pixel_rows_is_the_pixel_barrier_then_its_damped_rows_exactly():
    xy, J = RNG.normal(size=(5, 2)), RNG.normal(size=(10, 7))
    scale, center = np.tile([600.0, 610.0], 5), np.tile([320.0, 240.0], 5)
    y_min, y_max = RNG.normal(size=10), RNG.normal(size=10) + 5
    y, dy = np.zeros(10), np.zeros((10, 7))
    pixel_barrier(xy, J, scale, center, y, dy)
    want = np.zeros((10, 7)), np.zeros(10), np.zeros(10)
    damped_rows(*want, y, dy, 0.01, y_min, y_max, 0.5)
    got = np.zeros((10, 7)), np.zeros(10), np.zeros(10)
    pixel_rows(*got, xy, J, y_min, y_max, scale, center, 0.01, 0.5)
    for a, b in zip(got, want):
        np.testing.assert_array_equal(a, b)
