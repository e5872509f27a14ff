r"""One compiled call for every kernel of a step's QP.

Each library term writes its slice of the QP with a compiled kernel
(:attr:`~qpservo.qp.objectives.base.Objective.kernel`, :attr:`~qpservo.qp.limits.base.Limit.row_kernel`,
:attr:`~qpservo.qp.limits.base.BoxLimit.bounds_kernel`). Called one after the other from Python, each
call pays numba's dispatch (the type of every argument checked, every array unboxed) and the
interpreter's glue around it; at 4 tracked points that is most of the build. So once an assembly has
built the same layout :data:`COMPOSE_AFTER` times, it asks this module for one function that calls,
in the layout's order, every kernel on its views of the buffer, then intersects the boxes and checks
that H, c and G are finite: one dispatch per step. It is the same kernels, in the same order, on the
same arrays, so the problem is bit for bit the one of the kernels called one by one (tested); terms
without a kernel (user terms) are filled in Python before the call.

The function's source depends only on the sequence of kernels, on the layout's kinds and on which
kernel arguments are packed (the values bound once that cannot change in place, passed as one float64
array: a 4-point step's call takes 10 arguments instead of 23), not on its sizes (read from an offsets
array at each call), so a change in the number of tracked points reuses it. The source is written to
a module file in the cache directory (``$QPSERVO_CACHE/composed``, else
``$XDG_CACHE_HOME/qpservo/composed``, else ``~/.cache/qpservo/composed``), in a folder per version of
qpservo's sources (the :data:`KEEP_VERSIONS` newest are kept), named by a hash of the source, of the
kernels' names and of the sources of qpservo (and of any other module that defines one of the
kernels), so that numba's disk cache keeps its machine code across processes (a new process loads it
in ~50 ms instead of compiling it for 1-4 s) and a change in any kernel gives a new file. Where that
directory cannot be written, the function is compiled in memory, once per process. A compile that
:data:`COMPOSE_AFTER` asks for after a layout's first build runs in a background thread
(:data:`COMPOSE_IN_BACKGROUND`): the builds go on one by one meanwhile, so a loop never waits for it
(the process waits for running compiles at exit and before a fork: :func:`wait_for_compiles`).
A function that fails to compile, or to run on the terms' arguments, is given up with a warning
(:func:`discard`): its layouts fill term by term, and a marker in place of its module keeps later
processes from trying it again on arguments of the same types (a term whose arguments were since
fixed composes again). Kernels are told apart by identity, not by name (two kernels of a
factory share one); only kernels that their module's name reaches are cached on disk.
"""

from __future__ import annotations

import atexit
import hashlib
import importlib.util
import inspect
import os
import shutil
import sys
import tempfile
import threading
import warnings
from pathlib import Path

import numpy as np

from .._compiled import COMPILED

#: Builds of one layout after which the assembly composes its kernels into one compiled call,
#: compiling it if needed; ``None``: never. A layout whose function is already at hand (compiled in
#: this process, or its module in the cache directory) is composed at its first build instead, so a
#: loop pays the load (~50 ms) at its first step, with the kernels' own loading. The first builds of
#: a layout never composed on this machine call the kernels one by one: no compile time for a layout
#: used a few times (most of a test suite's), 1-4 s once at the 32nd build of one that runs longer.
COMPOSE_AFTER: int | None = 32

#: Compile a layout's new function (the compile that :data:`COMPOSE_AFTER` asks for at a layout's
#: build, after its first) in a background thread: the builds go on calling the kernels one by one
#: until it is ready, then use it (the same problem, bit for bit), so a running loop never stalls
#: for the 1-4 s of a compile. ``False``: compile in the build that asks for it. With
#: ``COMPOSE_AFTER = 1`` the compile is always in the first build.
COMPOSE_IN_BACKGROUND = True

#: Roles of a composed entry: an objective ``(H, c)``, a box ``(lower, upper)`` of the box buffer,
#: rows ``(G, lower, upper)``, a box used as rows (soft): identity rows, then its bounds kernel on
#: the rows' sides.
OBJECTIVE, BOX, ROWS, BOX_ROWS = "objective", "box", "rows", "box_rows"

