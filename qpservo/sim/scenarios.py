r"""Named scenarios and the one runner: :func:`run_trial` wires scene, measurement, task builder, law
and loop together for one configuration (:class:`Scenario`) and one seed.

A :class:`Scenario` composes the small frozen configuration objects of :mod:`.config` (scene and
robot, target and its motion, sensor and its faults, controller) with the start, the number of steps
and the convergence threshold; a trial is the pure function ``run_trial(config, seed) -> (Record,
Metrics)``, so a sweep is a list of ``(config, seed)`` pairs (:func:`qpservo.sim.sweep.run_trials`
runs them on any executor). :meth:`Scenario.replace` changes any field by its name, wherever it lives
(``sc.replace(law="classic", noise_px=2.0, steps=50)``).

Every eye-in-hand scenario is built the same way: the desired camera pose is the robot's camera at
``q_desired`` (home unless stated), the target is placed at ``cdMo`` in front of it, and the servo
starts from ``q_start``. Gains are in [1/s]; the camera runs at ``control_rate`` [Hz] and the physics
at the model's timestep (2 ms). :data:`SCENARIOS` holds the named ones; other modules add theirs with
:func:`register_scenario`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from functools import partial

import numpy as np

from .. import models
from .._validation import positive_number, whole_number
from ..camera import PinholeCamera
from ..errors import InvalidValueError, UnknownOptionError
from ..laws.classic import ClassicLaw
from ..laws.gain import AdaptiveGain
from ..laws.qp import QPLaw
from ..qp.limits.field_of_view import FieldOfViewLimit
from ..qp.limits.joint_position import JointPositionLimit
from ..qp.limits.joint_velocity import JointVelocityLimit
from ..qp.limits.occlusion import OcclusionLimit
from ..qp.objectives.posture import PostureObjective
from ..robot import Robot
from ..spatial import inverse, pose_from_theta_u
from . import tasks
from .config import (
    LAWS,
    ControllerConfig,
    Lissajous,
    SceneConfig,
    SensorConfig,
    TargetConfig,
    check_parts,
    matrix,
    vector,
)
from .controllers import ClassicController, HandEyeError, QPController
from .loop import Record, run_servo
from .measurement import GeometricMeasurement, Sensor, make_measurement
from .metrics import Metrics, compute_metrics
from .scene import Scene

__all__ = ["LAWS", "SCENARIOS", "Scenario", "Setup", "law_fMc", "make_controller", "prepare", "qp_limits",
           "register_scenario", "run_runs", "run_scenario", "run_trial", "scenario", "trial_metrics"]

_PARTS = {"scene": SceneConfig, "target": TargetConfig, "sensor": SensorConfig, "controller": ControllerConfig}


@dataclass(frozen=True)
class Scenario:
    """Everything that defines one closed-loop trial (with a seed).

    Attributes:
        name, description: identification.
        scene: :class:`~.config.SceneConfig` (scene, robot, camera, rate, integration, occluders).
        target: :class:`~.config.TargetConfig` (kind, desired pose, motion).
        controller: :class:`~.config.ControllerConfig` (law, task, gains, margins, damping).
        q_start: start configuration as an offset from home (n,) [rad].
        sensor: :class:`~.config.SensorConfig` (measurement mode and faults).
        steps: control steps.
        threshold_px: convergence threshold [px]; threshold_feature: on |s - s*| instead, when set
            (features that leave a motion unobservable, e.g. a disc's turn about its axis).
    """

    name: str
    description: str
    scene: SceneConfig
    target: TargetConfig
    controller: ControllerConfig
    q_start: tuple
    sensor: SensorConfig = field(default_factory=SensorConfig)
    steps: int = 400
    threshold_px: float = 1.0
    threshold_feature: float | None = None

    def __post_init__(self):
        for part, cls in _PARTS.items():
            if not isinstance(getattr(self, part), cls):
                raise InvalidValueError(f"Scenario.{part} must be a {cls.__name__}, got {getattr(self, part)!r}")
        object.__setattr__(self, "q_start", vector("q_start [rad]", self.q_start))
        check_parts(self.scene, self.target, self.sensor, self.controller)  # what needs two parts
        if isinstance(self.steps, bool) or int(self.steps) != self.steps or self.steps < 1:
            raise InvalidValueError(f"steps must be an integer >= 1, got {self.steps!r}")
        object.__setattr__(self, "steps", int(self.steps))
        positive_number("threshold_px [px]", self.threshold_px)
        if self.threshold_feature is not None:
            positive_number("threshold_feature", self.threshold_feature)

    def replace(self, **changes) -> Scenario:
        """A copy with fields changed by name, wherever they live: this object's own fields or those of
        its scene, target, sensor or controller (``scene=`` a string is the scene name, a
        :class:`~.config.SceneConfig` the whole part). Unknown names raise :class:`UnknownOptionError`."""
        own, parts = {}, {part: {} for part in _PARTS}
        for key, value in changes.items():
            if key in _PARTS and isinstance(value, _PARTS[key]):
                own[key] = value
            elif key in _ROUTES:
                parts[_ROUTES[key]][key] = value
            elif key in _OWN:
                own[key] = value
            else:
                raise UnknownOptionError("scenario field", key, sorted(_OWN | set(_ROUTES)))
        for part, values in parts.items():
            if values:
                own[part] = replace(own.get(part, getattr(self, part)), **values)
        return replace(self, **own)

    # shorthands of the parts' most read fields
    @property
    def kind(self) -> str:
        return self.target.kind

    @property
    def target_body(self) -> str:
        return self.target.body

    @property
    def camera_name(self) -> str:
        return self.scene.camera_name

    @property
    def control_rate(self) -> float:
        return self.scene.control_rate

    @property
    def eye_to_hand(self) -> bool:
        return self.scene.eye_to_hand

    @property
    def external_view(self) -> dict:
        return self.scene.external_view

    @property
    def builder(self) -> type:
        return self.controller.task

    @property
    def builder_options(self) -> dict:
        return self.controller.task_options

    @property
    def fov_margin(self) -> float:
        return self.controller.fov_margin

    @property
    def law(self) -> str:
        return self.controller.law

    @property
    def mode(self) -> str:
        return self.sensor.mode


_OWN = {f.name for f in fields(Scenario)}
_ROUTES = {f.name: part for part, cls in _PARTS.items() for f in fields(cls)}


def _facing(distance: float, theta_u=(0.0, 0.0, 0.0), t=(0.0, 0.0)) -> np.ndarray:
    """cdMo: target ``distance`` [m] in front of the desired camera, its visible (-z) face towards it."""
    return pose_from_theta_u([t[0], t[1], distance], theta_u)


#: q_start of the PBVS and 2-1/2D scenarios: home + this [rad] (solved by inverse kinematics for the
#: start camera pose described above ``panda_pbvs``).
_PBVS_START = (0.581, 1.005, -0.351, 1.164, -0.057, -0.649, -2.319)

# panda_ibvs: the camera retreat of the 132 deg rotation stretches the arm to its elbow singularity
# (joint 4 at -0.47 rad, 0.87 of its range, where the wrist centre is farthest from the shoulder; the
# smallest singular value of J_c falls from 0.07 to 8e-4). The task still asks lambda |u^T e| = 0.078 /s
# along that direction, so with the law's default mu = 1e-6 the least-squares step asks 6 to 27 rad/s of
# joint 4 (up to 12 times v_max): the velocity box clips it to +-2.175 rad/s, the 0.087 rad step crosses
# the singularity, the sign flips, and joint 4 chatters bang-bang for 17 steps (t = 0.96 to 1.60 s; no
# other limit is active then: FoV margin 130-140 px, joint 4 0.37 rad from its limit). mu = 3e-4 bounds
# that step by 0.078 / (2 sqrt(mu)) = 2.25 rad/s, about v_max (1.9 rad/s on the same states): the elbow
# slows down smoothly instead (command total variation 270 -> 16 rad/s, largest step-to-step jump
# 4.35 -> 0.24 rad/s, convergence 6.64 -> 6.68 s). In image mode mu from 2e-4 to 1e-3 works (converged,
# no frame lost); the larger mu, the slower the arm's stretch and the longer the shoulder hides a target
# point near t = 1.2 s (2 steps at 2e-4, 7 at 1e-3; without self-occlusion rows: panda_self_occlusion
# adds them).
#: panda_ibvs (comment above); panda_self_occlusion is it with the arm's links as occluders
_PANDA_IBVS = Scenario(
    name="panda_ibvs",
    description="Panda eye-in-hand 4-point IBVS, start rotated 132 deg about the optical axis "
    "(joint 7 offset -2.3 rad): the classic law's camera retreat stretches the arm and "
    "saturates joints until the points leave the image; the QP keeps them in view.",
    scene=SceneConfig("panda_four_points", "panda", control_rate=25.0,
                      external_view=dict(lookat=(0.35, 0.0, 0.35), distance=1.8, azimuth=150.0, elevation=-20.0)),
    target=TargetConfig("four_points", cdMo=_facing(0.5)),
    controller=ControllerConfig(tasks.PointsTask, gain=AdaptiveGain(2.0, 0.5, 30.0), damping=3e-4),
    q_start=(0, 0, 0, 0, 0, 0, -2.3),
    steps=200,
)


#: panda_pbvs (start: see the comment above its entry in SCENARIOS); panda_2half is it with the 2-1/2D task
_PANDA_PBVS = Scenario(
    name="panda_pbvs",
    description="Panda PBVS (cdMc translation + theta-u) on the ArUco marker pose (solvePnP in image "
    "mode), start rotated 145 deg with the marker off-centre: the classic law drives the marker out "
    "of the image, the QP law with the field-of-view limit on its corners keeps it in view.",
    scene=SceneConfig("panda_aruco", "panda"),
    target=TargetConfig("aruco", cdMo=_facing(0.45)),
    # the start saturates joint 4 at v_max towards the image border; with the damper gain 0.5 the
    # corners' bound halves the remaining distance every step and the command drops 0.84 rad/s in one
    # step at t = 0.06 s; gain 0.2 spreads it (largest jump 0.25 rad/s, same convergence at 6.5 s)
    controller=ControllerConfig(tasks.PoseTask, gain=1.0, fov_gain=0.2),
    q_start=_PBVS_START,
    steps=400,
)

#: eye_to_hand; eye_to_hand_self_occlusion is it seen from the arm's side
_EYE_TO_HAND = Scenario(
    name="eye_to_hand",
    description="Fixed camera steering the four discs on the Panda's flange to their image at home.",
    scene=SceneConfig(str(models.path("panda_eye_to_hand")), "panda", camera_name="fixed_camera",
                      eye_to_hand=True),
    target=TargetConfig("ee_markers", body="flange", q_desired=(0, 0, 0, 0, 0, 0, 0)),
    controller=ControllerConfig(tasks.PointsTask, task_options=dict(kind="ee_markers"), gain=1.0),
    q_start=(0.25, 0.15, -0.2, 0.2, 0.2, -0.2, 0.4),
    steps=300,
)


SCENARIOS: dict[str, Scenario] = {}
"""Name -> :class:`Scenario`; extend it with :func:`register_scenario`."""


def register_scenario(sc: Scenario, replace_existing: bool = False) -> Scenario:
    """Add ``sc`` to :data:`SCENARIOS` under ``sc.name`` and return it; a name already taken raises
    :class:`InvalidValueError` unless ``replace_existing``."""
    if not isinstance(sc, Scenario):
        raise InvalidValueError(f"register_scenario takes a Scenario, got {sc!r}")
    if sc.name in SCENARIOS and not replace_existing:
        raise InvalidValueError(f"scenario {sc.name!r} is already registered (replace_existing=True to replace it)")
    SCENARIOS[sc.name] = sc
    return sc


register_scenario(_PANDA_IBVS)
# pan_tilt_tracking: the camera is 0.18 m above the floor. At home (tilt 0.3 rad down) a target 1.2 m
# along the optical axis would be 0.19 m under the floor (the render shows the floor only), so the
# desired and start configurations tilt 0.5 rad up from home, 0.2 rad above the horizontal: the target
# centre is 0.42 m above the floor, its plate 0.15 m above it at the Lissajous curve's lowest point
# (z - 0.125 m), the sky behind the discs.
_PAN_TILT_UP = (0.0, -0.5)
register_scenario(Scenario(
    name="pan_tilt_tracking",
    description="Pan-tilt camera keeping a target moving on a Lissajous curve centred (Chaumette "
    "2014, fig. 1 top); with the controller's feedforward the target motion is compensated.",
    scene=SceneConfig("pan_tilt_four_points", "pan_tilt",
                      external_view=dict(lookat=(0.6, 0.0, 0.3), distance=2.2, azimuth=210.0, elevation=-15.0)),
    target=TargetConfig("four_points", cdMo=_facing(1.2), motion=Lissajous(0.25, 4.0), q_desired=_PAN_TILT_UP),
    controller=ControllerConfig(tasks.PointsTask, gain=2.0),
    q_start=_PAN_TILT_UP,
    steps=300,
))
# PBVS and 2-1/2D start (both scenarios): the camera rotated 145 deg from the desired one
# (theta u = (0, -0.65, -2.45) rad in the desired camera frame: mostly about the optical axis,
# tilted 37 deg about y) and 0.54 m from the marker, which it sees off-centre at (u, v) ~ (158, 318)
# px (x, y = -0.27, 0.13). PBVS on (cd t c, theta u) moves the camera on a straight line and rotates
# it about the fixed axis u: the optical axis sweeps a cone about u and, 0.12 s in, the marker's
# corners leave the image (88 px out at worst, 61 steps out) and, in image mode, the marker is lost.
# The QP law with FieldOfViewLimit on the marker corners keeps them 20 px inside the image and
# converges; 2-1/2D, which servoes the image point of the marker centre, stays in view either way.
register_scenario(_PANDA_PBVS)
register_scenario(_PANDA_PBVS.replace(
    name="panda_2half",
    description="Panda 2-1/2D visual servoing (Malis 1999) on the ArUco marker from the PBVS start: "
    "the image point of the marker centre is servoed, so the marker stays in view with both laws.",
    task=tasks.TwoHalfDTask,
))
# Square target, four edge lines (rho, theta) (ViSP vpFeatureLine), same kind of start as the
# first PBVS scenario: a small offset of every joint.
register_scenario(Scenario(
    name="panda_lines",
    description="Panda servoing the four edge lines (rho, theta) of the square target "
    "(ViSP vpFeatureLine), lines through the measured corners, each on the target plane.",
    scene=SceneConfig("panda_square", "panda"),
    target=TargetConfig("square", cdMo=_facing(0.5)),
    controller=ControllerConfig(tasks.LinesTask, gain=1.0),
    q_start=(0.1, -0.1, 0.1, 0.1, -0.1, 0.1, -0.4),
    steps=300,
))
# panda_occlusion: a start (base turned 0.3 rad, shoulder 0.2, elbow 0.2, flange 0.8) from which
# the classic law converges in 5 s; a 3 cm pole fixed 0.2 m in front of the camera crosses the
# image path of the yellow point about 0.8 s in. The QP law with the pole as an occluder keeps
# every point about its 25 px margin clear of its image (24.8 px at the closest).
register_scenario(Scenario(
    name="panda_occlusion",
    description="Panda 4-point IBVS with a pole between the camera and the target across the "
    "classic law's image path: the classic law's points pass behind it, the QP law's occlusion "
    "limit keeps them in sight.",
    scene=SceneConfig("panda_four_points_pole", "panda", control_rate=25.0, occluders=("pole",),
                      external_view=dict(lookat=(0.35, 0.0, 0.3), distance=1.4, azimuth=150.0, elevation=-25.0)),
    target=TargetConfig("four_points", cdMo=_facing(0.5)),
    # the discs image 18 px wide in radius: a 25 px margin keeps the whole disc in sight
    controller=ControllerConfig(tasks.PointsTask, gain=1.0, damping=3e-4, occlusion_margin=25.0),
    q_start=(0.3, 0.2, 0, 0.2, 0, 0, 0.8),
    steps=200,
))
# panda_ibvs with the robot's own links as occluders: in panda_ibvs the QP law's path brings the
# shoulder (link 2) in front of a target point for 3 steps near t = 1.2 s (in both modes); the
# links' capsules as occluders keep every disc 25 px clear of them.
register_scenario(_PANDA_IBVS.replace(
    name="panda_self_occlusion",
    description="panda_ibvs with the arm's links (0-5) as occluders of the QP law: the shoulder, "
    "which hides a target point on the QP law's path without them, stays clear of the discs.",
    occluder_bodies=tuple(f"panda_link{i}" for i in range(6)),
    occlusion_margin=25.0,
))
register_scenario(_EYE_TO_HAND)
# eye_to_hand_self_occlusion: the fixed camera of panda_eye_to_hand_side, below and in front of the
# flange's home position, 0.50 m away, looks at the marker plate 58 deg off its normal, square to the
# side the hand's own camera housing stands on. The start turns the flange 1.64 rad about its axis (and
# the arm a little), so that the camera looks across the housing, whose image lies between the red and
# the yellow disc; turning it back, the classic law's path sweeps the housing over the red disc, whose
# centre is hidden for 21 steps (0.36-0.76 s; geometric and image mode alike; in image mode the partly
# covered blob's centroid is pulled up to 5.1 px off the disc's projection). The QP law with the housing
# as an occluder (the capsule containing the box) and a 13 px margin (the discs image 9-10 px in radius:
# the whole disc stays clear) keeps every disc in sight (image mode: every centroid within 0.4 px of the
# true projection at every step) and converges in both modes; at the goal the nearest disc centre is
# 18.7 px from the capsule's image (8.5 px more than the disc's image radius; the capsule is larger than
# the box, whose corners lie on its surface: at the start a disc centre is 7.7 px from it, inside the
# margin, and the limit's damper pushes it out).
register_scenario(_EYE_TO_HAND.replace(
    name="eye_to_hand_self_occlusion",
    description="Fixed camera beside the arm: turning the flange back, the classic law's path brings the "
    "hand's own camera housing between the camera and a disc; the QP law's occlusion limit keeps every "
    "disc clear of it.",
    scene=str(models.path("panda_eye_to_hand_side")),
    q_start=(0.04, 0.1, 0.02, 0.12, -0.1, 0.06, -1.64),
    occluders=("camera_housing",),
    occlusion_margin=13.0,
))
register_scenario(Scenario(
    name="ur5e_ellipse",
    description="UR5e servoing the ellipse moments of the disc (ViSP vpFeatureEllipse).",
    scene=SceneConfig("ur5e_disc", "ur5e"),
    target=TargetConfig("disc", cdMo=_facing(0.4)),
    controller=ControllerConfig(tasks.EllipseTask, gain=1.0),
    q_start=(0.05, -0.05, 0.05, 0.05, -0.05, 0.1),
    threshold_feature=1e-3,
    steps=300,
))
# Secondary objective vs redundancy (Chaumette 2014, eqs. 9-10). The desired camera pose is the
# camera at home with joint 7 (the flange roll) at home + 2.2 = 2.985 rad, past its upper limit
# 2.8973: the pose is reachable within the limits only through the arm's self-motion (joints 1,
# 3, 5 turning the camera about its optical axis). The start is home with joint 7 at home + 1.9 = 2.685 rad, 0.21 rad from
# the limit, so the desired image needs 17 deg more rotation about the optical axis in the same
# sense. The minimum-norm classic law puts most of it on joint 7, runs it into its limit (MuJoCo
# stops it there) and stalls 6 px from the goal; the redundancy law (ViSP's joint-limit avoidance,
# large projector) acts from the start (joint 7 is within 10 % of its range from the limit) and
# converges with joint 7 0.11 rad from the limit; the QP law keeps the joint inside its damper and its
# posture (joint-centering) objective, strictly below the visual task, converges 0.21 rad from it.
register_scenario(Scenario(
    name="panda_secondary",
    description="QP law with a posture (joint-centering) objective vs the classic law and the "
    "redundancy law (ViSP's joint-limit avoidance, Chaumette 2014, eqs. 9-10): the desired pose needs "
    "joint 7 past its limit unless the self-motion helps; start 0.21 rad from that limit.",
    scene=SceneConfig("panda_four_points", "panda"),
    target=TargetConfig("four_points", cdMo=_facing(0.5), q_desired=(0, 0, 0, 0, 0, 0, 2.2)),
    controller=ControllerConfig(tasks.PointsTask, gain=1.0, posture_weight=1e-2),
    q_start=(0, 0, 0, 0, 0, 0, 1.9),
    steps=300,
))


def scenario(name: str) -> Scenario:
    """The named scenario (:class:`UnknownOptionError` lists the valid names)."""
    if name not in SCENARIOS:
        raise UnknownOptionError("scenario", name, list(SCENARIOS))
    return SCENARIOS[name]


@dataclass
class Setup:
    """A scenario made concrete.

    Attributes:
        scene, robot: the loaded MuJoCo scene and the controller's robot model; camera: true intrinsics.
        q0: start configuration (n,) [rad]; cdMo: desired target pose in the camera (4, 4) [m].
        wMo: target pose (4, 4) in the world (eye-in-hand) or ``None``; fMc: fixed camera pose (4, 4)
            in the robot base (eye-to-hand) or ``None``.
        truth: geometric measurement of the tracked points; uv_desired: their desired pixels (N, 2) [px].
    """

    scenario: Scenario
    scene: Scene
    robot: Robot
    camera: PinholeCamera
    q0: np.ndarray
    cdMo: np.ndarray
    wMo: np.ndarray | None
    fMc: np.ndarray | None
    truth: GeometricMeasurement
    uv_desired: np.ndarray


def prepare(sc: Scenario) -> Setup:
    """Load the scene and robot, place the target and compute the desired image (what a trial needs
    of ``sc.scene``, ``sc.target`` and ``sc.q_start``; the sensor and controller parts are free to
    differ between trials that share one setup)."""
    scene = Scene(sc.scene.scene)
    robot = Robot.from_mjcf(models.path(sc.scene.robot), camera_frame=None if sc.eye_to_hand else "camera")
    camera = scene.camera_intrinsics(sc.camera_name)
    target = sc.target
    offset = np.zeros(robot.nq) if target.q_desired is None else np.asarray(target.q_desired)
    for what, q in (("q_desired", offset), ("q_start", sc.q_start)):
        if len(q) != robot.nq:
            raise InvalidValueError(f"{what} of scenario {sc.name!r} has {len(q)} joints, robot "
                                    f"{sc.scene.robot!r} has {robot.nq}")
    q_desired = robot.q_home + offset
    q0 = np.clip(robot.q_home + np.asarray(sc.q_start, dtype=float), robot.q_min, robot.q_max)
    wMo = fMc = None
    if sc.eye_to_hand:
        fMc = scene.camera_pose(sc.camera_name)
        cdMo = inverse(fMc) @ robot.frame_pose(q_desired, target.body)
    else:
        if target.cdMo is None:
            raise InvalidValueError(f"eye-in-hand scenario {sc.name!r} needs target.cdMo")
        cdMo = matrix(target.cdMo)
        wMo = robot.fMc(q_desired) @ cdMo
        scene.set_mocap_pose(target.body, wMo)
    scene.data.qpos[:] = 0
    scene.forward()
    truth = GeometricMeasurement(scene, target.kind, camera, sc.camera_name, target.body)
    uv_desired, _, _ = truth.project(cdMo)
    return Setup(sc, scene, robot, camera, q0, cdMo, wMo, fMc, truth, uv_desired)


def law_camera(camera: PinholeCamera, sensor: SensorConfig) -> PinholeCamera:
    """The intrinsics the law believes in: focal lengths times ``focal_scale``, principal point moved
    by ``principal_point_offset`` [px]."""
    du, dv = sensor.principal_point_offset
    s = sensor.focal_scale
    return replace(camera, px=camera.px * s, py=camera.py * s, u0=camera.u0 + du, v0=camera.v0 + dv)


def law_fMc(sc: Scenario, setup: Setup) -> np.ndarray | None:
    """The fixed camera's pose (4, 4) in the robot base that the law believes in (eye-to-hand): the true
    one ``setup.fMc`` times ``sensor.hand_eye_error`` (:meth:`~.controllers.HandEyeError.believed_pose`);
    ``None`` eye-in-hand."""
    if setup.fMc is None:
        return None
    he = matrix(sc.sensor.hand_eye_error)
    return setup.fMc.copy() if he is None else HandEyeError(setup.robot, he).believed_pose(setup.fMc)


def qp_limits(sc: Scenario, setup: Setup, camera: PinholeCamera, dt: float) -> list:
    """The QP law's limits: joint position dampers ``joint_margin`` inside the model's limits, the joint
    velocity box, the field of view ``fov_margin`` [px] inside the image of the law's ``camera``
    (damper gain ``fov_gain``) and, with occluders, the occlusion limit.

    ``sc.controller.uncertainty`` tightens the field-of-view and occlusion rows (the law's
    ``compensate_latency`` is set by :func:`make_controller`).
    """
    ctrl, robot = sc.controller, setup.robot
    limits = [
        JointPositionLimit(robot, q_min=robot.q_min + ctrl.joint_margin, q_max=robot.q_max - ctrl.joint_margin),
        JointVelocityLimit(robot),
        FieldOfViewLimit(camera, margin=ctrl.fov_margin, gain=ctrl.fov_gain, uncertainty=ctrl.uncertainty),
    ]
    if sc.scene.occluders or sc.scene.occluder_bodies:
        occluders = setup.scene.occluders(sc.scene.occluders, sc.scene.occluder_bodies)
        limits.append(OcclusionLimit(camera, occluders, margin=ctrl.occlusion_margin, uncertainty=ctrl.uncertainty))
    return limits


def make_controller(sc: Scenario, setup: Setup, law: str | None = None, solver: str | None = None,
                    dt: float | None = None):
    """The controller of ``sc.controller`` (``law`` / ``solver`` override its own): the classic law,
    the redundancy law (classic + ViSP's joint-limit avoidance) or the QP law with :func:`qp_limits`
    and, with ``posture_weight``, a posture objective at a lower priority. The field of view is the
    law's camera (:func:`law_camera`), as the law cannot know the true one; eye-to-hand, the fixed
    camera's pose is the one the law believes (:func:`law_fMc`: with ``hand_eye_error``, the extrinsics
    error), for its Jacobian and its occlusion rows alike. With ``sc.controller.jacobian`` the controller
    servoes on that estimate of the task Jacobian."""
    ctrl = sc.controller if law is None and solver is None else replace(
        sc.controller, law=law or sc.controller.law, solver=solver or sc.controller.solver)
    if setup.fMc is not None:
        setup = replace(setup, fMc=law_fMc(sc, setup))
    controller = _law_controller(sc, setup, ctrl, dt or 1.0 / sc.control_rate)
    return controller if ctrl.jacobian is None else ctrl.jacobian.wrap(controller, setup)


def _law_controller(sc: Scenario, setup: Setup, ctrl: ControllerConfig, dt: float):
    if ctrl.law in ("classic", "redundancy"):
        return ClassicController(ClassicLaw(gain=ctrl.gain), joint_limit_avoidance=ctrl.law == "redundancy",
                                 fMc=setup.fMc)
    limits = qp_limits(replace(sc, controller=ctrl), setup, law_camera(setup.camera, sc.sensor), dt)
    robot = setup.robot
    objectives = [PostureObjective(robot.q_home, weight=ctrl.posture_weight)] if ctrl.posture_weight else []
    return QPController(QPLaw(gain=ctrl.gain, dt=dt, solver=ctrl.solver, limits=limits, objectives=objectives,
                              damping=ctrl.damping, priorities="strict" if objectives else "weighted",
                              eye_to_hand_fMc=setup.fMc, compensate_latency=ctrl.compensate_latency))


def run_trial(config: Scenario, seed: int = 0, *, setup: Setup | None = None, progress=None,
              video_every: int = 0, name: str | None = None) -> tuple[Record, Metrics]:
    """The one runner: a closed loop of ``config`` whose random defects (pixel noise, dropped frames)
    draw from ``seed``; the same ``(config, seed)`` gives the same record.

    Args:
        config: the :class:`Scenario` (every part of the trial).
        seed: seed of the sensor's random defects.
        setup: a :func:`prepare` of a scenario with the same scene, target and start, to reuse
            (``None``: prepared here and closed at the end).
        progress: optional ``progress(n)`` advanced once per step; video_every: keep a video frame
            every this many steps (0: none).
        name: the record's and metrics' name (default: the law, ``+ff`` with feedforward).
    """
    sc = config
    if not isinstance(sc, Scenario):
        raise InvalidValueError(f"run_trial takes a Scenario, got {sc!r}")
    seed, video_every = whole_number("seed", seed), whole_number("video_every (steps)", video_every)
    own_trial = getattr(sc, "run_own_trial", None)
    if own_trial is not None:  # a scenario with its own loop (scenarios_mobile: a mobile base)
        return own_trial(seed, progress=progress, video_every=video_every, name=name)
    ctrl, sens = sc.controller, sc.sensor
    if sc.eye_to_hand and sc.target.motion is not None:
        raise InvalidValueError(f"scenario {sc.name!r} is eye-to-hand: its target is the robot's flange, "
                                "a scripted target motion does not apply")
    own = setup is None
    setup = setup or prepare(sc)
    try:
        cam = setup.camera
        builder = ctrl.task(law_camera(cam, sens), **ctrl.task_options, depth=sens.depth,
                            depth_scale=sens.depth_scale, true_camera=cam)
        builder.set_desired(setup.cdMo, setup.truth.oP)
        measurement = make_measurement(sens.mode, setup.scene, sc.kind, cam, sc.camera_name, sc.target_body)
        sensor = Sensor(measurement, sens.noise_px, sens.latency_frames, sens.drop_rate, seed,
                        period=1.0 / sc.control_rate)
        controller = make_controller(sc, setup)
        he = matrix(sens.hand_eye_error)
        # eye-in-hand the robot model carries the believed camera frame; eye-to-hand the law's fMc does
        # (make_controller), the robot's own kinematics are true
        ctrl_robot = HandEyeError(setup.robot, he) if he is not None and not sc.eye_to_hand else None
        motion = sc.target.motion
        trajectory = None if motion is None else partial(motion, wMo0=setup.wMo)
        rec = run_servo(
            setup.scene, setup.robot, controller, sensor, builder, setup.q0, sc.steps, sc.control_rate,
            truth=setup.truth, uv_desired=setup.uv_desired, trajectory=trajectory,
            feedforward=ctrl.feedforward, controller_robot=ctrl_robot, video_every=video_every,
            external_view=sc.external_view, progress=progress,
            name=name or (ctrl.law if not ctrl.feedforward else f"{ctrl.law}+ff"),
            occluders=setup.scene.occluders(sc.scene.occluders, sc.scene.occluder_bodies),
            integration=sc.scene.integration,
        )
    finally:
        if own:
            setup.scene.close()
    return rec, compute_metrics(rec, sc.threshold_px, threshold_feature=sc.threshold_feature)


def trial_metrics(config: Scenario, seed: int = 0) -> Metrics:
    """:func:`run_trial`'s metrics only (what a sweep sends back from its workers)."""
    return run_trial(config, seed)[1]


def run_scenario(
    name: str | Scenario = "panda_ibvs",
    law: str | None = None,
    mode: str | None = None,
    solver: str | None = None,
    steps: int | None = None,
    noise_px: float | None = None,
    latency_frames: int | None = None,
    drop_rate: float | None = None,
    depth_scale: float | None = None,
    intrinsics_scale: float | None = None,
    hand_eye_error=None,
    feedforward: bool | None = None,
    video_every: int = 0,
    seed: int = 0,
    progress=None,
    setup: Setup | None = None,
) -> tuple[Record, Metrics]:
    """:func:`run_trial` of a scenario with the fields given set to the arguments; an argument left at
    ``None`` keeps the scenario's own value (its faults, e.g. ``panda_broyden``'s focal error, stay).

    Args:
        name: a scenario name of :data:`SCENARIOS` (or a :class:`Scenario`).
        law: one of :data:`LAWS`; solver: QP backend name (every shipped scenario: ``"qp"``, ``"daqp"``).
        mode: ``"geometric"`` or ``"image"`` measurements (every shipped scenario: geometric).
        steps: override the scenario's number of control steps.
        noise_px, latency_frames, drop_rate, seed: camera defects (:class:`~.measurement.Sensor`).
        depth_scale: depth error of the controller [-]; intrinsics_scale: the controller's
            focal lengths are the true ones times this.
        hand_eye_error: (4, 4) pose of the camera frame the controller believes in, in the true one.
        feedforward: compensate the estimated target motion (moving targets).
        video_every: keep a video frame every this many steps.
    """
    sc = name if isinstance(name, Scenario) else scenario(name)
    given = dict(law=law, solver=solver, mode=mode, steps=steps, noise_px=noise_px, latency_frames=latency_frames,
                 drop_rate=drop_rate, depth_scale=depth_scale, focal_scale=intrinsics_scale,
                 hand_eye_error=hand_eye_error, feedforward=feedforward)
    config = sc.replace(**{k: v for k, v in given.items() if v is not None})
    return run_trial(config, seed, setup=setup, progress=progress, video_every=video_every)


def run_runs(runs, mode: str | None = None, steps: int | None = None, solver: str | None = None,
             progress=None, video_every: int = 0) -> tuple[list[Record], list[Metrics]]:
    """Several runs one after the other, each from its scenario's start, for a side-by-side comparison.

    Args:
        runs: ``(scenario or name, law)`` or ``(scenario or name, law, label)`` tuples; the label names
            the run in the record and the metrics (default: the law).
        mode, steps, solver, progress, video_every: as :func:`run_scenario` (``None`` keeps the
            scenario's own).

    Returns:
        ``(records, metrics)``, one each per run, in order.
    """
    records, metrics = [], []
    for run in runs:
        name, law, *label = run
        sc = name if isinstance(name, Scenario) else scenario(name)
        given = dict(mode=mode, solver=solver, steps=steps)
        config = sc.replace(law=law, **{k: v for k, v in given.items() if v is not None})
        rec, m = run_trial(config, 0, progress=progress, video_every=video_every,
                           name=label[0] if label else None)
        records.append(rec)
        metrics.append(m)
    return records, metrics


# scenarios defined in their own modules register themselves when imported here
from . import scenarios_broyden, scenarios_homography, scenarios_mobile  # noqa: E402, F401
