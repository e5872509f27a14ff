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
    r"""A robot model with a wrong camera calibration, as the controller believes it.

    - Eye-in-hand, the hand-eye transform :math:`{}^eM_{c'} = {}^eM_c\,{}^cM_{c'}`: the camera Jacobian is
      :math:`{}^{c'}J = {}^{c'}V_c\,{}^cJ`.
    - Eye-to-hand, the camera extrinsics :math:`{}^fM_{c'} = {}^fM_c\,{}^cM_{c'}`: the fixed camera's
      Jacobian is computed with the believed pose (``eye_to_hand_jacobian(L, q, fMc)`` gets
      :math:`{}^fM_c\,{}^cM_{c'}` for the law's ``fMc``).

    Every other attribute is the true robot's.

    Args:
        robot: the true :class:`~qpservo.robot.Robot`.
        cMc_error: (4, 4) pose of the believed camera frame c' in the true one.
    """

    def __init__(self, robot, cMc_error):
        self._robot = robot
        self._cMc = np.asarray(cMc_error, dtype=float)
        self._V = twist_transform(inverse(self._cMc))

    def camera_jacobian(self, q) -> np.ndarray:
        return self._V @ self._robot.camera_jacobian(q)

    def eye_to_hand_jacobian(self, L, q, fMc) -> np.ndarray:
        return self._robot.eye_to_hand_jacobian(L, q, np.asarray(fMc, dtype=float) @ self._cMc)

    def __getattr__(self, name):
        return getattr(self._robot, name)


#: The eye-to-hand name of the same fault: the fixed camera's believed pose differs from the true one.
CameraExtrinsicsError = HandEyeError
