r"""The MuJoCo closed loop: physics at the model's timestep, the servo at the camera rate.

Each control step k (period :math:`\Delta t = 1/f_{cam}`):

1. place the moving target (scripted trajectory) and read the camera (:class:`~.measurement.Sensor`);
2. build the task from the observation, ask the controller for :math:`\dot q`;
3. send :math:`\dot q` to the actuators (MuJoCo ``<velocity>`` actuators track it through their own
   dynamics; ``<position>`` actuators get the integrated reference) and step the physics
   :math:`\Delta t / \delta t` times; or, with ``integration="kinematic"``, no physics at all:
   :math:`q_{k+1} = q_k + \Delta t\,\dot q_{cmd,k}` (the command after the velocity clip), no joint
   stops (a command past a limit shows as a joint violation), no dynamics, the measured
   :math:`\dot q` is the command;
4. record q, the command, the measured :math:`\dot q`, features, errors, the true image points, the
   constraint margins (field of view [px], joint limits [rad]) and the solver's status and times.

The constraint margins and pixel errors of the record are computed from the true geometry
(:class:`~.measurement.GeometricMeasurement`), whatever the controller measured.
"""

from __future__ import annotations

import inspect
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..camera import PinholeCamera
from ..errors import InvalidValueError, ModelError, UnknownOptionError
from ._mujoco import mujoco
from .config import INTEGRATIONS
from .controllers import Command
from .measurement import GeometricMeasurement, Sensor
from .scene import Scene


@dataclass
class Record:
    """Per control step arrays of a run (first axis: step)."""

    t: list = field(default_factory=list)  # [s]
    q: list = field(default_factory=list)  # (n,) [rad]
    q_dot_cmd: list = field(default_factory=list)  # (n,) [rad/s]
    q_dot_meas: list = field(default_factory=list)  # (n,) [rad/s]
    task_jacobian: list = field(default_factory=list)  # (k, n) the task Jacobian the law used (None if lost)
    v_camera: list = field(default_factory=list)  # (6,) camera twist from measured q_dot [m/s, rad/s]
    error: list = field(default_factory=list)  # (k,) task error s - s* (NaN-free or None if lost)
    error_norm: list = field(default_factory=list)  # |e| [-]
    uv: list = field(default_factory=list)  # (N, 2) true pixels of the tracked points [px]
    uv_measured: list = field(default_factory=list)  # (N, 2) what the controller measured [px]
    error_px: list = field(default_factory=list)  # max_i |uv_i - uv*_i| [px]
    fov_margin: list = field(default_factory=list)  # min distance of a point to the image border [px]
    occluded: list = field(default_factory=list)  # any tracked point hidden by a geom (ray cast) [bool]
    # (M, 5) per step: each occluder's image as seen by the true camera, (u_a, v_a, u_b, v_b, radius)
    # [px] (NaN where it is behind the camera); empty without occluders
    occluder_images: list = field(default_factory=list)
    joint_margin: list = field(default_factory=list)  # min_i min(q_i - q_min_i, q_max_i - q_i) [rad]
    status: list = field(default_factory=list)  # controller status ("optimal", "lost", ...)
    solve_time: list = field(default_factory=list)  # [s]
    build_time: list = field(default_factory=list)  # [s]
    target_position: list = field(default_factory=list)  # (3,) world [m]
    # (t [s], camera image (H, W, 3), external image (H', W', 3), measured uv (N, 2) [px]) for the video
    frames: list = field(default_factory=list)
    uv_desired: np.ndarray | None = None  # (N, 2) [px]
    q_min: np.ndarray | None = None  # (n,) [rad]
    q_max: np.ndarray | None = None  # (n,) [rad]
    camera: PinholeCamera | None = None  # true intrinsics of the recorded pixels
    dt: float = 0.0  # control period [s]
    name: str = ""

    def arrays(self, key: str) -> np.ndarray:
        """A recorded series as an array (steps first)."""
        return np.asarray(getattr(self, key), dtype=float)

    def command_variation(self) -> tuple[float, float]:
        r"""Smoothness of the joint velocity command: its total variation
        :math:`\sum_k \|\dot q_{cmd,k+1} - \dot q_{cmd,k}\|_1` [rad/s] and its largest step-to-step
        change of one joint :math:`\max_{k,i} |\dot q_{cmd,k+1,i} - \dot q_{cmd,k,i}|` [rad/s]
        (0, 0 for fewer than two steps)."""
        q_dot = self.arrays("q_dot_cmd")
        if q_dot.shape[0] < 2:
            return 0.0, 0.0
        jumps = np.abs(np.diff(q_dot, axis=0))
        return float(jumps.sum()), float(jumps.max())


