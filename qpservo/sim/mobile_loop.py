r"""The MuJoCo closed loop of a differential-drive base servoed on a floor line.

Each control step k (period :math:`\Delta t = 1/f_{cam}`):

1. measure the line (:class:`LineMeasurement`) as its crossings of two image rows [px]: the true
   projection of the scene's line (``geometric``) or the line fitted on the rendered camera image
   (``image``, :func:`qpservo.vision.line.floor_line`), through a :class:`~.measurement.Sensor`
   (pixel noise, latency, dropped frames);
2. update the task's line feature :math:`(\rho, \theta)` through the two crossings, in the law's
   intrinsics (:func:`line_from_crossings`; its plane: the floor seen by the robot
   model, :meth:`~qpservo.mobile.MobileRobot.floor_plane`), ask the controller for the unicycle input
   :math:`u = (v, \omega[, \dot\varphi])` from the odometry state q = (d, psi[, phi]);
3. send the wheel speeds :math:`(\omega_l, \omega_r) = W (v, \omega)` and the pan rate to the
   ``<velocity>`` actuators (clipped there to their ``ctrlrange``) and step the physics;
4. record (:class:`MobileRecord`, a :class:`~.loop.Record`) the odometry q (wheel encoders), the
   command, the measured input (wheel speeds back through the unicycle map), the feature error, the
   true line's image at two rows (pixel error and field-of-view margin), the true base pose, the
   lateral and heading errors to the line, the commanded and measured wheel speeds.

The record's margins and errors come from the true geometry, whatever the controller measured.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ..camera import PinholeCamera
from ..errors import InvalidValueError, ModelError, UnknownOptionError
from ..features.geometry import project_line
from ..features.lines import Line
from ..laws.classic import ClassicLaw
from ..mobile import MobileRobot
from ..qp.context import StepContext
from ..spatial import inverse
from ..task import VisualTask
from ..vision.line import floor_line, line_parameters
from ._mujoco import mujoco
from .controllers import Command
from .loop import Record, step_done
from .measurement import Observation, Sensor
from .metrics import Metrics, compute_metrics
from .scene import Scene

MODES = ("geometric", "image")


@dataclass
class MobileRecord(Record):
    """A :class:`~.loop.Record` of a mobile run, with the base's own series (first axis: step).

    ``q`` holds the odometry (d [m], psi [rad][, phi [rad]]), ``q_dot_cmd`` / ``q_dot_meas`` the input
    (v [m/s], omega [rad/s][, pan rate [rad/s]]), ``uv`` the true line's image at the two rows of
    ``rows_px`` (2, 2) [px] and ``uv_desired`` the desired line's there.
    """

    pose: list = field(default_factory=list)  # (3,) true base pose (x [m], y [m], yaw [rad]) in the world
    # signed distance of the axle's middle to the desired path, follow_offset to the line's right [m]
    lateral_error: list = field(default_factory=list)
    heading_error: list = field(default_factory=list)  # base yaw minus the line's direction, wrapped [rad]
    forward_speed: list = field(default_factory=list)  # v from the wheel encoders [m/s]
    wheel_speed_cmd: list = field(default_factory=list)  # (2,) commanded (omega_l, omega_r) [rad/s]
    wheel_speed: list = field(default_factory=list)  # (2,) measured wheel speeds [rad/s]
    speed_set: float = 0.0  # the set forward speed v* [m/s]
    wheel_speed_max: float = np.inf  # [rad/s]
    rows_px: tuple = ()  # image rows [px] of uv
    follow_offset: float = 0.0  # desired distance of the base to the line (> 0: the line on its left) [m]
    line: tuple = ()  # (point (3,), direction (3,)) of the line in the world [m]


@dataclass
class MobileMetrics(Metrics):
    """:class:`~.metrics.Metrics` of a mobile run, plus (SI units):

    Attributes:
        final_lateral_error_m, final_heading_error_rad: at the last step.
        worst_lateral_error_last_half_m: largest |lateral error| over the second half of the run [m].
        speed_error_last_half_mps: largest |v - v*| over the second half (v from the encoders) [m/s].
        mean_speed_mps: mean forward speed over the run [m/s].
        wheel_speed_violations: steps whose commanded wheel speed exceeds the limit (the actuators clip it).
        distance_m: distance driven (odometry) [m].
    """

    final_lateral_error_m: float = np.nan
    final_heading_error_rad: float = np.nan
    worst_lateral_error_last_half_m: float = np.nan
    speed_error_last_half_mps: float = np.nan
    mean_speed_mps: float = np.nan
    wheel_speed_violations: int = 0
    distance_m: float = 0.0


def compute_mobile_metrics(rec: MobileRecord, threshold_px: float = 3.0, wheel_tolerance: float = 1e-6) -> MobileMetrics:
    """Metrics of a mobile record: those of :func:`~.metrics.compute_metrics` on the line's pixel error
    at the two rows (convergence: below ``threshold_px`` to the end), and the base's own
    (:class:`MobileMetrics`)."""
    n = len(rec.t)
    wheels = np.abs(rec.arrays("wheel_speed_cmd")).reshape(n, -1)
    wheel_bad = np.any(wheels > rec.wheel_speed_max + wheel_tolerance, axis=1)
    base = compute_metrics(rec, threshold_px, other_violations=wheel_bad)  # its steps_violated counts them
    half = slice(n // 2, n)
    lat, head = rec.arrays("lateral_error"), rec.arrays("heading_error")
    v = rec.arrays("forward_speed")
    return MobileMetrics(
        **base.as_dict(),
        final_lateral_error_m=float(lat[-1]) if n else np.nan,
        final_heading_error_rad=float(head[-1]) if n else np.nan,
        worst_lateral_error_last_half_m=float(np.max(np.abs(lat[half]))) if n else np.nan,
        speed_error_last_half_mps=float(np.max(np.abs(v[half] - rec.speed_set))) if n else np.nan,
        mean_speed_mps=float(np.mean(v)) if n else np.nan,
        wheel_speed_violations=int(wheel_bad.sum()),
        distance_m=float(rec.q[-1][0] - rec.q[0][0]) if n else 0.0,
    )


class RedundancyController:
    r"""The redundancy law of Chaumette 2014, eqs. 9-10, on the mobile base:
    :math:`u = -\lambda J^+ e + (I - J^+ J)\,\dot e_2` with :math:`J = L J_c` (k, n) and the secondary
    task the odometry's constant forward speed, :math:`\dot e_2 = (v^*, 0[, 0])`. The visual task
    (the line, k = 2) leaves one input free only with the pan camera (n = 3): with the camera fixed
    on the chassis J is square and the projector is 0 (the base would not drive on).

    Args:
        law: a :class:`~qpservo.laws.classic.ClassicLaw` (its gain [1/s]).
        speed: v* [m/s].
    """

    name = "redundancy"

    def __init__(self, law: ClassicLaw, speed: float):
        self.law, self.speed = law, float(speed)

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None) -> Command:
        t0 = time.perf_counter()
        ctx = StepContext(robot, q, task)
        secondary = np.zeros(robot.nq)
        secondary[0] = self.speed
        q_dot = self.law.step(ctx, secondary=secondary, projector="classic")
        return Command(q_dot, "ok", solve_time=time.perf_counter() - t0, J=ctx.task_jacobian)


class FloorLine:
    """A straight line on the floor of a scene: the centre line of a box geom's top face, along its
    longest side.

    Attributes:
        point (3,), direction (3,) (unit): the line in the world frame [m].
    """

    def __init__(self, scene: Scene, geom: str = "floor_line"):
        m, d = scene.model, scene.data
        g = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, geom)
        if g < 0 or int(m.geom_type[g]) != int(mujoco.mjtGeom.mjGEOM_BOX):
            raise ModelError(f"scene {scene.path.name} has no box geom {geom!r} (the line to follow)")
        R = d.geom_xmat[g].reshape(3, 3)
        size = m.geom_size[g]
        self.direction = R[:, int(np.argmax(size[:2]))].copy()
        self.point = d.geom_xpos[g] + R[:, 2] * size[2]

    def image(self, cMw: np.ndarray, near: float = 0.5, far: float = 2.5) -> tuple[float, float]:
        """``(rho, theta)`` of the line seen from ``cMw`` (4, 4), oriented away from the camera: from
        its point ``near`` [m] ahead of the camera's foot to the one ``far`` [m] ahead."""
        wMc = inverse(cMw)
        s0 = float((wMc[:3, 3] - self.point) @ self.direction)
        P1 = self.point + (s0 + near) * self.direction
        P2 = self.point + (s0 + far) * self.direction
        rho, theta, _ = project_line(cMw, P1, P2)
        return rho, theta

    def offset(self, wMb: np.ndarray) -> tuple[float, float]:
        """Signed lateral distance [m] of a frame's origin to the line (positive to the line's left) and
        its heading relative to the line's direction [rad] (wrapped)."""
        rel = wMb[:3, 3] - self.point
        left = np.cross([0.0, 0.0, 1.0], self.direction)
        yaw = np.arctan2(wMb[1, 0], wMb[0, 0]) - np.arctan2(self.direction[1], self.direction[0])
        return float(rel @ left), float((yaw + np.pi) % (2 * np.pi) - np.pi)


