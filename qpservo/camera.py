r"""Pinhole camera model: intrinsics, pixel <-> normalized coordinates, projection, image bounds.

Normalized coordinates :math:`x = X/Z,\ y = Y/Z`; pixels :math:`u = u_0 + p_x x,\ v = v_0 + p_y y`
(no distortion). The camera frame looks along +Z with X right and Y down (vision convention).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ._validation import as_finite, positive_depth
from .errors import InvalidShapeError, InvalidValueError


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of a pinhole camera.

    Attributes:
        width, height: image size [px].
        px, py: focal lengths [px] (focal length divided by the pixel size).
        u0, v0: principal point [px].
    """

    width: int = 640
    height: int = 480
    px: float = 600.0
    py: float = 600.0
    u0: float = 320.0
    v0: float = 240.0

    def __post_init__(self):
        for name in ("width", "height", "px", "py"):
            value = getattr(self, name)
            if not np.isfinite(value) or value <= 0:
                raise InvalidValueError(f"PinholeCamera.{name} must be finite and > 0, got {value}")
        for name in ("u0", "v0"):
            if not np.isfinite(getattr(self, name)):
                raise InvalidValueError(
                    f"PinholeCamera.{name} must be finite, got {getattr(self, name)}"
                )

    @classmethod
    def from_fovy(cls, fovy: float, width: int = 640, height: int = 480) -> PinholeCamera:
        """The camera of a vertical field of view ``fovy`` [deg] in (0, 180) and square pixels, its
        principal point at the image centre, as a MuJoCo ``<camera fovy=...>`` renders a ``width`` x
        ``height`` image: ``px = py = (height / 2) / tan(fovy / 2)`` (the simulator's
        :meth:`~qpservo.sim.scene.Scene.camera_intrinsics` reads a model's camera so)."""
        try:
            angle = float(fovy)
        except (TypeError, ValueError):
            angle = float("nan")
        if not 0.0 < angle < 180.0:  # NaN fails too
            raise InvalidValueError(f"fovy must be in (0, 180) deg, got {fovy!r}")
        f = 0.5 * height / np.tan(0.5 * np.radians(angle))
        return cls(width=width, height=height, px=f, py=f, u0=0.5 * width, v0=0.5 * height)

    @property
    def K(self) -> np.ndarray:
        """Intrinsic matrix (3, 3)."""
        return np.array([[self.px, 0.0, self.u0], [0.0, self.py, self.v0], [0.0, 0.0, 1.0]])

    @property
    def fovy(self) -> float:
        """Vertical field of view [deg], as MuJoCo's camera ``fovy`` (assumes v0 = height / 2)."""
        return float(np.degrees(2.0 * np.arctan(0.5 * self.height / self.py)))

    def pixel_to_normalized(self, u, v) -> tuple[np.ndarray, np.ndarray]:
        """Normalized coordinates (x, y) [-] of pixel coordinates (u, v) [px]."""
        u = as_finite("u", u)
        v = as_finite("v", v)
        return (u - self.u0) / self.px, (v - self.v0) / self.py

    def normalized_to_pixel(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """Pixel coordinates (u, v) [px] of normalized coordinates (x, y) [-]."""
        x = as_finite("x", x)
        y = as_finite("y", y)
        return self.u0 + self.px * x, self.v0 + self.py * y

    def project(self, cP) -> np.ndarray:
        """Pixel coordinates (N, 2) [px] of camera-frame points ``cP`` (N, 3) [m], all with Z > 0."""
        cP = as_finite("cP", cP, shape=(None, 3))
        Z = positive_depth("Z", cP[:, 2])
        u, v = self.normalized_to_pixel(cP[:, 0] / Z, cP[:, 1] / Z)
        return np.column_stack([u, v])

    def bounds(self, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Pixel rectangle ``(lower (2,), upper (2,))`` [px] of the image shrunk by ``margin`` [px].

        The rectangle is ``[margin, width - 1 - margin]`` by ``[margin, height - 1 - margin]``: the
        range of pixel indices 0 to ``width - 1``, as ViSP's. With the pixel convention (pixel i covers
        ``[i, i + 1)``, docs/conventions.md) the image spans ``[0, width)``, so the right and bottom
        sides are 1 px inside the image's edges: conservative by 1 px there.
        """
        margin = float(margin)
        if not np.isfinite(margin) or margin < 0 or 2 * margin >= min(self.width, self.height) - 1:
            raise InvalidValueError(
                f"margin must be in [0, {(min(self.width, self.height) - 1) / 2}) px, got {margin}"
            )
        lower = np.array([margin, margin])
        upper = np.array([self.width - 1 - margin, self.height - 1 - margin])
        return lower, upper

    def margin_px(self, uv) -> np.ndarray:
        """Signed distance [px] of each pixel ``uv`` (N, 2) (or one (2,)) to the image border, shape
        (N,) (or a float): ``min(u, W - 1 - u, v, H - 1 - v)``, the distance to the nearest side of
        the rectangle ``bounds(0)``; > 0 inside, 0 on the border, < 0 outside (then minus the distance
        past the nearest violated side, along u or v). A point is inside ``bounds(m)`` exactly when its
        margin is >= m: this is the margin the field-of-view limit keeps (the demo's "worst
        field-of-view margin")."""
        arr = as_finite("uv", uv)
        one = arr.shape == (2,)
        arr = np.atleast_2d(arr)
        if arr.ndim != 2 or arr.shape[1] != 2:
            raise InvalidShapeError(f"uv must have shape (N, 2) or (2,) [px], got {np.shape(uv)}")
        u, v = arr[:, 0], arr[:, 1]
        m = np.minimum(np.minimum(u, self.width - 1 - u), np.minimum(v, self.height - 1 - v))
        return float(m[0]) if one else m

    def contains(self, uv, margin: float = 0.0) -> np.ndarray:
        """Whether each pixel (N, 2) lies inside the image shrunk by ``margin`` [px], shape (N,)."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        lower, upper = self.bounds(margin)
        return np.all((uv >= lower) & (uv <= upper), axis=1)
