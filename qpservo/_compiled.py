"""Optional compilation of the small numeric kernels of a control step.

A kernel is a plain Python function on numpy arrays; :func:`compiled` compiles it with numba
(``numba.njit``, cached on disk), which turns its several numpy calls into one (about 0.7 us instead
of 0.4-0.7 us per operation at these sizes). Without numba (or with ``NUMBA_DISABLE_JIT=1``) the
same function runs as written: one source, the same numbers, only slower.

How kernels are written: a kernel that walks entries one by one (the point features, the small
SVD of :mod:`qpservo.linalg`, the checks) is an index loop, which numba compiles in a fraction of
the time of whole-array expressions and runs in one pass (the point interaction matrix: 4.5x faster
at 1024 points); without numba such a loop is slow at large sizes. A kernel that is a few products
(``J^T J``, scaled copies) keeps whole-array expressions, which BLAS and numpy run as fast.
"""

from __future__ import annotations

try:  # pragma: no cover - depends on the environment
    from numba import njit as _njit
    from numba.core.errors import NumbaError
except ImportError:  # pragma: no cover
    _njit = None

    class NumbaError(Exception):
        """numba's error base class (never raised without numba)."""

#: Whether kernels are compiled (numba importable).
COMPILED = _njit is not None


def compiled(kernel):
    """``kernel`` compiled with numba when it is installed, else ``kernel`` itself; either way the
    plain function stays reachable as ``kernel.py_func`` (tests compare the two)."""
    if _njit is None:  # pragma: no cover
        kernel.py_func = kernel
        return kernel
    return _njit(cache=True, nogil=True)(kernel)
