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
(:meth:`~qpservo.uncertainty.Uncertainty.pixel_rate_bound`) for the step's camera-twist bound and
:math:`e` the error of the believed pixel itself (a point predicted over the measurement latency,
:mod:`~qpservo.qp.prediction`), so the true point stays inside ``camera.bounds(margin)`` whenever the
truth is within the bounds (docs/conventions.md, "Constraints that hold for the real camera").
"""

from __future__ import annotations

import numpy as np

from ..._compiled import compiled
from ...errors import InvalidValueError
from ...uncertainty import Uncertainty
from ..prediction import position_bound, twist_bound, widened_uncertainty
from .barrier import Barrier


@compiled
def pixel_barrier(xy, J, scale, center, y, dy_dq):
    """Pixels ``y = center + scale xy`` (2N,) [px] of the normalized points xy (N, 2) and their
    Jacobian ``dy/dq = scale J`` (2N, n) [px per rad] from the points' Jacobian J (2N, n), in place."""
    np.multiply(scale, xy.ravel(), y)
    y += center
    np.multiply(scale.reshape(-1, 1), J, dy_dq)


def tightened_interval(y, y_min, y_max, b):
    r"""The interval ``[y_min + b_lo, y_max - b_up]`` of a barrier tightened by ``b`` (m,) >= 0, each side's
    tightening capped at the current distance to it, :math:`b_{up} = \min(b, \max(y_{max} - y, 0))` (and
    at half the interval): the tightened rows never exclude the current value, so they ask no more than
    "do not move outwards" of a point inside the band (``q_dot = 0`` stays feasible, as with the plain
    rows), and from a value at least b inside they keep the truth inside (module docstring)."""
    half = 0.5 * (y_max - y_min)
    b = np.minimum(b, half)
    b_up = np.minimum(b, np.maximum(y_max - y, 0.0))
    b_lo = np.minimum(b, np.maximum(y - y_min, 0.0))
    return y_min + b_lo, y_max - b_up


class FieldOfViewLimit(Barrier):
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

    ``margin``, ``gain`` and ``uncertainty`` may be reassigned between steps (checked again).
    """

    unit = "px"

    def __init__(self, camera, margin: float = 20.0, gain: float = 0.5, soft=False, slack_weight=1e4,
                 uncertainty: Uncertainty | None = None):
        super().__init__(gain, soft, slack_weight)
        self.camera = camera
        self.uncertainty = uncertainty
        self._scale = np.array([camera.px, camera.py], dtype=float)  # [px]
        self._center = np.array([camera.u0, camera.v0], dtype=float)  # [px]
        self.margin = margin

    @property
    def margin(self) -> float:
        """Border margin [px]."""
        return self._margin

    @margin.setter
    def margin(self, value: float) -> None:
        self.lower, self.upper = self.camera.bounds(value)  # raises InvalidValueError on a bad margin
        self._margin = float(value)
        self._tiled = {}  # N -> constants of N points
        self._work_arrays = None

    @property
    def uncertainty(self) -> Uncertainty | None:
        """The stated :class:`~qpservo.uncertainty.Uncertainty` the rows allow for (``None``: none)."""
        return self._uncertainty

    @uncertainty.setter
    def uncertainty(self, value) -> None:
        if value is not None and not isinstance(value, Uncertainty):
            raise InvalidValueError(f"uncertainty must be a qpservo.Uncertainty or None, got {type(value).__name__}")
        self._uncertainty = value

    def tightening(self, context) -> np.ndarray | None:
        r"""Per-row tightening :math:`b = e + dt\,\bar r/\gamma` (2N,) [px] of this step (module
        docstring), ``None`` without uncertainty. The twist bound, the widening of the innovation
        monitor and the predicted points' error come from the step (:mod:`~qpservo.qp.prediction`)."""
        U = widened_uncertainty(self._uncertainty, context)
        points = context.tracked_points
        if U is None or points is None:
            return None
        uv = self.pixels(context)
        b = (context.dt / self._gain) * U.pixel_rate_bound(self.camera, uv, points.Z, twist_bound(context)).ravel()
        xi = position_bound(context)
        if xi is not None:  # predicted points: the error of the prediction over the displacement xi
            b = b + U.pixel_rate_bound(self.camera, uv, points.Z, xi).ravel()
        return b

    def to_pixels(self, xy) -> np.ndarray:
        """Pixels (N, 2) [px] of normalized coordinates ``xy`` (N, 2) through this limit's camera."""
        return self._center + self._scale * np.asarray(xy, dtype=float).reshape(-1, 2)

    def predicted_pixels(self, context, q_dot) -> np.ndarray:
        r"""The tracked points' pixels (N, 2) [px] one period after the command ``q_dot`` (n,) [rad/s]
        (linearised: :math:`u + dt\,\partial u/\partial q\,\dot q`)."""
        points = context.tracked_points
        if points is None:
            return np.zeros((0, 2))
        _, _, scale, _ = self._constants(points.n)
        return self.pixels(context) + (context.dt * scale * (points.jacobian @ q_dot)).reshape(-1, 2)

    def prediction_bound(self, context, q_dot) -> np.ndarray:
        """Bound (N, 2) [px] on the error of :meth:`predicted_pixels` that the uncertainty (widened as at
        this step) allows for the command ``q_dot``: the believed points' error plus ``dt`` times the
        pixel-rate bound of the command's twist (zeros without uncertainty)."""
        U = widened_uncertainty(self._uncertainty, context)
        points = context.tracked_points
        if points is None:
            return np.zeros((0, 2))
        if U is None:
            return np.zeros((points.n, 2))
        uv = self.pixels(context)
        bound = context.dt * U.pixel_rate_bound(self.camera, uv, points.Z, np.abs(context.camera_jacobian @ q_dot))
        xi = position_bound(context)
        if xi is not None:
            bound = bound + U.pixel_rate_bound(self.camera, uv, points.Z, xi)
        return bound

    def barrier_rows(self, context):
        y, dy_dq = self.barrier(context)
        y_min, y_max = self.interval(context)
        b = self.tightening(context)
        if b is None:
            return y, dy_dq, y_min, y_max
        return (y, dy_dq, *tightened_interval(y, y_min, y_max, b))

    def _constants(self, n_points: int):
        """``(y_min, y_max, scale, center)`` (2N,) [px] of N points, built once per N."""
        found = self._tiled.get(n_points)
        if found is None:
            found = self._tiled[n_points] = (np.tile(self.lower, n_points), np.tile(self.upper, n_points),
                                             np.tile(self._scale, n_points), np.tile(self._center, n_points))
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
        return 0 if points is None else 2 * points.n

    def interval(self, context):
        return self._constants(context.tracked_points.n)[:2]

    def barrier(self, context):
        points = context.tracked_points
        _, _, scale, center = self._constants(points.n)
        y, dy_dq = self._work(2 * points.n, context.nv)
        pixel_barrier(points.xy, points.jacobian, scale, center, y, dy_dq)
        return y, dy_dq

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        return f"{self.name}[point {row // 2} {'uv'[row % 2]} {'max' if side == 'upper' else 'min'}]"
