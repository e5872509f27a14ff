r"""Example 9: a custom limit, the camera kept above a table, written as a ``Barrier`` subclass, in its
closed loop (eye-in-hand Panda, kinematic simulation: q integrated from the command, no physics).

A barrier supplies a quantity y(q), its Jacobian dy/dq and an interval [y_min, y_max]; the base class
turns them into the velocity-damper rows (docs/conventions.md, "Barrier (damper) limits")

.. math:: \gamma (y_{min} - y) \le dt\, \frac{\partial y}{\partial q}\, \dot q \le \gamma (y_{max} - y)

Here y is the camera's height z_c [m] in the robot base frame, dy/dq the z row (1, n) of its
``local_world_aligned`` Jacobian (the velocity of the frame's origin in base axes), and the interval
[z_table + clearance, inf): the camera stays ``clearance`` [m] above the table top at ``z_table`` [m].

The scene: a 10 cm square of four points lies on a table top at z = 0.10 m, 0.46 m below the camera at
home (which looks straight down). The goal is to see it from 0.20 m above the table; the limit keeps the
camera 0.25 m above it. Without the limit the camera converges at 0.20 m; with it the camera stops at
0.25 m, every step stays ``optimal`` (nothing gives way) and ``step.blocked`` / ``step.message`` say
that the task is blocked and by which row. Gain lambda = 1.0 [1/s], 50 Hz, 300 steps (6 s).

Measurements (--mode): ``geometric`` (the default) projects the four points with the camera model;
``image`` renders the camera's view in MuJoCo (the Panda of models/panda.xml at each integrated q,
with a grey table and four coloured discs, 8 mm in radius, at the points) and measures the discs'
centroids with ``qpservo.vision.colour_blobs``; both take the points' depths Z from the geometry. The
default 300 steps of both runs take about 6 s geometric and 45 s in image mode (one rendered frame per
step) on a 2-core VM.

Writes to --out: ``09_custom_limit.png`` (the camera's height above the table against the clearance
and the goal, and the pixel error, both runs) and ``09_custom_limit_metrics.json`` (per run: lowest
camera height above the table and its final one [m], final error [px], the last step's status, blocked
and message, the count of each status, the mode).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering (--mode image)

import numpy as np  # noqa: E402

import qpservo as qs  # noqa: E402
from qpservo.spatial import inverse  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser, save_figure  # noqa: E402  (--out, --steps, --mode)

Z_TABLE = 0.10  # table top height in the base frame [m]
CLEARANCE, GOAL = 0.25, 0.20  # the limit's clearance and the goal's height above the table [m]
SQUARE = np.array([[-0.05, -0.05, 0.0], [0.05, -0.05, 0.0], [0.05, 0.05, 0.0], [-0.05, 0.05, 0.0]])  # [m]
DT = 0.02  # control period [s]
STEPS = 300
DISCS = ((1, 0, 0, 1), (0, 1, 0, 1), (0, 0, 1, 1), (1, 1, 0, 1))  # red, green, blue, yellow: colour_blobs' order


class CameraAboveTable(qs.Barrier):
    """Keep the camera ``clearance`` [m] above a horizontal table top at height ``z_table`` [m].

    y = z_c(q) (1,) [m], dy/dq = row z of the camera's ``local_world_aligned`` Jacobian (1, n) [m/rad],
    interval [z_table + clearance, inf) (constant: built once).

    Args:
        z_table: height of the table top in the robot base frame [m].
        clearance: smallest height of the camera above it [m].
        frame: the robot frame kept above the table (the camera).
        gain: damper gain gamma in (0, 1].
    """

    unit = "m"  # the unit of y, used by QPStep.message

    def __init__(self, z_table: float, clearance: float, frame: str = "camera", gain: float = 0.5):
        super().__init__(gain=gain)  # Barrier keeps its gain (and soft, slack_weight) there
        self.frame, self.clearance = frame, float(clearance)
        self._y_min, self._y_max = np.array([z_table + clearance]), np.array([np.inf])

    def barrier(self, context):
        z = context.frame_pose(self.frame)[2, 3]  # through the robot object the law was given
        dz_dq = context.frame_jacobian(self.frame, "local_world_aligned")[2:3]
        return np.array([z]), dz_dq

    def interval(self, context):
        return self._y_min, self._y_max  # the same arrays every step (the base keeps gamma y_min)

    def row_label(self, row, context=None, side="upper"):
        return f"{self.name}[{self.frame} {self.clearance:g} m above the table]"


class RenderedView:
    """--mode image: the camera's view of the Panda at q above the table and its discs, measured by
    ``colour_blobs`` ((4, 2) pixels [px], NaN rows where a disc is not found)."""

    def __init__(self, robot, camera, wP):
        import mujoco

        spec = mujoco.MjSpec.from_file(str(qs.models.path("panda")))
        world = spec.worldbody
        world.add_light(pos=[0.4, 0.0, 1.5], dir=[0, 0, -1], diffuse=[0.6, 0.6, 0.6])
        centre = wP.mean(axis=0)
        world.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.3, 0.3, 0.01], rgba=[0.6, 0.6, 0.62, 1],
                       pos=[centre[0], centre[1], Z_TABLE - 0.0103], contype=0, conaffinity=0)
        for i, (p, rgba) in enumerate(zip(wP, DISCS)):  # thin discs, top face 0.2 mm above the table top
            spec.add_material(name=f"disc{i}", rgba=list(rgba), emission=0.6, specular=0.0)
            world.add_geom(type=mujoco.mjtGeom.mjGEOM_CYLINDER, size=[0.008, 0.0001, 0], material=f"disc{i}",
                           pos=[p[0], p[1], Z_TABLE + 0.0001], contype=0, conaffinity=0)
        self.mujoco, self.model = mujoco, spec.compile()
        self.data = mujoco.MjData(self.model)
        self.qpos = [self.model.joint(name).qposadr[0] for name in robot.joint_names]
        self.renderer = mujoco.Renderer(self.model, camera.height, camera.width)

    def __call__(self, q) -> np.ndarray:
        from qpservo.vision import colour_blobs

        self.data.qpos[self.qpos] = q
        self.mujoco.mj_forward(self.model, self.data)
        self.renderer.update_scene(self.data, camera="camera")
        uv, _ = colour_blobs(self.renderer.render())
        return uv + 0.5  # OpenCV's pixel centres -> qpservo's convention (docs/conventions.md, "Camera")

    def close(self):
        self.renderer.close()


def run(robot, limits, steps: int, mode: str = "geometric") -> dict:
    """The closed loop: measure the points, update the task, step, integrate q."""
    camera = qs.PinholeCamera()
    q = robot.q_home.copy()
    fMc_home = robot.fMc(q)
    wP = SQUARE + [fMc_home[0, 3], fMc_home[1, 3], Z_TABLE]  # the points on the table, below the camera [m]
    fMc_goal = fMc_home.copy()
    fMc_goal[2, 3] = Z_TABLE + GOAL  # the goal camera: 0.20 m above the table, straight above the square
    desired = qs.ImagePoint.from_points(qs.transform_points(inverse(fMc_goal), wP))
    q[6] += 0.3  # start turned about the optical axis [rad]
    law = qs.QPLaw(gain=1.0, dt=DT, limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                                            qs.FieldOfViewLimit(camera, margin=20.0), *limits])
    view = RenderedView(robot, camera, wP) if mode == "image" else None

    def measure(q) -> qs.ImagePoint | None:
        cP = qs.transform_points(inverse(robot.fMc(q)), wP)  # the points in the camera frame [m]
        if view is None:
            return qs.ImagePoint.from_points(cP)
        uv = view(q)
        if np.isnan(uv).any():
            return None
        x, y = camera.pixel_to_normalized(uv[:, 0], uv[:, 1])
        return qs.ImagePoint(x, y, cP[:, 2])

    task = qs.VisualTask()
    task.add(measure(q), desired)
    height, error_px, statuses = [], [], []
    status, blocked, message = "lost", False, "a disc is not found in the image"
    for _ in range(steps):
        seen = measure(q)
        height.append(robot.fMc(q)[2, 3] - Z_TABLE)
        if seen is None:  # a disc is not seen: stop the arm (q does not change) and look again
            status, blocked, message = "lost", False, "a disc is not found in the image"
        else:
            task.update(0, seen)
            step = law.step(task, robot, q)
            q = q + step.q_dot * law.dt
            status, blocked, message = step.status, bool(step.blocked), step.message
        error_px.append(camera.px * float(np.max(np.abs(task.error()))))
        statuses.append(status)
    height.append(robot.fMc(q)[2, 3] - Z_TABLE)  # after the last step
    if view is not None:
        view.close()
    counts = {s: statuses.count(s) for s in dict.fromkeys(statuses)}
    return {"lowest_above_table_m": min(height), "final_height_m": height[-1], "error_px": error_px[-1],
            "status": status, "statuses": counts, "blocked": blocked, "message": message,
            "height_m": height, "error_px_series": error_px}


def plot(results, path: Path, mode: str) -> Path:
    """The camera's height above the table and the pixel error of each run over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax_h, ax_e) = plt.subplots(1, 2, figsize=(11, 4))
    for r in results:
        h, e = np.asarray(r["height_m"]), np.asarray(r["error_px_series"])
        ax_h.plot(DT * np.arange(len(h)), h, label=r["name"])
        ax_e.semilogy(DT * np.arange(len(e)), e, label=r["name"])
    ax_h.axhline(CLEARANCE, color="tab:red", ls="--", lw=1, label=f"CameraAboveTable: {CLEARANCE:g} m")
    ax_h.axhline(GOAL, color="gray", ls=":", lw=1, label=f"goal: {GOAL:g} m")
    ax_h.set(xlabel="t [s]", ylabel="camera above the table [m]", title="the custom limit")
    ax_e.set(xlabel="t [s]", ylabel="feature error, px max |e| [px]", title="pixel error")
    for ax in (ax_h, ax_e):
        ax.legend(fontsize=8)
    return save_figure(fig, path, f"09: a Barrier keeps the camera above the table ({mode})")


def main(argv=None) -> list[dict]:
    args = parser(__doc__, mode="geometric", steps=STEPS, raw_description=True,
                  mode_help="measurements: geometric = the points projected by the camera model, image = "
                  "the discs at the points measured in MuJoCo's rendered images").parse_args(argv)
    steps = STEPS if args.steps is None else args.steps
    out = Path(args.out)
    robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
    results = []
    for name, limits in (("without the table", []), (f"with CameraAboveTable({CLEARANCE:g} m)",
                                                       [CameraAboveTable(Z_TABLE, clearance=CLEARANCE)])):
        r = dict(name=name, **run(robot, limits, steps, args.mode))
        print(f"{name}: camera at least {r['lowest_above_table_m']:.3f} m above the table, final error "
              f"{r['error_px']:.2f} px, last step: {r['message']}")
        results.append(r)
    print("wrote", plot(results, out / "09_custom_limit.png", args.mode))
    summary = [{k: v for k, v in r.items() if k not in ("height_m", "error_px_series")} | {"mode": args.mode}
               for r in results]
    path = out / "09_custom_limit_metrics.json"
    path.write_text(json.dumps(summary, indent=2) + "\n")
    print("wrote", path)
    return results


if __name__ == "__main__":
    main()
