r"""Online estimation of the task Jacobian :math:`J = \partial s / \partial q` (k, n) from measured
displacements (Broyden's secant update, Jägersand, Fuentes & Nelson 1997; Hosoda & Asada 1994), in its
recursive-least-squares form with a forgetting factor (Piepmeier, McMurray & Lipkin 2004).

Chaumette & Hutchinson 2006 list two ways to know the interaction matrix: compute it from a model
(:math:`L_s` at an estimated depth, with calibrated intrinsics) or "estimate off line or on line a
numerical value". This module does the second, in joint space (or in camera space, below): between
two control steps the robot moves by the measured :math:`\Delta q` (n,) [rad] and the features change
by :math:`\Delta s` (k,) (feature units; :math:`\Delta e` when :math:`s^*` is constant), and the
estimate :math:`\hat J` is corrected so that it explains that secant.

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

**Joint or camera space.** The same update estimates any linear map from secants. In joint space
the estimate is the task Jacobian :math:`\hat J` (k, n) from :math:`\Delta q`, which needs no robot
model at all. On a redundant arm (n > 6) the true :math:`J = L J_c` has rank 6 at most: the arm's
self-motion moves no feature. The secants cannot keep that null space (the measured
:math:`\Delta q` of a robot with actuator dynamics has a small self-motion part, and the residual of
the secant is partly attributed to it),
so :math:`\hat J` gains a tiny spurious singular value (1e-4 against 3.5 on the Panda), which a
pseudo-inverse turns into a 2-3 rad/s burst along the self-motion; the QP law's damping bounds it.
When the robot's kinematics are known, estimate the interaction matrix :math:`\hat L` (k, 6) instead,
from the camera displacement :math:`\Delta x = \bar J_c \Delta q` [m, rad] (with
:math:`\bar J_c` the mean of the camera Jacobians at both ends), and let the step compose
:math:`\hat L J_c` with the exact kinematics (:class:`EstimatedInteraction`): the rank stays at most 6
and only what is really unknown (depths, intrinsics) is estimated.

**Use in the laws.** :class:`EstimatedTask` wraps a :class:`~qpservo.task.VisualTask` and gives the
estimate as its ``joint_jacobian``; the step's :class:`~qpservo.qp.context.StepContext` then hands it
to every term in place of :math:`L J_c`: the classic law (:meth:`~qpservo.laws.classic.ClassicLaw.step`),
the QP law's visual objective, its strict-priority levels, and the field-of-view rows of the task's own
image points. :class:`EstimatedInteraction` gives an estimated :math:`\hat L` as the task's
interaction matrix instead. In joint space: ::

    estimator = None
    for each control step:
        task = ...                                          # the measured VisualTask
        if estimator is None:                               # the model at the guessed depth
            estimator = BroydenJacobian.from_context(law.context(task, robot, q))
        estimator.observe(task.error(), q)                  # secant from the previous step
        q_dot = law.step(estimator.task(task), robot, q).q_dot

In camera space: ``BroydenJacobian.from_context(ctx, space="camera")`` and
``estimator.observe(task.error(), q, ctx.camera_jacobian)``; ``estimator.task(task)`` is then an
:class:`EstimatedInteraction`.

Errors of features whose value wraps (angles) must not cross :math:`\pm\pi` between two observations.
"""

from __future__ import annotations

import numpy as np

from ._validation import all_finite, as_finite, positive_number
from .errors import InvalidShapeError, InvalidValueError, QpServoError, UnknownOptionError

SPACES = ("joint", "camera")