def _occluder_images(scene: Scene, occluders, truth: GeometricMeasurement) -> np.ndarray:
    """(M, 5): each occluder's end points projected by the true camera and its image radius at the
    nearer end, (u_a, v_a, u_b, v_b, r) [px]; NaN rows for an occluder with an end behind the camera."""
    cam = truth.camera
    cMw = np.linalg.inv(scene.camera_pose(truth.camera_name))
    out = np.full((len(occluders), 5), np.nan)
    for j, o in enumerate(occluders):
        wMf = np.eye(4) if o.frame == "world" else scene.body_pose(o.frame)
        ends = np.vstack([o.p0, o.p1]) @ wMf[:3, :3].T + wMf[:3, 3]
        c = ends @ cMw[:3, :3].T + cMw[:3, 3]
        if np.all(c[:, 2] > o.radius + 1e-3):
            uv = np.column_stack([cam.u0 + cam.px * c[:, 0] / c[:, 2], cam.v0 + cam.py * c[:, 1] / c[:, 2]])
            out[j] = [*uv[0], *uv[1], max(cam.px, cam.py) * o.radius / (c[:, 2].min() - o.radius)]
    return out


def _fov_margin(uv, camera: PinholeCamera) -> float:
    if not np.all(np.isfinite(uv)):
        return -np.inf
    d = np.concatenate([uv[:, 0], camera.width - uv[:, 0], uv[:, 1], camera.height - uv[:, 1]])
    return float(d.min())


def _actuator_kind(m, a: int, joint: str, scene_name: str) -> str:
    """``"velocity"`` (``<velocity>``: gain kv, bias ``-kv qdot``) or ``"position"`` (``<position>``: gain
    kp, bias ``-kp q``, damping ``-kv qdot`` allowed) of actuator ``a``; :class:`ModelError` for any
    other (a ``<motor>``: a rad/s command would act as a torque)."""
    gain, bias = m.actuator_gainprm[a], m.actuator_biasprm[a]
    gear = float(m.actuator_gear[a, 0])
    if gear != 1.0:  # the loop sends rad/s or rad to the actuator as they are
        name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
        raise ModelError(f"joint {joint!r} of scene {scene_name}: its actuator {name!r} has gear {gear:g}; the "
                         "simulator sends joint velocities [rad/s] and positions [rad] as they are (gear 1), "
                         f"so the joint would follow the command divided by {gear:g}")
    if (m.actuator_gaintype[a] == mujoco.mjtGain.mjGAIN_FIXED and m.actuator_biastype[a] == mujoco.mjtBias.mjBIAS_AFFINE
            and gain[0] > 0 and bias[0] == 0):
        if bias[1] == -gain[0]:
            return "position"
        if bias[1] == 0 and bias[2] == -gain[0]:
            return "velocity"
    name = mujoco.mj_id2name(m, mujoco.mjtObj.mjOBJ_ACTUATOR, a) or f"#{a}"
    raise ModelError(f"joint {joint!r} of scene {scene_name}: its actuator {name!r} is neither a <velocity> nor a "
                     f"<position> actuator (gaintype {int(m.actuator_gaintype[a])}, biastype {int(m.actuator_biastype[a])}, "
                     f"gainprm[0] {gain[0]:g}, biasprm[:3] {bias[:3].tolist()}): a rad/s command would act as "
                     "something else, e.g. a <motor>'s torque")


