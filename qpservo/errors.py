"""Exceptions of qpservo: one root, :class:`QpServoError`, and specific subclasses.

Messages name the bad value and the valid range or options, so a user can fix the call
without reading the source.
"""

from __future__ import annotations


class QpServoError(Exception):
    """Root of every error raised by qpservo."""


class InvalidShapeError(QpServoError, ValueError):
    """An array argument has the wrong shape."""


class NonFiniteError(QpServoError, ValueError):
    """An argument holds NaN or infinite values."""


class InvalidDepthError(QpServoError, ValueError):
    """A depth Z is not strictly positive (the point is not in front of the camera)."""


class InvalidValueError(QpServoError, ValueError):
    """A scalar argument lies outside its valid range (rho = 0, D = 0, gain <= 0, ...)."""


class InvalidBoundsError(QpServoError, ValueError):
    """Lower and upper bounds are not ordered (lower > upper)."""


class UnknownOptionError(QpServoError, ValueError):
    """A named option (interaction matrix kind, solver, feature kind, ...) is not one of the valid names."""

    def __init__(self, what: str, value: object, valid: list[str] | tuple[str, ...]):
        self.what = what
        self.value = value
        self.valid = tuple(valid)
        super().__init__(
            f"unknown {what} {value!r}; valid options: {', '.join(map(str, self.valid))}"
        )


class InvalidFrameError(QpServoError, KeyError):
    """A frame name is not in the robot model; the message lists the valid frames."""

    def __init__(self, frame: str, valid: list[str] | tuple[str, ...], why: str | None = None):
        self.frame, self.why = frame, why
        self.valid = tuple(valid)
        reason = f" ({why})" if why else ""
        super().__init__(f"frame {frame!r} not found{reason}; valid frames: {', '.join(self.valid)}")

    def __str__(self) -> str:  # KeyError would otherwise quote the whole message
        return self.args[0]


class ModelError(QpServoError):
    """A robot or scene model cannot be loaded or is inconsistent."""


class SolverError(QpServoError):
    """A QP solver is unavailable or misconfigured (not raised for an infeasible step: see QPStep.status)."""


class TermDefinitionError(QpServoError, TypeError):
    """A user limit or objective class is defined wrongly (a constructor that skips the library base
    class's ``__init__`` where that base keeps state its methods read)."""
