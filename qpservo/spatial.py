r"""SE(3) helpers over pinocchio, in the frame conventions of docs/conventions.md
("Frames, poses and twists").

Symbols: ``aMb`` is the pose of frame b in frame a (4x4); a twist is ``v = (vx, vy, vz, wx, wy, wz)``
[m/s, rad/s], translation first, expressed in the frame it is named after.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ._validation import as_finite, as_pose, as_rotation
from .errors import InvalidValueError, NonFiniteError

#: Rotation between the vision camera frame (+Z along the optical axis, X right, Y down) and a MuJoCo
#: camera's frame (it looks along -Z with Y up): :math:`{}^wR_c = {}^wR_{c,\mathrm{mj}}\,
#: \mathrm{diag}(1, -1, -1)` (pi about X, its own inverse).
MJ_TO_VISION = np.diag([1.0, -1.0, -1.0])
MJ_TO_VISION.flags.writeable = False


def skew(w) -> np.ndarray:
    r"""Cross-product matrix :math:`[w]_\times` of a finite 3-vector, shape (3, 3)."""
    return pin.skew(as_finite("w", w, shape=(3,)))


def pose(R=None, t=None) -> np.ndarray:
    """Homogeneous (4, 4) transform from a rotation (3, 3) [default identity] and a translation (3,) [m]."""
    M = np.eye(4)
    if R is not None:
        M[:3, :3] = as_finite("R", R, shape=(3, 3))
    if t is not None:
        M[:3, 3] = as_finite("t", t, shape=(3,))
    return M


def pose_from_theta_u(t, theta_u) -> np.ndarray:
    r"""Homogeneous transform from a translation (3,) [m] and a rotation vector :math:`\theta u` (3,) [rad]."""
    return pose(pin.exp3(as_finite("theta_u", theta_u, shape=(3,))), t)


def inverse(aMb) -> np.ndarray:
    """Inverse of a homogeneous transform: ``bMa`` from ``aMb`` (4, 4) (pinocchio ``SE3.inverse``).

    Raises:
        InvalidShapeError: ``aMb`` not a (4, 4) homogeneous transform (rotation block with det +1).
        NonFiniteError: ``aMb`` not finite.
    """
    return pin.SE3(as_pose("aMb", aMb)).inverse().homogeneous


def twist_transform(aMb) -> np.ndarray:
    r"""Velocity twist transform ``aVb`` (6, 6) (Chaumette 2014, eq. 4).

    .. math:: {}^a V_b = \begin{bmatrix} {}^aR_b & [{}^at_b]_\times {}^aR_b \\ 0 & {}^aR_b \end{bmatrix}

    so that ``v_a = aVb @ v_b`` for twists ``(v, w)`` expressed in frames a and b. Identical to
    pinocchio's ``SE3(aMb).action``.
    """
    return pin.SE3(as_pose("aMb", aMb)).action


def exp6(v) -> np.ndarray:
    """SE(3) exponential of a twist (6,) [m, rad] as a (4, 4) transform (pinocchio ``exp6``).

    Raises:
        InvalidShapeError: ``v`` not (6,).
        NonFiniteError: ``v`` not finite.
    """
    return pin.exp6(as_finite("v", v, shape=(6,))).homogeneous


def log6(M) -> np.ndarray:
    """SE(3) logarithm of a (4, 4) transform as a twist (6,) [m, rad] (pinocchio ``log6``).

    Raises:
        InvalidShapeError: ``M`` not a (4, 4) homogeneous transform (rotation block with det +1).
        NonFiniteError: ``M`` not finite.
    """
    return pin.log6(pin.SE3(as_pose("M", M))).vector


def integrate_twist(wMc, v, dt: float) -> np.ndarray:
    r"""Advance a pose by a body twist held for ``dt`` seconds: :math:`{}^wM_c \exp(v\,dt)`.

    ``v`` (6,) is expressed in the moving frame c [m/s, rad/s]; ``dt`` [s] is finite (a negative one
    integrates backwards). Same as ViSP's ``vpExponentialMap::direct`` used by ``vpSimulatorCamera``.

    Raises:
        InvalidShapeError: ``wMc`` not a (4, 4) homogeneous transform (rotation block with det +1),
            ``v`` not (6,).
        NonFiniteError: ``wMc``, ``v`` or ``dt`` not finite.
        InvalidValueError: ``dt`` not a number.
    """
    wMc = as_pose("wMc", wMc)
    v = as_finite("v", v, shape=(6,))
    try:
        step = float(dt)
    except (TypeError, ValueError):
        raise InvalidValueError(f"dt [s] must be a finite number, got {dt!r}") from None
    if not math.isfinite(step):
        raise NonFiniteError(f"dt [s] must be finite, got {dt!r}")
    return wMc @ pin.exp6(v * step).homogeneous


def theta_u(R) -> np.ndarray:
    r"""Rotation vector :math:`\theta u` (3,) [rad] of a rotation matrix, theta in [0, pi] (pinocchio ``log3``).

    Raises:
        InvalidShapeError: ``R`` not (3, 3), not orthonormal (to 1e-5) or a reflection (det -1).
        NonFiniteError: ``R`` not finite.
    """
    return pin.log3(as_rotation("R", R))
