"""Occlusion in the simulator: ray-cast occluded steps, the pole scenario and self-occlusion, in
geometric and image (rendered) modes."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidValueError
from qpservo.features.projection import transform_points
from qpservo.qp import StepContext
from qpservo.qp.limits.occlusion import OcclusionLimit
from qpservo.sim.scenarios import prepare, qp_limits, run_scenario, scenario
from qpservo.spatial import inverse


def test_occluders_from_scene_geoms_and_link_bodies():
    setup = prepare(scenario("panda_occlusion"))
    (pole,) = setup.scene.occluders(["pole"])
    assert pole.frame == "world" and pole.radius == pytest.approx(0.005)
    np.testing.assert_allclose(np.linalg.norm(pole.p1 - pole.p0), 0.03, atol=2e-4)
    links = setup.scene.occluders(bodies=["panda_link2", "panda_link4"])
    assert len(links) >= 3 and {o.frame for o in links} == {"panda_link2", "panda_link4"}
    (plate,) = setup.scene.occluders(["target_plate"])  # a box: the capsule along its longest side
    assert plate.radius == pytest.approx(np.hypot(0.15, 0.004))
    m = setup.scene.model  # every corner of the box inside the capsule (in the frame the occluder is given in)
    g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "target_plate")
    R = np.zeros(9)
    mujoco.mju_quat2Mat(R, m.geom_quat[g])
    pos, R = (m.geom_pos[g], R.reshape(3, 3)) if plate.frame != "world" else (
        setup.scene.data.geom_xpos[g], setup.scene.data.geom_xmat[g].reshape(3, 3))
    corners = pos + (np.array(np.meshgrid(*[[-1, 1]] * 3)).reshape(3, -1).T * m.geom_size[g]) @ R.T
    axis = plate.p1 - plate.p0
    along = np.clip((corners - plate.p0) @ axis / (axis @ axis), 0.0, 1.0)
    distance = np.linalg.norm(corners - (plate.p0 + along[:, None] * axis), axis=1)
    assert distance.max() <= plate.radius + 1e-12
    with pytest.raises(InvalidValueError, match="floor"):
        setup.scene.occluders(["floor"])  # a plane


@pytest.mark.parametrize("mode", ["geometric", "image"])
def test_pole_hides_the_classic_path_and_the_qp_law_keeps_the_points_in_sight(mode):
    """Shortened runs (25 Hz): the classic law's points pass behind the pole from step 16 (geometric) /
    25 (image) on, 50 steps see it; the QP law converges at 5.5 s in both modes, 175 steps (7 s) hold
    every point in sight past it."""
    _, classic = run_scenario("panda_occlusion", "classic", mode=mode, steps=50)
    _, qp = run_scenario("panda_occlusion", "qp", mode=mode, steps=175)
    assert classic.occluded_steps > 0
    assert qp.occluded_steps == 0 and qp.fov_violations == 0 and qp.joint_violations == 0
    assert qp.converged and qp.lost_steps == 0


def test_self_occlusion_rows_keep_the_shoulder_out_of_the_way():
    """panda_ibvs: the shoulder hides a target point for a few steps on the QP law's path; with the
    arm's links as occluders it never does, and the task still converges inside its limits."""
    _, plain = run_scenario("panda_ibvs", "qp")
    rec, guarded = run_scenario("panda_self_occlusion", "qp")
    assert plain.occluded_steps > 0
    assert guarded.occluded_steps == 0 and guarded.converged
    assert guarded.fov_violations == 0 and guarded.joint_violations == 0
    assert set(guarded.statuses) == {"optimal"}
    # [rad/s] per step: the angle to a link's silhouette cone has a kink where its nearest point jumps
    # along the link; its largest step is 0.85 rad/s (1.74 with the disc model before), the others
    # below 0.6
    assert guarded.max_command_jump < 2.0
    jumps = np.abs(np.diff(np.asarray(rec.q_dot_cmd), axis=0)).max(axis=1)
    assert np.sum(jumps > 0.6) <= 1


