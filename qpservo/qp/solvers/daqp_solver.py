"""DAQP (dual active set, Arnstrom et al. 2022) called through its C API, on the caller's arrays.

DAQP takes the two-sided rows and the bounds as one ``upper`` and one ``lower`` array, which the
assembly builds contiguously (:attr:`QPProblem.stacked`) in one preallocated buffer, so a step passes
the same array objects every time. The adapter calls ``daqp_quadprog(result, problem, settings)`` of
the installed extension module through :mod:`ctypes` with C structs built once per set of arrays: the
structs point at the caller's arrays (and at the adapter's ``sense`` and output buffer), so a solve
reads the values of the moment and its only array allocation is the copy of its answer (x and the
multipliers, which the caller may keep). ``daqp.solve``, the Python wrapper, spends most of a small
solve outside DAQP (memoryviews, output arrays, the info dict: ~25k of ~34k instructions at n = 7,
m = 8; the ctypes call measured 2.6 us against 6.3-10 us for ``daqp.solve``, the same results bit for
bit). Measured on the benchmark step's QP (nx = 7, m = 8): :meth:`DaqpSolver.solve` ~5.5 us with the C
API against ~9.3 us through ``daqp.solve``, of which ~1.3 us is DAQP itself.

The struct layouts are those of daqp 0.11 (``DAQPProblem`` 80 bytes, ``DAQPSettings`` 136,
``DAQPResult`` 64). The C API is used only when the installed daqp is a 0.11 release, exports both
symbols, and ``daqp_default_settings`` fills exactly the settings struct with the defaults that
``daqp.solve`` declares for its keywords; otherwise the adapter calls ``daqp.solve`` (the
:attr:`DaqpSolver.binding` says which).

DAQP reads a starting working set from the active flags of ``sense``, but daqp 0.11 copies ``sense``
into its workspace and never writes its working set back: every solve starts from the equality flags
alone (cold), with either binding. The array is kept while the structure (nx, m, p) is unchanged and
made again after a failure, so that no failed working set could ever be read from it.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import inspect

import daqp
import numpy as np

from ..._compiled import compiled
from ..._validation import all_finite
from ...errors import InvalidShapeError, InvalidValueError, SolverError, UnknownOptionError
from ..problem import QPProblem
from .base import SOLVER_FAILURES, Solver, SolverResult, exception_result

#: DAQP exit flag -> (normalized status, DAQP's name of the flag).
_EXIT = {1: ("optimal", "optimal"), 2: ("optimal", "soft optimal"), -1: ("infeasible", "infeasible"),
         -2: ("numerical_error", "cycling"), -3: ("numerical_error", "unbounded"),
         -4: ("iteration_limit", "iteration limit"), -5: ("numerical_error", "nonconvex"),
         -6: ("numerical_error", "overdetermined initial active set")}

#: ``eps_prox`` of the one retry of an infeasible answer on a problem with slack variables (soft rows):
#: with the slacks' penalty (1e4) far above the joints' damping (1e-6), DAQP's dual can call such a
#: problem infeasible although its soft rows keep it feasible; its proximal-point iterations (which
#: converge to the same solution) solve it.
SOFT_RETRY_EPS_PROX = 1e-3
#: DAQP exit flags retried so on a problem with slacks: infeasible (-1) and cycling (-2; seen on 1 of
#: 250 random relaxed states, a slack-penalized cost of 1e8, which the proximal iterations solve).
_SOFT_RETRIED = (-1, -2)

#: ``sense`` flag of an equality row.
_EQUALITY = 5

#: The daqp releases whose struct layouts below were checked against the library's debug info.
_VERIFIED_RELEASE = "0.11."

BINDINGS = ("c_api", "python")

_double, _int, _pointer = ctypes.c_double, ctypes.c_int, ctypes.c_void_p


class _Problem(ctypes.Structure):
    """``DAQPProblem``: n variables, m constraints of which the first ms are simple bounds."""

    _fields_ = [("n", _int), ("m", _int), ("ms", _int), ("H", _pointer), ("f", _pointer), ("A", _pointer),
                ("bupper", _pointer), ("blower", _pointer), ("sense", _pointer), ("break_points", _pointer),
                ("nh", _int), ("problem_type", _int)]


class _Settings(ctypes.Structure):
    """``DAQPSettings``; its field names are the setting keywords of ``daqp.solve``."""

    _fields_ = [("primal_tol", _double), ("dual_tol", _double), ("zero_tol", _double),
                ("pivot_tol", _double), ("progress_tol", _double), ("cycle_tol", _int),
                ("iter_limit", _int), ("fval_bound", _double), ("eps_prox", _double),
                ("eta_prox", _double), ("rho_soft", _double), ("rel_subopt", _double),
                ("abs_subopt", _double), ("sing_tol", _double), ("refactor_tol", _double),
                ("time_limit", _double), ("w_soft", _double), ("eq_reduction", _int), ("presolve", _int)]


class _Result(ctypes.Structure):
    """``DAQPResult``: DAQP writes x (n,) and lam (m,) where the pointers say."""

    _fields_ = [("x", _pointer), ("lam", _pointer), ("fval", _double), ("soft_slack", _double),
                ("exitflag", _int), ("iter", _int), ("nodes", _int), ("solve_time", _double),
                ("setup_time", _double)]


#: The setting names a :class:`DaqpSolver` accepts.
SETTINGS = tuple(name for name, _ in _Settings._fields_)


def _daqp_version() -> str:
    try:
        return importlib.metadata.version("daqp")
    except importlib.metadata.PackageNotFoundError:
        return "(not installed)"


def _load_c_api():
    """``(daqp_quadprog, daqp_default_settings)`` of the installed daqp, or ``None`` when its struct
    layout is not known to be the one above."""
    version = _daqp_version()
    try:
        lib = ctypes.CDLL(daqp.__file__)  # the extension module already loaded: the same library
        quadprog, default_settings = lib.daqp_quadprog, lib.daqp_default_settings
        keywords = inspect.signature(daqp.solve).parameters
    except (OSError, AttributeError, ValueError, TypeError):
        return None
    if not version.startswith(_VERIFIED_RELEASE) or (ctypes.sizeof(_Problem), ctypes.sizeof(_Settings),
                                                     ctypes.sizeof(_Result)) != (80, 136, 64):
        return None
    # The defaults must land in the fields named here and nowhere past them (a scratch buffer larger
    # than the struct, filled with a marker), and be the ones daqp.solve uses.
    size = ctypes.sizeof(_Settings)
    scratch = ctypes.create_string_buffer(b"\x5a" * 4 * size, 4 * size)
    default_settings(scratch)
    filled = _Settings.from_buffer_copy(scratch.raw[:size])
    if scratch.raw[size:] != b"\x5a" * 3 * size:
        return None
    for name in SETTINGS:
        keyword = keywords.get(name)
        if keyword is None or keyword.default != getattr(filled, name):
            return None
    quadprog.restype = default_settings.restype = None
    return quadprog, default_settings


_C_API = _load_c_api()


def default_binding() -> str:
    """The binding a :class:`DaqpSolver` uses by default here: ``"c_api"`` or ``"python"``."""
    return "c_api" if _C_API is not None else "python"


def _settings_struct(settings: dict) -> _Settings:
    """DAQP's defaults with the named ``settings`` set; raises on an unknown name or a bad value."""
    struct = _Settings()
    if _C_API is not None:
        _C_API[1](ctypes.byref(struct))
    for name, value in settings.items():
        if name not in SETTINGS:
            raise UnknownOptionError("DAQP setting", name, SETTINGS)
        integer = dict(_Settings._fields_)[name] is _int
        try:
            setattr(struct, name, value)
        except (TypeError, OverflowError):
            pass
        else:
            if not integer or getattr(struct, name) == value:  # (ctypes wraps an int out of range)
                continue
        kind = "a 32-bit integer" if integer else "a float"
        raise InvalidValueError(f"DAQP setting {name} must be {kind}, got {value!r}")
    return struct


