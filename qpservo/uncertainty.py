r"""Stated calibration and depth uncertainty, and the pixel bounds it implies for the visibility rows.

The controller computes every image-point row from what it believes: its intrinsics
:math:`(p_x, p_y, u_0, v_0)`, the depth Z of each point and the camera twist :math:`v = J_c \dot q`
through its hand-eye (eye-in-hand) or camera-extrinsics (eye-to-hand) transform. An
:class:`Uncertainty` states how far the truth may be from that belief:

- ``focal`` f (relative): the believed focal lengths are the true ones times :math:`1 + \epsilon`,
  :math:`|\epsilon| \le f < 1`, so the true :math:`p'_x \in [p_x/(1+f),\ p_x/(1-f)]` (likewise
  :math:`p'_y`, independently);
- ``principal_point`` c [px]: :math:`|u'_0 - u_0| \le c`, :math:`|v'_0 - v_0| \le c`;
- ``depth`` d (relative): :math:`Z = Z'(1 + \epsilon)`, :math:`|\epsilon| \le d < 1`, so
  :math:`1/Z' \in [(1-d)/Z,\ (1+d)/Z]`;
- ``rotation`` r [rad] and ``translation`` t [m]: the believed camera frame b is the true one c moved
  by :math:`{}^cM_b = (R, t)` with rotation angle :math:`\le r` and :math:`\|t\| \le t`; the true
  twist is :math:`v' = {}^cV_b v`, so :math:`\|v'_l - v_l\| \le 2\sin(r/2)\|v_l\| + t\|\omega\|` and
  :math:`\|\omega' - \omega\| \le 2\sin(r/2)\|\omega\|`.

**Pixel rate of a point.** In pixels, with :math:`\bar u = u - u_0`, :math:`\bar v = v - v_0`, the
rate of a point's u is :math:`\dot u = g_u \cdot v` with

.. math::
    g_u = \big(-\tfrac{p_x}{Z},\ 0,\ \tfrac{\bar u}{Z},\ \tfrac{\bar u \bar v}{p_y},\
        -(p_x + \tfrac{\bar u^2}{p_x}),\ \tfrac{p_x}{p_y}\bar v\big), \quad
    g_v = \big(0,\ -\tfrac{p_y}{Z},\ \tfrac{\bar v}{Z},\ p_y + \tfrac{\bar v^2}{p_y},\
        -\tfrac{\bar u \bar v}{p_x},\ -\tfrac{p_y}{p_x}\bar u\big)

(:math:`p_x L_x` and :math:`p_y L_y` of the image point, Chaumette & Hutchinson 2006). The measured
pixel u is what it is; the principal point only changes :math:`\bar u`. Over the truth set, interval
arithmetic on these expressions gives, per coefficient, an interval :math:`[g'^-_k, g'^+_k]` that
contains the true :math:`g'_k`. Then, for every twist v,

.. math::
    |g' \cdot v' - g \cdot v| \le \sum_k \Delta_k |v_k| + \|\bar g'_l\|\,\|v'_l - v_l\|
        + \|\bar g'_\omega\|\,\|\omega' - \omega\|, \quad
    \Delta_k = \max(|g'^+_k - g_k|, |g'^-_k - g_k|), \quad \bar g'_k = \max(|g'^-_k|, |g'^+_k|)

(triangle and Cauchy-Schwarz inequalities): :meth:`Uncertainty.pixel_rate_bound` [px/s] for
component-wise bounds :math:`|v_k| \le \bar v_k` of the believed twist.

**Tightening of a damper row.** With a per-step prediction error :math:`|\delta| \le \bar\delta`
(:math:`\bar\delta = dt` times the rate bound) and the believed pixel within :math:`e` of the true one,
the row :math:`dt\,\dot u \le \gamma (u_{max} - b - u)` keeps the true point inside
:math:`u \le u_{max}` at every step when :math:`b = e + \bar\delta / \gamma`: the true distance
:math:`D = u_{max} - u'` obeys :math:`D_{k+1} \ge (1 - \gamma) D_k + \gamma b - \gamma e - \bar\delta
\ge (1-\gamma) D_k \ge 0` (see docs/conventions.md, "Constraints that hold for the real camera").
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from .errors import InvalidValueError

#: Largest relative focal or depth uncertainty a widening (:meth:`Uncertainty.widened`) reaches.
MAX_RELATIVE = 0.9


@dataclass(frozen=True)
class Uncertainty:
    """Bounds on how far the truth may be from the controller's belief (module docstring).

    Attributes:
        focal: relative focal-length error f in [0, 1): believed = true (1 + eps), |eps| <= f.
        principal_point: principal-point error [px], >= 0.
        depth: relative depth error d in [0, 1): believed Z = true Z (1 + eps), |eps| <= d.
        rotation: hand-eye / camera-extrinsics rotation error [rad], in [0, pi].
        translation: hand-eye / camera-extrinsics translation error [m], >= 0.
    """

    focal: float = 0.0
    principal_point: float = 0.0
    depth: float = 0.0
    rotation: float = 0.0
    translation: float = 0.0

    def __post_init__(self):
        for name in ("focal", "principal_point", "depth", "rotation", "translation"):
            value = getattr(self, name)
            try:
                number = float(value)
            except (TypeError, ValueError):
                number = float("nan")
            if not math.isfinite(number) or number < 0:
                raise InvalidValueError(f"Uncertainty.{name} must be finite and >= 0, got {value!r}")
            object.__setattr__(self, name, number)
        for name in ("focal", "depth"):
            if getattr(self, name) >= 1.0:
                raise InvalidValueError(
                    f"Uncertainty.{name} is relative (0.2 = +-20 %) and must be < 1, got {getattr(self, name)!r}")
        if self.rotation > math.pi:
            raise InvalidValueError(f"Uncertainty.rotation must be in [0, pi] rad, got {self.rotation!r}")

    @property
    def is_zero(self) -> bool:
        """Whether every bound is 0 (the belief is exact)."""
        return not (self.focal or self.principal_point or self.depth or self.rotation or self.translation)

    def widened(self, factor: float) -> Uncertainty:
        """Every bound times ``factor`` >= 1 (relative ones capped at :data:`MAX_RELATIVE`, the rotation
        at pi): what the innovation monitor uses when the measurements disagree with the bounds.

        A widening never narrows: a bound stated above its cap (a focal or depth error in
        [0.9, 1)) keeps its stated value."""
        try:
            number = float(factor)
        except (TypeError, ValueError):
            number = float("nan")
        if not math.isfinite(number) or number < 1.0:
            raise InvalidValueError(f"widening factor must be finite and >= 1, got {factor!r}")

        def wider(stated: float, cap: float) -> float:
            return max(stated, min(stated * number, cap))

        return replace(self, focal=wider(self.focal, MAX_RELATIVE),
                       principal_point=self.principal_point * number,
                       depth=wider(self.depth, MAX_RELATIVE),
                       rotation=wider(self.rotation, math.pi), translation=self.translation * number)

    # -- the bounds ----------------------------------------------------------------------------
    def coefficient_intervals(self, camera, uv, Z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The believed pixel-rate coefficients ``g`` (N, 2, 6) [px per (m or rad)] of points at pixels
        ``uv`` (N, 2) [px] with believed depths ``Z`` (N,) [m] through ``camera`` (the belief), and the
        interval ``(lo, hi)`` (N, 2, 6) that contains the true coefficients ``g'`` over the truth set."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        iZ = 1.0 / np.asarray(Z, dtype=float).reshape(-1)
        f, c, d = self.focal, self.principal_point, self.depth
        px, py = float(camera.px), float(camera.py)
        ub, vb = uv[:, 0] - camera.u0, uv[:, 1] - camera.v0
        zero = np.zeros_like(ub)
        g = np.stack([np.stack([-px * iZ, zero, ub * iZ, ub * vb / py, -(px + ub * ub / px), (px / py) * vb], axis=-1),
                      np.stack([zero, -py * iZ, vb * iZ, py + vb * vb / py, -ub * vb / px, -(py / px) * ub], axis=-1)],
                     axis=1)
        P = (np.full_like(ub, px / (1 + f)), np.full_like(ub, px / (1 - f)))
        Q = (np.full_like(ub, py / (1 + f)), np.full_like(ub, py / (1 - f)))
        lo, hi = _coefficients(P, Q, (ub - c, ub + c), (vb - c, vb + c), ((1 - d) * iZ, (1 + d) * iZ))
        return g, lo, hi

    def rate_terms(self, camera, uv, Z) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The parts of :meth:`pixel_rate_bound` that do not depend on the twist: :math:`\Delta` (N, 2, 6),
        :math:`\|\bar g'_l\|` and :math:`\|\bar g'_\omega\|` (N, 2) (compute once per step, bound many twists
        with :meth:`rate_bound_from`)."""
        g, lo, hi = self.coefficient_intervals(camera, uv, Z)
        delta = np.maximum(np.abs(hi - g), np.abs(lo - g))
        gmax = np.maximum(np.abs(lo), np.abs(hi))
        return delta, np.linalg.norm(gmax[..., :3], axis=-1), np.linalg.norm(gmax[..., 3:], axis=-1)

    def rate_bound_from(self, terms, twist_bound) -> np.ndarray:
        """:meth:`pixel_rate_bound` (N, 2) [px/s] from :meth:`rate_terms` and a twist bound (6,)."""
        delta, g_l, g_w = terms
        vb = np.abs(np.asarray(twist_bound, dtype=float).reshape(6))
        bound = delta @ vb
        if self.rotation or self.translation:
            chord = 2.0 * math.sin(0.5 * self.rotation)
            v_l, w = math.sqrt(float(vb[:3] @ vb[:3])), math.sqrt(float(vb[3:] @ vb[3:]))
            bound = bound + g_l * (chord * v_l + self.translation * w) + g_w * (chord * w)
        return bound

    def pixel_rate_bound(self, camera, uv, Z, twist_bound) -> np.ndarray:
        r"""Bound (N, 2) [px/s] on :math:`|g' \cdot v' - g \cdot v|`, the error of the believed pixel
        rate of each point's (u, v), for every believed camera twist with :math:`|v_k| \le` ``twist_bound``
        (6,) [m/s, rad/s] (module docstring)."""
        return self.rate_bound_from(self.rate_terms(camera, uv, Z), twist_bound)

    def occluder_image_bound(self, camera, xy, Z, Z_far=None) -> np.ndarray:
        r"""Bound (M,) [px] on the error of the believed image of occluder points at normalized
        coordinates ``xy`` (M, 2) [-], depths ``Z`` (M,) [m] in the believed camera (positions known in
        the robot or world frame): the focal error moves :math:`p x` by at most
        :math:`p\,|x| \max(1 - 1/(1+f),\ 1/(1-f) - 1)` per axis, the principal point by c, and the
        extrinsics move the point in the camera frame by at most :math:`\epsilon = 2\sin(r/2)\|P\| + t`,
        hence its image by at most :math:`p'\,\epsilon (1 + \|x\|) / (Z - \epsilon)` (first order,
        :math:`Z > \epsilon`); the norm of the two axes' bounds."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        Z = np.asarray(Z, dtype=float).reshape(-1)
        f, c = self.focal, self.principal_point
        rel = max(1.0 - 1.0 / (1.0 + f), 1.0 / (1.0 - f) - 1.0)
        p = np.array([camera.px, camera.py], dtype=float)
        per_axis = p * np.abs(xy) * rel + c
        if self.rotation or self.translation:
            P = np.linalg.norm(np.column_stack([xy * Z[:, None], Z]), axis=1)
            eps = 2.0 * math.sin(0.5 * self.rotation) * P + self.translation
            gap = np.maximum(Z - eps, 1e-3)
            per_axis = per_axis + (p / (1.0 - f))[None] * (eps * (1.0 + np.linalg.norm(xy, axis=1)) / gap)[:, None]
        return np.linalg.norm(per_axis, axis=1)

    def radius_factor(self) -> float:
        """Largest ratio of the true to the believed image radius of an occluder (focal error only)."""
        return 1.0 / (1.0 - self.focal)


def _mul(a, b):
    p = (a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1])
    return np.minimum(np.minimum(p[0], p[1]), np.minimum(p[2], p[3])), np.maximum(np.maximum(p[0], p[1]), np.maximum(p[2], p[3]))


def _inv(a):  # a > 0
    return 1.0 / a[1], 1.0 / a[0]


def _sq(a):
    lo2, hi2 = a[0] * a[0], a[1] * a[1]
    lo = np.where((a[0] <= 0) & (a[1] >= 0), 0.0, np.minimum(lo2, hi2))
    return lo, np.maximum(lo2, hi2)


def _neg(a):
    return -a[1], -a[0]


def _add(a, b):
    return a[0] + b[0], a[1] + b[1]


def _coefficients(P, Q, U, V, W):
    """Intervals (lo, hi) (N, 2, 6) of the pixel-rate coefficients g_u, g_v (module docstring) over
    intervals of p_x (P), p_y (Q), u - u0 (U), v - v0 (V) and 1/Z (W), each a (lo, hi) pair (N,)."""
    zero = (np.zeros_like(U[0]), np.zeros_like(U[0]))
    iP, iQ = _inv(P), _inv(Q)
    UV = _mul(U, V)
    rows = (
        (_neg(_mul(P, W)), zero, _mul(U, W), _mul(UV, iQ), _neg(_add(P, _mul(_sq(U), iP))), _mul(_mul(P, iQ), V)),
        (zero, _neg(_mul(Q, W)), _mul(V, W), _add(Q, _mul(_sq(V), iQ)), _neg(_mul(UV, iP)), _neg(_mul(_mul(Q, iP), U))),
    )
    lo = np.stack([np.stack([k[0] for k in row], axis=-1) for row in rows], axis=1)
    hi = np.stack([np.stack([k[1] for k in row], axis=-1) for row in rows], axis=1)
    return lo, hi


def twist_bound(camera_jacobian: np.ndarray, q_dot_bound: np.ndarray) -> np.ndarray:
    r"""Component-wise bound (6,) [m/s, rad/s] on the camera twist :math:`J_c \dot q` over the box
    :math:`|\dot q| \le` ``q_dot_bound`` (n,): :math:`|J_c| \bar{\dot q}`."""
    return np.abs(camera_jacobian) @ np.asarray(q_dot_bound, dtype=float)
