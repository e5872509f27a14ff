r"""The configuration of one simulated trial: small frozen objects a sweep can vary.

A trial is the pure function ``run_trial(config, seed) -> (Record, Metrics)`` of
:mod:`.scenarios`; its ``config`` is a :class:`~.scenarios.Scenario`, which composes

- :class:`SceneConfig`: the MuJoCo scene, the robot, its camera, the servo rate [Hz] and how q
  moves (``integration``: ``"physics"``, the MuJoCo actuators track the command; ``"kinematic"``,
  :math:`q_{k+1} = q_k + \Delta t\,\dot q_{cmd,k}` with no physics, no joint stops and no dynamics),
- :class:`TargetConfig`: the target kind, its desired pose and a scripted motion,
- :class:`SensorConfig`: the measurement mode and every defect between the world and the law (pixel
  noise, latency, dropped frames, depth, intrinsics and hand-eye errors),
- :class:`ControllerConfig`: the law and its task, gains, margins and damping.

Every object is frozen and checks its values on construction (a :class:`~qpservo.errors.QpServoError`
subclass naming the bad value), and holds only picklable values (tuples, numbers, names, classes,
the motion objects below), so a configuration travels to a process pool or a Dask worker as it is.
Poses are stored as nested tuples (4 x 4) and read back with :func:`matrix`.
"""

from __future__ import annotations

import inspect
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np

from .._validation import as_finite, as_pose, flag, positive_number
from ..errors import InvalidValueError, UnknownOptionError
from ..laws.qp import MAX_DT
from ..spatial import pose_from_theta_u
from ..task import INTERACTION_KINDS
from .measurement import MODES, TARGET_KINDS
from .tasks import DEPTH_SOURCES, TaskBuilder

LAWS = ("classic", "qp", "redundancy")
"""``classic``: Chaumette 2014 eq. 8; ``redundancy``: the classic law with ViSP's joint-limit avoidance
as the secondary task (eqs. 9-10); ``qp``: :class:`~qpservo.laws.qp.QPLaw` with hard limits."""
INTEGRATIONS = ("physics", "kinematic")
"""How q moves: MuJoCo physics with the actuators, or integrated from the command (no physics)."""
KINDS = (*TARGET_KINDS, "floor_line")
"""Target kinds: the measured ones (:data:`~.measurement.TARGET_KINDS`) and the mobile base's floor
line (:mod:`.scenarios_mobile`, its own loop)."""
EXTERNAL_VIEW = ("lookat", "distance", "azimuth", "elevation")
"""Settings of the video's external view (:meth:`~.scene.Scene.render_external`)."""
#: the controller settings only the QP law applies (the classic and redundancy laws have no limits to
#: tighten or predict): refused with another law rather than ignored
QP_ONLY = ("uncertainty", "compensate_latency")
#: the task builder's options that come from the sensor (run_trial passes them), not task_options
_SENSOR_OPTIONS = ("depth", "depth_scale", "true_camera")


def pose_tuple(name: str, M) -> tuple | None:
    """A (4, 4) homogeneous transform as nested tuples (``None`` stays ``None``); checked by
    :func:`qpservo._validation.as_pose`."""
    if M is None:
        return None
    return tuple(tuple(float(x) for x in row) for row in as_pose(name, M))


def matrix(pose: tuple | None) -> np.ndarray | None:
    """A stored pose as a (4, 4) array (``None`` stays ``None``)."""
    return None if pose is None else np.array(pose, dtype=float)


def vector(name: str, value, size: int | None = None) -> tuple:
    """A finite vector (``size`` entries when given) as a tuple of floats."""
    arr = np.atleast_1d(as_finite(name, value))
    if arr.ndim != 1 or (size is not None and arr.shape[0] != size):
        raise InvalidValueError(f"{name} must have {size or 'N'} finite entries, got {value!r}")
    return tuple(float(x) for x in arr)


def _option(what: str, value, valid) -> None:
    if not isinstance(value, str) or value not in valid:
        raise UnknownOptionError(what, value, valid)


def _switch(owner, name: str) -> None:
    """The field ``name`` of ``owner`` must be True or False (numpy's too), stored as a bool: a string
    such as ``"False"`` (which ``bool()`` reads as True) or a 0/1 is refused."""
    object.__setattr__(owner, name, flag(name, getattr(owner, name)))


