r"""Adaptive gain of ViSP ``vpAdaptiveGain``.

.. math:: \lambda(x) = (\lambda_0 - \lambda_\infty)\, e^{-\frac{\lambda'_0}{\lambda_0 - \lambda_\infty} x} + \lambda_\infty

with :math:`\lambda_0` the gain at 0, :math:`\lambda_\infty` the gain at infinity and :math:`\lambda'_0`
the slope at 0. Given a vector, ViSP evaluates it at the vector's infinity norm.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InvalidValueError


class AdaptiveGain:
    """Gain that is high for small errors and low for large ones (ViSP ``vpAdaptiveGain``).

    Args:
        lambda0: gain at x = 0 [1/s], > 0.
        lambda_inf: gain as x -> infinity [1/s], in (0, lambda0].
        slope0: slope of the gain at x = 0 [1/s per unit of x], >= 0.

    The three parameters are read-only (assigning one raises ``AttributeError``): build a new gain
    to change them.
    """

    def __init__(self, lambda0: float, lambda_inf: float, slope0: float):
        values = {"lambda0": lambda0, "lambda_inf": lambda_inf, "slope0": slope0}
        for name, value in values.items():
            if not np.isfinite(value):
                raise InvalidValueError(f"AdaptiveGain {name} must be finite, got {value}")
        if lambda_inf <= 0 or lambda0 < lambda_inf:
            raise InvalidValueError(
                f"AdaptiveGain needs 0 < lambda_inf <= lambda0, got lambda0={lambda0}, lambda_inf={lambda_inf}"
            )
        if slope0 < 0:
            raise InvalidValueError(f"AdaptiveGain slope0 must be >= 0, got {slope0}")
        self._lambda0, self._lambda_inf, self._slope0 = float(lambda0), float(lambda_inf), float(slope0)
        # value()'s constants, derived once: the parameters are read-only so they cannot go stale
        self._a = self._lambda0 - self._lambda_inf
        self._b = self._slope0 / self._a if self._a > 0 else 0.0

    def _read_only(self, name: str, value) -> None:
        raise AttributeError(
            f"AdaptiveGain.{name} is read-only (the gain's constants are derived from it at construction): "
            f"build a new AdaptiveGain(lambda0, lambda_inf, slope0) instead of assigning {name} = {value!r}"
        )

    @property
    def lambda0(self) -> float:
        """Gain at x = 0 [1/s] (read-only)."""
        return self._lambda0

    @lambda0.setter
    def lambda0(self, value) -> None:
        self._read_only("lambda0", value)

    @property
    def lambda_inf(self) -> float:
        """Gain as x -> infinity [1/s] (read-only)."""
        return self._lambda_inf

    @lambda_inf.setter
    def lambda_inf(self, value) -> None:
        self._read_only("lambda_inf", value)

    @property
    def slope0(self) -> float:
        """Slope of the gain at x = 0 [1/s per unit of x] (read-only)."""
        return self._slope0

    @slope0.setter
    def slope0(self, value) -> None:
        self._read_only("slope0", value)

    def value(self, x: float) -> float:
        r"""Gain [1/s] at a scalar x >= 0 (units of the error): :math:`a e^{-b x} + \lambda_\infty`."""
        return self._a * math.exp(-self._b * x) + self._lambda_inf

    def __call__(self, x) -> float:
        """Gain [1/s] at a scalar, or at the infinity norm of a vector (as ViSP)."""
        x = np.asarray(x, dtype=float)
        norm = float(np.abs(x).max()) if x.ndim else abs(float(x))
        return self.value(norm)

    def __repr__(self) -> str:
        return f"AdaptiveGain(lambda0={self.lambda0}, lambda_inf={self.lambda_inf}, slope0={self.slope0})"


def as_gain(gain) -> AdaptiveGain | float:
    """Validate a gain: a finite float > 0 [1/s] or an :class:`AdaptiveGain`."""
    if isinstance(gain, AdaptiveGain):
        return gain
    try:
        g = float(gain)
    except (TypeError, ValueError):
        raise InvalidValueError(
            f"gain must be a float > 0 or an AdaptiveGain, got {gain!r}"
        ) from None
    if not np.isfinite(g) or g <= 0:
        raise InvalidValueError(f"gain must be finite and > 0 [1/s], got {gain}")
    return g


def gain_value(gain, x) -> float:
    """Value [1/s] of a constant or adaptive gain at x (scalar or vector (k,): its infinity norm)."""
    return gain(x) if isinstance(gain, AdaptiveGain) else gain
