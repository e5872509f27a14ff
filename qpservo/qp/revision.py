"""The revision of the QP terms' configuration: one counter, bumped whenever an attribute of any
objective or limit is assigned (:class:`Term`), except the caches a term derives from its own
parameters (:attr:`Term._derived`).

A law binds the arguments of its terms' compiled kernels once (:mod:`qpservo.qp.assembly`) and binds
them again when this counter, the control period or the task's size changed since. So a parameter
reassigned between steps (a weight, a margin, ``q_min``, ``soft``) always reaches the next step:
every assignment, through a checked property or not, goes through :meth:`Term.__setattr__`.
"""

from __future__ import annotations

_REVISION = [0]


def revision() -> int:
    """The current revision (an int that only grows)."""
    return _REVISION[0]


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