@lru_cache(maxsize=64)
def _physics_timestep(scene: str) -> float:
    """The physics timestep [s] of a scene (name or path), read from its MJCF without compiling."""
    from ._mujoco import mujoco
    from .scene import scene_path

    return float(mujoco.MjSpec.from_file(str(scene_path(scene))).option.timestep)


@lru_cache(maxsize=64)
def _image_size(scene: str, camera_name: str) -> tuple[int, int]:
    """(width, height) [px] of a scene's camera, as the trials read it."""
    from .scene import Scene

    s = Scene(scene)
    try:
        cam = s.camera_intrinsics(camera_name)
    finally:
        s.close()
    return cam.width, cam.height


@lru_cache(maxsize=16)
def _joint_ranges(robot: str) -> tuple[tuple[str, float, float], ...]:
    """(joint name, lower, upper) [rad or m] of each limited joint of a robot model."""
    from .. import models
    from ._mujoco import mujoco

    m = mujoco.MjModel.from_xml_path(str(models.path(robot)))
    return tuple((mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_JOINT, j) or f"#{j}", float(m.jnt_range[j, 0]),
                  float(m.jnt_range[j, 1])) for j in range(m.njnt) if m.jnt_limited[j])


# -- target motions ----------------------------------------------------------------------------


@dataclass(frozen=True)
class Lissajous:
    """Target motion in the world's vertical (y, z) plane: ``y += a sin(w t)``, ``z += a/2 sin(2 w t)``
    (amplitude ``a`` [m], period ``2 pi / w`` [s]): the pan-tilt's moving target."""

    amplitude: float = 0.25
    period: float = 4.0

    def __post_init__(self):
        positive_number("Lissajous amplitude [m]", self.amplitude, allow_zero=True)
        positive_number("Lissajous period [s]", self.period)

    def __call__(self, t: float, wMo0: np.ndarray) -> np.ndarray:
        w = 2.0 * np.pi / self.period
        M = np.array(wMo0, dtype=float)
        M[1, 3] += self.amplitude * np.sin(w * t)
        M[2, 3] += 0.5 * self.amplitude * np.sin(2.0 * w * t)
        return M


@dataclass(frozen=True)
class Drift:
    """Target moving at a constant world ``velocity`` (3,) [m/s] from ``start`` for ``duration`` [s],
    then still: a motion the law is not told about."""

    velocity: tuple = (0.0, 0.05, 0.0)
    duration: float = 2.0
    start: float = 0.0

    def __post_init__(self):
        object.__setattr__(self, "velocity", vector("Drift velocity [m/s]", self.velocity, 3))
        positive_number("Drift duration [s]", self.duration, allow_zero=True)
        positive_number("Drift start [s]", self.start, allow_zero=True)

    def __call__(self, t: float, wMo0: np.ndarray) -> np.ndarray:
        M = np.array(wMo0, dtype=float)
        M[:3, 3] += np.asarray(self.velocity) * min(max(t - self.start, 0.0), self.duration)
        return M


# -- the four configuration objects ------------------------------------------------------------


