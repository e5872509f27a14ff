r"""Field-of-view (visibility) limit on the predicted pixel position of every tracked image point.

For point i at pixel :math:`(u_i, v_i)` with normalized Jacobian :math:`J_{x,i}, J_{y,i} = L_{x,i} J_c,
L_{y,i} J_c` (1, n), the next position :math:`u_i + dt\, p_x J_{x,i} \dot q` must stay in the image
shrunk by a margin, with a damper gain :math:`\gamma` (points near the border are pushed back smoothly):

.. math::
    \gamma (u_{min} + m - u_i) \le dt\, p_x J_{x,i} \dot q \le \gamma (u_{max} - m - u_i)

and likewise for v with :math:`p_y, J_{y,i}`. Rows of G: the upper sides of (u1, v1, u2, v2, ...),
then their lower sides (4N rows). Source: this project's conventions.md ("QP law"); the damper form
follows Kanoun 2011 / Agravante 2019 visibility constraints.
"""

from __future__ import annotations

import numpy as np

from ..state import ServoState
from .base import Limit, check_gain


class FieldOfViewLimit(Limit):
    """Keep image points inside ``camera.bounds(margin)``.

    Which points: by default the ``ImagePoint`` features of the task; ``QPLaw.step(...,
    keep_visible=ImagePoint(...))`` names others (e.g. the marker corners of a PBVS task).

    Args:
        camera: :class:`~qpservo.camera.PinholeCamera`.
        margin: border margin m [px], >= 0.
        gain: damper gain gamma in (0, 1].
        soft, slack_weight: see :class:`~qpservo.qp.limits.base.Limit`.
    """

    def __init__(self, camera, margin: float = 20.0, gain: float = 0.5, soft=False, slack_weight=1e4):
        super().__init__(soft, slack_weight)
        self.camera = camera
        self.lower, self.upper = camera.bounds(margin)  # raises InvalidValueError on a bad margin
        self.margin = float(margin)
        self.gain = check_gain("FieldOfViewLimit gain", gain)
        self._scale = np.array([camera.px, camera.py])
        self._center = np.array([camera.u0, camera.v0])

    def pixels(self, state: ServoState) -> np.ndarray:
        """Pixel coordinates (N, 2) [px] of the tracked points."""
        return self._center + self._scale * state.points_xy

    def compute_qp_inequalities(self, state: ServoState, dt: float) -> tuple[np.ndarray, np.ndarray]:
        r"""``G`` (4N, n) [px per rad/s], ``h`` (4N,) [px] of the module docstring (dt folded into G):
        upper sides of (u1, v1, ...) then lower sides; no rows without tracked points."""
        if state.points_xy is None or state.points_J is None:
            return np.zeros((0, state.nv)), np.zeros(0)
        uv = self.pixels(state)
        n_pts = uv.shape[0]
        # dt * (px, py) per row of the interleaved (x1, y1, x2, y2, ...) Jacobian
        Jp = state.points_J * np.tile(self._scale * dt, n_pts)[:, None]
        G = np.vstack([Jp, -Jp])
        h = self.gain * np.concatenate([(self.upper - uv).ravel(), (uv - self.lower).ravel()])
        return G, h

    def row_label(self, row: int, state: ServoState | None = None) -> str:
        n2 = row % (2 * (state.points_xy.shape[0])) if state is not None and state.points_xy is not None else row
        side = "max" if state is None or row < 2 * state.points_xy.shape[0] else "min"
        return f"{self.name}[point {n2 // 2} {'uv'[n2 % 2]} {side}]"
