r"""Online estimation of the task Jacobian :math:`J = \partial s / \partial q` (k, n) from measured
displacements (Broyden's secant update, Jägersand, Fuentes & Nelson 1997; Hosoda & Asada 1994), in its
recursive-least-squares form with a forgetting factor (Piepmeier, McMurray & Lipkin 2004).

Chaumette & Hutchinson 2006 list two ways to know the interaction matrix: compute it from a model
(:math:`L_s` at an estimated depth, with calibrated intrinsics) or "estimate off line or on line a
numerical value". This module does the second, directly in joint space: between two control steps the
robot moves by the measured :math:`\Delta q` (n,) [rad] and the features change by :math:`\Delta s`
(k,) (feature units; :math:`\Delta e` when :math:`s^*` is constant), and the estimate :math:`\hat J`
is corrected so that it explains that secant.

**Update** (information form; :math:`R` (n, n) [rad^2] is the information about :math:`\hat J` per
joint direction, :math:`\lambda \in [0, 1]` the forgetting factor):

.. math::
    u &= \Delta q / \|\Delta q\|, \qquad
    R' = R - (1 - \lambda)\, \frac{R u u^T R}{u^T R u} + \Delta q \Delta q^T \\
    \hat J' &= \hat J + (\Delta s - \hat J \Delta q)\, (R'^{-1} \Delta q)^T

The forgetting is *directional* (Kulhavý & Kárný 1984): only the information along the excited
direction ages, by the factor :math:`\lambda`, and it is immediately replaced by the new sample. So

- :math:`\lambda = 0` is Broyden's original rank-one update,
  :math:`\hat J' = \hat J + (\Delta s - \hat J \Delta q) \Delta q^T / \|\Delta q\|^2`: the secant
  :math:`\hat J' \Delta q = \Delta s` holds exactly;
- :math:`\lambda = 1` is recursive least squares without forgetting (every sample counts forever);
- in between, the estimate follows a slowly varying Jacobian (the robot moves, so J changes) with a
  memory of about :math:`1 / (1 - \lambda)` samples along each direction.

**The guard against unexcited directions.** A closed-loop servo moves the joints in a few directions
only. Along a direction v that no sample excites (:math:`\Delta q^T R'^{-1} v = 0`; with the isotropic
prior :math:`R_0 = r_0 I`, every v orthogonal to all the :math:`\Delta q` seen), :math:`\hat J v` keeps
its initial value, and its information :math:`R v` is not forgotten either: ordinary (uniform)
exponential forgetting would divide it by :math:`\lambda` at every step until the first excitation of
that direction made a huge, noise-driven jump ("covariance wind-up"). Directional forgetting keeps the
information bounded: along a repeated direction it tends to :math:`\|\Delta q\|^2 / (1 - \lambda)`.
A sample with :math:`\|\Delta q\| <` ``min_excitation`` [rad] is skipped altogether: it excites no
direction above the measurement noise, and its secant would be mostly noise.

**Choosing** :math:`\lambda`. In a closed loop the motion direction turns slowly from step to step:
a long memory then fits many nearly parallel secants, whose small differences excite the directions
between them only weakly, and the Jacobian changes along the path meanwhile. On the Panda 4-point task
the estimate predicts the commanded feature rate to 0.2 % (median) with :math:`\lambda = 0`, 0.6 % with
0.5 (the default) and 17 % with 0.9 (kinematic loop, tests/test_estimation.py); a larger
:math:`\lambda` filters measurement noise better.

**Initial estimate.** :meth:`BroydenJacobian.from_context` takes the analytic :math:`L J_c` of the
step's context, computed with whatever depth and intrinsics the controller has (a guessed depth, say
the desired one, and uncalibrated intrinsics): the estimate starts from the model and the data correct
it where the motion excites it. Any (k, n) array works as well (an identity-free start is ``zeros``).

**Use in the laws.** :class:`EstimatedTask` wraps a :class:`~qpservo.task.VisualTask` and gives the
estimate as its ``joint_jacobian``; the step's :class:`~qpservo.qp.context.StepContext` then hands it
to every term in place of :math:`L J_c`: the classic law (:meth:`~qpservo.laws.classic.ClassicLaw.step`),
the QP law's visual objective, its strict-priority levels, and the field-of-view rows of the task's own
image points. ::

    estimator = None
    for each control step:
        task = ...                                          # the measured VisualTask
        if estimator is None:                               # the model at the guessed depth
            estimator = BroydenJacobian.from_context(law.context(task, robot, q))
        estimator.observe(task.error(), q)                  # secant from the previous step
        q_dot = law.step(estimator.task(task), robot, q).q_dot

Errors of features whose value wraps (angles) must not cross :math:`\pm\pi` between two observations.
"""

