"""Example 7: mink's differential IK drives the Panda with qpservo's visual task and field-of-view limit,
in MuJoCo physics (velocity actuators, 2 ms physics steps, the camera and the IK at 50 Hz).

Every control step calls ``mink.solve_ik`` (DAQP, damping mu = 1e-4) with
  - ``qpservo.mink.ImageFeatureTask``: PBVS on the ArUco marker (cdMc translation + theta-u of the
    marker pose measured by solvePnP in image mode), mink gain alpha = lambda dt = 1.2 [1/s] x 0.02 [s];
  - mink's ``PostureTask`` towards home, cost 1e-3 [1/rad];
  - mink's ``ConfigurationLimit`` (damper gain 0.5 [-]) and ``VelocityLimit`` (the actuators' v_max
    [rad/s]);
  - mink's ``CollisionAvoidanceLimit`` between the camera housing and a ball obstacle added beside its
    path (damper gain 0.3 [-] per step, kept 2 cm apart, active within 10 cm);
  - ``qpservo.mink.FieldOfViewLimit`` on the four marker corners (margin 20 px, damper gain 0.5 [-]),
    in the second run only.

From the start of ``panda_pbvs`` (camera rotated 145 deg, marker off-centre) the straight PBVS path
drives the marker corners out of the image (in image mode the detector loses the marker at 0.1 s and
the run stops after 1 s without a measurement); with the field-of-view limit they stay 20 px inside
the image (21.1 px at worst here) and the servo converges (below 1 px at 5.46 s, 0.23 px at 8 s). That
detour brings the camera to the ball, and the collision limit holds it 1.9 cm away at the closest
(the velocity actuators lag the command by a few mm; without the limit the housing hits the ball).
Writes ``07_mink_fov.png`` (image trajectories, errors, camera twist, joints), ``07_mink_fov_obstacle.png``
(camera-obstacle distance) and ``07_mink_fov.mp4`` (camera view beside an external view) to ``--out``.
"""

from __future__ import annotations

import os
import sys
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before mink imports MuJoCo

import matplotlib  # noqa: E402

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import mink  # noqa: E402
import numpy as np  # noqa: E402

from qpservo.mink import FieldOfViewLimit, ImageFeatureTask  # noqa: E402
from qpservo.sim._mujoco import mujoco  # noqa: E402
from qpservo.sim.controllers import Command  # noqa: E402
from qpservo.sim.loop import run_servo  # noqa: E402
from qpservo.sim.measurement import Sensor, make_measurement  # noqa: E402
from qpservo.sim.metrics import compute_metrics, format_table  # noqa: E402
from qpservo.sim.plots import plot_runs  # noqa: E402
from qpservo.sim.scenarios import prepare, scenario  # noqa: E402
from qpservo.sim.video import compose_frames, write_video  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser  # noqa: E402

SCENARIO = "panda_pbvs"
GAIN = 1.2  # lambda [1/s]; mink's task gain is lambda dt [-]
DAMPING = 1e-4  # mink's damping = QPLaw's mu [-]
POSTURE_COST = 1e-3  # [1/rad]
JOINT_GAIN = 0.5  # ConfigurationLimit damper gain [-]
FOV_MARGIN, FOV_GAIN = 20.0, 0.5  # [px], [-]
OBSTACLE = dict(center=(0.525, -0.021, 0.58), radius=0.05)  # ball beside the camera's path [m]
COLLISION_GAIN = 0.3  # damper gain gamma [-] of the camera-obstacle distance
# mink 1.3's CollisionAvoidanceLimit bounds the normal displacement n^T J dq [m] by gain (d - d_min) / dt,
# a bound in [m/s] on a displacement: passing gain = gamma dt gives the damper gamma (d - d_min) [m] per
# step, as ConfigurationLimit's and FieldOfViewLimit's gains.
COLLISION = dict(minimum_distance_from_collisions=0.02, collision_detection_distance=0.10)  # [m], [m]
CAMERA_GEOM = "camera_housing"
CONTACT_BIT = 2  # contype / conaffinity bit shared by the camera housing and the obstacle only


def add_obstacle(scene, center, radius: float) -> None:
    """Recompile ``scene`` with a ball ``obstacle`` (centre (3,) [m], radius [m]) that collides with the
    camera housing only (robot geoms carry no contact bits in the shipped models: the housing gets one)."""
    spec = mujoco.MjSpec.from_file(str(scene.path))
    spec.worldbody.add_geom(name="obstacle", type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius, 0, 0], pos=center,
                            rgba=[0.85, 0.35, 0.1, 0.6], contype=CONTACT_BIT, conaffinity=CONTACT_BIT)
    housing = spec.geom(CAMERA_GEOM)
    housing.contype = housing.conaffinity = CONTACT_BIT
    mocap = scene.data.mocap_pos.copy(), scene.data.mocap_quat.copy()  # the target the scenario placed
    scene.model = spec.compile()
    scene.data = mujoco.MjData(scene.model)
    scene.data.mocap_pos[:], scene.data.mocap_quat[:] = mocap
    scene.forward()