_SOFT_COPY = ["buf[o[4]:o[4] + nx * nx].reshape((nx, nx))[:n, :n] = Hq", "buf[o[5]:o[5] + n] = cq"]
_HEADER = "from numba import njit\n\n\n@njit(cache=True, nogil=True)\n"
_FUNCTIONS: dict = {}  # (source, kernels) -> compiled function (this process)
_ORIGINS: dict = {}  # id(compiled function) -> its key
_BROKEN: dict = {}  # key -> the argument types its function failed for (None: any): those fill one by one
_SOURCE_HASHES: dict = {}  # module file -> hash of its source
_PENDING: dict = {}  # (source, kernels) -> Pending (compiling in the background)
_FAILED: dict = {}  # (source, kernels) -> the error of its background compile


#: How a kernel argument reaches a composed call: as one of the call's arguments, or packed into its
#: one float64 ``params`` array (a value bound once that cannot change in place: a read-only float64
#: vector, a float or a bool). Each call argument costs numba's dispatch ~70 ns (its type checked, an
#: array unboxed); the library's terms bind most of theirs, so packing them more than halves a
#: 4-point step's count (23 -> 10). A read-only array is a constant: a term's value is changed by
#: assigning a new one (an array unlocked and written in place is not seen by a composed step).
ARGUMENT, VECTOR, FLOAT, BOOL = None, "vector", "float", "bool"
_FLOAT64 = np.dtype(np.float64)


def packed_kind(value):
    """How a bound kernel argument ``value`` is passed (:data:`VECTOR`, :data:`FLOAT`, :data:`BOOL`, or
    :data:`ARGUMENT` for any other value: an int keeps its type, an array that can change in place,
    or views one that can, its identity)."""
    kind = type(value)
    if kind is float:
        return FLOAT
    if kind is bool:
        return BOOL
    if kind is np.ndarray and value.dtype == _FLOAT64 and value.ndim == 1 and value.flags.c_contiguous:
        while type(value) is np.ndarray and not value.flags.writeable:  # nor a writeable array it views
            value = value.base
        if value is None:
            return VECTOR
    return ARGUMENT


