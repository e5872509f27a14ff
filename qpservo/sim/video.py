"""Video of a run: the rendered camera view with the current (measured, green) and desired (red
crosses) features drawn, beside an external view of the robot. MP4 through OpenCV's VideoWriter
(``mp4v``); GIF through Pillow when no MP4 encoder opens."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from ..errors import InvalidValueError
from .loop import Record


def annotate(camera_rgb, uv, uv_desired, label: str = "") -> np.ndarray:
    """Camera image (H, W, 3) RGB with measured points ``uv`` (N, 2) [px] (green circles) and desired
    ones ``uv_desired`` (N, 2) [px] (red crosses, or ``None``); NaN rows are skipped."""
    img = np.ascontiguousarray(camera_rgb.copy())
    if uv_desired is not None:
        for u, v in uv_desired:
            if np.isfinite(u) and np.isfinite(v):
                cv2.drawMarker(img, (int(round(u)), int(round(v))), (255, 0, 0), cv2.MARKER_CROSS, 18, 2)
    for u, v in uv:
        if np.isfinite(u) and np.isfinite(v):
            cv2.circle(img, (int(round(u)), int(round(v))), 9, (0, 200, 0), 2)
    if label:
        cv2.putText(img, label, (10, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.7, (20, 20, 20), 2)
    return img


def compose_frames(rec: Record) -> list[np.ndarray]:
    """Side-by-side RGB frames (camera view | external view) of a record's kept frames."""
    out = []
    for t, cam, ext, uv in rec.frames:
        label = f"{rec.name}  t = {t:.2f} s"
        left = annotate(cam, uv, rec.uv_desired, label)
        if ext.shape[0] != left.shape[0]:
            ext = cv2.resize(ext, (int(ext.shape[1] * left.shape[0] / ext.shape[0]), left.shape[0]))
        out.append(np.hstack([left, ext]))
    return out


def write_video(frames: list[np.ndarray], path: str | Path, fps: float = 12.5) -> Path:
    """Write RGB frames (H, W, 3) to ``path`` (.mp4) at ``fps`` [1/s]; falls back to a GIF beside it if
    no MP4 encoder works. Returns the path written."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if not frames:
        raise InvalidValueError(f"no frames to write to {path}")
    h, w = frames[0].shape[:2]
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    if writer.isOpened():
        for f in frames:
            writer.write(cv2.cvtColor(f, cv2.COLOR_RGB2BGR))
        writer.release()
        if path.stat().st_size > 0:
            return path
    from PIL import Image

    gif = path.with_suffix(".gif")
    images = [Image.fromarray(f) for f in frames]
    images[0].save(gif, save_all=True, append_images=images[1:], duration=int(1000 / fps), loop=0)
    return gif
