"""Argument checks shared by the whole package (shapes, finiteness, depths, bounds).

They run at every control step, so the common case is cheap: a shape is compared as a tuple and
finiteness is one compiled pass over the entries (:func:`all_finite`); the precise (slower) checks
run only to word an error.
"""

from __future__ import annotations

import math

import numpy as np

from ._compiled import COMPILED, compiled
from .errors import (
    InvalidBoundsError,
    InvalidDepthError,
    InvalidShapeError,
    InvalidValueError,
    NonFiniteError,
)

#: float64, the dtype of every array a step checks (compiled path of :func:`all_finite`)
_FLOAT = np.dtype(float)


@compiled
def _finite_entries(arr) -> bool:
    """Every entry of the float array ``arr`` is finite: one compiled pass that stops at the first bad
    entry (no temporary array)."""
    for value in arr.flat:
        if not np.isfinite(value):
            return False
    return True


def read_only(arr: np.ndarray) -> np.ndarray:
    """``arr``, made read-only (a value a term keeps: changed by assigning a new one)."""
    arr.flags.writeable = False
    return arr


def all_finite(arr: np.ndarray) -> bool:
    """True when every entry of the array ``arr`` (any shape) is finite.

    With numba, float64 arrays go through one compiled pass (~0.4 us for a step's arrays instead of
    ~2 us for a numpy reduction; ~6 us for the 14,000 entries of a 1024-point QP). Not a BLAS dot
    product: above ~10,000 entries OpenBLAS may wake its threads, which cost milliseconds on a loaded
    machine. Without numba, and for other dtypes, numpy's ``isfinite``.
    """
    if COMPILED and arr.ndim and arr.dtype == _FLOAT:  # (==: arrays made by numba carry an equal dtype)
        return _finite_entries(arr)
    return bool(np.isfinite(arr).all())


def _check_shape(name: str, arr: np.ndarray, shape: tuple) -> None:
    """Raise :class:`InvalidShapeError` unless ``arr.shape`` matches ``shape`` (``None``: any size)."""
    got = arr.shape
    if got == shape:
        return
    if len(got) == len(shape):
        for want, size in zip(shape, got):
            if want is not None and want != size:
                break
        else:
            return
    wanted = str(tuple("N" if s is None else s for s in shape)).replace("'N'", "N")
    raise InvalidShapeError(f"{name} must have shape {wanted}, got {got}")


def as_finite(name: str, value, shape: tuple | None = None, ndim: int | None = None) -> np.ndarray:
    """Return ``value`` as a float array, checking its shape and finiteness.

    ``shape`` may hold ``None`` entries for free dimensions. Raises :class:`InvalidShapeError`,
    :class:`NonFiniteError` or (not numbers at all, e.g. a robot object) :class:`InvalidValueError`
    naming ``name``.
    """
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidValueError(f"{name} must be an array of numbers{'' if shape is None else f' of shape {shape}'}, "
                                f"got {type(value).__name__} ({exc})") from None
    if ndim is not None and arr.ndim != ndim:
        raise InvalidShapeError(f"{name} must have {ndim} dimension(s), got shape {arr.shape}")
    if shape is not None:
        _check_shape(name, arr, shape)
    if not all_finite(arr):
        raise NonFiniteError(f"{name} must be finite, got {arr}")
    return arr


def as_vector(name: str, value) -> np.ndarray:
    """A scalar or (N,) argument, N >= 1, as a finite float array (N,) (a copy)."""
    arr = np.atleast_1d(as_finite(name, value))
    if arr.ndim != 1 or arr.shape[0] == 0:
        raise InvalidShapeError(f"{name} must be a scalar or have shape (N,) with N >= 1, got {arr.shape}")
    return arr.astype(float, copy=True)


