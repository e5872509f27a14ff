r"""Base classes of QP limits (as mink's ``Limit``): rows ``lower <= G q_dot <= upper`` for a step.

A limit is *hard* (the QP must satisfy it) or *soft*: each of its rows gets a free slack :math:`w_i`,

.. math:: \text{lower} \le G \dot q - w \le \text{upper}, \qquad \text{cost} \mathrel{+}= \tfrac12 \rho \|w\|^2

so the QP stays feasible and :math:`w` is the signed amount by which a row had to give way.

The assembly (:mod:`qpservo.qp.assembly`) asks each limit for its row count (:meth:`Limit.num_rows`)
when the law is configured or the count changes, then at every step lets it fill its own preallocated
slice (:meth:`Limit.fill_rows`). A user limit only implements :meth:`Limit.compute_qp_inequalities`,
returning a :class:`Constraint`; built-in limits fill in place with a compiled *kernel*
(:attr:`Limit.row_kernel`, :attr:`BoxLimit.bounds_kernel`) from constants prepared in their
constructors, which the assembly also runs, with every other kernel of the step, inside one compiled
call (:mod:`qpservo.qp.composed`).

**User terms are checked at the boundary.** A class defined outside the ``qpservo`` package gets its
own methods checked where their values enter the QP, so a mistake raises a
:class:`~qpservo.errors.QpServoError` that names the class, the method and the expected shapes instead
of a numpy broadcast error (or worse, a silent NaN bound):

- ``compute_qp_inequalities``: ``G`` (m, n) finite (a 1-D ``G`` or the wrong column count is refused),
  ``h`` and ``lower`` (m,) not NaN (:class:`~qpservo.errors.InvalidShapeError`,
  :class:`~qpservo.errors.NonFiniteError`);
- a barrier's ``barrier`` (``y`` (m,) and ``dy/dq`` (m, n), finite, m the rows of ``interval``),
  ``interval`` (``y_min``, ``y_max`` (m,), not NaN, ``y_min <= y_max``) and ``barrier_rows`` (all four);
- a box's ``compute_bounds`` (``lower``, ``upper`` (n,), not NaN);
- the in-place methods ``num_rows`` (an int >= 0), ``fill_rows`` and ``fill_bounds`` (the views they
  write must end up the right shape, ``G`` finite and the sides not NaN);
- a constructor that skips ``super().__init__()`` where the library base needs it (a
  :class:`~qpservo.qp.limits.barrier.Barrier` keeps its gain and damper products there) raises
  :class:`TermDefinitionError` when the object is made. Where the base needs nothing (a direct
  :class:`Limit` or :class:`BoxLimit` subclass), the class defaults apply: a hard limit, rho = 1e4.

The library's own terms are not wrapped (their fills are the hot path).
"""

from __future__ import annotations

import functools
import inspect
from typing import NamedTuple

import numpy as np

from ..._compiled import NumbaError, compiled
from ..._validation import flag, positive_number, real_array
from ...errors import InvalidShapeError, InvalidValueError, NonFiniteError, TermDefinitionError
from ..revision import Term, unbound


def call_kernel(term, name: str, views: dict, args: tuple, args_name: str) -> None:
    """``term.<name>(*views, *args)``: a term's compiled kernel called on its views (``{name: array}``)
    with the arguments its ``args_name(context, dt)`` gave. A kernel whose parameters do not take
    them (a count that differs, a kernel assigned without ``staticmethod``), or that does not compile
    for their types, raises :class:`~qpservo.errors.TermDefinitionError` naming the term, the kernel
    and the arguments' types (numba's own error chained); an error raised while it runs passes
    through unchanged."""
    kernel = getattr(term, name)
    try:
        kernel(*views.values(), *args)
    except (TypeError, NumbaError) as exc:
        fits = _takes(kernel, len(views) + len(args))
        if fits and not isinstance(exc, NumbaError):
            raise  # the kernel's own error, while it ran
        given = ", ".join(f"{type(a).__name__}{getattr(a, 'shape', '')}" for a in args)
        if not fits and hasattr(kernel, "__self__"):  # a function in the class body became a bound method
            why = f"it received the term itself first: assign it as {name} = staticmethod(...)"
        elif not fits:
            why = f"its parameters do not take {len(views)} views and {len(args)} argument(s)"
        else:
            why = "it does not compile for these types (numba's error above)"
        raise TermDefinitionError(
            f"{type(term).__name__}.{name}({', '.join(views)}, *{args_name}(context, dt)) failed with the "
            f"{len(args)} argument(s) {args_name} gave ({given}): {why}") from exc