class MobileBase:
    """The simulated base: wheel and pan actuators, wheel encoders (odometry), the true pose.

    Args:
        scene: the MuJoCo scene; robot: the :class:`~qpservo.mobile.MobileRobot` of its base.
        base_body, wheels: names in the scene (``wheels``: the left and right hinge joints, each with a
            ``<velocity>`` actuator).
    """

    def __init__(self, scene: Scene, robot: MobileRobot, base_body: str = "base",
                 wheels: tuple[str, str] = ("left_wheel", "right_wheel")):
        m = scene.model
        self.scene, self.robot = scene, robot
        self.body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, base_body)
        if self.body < 0 or m.body_jntnum[self.body] != 1 or m.jnt_type[m.body_jntadr[self.body]] != 0:
            raise ModelError(f"body {base_body!r} of {scene.path.name} must have a free joint")
        self.free_qpos = int(m.jnt_qposadr[m.body_jntadr[self.body]])
        joints = list(wheels) + ([robot.pan_joint] if robot.pan_joint else [])
        self.qpos, self.qvel, self.act = [], [], []
        for name in joints:
            j = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, name)
            acts = [a for a in range(m.nu) if m.actuator_trnid[a, 0] == j]
            if j < 0 or not acts:
                raise ModelError(f"joint {name!r} of {scene.path.name} is missing or has no actuator")
            self.qpos.append(int(m.jnt_qposadr[j]))
            self.qvel.append(int(m.jnt_dofadr[j]))
            self.act.append(acts[0])
        self._wheels0 = np.zeros(2)
        self._heading0 = 0.0

    def place(self, x: float, y: float, yaw: float, pan: float = 0.0, settle: int = 100) -> None:
        """Put the base at (x, y) [m] with ``yaw`` [rad] and the pan at ``pan`` [rad], let it settle on
        its wheels for ``settle`` physics steps, and zero the odometry there (heading = yaw)."""
        m, d = self.scene.model, self.scene.data
        mujoco.mj_resetData(m, d)
        a = self.free_qpos
        # on its wheels on the corridor floor, whose top is 2 mm above the world plane (on a floor at
        # z = 0 it drops 2 mm while it settles)
        d.qpos[a:a + 3] = x, y, self.robot.wheel_radius + 0.002
        d.qpos[a + 3:a + 7] = np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)
        if self.robot.pan_joint:
            d.qpos[self.qpos[2]] = pan
        d.ctrl[:] = 0.0
        for _ in range(settle):
            mujoco.mj_step(m, d)
        self._wheels0 = d.qpos[self.qpos[:2]].copy()
        self._heading0 = float(yaw)

    def odometry(self) -> np.ndarray:
        """q = (d [m], psi [rad][, phi [rad]]) from the wheel encoders (and the pan joint)."""
        d = self.scene.data
        r, b = self.robot.wheel_radius, self.robot.track
        left, right = d.qpos[self.qpos[:2]] - self._wheels0
        q = [0.5 * r * (left + right), self._heading0 + r * (right - left) / b]
        if self.robot.pan_joint:
            q.append(float(d.qpos[self.qpos[2]]))
        return np.array(q)

    def wheel_speeds(self) -> np.ndarray:
        """Measured (omega_l, omega_r) [rad/s]."""
        return self.scene.data.qvel[self.qvel[:2]].copy()

    def measured_input(self) -> np.ndarray:
        """The input u (nq,) measured by the encoders: (v, omega) of the wheel speeds [, pan rate]."""
        u = self.robot.unicycle(self.wheel_speeds())
        if self.robot.pan_joint:
            u = np.append(u, self.scene.data.qvel[self.qvel[2]])
        return u

    def pose(self) -> np.ndarray:
        """True base pose ``wMb`` (4, 4) [m]."""
        return self.scene.body_pose(mujoco.mj_id2name(self.scene.model, mujoco.mjtObj.mjOBJ_BODY, self.body))

    def apply(self, u: np.ndarray) -> np.ndarray:
        """Send the input u (nq,) [m/s, rad/s]: wheel speeds (returned, (2,) [rad/s]) and pan rate."""
        d = self.scene.data
        wheels = self.robot.wheel_speeds(u)
        d.ctrl[self.act[0]], d.ctrl[self.act[1]] = wheels
        if self.robot.pan_joint:
            d.ctrl[self.act[2]] = u[2]
        return wheels


