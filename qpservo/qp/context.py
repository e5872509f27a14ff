r"""The per-step context: what every objective and limit of one control step reads, computed once.

As pink's ``Configuration``: the law builds one :class:`StepContext` per step from the robot object
the caller passed, the joint positions and the task; each quantity is computed on first use and then
cached, so ten terms reading the camera Jacobian cost one pinocchio call. Kinematics always go through
the robot object (``robot.camera_jacobian``, ``robot.eye_to_hand_jacobian``, ``robot.frame_pose``,
``robot.frame_jacobian``), so a wrapper that models a calibration error or an estimated robot is
honoured by every term.

Symbols (docs/conventions.md): ``q`` (n,) joint positions [rad]; ``J_c`` (6, n) maps joint velocities to
the camera-frame twist the interaction matrices see, :math:`{}^cV_e\,{}^eJ_e` eye-in-hand and
:math:`-{}^cV_f\,{}^fV_e\,{}^eJ_e` eye-to-hand (the target moves, the camera does not); ``e`` (k,) the
task error, ``L`` (k, 6) its interaction matrix and :math:`J = L J_c` (k, n) the task Jacobian.

Units are checked where the intent is unambiguous: a joint position farther than
:data:`Q_RANGE_TOLERANCE` (0.5 rad) outside the robot's range ``[q_min, q_max]`` is refused (degrees
passed for radians, or the wrong joint order), so a unit mistake cannot silently become a relaxed step
with saturated joints. A joint a little past its limit (a start on the stop, a model margin) is
accepted: the joint position damper brings it back.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from .._compiled import compiled
from .._validation import all_finite, as_finite, real_array
from ..errors import InvalidShapeError, InvalidValueError, NonFiniteError
from ..features.base import Feature
from ..features.points import ImagePoint, point_rows
from ..linalg import PRODUCT_LOOP_ROWS, _difference_into, _product_into, product
from ..robot import Robot
from ..task import VisualTask

_FLOAT = np.dtype(float)
_EYE6 = np.eye(6)
_EYE6.flags.writeable = False

#: How far [rad] a joint may be outside the robot's range ``[q_min, q_max]`` before a step refuses it
#: (:class:`~qpservo.errors.InvalidValueError`, "radians expected"). 0.5 rad is more than any model
#: margin or start on a stop, and less than the gap degrees leave (a Panda joint at 2.9 rad read as
#: degrees is 0.05 rad, one at 30 deg is 30 rad).
Q_RANGE_TOLERANCE = 0.5

#: One-entry cache of the widened range: the robot's ``q_min`` and ``q_max`` objects, then
#: ``q_min - tol`` and ``q_max + tol``, and whether both are finite.
_RANGE: list = [None, None, None, None, False]


@compiled
def _within(q, lo, hi) -> bool:
    """``lo <= q <= hi`` entry by entry (False at a NaN of q)."""
    return bool(np.all((q >= lo) & (q <= hi)))


@compiled
def _difference_product_into(s, s_star, L, Jc, e, J):
    """``e = s - s*`` (k,) and ``J = L J_c`` (k, n) in one compiled call (the loops of
    :func:`~qpservo.linalg.difference` and :func:`~qpservo.linalg.product`)."""
    _difference_into(s, s_star, e)
    _product_into(L, Jc, J)


@compiled
def point_task_into(s, s_star, Z, Jc, e, J):
    """``e = s - s*`` (2N,) and ``J = L J_c`` (2N, n) of N image points ``s`` (2N,) at depths ``Z``
    (N,) [m] in one compiled pass, L's rows made on the way (:func:`~qpservo.features.points.point_rows`)
    and each entry of J summed as :func:`~qpservo.linalg.product`'s loops sum it (the six products in
    order), without the matrix L: bit for bit the product up to its
    :data:`~qpservo.linalg.PRODUCT_LOOP_ROWS` rows (beyond them the product is BLAS's, and the step
    calls it)."""
    _difference_into(s, s_star, e)
    for i in range(Z.shape[0]):
        rows = point_rows(s[2 * i], s[2 * i + 1], Z[i])
        for r in range(2):
            for j in range(Jc.shape[1]):
                acc = 0.0
                for c in range(6):
                    acc += rows[6 * r + c] * Jc[c, j]
                J[2 * i + r, j] = acc


def check_joint_range(robot, q: np.ndarray) -> bool:
    """Raise :class:`~qpservo.errors.InvalidValueError` when a joint of ``q`` (n,) [rad] lies more than
    :data:`Q_RANGE_TOLERANCE` outside ``[robot.q_min, robot.q_max]`` (n,) [rad], and
    :class:`~qpservo.errors.NonFiniteError` when q is not finite. Returns whether q was compared with
    finite bounds (then it is also known to be finite); robots without ``q_min``/``q_max`` (or with
    other shapes) are not checked (``False``). Cheap: the widened range is kept while the robot's
    limit arrays are the same objects, and one compiled pass compares q with it (NaN fails too)."""
    try:
        q_min, q_max = robot.q_min, robot.q_max
    except AttributeError:
        return False
    cache = _RANGE
    if cache[0] is not q_min or cache[1] is not q_max:
        lo = np.asarray(q_min, dtype=float) - Q_RANGE_TOLERANCE
        hi = np.asarray(q_max, dtype=float) + Q_RANGE_TOLERANCE
        if lo.shape != q.shape or hi.shape != q.shape:
            return False
        cache[:] = q_min, q_max, lo, hi, bool(np.isfinite(lo).all() and np.isfinite(hi).all())
    lo, hi = cache[2], cache[3]
    if lo.shape != q.shape:
        return False
    if _within(q, lo, hi):
        return cache[4]
    if not all_finite(q):
        raise NonFiniteError(f"q must be finite [rad], got {q}")
    bad = np.flatnonzero((q < lo) | (q > hi))
    names = getattr(robot, "joint_names", None)
    j = int(bad[0])
    name = f"{names[j]!r} (index {j})" if names is not None and len(names) == q.shape[0] else f"{j}"
    lo_j, hi_j = lo[j] + Q_RANGE_TOLERANCE, hi[j] - Q_RANGE_TOLERANCE
    more = f"; {bad.size - 1} more joint(s) out of range" if bad.size > 1 else ""
    raise InvalidValueError(
        f"q of joint {name} is {q[j]:.6g}, outside its range [{lo_j:.6g}, {hi_j:.6g}] by more than "
        f"{Q_RANGE_TOLERANCE} (rad, or m for a slide joint): radians expected (degrees? np.radians converts "
        f"them), metres for a slide joint, in the robot's joint order{more}")


class TrackedPoints(NamedTuple):
    """Image points kept in view by the visibility limits.

    Attributes:
        xy: normalized coordinates (N, 2) [-].
        Z: depths (N,) [m].
        jacobian: :math:`L_p J_c` (2N, n) [1/s per rad/s], rows (x1, y1, x2, y2, ...).
        n: number of points N.
        numbers: (N,) the number of each point among the task's desired image points where
            measurements are lost (:meth:`VisualTask.image_point_numbers
            <qpservo.task.VisualTask.image_point_numbers>`), for labels; ``None``: 0, 1, ..., N - 1.
    """

    xy: np.ndarray
    Z: np.ndarray
    jacobian: np.ndarray
    n: int
    numbers: np.ndarray | None = None

    def number(self, i: int) -> int:
        """The label number of tracked point ``i`` (:attr:`numbers`, else ``i``)."""
        return i if self.numbers is None else int(self.numbers[i])


_new_tuple = tuple.__new__


class StepContext:
    r"""Kinematics and task quantities of one control step, computed on first use.

    Args:
        robot: the robot object (``nq``, ``q_min``, ``q_max``, ``v_max``, ``camera_jacobian(q)``; for a
            fixed camera ``eye_to_hand_jacobian(L, q, fMc)``; ``frame_pose`` / ``frame_jacobian`` for
            link queries). ``None`` for a context without kinematics (unit tests of a single term).
        q: joint positions (n,) [rad], finite, within :data:`Q_RANGE_TOLERANCE` of the robot's range
            (when it has ``q_min``, ``q_max``).
        task: the :class:`~qpservo.task.VisualTask` (or ``None``).
        dt: control period [s].
        gain: :math:`\lambda` [1/s], a float or a callable of the error (``AdaptiveGain``).
        fMc: pose (4, 4) of a fixed camera in the robot base frame (eye-to-hand), ``None`` eye-in-hand.
        keep_visible: an ``ImagePoint`` (N points) or a list of them kept in view instead of the task's
            own image points.
        feedforward: :math:`ff = \dot s^* - \widehat{\partial s/\partial t}` (k,), or ``None``.
        q_dot_prev: the previous command (n,) [rad/s], or ``None`` at the first step.
    """

    __slots__ = ("robot", "q", "nv", "task", "dt", "fMc", "keep_visible", "feedforward", "q_dot_prev",
                 "memo", "_gain", "_gain_value", "_Jc", "_e", "_L", "_J", "_points", "_links")

    def __init__(self, robot, q, task=None, dt: float = 0.01, gain=0.0, fMc=None, keep_visible=None,
                 feedforward=None, q_dot_prev=None):
        if q.__class__ is not np.ndarray or q.dtype != _FLOAT:  # the hot path passes float arrays
            q = real_array("q [rad]", q)
        if q.ndim != 1 or (robot is not None and q.shape[0] != robot.nq):
            n = "n" if robot is None else robot.nq
            raise InvalidShapeError(f"q must have shape ({n},) [rad], got {q.shape}")
        # the range check proves q finite when the robot's bounds are finite; else one dot product
        if (robot is None or not check_joint_range(robot, q)) and not all_finite(q):
            raise NonFiniteError(f"q must be finite [rad], got {q}")
        self.robot, self.q, self.nv, self.task, self.dt = robot, q, q.shape[0], task, dt
        self.fMc, self.keep_visible, self.q_dot_prev = fMc, keep_visible, q_dot_prev
        self.feedforward = feedforward
        self._gain, self._gain_value = gain, None
        self._Jc = self._e = self._L = self._J = self._points = None
        self._links: dict | None = None  # link poses and Jacobians, made at the first query
        #: per-step scratch space for terms (keyed by the term), e.g. a user limit's computed rows
        self.memo: dict = {}

    # -- kinematics --------------------------------------------------------------------------
    @property
    def camera_jacobian(self) -> np.ndarray:
        """``J_c`` (6, n): camera-frame twist [m/s, rad/s] per joint velocity [rad/s]."""
        if self._Jc is None:
            robot = self.robot
            if self.fMc is None:  # (q was checked here: a qpservo Robot is not made to check it again)
                Jc = robot.camera_jacobian(self.q, True) if robot.__class__ is Robot else robot.camera_jacobian(self.q)
            else:
                Jc = robot.eye_to_hand_jacobian(_EYE6, self.q, self.fMc)
            if Jc.__class__ is not np.ndarray or Jc.dtype != _FLOAT or Jc.shape != (6, self.nv):
                Jc = np.asarray(Jc, dtype=float).reshape(6, self.nv)
            self._Jc = Jc
        return self._Jc

    def frame_pose(self, frame: str) -> np.ndarray:
        """Pose ``fMx`` (4, 4) [m] of a robot frame (body or site) in the base frame (cached)."""
        return self._link(("pose", frame), self.robot.frame_pose, frame)

    def frame_jacobian(self, frame: str, reference: str = "local") -> np.ndarray:
        """Jacobian (6, n) of a robot frame, pinocchio ``reference`` convention (cached)."""
        return self._link(("jacobian", frame, reference), self.robot.frame_jacobian, frame, reference)

    def _link(self, key: tuple, query, *args) -> np.ndarray:
        links = self._links
        if links is None:
            links = self._links = {}
        found = links.get(key)
        if found is None:
            found = links[key] = np.asarray(query(self.q, *args))
        return found

    # -- the task ----------------------------------------------------------------------------
    @property
    def error(self) -> np.ndarray:
        """Task error ``e = s - s*`` (k,) (angles wrapped)."""
        if self._e is None:
            self._e = self.task.error()
        return self._e

    @property
    def interaction_matrix(self) -> np.ndarray:
        """Task interaction matrix ``L`` (k, 6) of the task's kind (current, desired, mean)."""
        if self._L is None:
            self._L = self.task.interaction_matrix()
        return self._L

    @property
    def task_jacobian(self) -> np.ndarray:
        """Task Jacobian ``J = L J_c`` (k, n), or the task's own ``joint_jacobian`` (k, n) when it has
        one (an estimated Jacobian, :class:`qpservo.estimation.EstimatedTask`): every term and both
        laws then read it in place of the analytic one."""
        if self._J is None:
            J = getattr(self.task, "joint_jacobian", None)
            if J is None:
                if not self._point_task():
                    self._J = product(self.interaction_matrix, self.camera_jacobian)
            else:
                if J.shape != (self.error.shape[0], self.nv):
                    raise InvalidShapeError(f"the task's joint_jacobian must have shape "
                                            f"({self.error.shape[0]}, {self.nv}), got {J.shape}")
                self._J = J
        return self._J

    def _point_task(self) -> bool:
        """The common task, a :class:`~qpservo.task.VisualTask` of one pair of image points with the
        current interaction matrix: e and J in one compiled pass (False for any other task, whose
        quantities come one by one from its own methods)."""
        task = self.task
        if (task.__class__ is not VisualTask or task.joint_jacobian is not None or len(task.pairs) != 1
                or task.interaction != "current"):
            return False
        p, d = task.pairs[0]
        if p.__class__ is not ImagePoint or d.__class__ is not ImagePoint or d.n != p.n:
            return False
        Jc = self.camera_jacobian
        s, n, Z = p._s, p._n, p._Z  # (the class is ImagePoint: its checked values, read directly)
        e, J = np.empty(2 * n), np.empty((2 * n, Jc.shape[1]))
        if 2 * n <= PRODUCT_LOOP_ROWS:
            point_task_into(s, d._s, Z, Jc, e, J)
        else:  # BLAS, as the product beyond its loops
            self._L = L = p.interaction_matrix()
            _difference_product_into(s, d.value, L, Jc, e, J)
        if self._e is None:  # (an error read before is the same values: kept)
            self._e = e
        self._J = J
        if self.keep_visible is None and self._points is None:  # the points kept in view: these
            numbers = None if task.complete else task.image_point_numbers()  # (the class is VisualTask)
            self._points = _new_tuple(TrackedPoints, (s.reshape(n, 2), Z, J, n, numbers))  # (NamedTuple's __new__, unwrapped)
        return True

    @property
    def gain(self) -> float:
        r""":math:`\lambda` [1/s] evaluated on this step's error (adaptive gains: on :math:`\|e\|_\infty`)."""
        if self._gain_value is None:
            g = self._gain
            self._gain_value = float(g(self.error)) if callable(g) else float(g)
        return self._gain_value

    @property
    def task_rows(self) -> int:
        """k, the number of task rows (0 without a task; a :class:`~qpservo.task.VisualTask`'s ``dim``
        before its error is computed)."""
        if self._e is not None:
            return self._e.shape[0]
        task = self.task
        if task is None:
            return 0
        return task.dim if task.__class__ is VisualTask else self.error.shape[0]

    # -- the kernels' inputs (named in the terms' ``kernel_inputs``) ----------------------------
    @property
    def kernel_feedforward(self) -> np.ndarray:
        """The feed-forward (k,), zeros without one (a kernel's argument keeps its type)."""
        ff = self.feedforward
        return _zeros(self.error.shape[0]) if ff is None else ff

    @property
    def kernel_q_dot_prev(self) -> np.ndarray:
        """The previous command (n,) [rad/s], zeros at the first step (see :attr:`has_q_dot_prev`)."""
        prev = self.q_dot_prev
        return _zeros(self.nv) if prev is None else prev

    @property
    def has_q_dot_prev(self) -> bool:
        """Whether there is a previous command."""
        return self.q_dot_prev is not None

    @property
    def tracked_xy(self) -> np.ndarray:
        """``tracked_points.xy`` (N, 2) [-]."""
        return (self._points or self.tracked_points).xy

    @property
    def tracked_jacobian(self) -> np.ndarray:
        """``tracked_points.jacobian`` (2N, n)."""
        return (self._points or self.tracked_points).jacobian

    @property
    def tracked_points(self) -> TrackedPoints | None:
        """The image points the visibility limits keep in view (``keep_visible``, else the task's
        ``ImagePoint`` features), with their Jacobian; ``None`` when there are none."""
        points = self._points
        if points is None:
            points = self._points = self._tracked_points() or False
        return points or None

    def _tracked_points(self) -> TrackedPoints | None:
        task = self.task
        if self.keep_visible is None and task is not None and len(task.pairs) == 1:
            p = task.pairs[0][0]  # the common case: one ImagePoint feature, its own rows reused
            if p.__class__ is ImagePoint:
                if task.interaction != "current":
                    J = product(p.interaction_matrix(), self.camera_jacobian)
                else:
                    J = self.task_jacobian  # (a point task's pass keeps its points too)
                    if self._points is not None:
                        return self._points
                return TrackedPoints(p.value.reshape(p.n, 2), p.Z, J, p.n, _numbers(task))
        if self.keep_visible is not None:
            kv = self.keep_visible
            try:
                points = [kv] if isinstance(kv, Feature) else list(kv)
            except TypeError:  # neither a feature nor a sequence of them
                points = [kv]
            reuse = False
        elif self.task is not None:
            pairs = self.task.pairs
            points = [f for f, _ in pairs if isinstance(f, ImagePoint)]
            # the task's own rows are these points' current interaction matrix: reuse J
            reuse = self.task.interaction == "current" and len(points) == len(pairs)
        else:
            return None
        if not points:
            return None
        for p in points:
            if not isinstance(p, ImagePoint):
                raise InvalidShapeError(f"keep_visible must hold ImagePoint features, got {type(p).__name__}")
        if len(points) == 1:
            p = points[0]
            xy, Z = p.value.reshape(p.n, 2), p.Z
        else:
            xy = np.vstack([p.value.reshape(-1, 2) for p in points])
            Z = np.concatenate([p.Z for p in points])
        if reuse:
            J = self.task_jacobian
        else:
            L = points[0].interaction_matrix() if len(points) == 1 else np.vstack(
                [p.interaction_matrix() for p in points])
            J = product(L, self.camera_jacobian)
        return TrackedPoints(xy, Z, J, xy.shape[0], None if self.keep_visible is not None else _numbers(self.task))


