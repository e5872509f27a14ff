r"""Occlusion limit: keep every tracked image point away from the image of every occluder in front of it.

Occluders are spheres and capsules (a segment :math:`P_0 P_1` swept by a ball of radius R), fixed in
the world or carried by a robot link (self-occlusion, moving obstacles). A capsule is the union of the
balls of its segment's points, and a ball of radius R centred at P (camera frame, :math:`\|P\| > R`)
hides exactly the lines of sight within the angle :math:`\alpha = \arcsin(R/\|P\|)` of P: its silhouette
is that cone, whatever P (off the optical axis, near or across the camera plane). The distance of point
i, of unit line of sight :math:`r_i = (x_i, y_i, 1)/\|(x_i, y_i, 1)\|`, to the image of occluder j is the
angle to the nearest cone, in pixels of the smallest focal length:

.. math:: d_{ij} = f_{min} \min_{s \in [0, 1]} \big(\angle(r_i, P(s)) - \arcsin(R/\|P(s)\|)\big), \quad
    P(s) = A + s (B - A)

(:math:`f_{min} = \min(p_x, p_y)`; the minimizer :math:`s^*` by sampling, uniformly along the segment and
in the angle it subtends, then Newton's method). The image plane's metric dominates the angle's (a
length on the plane z = 1 is at least the angle it subtends), so :math:`d_{ij}` is at most the pixel
distance to the occluder's true image, equal to it at the principal point, and :math:`d_{ij} \ge m`
keeps the point at least m pixels clear. The damper of :mod:`~qpservo.qp.limits.barrier` keeps it above
``margin``: :math:`dt\, \dot d_{ij} \ge -\gamma (d_{ij} - m)`. Its Jacobian (envelope theorem at
:math:`s^*`) is

.. math:: f_{min} \Big(\frac{\partial\theta}{\partial \tilde x_i} J_{x,i}
    + \Big(-\frac{r_i - (r_i \cdot P) P/\|P\|^2}{\|r_i \times P\|} + \frac{R\,P}{\|P\|^2 \sqrt{\|P\|^2 - R^2}}\Big)
    \big((1 - s^*) J_A + s^* J_B\big)\Big), \quad
    \frac{\partial\theta}{\partial \tilde x} = -\frac{\hat P - \cos\theta\, r_i}{\|\tilde x_i\| \sin\theta}

with :math:`J_{x,i}` the point's normalized-image Jacobian and :math:`J_A` that of the end point, from
:math:`\dot A_c = [-I_3\ [A_c]_\times] v_c + {}^cR_f \dot A_f` (the camera's twist and the carrying link's
motion, both through the step context). A camera inside an occluder (:math:`\|P(s)\| \le R`) sees
nothing: :math:`\alpha = \pi` there.

Which pairs count ("in front"): an occluder whose nearest surface depth :math:`\min(A_z, B_z) - R` is
smaller than the point's depth, unless it is wholly behind the camera (:math:`\max(A_z, B_z) + R \le 0`:
its cone then misses every line of sight ahead, so nothing jumps when it crosses). Nothing is clipped:
an occluder near or across the camera plane counts with its exact silhouette. Rows of pairs that do not
count are kept with an empty interval's lower side at :math:`-\infty` (the layout does not change when an
occluder passes behind a point). Rows: point-major, ``row = i * M + j`` for N points and M occluders [px].

With an :class:`~qpservo.uncertainty.Uncertainty`, row (i, j) keeps :math:`d_{ij} \ge m + b_{ij}` with
:math:`b_{ij} = e_i + e_j + dt\,(\bar r_i + \bar r_j + \bar r_{ij})/\gamma` [px] (to first order;
:math:`\bar r_{ij}` bounds the change of the row's gradient with the errors, as docs/conventions.md
states):

- :math:`e_i` bounds the error of the point's line of sight: the intrinsics move it by at most
  :math:`|x' - x| \le (|\bar u| f + (c + e)(1 + f))/p_x` per axis (:math:`\bar u = u - u_0`, e the error
  of a point predicted over the latency, :meth:`~qpservo.uncertainty.Uncertainty.latency_bound`), times
  :math:`f_{min}`;
- :math:`\bar r_i` that of its rate: the normalized rate :math:`\dot x = \dot u / p_x` errs by at most
  :math:`((1 + f)\,\bar r_{u} + f\,|\dot u|)/p_x` (:math:`\bar r_u` the pixel-rate bound,
  :meth:`~qpservo.uncertainty.Uncertainty.pixel_rate_bound`, :math:`|\dot u|` the believed rate's bound,
  for the step's camera-twist bound, enforced by 6 more rows as the field of view's);
- the occluder's position in the camera frame is known but for the extrinsics: each point within
  :math:`\epsilon = 2\sin(r/2)\|P\|_{max} + t`, so :math:`e_j = f_{min}(\arcsin(\epsilon/L) +
  \arcsin(R/(L - \epsilon)) - \arcsin(R/L))` with L the segment's distance to the camera, and
  :math:`\bar r_j = f_{min}(1/L + R/(L\sqrt{L^2 - R^2}))\,(2\sin(r/2)(\|v\| + \|\omega\|(\|P\|_{max} + \epsilon))
  + t\|\omega\| + \|\omega\|\epsilon)`; the intrinsics do not enter (a carried occluder's own motion is
  taken as exact).

Each tightening is capped at the pair's current distance to the margin: a pair at least :math:`b_{ij}`
clear stays clear of the true image, a pair inside that band is held where it is (the lines of sight's
position error does not shrink with the command, and may be larger than the scene allows: the step's
:data:`~qpservo.qp.prediction.CAPPED` says so), a pair past the margin gets none.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from ..._compiled import compiled
from ..._validation import as_finite, positive_number
from ...errors import InvalidValueError
from ...spatial import inverse
from ...uncertainty import UNBOUNDED_PX, Uncertainty, as_uncertainty
from ..prediction import CAPPED, PointPrediction, latency_bound, twist_bound, widened_uncertainty
from .barrier import Barrier
from .field_of_view import twist_rows

WORLD = "world"
#: Samples of the segment (uniform along it, and as many uniform in the angle it subtends) before
#: the Newton refinement of the nearest ball.
SAMPLES = 33


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices [v]x (..., 3, 3) of vectors v (..., 3)."""
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


