"""Lost measurements: a visibility mask on the task update drops the missing rows; the task tells
whether the rest still constrain the camera motion."""

from __future__ import annotations

import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import InvalidShapeError

cP = np.array([[-0.1, -0.1, 0.5], [0.1, -0.1, 0.5], [0.1, 0.1, 0.6], [-0.1, 0.1, 0.5]])


def square():
    desired = qs.ImagePoint.from_points(cP)
    current = qs.ImagePoint.from_points(cP + [0.02, -0.01, 0.05])
    task = qs.VisualTask()
    task.add(current, desired)
    return task, current, desired


def test_a_mask_drops_the_missing_points_rows():
    task, current, desired = square()
    full_e, full_L = task.error().copy(), task.interaction_matrix().copy()
    mask = np.array([True, False, True, True])
    seen = qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask])
    task.update(0, seen, visible=mask)
    rows = np.repeat(mask, 2)
    assert task.dim == 6 and not task.complete
    np.testing.assert_allclose(task.error(), full_e[rows])
    np.testing.assert_allclose(task.interaction_matrix(), full_L[rows])
    assert task.visible[0].tolist() == mask.tolist()
    ok, why = task.observability()
    assert ok, why  # three points still constrain the six camera dofs
    task.update(0, current)  # all seen again: the full desired is used
    assert task.complete and task.dim == 8
    np.testing.assert_allclose(task.error(), full_e)