def _takes(kernel, count: int) -> bool:
    """Whether ``kernel``'s parameters take ``count`` positional arguments (True where unknown)."""
    function = getattr(kernel, "__func__", kernel)
    function = getattr(function, "py_func", function)
    try:
        signature = inspect.signature(function)
    except (TypeError, ValueError):
        return True
    try:
        signature.bind(*range(count + hasattr(kernel, "__self__")))
    except TypeError:
        return False
    return True


@compiled
def identity_rows(G):
    """``G = I`` (n, n) in place: a box as rows (soft use)."""
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = 1.0 if r == j else 0.0


@compiled
def copy_bounds(lower, upper, lo, up):
    """``lower = lo``, ``upper = up`` (n,) in place: the kernel of a constant box."""
    for j in range(lower.shape[0]):
        lower[j] = lo[j]
        upper[j] = up[j]


def is_user_class(cls: type) -> bool:
    """Whether ``cls`` is defined outside the qpservo package (its methods get boundary checks)."""
    return not (cls.__module__ == "qpservo" or cls.__module__.startswith("qpservo."))


def library_base(cls: type) -> type:
    """The nearest class of ``cls``'s MRO defined inside qpservo."""
    return next(c for c in cls.__mro__[1:] if not is_user_class(c))


def guard_init(cls: type, root: type, state: str) -> None:
    """Wrap a user class's own ``__init__`` so that, when it returns without having run the library
    base's constructor (the flag ``_base_initialized`` set by ``root.__init__``), it raises
    :class:`TermDefinitionError`, unless that base's constructor is ``root``'s own (whose state has
    class defaults). ``state`` names that state in the message."""
    init = cls.__dict__.get("__init__")
    base = library_base(cls)
    if init is None or base.__init__ is root.__init__:
        return

    @functools.wraps(init)
    def checked_init(self, *args, **kwargs):
        init(self, *args, **kwargs)
        if not self.__dict__.get("_base_initialized", False):
            raise TermDefinitionError(
                f"{cls.__name__}.__init__ must call super().__init__(...): the constructor of "
                f"{base.__name__} sets state its methods read ({state})")

    cls.__init__ = checked_init


def _wrap(cls: type, name: str, make) -> None:
    """Replace ``cls.<name>`` (defined in ``cls`` itself) by ``make(cls, method)``."""
    method = cls.__dict__.get(name)
    if method is not None and callable(method):
        setattr(cls, name, functools.wraps(method)(make(cls, method)))