def _cone_angle(q, R):
    """Half-angle [rad] of the cone a ball of radius R (M,) hides at squared distance q (..., M): pi when
    the camera is inside it."""
    L = np.sqrt(q)
    return np.where(L > R, np.arcsin(np.minimum(R / np.maximum(L, 1e-300), 1.0)), np.pi)


@compiled
def _angle_terms_at(s, c0, c1, a0, a1, a2, R):
    """``(F, F', F'')`` at s of angle(r, P(s)) - alpha(P(s)) (scalar form of the grid version)."""
    c, m = c0 + s * c1, a1 + s * a2
    q = max(a0 + s * (2.0 * a1 + s * a2), 1e-300)
    S = math.sqrt(max(q - c * c, 1e-300))
    theta = math.atan2(S, c)
    N = c1 * q - c * m
    qS = max(q * S, 1e-300)
    theta1 = -N / qS
    theta2 = -((c1 * m - c * a2) * qS - N * (2.0 * m * S + q * (m - c * c1) / S)) / (qS * qS) if qS > 1e-150 else 0.0
    L = math.sqrt(q)
    if L > R:
        T = math.sqrt(max(q - R * R, 1e-300))
        qT = max(q * T, 1e-300)
        alpha = math.asin(min(R / max(L, 1e-300), 1.0))
        alpha1 = -R * m / qT
        alpha2 = -R * (a2 * qT - m * (2.0 * m * T + q * m / T)) / (qT * qT) if qT > 1e-150 else 0.0
    else:
        alpha, alpha1, alpha2 = math.pi, 0.0, 0.0
    return theta - alpha, theta1 - alpha1, theta2 - alpha2