from __future__ import annotations

import numpy as np

from ._validation import all_finite, as_finite, positive_number
from .errors import InvalidShapeError, InvalidValueError, QpServoError


class BroydenJacobian:
    r"""Recursive estimate :math:`\hat J` (k, n) of a Jacobian :math:`\Delta s \approx J \Delta q` from
    secants (module docstring: the update, the forgetting and the guard).

    Args:
        J0: initial estimate (k, n), finite, k >= 1, n >= 1 (feature units per rad).
        forgetting: :math:`\lambda \in [0, 1]` (0: Broyden's rank-one update, 1: no forgetting).
        prior: :math:`r_0 > 0` [rad^2]: the initial information :math:`R_0 = r_0 I`, how much joint
            motion the initial estimate is worth (1e-4: as much as one 0.01 rad sample).
        min_excitation: samples with :math:`\|\Delta q\|` below this [rad] (>= 0) are skipped.

    Attributes:
        updates: number of samples used; skipped: number skipped (too small a motion).
    """

    def __init__(self, J0, forgetting: float = 0.5, prior: float = 1e-4, min_excitation: float = 1e-4):
        self.forgetting = forgetting
        self.prior = positive_number("prior [rad^2]", prior)
        self.min_excitation = positive_number("min_excitation [rad]", min_excitation, allow_zero=True)
        self._J = None
        self.reset(as_finite("J0 (k, n)", J0, ndim=2))

    @classmethod
    def from_context(cls, context, **options) -> BroydenJacobian:
        r"""The estimator started at a step's analytic task Jacobian :math:`L J_c` (k, n)
        (``context.task_jacobian``: the controller's depth and intrinsics, through its robot object).
        ``options``: those of the constructor."""
        return cls(np.array(context.task_jacobian, dtype=float), **options)

    # -- state ---------------------------------------------------------------------------------
    @property
    def forgetting(self) -> float:
        r""":math:`\lambda \in [0, 1]`."""
        return self._forgetting

    @forgetting.setter
    def forgetting(self, value: float) -> None:
        lam = positive_number("forgetting", value, allow_zero=True)
        if lam > 1.0:
            raise InvalidValueError(f"forgetting must be in [0, 1] (1: no forgetting), got {value!r}")
        self._forgetting = lam

    @property
    def J(self) -> np.ndarray:
        r""":math:`\hat J` (k, n), read-only (a new array after every update)."""
        return self._J

    @property
    def shape(self) -> tuple[int, int]:
        """(k, n)."""
        return self._J.shape

    @property
    def information(self) -> np.ndarray:
        """:math:`R` (n, n) [rad^2], read-only."""
        return self._R

    def reset(self, J0=None) -> None:
        """Start again from ``J0`` (k, n) (default: the current estimate) with the prior information,
        and forget the last observation of :meth:`observe`."""
        J0 = self._J if J0 is None else as_finite("J0 (k, n)", J0, ndim=2)
        if J0.shape[0] < 1 or J0.shape[1] < 1:
            raise InvalidShapeError(f"J0 must have shape (k, n) with k, n >= 1, got {J0.shape}")
        self._J = _frozen(J0)
        self._R = _frozen(self.prior * np.eye(J0.shape[1]))
        self._last: tuple[np.ndarray, np.ndarray] | None = None
        self.updates = self.skipped = 0

    # -- the update ----------------------------------------------------------------------------
    def update(self, ds, dq) -> bool:
        r"""Correct :math:`\hat J` with one secant: the features moved by ``ds`` (k,) while the joints
        moved by ``dq`` (n,) [rad]. Returns whether the sample was used (``False``: :math:`\|dq\|` below
        ``min_excitation``).

        Raises:
            InvalidShapeError, NonFiniteError: ds not (k,), dq not (n,), or not finite.
        """
        k, n = self._J.shape
        ds = as_finite("ds (k,)", ds, shape=(k,))
        dq = as_finite("dq (n,) [rad]", dq, shape=(n,))
        dq2 = float(dq @ dq)
        if dq2 <= self.min_excitation ** 2 or dq2 == 0.0:
            self.skipped += 1
            return False
        R = self._R
        Rdq = R @ dq
        # directional forgetting: R dq dq^T R / (dq^T R dq) is the information along dq (u = dq/|dq|)
        R_new = R - (1.0 - self._forgetting) * np.outer(Rdq, Rdq) / float(dq @ Rdq) + np.outer(dq, dq)
        R_new = 0.5 * (R_new + R_new.T)
        g = np.linalg.solve(R_new, dq)
        J_new = self._J + np.outer(ds - self._J @ dq, g)
        if not all_finite(J_new):  # defensive: an ill-conditioned R never yields a NaN estimate
            raise QpServoError("the Broyden update gave a non-finite estimate (ill-conditioned information "
                               f"matrix, condition {np.linalg.cond(R_new):.3g}): reset() the estimator")
        self._J, self._R = _frozen(J_new), _frozen(R_new)
        self.updates += 1
        return True

    def observe(self, s, q, complete: bool = True) -> bool:
        r"""Update from the difference with the previous observation: features (or errors) ``s`` (k,)
        measured at joint positions ``q`` (n,) [rad]. The first call only stores the sample. An
        incomplete observation (``complete=False``: some features not measured, ``s`` may then hold
        fewer rows) is not used and not stored, so the next complete one takes the secant over the
        gap. Returns whether the estimate was updated."""
        if not complete:
            return False
        k, n = self._J.shape
        s = as_finite("s (k,)", s, shape=(k,))
        q = as_finite("q (n,) [rad]", q, shape=(n,))
        last, self._last = self._last, (s.copy(), q.copy())
        if last is None:
            return False
        return self.update(s - last[0], q - last[1])

    def task(self, task) -> EstimatedTask:
        """``task`` with this estimate as its Jacobian (:class:`EstimatedTask`)."""
        return EstimatedTask(task, self._J)