class MinkController:
    """One ``mink.solve_ik`` per control step on the scene's model (``controller(task, robot, q,
    keep_visible) -> Command``, the interface of ``qpservo.sim.loop.run_servo``).

    Args:
        model: the scene's MuJoCo model (robot, target, obstacle); joint_names: the robot's joints.
        camera: intrinsics [px]; dt: control period [s]; fov: add the field-of-view limit.
    """

    name = "mink"

    def __init__(self, model, joint_names, camera, dt: float, fov: bool):
        self.model, self.dt = model, dt
        self.configuration = mink.Configuration(model)
        self.qadr = [int(model.joint(n).qposadr[0]) for n in joint_names]
        self.dofadr = [int(model.joint(n).dofadr[0]) for n in joint_names]
        self.task = None
        self.posture = mink.PostureTask(model, cost=POSTURE_COST)
        self.posture.set_target(model.key("home").qpos)
        v_max = {n: float(model.actuator(n).ctrlrange[1]) for n in joint_names}  # [rad/s]
        self.fov_limit = FieldOfViewLimit(camera, "camera", margin=FOV_MARGIN, gain=FOV_GAIN)
        self.limits = [mink.ConfigurationLimit(model, gain=JOINT_GAIN), mink.VelocityLimit(model, v_max),
                       mink.CollisionAvoidanceLimit(model, [([CAMERA_GEOM], ["obstacle"])], gain=COLLISION_GAIN * dt,
                                                    **COLLISION)]
        if fov:
            self.limits.append(self.fov_limit)

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None) -> Command:
        t0 = time.perf_counter()
        qpos = self.configuration.q
        qpos[self.qadr] = q
        self.configuration.update(qpos)
        if self.task is None:
            self.task = ImageFeatureTask(task, "camera", gain=GAIN * self.dt)
        self.task.visual_task = task  # this step's measured features
        self.fov_limit.track(keep_visible)  # the marker corners
        try:
            v = mink.solve_ik(self.configuration, [self.task, self.posture], self.dt, "daqp", damping=DAMPING,
                              limits=self.limits)
            status = "optimal"
        except mink.NoSolutionFound:
            v, status = np.zeros(self.model.nv), "infeasible"
        return Command(v[self.dofadr], status, solve_time=time.perf_counter() - t0)


def run(label: str, fov: bool, args):
    """One closed loop from the scenario's start: ``(record, metrics, camera-obstacle distances)``."""
    sc = scenario(SCENARIO)
    setup = prepare(sc)
    add_obstacle(setup.scene, **OBSTACLE)
    builder = sc.builder(setup.camera, true_camera=setup.camera)
    builder.set_desired(setup.cdMo, setup.truth.oP)
    sensor = Sensor(make_measurement(args.mode, setup.scene, sc.kind, setup.camera, sc.camera_name, sc.target_body))
    dt = 1.0 / sc.control_rate
    controller = MinkController(setup.scene.model, setup.robot.joint_names, setup.camera, dt, fov)
    rec = run_servo(setup.scene, setup.robot, controller, sensor, builder, setup.q0, args.steps or sc.steps,
                    sc.control_rate, truth=setup.truth, uv_desired=setup.uv_desired,
                    video_every=4 if args.video else 0, external_view=sc.external_view, name=label)
    setup.scene.close()
    return rec, compute_metrics(rec, sc.threshold_px), obstacle_distances(setup.scene.model, setup.robot.joint_names, rec.q)


def obstacle_distances(model, joint_names, qs) -> np.ndarray:
    """Distance [m] between the camera housing and the obstacle at each recorded q (n,) [rad]."""
    data = mujoco.MjData(model)
    qadr = [int(model.joint(n).qposadr[0]) for n in joint_names]
    ids = (model.geom(CAMERA_GEOM).id, model.geom("obstacle").id)
    out = []
    for q in qs:
        data.qpos[qadr] = q
        mujoco.mj_kinematics(model, data)
        out.append(mujoco.mj_geomDistance(model, data, *ids, 1.0, None))
    return np.asarray(out)


def plot_distances(runs, path: Path) -> Path:
    fig, ax = plt.subplots(figsize=(7, 3.5))
    for rec, _, dist in runs:
        ax.plot(rec.t, dist, label=rec.name)
    ax.axhline(COLLISION["minimum_distance_from_collisions"], color="tab:red", ls="--", lw=1, label="kept distance")
    ax.axhline(COLLISION["collision_detection_distance"], color="gray", ls=":", lw=1, label="limit active below")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("camera - obstacle [m]")
    ax.set_title("CollisionAvoidanceLimit: camera housing vs the ball")
    ax.legend(fontsize=8)
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path


def main(argv=None) -> list:
    p = parser(__doc__, mode="image")
    p.add_argument("--no-video", dest="video", action="store_false", help="skip the video")
    args = p.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    runs = [run("mink", False, args), run("mink + FieldOfViewLimit", True, args)]
    metrics = [m for _, m, _ in runs]
    print(format_table(metrics))
    for rec, _, dist in runs:
        print(f"{rec.name}: closest camera-obstacle distance {dist.min():.3f} m, statuses {sorted(set(rec.status))}")
    records = [rec for rec, _, _ in runs]
    written = [plot_runs(records, out / "07_mink_fov.png", fov_margin=FOV_MARGIN,
                         title=f"mink.solve_ik, PBVS, without / with the field-of-view limit ({args.mode})"),
               plot_distances(runs, out / "07_mink_fov_obstacle.png")]
    if args.video:
        frames = [f for rec in records for f in compose_frames(rec)]
        written.append(write_video(frames, out / "07_mink_fov.mp4", fps=scenario(SCENARIO).control_rate / 4))
    for path in written:
        print(f"wrote {path}")
    return metrics


if __name__ == "__main__":
    main()
