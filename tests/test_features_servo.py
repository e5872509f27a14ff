"""Closed loops: a free-flying camera servoed with the classic law (v = -lambda L^+ e) on each
feature family reaches the desired pose. This checks the error conventions (signs, branches, s* = 0
of pose features) together with the interaction matrices."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest

from qpservo.features import (
    ImageMoments,
    Line,
    MomentCommon,
    Segment,
    ThetaU,
    Translation,
    TwoHalfD,
)
from qpservo.laws.classic import ClassicLaw
from qpservo.spatial import exp6, inverse, pose
from qpservo.task import VisualTask

DT = 0.1  # [s]
GAIN = 1.0  # [1/s]
STEPS = 150
CDMO = pose(pin.exp3(np.array([0.05, -0.05, 0.1])), np.array([0.01, -0.02, 0.8]))
CMO0 = pose(pin.exp3(np.array([-0.2, 0.25, 0.6])), np.array([0.08, 0.05, 1.1]))
SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
EDGES = (SQUARE, np.roll(SQUARE, -1, axis=0))


def pbvs(t_kind, r_kind):
    def pairs(cMo):
        cdMc = CDMO @ inverse(cMo)
        M_t = {"cdMc": cdMc, "cMcd": inverse(cdMc), "cMo": cMo}[t_kind]
        M_r = cdMc if r_kind == "cdRc" else inverse(cdMc)
        desired = Translation.from_pose(CDMO, "cMo") if t_kind == "cMo" else None
        return [
            (Translation.from_pose(M_t, t_kind), desired),
            (ThetaU.from_pose(M_r, r_kind), None),
        ]

    return pairs


# ViSP example/moments/polygon/servoMomentPolygon.cpp: a 0.4 x 0.2 m rectangle, desired camera 1 m
# in front of it, start at (-0.1, -0.1, 1.5) m with theta u = (-20, -20, -30) degrees
RECTANGLE = np.array([[0.2, -0.1, 0.0], [0.2, 0.1, 0.0], [-0.2, 0.1, 0.0], [-0.2, -0.1, 0.0]])
CDMO_VISP = pose(t=[0.0, 0.0, 1.0])
CMO0_VISP = pose(pin.exp3(np.radians([-20.0, -20.0, -30.0])), np.array([-0.1, -0.1, 1.5]))
DESIRED_MOMENTS = ImageMoments.from_polygon(CDMO_VISP, RECTANGLE)
SCENARIOS = {
    "PBVS cdMc + cdRc": pbvs("cdMc", "cdRc"),
    "PBVS cMcd + cRcd": pbvs("cMcd", "cRcd"),
    "PBVS cMo + cdRc": pbvs("cMo", "cdRc"),
    "2-1/2D": lambda cMo: [
        (TwoHalfD.from_pose(cMo, CDMO, SQUARE[0]), TwoHalfD.desired_from_pose(CDMO, SQUARE[0]))
    ],
    "4 lines": lambda cMo: [(Line.from_segments(cMo, *EDGES), Line.from_segments(CDMO, *EDGES))],
    "4 segments": lambda cMo: [(Segment.from_pose(cMo, *EDGES), Segment.from_pose(CDMO, *EDGES))],
    "4 normalized segments": lambda cMo: [
        (
            Segment.from_pose(cMo, *EDGES, normalized=True),
            Segment.from_pose(CDMO, *EDGES, normalized=True),
        )
    ],
}
START = {name: (CMO0, CDMO) for name in SCENARIOS}
for invariants in ("sxsy", "pxpy"):
    name = f"moments {invariants} (ViSP servoMomentPolygon)"
    SCENARIOS[name] = lambda cMo, inv=invariants: [
        MomentCommon.pair(ImageMoments.from_polygon(cMo, RECTANGLE), DESIRED_MOMENTS, 1.0, inv)
    ]
    START[name] = (CMO0_VISP, CDMO_VISP)


def servo(pairs, cMo):
    law = ClassicLaw(gain=GAIN)
    errors = []
    for _ in range(STEPS):
        task = VisualTask("current")
        for f, d in pairs(cMo):
            task.add(f, d)
        errors.append(np.linalg.norm(task.error()))
        v = law.camera_velocity(task)
        cMo = inverse(exp6(v * DT)) @ cMo  # c' = c exp6(v dt)
    return cMo, np.array(errors)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_classic_law_converges_to_the_desired_pose(name):
    cMo0, cdMo = START[name]
    cMo, errors = servo(SCENARIOS[name], cMo0)
    assert errors[-1] < 1e-5 * errors[0]
    pose_error = pin.log6(pin.SE3(cdMo @ inverse(cMo))).vector
    # px, py vary only to second order with the tilt at this goal (the rectangle is centrally
    # symmetric and centred on the optical axis, fronto-parallel: their rows of L vanish there):
    # the last millimetres converge slowly
    np.testing.assert_allclose(pose_error, 0.0, atol=1e-3 if "pxpy" in name else 1e-5)
    if name.startswith(("PBVS", "2-1/2D", "moments")):  # square tasks: e decays as exp(-lambda t)
        assert np.all(np.diff(errors) < 0.0)
        np.testing.assert_allclose(errors[10] / errors[0], np.exp(-GAIN * DT * 10), rtol=0.1)


def test_pbvs_cdmc_moves_the_camera_on_a_straight_line():
    """With s = cdtc, L = [cdRc, 0] and theta u of cdRc the camera center goes straight to the goal."""
    cMo, t_path = CMO0, []
    law = ClassicLaw(gain=GAIN)
    for _ in range(40):
        cdMc = CDMO @ inverse(cMo)
        t_path.append(cdMc[:3, 3])
        task = VisualTask()
        task.add(Translation.from_pose(cdMc, "cdMc"))
        task.add(ThetaU.from_pose(cdMc, "cdRc"))
        cMo = inverse(exp6(law.camera_velocity(task) * 0.01)) @ cMo
    t_path = np.array(t_path)
    u = t_path[0] / np.linalg.norm(t_path[0])
    off_line = t_path - np.outer(t_path @ u, u)
    assert np.abs(off_line).max() < 1e-3 * np.linalg.norm(t_path[0])