class BroydenJacobian:
    r"""Recursive estimate :math:`\hat J` (k, m) of a linear map :math:`\Delta s \approx J \Delta u` from
    secants (module docstring: the update, the forgetting and the guard).

    Args:
        J0: initial estimate (k, m), finite, k >= 1, m >= 1: the task Jacobian (k, n) in joint space,
            the interaction matrix (k, 6) in camera space.
        forgetting: :math:`\lambda \in [0, 1]` (0: Broyden's rank-one update, 1: no forgetting).
        prior: :math:`r_0 > 0` [rad^2, or m^2 and rad^2]: the initial information :math:`R_0 = r_0 I`,
            how much motion the initial estimate is worth (1e-4: as much as one 0.01 rad sample).
        min_excitation: samples with :math:`\|\Delta u\|` below this [rad, or m and rad] (>= 0) are
            skipped.
        space: ``"joint"`` (:math:`\Delta u = \Delta q`, the estimate is the task Jacobian) or
            ``"camera"`` (:math:`\Delta u` the camera displacement, the estimate is the interaction
            matrix): what :meth:`observe` differentiates and :meth:`task` wraps.

    Attributes:
        updates: number of samples used; skipped: number skipped (too small a motion).
    """

    def __init__(self, J0, forgetting: float = 0.5, prior: float = 1e-4, min_excitation: float = 1e-4,
                 space: str = "joint"):
        if space not in SPACES:
            raise UnknownOptionError("estimation space", space, SPACES)
        self.space = space
        self.forgetting = forgetting
        self.prior = positive_number("prior [rad^2]", prior)
        self.min_excitation = positive_number("min_excitation [rad]", min_excitation, allow_zero=True)
        self._J = None
        self.reset(as_finite("J0 (k, m)", J0, ndim=2))
        if space == "camera" and self._J.shape[1] != 6:
            raise InvalidShapeError(f"a camera-space estimate is an interaction matrix (k, 6), got J0 of "
                                    f"shape {self._J.shape}")

    @classmethod
    def from_context(cls, context, space: str = "joint", **options) -> BroydenJacobian:
        r"""The estimator started at a step's analytic model: its task Jacobian :math:`L J_c` (k, n)
        (joint space) or its interaction matrix :math:`L` (k, 6) (camera space), at the controller's
        depth and intrinsics (``context.task_jacobian``, ``context.interaction_matrix``).
        ``options``: those of the constructor."""
        J0 = context.interaction_matrix if space == "camera" else context.task_jacobian
        return cls(np.array(J0, dtype=float), space=space, **options)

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
        r""":math:`\hat J` (k, m), read-only (a new array after every update)."""
        return self._J

    @property
    def shape(self) -> tuple[int, int]:
        """(k, m)."""
        return self._J.shape

    @property
    def information(self) -> np.ndarray:
        """:math:`R` (m, m), read-only."""
        return self._R

    def reset(self, J0=None) -> None:
        """Start again from ``J0`` (k, m) (default: the current estimate) with the prior information,
        and forget the last observation of :meth:`observe`."""
        J0 = self._J if J0 is None else as_finite("J0 (k, m)", J0, ndim=2)
        if J0.shape[0] < 1 or J0.shape[1] < 1:
            raise InvalidShapeError(f"J0 must have shape (k, m) with k, m >= 1, got {J0.shape}")
        if self._J is not None and J0.shape != self._J.shape:
            raise InvalidShapeError(f"J0 must keep the estimate's shape {self._J.shape}, got {J0.shape}")
        self._J = _frozen(J0)
        self._R = _frozen(self.prior * np.eye(J0.shape[1]))
        self._last: tuple | None = None
        self.updates = self.skipped = 0

    # -- the update ----------------------------------------------------------------------------
    def update(self, ds, du) -> bool:
        r"""Correct :math:`\hat J` with one secant: the features moved by ``ds`` (k,) while the input
        moved by ``du`` (m,) (joints [rad], or the camera [m, rad]). Returns whether the sample was used
        (``False``: :math:`\|du\|` below ``min_excitation``).

        Raises:
            InvalidShapeError, NonFiniteError: ds not (k,), du not (m,), or not finite.
        """
        k, m = self._J.shape
        ds = as_finite("ds (k,)", ds, shape=(k,))
        du = as_finite("du (m,)", du, shape=(m,))
        du2 = float(du @ du)
        if du2 <= self.min_excitation ** 2 or du2 == 0.0:
            self.skipped += 1
            return False
        R = self._R
        Rdu = R @ du
        # directional forgetting: R du du^T R / (du^T R du) is the information along du
        R_new = R - (1.0 - self._forgetting) * np.outer(Rdu, Rdu) / float(du @ Rdu) + np.outer(du, du)
        R_new = 0.5 * (R_new + R_new.T)
        g = np.linalg.solve(R_new, du)
        J_new = self._J + np.outer(ds - self._J @ du, g)
        if not all_finite(J_new):  # defensive: an ill-conditioned R never yields a NaN estimate
            raise QpServoError("the Broyden update gave a non-finite estimate (ill-conditioned information "
                               f"matrix, condition {np.linalg.cond(R_new):.3g}): reset() the estimator")
        self._J, self._R = _frozen(J_new), _frozen(R_new)
        self.updates += 1
        return True

    def observe(self, s, q, camera_jacobian=None, complete: bool = True) -> bool:
        r"""Update from the difference with the previous observation: features (or errors) ``s`` (k,)
        measured at joint positions ``q`` (n,) [rad]. In camera space ``camera_jacobian`` is
        :math:`J_c(q)` (6, n) and the secant's input the camera displacement
        :math:`\tfrac12 (J_c(q_{prev}) + J_c(q))\,(q - q_{prev})` [m, rad] (the step's
        ``context.camera_jacobian``: eye-in-hand or eye-to-hand). The first call only stores the
        sample. An incomplete observation (``complete=False``: some features not measured, ``s`` may
        then hold fewer rows) is not used and not stored, so the next complete one takes the secant
        over the gap. Returns whether the estimate was updated."""
        if not complete:
            return False
        k, m = self._J.shape
        s = as_finite("s (k,)", s, shape=(k,))
        if self.space == "camera":
            if camera_jacobian is None:
                raise InvalidValueError("a camera-space estimate observes with camera_jacobian J_c (6, n)")
            Jc = as_finite("camera_jacobian (6, n)", camera_jacobian, shape=(6, None))
            q = as_finite("q (n,) [rad]", q, shape=(Jc.shape[1],))
            Jc = Jc.copy()
        else:
            q = as_finite("q (n,) [rad]", q, shape=(m,))
            Jc = None
        last, self._last = self._last, (s.copy(), q.copy(), Jc)
        if last is None:
            return False
        dq = q - last[1]
        if Jc is None:
            return self.update(s - last[0], dq)
        if last[2].shape != Jc.shape:
            raise InvalidShapeError(f"camera_jacobian changed shape: {last[2].shape} -> {Jc.shape}")
        return self.update(s - last[0], 0.5 * (last[2] + Jc) @ dq)

    def task(self, task):
        """``task`` with this estimate: :class:`EstimatedTask` (joint space) or
        :class:`EstimatedInteraction` (camera space)."""
        if self.space == "camera":
            return EstimatedInteraction(task, self._J)
        return EstimatedTask(task, self._J)