@compiled
def _addresses(H, c, A, upper, lower, sense, out):
    """The data addresses of the arrays a solve points DAQP's structs at."""
    return (H.ctypes.data, c.ctypes.data, A.ctypes.data, upper.ctypes.data, lower.ctypes.data,
            sense.ctypes.data, out.ctypes.data)


#: What :func:`_copy_checked` found: nothing wrong, a non-finite x, a NaN in a side or a bound.
_FINE, _NON_FINITE_X, _NAN_SIDE = 0, 1, 2


@compiled
def _copy_checked(source, out, upper, lower) -> int:
    """``out[:] = source`` (one pass; ``source``: x (n,) then lam (n + rows,), the sides ``upper`` and
    ``lower`` (n + rows,)), then :data:`_NAN_SIDE` when ``upper`` or ``lower`` holds a NaN (DAQP reads a
    NaN side as no side), :data:`_NON_FINITE_X` when x is not finite, else :data:`_FINE`."""
    n = source.shape[0] - upper.shape[0]
    code = _FINE
    for i in range(source.shape[0]):
        v = source[i]
        out[i] = v
        if i < n and not (abs(v) < np.inf):  # a NaN fails the comparison
            code = _NON_FINITE_X
    for i in range(upper.shape[0]):
        if upper[i] != upper[i] or lower[i] != lower[i]:
            return _NAN_SIDE
    return code


