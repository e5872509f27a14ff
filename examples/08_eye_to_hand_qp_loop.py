"""Example 8: eye-to-hand with the QP law, written as the plain loop a user writes (MuJoCo, OpenCV and
the public qpservo API only, none of qpservo.sim's harness).

A fixed camera (the ``fixed_camera`` body of ``models/panda_eye_to_hand.xml``, 640 x 480 px,
px = py = 600 px) watches the four coloured discs on the Panda's flange (sites ``marker0..3``: red,
green, blue, yellow). Each control step, at 50 Hz:

1. markers: the discs' centroids (u, v) [px], found by ``qpservo.vision.colour_blobs`` in the image
   MuJoCo renders (``--mode geometric``: the sites projected by the camera model instead);
2. features: the normalized coordinates ``x = (u - u0) / px``, ``y = (v - v0) / py`` [-]
   (``camera.pixel_to_normalized``) and the depths Z [m] the robot model predicts for the sites, as one
   ``ImagePoint`` of four points;
3. step: ``QPLaw.step`` with ``eye_to_hand_fMc``, the camera's pose in the robot base frame (task
   Jacobian ``J = -L cVf fVe eJe``, Chaumette 2014, eq. 5), gain lambda = 1.0 [1/s], under the joint
   position dampers, the joint velocity box and the field of view (20 px margin); the command [rad/s]
   goes to the velocity actuators and MuJoCo integrates the physics for one period.

The goal is the image of the discs at the robot's home pose; the start is home offset by
(0.25, 0.15, -0.2, 0.2, 0.2, -0.2, 0.4) rad. Prints the pixel error, the smallest distance of a disc to
the image border [px] and the step's message every 25 steps, then the final values. Writes to --out
(default examples/out/): ``08_eye_to_hand_qp_loop.png`` (the discs' image paths inside the image and its
20 px band, the pixel error, the smallest disc-to-border margin against the 20 px of the field-of-view
limit, and the smallest joint-to-limit margin, over time) and ``08_eye_to_hand_qp_loop_metrics.json``
(mode, steps, final error [px], worst border margin [px], worst joint margin [rad], statuses).

Loading the scene with ``camera_frame="fixed_camera"`` gives the camera's pose from the model
(``robot.fMc(q)``, the same at every q since no joint moves it); without ``eye_to_hand_fMc`` the law
refuses that camera ("for a fixed camera pass eye_to_hand_fMc").
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")  # headless rendering, before MuJoCo is imported

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

import qpservo as qs  # noqa: E402
from qpservo.spatial import inverse  # noqa: E402
from qpservo.vision import colour_blobs  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _common import parser, save_figure  # noqa: E402  (--out, --steps, --mode)

MARKERS = ("marker0", "marker1", "marker2", "marker3")  # red, green, blue, yellow: colour_blobs' order
START = np.array([0.25, 0.15, -0.2, 0.2, 0.2, -0.2, 0.4])  # offset from home [rad]
DT = 0.02  # control period [s] (50 Hz)
STEPS = 300
MARGIN = 20.0  # field-of-view margin [px]
NAME = "08_eye_to_hand_qp_loop"


def measure_pixels(mode, renderer, model, data, camera, cMf) -> np.ndarray:
    """(4, 2) pixels of the discs [px] (NaN rows where a disc is not found)."""
    if mode == "image":
        renderer.update_scene(data, camera="fixed_camera")
        uv, _ = colour_blobs(renderer.render())
        return uv + 0.5  # OpenCV's pixel centres -> qpservo's convention (docs/conventions.md, "Camera")
    sites = np.array([data.site(name).xpos for name in MARKERS])  # [m], world = robot base
    return camera.project(qs.transform_points(cMf, sites))


def main(argv=None) -> dict:
    args = parser(__doc__, mode="image", steps=STEPS, raw_description=True,
                  mode_help="markers: image = the discs found in MuJoCo's rendered images, geometric = the "
                  "sites projected by the camera model").parse_args(argv)
    steps = STEPS if args.steps is None else args.steps

    path = qs.models.path("panda_eye_to_hand")
    robot = qs.Robot.from_mjcf(path, camera_frame="fixed_camera")
    camera = qs.PinholeCamera(width=640, height=480, px=600.0, py=600.0, u0=320.0, v0=240.0)
    fMc = robot.fMc(robot.q_home)  # the fixed camera in the base frame [m]
    cMf = inverse(fMc)
    law = qs.QPLaw(gain=1.0, dt=DT, eye_to_hand_fMc=fMc,
                   limits=[qs.JointPositionLimit(robot), qs.JointVelocityLimit(robot),
                           qs.FieldOfViewLimit(camera, margin=MARGIN)])

    def model_points(q) -> np.ndarray:
        """The sites in the camera frame (4, 3) [m] as the robot model predicts them at q."""
        return qs.transform_points(cMf, np.array([robot.frame_pose(q, name)[:3, 3] for name in MARKERS]))

    desired = qs.ImagePoint.from_points(model_points(robot.q_home))
    uv_desired = desired.pixels(camera)

    model = mujoco.MjModel.from_xml_path(str(path))
    data = mujoco.MjData(model)
    qpos = [model.joint(name).qposadr[0] for name in robot.joint_names]
    ctrl = [model.actuator(name).id for name in robot.joint_names]  # velocity actuators, named after the joints
    data.qpos[qpos] = robot.q_home + START
    mujoco.mj_forward(model, data)
    renderer = mujoco.Renderer(model, camera.height, camera.width) if args.mode == "image" else None
    substeps = round(DT / model.opt.timestep)

    task = qs.VisualTask()
    task.add(desired, desired)
    error_px = margin = worst_margin = np.nan
    statuses, series = [], {"uv": [], "error_px": [], "margin_px": [], "joint_margin_rad": []}
    for k in range(steps):
        q = data.qpos[qpos].copy()
        uv = measure_pixels(args.mode, renderer, model, data, camera, cMf)  # 1. markers [px]
        if np.isnan(uv).any():  # a disc is not seen: stop the arm and look again
            q_dot, status, message = np.zeros(robot.nq), "lost", "a disc is not found in the image"
        else:
            x, y = camera.pixel_to_normalized(uv[:, 0], uv[:, 1])  # 2. features
            task.update(0, qs.ImagePoint(x, y, model_points(q)[:, 2]))
            step = law.step(task, robot, q)  # 3. the QP step
            q_dot, status, message = step.q_dot, step.status, step.message
            error_px = float(np.max(np.linalg.norm(uv - uv_desired, axis=1)))
            margin = float(camera.margin_px(uv).min())
            worst_margin = margin if k == 0 else min(worst_margin, margin)
        statuses.append(status)
        series["uv"].append(uv)
        series["error_px"].append(np.nan if status == "lost" else error_px)  # no gap filled in the plot
        series["margin_px"].append(np.nan if status == "lost" else margin)
        series["joint_margin_rad"].append(float(np.min(np.minimum(q - robot.q_min, robot.q_max - q))))
        if k % 25 == 0:
            print(f"step {k:3d}: error {error_px:7.2f} px, border margin {margin:6.1f} px, {message}")
        data.ctrl[ctrl] = q_dot  # [rad/s]
        for _ in range(substeps):
            mujoco.mj_step(model, data)
    if renderer is not None:
        renderer.close()
    counts = {s: statuses.count(s) for s in dict.fromkeys(statuses)}
    print(f"final error {error_px:.3f} px after {steps} steps; worst border margin {worst_margin:.1f} px; "
          f"statuses {counts}")
    result = {"mode": args.mode, "steps": steps, "dt_s": DT, "error_px": error_px, "worst_margin_px": worst_margin,
              "fov_margin_px": MARGIN, "worst_joint_margin_rad": min(series["joint_margin_rad"], default=np.nan),
              "statuses": counts}
    out = Path(args.out)
    print("wrote", plot(series, camera, uv_desired, out / f"{NAME}.png", args.mode))
    path = out / f"{NAME}_metrics.json"
    path.write_text(json.dumps({k: None if isinstance(v, float) and not np.isfinite(v) else v
                                for k, v in result.items()}, indent=2) + "\n")
    print("wrote", path)
    return result


def plot(series, camera, uv_desired, path: Path, mode: str) -> Path:
    """The discs' image paths, the pixel error, the border margin and the joint margin over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    uv = np.asarray(series["uv"])  # (steps, 4, 2) [px]
    t = DT * np.arange(len(uv))
    fig, axes = plt.subplots(2, 2, figsize=(11, 7.5))
    ax = axes[0, 0]
    w, h = camera.width, camera.height
    ax.plot([0, w, w, 0, 0], [0, 0, h, h, 0], color="k", lw=1)
    ax.plot(np.array([0, w, w, 0, 0]) + MARGIN * np.array([1, -1, -1, 1, 1]),
            np.array([0, 0, h, h, 0]) + MARGIN * np.array([1, 1, -1, -1, 1]), color="tab:red", ls="--", lw=1,
            label=f"{MARGIN:g} px inside")
    for i, colour in enumerate(("red", "green", "blue", "gold")):
        ax.plot(uv[:, i, 0], uv[:, i, 1], color=colour, lw=1)
        ax.plot(*uv[0, i], "o", color=colour, mfc="none")
        ax.plot(*uv_desired[i], "x", color=colour)
    ax.set(xlim=(-10, w + 10), ylim=(h + 10, -10), aspect="equal", xlabel="u [px]", ylabel="v [px]",
           title="discs in the image (o start, x goal)")
    ax.legend(fontsize=8, loc="lower right")
    axes[0, 1].semilogy(t, series["error_px"])
    axes[0, 1].set(xlabel="t [s]", ylabel="largest disc error [px]", title="pixel error")
    axes[1, 0].plot(t, series["margin_px"], label="smallest disc margin")
    axes[1, 0].axhline(MARGIN, color="tab:red", ls="--", lw=1, label=f"FieldOfViewLimit: {MARGIN:g} px")
    axes[1, 0].set(xlabel="t [s]", ylabel="distance to the image border [px]", title="field of view", ylim=(0, None))
    axes[1, 0].legend(fontsize=8)
    axes[1, 1].plot(t, series["joint_margin_rad"])
    axes[1, 1].axhline(0.0, color="tab:red", ls="--", lw=1)
    axes[1, 1].set(xlabel="t [s]", ylabel="smallest joint-to-limit distance [rad]", title="joint limits")
    return save_figure(fig, path, f"08: eye-to-hand QP loop ({mode})")


if __name__ == "__main__":
    main()