class EstimatedTask:
    r"""A :class:`~qpservo.task.VisualTask` whose task Jacobian is given, not composed from
    :math:`L J_c`: ``joint_jacobian`` (k, n) is the given estimate restricted to the rows the task
    measures at the time it is read (the visibility may change after wrapping), and the step's
    :class:`~qpservo.qp.context.StepContext` hands it to every term. Everything else (error,
    interaction matrix, pairs, visibility, observability) is the wrapped task's.

    Args:
        task: the visual task (its ``dim`` rows when every measurement is present).
        J: the Jacobian (k, n) of the complete task (every pair, every point), finite.
    """

    def __init__(self, task, J):
        J = as_finite("J (k, n)", J, ndim=2)
        _measured_rows(task, J.shape[0])  # the shape is checked now, the rows selected at each read
        self.task = task
        self._J = J

    @property
    def joint_jacobian(self) -> np.ndarray:
        """The estimate's rows (k_measured, n) of the task's current measurements."""
        rows = _measured_rows(self.task, self._J.shape[0])
        return self._J if rows is None else self._J[rows]

    def __getattr__(self, name):
        return _delegated(self, name)

    def __repr__(self) -> str:
        return f"EstimatedTask({self.task!r}, J of shape {self._J.shape})"


class EstimatedInteraction:
    r"""A :class:`~qpservo.task.VisualTask` whose interaction matrix is given: ``interaction_matrix()``
    returns the estimate :math:`\hat L` (k, 6) restricted to the rows the task measures at the time
    of the call, and the step's :class:`~qpservo.qp.context.StepContext` composes the task Jacobian
    :math:`\hat L J_c` from it as from the analytic one (eye-in-hand or eye-to-hand, through its
    robot object). The robot's kinematics stay exact and only the interaction matrix is estimated
    (module docstring, "Joint or camera space"). Everything else is the wrapped task's.

    Args:
        task: the visual task (its ``dim`` rows when every measurement is present).
        L: the interaction matrix (k, 6) of the complete task (every pair, every point), finite.
    """

    def __init__(self, task, L):
        L = as_finite("L (k, 6)", L, shape=(None, 6))
        _measured_rows(task, L.shape[0])  # the shape is checked now, the rows selected at each call
        self.task = task
        self._L = L

    @property
    def estimate(self) -> np.ndarray:
        r"""The estimate :math:`\hat L` (K, 6) of the complete task (every pair, every point)."""
        return self._L

    def interaction_matrix(self) -> np.ndarray:
        r""":math:`\hat L` (k, 6) of the task's current measurements."""
        rows = _measured_rows(self.task, self._L.shape[0])
        return self._L if rows is None else self._L[rows]

    def __getattr__(self, name):
        return _delegated(self, name)

    def __repr__(self) -> str:
        return f"EstimatedInteraction({self.task!r}, L of shape {self._L.shape})"


def _delegated(wrapper, name: str):
    """The wrapped task's attribute ``name`` (``__getattr__`` of the wrappers: called only for names
    the wrapper lacks). ``task`` itself and dunder names are not delegated: before ``task`` is set
    (copy and pickle build the object without ``__init__``) reading it would recurse."""
    if name == "task" or (name.startswith("__") and name.endswith("__")):
        raise AttributeError(f"{type(wrapper).__name__!s} object has no attribute {name!r}")
    return getattr(wrapper.task, name)


def _measured_rows(task, k: int) -> np.ndarray | None:
    """Indices of the measured rows among the k rows of the complete task (``None``: all of them),
    from the task's :meth:`~qpservo.task.VisualTask.measured_rows`."""
    if getattr(task, "complete", True):
        if task.dim != k:
            raise InvalidShapeError(f"the Jacobian has {k} rows but the task has {task.dim}")
        return None
    rows_of = getattr(task, "measured_rows", None)
    if rows_of is None:
        raise InvalidShapeError(f"{type(task).__name__} has lost measurements but no measured_rows(): "
                                "wrap a VisualTask")
    full = task.complete_dim
    if full != k:
        raise InvalidShapeError(f"the Jacobian has {k} rows but the complete task has {full} "
                                f"({task.dim} of them measured)")
    return rows_of()


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, dtype=float)
    a.flags.writeable = False
    return a


__all__ = ["SPACES", "BroydenJacobian", "EstimatedInteraction", "EstimatedTask"]
