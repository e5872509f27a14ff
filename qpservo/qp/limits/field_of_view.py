r"""Field-of-view (visibility) limit on the predicted pixel position of every tracked image point.

The barrier of :mod:`~qpservo.qp.limits.barrier` on the pixel coordinates :math:`y = (u_1, v_1, u_2,
v_2, \dots)` (2N,) of the tracked points, with :math:`\partial u_i/\partial q = p_x L_{x,i} J_c` and
:math:`\partial v_i/\partial q = p_y L_{y,i} J_c` (1, n), and the interval the image shrunk by a margin:

.. math::
    \gamma (u_{min} + m - u_i) \le dt\, p_x L_{x,i} J_c\, \dot q \le \gamma (u_{max} - m - u_i)

and likewise for v. Rows of G: (u1, v1, u2, v2, ...), two-sided (2N rows) [px]. The damper form follows
the visibility constraints of Kanoun 2011 / Agravante 2019 (docs/conventions.md, "QP law").

With an :class:`~qpservo.uncertainty.Uncertainty`, each row is tightened by
:math:`b = e + dt\,\bar r / \gamma` [px]: :math:`\bar r` bounds the error of the believed pixel rate
(:meth:`~qpservo.uncertainty.Uncertainty.pixel_rate_bound`) for the step's camera-twist bound
:math:`\bar v` (which 6 more rows enforce, :math:`|J_c \dot q| \le \bar v`) and
:math:`e` the error of the believed pixel itself (a point predicted over the measurement latency,
:mod:`~qpservo.qp.prediction`), so the true point stays inside ``camera.bounds(margin)`` whenever the
truth is within the bounds (docs/conventions.md, "Constraints that hold for the real camera").
"""

from __future__ import annotations

import warnings
import weakref

import numpy as np

from ..._compiled import compiled
from ..._validation import read_only
from ...uncertainty import Uncertainty, as_uncertainty
from ..prediction import (
    CAPPED,
    PointPrediction,
    point_terms,
    register_twist_fit,
    twist_bound,
    widened_uncertainty,
)
from .barrier import Barrier, damped_rows