def packed(values, base: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(params, o)``: the packed ``values`` in one float64 array and the call's offsets, ``base``
    (:func:`offsets`) followed by the start and end of each value in ``params``."""
    sizes = [value.shape[0] if type(value) is np.ndarray else 1 for value in values]
    ends = np.cumsum(sizes, dtype=np.int64)
    params = np.empty(int(ends[-1]) if sizes else 0)
    spans = np.empty(2 * len(sizes), dtype=np.int64)
    spans[0::2], spans[1::2] = ends - sizes, ends
    for value, start, end in zip(values, spans[0::2], spans[1::2]):
        params[start:end] = value
    return params, np.concatenate((base, spans))


def offsets(layout, slots) -> np.ndarray:
    """The int64 offsets a composed function reads (see :func:`source`): sizes and starts of the
    layout's parts, then two entries per composed limit (``slots``: (row start, row end) or (box
    index, 0))."""
    o = layout.offsets
    head = [layout.n, layout.nx, layout.m, o["Hq"][0], o["H"][0], o["c"][0], o["G"][0], o["upper"][0],
            o["lower"][0], o["box"][0], layout.n_box, layout.finite_end]
    return np.array(head + [v for slot in slots for v in slot], dtype=np.int64)


def source(entries, zero_objectives: bool, soft: bool, boxes: bool, packing: tuple = ()) -> str:
    """The source of ``composed(buf, o, params, *args)`` for the entries ``(role, arity)`` (kernel i is
    the global ``k<i>``; its arguments follow its views, in order). ``zero_objectives``: zero H and c
    first (False when objectives were filled in Python); ``soft``: copy H and c of the joint
    velocities into the slack-extended ones after the objectives (True only where the objectives are
    composed: the entries list them first); ``boxes``: intersect the boxes into the bounds;
    ``packing``: the kind of each kernel argument (:data:`ARGUMENT`, the default, for those
    not listed): a packed one is read from ``params`` where the offsets after the limits' slots say."""
    n_args = sum(arity for _, arity in entries)
    packing = tuple(packing) + (ARGUMENT,) * (n_args - len(packing))
    p = 12 + 2 * sum(role != OBJECTIVE for role, _ in entries)  # the first packed value's offsets
    names, arguments = [], ["buf", "o", "params"]  # each kernel argument's expression; the parameters
    for i, kind in enumerate(packing):
        if kind is ARGUMENT:
            names.append(f"a{i}")
            arguments.append(f"a{i}")
            continue
        span = f"o[{p}]:o[{p + 1}]"
        names.append({VECTOR: f"params[{span}]", FLOAT: f"params[o[{p}]]", BOOL: f"params[o[{p}]] != 0.0"}[kind])
        p += 2
    params = ", ".join(arguments)
    body = ["n, nx, m = o[0], o[1], o[2]",
            "Hq = buf[o[3]:o[3] + n * n].reshape((n, n))",
            "cq = buf[o[3] + n * n:o[3] + n * n + n]"]
    if zero_objectives:
        body.append("buf[o[3]:o[3] + n * n + n] = 0.0")
    body += ["G = buf[o[6]:o[6] + m * nx].reshape((m, nx))",
             "upper = buf[o[7]:o[7] + nx + m]",
             "lower = buf[o[8]:o[8] + nx + m]",
             "box = buf[o[9]:o[9] + 2 * o[10] * n].reshape((2, o[10], n))"]
    a, s, copied = 0, 12, not soft
    for i, (role, arity) in enumerate(entries):
        args = "".join(f", {name}" for name in names[a : a + arity])
        a += arity
        if role == OBJECTIVE:
            body.append(f"k{i}(Hq, cq{args})")
            continue
        if not copied:  # the objectives are in: H and c of the slack-extended problem
            body += _SOFT_COPY
            copied = True
        if role == BOX:
            body.append(f"k{i}(box[0, o[{s}]], box[1, o[{s}]]{args})")
        else:
            rows = f"nx + o[{s}]:nx + o[{s + 1}]"
            if role == ROWS:
                body.append(f"k{i}(G[o[{s}]:o[{s + 1}], :n], lower[{rows}], upper[{rows}]{args})")
            else:
                body.append(f"identity_rows(G[o[{s}]:o[{s + 1}], :n])")
                body.append(f"k{i}(lower[{rows}], upper[{rows}]{args})")
        s += 2
    if not copied:
        body += _SOFT_COPY
    if boxes:
        body.append("intersect_boxes(box[0], box[1], lower[:n], upper[:n])")
    body.append("return finite_entries(buf[:o[11]])")
    return f"def composed({params}):\n" + "".join(f"    {line}\n" for line in body)


def binding(parts, arities, base: np.ndarray, buffer: np.ndarray) -> tuple:
    """``(packing, call, o, params)`` of a composed call whose kernels' arguments are ``parts``, one
    entry per kernel: a kernel-argument method, called at every step, or the arguments bound for it
    (:func:`bound_args`); ``arities``: the number of each kernel's arguments. ``packing``: the kind of
    every kernel argument (:data:`ARGUMENT` for one read at every step; a bound one packed where it
    can be, :func:`packed_kind`), which the composed function's source is made for; ``call(function,
    context, dt)``: the composed function called with ``buffer``, the offsets ``o`` (``base`` and the
    packed values'), the packed values ``params`` and every other argument, in one expression (no
    method is called here). Made again whenever the binding changes (a term's parameter, the period)."""
    namespace: dict = {"buffer": buffer}
    packing, terms, values = [], [], []
    for i, (part, arity) in enumerate(zip(parts, arities)):
        if callable(part):
            namespace[f"m{i}"] = part
            terms.append(f"*m{i}(context, dt)")
            packing += [ARGUMENT] * arity
            continue
        for j, (is_input, value) in enumerate(part):
            kind = ARGUMENT if is_input else packed_kind(value)
            packing.append(kind)
            if kind is not ARGUMENT:
                values.append(value)
            elif is_input:
                terms.append(f"context.{value}")
            else:
                namespace[f"s{i}_{j}"] = value
                terms.append(f"s{i}_{j}")
    namespace["params"], namespace["o"] = params, o = packed(values, base)
    exec("def call(function, context, dt):\n"  # noqa: S102 - our own source
         f"    return function(buffer, o, params{''.join(', ' + t for t in terms)})\n", namespace)
    return tuple(packing), namespace["call"], o, params


