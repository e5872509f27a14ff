r"""Controllers the harness can run: one call signature over the classic law and the QP law.

``controller(task, robot, q, keep_visible=None, target_motion=None, measurement_age=None) -> Command``
(q (n,) [rad], the measurement's age [s]).
Both read the task Jacobian from one :class:`~qpservo.qp.context.StepContext` (so the Jacobian is
composed in one place): :math:`J = L\,{}^cJ_c(q)` eye-in-hand or :math:`J = -L\,{}^cV_f\,{}^fV_e\,{}^eJ_e`
eye-to-hand. The classic law applies Chaumette 2014, eq. 8, optionally with ViSP's joint-limit avoidance
(eqs. 9-10); the QP law is :meth:`qpservo.laws.qp.QPLaw.step`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..laws.classic import ClassicLaw
from ..qp.context import StepContext, feedforward_term
from ..spatial import inverse, twist_transform


@dataclass
class Command:
    """One control step's output: joint velocity (n,) [rad/s], status, solve / build times [s], and
    the task Jacobian J (k, n) the command was computed with (the loop's feed-forward estimate uses it)."""

    q_dot: np.ndarray
    status: str = "ok"
    solve_time: float = 0.0
    build_time: float = 0.0
    J: np.ndarray | None = None


class ClassicController:
    """Chaumette 2014, eq. 8 on the robot, eye-in-hand (default) or eye-to-hand (``fMc`` of the fixed camera).

    Args:
        law: a :class:`~qpservo.laws.classic.ClassicLaw`.
        joint_limit_avoidance: add ViSP's joint-limit avoidance secondary task (large projector).
        fMc: fixed camera pose (4, 4) in the robot base frame for eye-to-hand, else ``None``.
    """

    name = "classic"

    def __init__(self, law: ClassicLaw, joint_limit_avoidance: bool = False, fMc=None):
        self.law = law
        self.joint_limit_avoidance = joint_limit_avoidance
        self.fMc = fMc

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None, measurement_age=None) -> Command:
        t0 = time.perf_counter()
        ctx = StepContext(robot, q, task, fMc=self.fMc)
        if target_motion is not None:
            ctx.feedforward = feedforward_term(ctx.error.shape[0], target_motion=target_motion)
        q_dot = self.law.step(ctx)
        J = ctx.task_jacobian
        if self.joint_limit_avoidance:
            # as ViSP's examples: the primary task's commanded velocity, not the measured one (a joint
            # held at its limit measures zero velocity, which would switch the avoidance off)
            q_dot = q_dot + self.law.joint_limit_avoidance(q, q_dot, robot.q_min, robot.q_max)
        return Command(q_dot, "ok", solve_time=time.perf_counter() - t0, J=J)


class QPController:
    """The QP law: ``law.step(task, robot, q, keep_visible, target_motion=..., measurement_age=...)``.
    The last step's :class:`~qpservo.qp.prediction.PredictionReport` (or ``None``) is kept in
    :attr:`prediction` and appended to :attr:`predictions`."""

    name = "qp"

    def __init__(self, law):
        self.law = law
        self.prediction = None
        self.predictions: list = []

    def __call__(self, task, robot, q, keep_visible=None, target_motion=None, measurement_age=None) -> Command:
        step = self.law.step(task, robot, q, keep_visible=keep_visible, target_motion=target_motion,
                             measurement_age=measurement_age)
        self.prediction = step.prediction
        if step.prediction is not None:
            self.predictions.append(step.prediction)
        return Command(step.q_dot, step.status, step.solve_time, step.build_time, step.context.task_jacobian)


class HandEyeError:
    r"""A robot model with a wrong camera calibration, as the controller believes it: every camera
    quantity the law reads is the believed camera frame :math:`c'` of pose :math:`{}^cM_{c'}` in the
    true one.

    - Eye-in-hand, the hand-eye transform :math:`{}^eM_{c'} = {}^eM_c\,{}^cM_{c'}`: ``eMc`` / ``cVe``,
      the camera pose ``fMc(q)`` and ``frame_pose(q, camera_frame)`` (:math:`{}^fM_c\,{}^cM_{c'}`; what
      the occlusion rows project the occluders with), the camera Jacobian
      :math:`{}^{c'}J = {}^{c'}V_c\,{}^cJ` and ``frame_jacobian(q, camera_frame, reference)``.
    - Eye-to-hand, the camera extrinsics :math:`{}^fM_{c'} = {}^fM_c\,{}^cM_{c'}`: the fixed camera is
      not part of the robot, so the fault is the law's fixed-camera pose: give the law
      :meth:`believed_pose` ``(fMc)`` as its ``fMc`` (its Jacobian and its occlusion rows then use it);
      the robot's own quantities are true.

    Every other attribute is the true robot's.

    Args:
        robot: the true :class:`~qpservo.robot.Robot`.
        cMc_error: (4, 4) pose of the believed camera frame c' in the true one.
    """

    def __init__(self, robot, cMc_error):
        self._robot = robot
        self._cMc = np.asarray(cMc_error, dtype=float)
        self._V = twist_transform(inverse(self._cMc))

    @property
    def cMc_error(self) -> np.ndarray:
        """(4, 4) pose of the believed camera frame in the true one."""
        return self._cMc.copy()

    def believed_pose(self, fMc) -> np.ndarray:
        r"""The believed pose (4, 4) :math:`{}^fM_c\,{}^cM_{c'}` of a camera whose true pose is ``fMc``."""
        return np.asarray(fMc, dtype=float) @ self._cMc

    def _is_camera(self, frame) -> bool:
        return frame is not None and frame == self._robot.camera_frame

    def fMc(self, q) -> np.ndarray:
        return self._robot.fMc(q) @ self._cMc

    def frame_pose(self, q, frame: str) -> np.ndarray:
        M = self._robot.frame_pose(q, frame)
        return M @ self._cMc if self._is_camera(frame) else M

    @property
    def eMc(self) -> np.ndarray:
        return self._robot.eMc @ self._cMc

    @property
    def cVe(self) -> np.ndarray:
        return self._V @ self._robot.cVe

    def camera_jacobian(self, q) -> np.ndarray:
        return self._V @ self._robot.camera_jacobian(q)

    def frame_jacobian(self, q, frame: str, reference: str = "local") -> np.ndarray:
        J = self._robot.frame_jacobian(q, frame, reference)
        if not self._is_camera(frame) or reference == "world":  # world: the spatial twist, c's as c's
            return J
        if reference == "local":
            return self._V @ J
        # local_world_aligned: the velocity of c' origin, v_c + w x (p' - p), and w (base axes)
        d = self._robot.fMc(q)[:3, :3] @ self._cMc[:3, 3]
        skew = np.array([[0.0, -d[2], d[1]], [d[2], 0.0, -d[0]], [-d[1], d[0], 0.0]])
        return np.vstack([J[:3] - skew @ J[3:], J[3:]])

    def __getattr__(self, name):
        return getattr(self._robot, name)


#: The eye-to-hand name of the same fault: the fixed camera's believed pose differs from the true one.
CameraExtrinsicsError = HandEyeError