@compiled
def _nearest_ball_into(r, A, B, R, samples, iterations, out):
    """:func:`_nearest_ball` into ``out`` (N, M): per occluder the sample grid, per line of sight its
    best sample, the bracket of its neighbours and the safeguarded Newton iterations."""
    N, M = r.shape[0], A.shape[0]
    grid = np.empty(2 * samples)
    for j in range(M):
        D0, D1, D2 = B[j, 0] - A[j, 0], B[j, 1] - A[j, 1], B[j, 2] - A[j, 2]
        a0 = A[j, 0] * A[j, 0] + A[j, 1] * A[j, 1] + A[j, 2] * A[j, 2]
        a1 = A[j, 0] * D0 + A[j, 1] * D1 + A[j, 2] * D2
        a2 = D0 * D0 + D1 * D1 + D2 * D2
        nA, nD = math.sqrt(a0), math.sqrt(a2)
        nB = math.sqrt(B[j, 0] * B[j, 0] + B[j, 1] * B[j, 1] + B[j, 2] * B[j, 2])
        AB = A[j, 0] * B[j, 0] + A[j, 1] * B[j, 1] + A[j, 2] * B[j, 2]
        total = math.acos(min(max(AB / max(nA * nB, 1e-300), -1.0), 1.0))  # the angle AOB
        beta = math.acos(min(max(-a1 / max(nA * nD, 1e-300), -1.0), 1.0))  # at A
        for k in range(samples):
            u = k / (samples - 1)
            grid[k] = u
            phi = u * total
            den = nD * math.sin(phi + beta)
            v = nA * math.sin(phi) / den if den != 0.0 else 0.0  # |AP| / |AB| for the direction at phi
            grid[samples + k] = min(max(v, 0.0), 1.0) if math.isfinite(v) else 0.0
        g = np.sort(grid)
        sphere = nD <= 1e-12 * max(nA, 1.0)
        for i in range(N):
            c0 = r[i, 0] * A[j, 0] + r[i, 1] * A[j, 1] + r[i, 2] * A[j, 2]
            c1 = r[i, 0] * D0 + r[i, 1] * D1 + r[i, 2] * D2
            best, t = np.inf, 0.0
            for k in range(2 * samples):
                F = _angle_terms_at(g[k], c0, c1, a0, a1, a2, R[j])[0]
                if F < best:
                    best, t = F, g[k]
            lo, hi = 0.0, 1.0  # the nearest samples on either side bracket the minimum
            for k in range(2 * samples):
                if g[k] < t - 1e-9:
                    lo = max(lo, g[k])
                elif g[k] > t + 1e-9:
                    hi = min(hi, g[k])
            for _ in range(iterations):
                _, F1, F2 = _angle_terms_at(t, c0, c1, a0, a1, a2, R[j])
                if F1 < 0.0:
                    lo = t
                elif F1 > 0.0:
                    hi = t
                newton = t - F1 / (F2 if F2 > 0.0 else 1.0)
                if sphere:
                    t_next = 0.0
                elif F2 > 0.0 and lo < newton < hi:
                    t_next = newton
                else:
                    t_next = 0.5 * (lo + hi)
                done = abs(t_next - t) < 1e-13
                t = t_next
                if done:
                    break
            out[i, j] = t


def _nearest_ball(r, A, B, R, iterations: int = 60) -> np.ndarray:
    """``s`` (N, M) in [0, 1] minimizing ``angle(r_i, P(s)) - arcsin(R/|P(s)|)`` over the segment
    P(s) = A + s (B - A) (M, 3) for the unit lines of sight r (N, 3): the nearest ball of the capsule. The
    best of :data:`SAMPLES` values uniform along the segment and as many uniform in the angle it
    subtends from the camera (denser where its direction turns fast), then Newton's method on
    ``F'(s) = 0`` safeguarded by bisection between the best sample's neighbours (one compiled pass,
    :func:`_nearest_ball_into`)."""
    out = np.empty((r.shape[0], A.shape[0]))
    _nearest_ball_into(np.ascontiguousarray(r, dtype=float), np.ascontiguousarray(A, dtype=float),
                       np.ascontiguousarray(B, dtype=float), np.ascontiguousarray(R, dtype=float), SAMPLES,
                       iterations, out)
    return out