def call_arguments(packing, o, params, buffer, args) -> tuple:
    """The arguments of one composed call (its types are the function's): ``buffer``, the offsets,
    the packed values, then the kernel arguments ``args`` (all of them, in order) that are not packed."""
    return (buffer, o, params, *(a for a, kind in zip(args, packing) if kind is ARGUMENT))


def bound_args(args: tuple, inputs: dict, context):
    """The :func:`binding` part of a term's kernel ``args`` (this step's) with ``inputs``
    ``{position: context attribute}`` (its ``kernel_inputs``), or ``None`` when an input is not what
    the term passed (the attribute's value itself, or an equal scalar): then the term's method is
    called at every step."""
    for position, name in inputs.items():
        if not (isinstance(position, int) and 0 <= position < len(args) and isinstance(name, str)
                and name.isidentifier() and hasattr(type(context), name)):
            return None
        value, given = getattr(context, name), args[position]
        if given is not value and not (type(given) is type(value) and isinstance(value, (bool, int, float)) and given == value):
            return None
    return tuple((True, inputs[i]) if i in inputs else (False, a) for i, a in enumerate(args))


def composable(kernel) -> bool:
    """Whether ``kernel`` can run inside a composed function: a numba-compiled one (a term whose
    kernel is a plain Python function, or ``None``, fills in Python before the call). A bound method
    (a compiled function assigned in a class body without ``staticmethod``) is not: numba would call
    its function without the term, where the term's own call passes the term first and is refused
    (:func:`~qpservo.qp.limits.base.call_kernel`); both paths refuse it."""
    return (kernel is not None and hasattr(kernel, "signatures") and hasattr(kernel, "py_func")
            and not hasattr(kernel, "__self__"))


class Pending:
    """A function being compiled in a background thread (:data:`COMPOSE_IN_BACKGROUND`): ``done``
    once it is compiled (or failed: :func:`compose` then warns and returns ``None``)."""

    __slots__ = ("done", "thread")

    def __init__(self):
        self.done, self.thread = False, None


def compose(entries, kernels, zero_objectives: bool, soft: bool, boxes: bool, compile_new: bool = True,
            example: tuple | None = None, background: bool = False, packing: tuple = ()):
    """The compiled ``composed(buf, o, params, *args)`` of the entries ``(role, arity)``, their kernels
    and the ``packing`` of their arguments (:func:`source`; module docstring); ``None`` without
    numba, or with ``compile_new=False`` when the function is
    neither compiled in this process nor written in the cache directory, or when it failed for the
    types of ``example`` (the arguments of one call; ``None``: any types) in this process or an
    earlier one. With ``background`` and :data:`COMPOSE_IN_BACKGROUND`, a function to compile is
    compiled in a background thread for the types of ``example`` (read here: the thread reads no
    array the caller may rewrite meanwhile): a :class:`Pending` is returned, and the function once it
    is ``done``."""
    if not COMPILED:
        return None
    src = source(entries, zero_objectives, soft, boxes, packing)
    key = (src, tuple(kernels))  # the kernels themselves: two kernels may share a name (a factory's)
    types = None if example is None else _types(example)
    if key in _BROKEN:
        if types is None or _BROKEN[key] in (None, types):
            return None
        del _BROKEN[key]  # it failed for other arguments (a term since fixed): try these
    function = _FUNCTIONS.get(key)
    if function is None:
        pending = _PENDING.get(key)
        if pending is not None:
            if not pending.done:
                return pending
            del _PENDING[key]
            if key in _FAILED:  # the kernels one by one go on: the step works, only slower
                _broken(key, *_FAILED.pop(key), stacklevel=5)
                return None
            return _FUNCTIONS[key]
        digest = _digest(src, kernels)
        marker = None if digest is None else _failed_path(digest)
        if marker is not None and marker.exists():  # failed in an earlier process
            failed = marker.read_text().split("\n", 1)[0]
            failed = None if failed == _ANY else failed
            if types is None or failed in (None, types):
                _BROKEN[key] = failed
                return None
            marker.unlink(missing_ok=True)  # for other arguments: try these
        if not compile_new and (digest is None or not _module_path(digest).exists()):
            return None
        if background and example is not None and COMPOSE_IN_BACKGROUND:
            from numba import typeof

            return _in_background(key, src, kernels, digest, tuple(typeof(a) for a in example), types)
        function = _FUNCTIONS[key] = _load(src, kernels, digest)
        _ORIGINS[id(function)] = key
    return function


