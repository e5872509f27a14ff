r"""Classic visual-servoing law (Chaumette 2014, eq. 8; Chaumette & Hutchinson 2006), as ViSP ``vpServo``.

.. math::
    \dot q = -\lambda\, J^+ e + J^+ \dot s^* - J^+ \widehat{\frac{\partial s}{\partial t}}
             \; (+ P\, \dot e_2)

with :math:`J = L` (free-flying camera, the output is the camera twist), :math:`J = L\,{}^cV_e\,{}^eJ_e`
(eye-in-hand) or :math:`J = -L\,{}^cV_f\,{}^fV_e\,{}^eJ_e` (eye-to-hand). As ViSP, an adaptive gain is
evaluated on the infinity norm of :math:`J^+ e`, and :math:`J^+` drops singular values not above
``pinv_threshold`` times the largest. The secondary task :math:`\dot e_2` is projected by the classic
operator :math:`I - J^+ J` or by the large projection operator (Chaumette 2014, eqs. 9-10; Marey &
Chaumette 2010). Symbols and units: docs/conventions.md, "Control laws".

One step costs one SVD of J, by a compiled kernel for a step's small J
(:class:`qpservo.linalg.PseudoInverse`: the rank and :math:`J^+ e` at once; :math:`J^+` and the
row-space basis the projectors are built from only when a feedforward or a secondary task asks).
"""

from __future__ import annotations

import numpy as np

from .. import linalg
from .._validation import as_finite
from ..errors import InvalidShapeError, InvalidValueError, UnknownOptionError
from ..qp.context import measured_feedforward
from ..task import VisualTask
from .gain import AdaptiveGain, as_gain, gain_value
from .redundancy import check_secondary, classic_projector, joint_limit_avoidance, large_projector

PROJECTORS = ("classic", "large")


def _is_kernel_matrix(a, rows: int, cols: int | None = None) -> bool:
    """Whether ``a`` is a C-contiguous writeable float64 matrix (rows, cols) (cols None: any), as
    the kernels take it (its finiteness is checked by the kernel call that follows)."""
    if type(a) is not np.ndarray or a.dtype != np.float64 or a.ndim != 2 or a.shape[0] != rows:
        return False
    flags = a.flags
    return (cols is None or a.shape[1] == cols) and flags.c_contiguous and flags.writeable