class LineMeasurement:
    """The line seen by the robot's camera, as the two pixels (M, 2) where it crosses the image rows
    ``rows_px`` (an :class:`~.measurement.Observation`, so a :class:`~.measurement.Sensor` adds its
    noise, latency and dropped frames to them): the true projection (``geometric``) or the line fitted
    on the rendered image (``image``, :func:`~qpservo.vision.line.floor_line`).

    Args:
        scene, line: the scene and its :class:`FloorLine`; camera: the camera's true intrinsics;
        camera_name: the vision-convention body and MuJoCo camera; mode: ``"geometric"`` or ``"image"``;
        rows_px: image rows [px] (M >= 2); threshold: the detector's gray level (0-255).
    """

    def __init__(self, scene: Scene, line: FloorLine, camera: PinholeCamera, camera_name: str, mode: str,
                 rows_px=(120.0, 380.0), threshold: int = 60):
        if mode not in MODES:
            raise UnknownOptionError("measurement mode", mode, MODES)
        self.scene, self.line, self.camera, self.camera_name, self.mode = scene, line, camera, camera_name, mode
        self.rows_px = np.asarray(rows_px, dtype=float)
        if self.rows_px.ndim != 1 or self.rows_px.size < 2 or np.unique(self.rows_px).size != self.rows_px.size:
            raise InvalidValueError(f"rows_px must hold at least 2 distinct image rows [px], got {rows_px!r}")
        self.threshold = threshold
        self.image = None

    def true_line(self) -> tuple[float, float]:
        """``(rho, theta)`` of the true line (the true camera pose and intrinsics)."""
        return self.line.image(inverse(self.scene.camera_pose(self.camera_name)))

    def measure(self, frame: int = 0) -> Observation:
        """The line's crossings of the rows (M, 2) [px] (``found`` all False, NaN pixels, when the line
        is not seen: geometric, when it does not cross the image between its top and bottom rows)."""
        rows, cam = self.rows_px, self.camera
        lost = Observation(np.full((rows.size, 2), np.nan), np.zeros(rows.size, dtype=bool), frame=frame)
        if self.mode == "geometric":
            rho, theta = self.true_line()
            u = pixels_at_rows(rho, theta, cam, [0.0, cam.height])[:, 0]
            if (u < 0).all() or (u > cam.width).all() or not np.isfinite(u).all():
                return lost
            uv = pixels_at_rows(rho, theta, cam, rows)
        else:
            self.image = self.scene.render(self.camera_name, cam.width, cam.height)
            ends = floor_line(self.image, self.threshold)
            if ends is None:
                return Observation(lost.uv, lost.found, image=self.image, frame=frame)
            (u1, v1), (u2, v2) = ends
            uv = np.column_stack([u1 + (rows - v1) * (u2 - u1) / (v2 - v1), rows])
        return Observation(uv, np.ones(rows.size, dtype=bool), image=self.image, frame=frame)


