r"""Visual task: a stack of (feature, desired feature) pairs with one error and one interaction matrix.

The interaction matrix of the task is, as ViSP ``vpServo``: the current one :math:`L_s` (``"current"``),
the desired one :math:`L_{s^*}` (``"desired"``) or their mean :math:`\tfrac12 (L_s + L_{s^*})`
(``"mean"``, Malis 2004).
"""

from __future__ import annotations

import numpy as np

from ._validation import as_finite
from .errors import InvalidShapeError, QpServoError, UnknownOptionError
from .features.base import Feature
from .features.points import ImagePoint, Point3D, PolarPoint

INTERACTION_KINDS = ("current", "desired", "mean")


#: Features whose rows come in points, so a visibility mask can select some of them.
PER_POINT_FEATURES = (ImagePoint, PolarPoint, Point3D)


def _points_subset(feature: Feature, mask: np.ndarray) -> Feature:
    """The points of a per-point feature selected by ``mask`` (N,) bool (same class; points the
    feature was made with, so checked as they were: a far point made by ``from_points`` stays)."""
    if isinstance(feature, ImagePoint):
        return ImagePoint._from_checked(feature.x[mask], feature.y[mask], feature.Z[mask])
    if isinstance(feature, PolarPoint):
        return PolarPoint._from_checked(feature.rho[mask], feature.theta[mask], feature.Z[mask])
    if isinstance(feature, Point3D):
        return Point3D(*feature.P[mask].T)
    raise InvalidShapeError(
        f"a per-point visibility mask needs an ImagePoint, PolarPoint or Point3D pair, got "
        f"{type(feature).__name__}: pass visible=False to drop the whole pair"
    )