@compiled
def _rotation_defects(M) -> tuple[float, float]:
    """``(max |R R^T - I|, det R)`` of the top-left (3, 3) block R of a finite matrix M."""
    rotation = 0.0
    for i in range(3):
        for j in range(3):
            dot = M[i, 0] * M[j, 0] + M[i, 1] * M[j, 1] + M[i, 2] * M[j, 2]
            rotation = max(rotation, abs(dot - (1.0 if i == j else 0.0)))
    det = (M[0, 0] * (M[1, 1] * M[2, 2] - M[1, 2] * M[2, 1])
           - M[0, 1] * (M[1, 0] * M[2, 2] - M[1, 2] * M[2, 0])
           + M[0, 2] * (M[1, 0] * M[2, 1] - M[1, 1] * M[2, 0]))
    return rotation, det


@compiled
def _pose_defects(M) -> tuple[float, float, float]:
    """``(max |R R^T - I|, max |M[3] - (0, 0, 0, 1)|, det R)`` of a finite (4, 4) matrix M (rotation
    block R)."""
    rotation, det = _rotation_defects(M)
    row = max(abs(M[3, 0]), abs(M[3, 1]), abs(M[3, 2]), abs(M[3, 3] - 1.0))
    return rotation, row, det


def as_rotation(name: str, R, tol: float = 1e-5) -> np.ndarray:
    """Return ``R`` as a finite (3, 3) rotation matrix: orthonormal to ``tol`` and determinant +1 (no
    reflection); :class:`~qpservo.errors.InvalidShapeError` naming the defects otherwise."""
    R = as_finite(name, R, shape=(3, 3))
    defect, det = _rotation_defects(R)
    if defect > tol or det <= 0.0:
        raise InvalidShapeError(f"{name} must be a rotation matrix (orthonormal to {tol:g}, determinant +1), got "
                                f"max |R R^T - I| = {defect:.3g}, determinant {det:.6g}: {R.tolist()}")
    return R


def flag(name: str, value) -> bool:
    """``value`` as a bool: True or False (numpy's too); anything else (the string "False", which
    ``bool()`` reads as True, None, 0 or 1) is an :class:`InvalidValueError`."""
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    raise InvalidValueError(f"{name} must be True or False, got {value!r}")


def real_array(name: str, value) -> np.ndarray:
    """``value`` as a float array when it holds real numbers; :class:`InvalidValueError` for
    complex numbers (their imaginary part would be dropped), booleans (True is not 1 rad), strings
    and other non-numbers."""
    try:
        arr = np.asarray(value)
        if arr.dtype == _FLOAT:  # a list of floats
            return arr
        if arr.dtype.kind == "O":
            arr = arr.astype(float)
    except (TypeError, ValueError) as exc:
        raise InvalidValueError(f"{name} must hold real numbers, got {type(value).__name__} ({exc})") from None
    if arr.dtype.kind not in "iuf":
        raise InvalidValueError(f"{name} must hold real numbers, got dtype {arr.dtype} ({value!r})")
    return arr.astype(float, copy=False)


def as_pose(name: str, M) -> np.ndarray:
    """Return ``M`` as a finite (4, 4) homogeneous matrix: a rotation block (orthonormal to 1e-5,
    determinant +1, so no reflection) and last row (0, 0, 0, 1) (to 1e-8). Cheap enough for a control
    step (one compiled pass)."""
    M = as_finite(name, M, shape=(4, 4))
    rotation_defect, row_defect, det = _pose_defects(M)
    if rotation_defect > 1e-5 or row_defect > 1e-8:
        raise InvalidShapeError(
            f"{name} must be a homogeneous transform (orthonormal rotation block, last row "
            f"0 0 0 1), got {M.tolist()}"
        )
    if det <= 0.0:  # orthonormal, so det R = +-1 (to 1e-5): -1 is a reflection, a mirrored frame
        raise InvalidShapeError(
            f"{name} must be a homogeneous transform whose rotation block has determinant +1, got "
            f"determinant {det:.6g} (a reflection: a mirrored frame, not a rotation): {M.tolist()}"
        )
    return M


