"""The one import point of MuJoCo in qpservo, and the one place that converts camera frames.

``MUJOCO_GL`` defaults to ``egl`` (headless rendering) when unset, before MuJoCo is imported.
A MuJoCo camera looks along its -Z axis with Y up; the vision camera frame looks along +Z with Y
down: :math:`{}^wR_c = {}^wR_{c,\\mathrm{mj}}\\, \\mathrm{diag}(1, -1, -1)`.
"""

from __future__ import annotations

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from ..spatial import MJ_TO_VISION  # noqa: E402


def mujoco_camera_pose(data: mujoco.MjData, camera_id: int) -> np.ndarray:
    """Pose ``wMc`` (4, 4) of a MuJoCo camera, converted to the vision convention (+Z forward, Y down)."""
    M = np.eye(4)
    M[:3, :3] = data.cam_xmat[camera_id].reshape(3, 3) @ MJ_TO_VISION
    M[:3, 3] = data.cam_xpos[camera_id]
    return M


__all__ = ["mujoco", "MJ_TO_VISION", "mujoco_camera_pose"]
