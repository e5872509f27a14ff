r"""Pose features for position-based visual servoing: translation and theta-u rotation.

The camera twist v moves the current camera c, so (docs/conventions.md, "Frames, poses and
twists") :math:`{}^{c^*}M_{c'} =
{}^{c^*}M_c \exp(v\,dt)`, :math:`{}^{c'}M_o = \exp(v\,dt)^{-1}\,{}^cM_o` and
:math:`{}^{c'}M_{c^*} = \exp(v\,dt)^{-1}\,{}^cM_{c^*}`.

Source: Chaumette & Hutchinson 2006, section V; Malis, Chaumette & Boudet 1999; ViSP
``vpFeatureTranslation`` and ``vpFeatureThetaU::interaction``
(modules/visual_features/src/visual-feature/vpFeatureThetaU.cpp).
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pinocchio as pin

from .._validation import as_finite, as_pose, as_rotation
from ..errors import InvalidShapeError, QpServoError, UnknownOptionError
from .base import Feature


def _rotation(name: str, M) -> np.ndarray:
    """The rotation block of a (4, 4) pose, or a (3, 3) rotation checked orthonormal."""
    arr = as_finite(name, M)
    if arr.shape == (4, 4):
        return as_pose(name, arr)[:3, :3].copy()
    if arr.shape == (3, 3):
        return as_rotation(name, arr).copy()
    raise InvalidShapeError(
        f"{name} must be a (4, 4) pose or a (3, 3) rotation, got shape {arr.shape}"
    )


class Translation(Feature):
    r"""Translation :math:`s = t` (3,) [m] of a pose, as ViSP ``vpFeatureTranslation``.

    ========  =======================================  =========================  ============
    kind      pose ``M``                               :math:`L` (3, 6)           :math:`s^*`
    ========  =======================================  =========================  ============
    ``cdMc``  current camera in the desired camera     :math:`[{}^{c^*}R_c,\ 0]`  0
    ``cMcd``  desired camera in the current camera     :math:`[-I_3,\ [t]_\times]`  0
    ``cMo``   object in the current camera             :math:`[-I_3,\ [t]_\times]`  from ``cdMo``
    ========  =======================================  =========================  ============

    For ``cMo`` give the desired as ``Translation.from_pose(cdMo, kind="cMo")``.
    """

    KINDS: ClassVar[tuple[str, ...]] = ("cdMc", "cMcd", "cMo")

    def __init__(self, M, kind: str = "cdMc"):
        if kind not in self.KINDS:
            raise UnknownOptionError("Translation kind", kind, self.KINDS)
        self.M = as_pose("M", M).copy()
        self.kind = kind

    @classmethod
    def from_pose(cls, M, kind: str = "cdMc") -> Translation:
        """Translation feature of the (4, 4) pose ``M`` of the given ``kind`` (see the class table)."""
        return cls(M, kind)

    def _signature(self) -> dict[str, object]:
        return {"kind": self.kind}

    @property
    def value(self) -> np.ndarray:
        """Translation t (3,) [m]."""
        return self.M[:3, 3].copy()

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrix (3, 6)."""
        L = np.zeros((3, 6))
        if self.kind == "cdMc":
            L[:, :3] = self.M[:3, :3]
        else:
            L[:, :3] = -np.eye(3)
            L[:, 3:] = pin.skew(self.M[:3, 3])
        return L

    def zero_desired(self) -> Translation:
        """s* = 0 (the identity pose) for ``cdMc`` and ``cMcd``; ``cMo`` needs ``from_pose(cdMo, "cMo")``."""
        if self.kind == "cMo":
            raise QpServoError(
                "Translation of kind 'cMo' needs an explicit desired feature: "
                "Translation.from_pose(cdMo, kind='cMo')"
            )
        return Translation(np.eye(4), self.kind)


class ThetaU(Feature):
    r"""Rotation vector :math:`s = \theta u` (3,) [rad] of ``cdRc`` or ``cRcd``, as ViSP ``vpFeatureThetaU``.

    :math:`\theta u` is pinocchio's ``log3`` (theta in [0, pi]); its desired value is 0.
    :math:`L = [0_3,\ L_\omega]` with, for ``cdRc``,

    .. math:: L_\omega = I_3 + \frac{\theta}{2}[u]_\times
                        + \Big(1 - \frac{\operatorname{sinc}\theta}{\operatorname{sinc}^2(\theta/2)}\Big)[u]_\times^2

    (pinocchio's ``Jlog3``), and for ``cRcd``
    :math:`L_\omega = \frac{\theta}{2}[u]_\times - I_3 - (1 - \operatorname{sinc}\theta / \operatorname{sinc}^2(\theta/2))[u]_\times^2`.
    Singular at theta = pi. The error is plain :math:`\theta u - 0` (no wrapping, as ViSP).

    Args:
        M: the (4, 4) pose ``cdMc`` / ``cMcd`` or its (3, 3) rotation.
        kind: ``"cdRc"`` or ``"cRcd"``.
    """

    KINDS: ClassVar[tuple[str, ...]] = ("cdRc", "cRcd")

    def __init__(self, M, kind: str = "cdRc"):
        if kind not in self.KINDS:
            raise UnknownOptionError("ThetaU kind", kind, self.KINDS)
        self.R = _rotation("M", M)
        self.kind = kind
        self._tu = pin.log3(self.R)

    @classmethod
    def from_pose(cls, M, kind: str = "cdRc") -> ThetaU:
        """Theta-u feature of the pose (4, 4) or rotation (3, 3) ``M`` (``cdMc`` for ``cdRc``, ``cMcd`` for ``cRcd``)."""
        return cls(M, kind)

    def _signature(self) -> dict[str, object]:
        return {"kind": self.kind}

    @property
    def value(self) -> np.ndarray:
        r""":math:`\theta u` (3,) [rad]."""
        return self._tu.copy()

    def interaction_matrix(self) -> np.ndarray:
        """Interaction matrix (3, 6): zero translational block."""
        tu = self._tu
        theta = float(np.linalg.norm(tu))
        U2 = np.eye(3)
        if theta >= 1e-6:
            su = pin.skew(tu / theta)
            sinc = np.sinc(theta / np.pi)  # numpy's sinc is sin(pi x)/(pi x)
            sinc_half = np.sinc(theta / (2.0 * np.pi))
            U2 = U2 + (1.0 - sinc / sinc_half**2) * su @ su
        half = pin.skew(0.5 * tu)
        L = np.zeros((3, 6))
        L[:, 3:] = half + U2 if self.kind == "cdRc" else half - U2
        return L

    def zero_desired(self) -> ThetaU:
        """s* = 0: the identity rotation."""
        return ThetaU(np.eye(3), self.kind)