def line_from_crossings(uv, rows_px, camera: PinholeCamera) -> tuple[float, float]:
    """``(rho, theta)`` through the crossings (M, 2) [px] of the rows ``rows_px`` (M,), in the
    normalized coordinates of ``camera`` (the law's intrinsics), oriented from the lowest row (the
    nearest floor) to the highest (:func:`~qpservo.vision.line.line_parameters`)."""
    order = np.argsort(-np.asarray(rows_px, dtype=float))
    uv = np.asarray(uv, dtype=float)[order]
    return line_parameters(uv[[0, -1]], camera)


def pixels_at_rows(rho: float, theta: float, camera: PinholeCamera, rows_px) -> np.ndarray:
    """(M, 2) [px]: where the line ``(rho, theta)`` (normalized in ``camera``'s intrinsics) crosses the
    image rows ``rows_px`` (M,) [px]; the inverse of :func:`line_from_crossings`."""
    y = (np.asarray(rows_px, dtype=float) - camera.v0) / camera.py
    c = np.cos(theta)
    x = (rho - y * np.sin(theta)) / c if abs(c) > 1e-9 else np.full_like(y, np.inf)
    return np.column_stack([camera.u0 + camera.px * x, rows_px])


def run_mobile_servo(
    scene: Scene,
    robot: MobileRobot,
    controller,
    sensor: Sensor,
    start: tuple,
    steps: int,
    speed: float,
    control_rate: float = 25.0,
    law_camera: PinholeCamera | None = None,
    desired=(0.0, 0.0),
    desired_q=None,
    uv_desired=None,
    follow_offset: float = 0.0,
    video_every: int = 0,
    progress=None,
    name: str = "",
    lost_timeout: float | None = 1.0,
) -> MobileRecord:
    r"""Run one closed loop of the base on the line and return its :class:`MobileRecord`.

    Args:
        scene, robot: the MuJoCo scene and the :class:`~qpservo.mobile.MobileRobot` of its base.
        controller: ``controller(task, robot, q) -> Command`` (a
            :class:`RedundancyController` or :class:`~.controllers.QPController`).
        sensor: a :class:`~.measurement.Sensor` on a :class:`LineMeasurement` (its rows are the
            recorded ones: pixel error and field-of-view margin).
        start: (x [m], y [m], yaw [rad][, pan [rad]]) of the base in the world.
        steps: control steps; speed: the set forward speed v* [m/s] (recorded; the controller holds it).
        control_rate: [Hz]; the physics timestep must divide the period.
        law_camera: the intrinsics the law converts the measured pixels with (default: the true ones).
        desired: the desired line ``(rho*, theta*)`` [-, rad] in the law's normalized coordinates (those
            of ``law_camera``; (0, 0): its middle column); desired_q: the odometry state (nq,) it is seen
            from (its pan angle sets the desired line's plane; default zeros); uv_desired: the desired
            image, the crossings (M, 2) [px] of the rows in the true image, against which the record's
            pixel error is measured (default: ``desired``'s crossings in ``law_camera``'s intrinsics,
            the image the law converges to; a line taught by showing passes its true pixels);
            follow_offset: the desired distance [m] of the base to the line (> 0: the line on its left),
            subtracted in the recorded lateral error.
        video_every: keep (camera image, external image) every this many steps (0: none).
        progress: optional ``progress(n)`` callable; lost_timeout: stop after the line has been lost
            this long [s] (None: never).
    """
    dt_phys = float(scene.model.opt.timestep)
    n_sub = int(round(1.0 / (control_rate * dt_phys)))
    if n_sub < 1 or abs(n_sub * dt_phys * control_rate - 1.0) > 1e-6:
        raise InvalidValueError(f"control period 1/{control_rate} s is not a multiple of the physics timestep "
                                f"{dt_phys} s")
    dt = n_sub * dt_phys
    base = MobileBase(scene, robot)
    base.place(*start)
    measurement = sensor.measurement
    camera = measurement.camera
    law_camera = law_camera or camera
    rows_px = measurement.rows_px
    q = base.odometry()
    desired_line = Line(*desired, robot.floor_plane(np.zeros(robot.nq) if desired_q is None else desired_q))
    task = VisualTask()
    task.add(Line(*desired, robot.floor_plane(q)), desired_line)
    if uv_desired is None:
        uv_desired = pixels_at_rows(*desired, law_camera, rows_px)
    uv_desired = np.asarray(uv_desired, dtype=float)
    if uv_desired.shape != (rows_px.size, 2):
        raise InvalidValueError(f"uv_desired must be the desired crossings ({rows_px.size}, 2) [px] of the rows "
                                f"{tuple(rows_px)}, got shape {uv_desired.shape}")
    rec = MobileRecord(q_min=robot.q_min, q_max=robot.q_max, dt=dt, name=name, camera=camera,
                       uv_desired=uv_desired, speed_set=float(speed),
                       wheel_speed_max=robot.wheel_speed_max, rows_px=tuple(rows_px),
                       follow_offset=float(follow_offset),
                       line=(measurement.line.point.copy(), measurement.line.direction.copy()))
    t, lost_for = 0.0, 0
    for k in range(steps):
        q, u_meas = base.odometry(), base.measured_input()
        obs = sensor.read()
        measured = line_from_crossings(obs.uv, rows_px, law_camera) if obs.found.all() else None
        if measured is None:
            cmd, e = Command(np.zeros(robot.nq), "lost"), None
        else:
            plane = robot.floor_plane(q)
            task.update(0, Line(*measured, plane), desired_line)
            e = task.error()
            cmd = controller(task, robot, q)
        u = np.nan_to_num(np.asarray(cmd.q_dot, dtype=float))
        wMb = base.pose()
        lateral, heading = measurement.line.offset(wMb)
        uv = pixels_at_rows(*measurement.true_line(), camera, rows_px)
        rec.t.append(t)
        rec.q.append(q)
        rec.q_dot_cmd.append(u)
        rec.q_dot_meas.append(u_meas)
        rec.v_camera.append(robot.camera_jacobian(q) @ u_meas)
        rec.error.append(e)
        rec.error_norm.append(np.nan if e is None else float(np.linalg.norm(e)))
        rec.uv_measured.append(obs.uv.copy())
        rec.uv.append(uv)
        err = np.abs(uv[:, 0] - rec.uv_desired[:, 0])
        rec.error_px.append(float(err.max()) if np.all(np.isfinite(err)) else np.inf)
        rec.fov_margin.append(float(np.min(np.minimum(uv[:, 0], camera.width - uv[:, 0]))))
        rec.occluded.append(False)
        rec.joint_margin.append(float(np.min(np.minimum(q - robot.q_min, robot.q_max - q))))
        rec.status.append(cmd.status)
        rec.solve_time.append(cmd.solve_time)
        rec.build_time.append(cmd.build_time)
        rec.target_position.append(np.zeros(3))
        rec.pose.append(np.array([wMb[0, 3], wMb[1, 3], np.arctan2(wMb[1, 0], wMb[0, 0])]))
        rec.lateral_error.append(lateral + follow_offset)  # the desired path: follow_offset to the right
        rec.heading_error.append(heading)
        rec.forward_speed.append(float(u_meas[0]))
        rec.wheel_speed.append(base.wheel_speeds())
        rec.wheel_speed_cmd.append(base.apply(u))
        if video_every and k % video_every == 0:
            img = obs.image if obs.image is not None else scene.render(
                measurement.camera_name, camera.width, camera.height)
            ext = scene.render_external(640, 480, lookat=wMb[:3, 3], distance=2.5, azimuth=200.0, elevation=-35.0)
            rec.frames.append((t, img.copy(), ext.copy(), rec.uv_measured[-1].copy()))
        for _ in range(n_sub):
            mujoco.mj_step(scene.model, scene.data)
            t += dt_phys
        scene.forward()  # the poses of the state mj_step reached (it leaves those before its integration)
        lost_for = lost_for + 1 if cmd.status == "lost" else 0
        if step_done(progress, k, steps, lost_for * dt, lost_timeout):
            break
    scene.forward()
    return rec


