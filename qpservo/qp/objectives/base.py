r"""Base class of QP objectives (as mink's ``Task``): a least-squares residual turned into ``(H, c)``.

An objective with residual :math:`r(\dot q) = J \dot q - b` and weight :math:`W` contributes

.. math:: \tfrac12 \|J \dot q - b\|^2_W = \tfrac12 \dot q^T (J^T W J) \dot q - (J^T W b)^T \dot q + \text{const}

to the cost, i.e. ``H = J^T W J`` and ``c = -J^T W b`` over the joint velocities (n,).

A user objective implements :meth:`Objective.compute_qp_objective`, returning an
:class:`ObjectiveTerms`; built-in objectives add their terms in place into the assembly's
preallocated ``H`` and ``c`` with a compiled *kernel* (:attr:`Objective.kernel`, called as
``kernel(H, c, *kernel_args(context, dt))``), which the assembly also runs, with every other kernel of
the step, inside one compiled call (:mod:`qpservo.qp.composed`).

User terms (classes defined outside qpservo) are checked at the boundary, as user limits
(:mod:`qpservo.qp.limits.base`): ``compute_qp_objective`` must return ``H`` (n, n) and ``c`` (n,),
finite (:class:`~qpservo.errors.InvalidShapeError`, :class:`~qpservo.errors.NonFiniteError` naming the
class); an own ``fill`` must add arrays of those shapes and leave ``H`` and ``c`` finite; a constructor
that skips ``super().__init__()`` of a library objective that keeps state there (``LinearObjective``,
``PostureObjective``) raises :class:`~qpservo.errors.TermDefinitionError`. A direct
:class:`Objective` subclass that skips it gets the default weight 1.
"""

from __future__ import annotations

import functools
from typing import NamedTuple

import numpy as np

from ..._compiled import compiled
from ..._validation import read_only, real_array
from ...errors import InvalidShapeError, InvalidValueError, NonFiniteError
from ..limits.base import call_kernel, guard_init, is_user_class
from ..revision import Term, unbound


@compiled
def add_least_squares(J, W, b, H, c, unit_weight=False):
    r"""``H += J^T diag(W) J`` (n, n), ``c -= J^T diag(W) b`` (n,): the terms of
    :math:`\tfrac12 \|J \dot q - b\|^2_W` for J (r, n), per-row weights W (r,) and b (r,)
    (``unit_weight``: W is all ones, no weighted copy of J is made)."""
    if unit_weight:
        H += J.T @ J
        c -= J.T @ b
    else:
        WJt = (J * W.reshape(-1, 1)).T
        H += WJt @ J
        c -= WJt @ b


@compiled
def add_diagonal(H, w):
    """``H[i, i] += w[i]`` for H (n, n), w (n,)."""
    for i in range(H.shape[0]):
        H[i, i] += w[i]


@compiled
def diagonal_kernel(H, c, w):
    """The kernel of a diagonal cost ``H += diag(w)`` (w (n,)); c is unchanged."""
    add_diagonal(H, w)