def _as_array(where: str, value, what: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidShapeError(f"{where} must return {what}, got {type(value).__name__}") from None


def _pair(where: str, result, what: str) -> tuple:
    try:
        a, b = result
    except (TypeError, ValueError):
        raise InvalidShapeError(f"{where} must return {what}, got {type(result).__name__}") from None
    return a, b


def _checked_interval(cls, method):
    def interval(self, context):
        where = f"{cls.__name__}.interval"
        what = "(y_min (m,), y_max (m,))"
        lo, up = _pair(where, method(self, context), what)
        lo, up = _as_array(where, lo, what), _as_array(where, up, what)
        if lo.ndim != 1 or up.shape != lo.shape:
            raise InvalidShapeError(f"{where} must return {what} (1-D, the same length), got shapes "
                                    f"{lo.shape} and {up.shape}")
        if np.isnan(lo).any() or np.isnan(up).any():
            raise NonFiniteError(f"{where} returned NaN sides (use -inf / inf for a missing side)")
        if (lo > up).any():
            raise InvalidValueError(f"{where} returned y_min > y_max at rows {np.flatnonzero(lo > up).tolist()}")
        return lo, up

    return interval


def _check_barrier_values(where: str, y, dy_dq, m: int, n: int) -> tuple[np.ndarray, np.ndarray]:
    y, dy_dq = _as_array(where, y, "y (m,)"), _as_array(where, dy_dq, "dy/dq (m, n)")
    if y.shape != (m,) or dy_dq.shape != (m, n):
        raise InvalidShapeError(f"{where} must return y ({m},) and dy/dq ({m}, {n}) (m = {m} rows, as its "
                                f"interval; n = {n} joints), got shapes {y.shape} and {dy_dq.shape}")
    if not (np.isfinite(y).all() and np.isfinite(dy_dq).all()):
        raise NonFiniteError(f"{where} returned non-finite y or dy/dq")
    return y, dy_dq


def _checked_barrier(cls, method):
    def barrier(self, context):
        where = f"{cls.__name__}.barrier"
        y, dy_dq = _pair(where, method(self, context), "(y (m,), dy/dq (m, n))")
        return _check_barrier_values(where, y, dy_dq, self.num_rows(context), context.nv)

    return barrier


def _checked_barrier_rows(cls, method):
    def barrier_rows(self, context):
        where = f"{cls.__name__}.barrier_rows"
        what = "(y (m,), dy/dq (m, n), y_min (m,), y_max (m,))"
        try:
            y, dy_dq, lo, up = method(self, context)
        except (TypeError, ValueError) as exc:
            raise InvalidShapeError(f"{where} must return {what}: {exc}") from None
        m = self.num_rows(context)
        y, dy_dq = _check_barrier_values(where, y, dy_dq, m, context.nv)
        lo, up = _as_array(where, lo, what), _as_array(where, up, what)
        if lo.shape != (m,) or up.shape != (m,):
            raise InvalidShapeError(f"{where} must return y_min and y_max ({m},), got {lo.shape} and {up.shape}")
        if np.isnan(lo).any() or np.isnan(up).any():
            raise NonFiniteError(f"{where} returned NaN sides (use -inf / inf for a missing side)")
        return y, dy_dq, lo, up

    return barrier_rows


def _checked_bounds(cls, method):
    def compute_bounds(self, context, dt):
        where = f"{cls.__name__}.compute_bounds"
        n = context.nv
        what = f"(lower ({n},), upper ({n},)) [rad/s]"
        lo, up = _pair(where, method(self, context, dt), what)
        lo, up = _as_array(where, lo, what), _as_array(where, up, what)
        if lo.shape != (n,) or up.shape != (n,):
            raise InvalidShapeError(f"{where} must return {what}, got shapes {lo.shape} and {up.shape}")
        if np.isnan(lo).any() or np.isnan(up).any():
            raise NonFiniteError(f"{where} returned NaN bounds (use -inf / inf for no bound)")
        return lo, up

    return compute_bounds


def _checked_num_rows(cls, method):
    def num_rows(self, context):
        m = method(self, context)
        if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 0:
            raise InvalidValueError(f"{cls.__name__}.num_rows must return an int >= 0, got {m!r}")
        return int(m)

    return num_rows


def _checked_fill_rows(cls, method):
    def fill_rows(self, context, dt, G, lower, upper):
        where = f"{cls.__name__}.fill_rows"
        try:
            method(self, context, dt, G, lower, upper)
        except ValueError as exc:
            raise InvalidShapeError(f"{where} must write G {G.shape}, lower and upper ({G.shape[0]},) in "
                                    f"place (m = num_rows, n = {context.nv} joints): {exc}") from None
        if not np.isfinite(G).all() or np.isnan(lower).any() or np.isnan(upper).any():
            raise NonFiniteError(f"{where} wrote non-finite rows (G must be finite, the sides not NaN)")

    return fill_rows


def _checked_fill_bounds(cls, method):
    def fill_bounds(self, context, dt, lower, upper):
        where = f"{cls.__name__}.fill_bounds"
        try:
            method(self, context, dt, lower, upper)
        except ValueError as exc:
            raise InvalidShapeError(f"{where} must write lower and upper ({context.nv},) [rad/s] in place: "
                                    f"{exc}") from None
        if np.isnan(lower).any() or np.isnan(upper).any():
            raise NonFiniteError(f"{where} wrote NaN bounds (use -inf / inf for no bound)")

    return fill_bounds


_LIMIT_CHECKS = {"interval": _checked_interval, "barrier": _checked_barrier, "barrier_rows": _checked_barrier_rows,
                 "compute_bounds": _checked_bounds, "num_rows": _checked_num_rows, "fill_rows": _checked_fill_rows,
                 "fill_bounds": _checked_fill_bounds}


class Constraint(NamedTuple):
    """Rows ``lower <= G q_dot <= h`` of a limit (``lower = None``: one-sided, ``G q_dot <= h``).

    Attributes:
        G: (m, n) row matrix.
        h: (m,) upper sides (``inf`` where none).
        lower: (m,) lower sides (``-inf`` where none), or ``None``.
    """

    G: np.ndarray
    h: np.ndarray
    lower: np.ndarray | None = None


def check_gain(name: str, gain: float) -> float:
    """A damper gain in (0, 1]."""
    try:
        g = float(gain)
    except (TypeError, ValueError):
        raise InvalidValueError(f"{name} must be a float in (0, 1], got {gain!r}") from None
    if not np.isfinite(g) or not 0.0 < g <= 1.0:
        raise InvalidValueError(f"{name} must be in (0, 1], got {gain}")
    return g


def not_softenable(limit) -> str:
    """Why a limit that is not relaxable (an actuator bound) cannot be soft."""
    return (f"{type(limit).__name__} bounds the actuators (relaxable = False): it cannot be soft, since no "
            "command may exceed it; soften the limits that may give way instead")


class Limit(Term):
    """Linear inequalities on the joint velocities ``q_dot`` (n,) [rad/s].

    Subclasses implement either :meth:`compute_qp_inequalities` (a user limit: return the rows) or
    :meth:`num_rows` and :meth:`fill_rows` (fill a preallocated slice in place).

    ``relaxable`` (class attribute): whether ``QPLaw`` may soften this limit when the hard problem is
    infeasible. Physical actuator bounds (the joint velocity box) are not relaxable, so a relaxed
    command still respects them; nor can they be made soft (``soft=True`` is refused, at construction
    or, assigned later, at the next step: :class:`~qpservo.errors.InvalidValueError`).

    Args:
        soft: if True every row gets a slack penalized by ``slack_weight`` (the QP stays feasible).
        slack_weight: penalty rho > 0 of the squared slacks [1 / (unit of the rows)^2].
    """

    relaxable: bool = True

    def __init__(self, soft: bool = False, slack_weight: float = 1e4):
        self.soft = soft
        if self.soft and not self.relaxable:
            raise InvalidValueError(not_softenable(self))
        self.slack_weight = slack_weight
        self._base_initialized = True

    #: defaults, so a subclass that skips ``super().__init__()`` is a hard limit
    _soft: bool = False
    _slack_weight: float = 1e4

    @property
    def soft(self) -> bool:
        """Whether every row gets a slack (True or False, checked; a change takes effect at the next
        step)."""
        return self._soft

    @soft.setter
    def soft(self, value) -> None:
        self._soft = flag("soft", value)

    @property
    def slack_weight(self) -> float:
        """Penalty rho > 0 of the squared slacks of soft rows (checked; a change takes effect at the
        next step)."""
        return self._slack_weight

    @slack_weight.setter
    def slack_weight(self, value: float) -> None:
        self._slack_weight = positive_number(f"{type(self).__name__} slack_weight", value)
    #: unit of the limit's quantity (a barrier's y, e.g. "m" or "px") in ``QPStep.message``; "" unknown
    unit: str = ""
    #: the :class:`~qpservo.uncertainty.Uncertainty` the rows are tightened for (visibility limits), or
    #: ``None``; with one, ``QPLaw`` predicts and monitors (``QPStep.prediction``)
    uncertainty = None
    #: A compiled ``row_kernel(G, lower, upper, *args)`` that writes this step's rows into the views
    #: ``G`` (m, n), ``lower`` and ``upper`` (m,) in place, with ``args = self.row_kernel_args(context,
    #: dt)`` (a tuple of the same length and types at every step), or ``None``. Nothing checks a
    #: kernel's writes: it must accept exactly those arguments. A numba-compiled kernel runs inside
    #: the step's one composed call (:mod:`qpservo.qp.composed`); a plain Python one is called on its
    #: own before it.
    row_kernel = None
    #: Which of the kernel's arguments (:meth:`row_kernel_args`, a box's :meth:`BoxLimit.bounds_kernel_args`)
    #: are the step context's own quantities, ``{position: StepContext attribute}``; ``None`` (the
    #: default) calls the method at every step (as :attr:`Objective.kernel_inputs
    #: <qpservo.qp.objectives.base.Objective.kernel_inputs>`).
    kernel_inputs: dict | None = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if (cls.compute_qp_inequalities is Limit.compute_qp_inequalities
                and cls.fill_rows is Limit.fill_rows and cls.row_kernel is None):
            raise TypeError(f"{cls.__name__} must implement compute_qp_inequalities(context, dt) -> "
                            "Constraint (or num_rows and fill_rows)")
        if is_user_class(cls):  # boundary checks of the user's own methods (module docstring)
            unbound(cls)
            guard_init(cls, Limit, "soft, slack_weight and, for a barrier, its gain and damper products")
            for name, make in _LIMIT_CHECKS.items():
                _wrap(cls, name, make)

    @property
    def name(self) -> str:
        """Label of the limit in ``QPStep.active`` and ``slack_by_limit`` (the class name; a law's second
        limit of one name is labelled ``Name#2``)."""
        return type(self).__name__

    # -- the user's interface ----------------------------------------------------------------
    def compute_qp_inequalities(self, context, dt: float) -> Constraint:
        """The rows of this step: a :class:`Constraint` ``(G (m, n), h (m,), lower (m,) or None)``."""
        m = self.num_rows(context)
        G, upper, lower = np.zeros((m, context.nv)), np.empty(m), np.empty(m)
        self.fill_rows(context, dt, G, lower, upper)
        return Constraint(G, upper, lower)

    # -- the assembly's interface ------------------------------------------------------------
    def num_rows(self, context) -> int:
        """Number of rows m at this step (the default computes the rows once and keeps them in
        ``context.memo`` for :meth:`fill_rows`)."""
        return self._computed(context)[0].shape[0]

    def row_kernel_args(self, context, dt: float) -> tuple:
        """The arguments of :attr:`row_kernel` at this step (after the views ``G``, ``lower``,
        ``upper``). May be called twice in a step (the build that composes a layout reads their number
        and types): return them, with no side effect."""
        raise NotImplementedError(f"{type(self).__name__} has a row kernel but no row_kernel_args")

    def fill_rows(self, context, dt: float, G: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """Write this step's rows into the preallocated views ``G`` (m, n), ``lower`` and ``upper``
        (m,): the :attr:`row_kernel`, else a copy of :meth:`compute_qp_inequalities`."""
        kernel = self.row_kernel
        if kernel is not None:
            if G.shape[0]:  # nothing tracked: no rows (a term need not compute an empty barrier)
                call_kernel(self, "row_kernel", {"G": G, "lower": lower, "upper": upper},
                            self.row_kernel_args(context, dt), "row_kernel_args")
            return
        Gc, h, lo = self._computed(context)
        G[:] = Gc
        upper[:] = h
        lower[:] = -np.inf if lo is None else lo

    def _computed(self, context) -> Constraint:
        """``compute_qp_inequalities`` once per step, checked (shapes, no NaN)."""
        key = (id(self), "rows")
        found = context.memo.get(key)
        if found is None:
            found = context.memo[key] = self._checked(self.compute_qp_inequalities(context, context.dt),
                                                      context.nv)
        return found

    def _checked(self, rows, n: int) -> Constraint:
        where = f"{type(self).__name__}.compute_qp_inequalities"
        try:
            if isinstance(rows, dict):  # (unpacking would take its keys)
                raise TypeError
            G, h, *rest = rows
        except (TypeError, ValueError):
            raise InvalidShapeError(f"{where} must return Constraint(G (m, {n}), h (m,)), got "
                                    f"{type(rows).__name__}") from None
        G, h = real_array(f"{where}'s G", G), real_array(f"{where}'s h", h)
        lower = None if not rest or rest[0] is None else real_array(f"{where}'s lower", rest[0])
        if G.ndim != 2 or G.shape[1] != n or h.shape != (G.shape[0],) or (
                lower is not None and lower.shape != h.shape):
            shapes = (G.shape, h.shape, None if lower is None else lower.shape)
            raise InvalidShapeError(f"{where} must return G (m, {n}), h (m,) and lower (m,) or None, got "
                                    f"shapes {shapes}")
        if not np.isfinite(G).all() or np.isnan(h).any() or (lower is not None and np.isnan(lower).any()):
            raise NonFiniteError(f"{where} returned non-finite rows (G must be finite, h and lower not NaN)")
        if lower is not None and (lower > h).any():
            rows = np.flatnonzero(lower > h)
            raise InvalidValueError(f"{where} returned lower sides above the upper sides h at rows {rows.tolist()} "
                                    f"(row {rows[0]}: lower {lower[rows[0]]:.6g} > h {h[rows[0]]:.6g}): "
                                    "Constraint(G, h, lower) takes the upper side first")
        never = (h == -np.inf) | (False if lower is None else lower == np.inf)
        if np.any(never):
            rows = np.flatnonzero(never)
            raise InvalidValueError(f"{where} returned rows that no command can meet (h = -inf or lower = +inf) at "
                                    f"rows {rows.tolist()}: +inf is no upper side, -inf no lower side")
        return Constraint(G, h, lower)

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        """Human-readable name of the ``side`` (``"upper"`` or ``"lower"``) of row ``row`` (used in
        :attr:`QPStep.active`)."""
        return f"{self.name}[{row} {side}]"

    def __repr__(self) -> str:
        return f"{self.name}(soft={self.soft})"


class BoxLimit(Limit):
    """A limit ``lower <= q_dot <= upper`` (n,) [rad/s]: merged into the QP's variable bounds when hard,
    identity rows when soft.

    Subclasses implement :meth:`fill_bounds` (in place), :meth:`compute_bounds`, or a compiled
    :attr:`bounds_kernel` with its :meth:`bounds_kernel_args` (the library's boxes).
    """

    #: A compiled ``bounds_kernel(lower, upper, *args)`` that writes this step's bounds into the views
    #: ``lower``, ``upper`` (n,) [rad/s] in place, with ``args = self.bounds_kernel_args(context, dt)``,
    #: or ``None`` (as :attr:`Limit.row_kernel`).
    bounds_kernel = None

    def __init_subclass__(cls, **kwargs):
        super().__init_subclass__(**kwargs)
        if (cls.compute_bounds is BoxLimit.compute_bounds and cls.fill_bounds is BoxLimit.fill_bounds
                and cls.bounds_kernel is None):
            raise TypeError(f"{cls.__name__} must implement compute_bounds(context, dt) -> "
                            "(lower (n,), upper (n,)) or fill_bounds")

    def compute_bounds(self, context, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """``(lower (n,), upper (n,))`` [rad/s] of this step."""
        lower, upper = np.empty(context.nv), np.empty(context.nv)
        self.fill_bounds(context, dt, lower, upper)
        return lower, upper

    def bounds_kernel_args(self, context, dt: float) -> tuple:
        """The arguments of :attr:`bounds_kernel` at this step (after the views ``lower``,
        ``upper``). May be called twice in a step (the build that composes a layout reads their number
        and types): return them, with no side effect."""
        raise NotImplementedError(f"{type(self).__name__} has a bounds kernel but no bounds_kernel_args")

    def fill_bounds(self, context, dt: float, lower: np.ndarray, upper: np.ndarray) -> None:
        """Write this step's bounds into the preallocated ``lower``, ``upper`` (n,) [rad/s]: the
        :attr:`bounds_kernel`, else a copy of :meth:`compute_bounds`."""
        kernel = self.bounds_kernel
        if kernel is not None:
            call_kernel(self, "bounds_kernel", {"lower": lower, "upper": upper}, self.bounds_kernel_args(context, dt),
                        "bounds_kernel_args")
            return
        lo, up = self.compute_bounds(context, dt)
        lower[:] = lo
        upper[:] = up

    def num_rows(self, context) -> int:
        """n identity rows (soft use)."""
        return context.nv

    def fill_rows(self, context, dt: float, G: np.ndarray, lower: np.ndarray, upper: np.ndarray) -> None:
        """The box as rows ``lower <= I q_dot <= upper`` (soft use)."""
        identity_rows(G)
        self.fill_bounds(context, dt, lower, upper)

    def compute_qp_inequalities(self, context, dt: float) -> Constraint:
        """The box as rows: ``G = I`` (n, n), ``lower <= G q_dot <= h``."""
        lower, upper = self.compute_bounds(context, dt)
        return Constraint(np.eye(context.nv), np.array(upper, dtype=float), np.array(lower, dtype=float))

    def row_label(self, row: int, context=None, side: str = "upper") -> str:
        """``Name[joint <index> '<joint name>' <side>]`` (the name where the context's robot has
        ``joint_names``; indices count from 0)."""
        names = getattr(getattr(context, "robot", None), "joint_names", None)
        named = f" {names[row]!r}" if names is not None and row < len(names) else ""
        return f"{self.name}[joint {row}{named} {side}]"