def format_mobile_table(metrics: list[MobileMetrics]) -> str:
    """Plain-text table of the base's own metrics of several runs (one column per run), to print
    beside :func:`~.metrics.format_table`."""
    rows = [
        ("final lateral error [mm]", lambda m: f"{1e3 * m.final_lateral_error_m:.2f}"),
        ("final heading error [deg]", lambda m: f"{np.degrees(m.final_heading_error_rad):.3f}"),
        ("worst |lateral|, 2nd half [mm]", lambda m: f"{1e3 * m.worst_lateral_error_last_half_m:.2f}"),
        ("worst |v - v*|, 2nd half [m/s]", lambda m: f"{m.speed_error_last_half_mps:.4f}"),
        ("mean forward speed [m/s]", lambda m: f"{m.mean_speed_mps:.3f}"),
        ("wheel-speed limit exceeded [steps]", lambda m: str(m.wheel_speed_violations)),
        ("distance driven [m]", lambda m: f"{m.distance_m:.2f}"),
    ]
    head = ["metric"] + [m.name for m in metrics]
    body = [[label] + [f(m) for m in metrics] for label, f in rows]
    widths = [max(len(r[i]) for r in [head] + body) for i in range(len(head))]
    line = lambda r: "  ".join(c.ljust(w) for c, w in zip(r, widths))  # noqa: E731
    return "\n".join([line(head), "  ".join("-" * w for w in widths)] + [line(r) for r in body])
