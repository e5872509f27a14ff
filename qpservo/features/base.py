r"""Base class of every visual feature: a value ``s`` (k,), an interaction matrix ``L`` (k, 6) with
:math:`\dot s = L v` for the camera twist ``v`` expressed in the camera frame, and an error to a
desired feature with angles wrapped to [-pi, pi) (docs/conventions.md, "Visual features").
"""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from ..errors import InvalidShapeError, QpServoError
from ..linalg import difference


def wrap_angle(a):
    """Wrap angles [rad] to [-pi, pi)."""
    return (np.asarray(a) + np.pi) % (2.0 * np.pi) - np.pi


def _same_parameter(a, b) -> bool:
    """Whether two entries of :meth:`Feature._signature` agree: equal names and flags, numbers equal to
    a relative 1e-9 (a desired area a* recomputed from the same moments)."""
    if isinstance(a, str | bool) or isinstance(b, str | bool):
        return type(a) is type(b) and a == b
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(np.abs(a - b) <= 1e-9 * np.maximum(np.abs(a), np.abs(b))))


def _shown(value) -> str:
    """A signature entry for an error message."""
    if isinstance(value, str | bool):
        return repr(value)
    return np.array2string(np.asarray(value, dtype=float), precision=6) if np.ndim(value) else f"{value:.6g}"


class Feature:
    """A visual feature: ``value`` (k,), ``interaction_matrix()`` (k, 6), ``error(desired)`` (k,).

    Subclasses set ``angle_indices`` (components wrapped in the error; for stacked features the
    pattern repeats every ``angle_period`` components) and implement ``value`` and
    ``interaction_matrix``. Pose features whose desired value is zero implement ``zero_desired``.
    """

    __slots__ = ()  # subclasses without __slots__ keep a per-object dict; ImagePoint has none

    angle_indices: ClassVar[tuple[int, ...]] = ()
    angle_period: ClassVar[int | None] = None

    @property
    def value(self) -> np.ndarray:
        raise NotImplementedError

    def interaction_matrix(self) -> np.ndarray:
        raise NotImplementedError

    @property
    def dim(self) -> int:
        """Number of components k of the feature."""
        return int(self.value.shape[0])

    def __len__(self) -> int:
        return self.dim

    def angle_mask(self) -> np.ndarray:
        """Boolean mask (k,) of the angular components (wrapped to [-pi, pi) in the error)."""
        k = self.dim
        mask = np.zeros(k, dtype=bool)
        if self.angle_indices:
            period = self.angle_period or k
            for i in self.angle_indices:
                mask[i::period] = True
        return mask

    @classmethod
    def _of_geometry(cls, *args, **kwargs):
        """An instance of projected geometry, for the ``from_*`` constructors of the features whose
        ``_build(..., bounded=True)`` refuses measurements beyond any image (pixels given by mistake):
        every other check stands, that one not (a target far off the optical axis is geometry)."""
        feature = cls.__new__(cls)
        feature._build(*args, bounded=False, **kwargs)
        return feature

    def zero_desired(self) -> Feature:
        """Desired feature used when none is given (only pose features, whose s* is 0, have one)."""
        raise QpServoError(
            f"{type(self).__name__} needs an explicit desired feature (only pose features default to s* = 0)"
        )

    def check_desired(self, desired: Feature) -> None:
        """Raise :class:`InvalidShapeError` unless ``desired`` is a feature of the same class,
        parametrisation (:meth:`_signature`) and size (what :meth:`error` needs), without computing
        the error."""
        self._values_with(desired)

    def _signature(self) -> dict[str, object]:
        """The parametrisation a desired feature must share with this one, beyond its class and size:
        ``{name: value}`` (empty by default). A Segment raw against a normalized one, a Translation of
        ``cdMc`` against one of ``cMo``, moments of a polygon against moments of points, ... hold
        values of the same shape that cannot be compared: :meth:`error` refuses them."""
        return {}

    def _values_with(self, desired: Feature) -> tuple[np.ndarray, np.ndarray]:
        """``(s, s*)`` after checking that ``desired`` has this feature's class, parametrisation and
        shape."""
        if type(desired) is not type(self):
            raise InvalidShapeError(
                f"desired feature must be a {type(self).__name__}, got {type(desired).__name__}"
            )
        mine = self._signature()
        if mine:
            theirs = desired._signature()
            for key, value in mine.items():
                if not _same_parameter(value, theirs[key]):
                    raise InvalidShapeError(
                        f"desired {type(self).__name__} has {key} = {_shown(theirs[key])}, the current "
                        f"one {key} = {_shown(value)}: their values are not comparable; build both with "
                        f"the same {', '.join(mine)}"
                    )
        s, sd = self.value, desired.value
        if s.shape != sd.shape:
            raise InvalidShapeError(
                f"desired {type(self).__name__} has shape {sd.shape}, current {s.shape}"
            )
        return s, sd

    def error(self, desired: Feature | None = None) -> np.ndarray:
        r"""Error :math:`s - s^*` (k,) to a feature of the same kind; angular components [rad] wrapped to [-pi, pi)."""
        if desired is None:
            desired = self.zero_desired()
        s, sd = self._values_with(desired)
        return self.wrap_error(difference(s, sd))

    def wrap_error(self, e: np.ndarray) -> np.ndarray:
        """``e`` (k,) with its angular components [rad] wrapped to [-pi, pi), in place (returned):
        how this feature's errors are wrapped (an orientation defined modulo pi overrides it)."""
        if self.angle_indices:
            mask = self.angle_mask()
            e[mask] = wrap_angle(e[mask])
        return e

    def __repr__(self) -> str:
        return f"{type(self).__name__}(value={np.array2string(self.value, precision=4)})"
