r"""A quadratic program in the form shared by every solver adapter.

.. math::
    \min_x \tfrac12 x^T H x + c^T x \quad \text{s.t.}\quad h_{lower} \le G x \le h,\ A x = b,\
    lb \le x \le ub

with ``x = (q_dot (n,), w (n_w,))``: joint velocities [rad/s] then one free slack per row of every
soft limit. Rows are two-sided (``h_lower = -inf`` where a row has no lower side), as DAQP, ProxQP and
OSQP take them; :meth:`QPProblem.one_sided` gives qpsolvers' ``G x <= h`` form (Caron et al.).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .._compiled import compiled
from .._validation import all_finite
from ..errors import InvalidShapeError, InvalidValueError, NonFiniteError


@dataclass(frozen=True)
class RowBlock:
    """Where a limit's rows sit in ``G``: rows ``start:stop``; its slacks are ``x[slack:slack + stop -
    start]`` when soft (``slack = -1`` for a hard limit)."""

    limit: object
    start: int
    stop: int
    slack: int = -1


@dataclass
class QPProblem:
    """One step's QP (inspect it, then solve it).

    Attributes:
        H: (nx, nx) cost matrix, symmetric positive semidefinite.
        c: (nx,) cost vector.
        G: (m, nx) inequality rows (``m`` may be 0).
        h: (m,) upper sides of the rows.
        A, b: (p, nx), (p,) equalities ``A x = b`` (``p`` may be 0).
        lb, ub: (nx,) variable bounds (``-inf`` / ``+inf`` where free).
        h_lower: (m,) lower sides of the rows (``-inf`` where one-sided); ``None`` means all ``-inf``.
        nv: number of joint velocities n (the first n variables).
        rows: one :class:`RowBlock` per limit with rows in ``G``.
        box_parts: ``(limit, lower (n,), upper (n,))`` [rad/s] of each hard box limit merged into lb/ub.

    Lists are taken as float arrays, arrays as they are (a solve reads their values of the moment).

    Raises:
        InvalidShapeError: the arrays' shapes do not agree (c gives nx, G's rows m, A's rows p).
        NonFiniteError: NaN or infinity in H, c, G, A or b, NaN in a side or a bound (``+-inf`` there
            means no side).
        InvalidValueError: non-numeric data; H not symmetric (to :data:`SYMMETRY_TOLERANCE`) or with a
            negative diagonal entry (a cheap necessary condition of convexity, not a proof).

    A problem over its owner's buffer (:attr:`stacked`, the law's assembly) gets its shapes checked
    only: the owner checks the values it writes there at every step (so the problem of a step whose
    data were not finite can still be read). The adapters check the values again at every solve
    (:func:`~qpservo.qp.solvers.base.refused_data`; DAQP its sides, in its answer's copy).
    """

    H: np.ndarray
    c: np.ndarray
    G: np.ndarray
    h: np.ndarray
    A: np.ndarray
    b: np.ndarray
    lb: np.ndarray
    ub: np.ndarray
    h_lower: np.ndarray | None = None
    nv: int = 0
    rows: list = field(default_factory=list)
    box_parts: list = field(default_factory=list)
    #: The limits in their law's order (:func:`~qpservo.qp.result.limit_names` numbers a class's second
    #: limit by it, whatever the kind each has at a step); empty: those of ``box_parts`` then ``rows``.
    limits: tuple = ()
    #: The bounds and the rows' sides in one array each, when the problem's owner built them so (views
    #: of its buffer: DAQP takes them as they are): ``(upper, lower, rows)``, the sides ``(ub, h, b)``
    #: and ``(lb, h_lower, b)`` (nx + m + p,) and ``rows = [G; A]`` (m + p, nx); ``None`` otherwise.
    stacked: tuple | None = None

    def __post_init__(self):
        fields = self.__dict__
        for name in _ARRAY_FIELDS:  # lists as float arrays; arrays as they are (read at every solve)
            value = fields[name]
            if not isinstance(value, np.ndarray) or value.dtype.kind not in "fiu":
                if value is not None or name != "h_lower":
                    object.__setattr__(self, name, _float_array(name, value))
        if self.h_lower is None:
            object.__setattr__(self, "h_lower", np.full(self.h.shape[:1], -np.inf))
        self._check_shapes()
        if self.stacked is not None and not _holds(self):  # e.g. dataclasses.replace with new bounds
            self.stacked = None
        if self.stacked is None:  # an owner's buffer (the law's assembly) holds its values and checks them
            why = self.bad_data()
            if why is not None:
                raise NonFiniteError(f"QPProblem {why}")
            self._check_cost()

    def _check_shapes(self) -> None:
        """Raise :class:`~qpservo.errors.InvalidShapeError` unless the arrays agree: c (nx,), H (nx, nx),
        G (m, nx), h and h_lower (m,), A (p, nx), b (p,), lb and ub (nx,), 0 <= nv <= nx."""
        c, G, A = self.c, self.G, self.A
        if c.ndim != 1:
            raise InvalidShapeError(f"QPProblem c must have shape (nx,), got {c.shape}")
        nx = c.shape[0]
        for name, size, got in (("G", "m", G.shape), ("A", "p", A.shape)):
            if len(got) != 2 or got[1] != nx:
                raise InvalidShapeError(f"QPProblem {name} must have shape ({size}, nx) with nx = {nx} (c's "
                                        f"length), got {got}")
        m, p, vector = G.shape[0], A.shape[0], (nx,)
        if (self.H.shape != (nx, nx) or self.h.shape != (m,) or self.h_lower.shape != (m,) or self.b.shape != (p,)
                or self.lb.shape != vector or self.ub.shape != vector):
            for name, shape, what in (("H", (nx, nx), "(nx, nx)"), ("h", (m,), "(m,)"), ("h_lower", (m,), "(m,)"),
                                      ("b", (p,), "(p,)"), ("lb", vector, "(nx,)"), ("ub", vector, "(nx,)")):
                got = getattr(self, name).shape
                if got != shape:
                    raise InvalidShapeError(f"QPProblem {name} must have shape {what} = {shape} with nx = {nx} "
                                            f"(c's length), m = {m} (G's rows), p = {p} (A's rows), got {got}")
        if not (isinstance(self.nv, (int, np.integer)) and 0 <= self.nv <= nx):
            raise InvalidShapeError(f"QPProblem nv (the number of joint velocities) must be an integer in [0, "
                                    f"{nx}], got {self.nv!r}")

    def bad_data(self) -> str | None:
        """What makes the numbers unusable (``None`` when nothing does): a NaN or an infinity in H, c,
        G, A or b, or a NaN in a side or a bound (``h``, ``h_lower``, ``lb``, ``ub``: +-inf there means
        no side). One compiled pass per array."""
        for name in ("H", "c", "G", "A", "b"):
            if not all_finite(getattr(self, name)):
                return f"{name} must be finite (no NaN or infinity)"
        for name in ("h", "h_lower", "lb", "ub"):
            if _has_nan(getattr(self, name)):
                return f"{name} must not hold NaN (+-inf means no side)"
        return None

    def _check_cost(self) -> None:
        """Raise :class:`~qpservo.errors.InvalidValueError` for an H that is not symmetric (to 1e-9 of
        its largest entry) or has a negative diagonal entry (so is not positive semidefinite): checks
        of O(nx^2), not a proof of convexity."""
        asymmetry, scale, diagonal = _cost_defects(np.ascontiguousarray(self.H, dtype=float))
        if asymmetry > SYMMETRY_TOLERANCE * max(1.0, scale):
            raise InvalidValueError(f"QPProblem H must be symmetric, got max |H - H^T| = {asymmetry:.3g} "
                                    f"(largest |H| entry {scale:.3g})")
        if diagonal < 0.0:
            raise InvalidValueError(f"QPProblem H must be positive semidefinite, got a negative diagonal entry "
                                    f"{diagonal:.3g}")

    def __setattr__(self, name, value):
        object.__setattr__(self, name, value)
        if name in _STACKED_FIELDS and self.__dict__.get("stacked") is not None:
            object.__setattr__(self, "stacked", None)  # a new bound or row: the stacked arrays no longer hold it

    @property
    def nx(self) -> int:
        """Number of variables (joint velocities and slacks)."""
        return int(self.c.shape[0])

    @property
    def n_slack(self) -> int:
        """Number of slack variables."""
        return self.nx - self.nv

    def structure(self) -> tuple[int, int, int]:
        """``(nx, m, p)``: persistent solvers re-use their setup while it is unchanged."""
        return (self.nx, self.G.shape[0], self.A.shape[0])

    def stacked_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(upper (nx + m + p,), lower (nx + m + p,), rows (m + p, nx))``: ``(ub, h, b)``, ``(lb,
        h_lower, b)`` and ``[G; A]`` (:attr:`stacked`'s arrays themselves where it holds them)."""
        if self.stacked is not None:
            return self.stacked
        if self.A.shape[0]:
            return (np.concatenate([self.ub, self.h, self.b]), np.concatenate([self.lb, self.h_lower, self.b]),
                    np.vstack([self.G, self.A]))
        return np.concatenate([self.ub, self.h]), np.concatenate([self.lb, self.h_lower]), self.G

    def one_sided(self) -> tuple[np.ndarray, np.ndarray]:
        """``(G1, h1)`` with ``G1 x <= h1``: the upper sides, then ``-G x <= -h_lower`` for the rows
        with a finite lower side (qpsolvers' form)."""
        return self._one_sided(np.isfinite(self.h), np.isfinite(self.h_lower))

    def _one_sided(self, up: np.ndarray, low: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``G1 x <= h1`` of the rows' upper sides where ``up`` and their lower sides where ``low`` (m,)."""
        return (np.vstack([self.G[up], -self.G[low]]),
                np.concatenate([self.h[up], -self.h_lower[low]]))

    def equal_sided(self) -> np.ndarray:
        """(m,) bool: the rows whose two sides are one finite number (``h_lower == h``), equalities
        written as rows."""
        return (self.h_lower == self.h) & np.isfinite(self.h)

    def one_sided_with_equalities(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(G1, h1, A1, b1)``: :meth:`one_sided` of the rows that are not :meth:`equal_sided`, and the
        equalities ``A1 x = b1``: ``A x = b`` then the equal-sided rows (an equality as two opposite
        inequalities is degenerate for an active-set method: quadprog fails on such problems)."""
        eq = self.equal_sided()
        if not eq.any():
            G1, h1 = self.one_sided()
            return G1, h1, self.A, self.b
        G1, h1 = self._one_sided(np.isfinite(self.h) & ~eq, np.isfinite(self.h_lower) & ~eq)
        return G1, h1, np.vstack([self.A, self.G[eq]]), np.concatenate([self.b, self.h[eq]])

    def objective(self, x) -> float:
        """Cost ``1/2 x^T H x + c^T x`` at x."""
        return float(0.5 * x @ self.H @ x + self.c @ x)

    def primal_residual(self, x) -> float:
        """Largest constraint violation at x (0 when feasible)."""
        r = [np.max(np.maximum(self.lb - x, 0.0), initial=0.0),
             np.max(np.maximum(x - self.ub, 0.0), initial=0.0)]
        if self.G.shape[0]:
            Gx = self.G @ x
            r.append(np.max(np.maximum(Gx - self.h, 0.0)))
            r.append(np.max(np.maximum(self.h_lower - Gx, 0.0)))
        if self.A.shape[0]:
            r.append(np.max(np.abs(self.A @ x - self.b)))
        return float(max(r))

    def _multipliers(self, x, z, y, z_box):
        """x and the signed multipliers as float arrays (zeros where ``None``)."""
        x = np.asarray(x, dtype=float)
        z = np.zeros(self.G.shape[0]) if z is None else np.asarray(z, dtype=float)
        y = np.zeros(self.A.shape[0]) if y is None else np.asarray(y, dtype=float)
        z_box = np.zeros(self.nx) if z_box is None else np.asarray(z_box, dtype=float)
        return x, z, y, z_box

    def kkt_residuals(self, x, z, y, z_box) -> dict[str, float]:
        r"""KKT residuals with signed multipliers (DAQP's, ProxQP's and OSQP's convention): ``z`` (m,)
        > 0 on an active upper side and < 0 on an active lower side of a row, ``z_box`` (nx,) the same
        for the bounds, ``y`` (p,) for ``A x = b``, so that at the optimum

        - primal: largest constraint violation is 0,
        - dual: :math:`\|H x + c + G^T z + A^T y + z_{box}\|_\infty = 0`,
        - complementarity: :math:`\max |z_i^+ (G x - h)_i|, |z_i^- (G x - h_{lower})_i|` and the same
          for the bounds is 0,
        - dual_sign: a multiplier pushing on a side that does not exist (0 when dual feasible).
        """
        x, z, y, z_box = self._multipliers(x, z, y, z_box)
        stationarity = self.H @ x + self.c + self.G.T @ z + self.A.T @ y + z_box
        comp, sign = [0.0], [0.0]
        for mult, value, upper, lower in ((z, self.G @ x, self.h, self.h_lower),
                                          (z_box, x, self.ub, self.lb)):
            if not mult.size:
                continue
            up = np.where(mult > 0, mult * (value - np.where(np.isfinite(upper), upper, value)), 0.0)
            lo = np.where(mult < 0, mult * (value - np.where(np.isfinite(lower), lower, value)), 0.0)
            comp += [np.max(np.abs(up)), np.max(np.abs(lo))]
            sign += [np.max(np.where(~np.isfinite(upper), np.maximum(mult, 0.0), 0.0)),
                     np.max(np.where(~np.isfinite(lower), np.maximum(-mult, 0.0), 0.0))]
        return {
            "primal": self.primal_residual(x),
            "dual": float(np.max(np.abs(stationarity))),
            "complementarity": float(max(comp)),
            "dual_sign": float(max(sign)),
        }

    def scaled_residuals(self, x, z, y, z_box) -> tuple[float, float, float]:
        r"""The primal residual, the dual residual and the duality gap of ``x`` with the signed
        multipliers of :meth:`kkt_residuals`, each divided by ``1 +`` the largest (infinity-norm or
        absolute) term it sums, so that they read the same whatever the problem's units (rows in
        pixels, objectives of 1e-3 or 1e4):

        - primal: :meth:`primal_residual` :math:`/ (1 + \max(|h|, |h_{lower}|, |b|, |lb|, |ub|))`
          (finite sides),
        - dual: :math:`\|H x + c + G^T z + A^T y + z_{box}\|_\infty / (1 + \max(|Hx|, |c|, |G^T z|,
          |A^T y|, |z_{box}|))`,
        - gap: :math:`|x^T H x + c^T x + h^T z^+ + h_{lower}^T z^- + b^T y + ub^T z_{box}^+ + lb^T
          z_{box}^-|` over ``1 +`` the largest of its terms' magnitudes.

        These are qpsolvers' measures (``Solution.primal_residual``, ``dual_residual``,
        ``duality_gap``) on the two-sided rows: equal to them on the one-sided form whenever at most
        one side of a row has a multiplier. ``None`` for ``z`` (with rows) or for ``y`` (with
        equalities) makes the dual residual and the gap infinite: nothing certifies x then.
        """
        missing = (z is None and self.G.shape[0] > 0) or (y is None and self.A.shape[0] > 0)
        x, z, y, z_box = self._multipliers(x, z, y, z_box)
        primal, dual, gap = _scaled_residuals(np.ascontiguousarray(self.H, dtype=float), self.c, self.G,
                                              self.h, self.h_lower, self.A, self.b, self.lb, self.ub, x, z,
                                              y, z_box)
        return (primal, np.inf, np.inf) if missing else (primal, dual, gap)


@compiled
def _scaled_residuals(H, c, G, h, h_lower, A, b, lb, ub, x, z, y, z_box):
    """:meth:`QPProblem.scaled_residuals` in one pass over the data (float64 arrays)."""
    nx, m, p = x.shape[0], G.shape[0], A.shape[0]
    violation, sides = 0.0, 0.0
    xHx = cx = by = gap_h = gap_hl = gap_ub = gap_lb = 0.0
    r = np.empty(nx)  # H x + c + G^T z + A^T y + z_box
    n_Hx = n_c = n_Gz = n_Ay = n_zb = 0.0
    for i in range(nx):
        hx = 0.0
        for j in range(nx):
            hx += H[i, j] * x[j]
        xHx += x[i] * hx
        cx += c[i] * x[i]
        n_Hx, n_c, n_zb = max(n_Hx, abs(hx)), max(n_c, abs(c[i])), max(n_zb, abs(z_box[i]))
        r[i] = hx + c[i] + z_box[i]
        violation = max(violation, lb[i] - x[i], x[i] - ub[i])
        if abs(ub[i]) < np.inf:
            sides = max(sides, abs(ub[i]))
            gap_ub += ub[i] * max(z_box[i], 0.0)
        if abs(lb[i]) < np.inf:
            sides = max(sides, abs(lb[i]))
            gap_lb += lb[i] * min(z_box[i], 0.0)
    Gz = np.zeros(nx)
    for k in range(m):
        gx = 0.0
        for j in range(nx):
            gx += G[k, j] * x[j]
            Gz[j] += G[k, j] * z[k]
        violation = max(violation, gx - h[k], h_lower[k] - gx)
        if abs(h[k]) < np.inf:
            sides = max(sides, abs(h[k]))
            gap_h += h[k] * max(z[k], 0.0)
        if abs(h_lower[k]) < np.inf:
            sides = max(sides, abs(h_lower[k]))
            gap_hl += h_lower[k] * min(z[k], 0.0)
    Ay = np.zeros(nx)
    for k in range(p):
        ax = 0.0
        for j in range(nx):
            ax += A[k, j] * x[j]
            Ay[j] += A[k, j] * y[k]
        violation = max(violation, abs(ax - b[k]))
        sides = max(sides, abs(b[k]))
        by += b[k] * y[k]
    stationarity = 0.0
    for j in range(nx):
        n_Gz, n_Ay = max(n_Gz, abs(Gz[j])), max(n_Ay, abs(Ay[j]))
        stationarity = max(stationarity, abs(r[j] + Gz[j] + Ay[j]))
    dual_scale = max(n_Hx, n_c, n_Gz, n_Ay, n_zb)
    total = xHx + cx + by + gap_h + gap_hl + gap_ub + gap_lb
    gap_scale = max(abs(xHx), abs(cx), abs(by), abs(gap_h), abs(gap_hl), abs(gap_ub), abs(gap_lb))
    return violation / (1.0 + sides), stationarity / (1.0 + dual_scale), abs(total) / (1.0 + gap_scale)


#: The fields :attr:`QPProblem.stacked` holds (assigning one drops it).
_STACKED_FIELDS = frozenset(("G", "h", "A", "b", "lb", "ub", "h_lower"))
#: The array fields of a :class:`QPProblem`.
_ARRAY_FIELDS = ("H", "c", "G", "h", "A", "b", "lb", "ub", "h_lower")
_FLOAT = np.dtype(float)

#: Largest ``|H - H^T|`` relative to ``max(1, max |H|)`` a :class:`QPProblem` accepts.
SYMMETRY_TOLERANCE = 1e-9


def _float_array(name: str, value) -> np.ndarray:
    """A list (or other sequence) of real numbers as a float array."""
    if isinstance(value, np.ndarray) and value.dtype.kind != "O":  # booleans (True is not 1.0), complex, text
        raise InvalidValueError(f"QPProblem {name} must hold real numbers, got dtype {value.dtype}")
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidValueError(f"QPProblem {name} must be an array of real numbers, got {type(value).__name__} "
                                f"({exc})") from None
    return arr


@compiled
def _nan_entries(arr) -> bool:
    for value in arr.flat:
        if value != value:
            return True
    return False


def _has_nan(arr: np.ndarray) -> bool:
    """Whether the array holds a NaN (one compiled pass for a C-contiguous float64 array)."""
    if not arr.size or arr.dtype.kind != "f":
        return False
    if arr.dtype == _FLOAT and arr.flags.c_contiguous:
        return _nan_entries(arr)
    return bool(np.isnan(arr).any())


@compiled
def _cost_defects(H) -> tuple[float, float, float]:
    """``(max |H - H^T|, max |H|, smallest diagonal entry)`` of a finite square matrix."""
    n = H.shape[0]
    asymmetry, scale, diagonal = 0.0, 0.0, np.inf
    for i in range(n):
        diagonal = min(diagonal, H[i, i])
        for j in range(n):
            scale = max(scale, abs(H[i, j]))
            if j > i:
                asymmetry = max(asymmetry, abs(H[i, j] - H[j, i]))
    return asymmetry, scale, diagonal


def _address(a: np.ndarray) -> int:
    return a.__array_interface__["data"][0]


def _holds(problem: QPProblem) -> bool:
    """Whether ``problem.stacked`` is made of the problem's own arrays: ``ub``, ``h``, ``b`` the
    consecutive parts of ``upper``, ``lb``, ``h_lower`` of ``lower`` and ``G``, ``A`` of ``rows``."""
    try:
        upper, lower, rows = problem.stacked
    except (TypeError, ValueError):
        return False
    nx, m, item = problem.c.shape[0], problem.G.shape[0], upper.itemsize
    parts = ((upper, (problem.ub, problem.h, problem.b)), (lower, (problem.lb, problem.h_lower)))
    for whole, pieces in parts:
        if whole.ndim != 1 or not whole.flags.c_contiguous:
            return False
        start = _address(whole)
        for piece, offset in zip(pieces, (0, nx, nx + m)):
            if piece.shape[0] and (not piece.flags.c_contiguous or piece.dtype != whole.dtype
                                   or _address(piece) != start + offset * item):
                return False
    row_bytes = nx * rows.itemsize
    return (rows.ndim == 2 and rows.flags.c_contiguous
            and all(not part.shape[0] or (part.flags.c_contiguous and part.dtype == rows.dtype
                                          and _address(part) == _address(rows) + offset * row_bytes)
                    for part, offset in ((problem.G, 0), (problem.A, m))))