class _Occluder:
    """Immutable once made (an :class:`OcclusionLimit` prepares its constants from its occluders: to
    move one, assign a new list to ``OcclusionLimit.occluders``)."""

    def _freeze(self, p0, p1, radius: float, frame: str) -> None:
        p0.setflags(write=False)
        p1.setflags(write=False)
        for name, value in (("p0", p0), ("p1", p1), ("radius", radius), ("frame", str(frame))):
            object.__setattr__(self, name, value)

    def __setattr__(self, name, value):
        raise InvalidValueError(f"{type(self).__name__} is immutable (setting {name} = {value!r}): make a new one "
                                "and assign the list to OcclusionLimit.occluders")


class SphereOccluder(_Occluder):
    """A ball of radius ``radius`` [m] centred at ``center`` (3,) [m], given in ``frame`` ("world" = the
    robot base frame of the MJCF, or the name of a robot body/site that carries it). Immutable."""

    def __init__(self, center, radius: float, frame: str = WORLD):
        p0 = as_finite("SphereOccluder center [m]", center, shape=(3,)).copy()
        self._freeze(p0, p0, positive_number("SphereOccluder radius [m]", radius), frame)

    def __repr__(self) -> str:
        return f"SphereOccluder(center={self.p0.tolist()}, radius={self.radius}, frame={self.frame!r})"


class CapsuleOccluder(_Occluder):
    """A capsule: the segment ``p0``-``p1`` (3,) [m] swept by a ball of radius ``radius`` [m], given in
    ``frame`` ("world" or a robot body/site name). Immutable."""

    def __init__(self, p0, p1, radius: float, frame: str = WORLD):
        self._freeze(as_finite("CapsuleOccluder p0 [m]", p0, shape=(3,)).copy(),
                     as_finite("CapsuleOccluder p1 [m]", p1, shape=(3,)).copy(),
                     positive_number("CapsuleOccluder radius [m]", radius), frame)

    def __repr__(self) -> str:
        return (f"CapsuleOccluder(p0={self.p0.tolist()}, p1={self.p1.tolist()}, radius={self.radius}, "
                f"frame={self.frame!r})")


OCCLUDERS = (SphereOccluder, CapsuleOccluder)