class ClassicLaw:
    """Classic visual-servoing law with constant or adaptive gain.

    Args:
        gain: :math:`\\lambda` [1/s], a float > 0 or an :class:`AdaptiveGain`.
        pinv_threshold: relative singular-value threshold of the pseudo-inverse (ViSP: 1e-6).

    After each call the law keeps the step's ``J`` (k, n), ``J_pinv`` (n, k), ``rank``, ``error`` (k,) and
    ``lambda_`` (the gain used), so the projectors and the joint-limit task can be built from them.
    """

    def __init__(self, gain: float | AdaptiveGain = 0.5, pinv_threshold: float = 1e-6):
        self.gain = as_gain(gain)
        if not 0.0 < pinv_threshold < 1.0:
            raise InvalidValueError(f"pinv_threshold must be in (0, 1), got {pinv_threshold}")
        self.pinv_threshold = float(pinv_threshold)
        self.J = self.error = None
        self.rank = 0
        self.lambda_ = float("nan")
        self._solver = None  # the pseudo-inverse workspace of the current J shape
        self._solved = None  # the solver of the last step (J^+ and V_r read from it on demand)

    @property
    def J_pinv(self) -> np.ndarray | None:
        """:math:`J^+` (n, k) of the last step (``None`` before the first), computed when first read."""
        return None if self._solved is None else self._solved.pinv()[0]

    @property
    def _Vr(self) -> np.ndarray | None:
        """Orthonormal basis (n, rank) of the row space of the last step's J (:math:`J^+ J = V_r V_r^T`)."""
        return None if self._solved is None else self._solved.pinv()[1]

    # -- the three robot configurations ------------------------------------------------------
    def camera_velocity(
        self, task: VisualTask, desired_rate=None, target_motion=None
    ) -> np.ndarray:
        """Camera twist (6,) [m/s, rad/s] in the camera frame (free-flying camera, ViSP EYEINHAND_CAMERA)."""
        return self.velocity(task.interaction_matrix(), task.error(), *measured_feedforward(task, desired_rate, target_motion))

    def joint_velocity(
        self,
        task: VisualTask,
        cVe,
        eJe,
        secondary=None,
        projector: str = "classic",
        desired_rate=None,
        target_motion=None,
    ) -> np.ndarray:
        r"""Eye-in-hand joint velocity (n,) [rad/s] with :math:`J = L\,{}^cV_e\,{}^eJ_e` (Chaumette 2014, eq. 3).

        Args:
            cVe: twist transform (6, 6) from end-effector to camera frame.
            eJe: end-effector Jacobian (6, n) [m/s, rad/s per rad/s], twist expressed in the
                end-effector frame.
            secondary: secondary task :math:`\dot e_2` (n,) [rad/s], projected by ``projector``
                (``"classic"`` or ``"large"``) and added (Chaumette 2014, eqs. 9-10).
            desired_rate, target_motion: as in :meth:`velocity`, (k,); while measurements are lost,
                also (``task.complete_dim``,), of which the measured rows are taken.

        A task with its own ``joint_jacobian`` (k, n) (an estimate,
        :class:`~qpservo.estimation.EstimatedTask`) uses it as J in place of :math:`L\,{}^cV_e\,{}^eJ_e`
        (as :meth:`step` does); ``cVe`` and ``eJe`` are then only checked, and give n.
        """
        if not (_is_kernel_matrix(cVe, 6, 6) and _is_kernel_matrix(eJe, 6)
                and linalg.first_nonfinite(cVe, eJe) == 0):  # as_finite words the error
            if hasattr(cVe, "eJe") and hasattr(cVe, "cVe"):  # the robot passed for its matrices
                raise InvalidValueError(f"joint_velocity takes the arrays cVe (6, 6) and eJe (6, n), got a "
                                        f"{type(cVe).__name__}: pass robot.cVe, robot.eJe(q)")
            cVe = linalg.kernel_array(as_finite("cVe", cVe, shape=(6, 6)))
            eJe = linalg.kernel_array(as_finite("eJe", eJe, shape=(6, None)))
        e = task.error()
        desired_rate, target_motion = measured_feedforward(task, desired_rate, target_motion)
        J = getattr(task, "joint_jacobian", None)
        if J is not None:  # an estimated task Jacobian (EstimatedTask) stands for L cVe eJe
            J = np.asarray(J, dtype=float)
            if J.shape != (e.shape[0], eJe.shape[1]):
                raise InvalidShapeError(f"the task's joint_jacobian must have shape ({e.shape[0]}, "
                                        f"{eJe.shape[1]}) (task rows, joints of eJe), got {J.shape}")
            return self.velocity(J, e, desired_rate, target_motion, secondary, projector)
        L = np.asarray(task.interaction_matrix(), dtype=float)
        if L.ndim == 2 and L.shape[1] == 6:
            # read-only is fine here (the kernel only reads L; a feature's cached matrix is read-only)
            J = linalg.chain_product(L if L.flags.c_contiguous else np.ascontiguousarray(L), cVe, eJe)
        else:  # numpy's own error for a malformed matrix
            J = L @ (cVe @ eJe)
        return self.velocity(J, e, desired_rate, target_motion, secondary, projector)

    def eye_to_hand_velocity(
        self,
        task: VisualTask,
        cVf,
        fVe,
        eJe,
        secondary=None,
        projector: str = "classic",
        desired_rate=None,
        target_motion=None,
    ) -> np.ndarray:
        r"""Eye-to-hand joint velocity (n,) [rad/s] with :math:`J = -L\,{}^cV_f\,{}^fV_e\,{}^eJ_e` (Chaumette 2014, eq. 5).

        Args:
            cVf: twist transform (6, 6) from the robot base frame f to the fixed camera.
            fVe: twist transform (6, 6) from the end-effector to the base frame.
            eJe: end-effector Jacobian (6, n) in the end-effector frame.
            secondary, projector, desired_rate, target_motion: as in :meth:`joint_velocity`.

        The eye-in-hand step with :math:`-{}^cV_f\,{}^fV_e` in place of :math:`{}^cV_e` (one path); a
        task's own ``joint_jacobian`` (an estimate of :math:`\partial e/\partial q`, sign included) is
        used as J, as in :meth:`joint_velocity`.
        """
        cVf = as_finite("cVf", cVf, shape=(6, 6))
        fVe = as_finite("fVe", fVe, shape=(6, 6))
        return self.joint_velocity(task, -(cVf @ fVe), eJe, secondary, projector, desired_rate, target_motion)

    def step(self, context, secondary=None, projector: str = "classic") -> np.ndarray:
        r"""Joint velocity (n,) [rad/s] of one step from a :class:`~qpservo.qp.context.StepContext`.

        The same law as :meth:`velocity` with the context's task Jacobian ``J = L J_c`` (k, n)
        (eye-in-hand or eye-to-hand, through the context's robot object), error ``e`` (k,) and
        feedforward :math:`ff = \dot s^* - \widehat{\partial s/\partial t}` (k,) (or ``None``),
        added as :math:`J^+ ff`. The gain is this law's, evaluated as ViSP on
        :math:`\|J^+ e\|_\infty` (not the context's ``gain``, which is evaluated on e).

        Args:
            context: the step's context (``task_jacobian``, ``error``, ``feedforward``).
            secondary: secondary task :math:`\dot e_2` (n,) [rad/s], projected by ``projector``.
            projector: ``"classic"`` or ``"large"`` (see :meth:`projector`).
        """
        # J^+ ff enters where a desired-feature rate does: ff already holds s*_dot - ds/dt
        return self.velocity(
            context.task_jacobian, context.error, context.feedforward, None, secondary, projector
        )

    # -- the law itself ----------------------------------------------------------------------
    def velocity(
        self,
        J,
        e,
        desired_rate=None,
        target_motion=None,
        secondary=None,
        projector: str = "classic",
    ) -> np.ndarray:
        r"""Chaumette 2014, eq. 8 for a task Jacobian ``J`` (k, n) and error ``e`` (k,).

        Every other method of the law ends here: one SVD of J per call.

        Args:
            J: task Jacobian (k, n): ``de/dt = J q_dot`` (or ``J = L`` (k, 6) for a camera twist).
            e: task error (k,), in the units of the features.
            desired_rate: :math:`\dot s^*` (k,) [feature units / s], feedforward of a moving desired
                feature.
            target_motion: :math:`\widehat{\partial s/\partial t}` (k,) [feature units / s], estimated
                feature motion due to the target's own motion (compensated, Chaumette 2014, eq. 8).
            secondary: :math:`\dot e_2` (n,) [rad/s] projected on the task's null space.
            projector: ``"classic"`` or ``"large"`` (see :meth:`projector`).

        Returns:
            :math:`\dot q` (n,) [rad/s] (or the camera twist (6,) [m/s, rad/s] when J = L).

        Raises:
            InvalidShapeError, NonFiniteError: J not (k, n), e not (k,), or not finite.
            UnknownOptionError: an unknown ``projector``.
        """
        if projector not in PROJECTORS:
            raise UnknownOptionError("projector", projector, PROJECTORS)
        J = np.asarray(J, dtype=float)
        e = np.asarray(e, dtype=float)
        if J.ndim != 2 or e.shape != J.shape[:1]:  # as_finite words the shape error
            J = as_finite("task Jacobian J (k, n)", J, ndim=2)
            e = as_finite("task error e", e, shape=(J.shape[0],))
        solver = self._solver
        if solver is None or solver.shape != J.shape:
            solver = self._solver = linalg.PseudoInverse(*J.shape)
        # one call: finiteness of J and e, SVD, rank and J^+ e (J^+ itself only when read)
        q_dot = solver.solve(linalg.kernel_array(J), linalg.kernel_array(e), self.pinv_threshold)
        if q_dot is None:  # as_finite names the bad array
            as_finite("task Jacobian J (k, n)", J)
            as_finite("task error e", e)
        k = J.shape[0]
        self.J, self.error, self.rank, self._solved = J, e, solver.rank, solver
        self.lambda_ = gain_value(self.gain, q_dot)
        q_dot *= -self.lambda_  # q_dot held J^+ e
        if desired_rate is not None:
            q_dot += self.J_pinv @ as_finite("desired_rate", desired_rate, shape=(k,))
        if target_motion is not None:
            q_dot -= self.J_pinv @ as_finite("target_motion", target_motion, shape=(k,))
        if secondary is not None:
            q_dot += self.projector(projector) @ check_secondary(secondary, J.shape[1])
        return q_dot

    def projector(self, kind: str = "classic") -> np.ndarray:
        """Null-space projector (n, n) [-] of the last step: ``"classic"`` (I - J^+ J) or ``"large"``
        (Chaumette 2014, eqs. 9-10; see :func:`~qpservo.laws.redundancy.large_projector`)."""
        if kind not in PROJECTORS:
            raise UnknownOptionError("projector", kind, PROJECTORS)
        if self.J is None:
            raise InvalidValueError("no control step computed yet: call a *_velocity method first")
        if kind == "classic":
            return classic_projector(self._Vr)
        # the classic projector only when the blend needs it (not at |e| > 0.7)
        return large_projector(self.J, self.error, lambda: classic_projector(self._Vr))

    def joint_limit_avoidance(
        self, q, q_dot, q_min, q_max, rho: float = 0.1, rho1: float = 0.3, lambda_tune: float = 0.7
    ) -> np.ndarray:
        """ViSP's joint-limit avoidance term (n,) [rad/s] with the large projector of the last step.

        Add it to the primary task's command, which is also its ``q_dot`` argument, as in ViSP's
        examples (``q_dot = law.joint_velocity(...); q_dot += law.joint_limit_avoidance(q, q_dot,
        q_min, q_max)``); a measured velocity reads zero at a joint held on its limit and switches
        the avoidance off there. q, q_min, q_max (n,) [rad]; q_dot (n,) [rad/s]. See
        :func:`qpservo.laws.redundancy.joint_limit_avoidance`.
        """
        return joint_limit_avoidance(
            q, q_dot, q_min, q_max, self.projector("large"), rho, rho1, lambda_tune
        )