def _numbers(task) -> np.ndarray | None:
    """The task's image points' numbers among its desired ones (``None``: complete, or a task that
    does not say)."""
    if getattr(task, "complete", True):
        return None
    numbers = getattr(task, "image_point_numbers", None)
    return None if numbers is None else numbers()


_ZEROS: dict = {}


def _zeros(n: int) -> np.ndarray:
    """Zeros (n,), one array per n (never written: the kernels only read them)."""
    found = _ZEROS.get(n)
    if found is None:
        found = _ZEROS[n] = np.zeros(n)
    return found


def feedforward_term(k: int, desired_rate=None, target_motion=None) -> np.ndarray | None:
    r""":math:`ff = \dot s^* - \widehat{\partial s/\partial t}` (k,) from the two optional terms (k,)
    (of the measured rows: :func:`measured_feedforward` takes a lost-measurement task's ones first)."""
    ff = None
    if desired_rate is not None:
        ff = as_finite("desired_rate", desired_rate, shape=(k,))
    if target_motion is not None:
        tm = as_finite("target_motion", target_motion, shape=(k,))
        ff = -tm if ff is None else ff - tm
    return ff


def measured_feedforward(task, desired_rate=None, target_motion=None) -> tuple:
    """The feedforward terms of a task's measured rows: a task with lost measurements (a
    :class:`~qpservo.task.VisualTask`, or a wrapper that has its ``measured_feedforward``) takes them
    for the complete task's rows too; any other task's are returned as they are."""
    if desired_rate is None and target_motion is None:
        return None, None
    measured = getattr(task, "measured_feedforward", None)
    return (desired_rate, target_motion) if measured is None else measured(desired_rate, target_motion)