def discard(function, exc: Exception, example: tuple | None = None) -> None:
    """Give up a composed ``function`` whose call failed with ``exc`` (a compile error, or arguments
    its source does not take) on the arguments ``example`` (``None``: unknown): warn once, and the
    layouts that use it with arguments of those types fill term by term from then on, in this process
    and the next ones (its cached module is replaced by a marker that names the types)."""
    key = _ORIGINS.get(id(function))
    _FUNCTIONS.pop(key, None)
    _broken(key, exc, None if example is None else _types(example), stacklevel=4)


#: The first line of a failure marker whose argument types are unknown (it stands for any).
_ANY = "any arguments"


def _types(example: tuple) -> str:
    """The numba types of a call's arguments, as one line."""
    from numba import typeof

    return ", ".join(str(typeof(a)) for a in example)


def _broken(key, exc: Exception, types: str | None, stacklevel: int) -> None:
    if key is not None:
        _BROKEN[key] = types
        digest = _digest(*key)
        if digest is not None:
            try:
                marker = _failed_path(digest)
                if not marker.parent.is_dir():
                    _made_version_dir(marker.parent)
                marker.write_text(f"{_ANY if types is None else types}\n{type(exc).__name__}: {exc}\n")
                _module_path(digest).unlink(missing_ok=True)
            except OSError:
                pass
    first = str(exc).splitlines()[0] if str(exc) else ""
    warnings.warn(f"qpservo could not compose this QP's kernels into one compiled call ({type(exc).__name__}: "
                  f"{first}); its terms fill one by one", RuntimeWarning, stacklevel=stacklevel)


def _in_background(key, src, kernels, digest, signature: tuple, types: str) -> Pending:
    """Compile (or load from numba's cache) the function of ``key`` for the argument types
    ``signature`` (``types``: as one line) in a daemon thread."""
    pending = _PENDING[key] = Pending()

    def work():
        try:
            function = _load(src, kernels, digest)
            function.compile(signature)
            _FUNCTIONS[key] = function
            _ORIGINS[id(function)] = key
        except Exception as exc:  # the next compose warns of it in the caller's thread  # noqa: BLE001
            _FAILED[key] = (exc, types)
        finally:
            pending.done = True

    pending.thread = threading.Thread(target=work, name="qpservo composed compile", daemon=True)
    pending.thread.start()
    return pending


def compiling() -> bool:
    """Whether a background compile is running."""
    return any(not pending.done for pending in list(_PENDING.values()))


def wait_for_compiles(timeout: float | None = None) -> None:
    """Wait for the background compiles, each at most ``timeout`` [s] (``None``: until done). Run at
    exit and before a fork, so that no process ends or forks in the middle of one; call it after a
    warm-up to have the composed step from the next build on."""
    for pending in list(_PENDING.values()):
        if pending.thread is not None:
            pending.thread.join(timeout)


atexit.register(wait_for_compiles)
if hasattr(os, "register_at_fork"):
    os.register_at_fork(before=wait_for_compiles)


#: Package versions (folders of the cache directory) kept: older ones are removed when a new one is
#: made (another installed version that still uses one recompiles its functions, 1-4 s each).
KEEP_VERSIONS = 4


def _module_path(digest: str) -> Path:
    return _version_dir() / f"qpservo_composed_{digest}.py"


def _failed_path(digest: str) -> Path:
    """The marker of a function that failed (:func:`discard`): its error, in place of its module."""
    return _version_dir() / f"qpservo_composed_{digest}.failed"


def _version_dir() -> Path:
    """This version's folder: named by the hash of qpservo's sources, each function ~0.5 MB with its
    machine code (~16 for the test suite)."""
    return cache_dir() / _source_hash(Path(__file__).resolve().parent.parent)[:16]


def _is_version(name: str) -> bool:
    """Whether a folder name is a version folder's (16 hexadecimal digits)."""
    return len(name) == 16 and all(ch in "0123456789abcdef" for ch in name)


