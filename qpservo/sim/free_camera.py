r"""Free-flying camera simulator, as ViSP ``vpSimulatorCamera``: :math:`{}^wM_c \leftarrow {}^wM_c \exp(v\,\Delta t)`."""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, as_pose
from ..errors import InvalidValueError
from ..spatial import integrate_twist, inverse


class FreeFlyingCamera:
    """A camera moved by a twist held constant over each sampling period.

    Args:
        wMc: initial camera pose in the world frame (4, 4). ViSP starts at the identity.
        dt: sampling period [s], > 0.
        max_translation: optional saturation of the translational speed [m/s]; ``None`` (default) leaves
            the twist as given.
        max_rotation: optional saturation of the rotational speed [rad/s].

    With saturation the whole twist is scaled by one factor so that no component exceeds its bound, as
    ViSP's ``vpRobot::saturateVelocities``.
    """

    def __init__(
        self,
        wMc=None,
        dt: float = 0.04,
        max_translation: float | None = None,
        max_rotation: float | None = None,
    ):
        self.wMc = np.eye(4) if wMc is None else as_pose("wMc", wMc).copy()
        if not np.isfinite(dt) or dt <= 0:
            raise InvalidValueError(f"dt must be finite and > 0 [s], got {dt}")
        for name, value in (("max_translation", max_translation), ("max_rotation", max_rotation)):
            if value is not None and (not np.isfinite(value) or value <= 0):
                raise InvalidValueError(f"{name} must be > 0 or None, got {value}")
        self.dt = float(dt)
        self.max_translation = max_translation
        self.max_rotation = max_rotation

    def saturate(self, v) -> np.ndarray:
        """The twist (6,) scaled so that no component exceeds its saturation bound."""
        v = as_finite("v", v, shape=(6,))
        if self.max_translation is None and self.max_rotation is None:
            return v
        bound = np.array([self.max_translation or np.inf] * 3 + [self.max_rotation or np.inf] * 3)
        speed = np.abs(v)
        over = speed > bound
        scale = float(np.min(bound[over] / speed[over])) if over.any() else 1.0
        return v * scale

    def apply(self, v) -> np.ndarray:
        """Apply the camera twist ``v`` (6,) [m/s, rad/s], expressed in the camera frame, for one period.

        Returns the new pose ``wMc`` (4, 4).
        """
        self.wMc = integrate_twist(self.wMc, self.saturate(v), self.dt)
        return self.wMc

    def cMo(self, wMo) -> np.ndarray:
        """Pose (4, 4) of an object at ``wMo`` in the current camera frame."""
        return inverse(self.wMc) @ np.asarray(wMo, dtype=float)