@dataclass(frozen=True)
class SceneConfig:
    """Scene and robot.

    Attributes:
        scene: scene name (models/scenes/) or path; robot: model name of :func:`qpservo.models.path`.
        camera_name: the camera in the scene; eye_to_hand: the camera is fixed (not on the robot).
        control_rate: servo (camera) rate [Hz]; the physics timestep must divide its period.
        integration: ``"physics"`` (MuJoCo actuators) or ``"kinematic"`` (q integrated from the
            command, no physics: see the module docstring).
        occluders: names of the scene's sphere / capsule / cylinder geoms that can hide the target
            (the QP law keeps the tracked points clear of them); occluder_bodies: bodies whose round
            geoms all count (a robot's links).
        external_view: MuJoCo free-camera settings of the video's external view.
    """

    scene: str
    robot: str
    camera_name: str = "camera"
    eye_to_hand: bool = False
    control_rate: float = 50.0
    integration: str = "physics"
    occluders: tuple = ()
    occluder_bodies: tuple = ()
    external_view: dict = field(default_factory=dict)

    def __post_init__(self):
        if positive_number("control_rate [Hz]", self.control_rate) * MAX_DT <= 1.0:
            raise InvalidValueError(f"control_rate [Hz] must be above {1.0 / MAX_DT:g} Hz (the QP law's period "
                                    f"dt = 1/control_rate is under {MAX_DT:g} s), got {self.control_rate!r}")
        _option("integration", self.integration, INTEGRATIONS)
        _switch(self, "eye_to_hand")
        object.__setattr__(self, "occluders", tuple(self.occluders))
        object.__setattr__(self, "occluder_bodies", tuple(self.occluder_bodies))
        if not isinstance(self.external_view, dict) or not set(self.external_view) <= set(EXTERNAL_VIEW):
            raise InvalidValueError(f"external_view takes the settings {', '.join(EXTERNAL_VIEW)}, got "
                                    f"{self.external_view!r}")
        # the servo runs every n physics steps: the period must be a whole number of them
        dt = _physics_timestep(self.scene)
        n = round(1.0 / (self.control_rate * dt))
        if n < 1 or abs(n * dt * self.control_rate - 1.0) > 1e-6:
            raise InvalidValueError(
                f"control_rate {self.control_rate:g} Hz: its period 1/{self.control_rate:g} s is not a multiple of "
                f"the physics timestep {dt:g} s of scene {self.scene!r} (e.g. {1.0 / (max(n, 1) * dt):g} Hz)")


@dataclass(frozen=True)
class TargetConfig:
    """Target and its motion.

    Attributes:
        kind: target kind (:data:`~.measurement.TARGET_KINDS`); body: its body in the scene.
        cdMo: desired target pose in the desired camera (4, 4) (eye-in-hand), or ``None`` to use
            ``q_desired`` (eye-to-hand: the desired flange pose seen by the fixed camera).
        q_desired: desired configuration as an offset from home (n,) [rad] (``None``: home).
        motion: scripted world motion ``motion(t, wMo0) -> wMo`` of the target (:class:`Lissajous`,
            :class:`Drift`) or ``None`` (static); the law only sees it through its measurements.
    """

    kind: str
    body: str = "target"
    cdMo: tuple | None = None
    q_desired: tuple | None = None
    motion: object = None

    def __post_init__(self):
        _option("target kind", self.kind, KINDS)
        object.__setattr__(self, "cdMo", pose_tuple("cdMo", self.cdMo))
        if self.q_desired is not None:
            object.__setattr__(self, "q_desired", vector("q_desired [rad]", self.q_desired))
        if self.motion is not None and not callable(self.motion):
            raise InvalidValueError(f"target motion must be callable (t, wMo0) -> wMo, got {self.motion!r}")


@dataclass(frozen=True)
class SensorConfig:
    """The measurement and its faults (what separates the world from what the law believes).

    Attributes:
        mode: ``"geometric"`` (true projection) or ``"image"`` (rendered image + OpenCV).
        noise_px: standard deviation of Gaussian pixel noise [px]; latency_frames: the law gets the
            frame of this many frames ago; drop_rate: probability in [0, 1) that a frame is lost.
        depth: the depths the task uses: ``"true"`` (times ``depth_scale``) or ``"desired"`` (Z* for Z).
        depth_scale: multiplicative depth error [-] (1: exact).
        focal_scale: the law's focal lengths are the true ones times this [-]; principal_point_offset:
            the law's (u0, v0) minus the true one (2,) [px].
        hand_eye_error: pose (4, 4) of the camera frame the law believes in, in the true camera frame
            (eye-in-hand), or ``None``.
    """

    mode: str = "geometric"
    noise_px: float = 0.0
    latency_frames: int = 0
    drop_rate: float = 0.0
    depth: str = "true"
    depth_scale: float = 1.0
    focal_scale: float = 1.0
    principal_point_offset: tuple = (0.0, 0.0)
    hand_eye_error: tuple | None = None

    def __post_init__(self):
        _option("measurement mode", self.mode, MODES)
        _option("depth source", self.depth, DEPTH_SOURCES)
        positive_number("noise_px [px]", self.noise_px, allow_zero=True)
        if isinstance(self.latency_frames, bool) or int(self.latency_frames) != self.latency_frames \
                or self.latency_frames < 0:
            raise InvalidValueError(f"latency_frames must be an integer >= 0, got {self.latency_frames!r}")
        object.__setattr__(self, "latency_frames", int(self.latency_frames))
        if isinstance(self.drop_rate, (bool, np.bool_)) or not isinstance(self.drop_rate, (int, float, np.integer, np.floating)) \
                or not 0.0 <= self.drop_rate < 1.0:
            raise InvalidValueError(f"drop_rate must be in [0, 1), got {self.drop_rate!r}")
        object.__setattr__(self, "drop_rate", float(self.drop_rate))
        positive_number("depth_scale [-]", self.depth_scale)
        positive_number("focal_scale [-]", self.focal_scale)
        object.__setattr__(self, "principal_point_offset",
                           vector("principal_point_offset [px]", self.principal_point_offset, 2))
        object.__setattr__(self, "hand_eye_error", pose_tuple("hand_eye_error", self.hand_eye_error))

    @staticmethod
    def hand_eye(t=(0.0, 0.0, 0.0), theta_u=(0.0, 0.0, 0.0)) -> tuple:
        """A hand-eye error pose from a translation (3,) [m] and a rotation vector (3,) [rad]."""
        return pose_tuple("hand_eye_error", pose_from_theta_u(t, theta_u))