def _c_array(a: np.ndarray) -> np.ndarray:
    """``a`` itself when DAQP can read it in place (C-contiguous, aligned, writeable float64), else a
    converted copy."""
    if a.dtype == np.float64 and a.flags.carray:
        return a
    return np.require(a, np.float64, "CAW")


class DaqpSolver(Solver):
    """DAQP backend. Rows are ``[G; A_eq]`` (equalities as rows with equal sides); the first nx
    bounds are the variable bounds.

    Args:
        binding: ``"c_api"`` (the default where available, see the module docstring) or ``"python"``
            (``daqp.solve``).
        **settings: DAQP settings by name (:data:`SETTINGS`: ``primal_tol``, ``iter_limit``, ...).

    A failed solve returns x and the multipliers as ``None`` (DAQP does not write them then). One
    instance solves one problem at a time: its structs and output buffer are its own (use one
    instance per thread).

    Raises:
        UnknownOptionError: an unknown setting name or binding.
        InvalidValueError: a setting value of the wrong type.
        SolverError: ``binding="c_api"`` where the C API is not usable.
    """

    name = "daqp"

    def __init__(self, binding: str | None = None, **settings):
        if binding is None:
            binding = default_binding()
        if binding not in BINDINGS:
            raise UnknownOptionError("DAQP binding", binding, BINDINGS)
        if binding == "c_api" and _C_API is None:
            raise SolverError(f"DAQP's C API is not usable with daqp {_daqp_version()}: the struct layout "
                              f"is verified for {_VERIFIED_RELEASE}x and checked against the library at "
                              "import; use binding='python'")
        self.settings = settings
        self._settings = _settings_struct(settings)
        self._binding = binding
        self._call = self._call_c if binding == "c_api" else self._call_python
        self._quadprog = _C_API[0] if binding == "c_api" else None
        self._problem, self._result = _Problem(), _Result()
        self._refs = (ctypes.byref(self._result), ctypes.byref(self._problem), ctypes.byref(self._settings))
        self.reset()

    def __getstate__(self) -> dict:
        return {"binding": self._binding, "settings": dict(self.settings)}  # the C structs are made again

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["binding"], **state["settings"])

    @property
    def binding(self) -> str:
        """``"c_api"`` (ctypes on ``daqp_quadprog``) or ``"python"`` (``daqp.solve``)."""
        return self._binding

    def reset(self) -> None:
        self._structure = None
        self._bound = None  # the arrays (and sense) of the last bind, None: bind again

    def solve(self, problem: QPProblem) -> SolverResult:
        H, c = problem.H, problem.c
        upper, lower, A = problem.stacked or problem.stacked_arrays()  # A: the rows [G; A_eq]
        try:
            bound = self._bound
            if (bound is None or bound[0] is not H or bound[1] is not c or bound[2] is not A
                    or bound[3] is not upper or bound[4] is not lower):
                self._bind_problem(problem, H, c, A, upper, lower)
            exitflag, iterations, out, code = self._call()
            if (exitflag in _SOFT_RETRIED and problem.nx > problem.nv and "eps_prox" not in self.settings
                    and code != _NAN_SIDE):
                exitflag, iterations, out, code = self._retry_with_prox()
        except SOLVER_FAILURES as exc:
            self.reset()
            return exception_result(exc)
        if exitflag == 1 and not code:  # the common answer first
            nx = self._nx
            return SolverResult(out[:nx], True, "optimal", None, None, None, iterations, None,
                                (out, nx, self._structure[1]))
        status, raw = _EXIT.get(exitflag) or ("numerical_error", f"exitflag {exitflag}")
        if exitflag < 1 or code:
            if code == _NAN_SIDE:  # whatever DAQP made of it: a NaN side is not an absent side
                status, raw = "non_finite", f"NaN in a side or a bound (DAQP: {raw})"
            elif exitflag >= 1:
                status, raw = "non_finite", f"{raw} (non-finite solution)"
            self.reset()  # nothing of a failed solve is kept
            # DAQP leaves x and lam unwritten when it finds no solution
            return SolverResult(None, False, status, iterations=iterations, raw_status=raw)
        nx = self._nx
        return SolverResult(out[:nx], True, status, iterations=iterations, raw_status=raw,
                            stacked=(out, nx, self._structure[1]))

    def _bind_problem(self, problem: QPProblem, H, c, A, upper, lower) -> None:
        """Bind a problem whose arrays are not the bound ones (``A``: its rows then its equalities),
        ``sense`` made again when the structure (nx, m, p) changed."""
        nx, m, p = structure = (c.shape[0], problem.G.shape[0], problem.A.shape[0])
        if self._structure != structure:
            self._structure = structure
            self._sense = np.zeros(nx + m + p, dtype=np.intc)
            self._sense[nx + m :] = _EQUALITY
        self._bind(H, c, A, upper, lower)

    def _bind(self, H, c, A, upper, lower) -> None:
        """Check the shapes, take contiguous float64 copies of the arrays DAQP cannot read in place, and
        point the C structs at the arrays to read."""
        nx, rows = c.shape[0], A.shape[0]
        for name, arr, shape in (("H", H, (nx, nx)), ("c", c, (nx,)), ("rows", A, (rows, nx)),
                                 ("upper", upper, (nx + rows,)), ("lower", lower, (nx + rows,))):
            if arr.shape != shape:  # DAQP would read out of bounds
                raise InvalidShapeError(f"DAQP {name} must have shape {shape}, got {arr.shape}")
        given = (H, c, A, upper, lower)
        self._arrays = arrays = tuple(_c_array(a) for a in given)
        sense = self._sense
        out = np.empty(2 * nx + rows)  # x (nx,) then lam (nx + rows,)
        if self._binding == "c_api":
            problem, result = self._problem, self._result
            pH, pf, pA, pu, pl, ps, po = _addresses(*arrays, sense, out)  # one call (numpy's .ctypes: ~2 us each)
            problem.n, problem.m, problem.ms = nx, nx + rows, nx
            problem.H, problem.f, problem.bupper, problem.blower = pH, pf, pu, pl
            problem.A = pA if rows else None
            problem.sense, problem.break_points, problem.nh, problem.problem_type = ps, None, 0, 0
            result.x, result.lam = po, po + nx * out.itemsize
        self._out, self._nx, self._size = out, nx, out.shape[0]  # with self._arrays and self._sense: every array the structs point at
        self._upper, self._lower = arrays[3], arrays[4]  # the sides DAQP reads, checked for NaN at every solve
        # A converted copy holds the values of this call only: bind again next time.
        reusable = all(a is b for a, b in zip(arrays, given))
        self._bound = given if reusable else None

    def _retry_with_prox(self):
        """The bound problem solved again with ``eps_prox = SOFT_RETRY_EPS_PROX`` (then DAQP's default
        again; only where the caller did not set ``eps_prox``)."""
        settings = self._settings
        default, settings.eps_prox = settings.eps_prox, SOFT_RETRY_EPS_PROX
        try:
            return self._call(eps_prox=SOFT_RETRY_EPS_PROX)
        finally:
            settings.eps_prox = default

    def _call_python(self, **extra):
        """``(exitflag, iterations, x then lam, check)`` of ``daqp.solve`` on the bound arrays (``check`` as
        :func:`_copy_checked`'s)."""
        x, _, exitflag, info = daqp.solve(*self._arrays, self._sense, **{**self.settings, **extra})
        upper, lower = self._arrays[3:]
        code = (_NAN_SIDE if np.isnan(upper).any() or np.isnan(lower).any()
                else _FINE if exitflag < 1 or all_finite(x) else _NON_FINITE_X)
        return exitflag, info["iterations"], np.concatenate((x, info["lam"])), code

    def _call_c(self, **_):
        """``(exitflag, iterations, x then lam, check)`` of ``daqp_quadprog`` on the bound structs (their
        settings struct as it is: a retry sets its field; ``check`` as :func:`_copy_checked`'s)."""
        result = self._result
        result.iter = 0  # not written when DAQP's setup fails
        self._quadprog(*self._refs)
        out = np.empty(self._size)  # the caller may keep x and lam past the next solve
        return result.exitflag, result.iter, out, _copy_checked(self._out, out, self._upper, self._lower)