@compiled
def pixel_barrier(xy, J, scale, center, y, dy_dq):
    """Pixels ``y = center + scale xy`` (2N,) [px] of the normalized points xy (N, 2) and their
    Jacobian ``dy/dq = scale J`` (2N, n) [px per rad] from the points' Jacobian J (2N, n), in place
    (one pass)."""
    m, n = J.shape
    for r in range(m):
        a = scale[r]
        y[r] = center[r] + a * xy[r // 2, r % 2]
        for j in range(n):
            dy_dq[r, j] = a * J[r, j]


@compiled
def pixel_rows(G, lower, upper, xy, J, y_min, y_max, scale, center, dt, k):
    """The damped rows of the pixels of the points xy (N, 2) with Jacobian J (2N, n), in one pass (the
    row kernel of :class:`FieldOfViewLimit` without uncertainty): the pixel ``y`` and the rows of
    :func:`~qpservo.qp.limits.barrier.damped_rows` for ``y`` and ``dy/dq`` of :func:`pixel_barrier`,
    without writing either."""
    m, n = J.shape
    for r in range(m):
        a = scale[r]
        for j in range(n):
            G[r, j] = dt * (a * J[r, j])
        y = center[r] + a * xy[r // 2, r % 2]
        lower[r] = k * (y_min[r] - y)
        upper[r] = k * (y_max[r] - y)


def twist_rows(context, gain: float, y, dy_dq, lower, upper):
    r"""A barrier's rows ``(y, dy/dq, lower, upper)`` followed by the 6 rows that enforce the twist bound
    its tightening was computed for, :math:`-\bar v \le J_c \dot q \le \bar v`
    (:func:`~qpservo.qp.prediction.twist_bound`), in the barrier's form: ``y = 0``,
    ``dy/dq = J_c`` and the interval :math:`\pm \bar v\,dt/\gamma`."""
    side = twist_bound(context) * (context.dt / gain)
    return (np.concatenate([y, np.zeros(6)]), np.vstack([dy_dq, context.camera_jacobian]),
            np.concatenate([lower, -side]), np.concatenate([upper, side]))


def tightened_interval(y, y_min, y_max, b):
    r"""The interval ``[y_min + b_lo, y_max - b_up]`` of a barrier at y (m,) tightened by ``b`` (m,) >= 0
    (module docstring), at most half the interval (soft rows need lower <= upper; a row so capped no
    longer enforces the tightening, and :meth:`FieldOfViewLimit.barrier_rows` sets the step's
    :data:`~qpservo.qp.prediction.CAPPED`).

    A value inside ``[y_min, y_max]`` gets the whole tightening on both sides: from there the truth stays
    inside, :math:`D_{k+1} \ge (1-\gamma) D_k + \gamma e \ge 0`, and inside the band the rows ask at most
    :math:`\gamma b` of inward motion per step. A value already past a side (a start outside the margin)
    gets no tightening on that side: the plain damper brings it back, and the guarantee starts once it
    is inside.
    """
    b = np.minimum(b, 0.5 * (y_max - y_min))
    return y_min + np.where(y >= y_min, b, 0.0), y_max - np.where(y <= y_max, b, 0.0)


class FieldOfViewLimit(PointPrediction, Barrier):
    """Keep image points inside ``camera.bounds(margin)``.

    Which points: by default the ``ImagePoint`` features of the task; ``QPLaw.step(...,
    keep_visible=ImagePoint(...))`` names others (e.g. the marker corners of a PBVS task).

    Args:
        camera: :class:`~qpservo.camera.PinholeCamera`.
        margin: border margin m [px], >= 0.
        gain: damper gain gamma in (0, 1].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (rows in [px]).
        uncertainty: an :class:`~qpservo.uncertainty.Uncertainty` of the intrinsics, depths and hand-eye
            (or camera-extrinsics) transform: every row is tightened so that the true projection stays
            inside (module docstring); ``None``: the rows hold for the belief.

    ``camera``, ``margin``, ``gain`` and ``uncertainty`` may be reassigned between steps (checked again).
    """

    unit = "px"

    def __init__(self, camera, margin: float = 20.0, gain: float = 0.5, soft=False, slack_weight=1e4,
                 uncertainty: Uncertainty | None = None):
        super().__init__(gain, soft, slack_weight)
        self.uncertainty = uncertainty
        self._set_image(camera, margin)

    def _set_image(self, camera, margin) -> None:
        lower, upper = camera.bounds(margin)  # raises InvalidValueError on a bad margin
        lower.setflags(write=False)
        upper.setflags(write=False)
        self._camera, self._lower, self._upper, self._margin = camera, lower, upper, float(margin)
        self._scale = np.array([camera.px, camera.py], dtype=float)  # [px]
        self._center = np.array([camera.u0, camera.v0], dtype=float)  # [px]
        self._tiled = {}  # N -> constants of N points
        self._work_arrays = None

    @property
    def camera(self):
        """The :class:`~qpservo.camera.PinholeCamera` (may be reassigned: the margin is checked again)."""
        return self._camera

    @camera.setter
    def camera(self, value) -> None:
        self._set_image(value, self._margin)

    @property
    def margin(self) -> float:
        """Border margin [px]."""
        return self._margin

    @margin.setter
    def margin(self, value: float) -> None:
        self._set_image(self._camera, value)

    @property
    def lower(self) -> np.ndarray:
        """``(u_min, v_min)`` (2,) [px] of the image shrunk by the margin (read-only)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """``(u_max, v_max)`` (2,) [px] of the image shrunk by the margin (read-only)."""
        return self._upper

    @property
    def uncertainty(self) -> Uncertainty | None:
        """The stated :class:`~qpservo.uncertainty.Uncertainty` the rows allow for (``None``: none)."""
        return self._uncertainty

    @uncertainty.setter
    def uncertainty(self, value) -> None:
        self._uncertainty = as_uncertainty(value)

    def tightening(self, context) -> np.ndarray | None:
        r"""Per-row tightening :math:`b = e + dt\,\bar r/\gamma` (2N,) [px] of this step (module
        docstring), ``None`` without uncertainty. The widening of the innovation monitor and the predicted
        points' error come from the step (:mod:`~qpservo.qp.prediction`).

        The twist bound :math:`\bar v` is the step's (:func:`~qpservo.qp.prediction.twist_bound`, the same
        whichever uncertain limit asks first): the default one scaled down until every tightening of the
        field-of-view limits fits inside the point's current distance to its sides (the tightened interval
        then contains the current pixels, so ``q_dot = 0`` stays feasible), but not below
        :data:`~qpservo.qp.prediction.TWIST_FLOOR`: the command slows down as a point nears a side."""
        U = widened_uncertainty(self._uncertainty, context)
        if U is None or U.is_zero or context.tracked_points is None:
            return None
        _, terms, e = point_terms(context, U, self.camera)
        k = context.dt / self._gain
        return e + k * U.rate_bound_from(terms, twist_bound(context, self)).ravel()

    def twist_fit(self, context):
        """``(rate, room)`` of this step's rows for :func:`~qpservo.qp.prediction.fit_twist_bound`: the rate
        part of the tightening (2N,) [px] as a function of the twist bound, and the room (2N,) [px] each
        row leaves it (the distance to the nearer side less the predicted points' error); ``None``
        without uncertainty."""
        U = widened_uncertainty(self._uncertainty, context)
        points = context.tracked_points
        if U is None or U.is_zero or points is None:
            return None
        uv, terms, e = point_terms(context, U, self.camera)
        k = context.dt / self._gain
        lower, upper = self._constants(points.n)[:2]
        y = uv.ravel()
        return (lambda vbar: k * U.rate_bound_from(terms, vbar).ravel()), np.minimum(y - lower, upper - y) - e

    @property
    def row_kernel(self):
        """:func:`pixel_rows` (without uncertainty: the pixels and the rows in one pass), else the
        barrier's :func:`~qpservo.qp.limits.barrier.damped_rows` of the tightened rows."""
        return pixel_rows if self._uncertainty is None else damped_rows

    _derived = frozenset({"_work_arrays"})

    @property
    def kernel_inputs(self) -> dict | None:
        """The tracked points (``None`` with an uncertainty: the tightened rows are made at every step)."""
        return {0: "tracked_xy", 1: "tracked_jacobian"} if self._uncertainty is None else None

    def row_kernel_args(self, context, dt: float) -> tuple:
        if self._uncertainty is not None:
            return super().row_kernel_args(context, dt)
        points = context.tracked_points
        return (context.tracked_xy, context.tracked_jacobian, *self._constants(points.n), dt, self._gain)

    def barrier_rows(self, context):
        y, dy_dq = self.barrier(context)
        y_min, y_max = self.interval(context)
        b = None if self._uncertainty is None else self.tightening(context)
        if b is None:
            return y, dy_dq, y_min, y_max
        lower, upper = tightened_interval(y, y_min, y_max, b)
        if np.any((b > 0.5 * (y_max - y_min)) & (y >= y_min) & (y <= y_max)):
            context.memo[CAPPED] = True  # these rows do not enforce the whole tightening
        return twist_rows(context, self._gain, y, dy_dq, lower, upper)

    def _constants(self, n_points: int):
        """``(y_min, y_max, scale, center)`` (2N,) [px] of N points, built once per N."""
        found = self._tiled.get(n_points)
        if found is None:
            found = self._tiled[n_points] = tuple(read_only(np.tile(a, n_points).copy()) for a in (  # (owning:
                self.lower, self.upper, self._scale, self._center))  # a composed call packs them)
        return found

    def _work(self, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
        """Work arrays ``y`` (m,) and ``dy/dq`` (m, n), kept while the sizes are unchanged."""
        work = self._work_arrays
        if work is None or work[1].shape != (m, n):
            work = self._work_arrays = (np.empty(m), np.empty((m, n)))
        return work

    def pixels(self, context) -> np.ndarray:
        """Pixel coordinates (N, 2) [px] of the tracked points."""
        points = context.tracked_points
        return self._center + self._scale * points.xy if points is not None else np.zeros((0, 2))

    def num_rows(self, context) -> int:
        points = context.tracked_points
        if points is None:
            if context.keep_visible is None and self not in _WARNED:
                _warn_nothing_in_view(self, context.task)
            return 0
        if self._uncertainty is None or self._uncertainty.is_zero:
            return 2 * points.n
        register_twist_fit(context, self)  # the step's twist bound is fitted to these rows, whoever asks first
        return 2 * points.n + 6

    def interval(self, context):
        return self._constants(context.tracked_points.n)[:2]

    def barrier(self, context):
        points = context.tracked_points
        _, _, scale, center = self._constants(points.n)
        y, dy_dq = self._work(2 * points.n, context.nv)
        pixel_barrier(points.xy, points.jacobian, scale, center, y, dy_dq)
        return y, dy_dq

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        points = None if context is None else context.tracked_points
        if points is not None and row >= 2 * points.n:
            return f"{self.name}[camera twist {row - 2 * points.n} {'max' if side == 'upper' else 'min'}]"
        i = row // 2 if points is None else points.number(row // 2)  # (measurements lost: the desired numbering)
        return f"{self.name}[point {i} {'uv'[row % 2]} {'max' if side == 'upper' else 'min'}]"


#: The field-of-view limits that said once that they keep nothing in view.
_WARNED: weakref.WeakSet = weakref.WeakSet()


def _warn_nothing_in_view(limit: FieldOfViewLimit, task) -> None:
    """Warn (once per limit) that a task whose measured features hold no ``ImagePoint`` gives the limit
    no point to keep in view, so that it constrains nothing (a task whose measurements are all lost
    is stopped by the law: nothing to say)."""
    pairs = getattr(task, "pairs", None)
    if not pairs:
        return
    _WARNED.add(limit)
    kinds = sorted({type(feature).__name__ for feature, _ in pairs})
    warnings.warn(f"{limit.name} keeps nothing in view: it keeps the task's ImagePoint features in the image, "
                  f"and this task has none ({', '.join(kinds)}); pass keep_visible=qs.ImagePoint(...) (e.g. the "
                  "tracked object's corners) to the step", UserWarning, stacklevel=2)