class VisualTask:
    """Stack of (feature, desired) pairs.

    Lost measurements (a point occluded, outside the image or not detected) are declared with the
    ``visible`` argument of :meth:`update`: the task then holds only the rows that were measured
    (``pairs``, ``error()``, ``interaction_matrix()``, ``dim`` follow), and :meth:`observability`
    tells whether they still constrain the camera motion as the whole task does.

    Args:
        interaction: which interaction matrix the laws use: ``"current"``, ``"desired"`` or ``"mean"``.
    """

    #: The task's own joint Jacobian (k, n) in place of :math:`L J_c`, or ``None`` (an estimated
    #: task, :class:`~qpservo.estimation.EstimatedTask`, has one)
    joint_jacobian = None

    def __init__(self, interaction: str = "current"):
        self.interaction = interaction  # validated by the setter
        # [feature, full desired, visible (None: all; bool; or (N,) mask), the desired points that
        # mask selects (kept for an ImagePoint, immutable, while the desired and the mask stay)]
        self._entries: list[list] = []
        self.pairs: list[tuple[Feature, Feature]] = []  # the measured (feature, desired) pairs
        self._required_rank: int | None = None
        #: whether every measurement of every pair is present (kept by add and update)
        self.complete = True

    def add(self, feature: Feature, desired: Feature | None = None, visible=None) -> int:
        """Add a feature and its desired value (omitted for pose features whose s* is 0); returns its
        index. ``visible``: as in :meth:`update` (``feature`` then holds the measured points only)."""
        self._required_rank = None
        if visible is not None:
            self._entries.append([feature, desired, None, None])
            self.update(len(self._entries) - 1, feature, desired, visible)
            return len(self._entries) - 1
        pair = self._checked(feature, desired)
        self._entries.append([pair[0], pair[1], None, None])
        self.pairs.append(pair)
        return len(self._entries) - 1

    def update(self, index: int, feature: Feature, desired: Feature | None = None, visible=None) -> None:
        """Replace the current feature of pair ``index`` (and its desired one when given).

        Args:
            visible: which of the pair's measurements were obtained. ``None`` (default): all of them.
                ``False``: none (the pair is dropped from the task until an update makes it visible
                again; ``feature`` is then only kept). A boolean mask (N,) over the points of the
                desired feature (``ImagePoint``, ``PolarPoint``, ``Point3D``): ``feature`` holds the
                M = ``mask.sum()`` measured points, in the order of the desired ones (a mask of no
                measured point drops the pair as ``False`` does; ``feature`` is then not read).
                NumPy booleans count as bools.
        """
        entries = self._entries
        if not -len(entries) <= index < len(entries):
            raise QpServoError(
                f"task has {len(entries)} feature pairs, index {index} is out of range"
            )
        entry = entries[index]
        if desired is not None:
            self._required_rank = None
        full = desired if desired is not None else entry[1]
        if visible is None:
            pair = self._checked(feature, full)
            entry[:] = [pair[0], pair[1], None, None]
            if len(entries) == 1 and len(self.pairs) == 1:  # the common case: one pair, all seen
                self.pairs[0] = pair
                self.complete = True
                return
        elif isinstance(visible, (bool, np.bool_)):
            pair = self._checked(feature, full)
            entry[:] = [pair[0], pair[1], bool(visible), None]
        else:
            mask = np.asarray(visible, dtype=bool)
            if not isinstance(full, PER_POINT_FEATURES):
                _points_subset(full, mask)  # raises, naming the feature and visible=False
            n_full = full.n
            if mask.ndim != 1 or mask.shape[0] != n_full:
                raise InvalidShapeError(
                    f"visible must be None, a bool or a mask of shape ({n_full},) over the desired points, "
                    f"got shape {mask.shape}"
                )
            measured = int(mask.sum())
            if measured == 0:  # no point measured: the pair is dropped, as with visible=False (the
                # feature given, which cannot hold 0 points, is not read; the last one is kept)
                entry[:] = [entry[0], full, False, None]
                self._rebuild_pairs()
                return
            if not isinstance(feature, Feature):
                self._checked(feature, full)
            if measured == n_full:
                pair = self._checked(feature, full)
                entry[:] = [pair[0], pair[1], None, None]
            else:
                if getattr(feature, "n", None) != measured:
                    raise InvalidShapeError(
                        f"visible marks {measured} of {n_full} points as measured but the feature holds "
                        f"{getattr(feature, 'n', None)}"
                    )
                # the same desired object and the same mask select the same desired points
                same = entry[3] is not None and entry[1] is full and np.array_equal(entry[2], mask)
                entry[:] = [feature, full, mask.copy(), entry[3] if same else None]
        self._rebuild_pairs()

    def _rebuild_pairs(self) -> None:
        self.complete = all(entry[2] is None or entry[2] is True for entry in self._entries)
        pairs = []
        for entry in self._entries:
            feature, desired, visible, subset = entry
            if visible is None or visible is True:
                pairs.append((feature, desired))
            elif visible is False or not visible.any():
                continue
            else:
                if subset is None:
                    subset = _points_subset(desired, visible)
                    if type(desired) is ImagePoint:  # immutable: the subset cannot go stale
                        entry[3] = subset
                pairs.append(self._checked(feature, subset))
        self.pairs[:] = pairs

    @property
    def interaction(self) -> str:
        """Which interaction matrix the laws use: ``"current"``, ``"desired"`` or ``"mean"``; assigning
        another name raises :class:`~qpservo.errors.UnknownOptionError`."""
        return self._interaction

    @interaction.setter
    def interaction(self, kind: str) -> None:
        if not isinstance(kind, str) or kind not in INTERACTION_KINDS:
            raise UnknownOptionError("interaction matrix kind", kind, INTERACTION_KINDS)
        self._interaction = kind

    @property
    def complete_dim(self) -> int:
        """Number of rows of the complete task: every pair with every point, measured or not (``dim``
        when ``complete``)."""
        return sum(entry[1].dim for entry in self._entries)

    def measured_rows(self) -> np.ndarray | None:
        """Indices (int array) of the measured rows, those of :meth:`error`, among the
        :attr:`complete_dim` rows of the complete task, in order; ``None`` when every measurement is
        present (all of them). A row count comes from the pair's desired feature, so a pair dropped
        whole or with no measured point counts too."""
        if self.complete:
            return None
        rows, start = [], 0
        for _, desired, visible, _ in self._entries:
            dim = desired.dim
            if visible is None or visible is True:
                rows.extend(range(start, start + dim))
            elif visible is not False:  # a per-point mask (N,) over the desired points
                per_point = dim // desired.n
                for i in np.flatnonzero(visible):
                    rows.extend(range(start + per_point * i, start + per_point * (i + 1)))
            start += dim
        return np.asarray(rows, dtype=int)

    def image_point_numbers(self) -> np.ndarray | None:
        """The number of each measured :class:`~qpservo.features.points.ImagePoint` point (the task's
        image points in the order of :attr:`pairs`) among the complete task's image points, so that a
        label names a point as the desired features number it whatever was lost; ``None`` when every
        measurement is present (the numbers are then 0, 1, ...)."""
        if self.complete:
            return None
        numbers, offset = [], 0
        for _, desired, visible, _ in self._entries:
            if not isinstance(desired, ImagePoint):
                continue
            if visible is None or visible is True:
                numbers.extend(range(offset, offset + desired.n))
            elif visible is not False:  # a mask over the desired points (all False: none measured)
                numbers.extend(offset + np.flatnonzero(visible))
            offset += desired.n
        return np.asarray(numbers, dtype=int)

    def with_features(self, features) -> VisualTask:
        """A new task of the same pairs (desired features, visibility, interaction kind) whose measured
        features are ``features``, one for each pair of :attr:`pairs` in order (a prediction of them):
        its masks, :meth:`measured_rows` and :attr:`complete_dim` are this task's."""
        features = list(features)
        if len(features) != len(self.pairs):
            raise InvalidShapeError(f"with_features needs one feature per measured pair ({len(self.pairs)}), "
                                    f"got {len(features)}")
        new, given = VisualTask(self.interaction), iter(features)
        for feature, desired, visible, subset in self._entries:  # (a mask of no point is stored as False)
            new._entries.append([feature if visible is False else next(given), desired, visible, subset])
        new._rebuild_pairs()
        new._required_rank = self._required_rank
        return new

    def measured_feedforward(self, desired_rate=None, target_motion=None) -> tuple:
        """``(desired_rate, target_motion)`` of the measured rows: each ``None``, given for them (k,), or
        given for every row of the complete task (:attr:`complete_dim`,) while measurements are lost
        (:meth:`measured_part`); unchanged while the task is complete (the law checks their shape)."""
        if self.complete:
            return desired_rate, target_motion
        return tuple(None if value is None else self.measured_part(name, value)
                     for name, value in (("desired_rate", desired_rate), ("target_motion", target_motion)))

    def measured_part(self, name: str, value) -> np.ndarray:
        """A per-row array of the task (a feedforward ``desired_rate`` or ``target_motion``) as the
        measured rows' (k,): ``value`` given for them (k,), or for every row of the complete task
        (:attr:`complete_dim`,) while measurements are lost, of which the :meth:`measured_rows` are
        taken. Raises :class:`~qpservo.errors.InvalidShapeError` (naming ``name``) for another shape and
        :class:`~qpservo.errors.NonFiniteError` for a value that is not finite."""
        k = self.dim
        if not self.complete and np.shape(value) == (self.complete_dim,) and self.complete_dim != k:
            return as_finite(name, value, shape=(self.complete_dim,))[self.measured_rows()]
        try:
            return as_finite(name, value, shape=(k,))
        except InvalidShapeError as exc:
            if self.complete:
                raise
            raise InvalidShapeError(
                f"{exc}: with measurements lost, {name} has the task's k = {k} measured rows "
                f"(task.measured_rows() of its {self.complete_dim}) or every row of the complete task "
                f"({self.complete_dim},)") from None

    @property
    def visible(self) -> list:
        """Per pair: ``None`` (all measured), ``False`` (dropped) or the (N,) mask of measured points."""
        return [entry[2] if entry[2] is not True else None for entry in self._entries]


    def observability(self, threshold: float = 1e-6) -> tuple[bool, str]:
        """Whether the measured rows still constrain the camera motion as the whole task does: the rank
        of their interaction matrix (relative singular-value ``threshold``) against that of the whole
        task at its desired features. Returns ``(ok, explanation)``."""
        if self._required_rank is None:
            L = np.vstack([entry[1].interaction_matrix() for entry in self._entries]) if self._entries else np.zeros((0, 6))
            self._required_rank = _rank(L, threshold)
        if not self.pairs:
            return False, "no measurement: every feature of the task is lost"
        rank = _rank(self.interaction_matrix(), threshold)
        if rank < self._required_rank:
            return False, (f"the measured rows ({self.dim} of the task's) have rank {rank} < {self._required_rank}: "
                           "the lost measurements leave camera motion unobserved")
        return True, f"rank {rank} of {self._required_rank} with {self.dim} rows"

    @staticmethod
    def _checked(feature, desired) -> tuple[Feature, Feature]:
        if not isinstance(feature, Feature):
            raise InvalidShapeError(
                f"task features must be qpservo Feature objects, got {type(feature).__name__}"
            )
        if desired is None:
            desired = feature.zero_desired()
        feature.check_desired(desired)  # kind and size, once, at the boundary
        return feature, desired

    @property
    def dim(self) -> int:
        """Number of rows k of the stacked error."""
        return sum(f.dim for f, _ in self.pairs)

    def _require_features(self) -> None:
        if not self.pairs:
            if self._entries:  # every pair's measurements lost (visible=False)
                raise QpServoError(
                    f"every measurement of the task is lost (visible=False on its {len(self._entries)} "
                    "feature pair(s)): there is no error to servo on; stop the robot (QPLaw.step stops "
                    "safely) until an update makes a feature visible again")
            raise QpServoError("the task has no feature: call task.add(feature, desired) first")

    def error(self) -> np.ndarray:
        r"""Stacked error :math:`e = s - s^*` (k,), in the features' units, angles [rad] wrapped to [-pi, pi)."""
        pairs = self.pairs
        if len(pairs) == 1:
            feature, desired = pairs[0]
            return feature.error(desired)
        self._require_features()
        return np.concatenate([f.error(d) for f, d in pairs])

    def interaction_matrix(self) -> np.ndarray:
        r"""Stacked interaction matrix (k, 6) of the chosen kind (current, desired or mean), with
        :math:`\dot s = L v` for the camera twist v [m/s, rad/s] in the camera frame.

        With one pair of the current or desired kind this is that feature's own matrix (which
        may be a read-only array shared with the feature: copy it before writing into it).
        """
        pairs, kind = self.pairs, self._interaction
        if len(pairs) == 1:
            feature, desired = pairs[0]
            if kind == "current":
                return feature.interaction_matrix()
            if kind == "desired":
                return desired.interaction_matrix()
            return 0.5 * (feature.interaction_matrix() + desired.interaction_matrix())  # "mean" (the setter checks)
        self._require_features()
        if kind == "current":
            blocks = [f.interaction_matrix() for f, _ in pairs]
        elif kind == "desired":
            blocks = [d.interaction_matrix() for _, d in pairs]
        else:  # "mean" (the setter refuses any other kind)
            blocks = [0.5 * (f.interaction_matrix() + d.interaction_matrix()) for f, d in pairs]
        return np.vstack(blocks)

    def features(self, kind: type[Feature]) -> list[Feature]:
        """Current features of a given class (e.g. every ``ImagePoint`` of the task)."""
        return [f for f, _ in self.pairs if isinstance(f, kind)]


def _rank(L: np.ndarray, threshold: float) -> int:
    """Numerical rank of L: singular values above ``threshold`` times the largest."""
    if L.size == 0:
        return 0
    s = np.linalg.svd(L, compute_uv=False)
    return int(np.sum(s > threshold * max(s[0], 1e-300)))
