r"""Scenarios ``mobile_line_following`` and ``mobile_wall_following``: a differential-drive base follows
a floor line, its rotation servoed by vision, its translation by the odometry at a constant speed
(Chaumette 2014, fig. 4 and eqs. 9-10).

The base (``models/mobile_base.xml``, real wheels on the floor, :class:`~qpservo.mobile.MobileRobot`)
starts 0.3 m to the left of the line, turned 0.3 rad towards it, its camera on the pan head straight
ahead; the desired image is taught by showing: where the true line crosses the two rows seen with the
base placed on the line, along it (the image's middle column, :math:`(\rho^*, \theta^*) \approx (0, 0)`
in the true intrinsics), normalized with the law's intrinsics as every measurement, so the loop reaches
that image whatever the intrinsics error. Two laws, the same primary task (the line's
:math:`(\rho, \theta)`, :class:`~qpservo.features.lines.Line` on the floor plane), the same gain:

- ``redundancy`` (``--law classic`` or ``redundancy``): Chaumette 2014, eqs. 9-10,
  :math:`u = -\lambda J^+ e + (I - J^+ J)(v^*, 0, 0)` (:class:`~.mobile_loop.RedundancyController`);
  nothing bounds it: its first commands ask the wheels more than their limit (the actuators clip
  them), and the projected forward speed drops below v* while the error is large;
- ``qp``: :class:`~qpservo.laws.qp.QPLaw` with the visual task first and the forward-speed objective
  in its remaining freedom (``priorities="strict"``), under the wheel-speed limit, the input box, the
  pan range and the field of view of the line where it crosses two image rows
  (:class:`~qpservo.qp.limits.line_field_of_view.LineFieldOfViewLimit`).

``mobile_wall_following`` (``models/scenes/mobile_wall_line.xml``) follows the dark strip at the foot
of the left wall 0.3 m from it (``follow_offset``), the camera panned 0.6 rad towards the wall
(``desired_pan``); its desired line is taught by showing in the same way, from the base placed
there, so it is not the middle column.

The sensor's pixel noise, latency and dropped frames act on the line's crossings of the two rows,
and the law's intrinsics may be off (``focal_scale``, ``principal_point_offset``); depth and hand-eye
errors are refused (the line's plane is the robot model's floor). So is every other setting this loop
does not apply (:meth:`MobileScenario.unused_settings`), rather than run as if unset: the controller's
``uncertainty`` (the line's field-of-view rows have no uncertainty tightening), ``compensate_latency``
(the latency prediction turns the line into a first-order shifted feature, which those rows do not
see), ``posture_weight``, ``feedforward`` (the line does not move), ``jacobian``, ``task`` and
``task_options`` (the loop builds the line's task), the occlusion settings, a kinematic
``integration`` (the base drives on its wheels in MuJoCo physics), eye-to-hand, a target motion,
``cdMo`` / ``q_desired`` and ``threshold_feature``.

With the camera fixed on the chassis (``camera_name="base_camera"``, two inputs), the visual task
leaves no freedom: the redundancy law cannot drive on (its projector is 0) and the QP law weighs the
forward speed against the task in one problem (``priorities="weighted"``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InvalidValueError
from ..features.lines import Line
from ..laws.classic import ClassicLaw
from ..laws.qp import QPLaw
from ..mobile import MobileRobot
from ..qp.limits.joint_position import JointPositionLimit
from ..qp.limits.joint_velocity import JointVelocityLimit
from ..qp.limits.line_field_of_view import LineFieldOfViewLimit
from ..qp.limits.wheel_speed import WheelSpeedLimit
from ..qp.objectives.forward_speed import ForwardSpeedObjective
from .config import ControllerConfig, SceneConfig, TargetConfig
from .controllers import QPController
from .measurement import Sensor
from .metrics import format_table
from .mobile_loop import (
    FloorLine,
    LineMeasurement,
    MobileBase,
    MobileMetrics,
    MobileRecord,
    RedundancyController,
    compute_mobile_metrics,
    format_mobile_table,
    line_from_crossings,
    pixels_at_rows,
    run_mobile_servo,
)
from .plots import plt
from .scenarios import Scenario, law_camera, register_scenario
from .scene import Scene

NAME = "mobile_line_following"

#: JointPositionLimit takes finite bounds: the distance and heading, unbounded, get these [m, rad]
_UNBOUNDED = 1e9


@dataclass(frozen=True)
class MobileScenario(Scenario):
    """A :class:`~.scenarios.Scenario` of the mobile base on a floor line, run by its own loop
    (:func:`~.mobile_loop.run_mobile_servo`, through :meth:`run_own_trial`).

    ``q_start`` is (d [m], heading [rad][, pan [rad]]) of the start (d is 0: the odometry starts
    there); ``scene.camera_name`` picks the camera (``camera`` on the pan head, ``base_camera`` fixed).

    Attributes:
        start_xy: start position (x, y) [m] of the base (the axle's middle) in the world (the line is
            the world x axis).
        speed: set forward speed v* [m/s]; speed_weight: weight of the QP's forward-speed objective.
        rows_px: image rows [px] whose crossings by the line are kept in view (and recorded).
        follow_offset: the desired distance [m] of the base (the axle's middle) to the line, > 0 with
            the line on its left; desired_pan: the pan angle [rad] of the desired view. The desired line
            is taught by showing: the true line's crossings of ``rows_px`` seen with the base placed there,
            along the line (:meth:`taught_pixels`), normalized with the law's intrinsics.
    """

    start_xy: tuple = (0.0, 0.3)
    speed: float = 0.3
    speed_weight: float = 1.0
    rows_px: tuple = (120.0, 380.0)
    follow_offset: float = 0.0
    desired_pan: float = 0.0

    def robot(self, scene: Scene) -> MobileRobot:
        """The base of the scene with this scenario's camera."""
        return MobileRobot.from_mjcf(scene.path, camera_frame=self.camera_name)

    def make_controller(self, robot: MobileRobot, camera, law: str | None = None):
        """The redundancy controller (``classic`` / ``redundancy``) or the QP controller (``qp``) of
        the module docstring, with the controller configuration's gain, margins and damping."""
        ctrl = self.controller
        law = law or ctrl.law
        dt = 1.0 / self.control_rate
        if law in ("classic", "redundancy"):
            if robot.nq < 3:
                raise InvalidValueError(
                    f"the redundancy law needs a free input beside the line's 2 rows: camera "
                    f"{self.camera_name!r} has {robot.nq} inputs (use the pan camera 'camera' or the qp law)")
            return RedundancyController(ClassicLaw(gain=ctrl.gain), self.speed)
        limits = [
            # the pan range joint_margin inside the model's (the distance and heading are unbounded)
            JointPositionLimit(q_min=np.maximum(robot.q_min + ctrl.joint_margin, -_UNBOUNDED),
                               q_max=np.minimum(robot.q_max - ctrl.joint_margin, _UNBOUNDED)),
            JointVelocityLimit(robot),
            WheelSpeedLimit(robot),
            # slack weight 1 /px^2 (not 1e4): a relaxed step of the strict level 1 (null-space weight
            # 1e-6 sigma_max^2) with 1e4 /px^2 is too ill-conditioned for DAQP, ProxQP and OSQP alike
            LineFieldOfViewLimit(camera, self.rows_px, margin=ctrl.fov_margin, gain=ctrl.fov_gain, slack_weight=1.0),
        ]
        return QPController(QPLaw(gain=ctrl.gain, dt=dt, solver=ctrl.solver, limits=limits,
                                  objectives=[ForwardSpeedObjective(self.speed, weight=self.speed_weight)],
                                  damping=ctrl.damping, priorities="strict" if robot.nq == 3 else "weighted"))

    def replace(self, **changes) -> MobileScenario:
        """:meth:`Scenario.replace <.scenarios.Scenario.replace>`, plus this class's own fields
        (``start_xy``, ``speed``, ``speed_weight``, ``rows_px``)."""
        own = {k: changes.pop(k) for k in list(changes) if k in _MOBILE_FIELDS}
        changed = super().replace(**changes) if changes else self
        return dataclasses.replace(changed, **own) if own else changed

    def run_own_trial(self, seed: int = 0, *, progress=None, video_every: int = 0,
                      name: str | None = None) -> tuple[MobileRecord, MobileMetrics]:
        """One closed loop whose sensor defects (pixel noise on the line's crossings, latency, dropped
        frames) draw from ``seed``; the law's intrinsics are ``focal_scale`` and
        ``principal_point_offset`` off the true ones.

        Raises:
            InvalidValueError: a sensor fault this loop does not model (depth source or scale, hand-eye
                error), or a setting it does not apply (:meth:`unused_settings`): it would run as if
                unset.
        """
        sens = self.sensor
        if sens.depth != "true" or sens.depth_scale != 1.0 or sens.hand_eye_error is not None:
            raise InvalidValueError(f"scenario {self.name!r} models no depth or hand-eye error (the line's "
                                    f"plane is the robot model's floor), got {sens}")
        unused = self.unused_settings()
        if unused:
            raise InvalidValueError(f"scenario {self.name!r} does not apply "
                                    + "; ".join(f"{what} ({why})" for what, why in unused)
                                    + ": it would run as if unset")
        scene = Scene(self.scene.scene)
        try:
            robot = self.robot(scene)
            if len(self.q_start) != robot.nq:
                raise InvalidValueError(f"q_start of {self.name!r} must be (d, heading[, pan]) ({robot.nq},), "
                                        f"got {self.q_start}")
            camera = scene.camera_intrinsics(self.camera_name)
            measurement = LineMeasurement(scene, FloorLine(scene, self.target.body), camera, self.camera_name,
                                          self.mode, self.rows_px)
            sensor = Sensor(measurement, sens.noise_px, sens.latency_frames, sens.drop_rate, seed,
                            period=1.0 / self.control_rate)
            desired_q = np.zeros(robot.nq)
            desired_q[2:] = self.desired_pan
            law, believed = self.controller.law, law_camera(camera, sens)
            # taught by showing (as the arm scenarios' desired points): the true pixels at the desired
            # pose, normalized with the law's intrinsics like every measurement
            uv_desired = self.taught_pixels(scene, robot, measurement, desired_q)
            desired = line_from_crossings(uv_desired, measurement.rows_px, believed)
            controller = self.make_controller(robot, believed, law)
            start = (*self.start_xy, *self.q_start[1:])
            label = name or self.law_name(law)
            rec = run_mobile_servo(scene, robot, controller, sensor, start, self.steps, self.speed,
                                   self.control_rate, law_camera=believed, desired=desired, desired_q=desired_q,
                                   uv_desired=uv_desired, follow_offset=self.follow_offset, video_every=video_every,
                                   progress=progress, name=label)
        finally:
            scene.close()
        return rec, compute_mobile_metrics(rec, self.threshold_px)

    def unused_settings(self) -> list[tuple[str, str]]:
        """``(setting, why)`` of every setting changed from its default that this loop does not apply
        (:meth:`run_own_trial` refuses them rather than run as if they were unset)."""
        ctrl, scene, target = self.controller, self.scene, self.target
        checks = [
            (ctrl.task is not Line, f"task={getattr(ctrl.task, '__name__', ctrl.task)}",
             "the task is the line's (rho, theta), built by the loop"),
            (bool(ctrl.task_options), f"task_options={ctrl.task_options!r}", "no task builder reads them"),
            (ctrl.uncertainty is not None, "uncertainty",
             "LineFieldOfViewLimit has no uncertainty tightening (that of FieldOfViewLimit and "
             "OcclusionLimit is for image points)"),
            (ctrl.compensate_latency, "compensate_latency",
             "the latency prediction moves a Line to first order as a ShiftedFeature, which "
             "LineFieldOfViewLimit does not see: its rows would vanish"),
            (ctrl.posture_weight != 0.0, f"posture_weight={ctrl.posture_weight}",
             "the inputs' freedom goes to the forward-speed objective; the distance and heading have no "
             "posture to centre"),
            (ctrl.feedforward, "feedforward", "the floor line does not move: there is no target motion to estimate"),
            (ctrl.jacobian is not None, "jacobian", "the loop servoes on the analytic L J_c only"),
            (ctrl.occlusion_margin != _default(ControllerConfig, "occlusion_margin"),
             f"occlusion_margin={ctrl.occlusion_margin}", "the mobile QP has no occlusion limit"),
            (scene.integration != "physics", f"integration={scene.integration!r}",
             "the base moves on its wheels in MuJoCo physics, its odometry from the wheel encoders"),
            (scene.eye_to_hand, "eye_to_hand", "the camera is on the base"),
            (bool(scene.occluders or scene.occluder_bodies), "occluders / occluder_bodies",
             "the mobile QP has no occlusion limit"),
            (target.motion is not None, "target motion", "the floor line is fixed in the scene"),
            (target.cdMo is not None or target.q_desired is not None, "cdMo / q_desired",
             "the desired view is set by follow_offset and desired_pan"),
            (self.threshold_feature is not None, "threshold_feature",
             "convergence is on the line's pixel error (threshold_px)"),
        ]
        return [(what, why) for is_set, what, why in checks if is_set]

    def taught_pixels(self, scene: Scene, robot: MobileRobot, measurement: LineMeasurement,
                      desired_q) -> np.ndarray:
        """The desired image (M, 2) [px]: where the true line crosses the rows ``rows_px``, seen by the
        true camera with the base placed ``follow_offset`` to the line's right, along it, at the start's
        abscissa, with the pan at ``desired_q`` (the law's desired line is these pixels normalized with
        its own intrinsics, :func:`~.mobile_loop.line_from_crossings`)."""
        line = measurement.line
        left = np.cross([0.0, 0.0, 1.0], line.direction)
        s0 = float((np.array([*self.start_xy, 0.0]) - line.point) @ line.direction)
        at = line.point + s0 * line.direction - self.follow_offset * left
        yaw = float(np.arctan2(line.direction[1], line.direction[0]))
        MobileBase(scene, robot).place(at[0], at[1], yaw, *desired_q[2:], settle=50)
        scene.forward()
        return pixels_at_rows(*measurement.true_line(), measurement.camera, measurement.rows_px)

    @staticmethod
    def law_name(law: str) -> str:
        """The name a run of ``law`` goes by: ``classic`` is the redundancy law here (the base has no
        classic law without a secondary task)."""
        return "redundancy" if law in ("classic", "redundancy") else law

    @staticmethod
    def format_runs(metrics) -> str:
        """The metrics table of the arm scenarios and the base's own (wheel speeds, lateral error)."""
        return format_table(metrics) + "\n\n" + format_mobile_table(metrics)

    def plot_runs(self, records, path, fov_margin: float = 20.0, title: str = "", note: str = "") -> Path:
        """Write :func:`plot_mobile_runs` of the records to the PNG ``path``."""
        return plot_mobile_runs(records, path, title=title or self.name)


def plot_mobile_runs(records: list[MobileRecord], path, title: str = "") -> Path:
    """Six panels, every run on each: the path seen from above with the line, the lateral and the
    heading errors, the forward speed with its set value, the commanded wheel speeds with their limit,
    and the line's pixel error at the recorded rows (log)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig, axes = plt.subplots(2, 3, figsize=(15, 8.5))
    (top, lat, head), (speed, wheels, err) = axes
    for rec in records:
        t = np.asarray(rec.t)
        pose = rec.arrays("pose")
        line, = top.plot(pose[:, 0], pose[:, 1], label=rec.name)
        colour = line.get_color()
        top.plot(pose[0, 0], pose[0, 1], "o", color=colour)
        lat.plot(t, 100.0 * rec.arrays("lateral_error"), color=colour, label=rec.name)
        head.plot(t, np.degrees(rec.arrays("heading_error")), color=colour, label=rec.name)
        speed.plot(t, rec.arrays("forward_speed"), color=colour, label=f"{rec.name} (encoders)")
        w = rec.arrays("wheel_speed_cmd")
        wheels.plot(t, w[:, 0], color=colour, label=f"{rec.name} left")
        wheels.plot(t, w[:, 1], "--", color=colour, label=f"{rec.name} right")
        err.semilogy(t, np.maximum(rec.arrays("error_px"), 1e-3), color=colour, label=rec.name)
    if records:
        rec = records[0]
        point, direction = rec.line
        xs = np.array([min(r.arrays("pose")[:, 0].min() for r in records) - 0.2,
                       max(r.arrays("pose")[:, 0].max() for r in records) + 0.2])
        line_y = point[1] + (xs - point[0]) * direction[1] / direction[0]
        top.plot(xs, line_y, "k-", lw=3, alpha=0.3, label="floor line")
        if rec.follow_offset:
            top.plot(xs, line_y - rec.follow_offset, "k--", lw=1, label="desired path")
        speed.axhline(rec.speed_set, color="k", ls=":", label="set speed v*")
        for s in (-1, 1):
            wheels.axhline(s * rec.wheel_speed_max, color="tab:red", ls=":",
                           label="wheel speed limit" if s > 0 else None)
    top.set(title="path from above (start: dot; y stretched)", xlabel="x [m]", ylabel="y [m]")
    lat.set(title="lateral error to the desired path", xlabel="t [s]", ylabel="[cm]")
    head.set(title="heading error to the line", xlabel="t [s]", ylabel="[deg]")
    speed.set(title="forward speed", xlabel="t [s]", ylabel="v [m/s]")
    wheels.set(title="commanded wheel speeds", xlabel="t [s]", ylabel="[rad/s]")
    err.set(title="line's pixel error at the kept rows", xlabel="t [s]", ylabel="max |u - u*| [px]")
    for ax in axes.flat:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _default(cls, name: str):
    """The default of the dataclass field ``name`` of ``cls``."""
    return next(f.default for f in dataclasses.fields(cls) if f.name == name)


_MOBILE_FIELDS = {f.name for f in dataclasses.fields(MobileScenario)} - {f.name for f in dataclasses.fields(Scenario)}

MOBILE_LINE_FOLLOWING = register_scenario(MobileScenario(
    name=NAME,
    description="Differential-drive base with a pan camera following a floor line (Chaumette 2014, fig. 4): "
    "vision on the rotation (the line's rho, theta), the odometry's constant forward speed 0.3 m/s as the "
    "secondary task; the redundancy law of eqs. 9-10 vs the QP law with the wheel-speed and field-of-view "
    "limits. Start 0.3 m left of the line, turned 0.3 rad towards it.",
    scene=SceneConfig(NAME, "mobile_base", control_rate=25.0),
    target=TargetConfig("floor_line", body="floor_line"),
    controller=ControllerConfig(Line, gain=1.0),
    q_start=(0.0, -0.3, 0.0),
    steps=375,
    threshold_px=3.0,
))
"""The registered scenario (geometric and image modes: ``qpservo demo --scenario mobile_line_following``)."""


MOBILE_WALL_FOLLOWING = register_scenario(dataclasses.replace(
    MOBILE_LINE_FOLLOWING,
    name="mobile_wall_following",
    description="The base follows the line at the foot of the left wall 0.3 m from it, its pan camera turned "
    "0.6 rad towards the wall (the desired line taught by showing); start 0.4 m from the line, turned "
    "0.3 rad towards the wall, pan 0.4 rad: the redundancy law of eqs. 9-10 vs the QP law.",
    scene=SceneConfig("mobile_wall_line", "mobile_base", control_rate=25.0),
    target=TargetConfig("floor_line", body="wall_line"),
    start_xy=(0.0, -0.1),
    q_start=(0.0, 0.3, 0.4),
    follow_offset=0.3,
    desired_pan=0.6,
))
"""The wall-foot line followed at an offset (``qpservo demo --scenario mobile_wall_following``)."""
