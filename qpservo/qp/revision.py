"""The revision of the QP terms' configuration: one counter, bumped whenever an attribute of any
objective or limit is assigned (:class:`Term`), except the caches a term derives from its own
parameters (:attr:`Term._derived`).

A law binds the arguments of its terms' compiled kernels once (:mod:`qpservo.qp.assembly`) and binds
them again when this counter, the control period or the task's size changed since. So a parameter
reassigned between steps (a weight, a margin, ``q_min``, ``soft``) always reaches the next step:
every assignment, through a checked property or not, goes through :meth:`Term.__setattr__`.
"""

from __future__ import annotations

from ..errors import TermDefinitionError

_REVISION = [0]


def revision() -> int:
    """The current revision (an int that only grows)."""
    return _REVISION[0]


def unbound(cls: type) -> None:
    """Make a user's term class (defined outside qpservo) bind nothing: its kernel-argument methods
    run at every step (a library term's ``kernel_inputs`` may not hold for them), so its assignments
    change nothing bound either. A class that declares ``kernel_inputs`` itself is refused
    (:class:`~qpservo.errors.TermDefinitionError`): a wrong declaration would freeze an argument."""
    if "kernel_inputs" in cls.__dict__:
        raise TermDefinitionError(
            f"{cls.__name__} declares kernel_inputs: only qpservo's own terms bind their kernel arguments "
            "(a wrong declaration would freeze an argument); your kernel_args is called at every step, so "
            "remove kernel_inputs")
    cls.kernel_inputs, cls._counted = None, False


class Term:
    """Base of :class:`~qpservo.qp.objectives.base.Objective` and
    :class:`~qpservo.qp.limits.base.Limit`: assigning any attribute bumps :func:`revision`."""

    #: Names of the attributes that only cache what the term derives from its parameters (a product
    #: kept while the parameters and the sizes are unchanged): assigning them is no change of
    #: configuration (a term shared by two laws of other periods would otherwise make both bind again
    #: at every step).
    _derived: frozenset = frozenset()
    #: Whether this class's assignments count: the library's terms (a user's term binds nothing, its
    #: methods run at every step; one that keeps a value of each step must not make every law bind
    #: again).
    _counted: bool = True

    def __setattr__(self, name: str, value) -> None:
        object.__setattr__(self, name, value)
        if self._counted and name not in self._derived:  # after the store: a bind that reads the new
            _REVISION[0] += 1  # revision reads the new value
