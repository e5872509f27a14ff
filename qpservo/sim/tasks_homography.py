r"""Model-free 2-1/2D visual servoing (Malis, Chaumette & Boudet 1999) from the homography between the
desired and the current images of a planar target: no 3D model, no pose estimate.

From the N >= 4 matched points, :func:`qpservo.vision.homography.partial_pose` gives
:math:`{}^cR_{c^*}`, the plane normal :math:`n^*` and the homography H (:math:`m \propto H m^*`). The
2-1/2D feature of :class:`~qpservo.features.two_half_d.TwoHalfD` is built from them, for a reference
point of the target plane whose desired image is :math:`m^*_r`, the centroid of the desired image
points:

.. math::
    s = \big(x_r,\ y_r,\ \log(Z_r/Z^*_r),\ \theta u({}^{c^*}R_c)\big), \qquad
    (x_r, y_r, 1) \propto H m^*_r, \quad \frac{Z_r}{Z^*_r} = e_3^T H m^*_r, \quad
    {}^{c^*}R_c = {}^cR_{c^*}^T

and its interaction matrix is the feature's own (with :math:`Z_r = (Z_r/Z^*_r)\, Z^*_r`).

**The one metric scalar**, :math:`Z^*_r` [m], the reference point's depth at the desired pose, appears
only in the translational columns of the interaction matrix. Here it is the true depth at the desired
pose, as if measured once when the desired image was taken (a range reading or the known stand-off),
times ``depth_scale`` (a depth error of the controller). An error in it changes the camera's path, not
where the servo converges: the feature's value is the same.

**Points kept in view.** The measured points, with the depths the homography gives them:
:math:`Z_i = (e_3^T H m^*_i)\, Z^*_i`, :math:`Z^*_i = Z^*_r\, (n^{*T} m^*_r)/(n^{*T} m^*_i)` (on the
plane :math:`n^{*T} X^* = d^*`), with the last defined normal (it is undefined at a pure rotation).
"""

from __future__ import annotations

import numpy as np

from .._validation import as_finite, positive_number
from ..camera import PinholeCamera
from ..errors import InvalidValueError
from ..features.points import ImagePoint
from ..features.two_half_d import TwoHalfD
from ..task import VisualTask
from ..vision.homography import MIN_CONDITIONING, PartialPose, partial_pose
from .tasks import TaskBuilder, _normalized


class HomographyTwoHalfDTask(TaskBuilder):
    r"""2-1/2D servoing from the homography of the matched points (no target model).

    Args:
        camera, interaction, true_camera: as :class:`~qpservo.sim.tasks.TaskBuilder`; depth: ``"true"``
            only (the depths come from the homography; ``"desired"`` is refused: it would not apply).
        depth_scale: the controller's desired depth is the true one times this [-] (1 = exact).
        kind: target kind whose tracked points are matched (>= 4 coplanar points: ``aruco`` corners,
            ``square`` corners, ``four_points`` disc centres).
        reference_normal: (3,) prior of the target normal in the desired camera for the first image
            (then the previous choice is the reference); ``(0, 0, 1)``: the target faces the camera.
        min_conditioning: see :func:`qpservo.vision.homography.estimate_homography`.

    Attributes:
        estimate: the last :class:`~qpservo.vision.homography.PartialPose` (``None`` before the first).
        Z_ref: the reference point's desired depth :math:`Z^*_r` [m] the controller uses.
    """

    kind = "aruco"

    @classmethod
    def check_depth(cls, depth: str, depth_scale: float) -> None:
        super().check_depth(depth, depth_scale)
        if depth == "desired":
            raise InvalidValueError(
                "HomographyTwoHalfDTask does not model depth='desired': its depths come from the homography "
                "and the desired depth Z*_r; use depth='true' with a depth_scale for a depth error")

    def __init__(self, camera: PinholeCamera, interaction: str = "current", depth: str = "true",
                 depth_scale: float = 1.0, true_camera: PinholeCamera | None = None, kind: str = "aruco",
                 reference_normal=(0.0, 0.0, 1.0), min_conditioning: float = MIN_CONDITIONING):
        super().__init__(camera, interaction, depth, depth_scale, true_camera)
        self.kind = kind
        self.reference_normal = as_finite("reference_normal", reference_normal, shape=(3,))
        if not np.linalg.norm(self.reference_normal) > 0.0:
            raise InvalidValueError(f"reference_normal must be a non-zero (3,) vector, got {reference_normal}")
        self.min_conditioning = positive_number("min_conditioning [-]", min_conditioning)
        self.estimate: PartialPose | None = None
        self._normal = self.reference_normal.copy()

    def set_desired(self, cdMo, oP) -> None:
        """The desired image (the points projected at ``cdMo``, as an image taken there) and
        :math:`Z^*_r`, the depth at ``cdMo`` of the plane point imaged at their centroid."""
        super().set_desired(cdMo, oP)
        self.xy_ref = self.xy_desired.mean(axis=0)
        normal = self.cdMo[:3, :3] @ np.array([0.0, 0.0, 1.0])  # target plane z = 0
        distance = float(normal @ self.cdMo[:3, 3])
        ray = np.array([self.xy_ref[0], self.xy_ref[1], 1.0])
        if abs(normal @ ray) < 1e-9 or distance / (normal @ ray) <= 0.0:
            raise InvalidValueError("the desired image's centroid does not see the target plane in front")
        self.Z_ref = distance / float(normal @ ray) * self.depth_scale
        self.desired = TwoHalfD(self.xy_ref[0], self.xy_ref[1], self.Z_ref, self.Z_ref, np.eye(3))
        self.estimate = None
        self._normal = self.reference_normal.copy()

    def build(self, obs, cMo_true):
        """The 2-1/2D task of the points found (>= 4) and those points to keep in view; ``None`` when
        fewer than 4 are found or they give no valid homography. ``cMo_true`` is not used."""
        found = np.asarray(obs.found, dtype=bool)
        if found.sum() < 4:
            return None
        xy = _normalized(self.camera, obs.uv[found])
        xy_desired = self.xy_desired[found]
        try:
            est = partial_pose(xy, xy_desired, self._normal, self.min_conditioning)
            (x, y), ratio = est.transfer(self.xy_ref)
        except InvalidValueError:  # degenerate view or no physical solution: no measurement this frame
            return None
        self.estimate = est
        if not est.rotation_only:
            self._normal = est.normal
        task = VisualTask(self.interaction)
        task.add(TwoHalfD(x, y, ratio * self.Z_ref, self.Z_ref, est.cdRc), self.desired)
        return task, ImagePoint(xy[:, 0], xy[:, 1], self._depths_in_view(est, xy_desired))

    def _depths_in_view(self, est: PartialPose, xy_desired: np.ndarray) -> np.ndarray:
        """Estimated current depths Z_i [m] of the matched points (see the module docstring)."""
        n = self._normal
        along = np.column_stack([xy_desired, np.ones(len(xy_desired))]) @ n
        along_ref = n @ np.array([self.xy_ref[0], self.xy_ref[1], 1.0])
        if np.all(along > 0.0) and along_ref > 0.0:
            Z_desired = self.Z_ref * along_ref / along
        else:  # the prior normal does not fit the points: one depth for all
            Z_desired = np.full(len(xy_desired), self.Z_ref)
        return est.depth_ratio * Z_desired
