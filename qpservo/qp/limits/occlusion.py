r"""Occlusion limit: keep every tracked image point away from the image of every occluder in front of it.

Occluders are spheres and capsules (a segment :math:`P_0 P_1` swept by a ball of radius R), fixed in
the world or carried by a robot link (self-occlusion, moving obstacles). Their image is approximated by
the union of the discs of the segment's points: the point seen at image parameter t along the
projections :math:`a, b` of the (clipped) end points, with the ball's image radius at its depth,

.. math:: d_{ij} = \min_{t \in [0, 1]} \| u_i - (a + t (b - a)) \| - \rho(t), \quad
    \rho(t) = f_{max} \frac{R}{Z(t) - R}, \quad \frac{1}{Z(t)} = \frac{1 - t}{A_z} + \frac{t}{B_z}

(:math:`f_{max} = \max(p_x, p_y)`; :math:`1/Z` interpolates linearly in the image; each disc
contains the silhouette of a ball of radius R at depth Z near the optical axis; the minimizer
:math:`t^*` is found by sampling and Newton's method): for point i at pixel
:math:`u_i` this distance [px] is kept above ``margin`` by the damper of :mod:`~qpservo.qp.limits.barrier`:
:math:`dt\, \dot d_{ij} \ge -\gamma (d_{ij} - m)`. Its Jacobian is
:math:`n^T D (J_{p,i} - (1 - t^*) J_a - t^* J_b) - \partial\rho/\partial q` (the distance term by the
envelope theorem at :math:`t^*`, :math:`\rho` through the end depths) with
:math:`n` the unit vector from the closest point to :math:`u_i`, :math:`D = \mathrm{diag}(p_x, p_y)`,
:math:`J_{p,i}` the point's normalized-image Jacobian and :math:`J_a` that of the end point's
projection, from :math:`\dot A_c = [-I_3\ [A_c]_\times] v_c + {}^cR_f \dot A_f` (the camera's twist
and the carrying link's motion, both through the step context).

Which pairs count ("in front"): an occluder whose nearest surface depth :math:`Z_{min} - R` is smaller
than the point's depth; an end point closer than ``R + near`` to the camera plane is moved along the
segment to that depth (the part behind the camera is not imaged), and an occluder wholly behind it
does not count. Rows of pairs that do not count are kept with an empty interval's lower side at
:math:`-\infty` (the layout does not change when an occluder passes behind a point).
Rows: point-major, ``row = i * M + j`` for N points and M occluders [px].

With an :class:`~qpservo.uncertainty.Uncertainty`, row (i, j) keeps :math:`d_{ij} \ge m + b_{ij}` with
:math:`b_{ij} = e_i + e_j + dt\,(\bar r_i + \bar r_j)/\gamma` [px]: :math:`e_j` bounds the error of the
occluder's believed image (its end points' pixels, :meth:`~qpservo.uncertainty.Uncertainty.occluder_image_bound`,
and its radius), :math:`\bar r_i` and :math:`\bar r_j` the errors of the point's and of the end points'
pixel rates for the step's camera-twist bound (enforced by 6 more rows, as the field of view's; the
camera's motion: a carried occluder's own motion is
taken as exact), :math:`e_i` the error of a point predicted over the latency. Each tightening is capped
at the pair's current distance to the margin: a pair at least :math:`b_{ij}` clear stays clear of the true
image, a pair inside that band is held where it is (the occluder image's position error does not shrink
with the command, and may be larger than the scene allows), a pair past the margin gets none.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..._validation import as_finite, positive_number
from ...errors import InvalidValueError
from ...spatial import inverse
from ...uncertainty import Uncertainty
from ..prediction import CAPPED, latency_bound, twist_bound, widened_uncertainty
from .barrier import Barrier
from .field_of_view import twist_rows

WORLD = "world"
#: An occluder end point closer than its radius plus this to the camera plane is clipped [m].
NEAR = 0.01


def _skew(v: np.ndarray) -> np.ndarray:
    """Cross-product matrices [v]x (..., 3, 3) of vectors v (..., 3)."""
    S = np.zeros(v.shape + (3,))
    S[..., 0, 1], S[..., 0, 2], S[..., 1, 2] = -v[..., 2], v[..., 1], -v[..., 0]
    S[..., 1, 0], S[..., 2, 0], S[..., 2, 1] = v[..., 2], -v[..., 1], v[..., 0]
    return S


def _nearest_disc(ua, ab, fR, r, wa, wb, samples: int = 33, iterations: int = 60) -> np.ndarray:
    """``t`` (N, M) in [0, 1] minimizing ``y(t) = |ua - t ab| - fR / (1 / w(t) - r)``: the distance [px]
    from a point (``ua`` its offset from the segment's image start, ``ab`` the segment's image) to the
    disc of the occluder's point seen at image parameter t, ``w = 1/Z`` linear in t from ``wa`` to
    ``wb`` (M,), ``fR = f R`` and ``r = R`` (M,) [m]. Its minimum is the distance to the union of the
    discs, the occluder's image. The best of ``samples`` values of t uniform in the image and as many
    uniform along the 3-D segment (denser where the image moves slowly), then Newton's method on
    ``y'(t) = 0`` safeguarded by bisection inside that sample's bracket (y is smooth there: Z > R)."""
    L2 = np.einsum("mk,mk->m", ab, ab)[None]  # (1, M)
    s = np.einsum("imk,mk->im", ua, ab)  # (N, M)
    q0 = np.einsum("imk,imk->im", ua, ua)
    k = (wb - wa)[None]

    def y_of(t):
        d = np.sqrt(np.maximum(q0 - 2.0 * t * s + t * t * L2, 1e-300))
        return d - fR * (wa + t * k) / (1.0 - r * (wa + t * k))

    tau = np.linspace(0.0, 1.0, samples)[:, None]
    along = tau * wa / (tau * wa + (1.0 - tau) * wb)  # the image parameter of the 3-D point tau (samples, M)
    grid = np.sort(np.concatenate([np.broadcast_to(tau, along.shape), along]), axis=0)  # (2 samples, M)
    y = y_of(grid[:, None, :])  # (2 samples, N, M)
    t = grid[np.argmin(y, axis=0), np.arange(grid.shape[1])[None, :]]
    h = 1.0 / (samples - 1)  # the uniform samples' spacing: the best sample's neighbours lie within it
    lo, hi = np.maximum(t - h, 0.0), np.minimum(t + h, 1.0)
    for _ in range(iterations):
        d = np.sqrt(np.maximum(q0 - 2.0 * t * s + t * t * L2, 1e-300))
        g = 1.0 - r * (wa + t * k)  # (Z - R) / Z > 0
        d1 = (t * L2 - s) / d
        y1 = d1 - fR * k / (g * g)  # y' and y''
        y2 = (L2 - d1 * d1) / d - 2.0 * fR * k * k * r / (g * g * g)
        lo, hi = np.where(y1 < 0.0, t, lo), np.where(y1 > 0.0, t, hi)
        newton = t - y1 / np.where(y2 > 0.0, y2, 1.0)
        ok = (y2 > 0.0) & (newton > lo) & (newton < hi)
        t_next = np.where(ok, newton, 0.5 * (lo + hi))
        if np.max(np.abs(t_next - t), initial=0.0) < 1e-13:  # converged (Newton's steps are quadratic)
            return t_next
        t = t_next
    return t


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


class OcclusionLimit(Barrier):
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
        self._cam, self._D, self._f = camera, D, float(D.max())

    @property
    def uncertainty(self) -> Uncertainty | None:
        """The stated :class:`~qpservo.uncertainty.Uncertainty` the rows allow for (``None``: none; may be
        reassigned: checked again)."""
        return self._uncertainty

    @uncertainty.setter
    def uncertainty(self, value) -> None:
        if value is not None and not isinstance(value, Uncertainty):
            raise InvalidValueError(f"uncertainty must be a qpservo.Uncertainty or None, got {type(value).__name__}")
        self._uncertainty = value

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
        """``(cMf (4, 4), camera twist Jacobian (6, n))``: the true camera's pose and motion (a fixed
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

    def _clip(self, A, B, JA, JB, z_clip):
        """Move the end behind ``z_clip`` along the segment to that depth (and its Jacobian)."""
        swapped = A[2] < z_clip
        if swapped:
            A, B, JA, JB = B, A, JB, JA
        s = (z_clip - A[2]) / (B[2] - A[2])
        dB = B - A
        ds = -((1 - s) * JA[2] + s * JB[2]) / dB[2]
        JB = (1 - s) * JA + s * JB + np.outer(dB, ds)
        B = A + s * dB
        return (B, A, JB, JA) if swapped else (A, B, JA, JB)

    def _rows(self, context):
        """``(y (N M,), dy/dq (N M, n), active (N M,))`` for this step (vectorized over points and
        occluders)."""
        points = context.tracked_points
        N, M, n = points.n, len(self.occluders), context.nv
        D, f, R = self._D, self._f, self._radii
        u = points.xy * D  # (N, 2) [px, principal point left out: only differences enter]
        Ju = points.jacobian.reshape(N, 2, n) * D[None, :, None]
        cMf, J_cam = self._camera(context)
        ends, J_ends = self._end_points(context, cMf, J_cam)
        z_clip = R + NEAR
        behind = ends[:, :, 2] < z_clip[:, None]  # (M, 2)
        counts = ~behind.all(axis=1)  # an occluder wholly behind the camera plane does not count
        for j in np.flatnonzero(behind.any(axis=1) & counts):
            ends[j, 0], ends[j, 1], J_ends[j, 0], J_ends[j, 1] = self._clip(
                ends[j, 0], ends[j, 1], J_ends[j, 0], J_ends[j, 1], z_clip[j])
        ends[~counts, :, 2] = 1.0  # harmless values: these pairs are masked below
        A, B, JA, JB = ends[:, 0], ends[:, 1], J_ends[:, 0], J_ends[:, 1]  # (M, 3), (M, 3, n)
        Az, Bz = A[:, 2], B[:, 2]
        a, b = A[:, :2] / Az[:, None] * D, B[:, :2] / Bz[:, None] * D  # (M, 2) [px]
        Ja = (JA[:, :2] - (A[:, :2] / Az[:, None])[:, :, None] * JA[:, 2:3]) / Az[:, None, None] * D[:, None]
        Jb = (JB[:, :2] - (B[:, :2] / Bz[:, None])[:, :, None] * JB[:, 2:3]) / Bz[:, None, None] * D[:, None]
        ab = b - a  # (M, 2)
        ua = u[:, None, :] - a[None]  # (N, M, 2)
        t = _nearest_disc(ua, ab, f * R, R, 1.0 / Az, 1.0 / Bz)  # (N, M): where the union of discs is nearest
        delta = ua - t[:, :, None] * ab[None]
        dist = np.linalg.norm(delta, axis=2)
        normal = np.where(dist[:, :, None] > 1e-12, delta / np.maximum(dist, 1e-12)[:, :, None], [1.0, 0.0])
        J_closest = (1 - t)[:, :, None, None] * Ja[None] + t[:, :, None, None] * Jb[None]  # (N, M, 2, n)
        # the disc at t: radius f R / (Z - R), 1/Z(t) = (1 - t)/A_z + t/B_z (perspective)
        Z = 1.0 / ((1 - t) / Az + t / Bz)
        rho = f * R / (Z - R)
        # t minimizes y over the segment: its motion does not enter dy/dq (envelope theorem)
        J_Z = Z[:, :, None] ** 2 * (((1 - t) / Az ** 2)[:, :, None] * JA[None, :, 2] + (t / Bz ** 2)[:, :, None] * JB[None, :, 2])
        J_rho = (-f * R / (Z - R) ** 2)[:, :, None] * J_Z
        y = dist - rho
        dy = np.einsum("imk,imkn->imn", normal, Ju[:, None] - J_closest) - J_rho
        Z_min = np.minimum(Az, Bz)
        active = counts[None] & (Z_min - R < points.Z[:, None])
        self._last_ends = (A, B, rho)
        return y.ravel(), dy.reshape(N * M, n), active.ravel()

    def tightening(self, context) -> np.ndarray | None:
        """Per-row tightening b (N M,) [px] of this step (module docstring; call after the rows of this
        step were computed), ``None`` without uncertainty."""
        U = widened_uncertainty(self.uncertainty, context)
        points = context.tracked_points
        if U is None or U.is_zero or points is None:
            return None
        A, B, rho = self._last_ends
        cam, D = self.camera, self._D
        c = np.array([cam.u0, cam.v0])
        uv = c + D * points.xy
        vbar, predicted = twist_bound(context), latency_bound(context, U, cam)
        spread = None if predicted is None else predicted.spread
        r_point = np.linalg.norm(U.pixel_rate_bound(cam, uv, points.Z, vbar) if spread is None else
                                 U.rate_bound_from(U.rate_terms(cam, uv, points.Z, spread), vbar), axis=1)  # (N,)
        e_point = np.zeros_like(r_point) if predicted is None else np.linalg.norm(predicted.error, axis=1)
        ends = np.stack([A, B], axis=1)  # (M, 2, 3)
        xy_e = ends[..., :2] / ends[..., 2:3]
        uv_e, Z_e = c + D * xy_e.reshape(-1, 2), ends[..., 2].reshape(-1)
        r_occ = np.linalg.norm(U.pixel_rate_bound(cam, uv_e, Z_e, vbar), axis=1).reshape(-1, 2).max(axis=1)  # (M,)
        e_occ = U.occluder_image_bound(cam, xy_e.reshape(-1, 2), Z_e).reshape(-1, 2).max(axis=1)
        # radius rho = f R / (Z - R): the focal error, and the depth moved by the extrinsics' eps
        R, Z_near = self._radii, np.minimum(A[:, 2], B[:, 2])
        eps = 2.0 * np.sin(0.5 * U.rotation) * np.linalg.norm(ends, axis=2).max(axis=1) + U.translation
        gap = np.maximum(Z_near - R - eps, 1e-3)
        e_rho = rho.max(axis=0) * (U.radius_factor() - 1.0) + U.radius_factor() * self._f * R * eps / (gap * np.maximum(Z_near - R, 1e-3))
        k = context.dt / self._gain
        b = (e_point + k * r_point)[:, None] + (e_occ + e_rho + k * r_occ)[None, :]
        return b.ravel()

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
        """Pixel distances d (N, M) [px] of each tracked point to each occluder's image (NaN where the
        occluder does not count for that point)."""
        y, _, active = self._rows(context)
        points = context.tracked_points
        return np.where(active, y, np.nan).reshape(points.n, len(self.occluders))

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        M = len(self.occluders)
        points = None if context is None else context.tracked_points
        if points is not None and row >= points.n * M:
            return f"{self.name}[camera twist {row - points.n * M} {'max' if side == 'upper' else 'min'}]"
        return f"{self.name}[point {row // M} occluder {row % M}]"