class Actuation:
    """Sends joint velocities to the scene's actuators for the robot's joints (by joint name).

    Args:
        scene: the MuJoCo scene; joint_names: the robot's joints, in its order (n names), each driven
            by one ``<velocity>`` or ``<position>`` actuator (:class:`ModelError` otherwise).
    """

    def __init__(self, scene: Scene, joint_names):
        m = scene.model
        self.qpos, self.qvel, self.act, self.kind = [], [], [], []
        for name in joint_names:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            if j < 0:
                raise ModelError(f"joint {name!r} of the robot is not in scene {scene.path.name}")
            self.qpos.append(int(m.jnt_qposadr[j]))
            self.qvel.append(int(m.jnt_dofadr[j]))
            acts = [a for a in range(m.nu) if m.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_JOINT
                    and m.actuator_trnid[a, 0] == j]
            if not acts:
                raise ModelError(f"joint {name!r} of scene {scene.path.name} has no actuator")
            a = acts[0]
            self.act.append(a)
            self.kind.append(_actuator_kind(m, a, name, scene.path.name))
        self.scene = scene
        self.q_ref = None

    def q(self) -> np.ndarray:
        """Joint positions (n,) [rad] of the simulation."""
        return self.scene.data.qpos[self.qpos].copy()

    def q_dot(self) -> np.ndarray:
        """Joint velocities (n,) [rad/s] of the simulation."""
        return self.scene.data.qvel[self.qvel].copy()

    def set_q(self, q) -> None:
        """Place the joints at ``q`` (n,) [rad] at rest; the position references start there."""
        self.scene.data.qpos[self.qpos] = q
        self.scene.data.qvel[self.qvel] = 0.0
        self.q_ref = np.asarray(q, dtype=float).copy()

    def place(self, q, q_dot) -> None:
        """Kinematic integration: set the joints to ``q`` (n,) [rad] moving at ``q_dot`` (n,) [rad/s]
        (no physics step follows; the caller runs the forward kinematics)."""
        self.scene.data.qpos[self.qpos] = q
        self.scene.data.qvel[self.qvel] = q_dot

    def apply(self, q_dot, dt: float) -> None:
        """Set the controls for one physics step of ``dt`` [s] from the command ``q_dot`` (n,) [rad/s]."""
        d = self.scene.data
        if self.q_ref is None:
            self.q_ref = self.q()
        self.q_ref = self.q_ref + np.asarray(q_dot) * dt
        for i, a in enumerate(self.act):
            d.ctrl[a] = self.q_ref[i] if self.kind[i] == "position" else q_dot[i]


Trajectory = Callable[[float], np.ndarray]
"""A scripted target trajectory: time [s] -> world pose (4, 4) of the mocap body ``target``."""