def positive_number(name: str, value, allow_zero: bool = False) -> float:
    """``value`` as a finite float > 0 (>= 0 with ``allow_zero``); :class:`InvalidValueError` naming
    ``name`` (with its unit) otherwise."""
    try:
        number = float(value)
    except (TypeError, ValueError):
        number = float("nan")
    if not math.isfinite(number) or number < 0 or (number == 0 and not allow_zero):
        raise InvalidValueError(f"{name} must be finite and {'>=' if allow_zero else '>'} 0, got {value!r}")
    return number


def positive_limits(name: str, value, shape: tuple | None = None) -> np.ndarray:
    """A copy of ``value`` as float limits > 0, ``+inf`` allowed (no limit), NaN refused.

    ``shape`` as in :func:`as_finite` (default: 1-D of any length). Raises
    :class:`InvalidShapeError`, :class:`NonFiniteError` (NaN) or :class:`InvalidValueError` (<= 0).
    """
    arr = np.array(value, dtype=float)
    _check_shape(name, arr, (None,) if shape is None else shape)
    if np.isnan(arr).any():
        raise NonFiniteError(f"{name} must not hold NaN (inf means no limit), got {arr}")
    if (arr <= 0).any():
        raise InvalidValueError(f"{name} must be > 0 (inf for no limit), got {arr}")
    return arr


def positive_depth(name: str, Z) -> np.ndarray:
    """Check that every depth is finite and strictly positive [m]."""
    Z = as_finite(name, Z)
    if np.any(Z <= 0.0):
        raise InvalidDepthError(f"{name} must be > 0 (point in front of the camera), got {Z}: points in the "
                                "camera frame (cP = cMw wP, not wMc), a camera frame with +Z along the "
                                "optical axis (a MuJoCo <camera> looks along -Z: name it as camera_frame)")
    return Z


def ordered_bounds(name: str, lower, upper, unbounded: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Check that ``lower <= upper`` elementwise (same shape; finite, or with ``unbounded`` a lower
    bound of -inf and an upper bound of +inf where there is none, never NaN)."""
    if unbounded:
        lower, upper = _unbounded(f"{name} lower bound", lower, -np.inf), _unbounded(f"{name} upper bound", upper, np.inf)
    else:
        lower = as_finite(f"{name} lower bound", lower)
        upper = as_finite(f"{name} upper bound", upper)
    if lower.shape != upper.shape:
        raise InvalidShapeError(f"{name} bounds differ in shape: {lower.shape} vs {upper.shape}")
    if np.any(lower > upper):
        bad = np.flatnonzero(np.atleast_1d(lower > upper))
        raise InvalidBoundsError(
            f"{name} lower bound exceeds upper bound at index {bad.tolist()}: "
            f"{np.atleast_1d(lower)[bad]} > {np.atleast_1d(upper)[bad]}"
        )
    return lower, upper


def _unbounded(name: str, value, none: float) -> np.ndarray:
    """``value`` as a float array whose entries are finite or ``none`` (-inf or +inf: no bound)."""
    arr = real_array(name, value)
    if not np.all(np.isfinite(arr) | (arr == none)):
        raise NonFiniteError(f"{name} must be finite or {none:+} (no bound), got {arr}")
    return arr


def _integer_argument(text: str, minimum: int, what: str) -> int:
    import argparse

    try:
        value = int(text)
    except (TypeError, ValueError):
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < minimum:
        raise argparse.ArgumentTypeError(f"must be {what}, got {value}")
    return value


def whole_number(name: str, value, minimum: int = 0) -> int:
    """``value`` as an int >= ``minimum`` (a Python or NumPy integer, not a bool); an
    :class:`InvalidValueError` naming ``name`` otherwise."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise InvalidValueError(f"{name} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def positive_int(text: str) -> int:
    """argparse ``type`` of a count option (``--steps``, ``--trials``, ``--repeats``, ...): an integer
    >= 1 (argparse then prints the option and the bad value, without a traceback)."""
    return _integer_argument(text, 1, "an integer >= 1")


def non_negative_int(text: str) -> int:
    """argparse ``type`` of ``--seed``: an integer >= 0 (numpy's generators take no negative seed)."""
    return _integer_argument(text, 0, "an integer >= 0")