@dataclass(frozen=True)
class ControllerConfig:
    r"""The control law and its settings.

    Attributes:
        task: task builder class of :mod:`.tasks` (the features); task_options: its keyword options
            (checked against its constructor; the depth options are the sensor's).
        law: one of :data:`LAWS`; solver: QP backend name (``qp`` law; one of
            :func:`~qpservo.qp.solvers.valid_solver_names`).
        gain: :math:`\lambda` [1/s] or an :class:`~qpservo.laws.gain.AdaptiveGain`.
        joint_margin: the QP keeps joints this far [rad] inside the model's limits.
        fov_margin: the QP keeps points this far [px] inside the image; fov_gain: its damper gain.
        occlusion_margin: distance [px] the QP keeps the points from the occluders' images.
        damping: :math:`\mu` of the QP's :math:`\tfrac12\mu\|\dot q\|^2` (damped least squares, Nakamura &
            Hanafusa 1986): along a direction of :math:`J_s` of singular value :math:`\sigma` the command
            is at most :math:`\lambda |u^T e| / (2\sqrt{\mu})` [rad/s].
        posture_weight: the QP law adds a posture (joint-centering) objective of this weight, at a
            strictly lower priority than the visual task (0: none).
        feedforward: compensate the estimated target motion (ViSP's
            :math:`\widehat{\partial e/\partial t}`).
        uncertainty: the bounds of the law's measurement errors its limits should allow for
            (``None``: none); compensate_latency: the limits predict over the measurement latency.
            Both are passed to where the QP's limits are built
            (:func:`~.scenarios.qp_limits`); with another law they are refused (:data:`QP_ONLY`).
            feedforward and compensate_latency are True or False (a string is refused).
        jacobian: where the law's task Jacobian comes from: ``None``, the analytic :math:`L J_c` of the
            task; or an estimator configuration whose ``wrap(controller, setup)`` returns the controller
            servoing with its estimate (e.g. :class:`~.scenarios_broyden.Broyden`).
    """

    task: type
    task_options: dict = field(default_factory=dict)
    law: str = "qp"
    solver: str = "daqp"
    gain: object = 0.5
    joint_margin: float = 0.01
    fov_margin: float = 20.0
    fov_gain: float = 0.5
    occlusion_margin: float = 10.0
    damping: float = 1e-6
    posture_weight: float = 0.0
    feedforward: bool = False
    uncertainty: object = None
    compensate_latency: bool = False
    jacobian: object = None

    def __post_init__(self):
        _option("law", self.law, LAWS)
        if self.jacobian is not None and not callable(getattr(self.jacobian, "wrap", None)):
            raise InvalidValueError(f"jacobian must be None or have wrap(controller, setup), got {self.jacobian!r}")
        if not isinstance(self.task, type):
            raise InvalidValueError(f"task must be a task builder class of qpservo.sim.tasks, got {self.task!r}")
        if isinstance(self.gain, (int, float)):
            positive_number("gain [1/s]", self.gain)
        elif not hasattr(self.gain, "value"):
            raise InvalidValueError(f"gain must be a number [1/s] or an AdaptiveGain, got {self.gain!r}")
        positive_number("joint_margin [rad]", self.joint_margin, allow_zero=True)
        positive_number("fov_margin [px]", self.fov_margin, allow_zero=True)
        positive_number("fov_gain [-]", self.fov_gain)
        if self.fov_gain > 1.0:
            raise InvalidValueError(f"fov_gain must be in (0, 1], got {self.fov_gain!r}")
        positive_number("occlusion_margin [px]", self.occlusion_margin, allow_zero=True)
        positive_number("damping [-]", self.damping, allow_zero=True)
        positive_number("posture_weight [-]", self.posture_weight, allow_zero=True)
        _switch(self, "feedforward")
        _switch(self, "compensate_latency")
        from ..qp.solvers import valid_solver_names

        _option("QP solver", self.solver, valid_solver_names())
        if self.law != "qp":  # settings of the QP's limits: another law would run as if they were unset
            given = [name for name, is_set in (("uncertainty", self.uncertainty is not None),
                                                ("compensate_latency", self.compensate_latency)) if is_set]
            if given:
                raise InvalidValueError(f"{' and '.join(given)} {'apply' if len(given) > 1 else 'applies'} to the "
                                        f"QP law only (its limits); law="
                                        f"{self.law!r} would run as if unset: use law='qp' or leave them unset")
        if not isinstance(self.task_options, dict):
            raise InvalidValueError(f"task_options must be a dict of the task builder's options, got "
                                    f"{self.task_options!r}")
        if issubclass(self.task, TaskBuilder):
            self._check_task_options()

    def _check_task_options(self) -> None:
        """The task builder's keyword options: names its constructor takes (the depth ones come from the
        sensor), and a valid interaction matrix kind."""
        opts = self.task_options
        sensor_set = [k for k in opts if k in _SENSOR_OPTIONS]
        if sensor_set:
            raise InvalidValueError(f"task_options {sensor_set} are set through the sensor (SensorConfig.depth, "
                                    "depth_scale; the true camera is the scene's), not task_options")
        accepted = [n for n, p in inspect.signature(self.task).parameters.items()
                    if n not in ("camera", *_SENSOR_OPTIONS) and p.kind is not inspect.Parameter.VAR_KEYWORD]
        unknown = [k for k in opts if k not in accepted]
        if unknown:
            raise UnknownOptionError(f"option of task builder {self.task.__name__}", unknown[0], accepted)
        if "interaction" in opts:
            _option("interaction matrix kind", opts["interaction"], INTERACTION_KINDS)