def _made_version_dir(folder: Path) -> None:
    """Create this version's folder, marked as the newest, and remove all but the
    :data:`KEEP_VERSIONS` newest version folders."""
    folder.mkdir(parents=True, exist_ok=True)
    os.utime(folder)
    siblings = [d for d in folder.parent.iterdir() if d.is_dir() and d != folder and _is_version(d.name)]
    siblings.sort(key=lambda d: d.stat().st_mtime, reverse=True)
    for old in siblings[KEEP_VERSIONS - 1:]:
        shutil.rmtree(old, ignore_errors=True)


def cache_dir() -> Path:
    """Where the composed modules are written (module docstring)."""
    if os.environ.get("QPSERVO_CACHE"):
        return Path(os.environ["QPSERVO_CACHE"]) / "composed"
    base = os.environ.get("XDG_CACHE_HOME")
    if not base:
        try:
            base = Path.home() / ".cache"
        except (RuntimeError, KeyError):  # no home directory (a service account): the temporary one
            base = Path(tempfile.gettempdir())
    return Path(base) / "qpservo" / "composed"


def _globals(kernels) -> dict:
    from .._validation import _finite_entries
    from .assembly import intersect_boxes
    from .limits.base import identity_rows

    found = {f"k{i}": k for i, k in enumerate(kernels)}
    found.update(identity_rows=identity_rows, intersect_boxes=intersect_boxes, finite_entries=_finite_entries)
    return found


def _load(src: str, kernels, digest: str | None):
    """Compile ``src`` with the kernels as globals: from a module file (numba's disk cache), or in
    memory when no file can be written or a kernel's source is unknown (``digest`` None)."""
    if digest is not None:
        path = _module_path(digest)
        name = path.stem
        try:
            if not path.exists():
                if not path.parent.is_dir():
                    _made_version_dir(path.parent)
                tmp = path.with_suffix(f".{os.getpid()}.tmp")
                tmp.write_text(_HEADER + src)
                os.replace(tmp, path)  # atomic: another process may write the same file
            spec = importlib.util.spec_from_file_location(name, path)
            module = importlib.util.module_from_spec(spec)
            module.__dict__.update(_globals(kernels))
            spec.loader.exec_module(module)
            sys.modules[name] = module
            return module.composed
        except OSError:
            pass
    from numba import njit

    namespace = _globals(kernels)
    exec(compile(src, "<qpservo composed>", "exec"), namespace)
    return njit(nogil=True)(namespace["composed"])


def _name(kernel) -> str:
    function = getattr(kernel, "py_func", kernel)
    return f"{function.__module__}.{function.__qualname__}"


def _by_name(kernel) -> bool:
    """Whether ``kernel`` is what its module and qualified name refer to (a cached module finds its
    kernels by these names: a kernel made by a factory, or redefined, is not)."""
    function = getattr(kernel, "py_func", kernel)
    found = sys.modules.get(function.__module__)
    for part in function.__qualname__.split("."):
        found = getattr(found, part, None)
    return found is kernel


def _digest(src: str, kernels) -> str | None:
    """Hash of the source, the kernels' names and the sources they are compiled from (qpservo's and
    each other kernel module's), or ``None`` when a kernel's source file is unknown or a kernel is
    not what its name refers to (a factory's)."""
    names = tuple(_name(k) for k in kernels)
    h = hashlib.sha256(src.encode())
    h.update(repr(names).encode())
    package = Path(__file__).resolve().parent.parent
    files = {package}
    for kernel in kernels:
        if not _by_name(kernel):  # a factory's kernel, or one redefined since: compiled in memory only
            return None
        try:
            path = Path(inspect.getsourcefile(getattr(kernel, "py_func", kernel))).resolve()
        except (TypeError, OSError):
            return None
        if package not in path.parents:
            files.add(path)
    for path in sorted(files):
        h.update(_source_hash(path).encode())
    return h.hexdigest()[:20]


def _source_hash(path: Path) -> str:
    """Hash of a file's source, or of every ``.py`` file under a directory (cached per process)."""
    found = _SOURCE_HASHES.get(path)
    if found is None:
        h = hashlib.sha256()
        for file in sorted(path.rglob("*.py")) if path.is_dir() else [path]:
            h.update(str(file.relative_to(path) if path.is_dir() else file.name).encode())
            h.update(file.read_bytes())
        found = _SOURCE_HASHES[path] = h.hexdigest()
    return found