def run_servo(
    scene: Scene,
    robot,
    controller: Callable[..., Command],
    sensor: Sensor,
    builder,
    q0,
    steps: int,
    control_rate: float = 50.0,
    truth: GeometricMeasurement | None = None,
    uv_desired=None,
    trajectory: Trajectory | None = None,
    feedforward: bool = False,
    controller_robot=None,
    video_every: int = 0,
    external_view: dict | None = None,
    progress=None,
    name: str = "",
    lost_timeout: float | None = 1.0,
    occluders=(),
    integration: str = "physics",
) -> Record:
    r"""Run one closed loop and return its :class:`Record`.

    Args:
        scene: the MuJoCo scene (robot + target); robot: the :class:`~qpservo.robot.Robot` of its joints.
        controller: :class:`~.controllers.ClassicController` or :class:`~.controllers.QPController`.
        sensor: the measurement with its defects; builder: a :mod:`~.tasks` builder (desired set).
        q0: start configuration (n,) [rad]; steps: number of control steps.
        control_rate: servo (camera) rate [Hz]; the physics runs at the model's timestep, which must
            divide the control period.
        truth: geometric measurement of the tracked points used for the record's margins and errors.
        uv_desired: desired pixels (N, 2) of the tracked points [px] (pixel error).
        trajectory: moving target: time [s] -> ``wMo`` (4, 4), applied at every physics step.
        feedforward: compensate the target motion with the estimate (ViSP's, aligned on the frames)
            :math:`\widehat{\partial e/\partial t} = \big(e_f - e_{f'} - J_{k-1}(q_f - q_{f'})\big) / (t_f - t_{f'})`
            from the errors of the last two fresh frames :math:`f' < f` the law received (their capture
            times, latency included) and the joint motion between those captures; on a repeated
            (dropped) frame the previous estimate is held. (With the current time's
            :math:`\dot q` and one period in place of the frames', the estimate was wrong under
            latency and dropped frames.)
        controller_robot: the robot model the controller uses (e.g. :class:`~.controllers.HandEyeError`);
            defaults to ``robot``.
        video_every: keep (camera image, external image) every this many steps (0: none).
        progress: optional callable ``progress(n)`` advanced once per step (a tqdm ``update``).
        lost_timeout: stop the run once the target has been lost this long [s] (None: never), as a
            real servo would; the record then ends there.
        occluders: :class:`~qpservo.qp.limits.occlusion.SphereOccluder` / ``CapsuleOccluder`` objects
            whose image (as the true camera sees them) the record keeps, for the plots.
        integration: ``"physics"`` (MuJoCo actuators and dynamics) or ``"kinematic"`` (q integrated
            from the command, no physics: module docstring, step 3).
    """
    if integration not in INTEGRATIONS:
        raise UnknownOptionError("integration", integration, INTEGRATIONS)
    dt_phys = float(scene.model.opt.timestep)
    if not np.isfinite(control_rate) or control_rate <= 0:
        raise InvalidValueError(f"control_rate must be > 0 [Hz], got {control_rate}")
    n_sub = int(round(1.0 / (control_rate * dt_phys)))
    if n_sub < 1 or abs(n_sub * dt_phys * control_rate - 1.0) > 1e-6:
        raise InvalidValueError(
            f"control period 1/{control_rate} s is not a multiple of the physics timestep {dt_phys} s"
        )
    dt = n_sub * dt_phys
    act = Actuation(scene, robot.joint_names)
    ctrl_robot = controller_robot or robot
    d = scene.data
    mocap = d.mocap_pos.copy(), d.mocap_quat.copy()  # the scenario placed the target: keep it
    mujoco.mj_resetData(scene.model, d)
    d.mocap_pos[:], d.mocap_quat[:] = mocap
    act.set_q(np.asarray(q0, dtype=float))
    t = 0.0
    if trajectory is not None:
        scene.set_mocap_pose("target", trajectory(0.0))
    scene.forward()
    rec = Record(q_min=np.asarray(robot.q_min), q_max=np.asarray(robot.q_max), dt=dt, name=name,
                 camera=truth.camera if truth is not None else None,
                 uv_desired=None if uv_desired is None else np.asarray(uv_desired, dtype=float))
    e_prev = J_prev = ff_prev = None  # feedforward: last fresh frame's error, last Jacobian, last estimate
    frame_prev = -1
    q_frames: list = []  # q (n,) [rad] at each step k, when frame k is taken (Sensor: frame index = step)
    parameters = inspect.signature(controller).parameters
    takes_age = "measurement_age" in parameters or any(  # a wrapper passing **options on takes it too
        p.kind is inspect.Parameter.VAR_KEYWORD for p in parameters.values())
    takes_stale = "measurement_stale" in parameters  # named only: a wrapper's **options go to the laws
    q_dot_cmd = np.zeros(robot.nq)
    lost_for = 0
    for k in range(steps):
        obs = sensor.read()
        q, q_dot_meas = act.q(), act.q_dot()
        q_frames.append(q)
        cMo_true = truth.true_pose() if truth is not None else None
        # the depths of a delayed observation are those of its own frame
        built = builder.build(obs, cMo_true if obs.true_cMo is None else obs.true_cMo)
        if built is None:
            cmd = Command(np.zeros(robot.nq), "lost")
            e = None
        else:
            task, keep = built
            e = task.error()
            target_motion = None
            fresh = not obs.stale and obs.frame > frame_prev
            if feedforward and e_prev is not None and e_prev.shape == e.shape and J_prev is not None:
                if fresh and 0 <= frame_prev and obs.frame < len(q_frames):
                    span = (obs.frame - frame_prev) * dt  # between the two frames' capture times [s]
                    ff_prev = (e - e_prev - J_prev @ (q_frames[obs.frame] - q_frames[frame_prev])) / span
                if ff_prev is not None and ff_prev.shape == e.shape:
                    target_motion = ff_prev  # a repeated frame holds the previous estimate
            # the measurement's age [s] (latency, dropped frames) reaches the law when it is not zero and
            # the controller takes it (a wrapper with the older signature is called as before)
            age = sensor.age(obs) if hasattr(sensor, "age") else 0.0
            extra = {"measurement_age": age} if age > 0 and takes_age else {}
            if takes_stale and not fresh:  # a repeated frame (dropped, or no newer one yet) to a controller
                extra["measurement_stale"] = True  # that asks (the Broyden estimate: no secant from it)
            cmd = controller(task, ctrl_robot, q, keep_visible=keep, target_motion=target_motion, **extra)
            if feedforward:
                J_prev = cmd.J  # the task Jacobian the controller used (eye-in-hand or eye-to-hand)
            if fresh:
                e_prev, frame_prev = e, obs.frame
        q_dot_cmd = np.clip(np.nan_to_num(cmd.q_dot), -np.asarray(robot.v_max), np.asarray(robot.v_max))
        # record the state the command was computed from
        rec.t.append(t)
        rec.q.append(q)
        rec.q_dot_cmd.append(q_dot_cmd)
        rec.q_dot_meas.append(q_dot_meas)
        # eye-to-hand: the robot carries no camera, the fixed camera does not move
        rec.v_camera.append(np.zeros(6) if robot.camera_frame is None
                            else robot.camera_jacobian(q) @ q_dot_meas)
        rec.error.append(e)
        rec.error_norm.append(np.nan if e is None else float(np.linalg.norm(e)))
        rec.uv_measured.append(obs.uv.copy())
        if truth is not None:
            uv, _, _ = truth.project(cMo_true)
            rec.uv.append(uv)
            rec.fov_margin.append(_fov_margin(uv, truth.camera))
            rec.occluded.append(bool(truth.hidden().any()))
            if occluders:
                rec.occluder_images.append(_occluder_images(scene, occluders, truth))
            if rec.uv_desired is not None:
                err = np.linalg.norm(uv - rec.uv_desired, axis=1)
                rec.error_px.append(float(np.max(err)) if np.all(np.isfinite(err)) else np.inf)
        rec.joint_margin.append(float(np.min(np.minimum(q - robot.q_min, robot.q_max - q))))
        rec.status.append(cmd.status)
        rec.task_jacobian.append(cmd.J)
        rec.solve_time.append(cmd.solve_time)
        rec.build_time.append(cmd.build_time)
        rec.target_position.append(scene.body_pose("target")[:3, 3].copy() if scene.has("body", "target")
                                   else np.zeros(3))
        if video_every and k % video_every == 0:
            cam_img = obs.image if obs.image is not None else scene.render(
                truth.camera_name if truth else "camera", 640, 480)
            ext = scene.render_external(640, 480, **(external_view or {}))
            rec.frames.append((t, cam_img.copy(), ext.copy(), obs.uv.copy()))
        if integration == "kinematic":
            act.place(q + dt * q_dot_cmd, q_dot_cmd)
            t += dt
            if trajectory is not None:
                scene.set_mocap_pose("target", trajectory(t))
            scene.forward()
        else:
            for _ in range(n_sub):
                act.apply(q_dot_cmd, dt_phys)
                mujoco.mj_step(scene.model, d)
                t += dt_phys
                if trajectory is not None:
                    scene.set_mocap_pose("target", trajectory(t))
            scene.forward()  # mj_step leaves the poses at the state before its integration: the next
            # measurement (image, true pixels, rays) must see the joints the controller will be given
        lost_for = lost_for + 1 if cmd.status == "lost" else 0
        if step_done(progress, k, steps, lost_for * dt, lost_timeout):
            break
    scene.forward()
    return rec


def step_done(progress, k: int, steps: int, lost_s: float, lost_timeout: float | None) -> bool:
    """End of control step ``k`` of ``steps``: tick ``progress`` (a ``progress(n)`` callable or
    ``None``) and say whether the run stops because the target has been lost for ``lost_s`` >=
    ``lost_timeout`` [s] (then the remaining steps are ticked off too)."""
    stop = lost_timeout is not None and lost_s >= lost_timeout
    if progress is not None:
        progress(steps - k if stop else 1)
    return stop