class EstimatedTask:
    r"""A :class:`~qpservo.task.VisualTask` whose task Jacobian is given, not composed from
    :math:`L J_c`: ``joint_jacobian`` (k, n) is the given estimate restricted to the task's measured
    rows, and the step's :class:`~qpservo.qp.context.StepContext` hands it to every term. Everything
    else (error, interaction matrix, pairs, visibility, observability) is the wrapped task's.

    Args:
        task: the visual task (its ``dim`` rows when every measurement is present).
        J: the Jacobian (k, n) of the complete task, finite.
    """

    def __init__(self, task, J):
        J = as_finite("J (k, n)", J, ndim=2)
        rows = _measured_rows(task, J.shape[0])
        self.task = task
        self.joint_jacobian = J if rows is None else J[rows]

    def __getattr__(self, name):
        return getattr(self.task, name)

    def __repr__(self) -> str:
        return f"EstimatedTask({self.task!r}, J of shape {self.joint_jacobian.shape})"


def _measured_rows(task, k: int) -> np.ndarray | None:
    """Indices of the measured rows among the k rows of the complete task (``None``: all of them),
    from ``task.visible`` (per pair: ``None``, ``False`` or a per-point mask) and the measured pairs."""
    if getattr(task, "complete", True):
        if task.dim != k:
            raise InvalidShapeError(f"the Jacobian has {k} rows but the task has {task.dim}")
        return None
    rows, start = [], 0
    measured = iter(task.pairs)
    for visible in task.visible:
        if visible is False:
            raise InvalidShapeError("a pair dropped whole (visible=False) has no known row count: pass the "
                                    "Jacobian of the measured rows instead")
        if visible is None:
            dim = next(measured)[0].dim
            rows.extend(range(start, start + dim))
            start += dim
            continue
        mask = np.asarray(visible, dtype=bool)
        if mask.any():
            per_point = next(measured)[0].dim // int(mask.sum())
        else:  # no point of this pair measured: its size is that of its desired feature
            raise InvalidShapeError("a pair with no measured point has no known row count: pass the "
                                    "Jacobian of the measured rows instead")
        for i in np.flatnonzero(mask):
            rows.extend(range(start + per_point * i, start + per_point * (i + 1)))
        start += per_point * mask.shape[0]
    if start != k:
        raise InvalidShapeError(f"the Jacobian has {k} rows but the complete task has {start}")
    return np.asarray(rows, dtype=int)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


__all__ = ["BroydenJacobian", "EstimatedTask"]
