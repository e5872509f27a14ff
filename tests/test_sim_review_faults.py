"""Faults a review found in the simulator: the desired ellipse through the law's camera, the
feedforward estimate under latency and dropped frames, the Broyden update on dropped frames, depth
faults that did not reach the lines and 2-1/2D tasks, and configuration checked at construction."""

import numpy as np
import pytest

from qpservo.sim.loop import Actuation
from qpservo.sim.measurement import make_measurement
from qpservo.sim.scenarios import law_camera, prepare, scenario


def _task_at_desired_pose(name, **changes):
    """The law's task error (k,) with the joints at the desired configuration (camera at the desired
    pose), geometric measurement."""
    sc = scenario(name).replace(**changes)
    setup = prepare(sc)
    try:
        sens = sc.sensor
        q = setup.robot.q_home + (0.0 if sc.target.q_desired is None else np.asarray(sc.target.q_desired))
        Actuation(setup.scene, setup.robot.joint_names).set_q(q)
        setup.scene.forward()
        builder = sc.controller.task(law_camera(setup.camera, sens), **sc.controller.task_options,
                                     depth=sens.depth, depth_scale=sens.depth_scale, true_camera=setup.camera)
        builder.set_desired(setup.cdMo, setup.truth.oP)
        obs = make_measurement("geometric", setup.scene, sc.kind, setup.camera, sc.camera_name,
                               sc.target_body).measure()
        task, _ = builder.build(obs, setup.truth.true_pose())
        return task.error()
    finally:
        setup.scene.close()


@pytest.mark.parametrize("intrinsics", [dict(focal_scale=1.2), dict(principal_point_offset=(10.0, -5.0))])
@pytest.mark.parametrize("name", ["ur5e_ellipse", "panda_ibvs", "panda_lines"])
def test_the_desired_features_are_taught_through_the_laws_camera(name, intrinsics):
    """At the desired pose every task's error is zero whatever the law's intrinsics error: the desired
    features are the true image read through the law's camera, as the measurement is (the ellipse's
    was in the true camera's coordinates: |e| 2.4e-3 at focal_scale 1.2, 1.9e-2 with (10, -5) px)."""
    assert np.abs(_task_at_desired_pose(name, **intrinsics)).max() < 1e-9