def _housing_clearance(setup, q):
    """Each disc centre's distance [px] to the housing's image as the QP law's occlusion limit measures it
    (inf where the housing is behind the disc), and each disc's image radius [px], at configuration q."""
    (limit,) = [lim for lim in qp_limits(setup.scenario, setup, setup.camera, 0.02) if isinstance(lim, OcclusionLimit)]
    cP = transform_points(inverse(setup.fMc) @ setup.robot.frame_pose(q, "flange"), setup.truth.oP)
    points = qs.ImagePoint.from_points(cP)
    task = qs.VisualTask()
    task.add(points, points)
    y, _, active = limit._rows(StepContext(setup.robot, q, task, dt=0.02, gain=1.0, fMc=setup.fMc))
    disc = setup.scene.model.geom("marker0_disc").size[0]  # [m]
    return np.where(active, y, np.inf), setup.camera.px * disc / cP[:, 2]


def test_eye_to_hand_self_occlusion_goal_and_start_are_clear_of_the_housing():
    """The task is well posed: at the goal every disc centre is more than its image radius + 5 px (and
    the QP law's margin + 5 px) from the image of the capsule that contains the housing, and the margin is
    at least the disc's image radius + 2 px (a disc kept at the margin is wholly in sight). At the start
    the capsule (larger than the box it contains) is 7.7 px from a disc centre, inside the 13 px margin:
    the limit's damper pushes it out (the image-mode test sees every disc whole at every step)."""
    setup = prepare(scenario("eye_to_hand_self_occlusion"))
    try:
        margin = setup.scenario.controller.occlusion_margin
        d_goal, r_goal = _housing_clearance(setup, setup.robot.q_home)
        d_start, r_start = _housing_clearance(setup, setup.q0)
        assert np.isfinite(d_goal).any() and np.isfinite(d_start).any()  # the housing is in front of a disc
        assert np.all(d_goal > r_goal + 5.0) and np.all(d_goal > margin + 5.0)
        assert np.all(d_start > 5.0)
        assert margin >= max(r_goal.max(), r_start.max()) + 2.0
    finally:
        setup.scene.close()


def test_eye_to_hand_self_occlusion_by_the_hands_camera_housing():
    """Fixed camera beside the arm: turning the flange back to home, the classic law's path brings the
    hand's own camera housing in front of a disc; the QP law with the housing as an occluder keeps every
    disc in sight and converges (geometric mode)."""
    _, classic = run_scenario("eye_to_hand_self_occlusion", "classic")
    _, qp = run_scenario("eye_to_hand_self_occlusion", "qp")
    assert classic.occluded_steps > 0
    assert qp.occluded_steps == 0 and qp.converged
    assert qp.fov_violations == 0 and qp.joint_violations == 0


def test_eye_to_hand_self_occlusion_in_image_mode():
    """Rendered images, shortened runs: on the classic law's path (45 steps, past the occlusion at
    0.36-0.76 s, steps 18-38) the housing covers part of a disc, its centre is hidden and its blob's centroid is
    pulled off the disc's projection; the QP law (250 steps) keeps every blob whole (each centroid within
    0.5 px of the true projection at every step), nothing is hidden and the servo converges."""
    rec, classic = run_scenario("eye_to_hand_self_occlusion", "classic", mode="image", steps=45)
    off = np.linalg.norm(np.array(rec.uv_measured) - np.array(rec.uv), axis=2)  # (steps, 4) [px]
    assert classic.occluded_steps > 0 and np.nanmax(off) > 2.0
    rec, qp = run_scenario("eye_to_hand_self_occlusion", "qp", mode="image", steps=250)
    off = np.linalg.norm(np.array(rec.uv_measured) - np.array(rec.uv), axis=2)
    assert qp.occluded_steps == 0 and qp.lost_steps == 0
    assert np.all(np.isfinite(off)) and off.max() < 0.5
    assert qp.converged and qp.fov_violations == 0 and qp.joint_violations == 0