def check_parts(scene: SceneConfig, target: TargetConfig, sensor: SensorConfig, controller: ControllerConfig) -> None:
    """The checks that need two parts of a configuration (each part checks its own values when built):

    - the task builder applies the sensor's depth source and scale
      (:meth:`~.tasks.TaskBuilder.check_depth`);
    - ``joint_margin`` leaves room inside every limited joint's range of the robot model (at most half
      its width);
    - ``fov_margin`` leaves room inside the scene camera's image (less than half its smaller side, as
      :class:`~qpservo.qp.limits.field_of_view.FieldOfViewLimit` requires).

    Raises :class:`~qpservo.errors.InvalidValueError` naming the setting and what it allows.
    """
    task = controller.task
    if isinstance(task, type) and issubclass(task, TaskBuilder):
        task.check_depth(sensor.depth, sensor.depth_scale)
    m = controller.joint_margin
    for name, lower, upper in _joint_ranges(scene.robot):
        if 2.0 * m >= upper - lower:
            raise InvalidValueError(
                f"joint_margin {m:g} [rad] leaves no room inside joint {name!r} of robot {scene.robot!r} "
                f"(range [{lower:g}, {upper:g}]): it must be less than half the robot's smallest joint range, "
                f"{0.5 * min(u - lo for _, lo, u in _joint_ranges(scene.robot)):g}")
    if target.kind in TARGET_KINDS:  # an image target of the scene's camera
        width, height = _image_size(scene.scene, scene.camera_name)
        limit = 0.5 * min(width, height) - 0.5
        if controller.fov_margin >= limit:
            raise InvalidValueError(
                f"fov_margin {controller.fov_margin:g} [px] leaves no room inside the {width} x {height} image of "
                f"camera {scene.camera_name!r}: it must be in [0, {limit:g})")