class OcclusionLimit(PointPrediction, Barrier):
    """Keep the tracked image points ``margin`` [px] away from the image of each occluder in front of
    them (module docstring).

    Args:
        camera: :class:`~qpservo.camera.PinholeCamera` (its focal lengths scale the distances).
        occluders: :class:`SphereOccluder` / :class:`CapsuleOccluder` objects (M >= 1).
        margin: distance m [px] >= 0 kept between a point and an occluder's image.
        gain: damper gain gamma in (0, 1].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (rows in [px]).
        uncertainty: an :class:`~qpservo.uncertainty.Uncertainty`: each row is tightened so that the true
            point stays clear of the true occluder's image (module docstring); ``None``: as believed.

    Which points: the same as :class:`~qpservo.qp.limits.field_of_view.FieldOfViewLimit` (the task's
    ``ImagePoint`` features, or ``keep_visible``).
    """

    unit = "px"

    def __init__(self, camera, occluders: Sequence, margin: float = 10.0, gain: float = 0.5, soft=False,
                 slack_weight=1e4, uncertainty: Uncertainty | None = None):
        super().__init__(gain, soft, slack_weight)
        self.uncertainty = uncertainty
        self.camera = camera
        self.occluders = occluders
        self.margin = margin

    @property
    def camera(self):
        """The :class:`~qpservo.camera.PinholeCamera` (may be reassigned)."""
        return self._cam

    @camera.setter
    def camera(self, camera) -> None:
        D = np.array([camera.px, camera.py], dtype=float)
        self._cam, self._D, self._f = camera, D, float(D.min())  # f_min: the angles' pixels

    @property
    def uncertainty(self) -> Uncertainty | None:
        """The stated :class:`~qpservo.uncertainty.Uncertainty` the rows allow for (``None``: none; may be
        reassigned: checked again)."""
        return self._uncertainty

    @uncertainty.setter
    def uncertainty(self, value) -> None:
        self._uncertainty = as_uncertainty(value)

    @property
    def occluders(self) -> tuple:
        """The occluders, a tuple (may be reassigned: the rows' count follows)."""
        return self._occluders

    @occluders.setter
    def occluders(self, occluders: Sequence) -> None:
        occluders = tuple(occluders)
        if not occluders or not all(isinstance(o, OCCLUDERS) for o in occluders):
            raise InvalidValueError(f"OcclusionLimit needs SphereOccluder / CapsuleOccluder objects, got "
                                    f"{[type(o).__name__ for o in occluders]}")
        groups = {}
        for j, o in enumerate(occluders):
            groups.setdefault(o.frame, []).append(j)
        self._occluders = occluders
        self._ends = np.array([[o.p0, o.p1] for o in occluders])  # (M, 2, 3) [m], in their frames
        self._radii = np.array([o.radius for o in occluders])  # (M,) [m]
        self._groups = {frame: np.array(idx) for frame, idx in groups.items()}

    @property
    def margin(self) -> float:
        """Distance kept between a point and an occluder's image [px] (may be reassigned)."""
        return self._margin

    @margin.setter
    def margin(self, value: float) -> None:
        self._margin = positive_number("OcclusionLimit margin [px]", value, allow_zero=True)

    def num_rows(self, context) -> int:
        points = context.tracked_points
        if points is None:
            return 0
        return points.n * len(self.occluders) + (0 if self.uncertainty is None or self.uncertainty.is_zero else 6)

    def _camera(self, context):
        """``(cMf (4, 4), camera twist Jacobian (6, n))``: the camera's pose and motion as the law believes
        them (the robot object's and ``fMc``, a calibration error included; a fixed
        camera does not move; eye-to-hand the context's J_c describes the target, not the camera)."""
        if context.fMc is None:
            return inverse(context.frame_pose(context.robot.camera_frame)), context.camera_jacobian
        return inverse(context.fMc), np.zeros((6, context.nv))

    def _end_points(self, context, cMf, J_cam):
        """Every occluder's end points in the camera frame (M, 2, 3) [m] and their Jacobians
        (M, 2, 3, n): ``dA_c/dq = [-I, [A_c]x] J_cam + cRf dA_f/dq``."""
        n, M = context.nv, len(self.occluders)
        f_ends, J_f = self._ends.copy(), np.zeros((M, 2, 3, n))
        for frame, idx in self._groups.items():
            if frame == WORLD:
                continue
            fMl = context.frame_pose(frame)
            f_ends[idx] = self._ends[idx] @ fMl[:3, :3].T + fMl[:3, 3]
            J = context.frame_jacobian(frame, "local_world_aligned")  # [v_origin; w], base axes
            arm = f_ends[idx] - fMl[:3, 3]  # (k, 2, 3)
            # v = v_o + w x r: column-wise J_v - [r]x J_w
            J_f[idx] = J[:3] - _skew(arm) @ J[3:]
        cR = cMf[:3, :3]
        c_ends = f_ends @ cR.T + cMf[:3, 3]
        J_c = -J_cam[:3] + _skew(c_ends) @ J_cam[3:] + np.einsum("ij,mejn->mein", cR, J_f)
        return c_ends, J_c

    def _rows(self, context):
        """``(y (N M,), dy/dq (N M, n), active (N M,))`` for this step (vectorized over points and
        occluders)."""
        points = context.tracked_points
        N, M, n = points.n, len(self.occluders), context.nv
        f, R = self._f, self._radii
        cMf, J_cam = self._camera(context)
        ends, J_ends = self._end_points(context, cMf, J_cam)
        A, B, JA, JB = ends[:, 0], ends[:, 1], J_ends[:, 0], J_ends[:, 1]  # (M, 3), (M, 3, n)
        x_t = np.column_stack([points.xy, np.ones(N)])  # (N, 3): the lines of sight
        norm_x = np.linalg.norm(x_t, axis=1)
        r = x_t / norm_x[:, None]
        t = _nearest_ball(r, A, B, R)  # (N, M)
        P = A[None] + t[:, :, None] * (B - A)[None]  # (N, M, 3): the nearest ball's centre
        q = np.einsum("imk,imk->im", P, P)
        c = np.einsum("ik,imk->im", r, P)
        S = np.sqrt(np.maximum(q - c * c, 0.0))  # |r x P|
        theta = np.arctan2(S, c)
        y = f * (theta - _cone_angle(q, R))
        # the envelope theorem at t: d/dq of the angle to P(t) at fixed t, and of the cone's half-angle
        turned = S > 1e-12 * np.sqrt(q)  # the line of sight not along P (else the deepest point: no direction)
        S_safe = np.where(turned, S, 1.0)[:, :, None]
        dF_dP = np.where(turned[:, :, None], -(r[:, None] - (c / q)[:, :, None] * P) / S_safe, 0.0)
        outside = q > R * R
        T = np.sqrt(np.maximum(q - R * R, 1e-300))
        dF_dP = dF_dP + np.where(outside, R / (q * T), 0.0)[:, :, None] * P
        L = np.sqrt(q)
        dtheta_dx = np.where(turned[:, :, None], -(P / L[:, :, None] - np.cos(theta)[:, :, None] * r[:, None])
                             / (norm_x[:, None, None] * S_safe / L[:, :, None]), 0.0)  # (N, M, 3): sin = S / L
        J_xy = points.jacobian.reshape(N, 2, n)
        J_P = (1 - t)[:, :, None, None] * JA[None] + t[:, :, None, None] * JB[None]  # (N, M, 3, n)
        dy = f * (np.einsum("imk,ikn->imn", dtheta_dx[:, :, :2], J_xy) + np.einsum("imk,imkn->imn", dF_dP, J_P))
        behind = np.maximum(A[:, 2], B[:, 2]) + R <= 0.0  # wholly behind the camera plane
        active = ~behind[None] & (np.minimum(A[:, 2], B[:, 2])[None] - R < points.Z[:, None])
        context.memo[(id(self), "ends")] = (A, B, np.where(turned, S / np.maximum(L, 1e-300), 0.0), L)  # sin(theta), |P| at t
        return y.ravel(), dy.reshape(N * M, n), active.ravel()

    def tightening(self, context) -> np.ndarray | None:
        """Per-row tightening b (N M,) [px] of this step (module docstring), ``None`` without
        uncertainty."""
        U = widened_uncertainty(self.uncertainty, context)
        points = context.tracked_points
        if U is None or U.is_zero or points is None:
            return None
        ends = context.memo.get((id(self), "ends"))
        if ends is None:
            self._rows(context)
            ends = context.memo[(id(self), "ends")]
        A, B, sin_theta, L_star = ends
        cam, D, fm = self.camera, self._D, self._f
        uv = np.array([cam.u0, cam.v0]) + D * points.xy
        vbar, predicted = twist_bound(context), latency_bound(context, U, cam)
        f, c = U.focal, U.principal_point
        v, w = float(np.linalg.norm(vbar[:3])), float(np.linalg.norm(vbar[3:]))
        # the line of sight: the true one within the intrinsics' (and the latency prediction's) error
        e_lat = np.zeros_like(uv) if predicted is None else predicted.error
        e_point = fm * np.linalg.norm(((np.abs(points.xy) * D) * f + (c + e_lat) * (1 + f)) / D, axis=1)  # (N,)
        terms = U.rate_terms(cam, uv, points.Z, None if predicted is None else predicted.spread)
        r_px = U.rate_bound_from(terms, vbar)  # (N, 2) [px/s]: the pixel rate's error
        g, _, _ = U.coefficient_intervals(cam, uv, points.Z)
        speed = np.abs(g) @ np.abs(vbar)  # (N, 2) [px/s]: the believed pixel rate's bound
        rate_error = np.linalg.norm(((1 + f) * r_px + f * speed) / D, axis=1)  # (N,) [1/s] of x
        r_point = fm * rate_error
        sight_rate = np.linalg.norm(speed / D, axis=1) + rate_error  # (N,): the true line of sight's turn rate
        # the occluder: its position in the camera frame errs by the extrinsics only
        M = len(self.occluders)
        e_occ, r_occ, shift_rate = np.zeros(M), np.zeros(M), np.zeros(M)
        if U.rotation or U.translation:
            R = self._radii
            Dab = B - A
            along = np.clip(-np.einsum("mk,mk->m", A, Dab) / np.maximum(np.einsum("mk,mk->m", Dab, Dab), 1e-300), 0.0, 1.0)
            L = np.linalg.norm(A + along[:, None] * Dab, axis=1)  # the segment's distance to the camera
            P_max = np.maximum(np.linalg.norm(A, axis=1), np.linalg.norm(B, axis=1))
            chord = 2.0 * np.sin(0.5 * U.rotation)
            eps = chord * P_max + U.translation
            near = L - eps
            clear = near > R * (1.0 + 1e-9)
            near, L_ok = np.where(clear, near, 2.0 * R), np.where(clear, L, 3.0 * R)
            slope = lambda x: R / (x * np.sqrt(x * x - R * R))  # noqa: E731  |d asin(R/x)/dx|
            e_occ = np.where(clear, fm * (np.arcsin(np.minimum(eps / L_ok, 1.0)) + np.arcsin(R / near)
                                          - np.arcsin(R / L_ok)), UNBOUNDED_PX)
            shift_rate = chord * (v + w * (P_max + eps)) + U.translation * w + w * eps  # |dP'/dt - dP/dt|
            r_occ = np.where(clear, fm * ((1.0 / L_ok + slope(L_ok)) * shift_rate + (slope(near) - slope(L_ok)) * v),
                             UNBOUNDED_PX)
        # the angle's gradient at the truth differs from the belief's: its direction turns by at most
        # 2 (angle errors) / sin(theta), at the lines of sight's and the occluder direction's turn rates
        turn = (e_point[:, None] + e_occ[None, :]) / fm * 2.0 / np.maximum(sin_theta, 1e-3)
        occluder_turn = (v + w * L_star + shift_rate[None, :]) / np.maximum(L_star, 1e-300)
        r_grad = fm * turn * (sight_rate[:, None] + occluder_turn)
        k = context.dt / self._gain
        b = (e_point + k * r_point)[:, None] + (e_occ + k * r_occ)[None, :] + k * r_grad
        return np.minimum(b, UNBOUNDED_PX).ravel()

    def barrier_rows(self, context):
        """``(d, dd/dq, margin or -inf, inf)``: pairs that do not count get an open interval."""
        y, dy, active = self._rows(context)
        m = active.shape[0]
        lower = np.where(active, self._margin, -np.inf)
        y, dy, upper = np.where(active, y, 0.0), np.where(active[:, None], dy, 0.0), np.full(m, np.inf)
        b = self.tightening(context)
        if b is None:
            return y, dy, lower, upper
        # a pair inside its tightened band is held there (never pushed out: the occluder image's position
        # error is no twist's, and can exceed what the scene allows); a pair past the margin gets none
        lower = lower + np.minimum(b, np.maximum(y - self._margin, 0.0))
        if np.any(active & (y >= self._margin) & (b > y - self._margin)):
            context.memo[CAPPED] = True  # a pair held inside its band: its rows do not enforce the tightening
        return twist_rows(context, self._gain, y, dy, lower, upper)

    def distances(self, context) -> np.ndarray:
        """Distances d (N, M) [px] of each tracked point to each occluder's image: the angle between
        its line of sight and the occluder's silhouette cone times the smaller focal length (a lower
        bound of the pixel distance; < 0: hidden), NaN where the occluder does not count for that
        point."""
        y, _, active = self._rows(context)
        points = context.tracked_points
        return np.where(active, y, np.nan).reshape(points.n, len(self.occluders))

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        M = len(self.occluders)
        points = None if context is None else context.tracked_points
        if points is not None and row >= points.n * M:
            return f"{self.name}[camera twist {row - points.n * M} {'max' if side == 'upper' else 'min'}]"
        i = row // M if points is None else points.number(row // M)  # (measurements lost: the desired numbering)
        return f"{self.name}[point {i} occluder {row % M}]"
