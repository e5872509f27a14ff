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
from typing import NamedTuple

import numpy as np

from ._compiled import compiled
from .errors import InvalidValueError

#: Largest relative focal or depth uncertainty a widening (:meth:`Uncertainty.widened`) reaches.
MAX_RELATIVE = 0.9
#: The error [px] :meth:`Uncertainty.latency_bound` gives a point it cannot bound (finite, so that the
#: rows stay finite: any tightening built on it is capped).
UNBOUNDED_PX = 1e6
#: Parts of the path :meth:`Uncertainty.latency_bound` integrates over.
LATENCY_PIECES = 4


class LatencyBound(NamedTuple):
    """:meth:`Uncertainty.latency_bound`: ``error`` (N, 2) [px] of the predicted pixels, and ``spread``
    ``(c_u, c_v, w_lo, w_hi)`` (each (N,)) of the truth around the predicted points (the principal point's
    spread plus the error [px], the true 1/Z in ``[w_lo, w_hi] / Z``) for :meth:`Uncertainty.rate_terms`."""

    error: np.ndarray
    spread: tuple


def _fixed_point(F, start, iterations: int = 60):
    """``(x, certified (N,))``: an x (N, k) >= 0 with ``F(x) <= x`` row by row for a monotone F (then the
    bound x holds, by continuity, for the quantity F bounds), found by iterating ``x = 1.05 F(x)``."""
    x = start
    done = np.zeros(start.shape[0], dtype=bool)
    for _ in range(iterations):
        y = F(x)
        done = np.all(y <= x, axis=1) & np.isfinite(x).all(axis=1)
        if done.all():
            break
        x = np.where(done[:, None], x, np.maximum(x, 1.05 * y + 1e-12))
    return x, done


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
    def coefficient_intervals(self, camera, uv, Z, spread=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The believed pixel-rate coefficients ``g`` (N, 2, 6) [px per (m or rad)] of points at pixels
        ``uv`` (N, 2) [px] with believed depths ``Z`` (N,) [m] through ``camera`` (the belief), and the
        interval ``(lo, hi)`` (N, 2, 6) that contains the true coefficients ``g'`` over the truth set.

        ``spread``: ``(c_u, c_v, w_lo, w_hi)`` (each (N,) or a number) in place of the stated
        ``(c, c, 1 - d, 1 + d)``: the true pixel's offsets from the true principal point within ``c_u``,
        ``c_v`` [px] of the believed ones and the true :math:`1/Z'` in ``[w_lo, w_hi] / Z`` (a point
        predicted over the latency, :meth:`latency_bound`)."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        iZ = 1.0 / np.asarray(Z, dtype=float).reshape(-1)
        f = self.focal
        cu, cv, w_lo, w_hi = ((self.principal_point, self.principal_point, 1.0 - self.depth, 1.0 + self.depth)
                              if spread is None else spread)
        px, py = float(camera.px), float(camera.py)
        ub, vb = uv[:, 0] - camera.u0, uv[:, 1] - camera.v0
        zero = np.zeros_like(ub)
        g = np.stack([np.stack([-px * iZ, zero, ub * iZ, ub * vb / py, -(px + ub * ub / px), (px / py) * vb], axis=-1),
                      np.stack([zero, -py * iZ, vb * iZ, py + vb * vb / py, -ub * vb / px, -(py / px) * ub], axis=-1)],
                     axis=1)
        P = (np.full_like(ub, px / (1 + f)), np.full_like(ub, px / (1 - f)))
        Q = (np.full_like(ub, py / (1 + f)), np.full_like(ub, py / (1 - f)))
        lo, hi = _coefficients(P, Q, (ub - cu, ub + cu), (vb - cv, vb + cv), (w_lo * iZ, w_hi * iZ))
        return g, lo, hi

    def rate_terms(self, camera, uv, Z, spread=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        r"""The parts of :meth:`pixel_rate_bound` that do not depend on the twist: :math:`\Delta` (N, 2, 6),
        :math:`\|\bar g'_l\|` and :math:`\|\bar g'_\omega\|` (N, 2) (compute once per step, bound many twists
        with :meth:`rate_bound_from`); ``spread`` as :meth:`coefficient_intervals`'."""
        g, lo, hi = self.coefficient_intervals(camera, uv, Z, spread)
        delta = np.maximum(np.abs(hi - g), np.abs(lo - g))
        gmax = np.maximum(np.abs(lo), np.abs(hi))
        return delta, np.linalg.norm(gmax[..., :3], axis=-1), np.linalg.norm(gmax[..., 3:], axis=-1)

    def latency_bound(self, camera, uv, Z, displacement, pieces: int = LATENCY_PIECES) -> LatencyBound:
        r"""Bound on the error of points predicted over the measurement latency (:mod:`~qpservo.qp.prediction`):
        the believed points at pixels ``uv`` (N, 2) [px] and depths ``Z`` (N,) [m] were moved rigidly by
        the believed camera displacement :math:`\xi` since the image, ``displacement`` = :math:`|\xi|`
        (6,) [m, rad] component-wise (``|log6(mMn)|``). Returns a :class:`LatencyBound`: the error
        (N, 2) [px] of the predicted pixels, and the ``spread`` the truth may have around the predicted
        points (for :meth:`rate_terms`).

        At the image the true pixel is the measured one; the true displacement is the believed one seen
        through the hand-eye error (:math:`{}^cM_b \exp(\xi)\,{}^bM_c`, whatever the path), so the error
        at the end is that of the screw :math:`\exp(\tau \xi)`, :math:`\tau \in [0, 1]`: the integral of
        the pixel-rate error along it. It is integrated over ``pieces`` equal parts of the path, each
        bounded over an interval hull (a validated integration, not first order):

        - the believed point moves at most :math:`S = \sup |g| \cdot |\xi|` [px] per unit of
          :math:`\tau` (over the hull it defines, a certified fixed point) and its depth at most
          :math:`\Delta = |v_z| + |\omega_{xy}| (\|P_{xy}\| + \|v\| + \|\omega\| \|P\|)`: on the part
          starting at :math:`\tau_k` it is within :math:`S (1 - \tau_k)` and :math:`\Delta (1 - \tau_k)` of
          the predicted point;
        - the true depth's log ratio :math:`\ln(Z'/Z)` starts in :math:`[-\ln(1+d), -\ln(1-d)]` and
          moves at most :math:`|v_z|/Z\,|e^{-\ln(Z'/Z)} - 1| + |\omega_{xy}|\,|x' - x| + |v'_z - v_z|/Z'
          + |\omega' - \omega|\,|x'|` per unit of :math:`\tau` (:math:`\frac{d}{d\tau}\ln Z = -v_z/Z -
          (\omega_x y - \omega_y x)`, for the true and the believed point);
        - the true pixel is within :math:`E(\tau)` of the believed one: each part's rate bound is taken
          with the principal point's spread :math:`c + E(\tau_{k+1})` and that part's depth interval.

        The error profile and the log ratio's rate are one certified fixed point (:math:`F(x) \le x` for
        the monotone map F of the three items). Each term of the rate bound is separately convex in the
        pixel offsets and 1/Z (a maximum of functions affine in each, or a square), so its largest value
        over a part's hull is at one of the hull's 8 corners. A point the hull cannot bound (its depth
        interval reaches 0) gets :data:`UNBOUNDED_PX`."""
        uv = np.asarray(uv, dtype=float).reshape(-1, 2)
        Z = np.asarray(Z, dtype=float).reshape(-1)
        xi = np.abs(np.asarray(displacement, dtype=float).reshape(6))
        n, K = Z.shape[0], int(pieces)
        f, c, d = self.focal, self.principal_point, self.depth
        px, py = float(camera.px), float(camera.py)
        ub, vb = uv[:, 0] - camera.u0, uv[:, 1] - camera.v0
        v_norm, w_norm, w_xy = float(np.linalg.norm(xi[:3])), float(np.linalg.norm(xi[3:])), float(np.hypot(xi[3], xi[4]))
        chord = 2.0 * math.sin(0.5 * self.rotation)
        lateral = Z * np.hypot(ub / px, vb / py)  # |(X, Y)| of the predicted believed point
        P_max = np.hypot(lateral, Z) + v_norm  # |P| of the believed point along the path (|d|P|/dtau| <= |v|)
        depth_move = xi[2] + w_xy * (lateral + v_norm + w_norm * P_max)  # Delta
        Z_lo = Z - depth_move
        ok = Z_lo > 1e-6 * np.maximum(Z, 1.0)
        Z_lo = np.where(ok, Z_lo, Z)

        work = np.empty((n, 2)), np.empty((n, 2))

        def speed(S):  # sup over the path's hull of |du/dtau| (N, 2): the belief's rates over the hull
            interval_rate_bound(px, py, 0.0, ub, vb, 1.0 / Z, S[:, 0].copy(), S[:, 1].copy(), Z / (Z + depth_move),
                                Z / Z_lo, xi, 0.0, 0.0, *work)
            return work[1].copy()

        with np.errstate(over="ignore", invalid="ignore"):
            S, certified = _fixed_point(speed, np.zeros((n, 2)))
        ok &= certified
        S = np.where(ok[:, None], S, 0.0)
        # the parts' hulls, corner by corner: (K, 8, N) believed pixel offsets and depths
        remain = 1.0 - np.arange(K) / K  # 1 - tau_k
        signs = np.array([(su, sv, sz) for su in (-1.0, 1.0) for sv in (-1.0, 1.0) for sz in (-1.0, 1.0)])
        u_c = ub[None, None] + signs[None, :, 0, None] * remain[:, None, None] * S[None, None, :, 0]
        v_c = vb[None, None] + signs[None, :, 1, None] * remain[:, None, None] * S[None, None, :, 1]
        Z_c = Z[None, None] + signs[None, :, 2, None] * remain[:, None, None] * depth_move[None, None]
        u_c, v_c = u_c.ravel(), v_c.ravel()
        iZ_c = 1.0 / np.where(ok[None, None], Z_c, Z[None, None]).ravel()
        corners = np.empty((K * 8 * n, 2)), np.empty((K * 8 * n, 2))
        rho0 = (-math.log1p(d), -math.log1p(-d))  # ln(Z'/Z) at the image
        tau_end = np.arange(1, K + 1) / K  # tau_{k+1}
        u_far, v_far = np.abs(ub) + S[:, 0], np.abs(vb) + S[:, 1]
        twist_error = chord * v_norm + self.translation * w_norm  # |v' - v|

        def profile(x):  # x = (E_1 .. E_K (N, 2 K), R (N, 1)) -> the same bounds from x
            E, R = x[:, :2 * K].reshape(n, K, 2), x[:, 2 * K]
            rho_lo, rho_hi = rho0[0] - R, rho0[1] + R
            E_end = E[:, -1]
            ray_error = np.hypot((u_far * f + (c + E_end[:, 0]) * (1 + f)) / px, (v_far * f + (c + E_end[:, 1]) * (1 + f)) / py)
            ray = np.hypot((u_far + c + E_end[:, 0]) * (1 + f) / px, (v_far + c + E_end[:, 1]) * (1 + f) / py)
            R_new = (xi[2] / Z_lo * np.maximum(np.expm1(-rho_lo), -np.expm1(-rho_hi)) + w_xy * ray_error
                     + twist_error * np.exp(-rho_lo) / Z_lo + chord * w_norm * ray)
            # part k: the true pixel within E_{k+1}, the log ratio within R tau_{k+1} more than at the image
            lo_k = np.exp(-(rho0[1] + R[None] * tau_end[:, None]))  # (K, N)
            hi_k = np.exp(-(rho0[0] - R[None] * tau_end[:, None]))
            spread = tuple(np.ascontiguousarray(np.broadcast_to(a[:, None, :], (K, 8, n))).ravel()
                           for a in (c + E[:, :, 0].T, c + E[:, :, 1].T, lo_k, hi_k))
            interval_rate_bound(px, py, f, u_c, v_c, iZ_c, *spread, xi, chord, self.translation, *corners)
            rate = corners[0].reshape(K, 8, n, 2).max(axis=1)
            E_new = np.cumsum(rate, axis=0).transpose(1, 0, 2) / K  # (N, K, 2)
            return np.column_stack([E_new.reshape(n, 2 * K), R_new])

        with np.errstate(over="ignore", invalid="ignore"):  # a diverging point is not certified
            x, certified = _fixed_point(profile, np.zeros((n, 2 * K + 1)))
        ok &= certified & np.isfinite(x).all(axis=1)
        E, R = x[:, 2 * K - 2:2 * K], x[:, 2 * K]
        E = np.where(ok[:, None], E, UNBOUNDED_PX)
        w_lo = np.where(ok, np.exp(-(rho0[1] + R)), 0.0)
        w_hi = np.where(ok, np.exp(-(rho0[0] - R)), UNBOUNDED_PX)
        return LatencyBound(E, (c + E[:, 0], c + E[:, 1], w_lo, w_hi))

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


def as_uncertainty(value) -> Uncertainty | None:
    """``value`` when it is an :class:`Uncertainty` or ``None`` (a limit's ``uncertainty`` setting);
    :class:`~qpservo.errors.InvalidValueError` otherwise."""
    if value is not None and not isinstance(value, Uncertainty):
        raise InvalidValueError(f"uncertainty must be a qpservo.Uncertainty or None, got {type(value).__name__}")
    return value


@compiled
def _imul(a0, a1, b0, b1):
    """The interval product [a0, a1] [b0, b1] (lo, hi)."""
    p, q, r, t = a0 * b0, a0 * b1, a1 * b0, a1 * b1
    return min(min(p, q), min(r, t)), max(max(p, q), max(r, t))


@compiled
def interval_rate_bound(px, py, f, ub, vb, iZ, cu, cv, w_lo, w_hi, xi, chord, trans, bound, speed):
    """For each point i (pixel offsets ``ub, vb`` [px] from the principal point, believed ``1/Z`` ``iZ``):
    ``bound[i]`` (2,) [px per unit of xi] the pixel-rate error bound of :meth:`Uncertainty.rate_bound_from`
    for the twist bound ``xi`` (6,) over the truth set with focal error ``f``, the true pixel offsets within
    ``cu[i], cv[i]`` [px] and the true ``1/Z'`` in ``[w_lo[i], w_hi[i]] iZ[i]`` (``chord = 2 sin(r/2)``,
    ``trans`` = t), and ``speed[i]`` (2,) the bound ``max|g'| . xi`` of the true rate over that set: the
    interval arithmetic of :func:`_coefficients`, point by point in one pass."""
    v_l = np.sqrt(xi[0] * xi[0] + xi[1] * xi[1] + xi[2] * xi[2])
    w_n = np.sqrt(xi[3] * xi[3] + xi[4] * xi[4] + xi[5] * xi[5])
    lin, ang = chord * v_l + trans * w_n, chord * w_n
    P0, P1, Q0, Q1 = px / (1.0 + f), px / (1.0 - f), py / (1.0 + f), py / (1.0 - f)
    iP0, iP1, iQ0, iQ1 = 1.0 / P1, 1.0 / P0, 1.0 / Q1, 1.0 / Q0
    lo = np.empty(12)
    hi = np.empty(12)
    g = np.empty(12)
    for i in range(ub.shape[0]):
        u, v, iz = ub[i], vb[i], iZ[i]
        U0, U1, V0, V1 = u - cu[i], u + cu[i], v - cv[i], v + cv[i]
        W0, W1 = w_lo[i] * iz, w_hi[i] * iz
        UV0, UV1 = _imul(U0, U1, V0, V1)
        U20, U21 = (0.0 if U0 <= 0.0 <= U1 else min(U0 * U0, U1 * U1)), max(U0 * U0, U1 * U1)
        V20, V21 = (0.0 if V0 <= 0.0 <= V1 else min(V0 * V0, V1 * V1)), max(V0 * V0, V1 * V1)
        a, b = _imul(P0, P1, W0, W1)
        lo[0], hi[0] = -b, -a
        lo[1], hi[1] = 0.0, 0.0
        lo[2], hi[2] = _imul(U0, U1, W0, W1)
        lo[3], hi[3] = _imul(UV0, UV1, iQ0, iQ1)
        a, b = _imul(U20, U21, iP0, iP1)
        lo[4], hi[4] = -(P1 + b), -(P0 + a)
        a, b = _imul(P0, P1, iQ0, iQ1)
        lo[5], hi[5] = _imul(a, b, V0, V1)
        lo[6], hi[6] = 0.0, 0.0
        a, b = _imul(Q0, Q1, W0, W1)
        lo[7], hi[7] = -b, -a
        lo[8], hi[8] = _imul(V0, V1, W0, W1)
        a, b = _imul(V20, V21, iQ0, iQ1)
        lo[9], hi[9] = Q0 + a, Q1 + b
        a, b = _imul(UV0, UV1, iP0, iP1)
        lo[10], hi[10] = -b, -a
        a, b = _imul(Q0, Q1, iP0, iP1)
        a, b = _imul(a, b, U0, U1)
        lo[11], hi[11] = -b, -a
        g[0], g[1], g[2], g[3], g[4], g[5] = -px * iz, 0.0, u * iz, u * v / py, -(px + u * u / px), (px / py) * v
        g[6], g[7], g[8], g[9], g[10], g[11] = 0.0, -py * iz, v * iz, py + v * v / py, -u * v / px, -(py / px) * u
        for r in range(2):
            total, fast, gl, gw = 0.0, 0.0, 0.0, 0.0
            for k in range(6):
                j = 6 * r + k
                m = max(abs(lo[j]), abs(hi[j]))
                total += max(abs(hi[j] - g[j]), abs(lo[j] - g[j])) * xi[k]
                fast += m * xi[k]
                if k < 3:
                    gl += m * m
                else:
                    gw += m * m
            bound[i, r] = total + np.sqrt(gl) * lin + np.sqrt(gw) * ang
            speed[i, r] = fast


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
