r"""Latency compensation and the innovation monitor of the QP law (docs/conventions.md, "Constraints
that hold for the real camera").

**Prediction over the measurement age.** A measurement taken ``a`` [s] before the step describes the
camera where it was then. The law keeps its last commands :math:`\dot q_k` (applied over
:math:`[t_k, t_k + dt]`) with the believed camera Jacobian of their step :math:`J_{c,k}`; the camera's
displacement since the image, in the image's camera frame m, is the product of exponentials

.. math:: {}^mM_n = \prod_k \exp\big(J_{c,k}\,\dot q_k\,\tau_k\big)

over the commands that overlap :math:`[t - a, t]` (:math:`\tau_k` [s] the overlap). Then

- an ``ImagePoint`` (x, y, Z) is moved rigidly: :math:`P_n = {}^nM_m P_m`, :math:`P_m = Z (x, y, 1)`,
  and re-projected (exact for a static target and an exact model);
- a PBVS pose feature of kind ``cdMc`` / ``cdRc`` is composed: :math:`{}^{c^*}M_n = {}^{c^*}M_m\,{}^mM_n`;
- any other feature moves to first order, :math:`s_n = s_m + L\,\xi`, :math:`\xi = \log({}^mM_n)`.

The tracked points of the visibility limits are predicted likewise. The step's
:class:`PredictionReport` holds the displacement and, once the measurement of the time a prediction
was made for arrives, the prediction error.

**Innovation monitor.** At each step the law moves the last step's tracked pixels by one step of
measured joint motion (:math:`u + \partial u/\partial q\,\Delta q`), the prediction for one step after
the time they show (the last step's time when it compensated, else its image's), together with the error the stated
:class:`~qpservo.uncertainty.Uncertainty` allows for that command (the field-of-view limit's
:meth:`~qpservo.qp.limits.field_of_view.FieldOfViewLimit.prediction_bound`). When the measurement of that
time arrives, the innovation :math:`\max_i |u_i^{meas} - u_i^{pred}|` [px] is compared with the allowed
bound plus a noise floor; above it, the uncertainty the limits use is widened (by the ratio, at most
:data:`MAX_WIDENING`) and the report's ``status`` says so; within it, the widening decays back to 1.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np

from ..estimation import EstimatedInteraction
from ..features.base import Feature
from ..features.points import ImagePoint
from ..features.pose import ThetaU, Translation
from ..spatial import exp6, inverse, log6

#: Keys of the step context's ``memo`` that the uncertain limits read.
TWIST_BOUND = "uncertainty.twist_bound"  # (6,) bound on |J_c q_dot| of the step's command
DISPLACEMENT = "uncertainty.displacement"  # (6,) |xi| of the latency prediction (None: not predicted)
WIDENING = "uncertainty.widening"  # factor >= 1 of the innovation monitor
#: ``True`` when an uncertain limit could not apply its whole tightening to a row whose value is inside
#: its interval this step (a field of view's tightening above half the interval, an occlusion pair
#: closer than its tightening to the margin): those rows do not enforce what the uncertainty asks, so
#: the step is not certified. (A value already past a side is reported as violated at the start.)
CAPPED = "tightening capped"
#: The limits whose rows the twist bound is fitted to (``{id: limit}``), registered by their
#: ``num_rows`` (which the assembly asks of every limit before any row is filled).
TWIST_FITS = "uncertainty.twist_fits"
#: Largest widening of the stated uncertainty by the innovation monitor.
MAX_WIDENING = 8.0


#: The uncertain rows' twist bound grows at most this much per step from the previous command's twist ...
TWIST_GROWTH = 2.0
#: ... and is never below this (6,) [m/s, rad/s] (the first step, a start from rest).
TWIST_FLOOR = np.array([0.1, 0.1, 0.1, 0.5, 0.5, 0.5])
TWIST_FLOOR.flags.writeable = False


def default_twist_bound(context) -> np.ndarray:
    r""":math:`\max(\bar v_{floor}, g\,|J_c \dot q_{prev}|)` (6,) [m/s, rad/s] (:data:`TWIST_FLOOR`,
    :data:`TWIST_GROWTH`): how fast the command may become at this step before the field of view scales
    it down (:meth:`~qpservo.qp.limits.field_of_view.FieldOfViewLimit.tightening`)."""
    prev = context.q_dot_prev
    return TWIST_FLOOR if prev is None else np.maximum(TWIST_FLOOR, TWIST_GROWTH * np.abs(context.camera_jacobian @ prev))


def register_twist_fit(context, limit) -> None:
    """Have the step's twist bound fitted to ``limit``'s rows too (:func:`twist_bound`): ``limit`` has
    ``twist_fit(context)``, ``(rate, room)`` of :func:`fit_twist_bound` or ``None``."""
    fits = context.memo.get(TWIST_FITS)
    if fits is None:
        fits = context.memo[TWIST_FITS] = {}
    fits[id(limit)] = limit


def twist_bound(context, limit=None) -> np.ndarray:
    r"""Component-wise bound :math:`\bar v` (6,) [m/s, rad/s] on the believed camera twist
    :math:`J_c \dot q` of this step's command, which the uncertain limits tighten their rows for and
    enforce (rows :math:`-\bar v \le J_c \dot q \le \bar v`).

    Computed once per step, whichever limit asks first (``limit``, if given, is registered first with
    :func:`register_twist_fit`), so it does not depend on the order of the limits: the default
    :func:`default_twist_bound` scaled down (:func:`fit_twist_bound`) until the rate part of the
    tightening of every registered limit's rows (the field of view's) fits in the room each row has,
    never below :data:`TWIST_FLOOR`."""
    found = context.memo.get(TWIST_BOUND)
    if found is None:
        if limit is not None:
            register_twist_fit(context, limit)
        default = default_twist_bound(context)
        rows = [fit for fit in (lim.twist_fit(context) for lim in context.memo.get(TWIST_FITS, {}).values())
                if fit is not None]
        found = context.memo[TWIST_BOUND] = fit_twist_bound(default, TWIST_FLOOR, rows) if rows else default
    return found


def fit_twist_bound(default, floor, rows) -> np.ndarray:
    r"""The largest :math:`\bar v = \max(\bar v_{floor}, s\,\bar v_{default})`, :math:`s \in [0, 1]`, for
    which every row's rate part fits in its room: ``rows`` holds ``(rate, room)`` pairs, ``rate(vbar)``
    (m,) the rate part of the tightening [px] for a twist bound and ``room`` (m,) [px] what it may take
    (rows with ``room <= 0``, already in their band, are left out).

    ``rate`` is subadditive and positively homogeneous in the bound (that of
    :meth:`~qpservo.uncertainty.Uncertainty.rate_bound_from`), so with the components held at the floor
    fixed, :math:`rate(\bar v) \le rate(\bar v_{fixed}) + s\,rate(\bar v_{scaled})` is linear in s: s is
    solved for that set, the components it brings below the floor join it, and so on (at most 6
    rounds). Each row's rate part then fits: the tightened interval contains the current value unless
    the floor alone does not fit (the point is within the floor's tightening of a side)."""
    default, floor = np.asarray(default, dtype=float), np.asarray(floor, dtype=float)
    fixed = np.zeros(6, dtype=bool)
    s = 1.0
    for _ in range(7):
        held, scaled = np.where(fixed, floor, 0.0), np.where(fixed, 0.0, default)
        for rate, room in rows:
            c0, c1 = rate(held), rate(scaled)
            over = (room > 0.0) & (c0 + s * c1 > room)
            if over.any():
                with np.errstate(divide="ignore", invalid="ignore"):
                    ratio = np.where(c1[over] > 0.0, (room[over] - c0[over]) / c1[over], 0.0)
                s = min(s, max(0.0, float(ratio.min())))
        below = ~fixed & (s * default < floor)
        if not below.any():
            break
        fixed |= below
    return np.where(fixed, floor, s * default)


def position_bound(context):
    """``|xi|`` (6,) of the step's latency prediction, or ``None`` when the points were measured, not
    predicted (the predicted points' error: :func:`latency_bound`)."""
    return context.memo.get(DISPLACEMENT)


def to_pixels(camera, xy) -> np.ndarray:
    """Pixels (N, 2) [px] of normalized coordinates ``xy`` (N, 2) through ``camera``."""
    xy = np.asarray(xy, dtype=float).reshape(-1, 2)
    return np.column_stack([camera.u0 + camera.px * xy[:, 0], camera.v0 + camera.py * xy[:, 1]])


def point_terms(context, uncertainty, camera):
    """``(pixels (N, 2), uncertainty.rate_terms, e (2N,) or 0)`` of the step's tracked points through
    ``camera``, computed once per step, uncertainty and camera (``e``: the error bound of points
    predicted over the latency, :func:`latency_bound`)."""
    key = ("uncertainty.point_terms", uncertainty, camera.px, camera.py, camera.u0, camera.v0)
    found = context.memo.get(key)
    if found is None:
        points = context.tracked_points
        uv = to_pixels(camera, points.xy)
        predicted = latency_bound(context, uncertainty, camera)
        if predicted is None:
            e, terms = 0.0, uncertainty.rate_terms(camera, uv, points.Z)
        else:  # the rates around a predicted point: the truth within its error, the depth ratio drifted
            e, terms = predicted.error.ravel(), uncertainty.rate_terms(camera, uv, points.Z, predicted.spread)
        found = context.memo[key] = (uv, terms, e)
    return found


class PointPrediction:
    """What the innovation monitor asks of a limit that keeps the tracked points (the field of view,
    the occlusion limit): their pixels through its ``camera`` one period ahead and the bound its
    ``uncertainty`` puts on that prediction's error."""

    def to_pixels(self, xy) -> np.ndarray:
        """Pixels (N, 2) [px] of normalized coordinates ``xy`` (N, 2) through this limit's camera."""
        return to_pixels(self.camera, xy)

    def predicted_pixels(self, context, q_dot) -> np.ndarray:
        r"""The tracked points' pixels (N, 2) [px] one period after the command ``q_dot`` (n,) [rad/s]
        (linearised: :math:`u + dt\,\partial u/\partial q\,\dot q`)."""
        points = context.tracked_points
        if points is None:
            return np.zeros((0, 2))
        cam = self.camera
        rate = (points.jacobian @ q_dot).reshape(-1, 2) * np.array([cam.px, cam.py])
        return to_pixels(cam, points.xy) + context.dt * rate

    def prediction_bound(self, context, q_dot) -> np.ndarray:
        """Bound (N, 2) [px] on the error of :meth:`predicted_pixels` that the uncertainty (widened as at
        this step) allows for the command ``q_dot``: the believed points' error plus ``dt`` times the
        pixel-rate bound of the command's twist (zeros without uncertainty)."""
        U = widened_uncertainty(self.uncertainty, context)
        points = context.tracked_points
        if points is None:
            return np.zeros((0, 2))
        if U is None:
            return np.zeros((points.n, 2))
        _, terms, e = point_terms(context, U, self.camera)
        bound = context.dt * U.rate_bound_from(terms, np.abs(context.camera_jacobian @ q_dot))
        return bound if np.ndim(e) == 0 else bound + e.reshape(-1, 2)


def latency_bound(context, uncertainty, camera):
    """:meth:`~qpservo.uncertainty.Uncertainty.latency_bound` of the step's tracked points predicted over
    the latency (their pixels through ``camera``), computed once per step and camera; ``None`` when the
    points were measured, not predicted."""
    xi = context.memo.get(DISPLACEMENT)
    points = context.tracked_points
    if xi is None or points is None:
        return None
    key = ("uncertainty.latency_bound", uncertainty, camera.px, camera.py, camera.u0, camera.v0)
    found = context.memo.get(key)
    if found is None:
        uv = np.column_stack([camera.u0 + camera.px * points.xy[:, 0], camera.v0 + camera.py * points.xy[:, 1]])
        found = context.memo[key] = uncertainty.latency_bound(camera, uv, points.Z, xi)
    return found


def widened_uncertainty(uncertainty, context):
    """``uncertainty`` widened by the innovation monitor's factor of this step (``None`` stays)."""
    if uncertainty is None:
        return None
    w = context.memo.get(WIDENING, 1.0)
    return uncertainty if w == 1.0 else uncertainty.widened(w)


def tracked_xy(task, keep_visible) -> np.ndarray | None:
    """Normalized coordinates (N, 2) [-] of the points the visibility limits track (``keep_visible``,
    else the task's ``ImagePoint`` features, as :class:`~qpservo.qp.context.StepContext`), or ``None``."""
    if keep_visible is not None:
        points = [keep_visible] if isinstance(keep_visible, ImagePoint) else list(keep_visible)
    elif task is not None:
        points = [f for f, _ in task.pairs if isinstance(f, ImagePoint)]
    else:
        return None
    if not points:
        return None
    return np.vstack([p.value.reshape(-1, 2) for p in points])


@dataclass
class PredictionReport:
    """What the law predicted at one step and how well its earlier predictions held.

    Attributes:
        age: measurement age [s] the step was given (0 when none).
        compensated: whether the features and tracked points were predicted over the age.
        displacement: believed camera displacement since the image, :math:`\\log({}^mM_n)` (6,) [m, rad].
        shift_px: largest move of a tracked point by the prediction [px] (0 when not predicted).
        prediction_error_px: innovation of the prediction made for this measurement's time, the largest
            :math:`|u^{meas} - u^{pred}|` of a tracked point [px] (NaN when there is none to compare).
        allowed_px: what the stated uncertainty (times the widening then in force) allowed for it [px]
            plus the monitor's noise floor (NaN likewise).
        widening: factor applied to the stated uncertainty at this step (1: as stated).
        certified: the rows' twist bound covers the command (the tightening holds for it).
        status: ``"nominal"``, or a sentence saying that the innovation exceeded the allowed bound and the
            margins were widened.
    """

    age: float = 0.0
    compensated: bool = False
    displacement: np.ndarray = field(default_factory=lambda: np.zeros(6))
    shift_px: float = 0.0
    prediction_error_px: float = float("nan")
    allowed_px: float = float("nan")
    widening: float = 1.0
    certified: bool = True
    status: str = "nominal"


class LatencyPredictor:
    """History of the law's steps (time, joint positions, believed camera Jacobian) and the prediction
    of features over a measurement age (module docstring).

    Args:
        horizon: how far back the history goes [s], > 0: a measurement older than that cannot be
            predicted (:meth:`covers`).
    """

    def __init__(self, horizon: float = 1.0):
        self.horizon = float(horizon)
        self.history: deque = deque()  # (t_k [s], q_k (n,), J_c,k (6, n))
        self._dropped = False  # a step left the history (else it starts at the run's first step)

    def reset(self) -> None:
        self.history.clear()
        self._dropped = False

    def record(self, t: float, camera_jacobian: np.ndarray, q: np.ndarray) -> None:
        """Remember the step at time ``t`` [s]: its joint positions (n,) [rad] and camera Jacobian (6, n);
        steps older than ``t - horizon`` are forgotten."""
        history = self.history
        history.append((float(t), np.array(q, dtype=float), np.array(camera_jacobian, dtype=float)))
        while len(history) > 1 and history[1][0] <= t - self.horizon:  # the oldest kept starts the horizon
            history.popleft()
            self._dropped = True

    def covers(self, t: float, age: float) -> bool:
        """Whether the history reaches back to ``t - age`` [s] (or to the run's start: the robot is taken
        at rest before its first step)."""
        return not self._dropped or (bool(self.history) and self.history[0][0] <= t - age + 1e-9)

    def joints_at(self, t: float, now: float, q: np.ndarray) -> np.ndarray | None:
        """The joint positions (n,) [rad] at time ``t`` [s], when the joints are at ``q`` (n,) at ``now``:
        a recorded step's, else interpolated linearly between the steps around ``t`` (a command holds
        from one step to the next); before the first recorded step, that step's (the robot is taken at
        rest before its first step). ``None`` where the history no longer reaches (steps dropped past
        the horizon) or after ``now``."""
        if t > now + 1e-9:
            return None
        steps = self.history
        after_t, after_q = now, q
        for t_k, q_k, _ in reversed(steps):
            if t_k <= t + 1e-9:
                if abs(t_k - t) < 1e-9:
                    return q_k
                return q_k + (after_q - q_k) * ((t - t_k) / (after_t - t_k))
            after_t, after_q = t_k, q_k
        if abs(after_t - t) < 1e-9:
            return after_q
        return None if self._dropped else after_q  # before the first step: at rest there

    def displacement(self, t: float, age: float, q: np.ndarray) -> np.ndarray:
        r"""``mMn`` (4, 4): the believed camera motion from ``t - age`` to ``t`` [s], when the joints are
        at ``q`` (n,) [rad]: :math:`\prod_k \exp(J_{c,k} (q_{k+1} - q_k)\,\phi_k)` over the recorded steps
        since then (:math:`\phi_k` the part of step k's interval after ``t - age``)."""
        M = np.eye(4)
        start = t - age
        steps = list(self.history)
        for i, (t_k, q_k, J_k) in enumerate(steps):
            t_next, q_next = (steps[i + 1][0], steps[i + 1][1]) if i + 1 < len(steps) else (t, q)
            span = t_next - t_k
            if t_next <= start + 1e-12 or span <= 1e-12:
                continue
            fraction = min(1.0, (t_next - start) / span)
            M = M @ exp6(J_k @ (q_next - q_k) * fraction)
        return M

    @staticmethod
    def predict_points(points: ImagePoint, nMm: np.ndarray) -> ImagePoint:
        """The points moved rigidly into the new camera frame and re-projected (depths follow)."""
        xy, Z = points.value.reshape(-1, 2), points.Z
        P = np.column_stack([xy * Z[:, None], Z]) @ nMm[:3, :3].T + nMm[:3, 3]
        Zn = np.maximum(P[:, 2], 1e-6)
        return ImagePoint(P[:, 0] / Zn, P[:, 1] / Zn, Zn)

    def predict_feature(self, feature, mMn: np.ndarray, nMm: np.ndarray, xi: np.ndarray):
        """One feature at the new camera pose (module docstring)."""
        if type(feature) is ImagePoint:
            return self.predict_points(feature, nMm)
        if type(feature) is Translation and feature.kind == "cdMc":
            return Translation(feature.M @ mMn, "cdMc")
        if type(feature) is ThetaU and feature.kind == "cdRc":
            return ThetaU(feature.R @ mMn[:3, :3], "cdRc")
        return ShiftedFeature(feature, feature.interaction_matrix() @ xi)

    def predict(self, task, keep_visible, t: float, age: float, q: np.ndarray):
        """``(task, keep_visible, mMn)`` predicted from ``t - age`` to ``t`` (joints at ``q`` now): a new task
        of the predicted pairs (the original is untouched) and the predicted tracked points."""
        mMn = self.displacement(t, age, q)
        nMm = inverse(mMn)
        xi = log6(mMn)
        # the same pairs, masks and desired features (a feedforward or a label of the complete task holds)
        predicted = task.with_features([self.predict_feature(feature, mMn, nMm, xi) for feature, _ in task.pairs])
        jacobian = getattr(task, "joint_jacobian", None)
        if jacobian is not None:  # an EstimatedTask: its Jacobian stands
            predicted.joint_jacobian = jacobian
        elif isinstance(task, EstimatedInteraction):  # its estimated L stands (the measured rows)
            predicted = EstimatedInteraction(predicted, task.estimate)  # (the complete task's: the masks pick)
        if keep_visible is not None:
            keep_visible = (self.predict_points(keep_visible, nMm) if isinstance(keep_visible, ImagePoint)
                            else [self.predict_points(p, nMm) for p in keep_visible])
        return predicted, keep_visible, mMn


class ShiftedFeature(Feature):
    """A feature whose value is moved by ``delta`` (k,) (first-order prediction); its interaction
    matrix is the original's. Behaves as the original in a task (error to the original's desired)."""

    def __init__(self, feature, delta):
        self.feature, self.delta = feature, np.asarray(delta, dtype=float)

    @property
    def value(self) -> np.ndarray:
        return self.feature.value + self.delta

    @property
    def dim(self) -> int:
        return self.feature.dim

    def __len__(self) -> int:
        return self.feature.dim

    def interaction_matrix(self) -> np.ndarray:
        return self.feature.interaction_matrix()

    def check_desired(self, desired) -> None:
        self.feature.check_desired(desired)

    def error(self, desired=None) -> np.ndarray:
        return self.feature.wrap_error(self.feature.error(desired) + self.delta)


class InnovationMonitor:
    """Predicted tracked pixels per future time, compared with the measurement of that time (module
    docstring).

    Args:
        noise_px: innovation [px] always allowed (pixel noise, detection jitter), >= 0.
        decay: factor in (0, 1] by which the widening shrinks back towards 1 at each step whose
            innovation is within the allowed bound.
    """

    def __init__(self, noise_px: float = 1.0, decay: float = 0.9):
        self.noise_px, self.decay = float(noise_px), float(decay)
        self.widening = 1.0
        self._pending: deque = deque(maxlen=64)  # (t [s], uv (N, 2) [px], allowed (N, 2) [px], uncertain)

    def reset(self) -> None:
        self.widening = 1.0
        self._pending.clear()

    def expect(self, t: float, uv: np.ndarray, allowed: np.ndarray, uncertain: bool = True) -> None:
        """Remember the pixels (N, 2) [px] predicted for time ``t`` [s] and the error allowed (N, 2) [px];
        ``uncertain``: an uncertainty was stated (without one the innovation is reported, never widens)."""
        self._pending.append((float(t), np.array(uv, dtype=float), np.array(allowed, dtype=float), bool(uncertain)))

    def compare(self, t_image: float, uv: np.ndarray | None, dt: float) -> tuple[float, float, str]:
        """Compare the measured pixels (N, 2) of an image taken at ``t_image`` [s] with the prediction
        made for that time: ``(innovation [px], allowed [px], status)``; NaNs and ``"nominal"`` when
        there is none. Updates :attr:`widening`."""
        match = None
        while self._pending and self._pending[0][0] < t_image - 0.5 * dt:
            self._pending.popleft()
        if self._pending and abs(self._pending[0][0] - t_image) <= 0.5 * dt:
            match = self._pending.popleft()
        if match is None or uv is None or match[1].shape != np.shape(uv):
            return float("nan"), float("nan"), "nominal"
        gap = np.abs(np.asarray(uv, dtype=float) - match[1])
        allowed = match[2] + self.noise_px
        innovation, worst_allowed = float(gap.max()), float(allowed[np.unravel_index(gap.argmax(), gap.shape)])
        ratio = float((gap / allowed).max())
        if ratio > 1.0 and match[3]:
            self.widening = min(MAX_WIDENING, max(self.widening, 1.0) * ratio)
            return innovation, worst_allowed, (
                f"innovation {innovation:.3g} px above the {worst_allowed:.3g} px the stated uncertainty allows: "
                f"margins widened x{self.widening:.3g}")
        self.widening = max(1.0, self.widening * self.decay)
        return innovation, worst_allowed, "nominal"