@compiled
def _below_semidefinite(H, shift) -> bool:
    """Whether H (n, n), symmetric, has an eigenvalue below ``-shift``: the Cholesky factorization of
    ``H + shift I`` meets a pivot that is not positive (a fraction of ``numpy.linalg.eigvalsh``'s cost
    at a step's n)."""
    n = H.shape[0]
    L = np.zeros((n, n))
    for j in range(n):
        d = H[j, j] + shift
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0:  # (NaN too)
            return True
        L[j, j] = np.sqrt(d)
        for i in range(j + 1, n):
            v = H[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / L[j, j]
    return False


def _checked_fill(cls, method):
    """A user ``fill``: a wrong shape becomes :class:`InvalidShapeError`, a NaN :class:`NonFiniteError`."""
    def fill(self, context, dt, H, c):
        n = context.nv
        try:
            method(self, context, dt, H, c)
        except ValueError as exc:
            raise InvalidShapeError(f"{cls.__name__}.fill must add into H ({n}, {n}) and c ({n},) in place: "
                                    f"{exc}") from None
        if not (np.isfinite(H).all() and np.isfinite(c).all()):
            raise NonFiniteError(f"{cls.__name__}.fill left non-finite values in H or c")

    return fill


class ObjectiveTerms(NamedTuple):
    """Cost terms ``1/2 q_dot^T H q_dot + c^T q_dot`` of an objective: ``H`` (n, n), ``c`` (n,)."""

    H: np.ndarray
    c: np.ndarray


def as_weight(name: str, weight) -> float | np.ndarray:
    """A finite weight >= 0: a scalar or a read-only vector of per-row weights."""
    try:
        w = np.asarray(weight, dtype=float)
    except (TypeError, ValueError):
        raise InvalidValueError(f"{name} must be a finite scalar or vector >= 0, got {weight!r}") from None
    if w.ndim > 1 or not np.all(np.isfinite(w)) or np.any(w < 0):
        raise InvalidValueError(f"{name} must be a finite scalar or vector >= 0, got {weight!r}")
    if w.ndim == 0:
        return float(w)
    return read_only(w.copy())  # reassign the weight to change it (terms keep products of it)


class Objective(Term):
    """A term of the QP cost over the joint velocities ``q_dot`` (n,) [rad/s].

    Subclasses implement :meth:`compute_qp_objective` (a user term), :meth:`fill` (in place), or a
    compiled :attr:`kernel` with its :meth:`kernel_args` (the library's terms).

    Args:
        weight: scalar (or per-row vector) weight >= 0 of the term; may be reassigned between steps.
    """

    #: default, so a subclass that skips ``super().__init__()`` has unit weight
    _weight: float | np.ndarray = 1.0
    #: A compiled ``kernel(H, c, *args)`` that adds this term into ``H`` (n, n) and ``c`` (n,) in place,
    #: with ``args = self.kernel_args(context, dt)`` (a tuple of the same length and types at every
    #: step), or ``None``. Nothing checks a kernel's writes: it must accept exactly those arguments.
    #: Numba-compiled kernels run inside the step's one composed call (:mod:`qpservo.qp.composed`);
    #: with a plain Python one the objectives are filled one by one before it.
    kernel = None
    #: Which of :meth:`kernel_args` are the step context's own quantities: ``{position: name of the
    #: StepContext attribute}`` (e.g. ``{0: "task_jacobian", 2: "error"}``); every other argument then
    #: depends only on the term's parameters, the control period and the sizes of the step (joints,
    #: task rows, tracked points). The law binds such arguments once and reads the named ones at every
    #: step; ``None`` (the default) calls :meth:`kernel_args` at every step. Only qpservo's own terms
    #: declare it: a class defined outside qpservo that does is refused
    #: (:class:`~qpservo.errors.TermDefinitionError`), since a wrong declaration would freeze an
    #: argument that changes.
    kernel_inputs: dict | None = None
    _derived = frozenset({"_row_weights"})

    def __init__(self, weight=1.0):
        self.weight = weight
        self._base_initialized = True

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if (cls.compute_qp_objective is Objective.compute_qp_objective and cls.fill is Objective.fill
                and cls.kernel is None):
            raise TypeError(f"{cls.__name__} must implement compute_qp_objective(context, dt) -> "
                            "ObjectiveTerms(H (n, n), c (n,)) (or fill)")
        if is_user_class(cls):  # boundary checks of the user's own methods (module docstring)
            unbound(cls)
            guard_init(cls, Objective, "its weight and its own parameters")
            fill = cls.__dict__.get("fill")
            if fill is not None:
                cls.fill = functools.wraps(fill)(_checked_fill(cls, fill))

    @property
    def weight(self) -> float | np.ndarray:
        """Weight >= 0, scalar or per row."""
        return self._weight

    @weight.setter
    def weight(self, value) -> None:
        self._weight = as_weight(f"{type(self).__name__} weight", value)

    @property
    def name(self) -> str:
        return type(self).__name__

    def compute_qp_objective(self, context, dt: float) -> ObjectiveTerms:
        """``ObjectiveTerms(H (n, n), c (n,))`` of this term at this step."""
        n = context.nv
        H, c = np.zeros((n, n)), np.zeros(n)
        self.fill(context, dt, H, c)
        return ObjectiveTerms(H, c)

    def kernel_args(self, context, dt: float) -> tuple:
        """The arguments of :attr:`kernel` at this step (after the views ``H``, ``c``). May be called
        twice in a step (the build that composes a layout reads their number and types): return
        them, with no side effect."""
        raise NotImplementedError(f"{type(self).__name__} has a kernel but no kernel_args")

    def fill(self, context, dt: float, H: np.ndarray, c: np.ndarray) -> None:
        """Add this term into the preallocated ``H`` (n, n) and ``c`` (n,): its :attr:`kernel`, else
        :meth:`compute_qp_objective` (checked)."""
        kernel = self.kernel
        if kernel is not None:
            call_kernel(self, "kernel", {"H": H, "c": c}, self.kernel_args(context, dt), "kernel_args")
            return
        n = context.nv
        where = f"{type(self).__name__}.compute_qp_objective"
        terms = self.compute_qp_objective(context, dt)
        try:
            if isinstance(terms, dict):  # (unpacking would take its keys)
                raise TypeError
            Hi, ci = terms
        except (TypeError, ValueError):
            raise InvalidShapeError(f"{where} must return ObjectiveTerms(H ({n}, {n}), c ({n},)), got "
                                    f"{type(terms).__name__}") from None
        Hi, ci = real_array(f"{where}'s H", Hi), real_array(f"{where}'s c", ci)
        if Hi.shape != (n, n) or ci.shape != (n,):
            raise InvalidShapeError(f"{where} must return H ({n}, {n}) and c ({n},), got {Hi.shape} and "
                                    f"{ci.shape}")
        if not (np.isfinite(Hi).all() and np.isfinite(ci).all()):
            raise NonFiniteError(f"{where} returned non-finite H or c")
        asymmetry = np.abs(Hi - Hi.T).max(initial=0.0)
        if asymmetry > 1e-9 * (1.0 + np.abs(Hi).max(initial=0.0)):
            i, j = np.unravel_index(np.argmax(np.abs(Hi - Hi.T)), Hi.shape)
            raise InvalidValueError(f"{where} returned a non-symmetric H (H[{i}, {j}] = {Hi[i, j]:.6g}, H[{j}, {i}] = "
                                    f"{Hi[j, i]:.6g}; the solvers read different halves of it): return (H + H.T) / 2")
        if n and _below_semidefinite(Hi, 1e-9 * (1.0 + np.abs(Hi).max(initial=0.0))):
            smallest = float(np.linalg.eigvalsh(Hi)[0])
            raise InvalidValueError(f"{where} returned an H that is not positive semidefinite (smallest eigenvalue "
                                    f"{smallest:.3g}): the QP would not be convex, and several solvers answer such "
                                    "a problem as if it were (J^T W J of a residual J q_dot - b is always convex)")
        H += Hi
        c += ci

    @staticmethod
    def least_squares(J: np.ndarray, b: np.ndarray, weight) -> ObjectiveTerms:
        r"""``(J^T W J, -J^T W b)`` of :math:`\tfrac12 \|J \dot q - b\|^2_W` (W scalar or diagonal)."""
        WJ = Objective.weighted(J, weight)
        return ObjectiveTerms(WJ.T @ J, -(WJ.T @ b))

    @staticmethod
    def weighted(J: np.ndarray, weight) -> np.ndarray:
        """``W J`` (r, n) for a scalar or per-row (r,) weight."""
        return J * Objective.row_weights(weight, J.shape[0])[:, None]

    _row_weights = None  # (weight object, rows, W (rows,), W is all ones) of :meth:`_kernel_weights`

    def _kernel_weights(self, rows: int) -> tuple[np.ndarray, bool]:
        """``(W (rows,), W is all ones)`` of this term's weight for a kernel, kept while neither the
        row count nor the weight object changes (a reassigned weight is a new object)."""
        found = self._row_weights
        if found is None or found[0] is not self._weight or found[1] != rows:
            W = self.row_weights(self._weight, rows)
            found = self._row_weights = (self._weight, rows, W, bool(np.all(W == 1.0)))
        return found[2], found[3]

    @staticmethod
    def row_weights(weight, rows: int) -> np.ndarray:
        """The weight as a read-only vector (rows,): a scalar repeated, or a per-row vector checked
        (a weight is read-only, :func:`as_weight`)."""
        if np.ndim(weight) == 0:
            return read_only(np.full(rows, float(weight)))
        if np.shape(weight) != (rows,):
            raise InvalidShapeError(
                f"per-row weights must have shape ({rows},) to match the task's rows, got {np.shape(weight)} "
                "(while measurements are lost, the rows are the measured ones: VisualTask.measured_rows())"
            )
        return weight

    def __repr__(self) -> str:
        return f"{self.name}(weight={self.weight})"
