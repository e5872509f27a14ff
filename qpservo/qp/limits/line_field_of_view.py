r"""Field-of-view limit of an image line: where it crosses given image rows stays inside the image.

A line :math:`x\cos\theta + y\sin\theta = \rho` (:class:`~qpservo.features.lines.Line`) crosses the
normalized row :math:`y_r` at :math:`x_r = (\rho - y_r \sin\theta)/\cos\theta`, the pixel
:math:`u_r = u_0 + p_x x_r`. The barrier of :mod:`~qpservo.qp.limits.barrier` on
:math:`y = (u_{r_1}, u_{r_2}, \dots)` [px], line after line, with the Jacobian of the line's own
interaction matrix :math:`L_\ell` (2, 6) (the rows (rho, theta) of the task's current line):

.. math::
    \frac{\partial u_r}{\partial q} = p_x \begin{bmatrix} \dfrac{1}{\cos\theta} &
    \dfrac{x_r \sin\theta - y_r\cos\theta}{\cos\theta} \end{bmatrix} L_\ell\, J_c, \qquad
    \gamma (m - u_r) \le dt\, \frac{\partial u_r}{\partial q} \dot q \le \gamma (W - 1 - m - u_r)

The crossing of a row is where a line that runs across the image (a floor line ahead of a mobile
robot) leaves it; a line's 3-D points slide along it as the camera moves, so the point rows of
:class:`~.field_of_view.FieldOfViewLimit` would predict another motion. A line within 1e-3 of
horizontal in the image has no crossing: its rows are left open (``y`` at the middle, zero Jacobian).
"""

from __future__ import annotations

import numpy as np

from ...errors import InvalidValueError
from ...features.lines import Line
from .barrier import Barrier

_HORIZONTAL = 1e-3  # |cos theta| below this: the line has no crossing of a row


class LineFieldOfViewLimit(Barrier):
    """Keep where every :class:`~qpservo.features.lines.Line` of the task crosses the image rows
    ``rows_px`` inside ``[margin, W - 1 - margin]`` [px].

    Args:
        camera: :class:`~qpservo.camera.PinholeCamera`.
        rows_px: image rows v [px] (M,), inside the image: in ``[0, H - 1]`` (``camera.bounds(0)``).
        margin: border margin m [px], >= 0; gain: damper gain gamma in (0, 1].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit` (rows in [px]).

    Rows: line after line, row after row (M per line). ``camera``, ``rows_px`` and ``margin`` may be
    reassigned between steps (checked again).
    """

    unit = "px"

    def __init__(self, camera, rows_px=(120.0, 380.0), margin: float = 20.0, gain: float = 0.5, soft=False,
                 slack_weight=1e4):
        super().__init__(gain, soft, slack_weight)
        self._set_image(camera, rows_px, margin)

    def _set_image(self, camera, rows_px, margin) -> None:
        try:
            rows = np.array(np.atleast_1d(np.asarray(rows_px, dtype=float)))
        except (TypeError, ValueError):
            rows = np.array([np.nan])
        last = camera.height - 1  # the image's rows are 0 .. H - 1 (camera.bounds(0))
        if rows.ndim != 1 or rows.size == 0 or not np.all((rows >= 0) & (rows <= last)):
            outside = rows[~((rows >= 0) & (rows <= last))] if rows.ndim == 1 else np.zeros(0)
            why = f": {outside.tolist()} outside" if outside.size and np.isfinite(outside).all() else ""
            raise InvalidValueError(f"rows_px must be image rows (a non-empty list of numbers) inside the image, in "
                                    f"[0, {last:g}] px (its {camera.height:g} rows 0 .. {last:g}), got {rows_px!r}{why}")
        lower, upper = camera.bounds(margin)  # raises InvalidValueError on a bad margin
        rows.setflags(write=False)
        self._camera, self._rows_px, self._margin = camera, rows, float(margin)
        self._y = (rows - camera.v0) / camera.py  # normalized ordinates of the rows
        self._u_bounds = (float(lower[0]), float(upper[0]))
        self._intervals = {}

    @property
    def camera(self):
        """The :class:`~qpservo.camera.PinholeCamera` (may be reassigned; rows and margin checked again)."""
        return self._camera

    @camera.setter
    def camera(self, value) -> None:
        self._set_image(value, self._rows_px, self._margin)

    @property
    def rows_px(self) -> np.ndarray:
        """Image rows (M,) [px] where each line is kept in view (read-only; may be reassigned)."""
        return self._rows_px

    @rows_px.setter
    def rows_px(self, value) -> None:
        self._set_image(self._camera, value, self._margin)

    @property
    def margin(self) -> float:
        """Border margin [px]."""
        return self._margin

    @margin.setter
    def margin(self, value: float) -> None:
        self._set_image(self._camera, self._rows_px, value)

    @staticmethod
    def lines(context) -> list[Line]:
        """The task's current :class:`~qpservo.features.lines.Line` features."""
        task = context.task
        return [] if task is None else [f for f, _ in task.pairs if isinstance(f, Line)]

    def num_rows(self, context) -> int:
        return self._y.size * sum(f.n for f in self.lines(context))

    def interval(self, context):
        m = self.num_rows(context)
        found = self._intervals.get(m)
        if found is None:
            found = self._intervals[m] = (np.full(m, self._u_bounds[0]), np.full(m, self._u_bounds[1]))
        return found

    def barrier(self, context):
        cam, y_r = self.camera, self._y
        lines = self.lines(context)
        task = context.task
        if task.interaction == "current" and len(lines) == len(task.pairs):
            LJ = context.task_jacobian  # the task's rows are these lines' current matrix: reuse them
        else:
            LJ = np.vstack([f.interaction_matrix() for f in lines]) @ context.camera_jacobian
        rho = np.concatenate([f.rho for f in lines])
        theta = np.concatenate([f.theta for f in lines])
        c, s = np.cos(theta), np.sin(theta)
        crossing = np.abs(c) >= _HORIZONTAL  # (N,): a horizontal line has no crossing, its rows open
        c_safe = np.where(crossing, c, 1.0)
        x_r = (rho[:, None] - np.outer(s, y_r)) / c_safe[:, None]  # (N, M)
        d_rho = np.broadcast_to((1.0 / c_safe)[:, None], x_r.shape)
        d_theta = (x_r * s[:, None] - np.outer(c, y_r)) / c_safe[:, None]
        y = np.where(crossing[:, None], cam.u0 + cam.px * x_r, cam.u0).reshape(-1)
        dy_dq = cam.px * (d_rho[:, :, None] * LJ[0::2][:, None, :] + d_theta[:, :, None] * LJ[1::2][:, None, :])
        dy_dq[~crossing] = 0.0
        return y, dy_dq.reshape(-1, LJ.shape[1])

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        m = self._y.size
        return (f"{self.name}[line {row // m} row {self.rows_px[row % m]:g} px "
                f"{'max' if side == 'upper' else 'min'}]")
