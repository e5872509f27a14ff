r"""The one in-place assembly of a control step's QP (build separately from solve, as mink / pink
``solve_ik``, so tests and benchmarks can inspect the exact problem).

Variables :math:`x = (\dot q, w)`: the n joint velocities [rad/s] then one free slack per row of every
soft limit. Hard :class:`~qpservo.qp.limits.base.BoxLimit` s are intersected into the bounds
``lb <= q_dot <= ub``; other hard limits become two-sided rows ``h_lower <= G x <= h``; a soft limit's
rows read :math:`h_{lower,l} \le G_l \dot q - w_l \le h_l` with :math:`\tfrac12 \rho_l \|w_l\|^2` in
the cost (``w_l`` is the signed violation, 0 when the row holds).

Sizes are fixed once per *layout*: each limit states its kind (box, hard rows, soft rows) and row count
(:meth:`~qpservo.qp.limits.base.Limit.num_rows`); ``H``, ``c``, ``G``, the bounds and the rows' sides
are then views of one preallocated buffer, and every step lets each term fill its own slice. A new
layout is made only when a count or a kind changes (the number of tracked points, a limit made soft).
Once a layout has been built :data:`~qpservo.qp.composed.COMPOSE_AFTER` times (at once when its
function is already compiled or cached), the terms' compiled kernels run inside one compiled call per
step (:mod:`qpservo.qp.composed`), bit for bit the same problem as the kernels called one by one.
That call's arguments are bound once: a term whose ``kernel_inputs`` names the context quantities
among its kernel's arguments has the others made once (packed into one array where they cannot change
in place, :func:`~qpservo.qp.composed.packed_kind`) and the named ones read at every step, and the
binding is made again whenever a term's parameter is assigned (:mod:`qpservo.qp.revision`), the
period or the task's row count changes.
One buffer also makes a snapshot of the step's problem one copy (:meth:`QPAssembly.snapshot`), and
that copy is made only when needed: a :class:`Snapshot` shares the buffer until the next build is about
to overwrite it (or until someone reads it), so a loop that drops each step's result copies nothing
(at 1024 tracked points the copy is ~115 kB per step).
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence

import numpy as np

from .._compiled import NumbaError, compiled
from .._validation import all_finite
from ..errors import InvalidValueError
from . import composed
from .limits.base import BoxLimit, Limit, not_softenable
from .objectives.base import Objective
from .problem import QPProblem, RowBlock
from .revision import revision

BOX, HARD, SOFT = 0, 1, 2


@compiled
def intersect_boxes(lowers, uppers, lb, ub):
    """``lb = max_i lowers[i]``, ``ub = min_i uppers[i]`` (n,) of the boxes (n_box, n), in place
    (index loops: a fraction of the compile time of array expressions)."""
    for j in range(lb.shape[0]):
        low, up = lowers[0, j], uppers[0, j]
        for i in range(1, lowers.shape[0]):
            x, y = lowers[i, j], uppers[i, j]
            if x > low or x != x:  # NaN propagates, as np.maximum
                low = x
            if y < up or y != y:
                up = y
        lb[j], ub[j] = low, up


def layout_key(limits: Sequence[Limit], boxes: Sequence[bool], kernels: Sequence[bool], soften: bool):
    """``key(context)``: the layout key of a step, ``(n, kind_1, count_1, kernel_1, kind_2, ...)``: each
    limit's kind (a soft flag may change between steps), row count (the number of tracked points may)
    and kernel (``None`` for a term filled in Python; a kernel may depend on the term's parameters, as
    a field of view's on its uncertainty). One expression generated for these limits (this runs at
    every step: no loop, no list grown entry by entry)."""
    lines, entries = ["n = context.nv"], []
    for i, (box, kernel) in enumerate(zip(boxes, kernels)):
        soft = f"(l{i}.soft or l{i}.relaxable)" if soften else f"l{i}.soft"
        rows = f"l{i}.num_rows(context)"
        if box:  # a box limit made soft is rows
            lines.append(f"s{i} = {soft}")
            kind = f"SOFT if s{i} else BOX, {rows} if s{i} else n"
        else:
            kind = f"SOFT if {soft} else HARD, {rows}"
        entries.append(f"{kind}, l{i}.{'bounds_kernel' if box else 'row_kernel'}" if kernel else f"{kind}, None")
    lines.append(f"return (n, {''.join(e + ', ' for e in entries)})")
    namespace = {"SOFT": SOFT, "BOX": BOX, "HARD": HARD, **{f"l{i}": limit for i, limit in enumerate(limits)}}
    exec("def key(context):\n" + "".join(f"    {line}\n" for line in lines), namespace)  # noqa: S102
    return namespace["key"]


class Layout:
    """Sizes and offsets of one QP structure in a flat buffer (see the module docstring).

    Args:
        n: number of joint velocities.
        limits: the limits, with ``kinds[i]`` in (BOX, HARD, SOFT) and ``counts[i]`` rows each.
    """

    def __init__(self, n: int, limits: Sequence[Limit], kinds: Sequence[int], counts: Sequence[int]):
        self.n = n
        self.limits, self.kinds, self.counts = tuple(limits), tuple(kinds), tuple(counts)
        row_counts = [m for k, m in zip(kinds, counts) if k != BOX]
        self.m = m = int(sum(row_counts))
        self.n_w = n_w = int(sum(m_i for k, m_i in zip(kinds, counts) if k == SOFT))
        self.nx = nx = n + n_w
        self.n_box = sum(k == BOX for k in kinds)
        sizes = {"Hq": n * n, "cq": n, "H": nx * nx if n_w else 0, "c": nx if n_w else 0, "G": m * nx,
                 "upper": nx + m, "lower": nx + m, "box": 2 * self.n_box * n}
        self.offsets, o = {}, 0
        for name, size in sizes.items():
            self.offsets[name] = (o, o + size)
            o += size
        self.size = o
        self.finite_end = self.offsets["G"][1]  # H, c and G must be finite

    def views(self, buffer: np.ndarray) -> dict:
        """The named views of ``buffer`` (size :attr:`size`)."""
        n, nx, m = self.n, self.nx, self.m
        v = {name: buffer[a:b] for name, (a, b) in self.offsets.items()}
        v["Hq"] = v["Hq"].reshape(n, n)
        v["G"] = v["G"].reshape(m, nx)
        v["box"] = v["box"].reshape(2, self.n_box, n)
        if self.n_w:
            v["H"] = v["H"].reshape(nx, nx)
        else:
            v["H"], v["c"] = v["Hq"], v["cq"]
        return v

    def problem(self, buffer: np.ndarray) -> QPProblem:
        """The :class:`QPProblem` whose arrays are views of ``buffer``."""
        v = self.views(buffer)
        nx, n = self.nx, self.n
        rows, box_parts, r, w, b = [], [], 0, n, 0
        for limit, kind, m in zip(self.limits, self.kinds, self.counts):
            if kind == BOX:
                box_parts.append((limit, v["box"][0, b], v["box"][1, b]))
                b += 1
            elif kind == HARD:
                rows.append(RowBlock(limit, r, r + m))
                r += m
            else:
                rows.append(RowBlock(limit, r, r + m, w))
                r += m
                w += m
        upper, lower = v["upper"], v["lower"]
        return QPProblem(H=v["H"], c=v["c"], G=v["G"], h=upper[nx:], A=np.zeros((0, nx)), b=np.zeros(0),
                         lb=lower[:nx], ub=upper[:nx], h_lower=lower[nx:], nv=n, rows=rows,
                         box_parts=box_parts, limits=self.limits, stacked=(upper, lower, v["G"]))


class Snapshot:
    """The problem of one :meth:`QPAssembly.build`, kept: ``layout`` and ``buffer``.

    It shares the assembly's buffer until the assembly is about to overwrite it (the next build) or
    until :attr:`buffer` is read, and takes its own copy then; either way the values are the build's.
    """

    __slots__ = ("layout", "_buffer", "_shared", "__weakref__")

    def __init__(self, layout: Layout, buffer: np.ndarray):
        self.layout, self._buffer, self._shared = layout, buffer, True

    def detach(self) -> None:
        """Take the copy now (the assembly calls this before it overwrites the buffer)."""
        if self._shared:
            self._buffer, self._shared = self._buffer.copy(), False

    @property
    def buffer(self) -> np.ndarray:
        """The build's buffer (this snapshot's own copy)."""
        self.detach()
        return self._buffer

    def problem(self) -> QPProblem:
        """The :class:`QPProblem` of the build (views of :attr:`buffer`)."""
        return self.layout.problem(self.buffer)


class SnapshotSource:
    """A ``buffer`` rewritten in place at every fill, whose fills a :class:`Snapshot` may keep: the
    owner calls :meth:`_detach_snapshot` before it overwrites the buffer; its ``layout`` makes the
    problem of a buffer."""

    _pending = None  # weak reference to the last snapshot that shares the buffer

    def snapshot(self) -> Snapshot:
        """The problem of the last fill, kept (:class:`Snapshot`: copied when the next fill would
        overwrite it, never before)."""
        snapshot = Snapshot(self.layout, self.buffer)
        self._pending = weakref.ref(snapshot)
        return snapshot

    def _detach_snapshot(self) -> None:
        pending = self._pending
        if pending is not None:  # the last snapshot still shares the buffer: it takes its copy first
            self._pending = None
            snapshot = pending()
            if snapshot is not None:
                snapshot.detach()


class QPAssembly(SnapshotSource):
    """Assemble the QP of objectives and limits in place, step after step.

    Args:
        objectives: cost terms (their ``(H, c)`` are summed over the joint velocities).
        limits: constraints.
        soften: treat every relaxable limit as soft (the relaxed retry of ``QPLaw`` after an infeasible
            solve); limits with ``relaxable = False`` (the joint velocity box) stay hard.
    """

    def __init__(self, objectives: Sequence[Objective], limits: Sequence[Limit], soften: bool = False):
        self.objectives = tuple(objectives)
        self.limits = tuple(limits)
        self.soften = bool(soften)
        self._boxes = tuple(isinstance(limit, BoxLimit) for limit in self.limits)
        # which terms fill with their kernel (the library's fill methods, not a user's own)
        self._kernel_objectives = tuple(type(o).fill is Objective.fill for o in self.objectives)
        self._kernel_limits = tuple(
            (type(limit).fill_bounds is BoxLimit.fill_bounds and type(limit).fill_rows is BoxLimit.fill_rows)
            if box else type(limit).fill_rows is Limit.fill_rows
            for limit, box in zip(self.limits, self._boxes))
        self._layout_key = layout_key(self.limits, self._boxes, self._kernel_limits, self.soften)
        self._key = None
        self.layout: Layout | None = None
        self._composed = None  # (function, offsets, Python fills, (kernel-argument method, term) per kernel, packing, arities) once composed
        self._call, self._bound = None, None  # the composed call's caller and what it was bound for
        self._finite = None  # the composed call's finiteness check of this build

    def __getstate__(self) -> dict:
        """A copy (``copy.deepcopy``, pickle) is a new assembly of the same terms: its buffer, views and
        composed call are made at its first build (numpy copies views as separate arrays)."""
        return {"objectives": self.objectives, "limits": self.limits, "soften": self.soften}

    def __setstate__(self, state: dict) -> None:
        self.__init__(**state)

    def _configure(self, key: tuple) -> None:
        n, kinds, counts = key[0], key[1::3], key[2::3]
        for limit, kind in zip(self.limits, kinds):
            if kind == SOFT and not limit.relaxable:  # soft assigned after construction
                raise InvalidValueError(not_softenable(limit))
        layout = self.layout = Layout(n, self.limits, kinds, counts)
        self._key = key
        self._builds, self._composed, self._pending_compose = 0, None, None
        self._call, self._bound = None, None
        self.buffer = np.zeros(layout.size)
        self._finite_part = self.buffer[: layout.finite_end]
        v = layout.views(self.buffer)
        self.problem = layout.problem(self.buffer)
        self._Hq, self._cq, self._H, self._c = v["Hq"], v["cq"], v["H"], v["c"]
        self._Hq_cq = self.buffer[: layout.offsets["cq"][1]]  # Hq then cq: zeroed by one fill
        self._n_w, self._n_box = layout.n_w, layout.n_box
        nx = layout.nx
        upper, lower = v["upper"], v["lower"]
        #: ``(lb, ub)`` (n,) of the joint velocities: the hard box of this layout (views of the buffer)
        self.hard_box = lb, ub = lower[:n], upper[:n]
        lower[n:nx] = -np.inf  # slacks are free
        upper[n:nx] = np.inf
        self._box_lower, self._box_upper = v["box"][0], v["box"][1]
        self._fills = []  # (bound method, (views...)) per limit, in order
        self._slack_weights = []  # (soft limit, the diagonal of its slacks in H), written at every build
        H_flat = self._H.reshape(-1)
        G, r, w, b = v["G"], 0, n, 0
        for limit, kind, rows in zip(self.limits, kinds, counts):
            if kind == BOX:
                self._fills.append((limit.fill_bounds, (self._box_lower[b], self._box_upper[b])))
                b += 1
                continue
            self._fills.append((limit.fill_rows, (G[r : r + rows, :n], lower[nx + r : nx + r + rows],
                                                  upper[nx + r : nx + r + rows])))
            if kind == SOFT:
                G[r : r + rows, w : w + rows] = -np.eye(rows)
                self._slack_weights.append((limit, H_flat[w * (nx + 1) : (w + rows) * (nx + 1) : nx + 1]))
                w += rows
            r += rows
        if layout.n_box == 0:
            lb.fill(-np.inf)
            ub.fill(np.inf)

    def build(self, context) -> QPProblem:
        """The QP of this step (arrays are views of the assembly's buffer, overwritten by the next
        :meth:`build`: take :meth:`snapshot` to keep it)."""
        key = self._layout_key(context)
        self._detach_snapshot()
        if key != self._key:
            self._configure(key)
        for limit, diagonal in self._slack_weights:
            diagonal.fill(limit.slack_weight)
        dt = context.dt
        found = self._composed
        if found is None:
            self._builds += 1
            after, builds, pending = composed.COMPOSE_AFTER, self._builds, self._pending_compose
            if after is not None and (builds == 1 or builds == after or (pending is not None and pending.done)):
                found = self._compose(context, compile_new=builds >= after)
        if found is not None:
            function, offsets, python_fills, kernel_terms, packing, arities = found
            bound = self._bound
            if bound[0] != revision() or bound[1] != dt or bound[2] != context.task_rows:
                found = self._bind(kernel_terms, offsets, packing, arities, context, dt)
        if found is not None:
            for fill, views in python_fills:
                fill(context, dt, *views)
            try:
                self._finite = self._call(function, context, dt)
                return self.problem
            except (TypeError, NumbaError) as exc:  # it does not compile, or not for these arguments
                self._composed = None
                composed.discard(function, exc, self._arguments(kernel_terms, offsets, context, dt))  # warns
        self._finite = None
        self._python_objectives(context, dt)
        for fill, views in self._fills:
            fill(context, dt, *views)
        if self._n_box:
            intersect_boxes(self._box_lower, self._box_upper, *self.hard_box)
        return self.problem

    def _compose(self, context, compile_new: bool = True):
        """Compose the kernels of this layout into one compiled call (:mod:`qpservo.qp.composed`):
        from this build on, terms without a kernel fill in Python first, then one call runs every
        kernel, the box intersection and the finiteness check. Returns what :meth:`build` calls, or
        ``None`` without numba (or, with ``compile_new=False``, when the function would have to be
        compiled; or while it compiles in the background, from this build's arguments)."""
        layout = self.layout
        dt = context.dt
        bound = (revision(), dt, context.task_rows)  # before the methods: a change made meanwhile binds again
        python_fills, entries, kernels, terms, slots, parts, args = [], [], [], [], [], [], []
        objectives_composed = all(self._kernel_objectives) and all(composed.composable(o.kernel) for o in self.objectives)
        if objectives_composed:
            for objective in self.objectives:
                these = objective.kernel_args(context, dt)
                entries.append((composed.OBJECTIVE, len(these)))
                kernels.append(objective.kernel)
                terms.append((objective.kernel_args, objective))
                parts.append(self._part(objective.kernel_args, objective, context, dt, these))
                args += these
        else:  # in Python, in order (the sum's order is the kernels' one by one)
            python_fills.append((self._python_objectives, ()))
        r, b = 0, 0
        for limit, kind, rows, box, has_kernel, fill in zip(self.limits, layout.kinds, layout.counts, self._boxes,
                                                            self._kernel_limits, self._fills):
            kernel = (limit.bounds_kernel if box else limit.row_kernel) if has_kernel else None
            if kind == BOX:
                slot, role = (b, 0), composed.BOX
                b += 1
            else:
                slot, role = (r, r + rows), composed.BOX_ROWS if box else composed.ROWS
                r += rows
            if not composed.composable(kernel):  # no kernel, or a plain Python one: filled before the call
                python_fills.append(fill)
            elif rows:  # a limit without rows at this layout has nothing to fill
                method = limit.bounds_kernel_args if box else limit.row_kernel_args
                these = method(context, dt)  # as many as this step's: a kernel's defaulted parameters may be left out
                entries.append((role, len(these)))
                kernels.append(kernel)
                terms.append((method, limit))
                slots.append(slot)
                parts.append(self._part(method, limit, context, dt, these))
                args += these
        offsets = composed.offsets(layout, slots)
        arities = tuple(arity for _, arity in entries)
        packing, call, o, params = composed.binding(parts, arities, offsets, self.buffer)
        example = composed.call_arguments(packing, o, params, self.buffer, args)
        background = compile_new and self._builds > 1  # a compile asked for by COMPOSE_AFTER: may go to the background
        function = composed.compose(entries, kernels, objectives_composed, bool(layout.n_w) and objectives_composed,
                                    bool(layout.n_box), compile_new, example, background, packing)
        self._pending_compose = function if isinstance(function, composed.Pending) else None
        if function is not None and self._pending_compose is None:
            self._composed = (function, offsets, tuple(python_fills), tuple(terms), packing, arities)
            self._call, self._bound = call, bound
        return self._composed

    @staticmethod
    def _part(method, term, context, dt, args=None):
        """A kernel's part of the composed call's binding (:func:`composed.binding`): its arguments
        bound once where its term names the context quantities among them (``kernel_inputs``: read at
        every step), else its kernel-argument ``method`` (called at every step, not here). ``args``:
        this step's arguments when the caller has them (the method is not called again)."""
        inputs = term.kernel_inputs  # (a term's parameters may change it: read at each bind)
        if inputs is None:
            return method
        part = composed.bound_args(method(context, dt) if args is None else args, inputs, context)
        return method if part is None else part

    def _bind(self, kernel_terms, offsets, packing, arities, context, dt):
        """Make the composed call's caller again (:meth:`_part` of every kernel); kept while no term's
        parameter is assigned (:func:`revision`), the period and the task's row count are unchanged.
        Returns ``None`` when the binding packs other arguments than the composed function takes (a
        term's ``kernel_inputs`` changed with its parameters): the layout composes again."""
        bound = (revision(), dt, context.task_rows)  # before the methods: a change made meanwhile binds again
        parts = [self._part(method, term, context, dt) for method, term in kernel_terms]
        found, call, _, _ = composed.binding(parts, arities, offsets, self.buffer)
        if found != packing:
            self._composed, self._builds = None, 0
            return None
        self._call, self._bound = call, bound
        return self._composed

    def _arguments(self, kernel_terms, offsets, context, dt) -> tuple | None:
        """The arguments of this step's composed call (``None`` when a term's method raises)."""
        try:
            args = [method(context, dt) for method, _ in kernel_terms]
            parts = [self._part(method, term, context, dt, these) for (method, term), these in zip(kernel_terms, args)]
            packing, _, o, params = composed.binding(parts, [len(these) for these in args], offsets, self.buffer)
            return composed.call_arguments(packing, o, params, self.buffer, [a for these in args for a in these])
        except Exception:  # noqa: BLE001 - only the failure's record: the step goes on term by term
            return None

    def _python_objectives(self, context, dt) -> None:
        """The objectives filled one by one (a user objective among them), then H and c of the
        slack-extended problem."""
        Hq, cq = self._Hq, self._cq
        self._Hq_cq.fill(0.0)
        for objective in self.objectives:
            objective.fill(context, dt, Hq, cq)
        if self._n_w:
            n = context.nv
            self._H[:n, :n] = Hq
            self._c[:n] = cq

    @property
    def composed(self) -> bool:
        """Whether builds of the current layout run as one compiled call (:mod:`qpservo.qp.composed`)."""
        return self._composed is not None

    def is_finite(self) -> bool:
        """No NaN or infinity in H, c and G (one compiled pass; a bad term never reaches a solver). The
        bounds and sides may be infinite; terms never make them NaN from finite inputs (user rows
        are checked when copied)."""
        if self._finite is not None:
            return self._finite
        return all_finite(self._finite_part)