def test_too_few_points_are_not_observable_and_a_dropped_pair_is_gone():
    task, current, desired = square()
    mask = np.array([True, False, False, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    ok, why = task.observability()
    assert not ok and "rank 4 < 6" in why
    task.update(0, current, visible=False)
    assert task.pairs == [] and task.dim == 0
    ok, why = task.observability()
    assert not ok and "lost" in why


def test_qp_law_steps_on_the_measured_points_only():
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    task, current, desired = square()
    mask = np.array([True, True, False, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    law = qs.QPLaw(gain=0.5, dt=0.01, damping=0.0, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    step = law.step(task, robot, robot.q_home)
    assert step.status == "optimal" and step.problem.G.shape[0] == 6  # 3 points x (u, v)
    J = task.interaction_matrix() @ robot.camera_jacobian(robot.q_home)
    np.testing.assert_allclose(step.q_dot, -0.5 * np.linalg.pinv(J) @ task.error(), atol=1e-8)


def test_bad_masks_are_refused():
    task, current, desired = square()
    with pytest.raises(InvalidShapeError, match=r"\(4,\)"):
        task.update(0, current, visible=[True, False])
    with pytest.raises(InvalidShapeError, match="3 of 4"):
        task.update(0, current, visible=[True, True, False, True])  # 4 points given, 3 marked seen
    line_task = qs.VisualTask()
    line = qs.Line(0.1, 0.2, [0.0, 0.0, 1.0, -0.5])
    line_task.add(line, line)
    with pytest.raises(InvalidShapeError, match="visible=False"):
        line_task.update(0, line, visible=np.array([True]))


def test_the_law_stops_when_the_measured_rows_lose_rank_or_the_measurement_is_stale():
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    task, current, desired = square()
    law = qs.QPLaw(gain=0.5, dt=0.01, measurement_timeout=0.1, limits=[qs.JointVelocityLimit(robot)])
    moving = law.step(task, robot, robot.q_home).q_dot
    assert np.abs(moving).max() > 1e-3
    two = np.array([True, False, False, True])
    task.update(0, qs.ImagePoint(current.x[two], current.y[two], current.Z[two]), visible=two)
    step = law.step(task, robot, robot.q_home)
    assert step.status == "safe_stop" and "lost measurements" in step.message and "rank 4 < 6" in step.message
    assert step.message.startswith("safe_stop: lost measurements") and "solver said" not in step.message
    np.testing.assert_allclose(step.q_dot, 0.5 * moving)  # the last command, decayed
    task.update(0, current)
    assert law.step(task, robot, robot.q_home, measurement_age=0.05).status == "optimal"
    stale = law.step(task, robot, robot.q_home, measurement_age=0.3)
    assert stale.status == "safe_stop" and "0.3 s old" in stale.message
    assert np.all(np.abs(stale.q_dot) <= robot.v_max)
    with pytest.raises(qs.InvalidValueError, match="measurement_timeout"):
        qs.QPLaw(measurement_timeout=0.0)


def panda():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


def wrapped_square(robot, wrap: str):
    """:func:`square` and its task wrapped in an estimate (the analytic one, at the home pose)."""
    from qpservo import estimation

    task, current, desired = square()
    if wrap == "EstimatedTask":
        return task, current, desired, estimation.EstimatedTask(task, task.interaction_matrix() @ robot.camera_jacobian(robot.q_home))
    return task, current, desired, estimation.EstimatedInteraction(task, task.interaction_matrix())


def test_every_point_lost_with_a_feedforward_stops_safely_and_an_empty_mask_drops_the_pair():
    """A tracking loop passes its feedforward at every step: losing every measurement must stop the
    robot (as without it), not raise; a mask with no point measured is visible=False."""
    robot = panda()
    task, current, desired = square()
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    law.step(task, robot, robot.q_home)  # a command to decay
    task.update(0, current, visible=np.zeros(4, dtype=bool))  # the mask of no measured point
    assert task.pairs == [] and task.visible == [False]
    for rate in (np.zeros(8), np.zeros(0), None):
        step = law.step(task, robot, robot.q_home, desired_rate=rate, target_motion=rate)
        assert step.status == "safe_stop" and "lost" in step.message
    with pytest.raises(qs.QpServoError, match="every measurement of the task is lost"):
        qs.ClassicLaw(0.5).joint_velocity(task, robot.cVe, robot.eJe(robot.q_home))
    task.update(0, current, visible=np.bool_(True))  # a NumPy bool (mask.all()) is a bool
    assert task.complete and task.dim == 8
    task.update(0, current, visible=np.array([True, False, True, True]).all())
    assert task.pairs == [] and not task.complete


def test_a_feedforward_of_the_complete_task_is_taken_on_its_measured_rows():
    robot = panda()
    task, current, desired = square()
    mask = np.array([True, False, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    rate, motion = np.linspace(-0.02, 0.03, 8), np.linspace(0.01, -0.01, 8)
    rows = task.measured_rows()
    np.testing.assert_array_equal(rows, [0, 1, 4, 5, 6, 7])
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    whole = law.step(task, robot, robot.q_home, desired_rate=rate, target_motion=motion)
    measured = law.step(task, robot, robot.q_home, desired_rate=rate[rows], target_motion=motion[rows])
    none = law.step(task, robot, robot.q_home)
    np.testing.assert_array_equal(whole.context.feedforward, rate[rows] - motion[rows])
    np.testing.assert_array_equal(whole.q_dot, measured.q_dot)
    assert np.abs(whole.q_dot - none.q_dot).max() > 1e-3  # the feedforward counts
    classic = qs.ClassicLaw(0.5)
    args = (task, robot.cVe, robot.eJe(robot.q_home))
    np.testing.assert_array_equal(classic.joint_velocity(*args, desired_rate=rate, target_motion=motion),
                                  classic.joint_velocity(*args, desired_rate=rate[rows], target_motion=motion[rows]))
    with pytest.raises(InvalidShapeError, match=r"measured rows.*\(8,\)"):
        law.step(task, robot, robot.q_home, desired_rate=np.zeros(7))
    with pytest.raises(InvalidShapeError, match="measured_rows"):
        qs.QPLaw(gain=0.5, dt=0.01, weight=np.ones(8)).step(task, robot, robot.q_home)


def test_keep_visible_of_one_feature_that_is_no_image_point_is_named():
    robot = panda()
    task, current, desired = square()
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    for wrong in (qs.PolarPoint.from_points(cP), 3.0):
        with pytest.raises(InvalidShapeError, match="keep_visible must hold ImagePoint"):
            law.step(task, robot, robot.q_home, keep_visible=wrong)


def test_field_of_view_labels_name_the_points_as_the_desired_feature_numbers_them():
    """Point 0 lost: the rows of the three measured points are labelled 1, 2, 3 (as in the desired
    feature), not 0, 1, 2 (their places in the measured subset)."""
    robot = panda()
    task, current, desired = square()
    mask = np.array([False, True, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    fov = qs.FieldOfViewLimit(qs.PinholeCamera())
    context = qs.QPLaw(gain=0.5, dt=0.01, limits=[fov]).context(task, robot, robot.q_home)
    labels = [fov.row_label(r, context) for r in range(6)]
    assert labels == [f"FieldOfViewLimit[point {i} {c} max]" for i in (1, 2, 3) for c in "uv"]
    task.update(0, current)
    context = qs.QPLaw(gain=0.5, dt=0.01, limits=[fov]).context(task, robot, robot.q_home)
    assert fov.row_label(0, context) == "FieldOfViewLimit[point 0 u max]"


def test_a_field_of_view_limit_with_no_image_point_to_keep_says_so_once():
    robot = panda()
    task = qs.VisualTask()
    task.add(qs.PolarPoint.from_points(cP + [0.01, 0, 0]), qs.PolarPoint.from_points(cP))
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    with pytest.warns(UserWarning, match="keeps nothing in view.*PolarPoint.*keep_visible") as caught:
        for _ in range(3):
            step = law.step(task, robot, robot.q_home)
    assert len([w for w in caught if "keeps nothing" in str(w.message)]) == 1
    assert step.problem.G.shape[0] == 0
    corners = qs.ImagePoint.from_points(cP)
    assert law.step(task, robot, robot.q_home, keep_visible=corners).problem.G.shape[0] == 8


def test_a_predicted_step_keeps_the_masks_of_its_task():
    """With latency compensation the law steps on a prediction of the task: it keeps the masks, so a
    feedforward of the complete task's rows and the labels' point numbers hold there too."""
    robot = panda()
    task, current, desired = square()
    fov = qs.FieldOfViewLimit(qs.PinholeCamera())
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[fov], compensate_latency=True)
    for _ in range(3):
        law.step(task, robot, robot.q_home, measurement_age=0.02)
    mask = np.array([False, True, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    rate = np.linspace(-0.01, 0.01, 8)
    step = law.step(task, robot, robot.q_home, desired_rate=rate, measurement_age=0.02)
    assert step.prediction.compensated and step.status == "optimal"
    np.testing.assert_array_equal(step.context.feedforward, rate[task.measured_rows()])
    assert step.context.task.measured_rows().tolist() == task.measured_rows().tolist()
    assert fov.row_label(0, step.context) == "FieldOfViewLimit[point 1 u max]"


@pytest.mark.parametrize("wrap", ["EstimatedTask", "EstimatedInteraction"])
def test_a_predicted_step_of_a_wrapped_task_keeps_its_masks(wrap):
    robot = panda()
    task, current, desired, wrapped = wrapped_square(robot, wrap)
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())], compensate_latency=True)
    for _ in range(3):
        law.step(wrapped, robot, robot.q_home, measurement_age=0.02)
    mask = np.array([False, True, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    step = law.step(wrapped, robot, robot.q_home, desired_rate=np.arange(8.0) * 1e-3, measurement_age=0.02)
    assert step.prediction.compensated and step.status == "optimal"
    assert step.context.task_jacobian.shape == (6, 7)
    np.testing.assert_array_equal(step.context.feedforward, np.arange(2, 8) * 1e-3)


def test_a_stopped_step_still_checks_and_keeps_its_feedforward():
    """A stale measurement stops the step; its feedforward is checked (a wrong shape is an error) and
    kept in the step's context as on any other step."""
    robot = panda()
    task, current, desired = square()
    law = qs.QPLaw(gain=0.5, dt=0.01, measurement_timeout=0.1)
    with pytest.raises(InvalidShapeError, match=r"desired_rate must have shape \(8,\)"):
        law.step(task, robot, robot.q_home, desired_rate=np.zeros(3), measurement_age=1.0)
    step = law.step(task, robot, robot.q_home, desired_rate=np.ones(8), measurement_age=1.0)
    assert step.status == "safe_stop" and step.context.feedforward.tolist() == [1.0] * 8


def test_occlusion_labels_number_the_points_as_the_field_of_view_does():
    from qpservo.features.projection import transform_points

    robot = panda()
    task, current, desired = square()
    mask = np.array([False, True, False, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    camera = qs.PinholeCamera()
    fov = qs.FieldOfViewLimit(camera)
    ball = transform_points(robot.fMc(robot.q_home), np.array([[0.0, 0.0, 0.25]]))[0]
    occlusion = qs.OcclusionLimit(camera, [qs.SphereOccluder(ball, 0.01)])
    context = qs.QPLaw(gain=0.5, dt=0.01, limits=[fov, occlusion]).context(task, robot, robot.q_home)
    assert fov.row_label(2, context) == "FieldOfViewLimit[point 3 u max]"
    assert occlusion.row_label(1, context) == "OcclusionLimit[point 3 occluder 0]"


@pytest.mark.parametrize("wrap", ["EstimatedTask", "EstimatedInteraction"])
def test_a_wrapped_task_with_every_point_lost_and_a_feedforward_stops_safely(wrap):
    robot = panda()
    task, current, desired, wrapped = wrapped_square(robot, wrap)
    law = qs.QPLaw(gain=0.5, dt=0.01, limits=[qs.FieldOfViewLimit(qs.PinholeCamera())])
    task.update(0, current, visible=False)
    assert law.step(wrapped, robot, robot.q_home, desired_rate=np.zeros(8)).status == "safe_stop"
    mask = np.array([False, True, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    step = law.step(wrapped, robot, robot.q_home, desired_rate=np.arange(8.0) * 1e-3)
    np.testing.assert_array_equal(step.context.feedforward, np.arange(2, 8) * 1e-3)


def test_labels_of_two_image_point_pairs_number_the_complete_tasks_points():
    robot = panda()
    task, current, desired = square()
    task.add(qs.ImagePoint.from_points(cP * [1, 1, 1.2]), qs.ImagePoint.from_points(cP * [1, 1, 1.1]))
    mask = np.array([False, True, True, True])
    task.update(0, qs.ImagePoint(current.x[mask], current.y[mask], current.Z[mask]), visible=mask)
    fov = qs.FieldOfViewLimit(qs.PinholeCamera())
    context = qs.QPLaw(gain=0.5, dt=0.01, limits=[fov]).context(task, robot, robot.q_home)
    assert [fov.row_label(r, context).split()[1] for r in range(0, 14, 2)] == ["1", "2", "3", "4", "5", "6", "7"]
