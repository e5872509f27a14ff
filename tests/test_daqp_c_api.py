"""The DAQP adapter's C API binding against its Python binding (``daqp.solve``): the same answers,
bit for bit, on random problems and on sequences of solves whose arrays change in place."""

from __future__ import annotations

import importlib.metadata

import numpy as np
import pytest

from qpservo.errors import InvalidValueError, UnknownOptionError
from qpservo.qp import QPProblem
from qpservo.qp.solvers import daqp_solver
from qpservo.qp.solvers.daqp_solver import DaqpSolver

#: The C API where the installed daqp's layout is the verified one; the Python binding everywhere.
C_API = daqp_solver.default_binding() == "c_api"
needs_c_api = pytest.mark.skipif(not C_API, reason="the installed daqp is not the release whose C layout is verified")
HERE = tuple(b for b in daqp_solver.BINDINGS if b == "python" or C_API)

KINDS = ("mixed", "bounds_only", "rows_only", "equality", "infinite_sides", "infeasible")


class BufferProblem:
    """A QP whose arrays are views of one buffer, as the assembly builds them: H (nx, nx), c (nx,),
    G (m, nx), upper and lower (nx + m,) (bounds, then the rows' sides)."""

    def __init__(self, nx: int, m: int, A=None, b=None):
        self.nx, self.m = nx, m
        sizes = (nx * nx, nx, m * nx, nx + m, nx + m)
        self.buffer = np.zeros(sum(sizes))
        ends = np.cumsum(sizes)
        H, c, G, upper, lower = np.split(self.buffer, ends[:-1])
        self.H, self.c, self.G, self.upper, self.lower = H.reshape(nx, nx), c, G.reshape(m, nx), upper, lower
        self.A = np.zeros((0, nx)) if A is None else A
        self.b = np.zeros(0) if b is None else b

    def problem(self) -> QPProblem:
        nx = self.nx
        return QPProblem(H=self.H, c=self.c, G=self.G, h=self.upper[nx:], A=self.A, b=self.b,
                         lb=self.lower[:nx], ub=self.upper[:nx], h_lower=self.lower[nx:], nv=nx,
                         stacked=None if self.A.shape[0] else (self.upper, self.lower, self.G))


def fill(q: BufferProblem, rng, kind: str) -> None:
    """Random values of ``kind`` written into q's arrays in place (feasible around a random x0 unless
    ``kind == "infeasible"``)."""
    nx, m = q.nx, q.m
    M = rng.standard_normal((nx, nx))
    q.H[:] = M @ M.T + 0.1 * np.eye(nx)
    q.c[:] = 3.0 * rng.standard_normal(nx)
    q.G[:] = rng.standard_normal((m, nx))
    x0 = rng.uniform(-0.5, 0.5, nx)
    Gx0 = q.G @ x0
    q.upper[:nx], q.lower[:nx] = x0 + rng.uniform(0.05, 1.0, nx), x0 - rng.uniform(0.05, 1.0, nx)
    q.upper[nx:], q.lower[nx:] = Gx0 + rng.uniform(0.0, 0.5, m), Gx0 - rng.uniform(0.0, 0.5, m)
    if kind == "rows_only":
        q.upper[:nx], q.lower[:nx] = np.inf, -np.inf
    if kind in ("infinite_sides", "mixed"):
        q.upper[rng.random(nx + m) < 0.3] = np.inf
        q.lower[rng.random(nx + m) < 0.3] = -np.inf
    if q.A.shape[0]:
        q.A[:] = rng.standard_normal(q.A.shape)
        q.b[:] = q.A @ x0
    if kind == "infeasible":  # row 1 is row 0 with sides that exclude row 0's
        q.G[1] = q.G[0]
        q.lower[nx] = Gx0[0] + 0.1
        q.upper[nx + 1] = Gx0[0] - 0.1


def random_case(seed: int, kind: str):
    rng = np.random.default_rng(seed)
    nx = int(rng.integers(1, 11))
    m = {"bounds_only": 0, "infeasible": int(rng.integers(2, 51))}.get(kind, int(rng.integers(1, 51)))
    p = int(rng.integers(1, nx + 1)) if kind == "equality" else 0
    q = BufferProblem(nx, m, A=np.zeros((p, nx)), b=np.zeros(p))
    fill(q, rng, kind)
    return q, rng


def assert_same(a, b):
    """Two results equal bit for bit: status, iterations, x and every multiplier."""
    assert (a.found, a.status, a.raw_status, a.iterations) == (b.found, b.status, b.raw_status, b.iterations)
    for name in ("x", "z", "y", "z_box"):
        u, v = getattr(a, name), getattr(b, name)
        assert (u is None) == (v is None), name
        if u is not None:
            np.testing.assert_array_equal(u, v, err_msg=name)


@needs_c_api
def test_the_c_api_is_the_default_on_a_verified_release():
    assert importlib.metadata.version("daqp").startswith("0.11.")
    assert DaqpSolver().binding == "c_api"
    assert DaqpSolver(binding="python").binding == "python"
    with pytest.raises(AttributeError):
        DaqpSolver().binding = "python"


def test_an_unverified_release_falls_back_to_the_python_api(monkeypatch):
    monkeypatch.setattr(importlib.metadata, "version", lambda name: "0.12.0")
    assert daqp_solver._load_c_api() is None
    monkeypatch.setattr(daqp_solver, "_C_API", None)
    assert DaqpSolver().binding == "python"
    with pytest.raises(daqp_solver.SolverError, match="0.12.0"):
        DaqpSolver(binding="c_api")


@needs_c_api
@pytest.mark.parametrize("kind", KINDS)
@pytest.mark.parametrize("seed", range(25))
def test_both_bindings_agree_on_random_problems(seed, kind):
    q, _ = random_case(seed, kind)
    c_api, python = DaqpSolver(), DaqpSolver(binding="python")
    a, b = c_api.solve(q.problem()), python.solve(q.problem())
    assert_same(a, b)
    if kind == "infeasible":  # DAQP may also stop on the two parallel rows' overdetermined active set
        assert not a.found and a.raw_status in ("infeasible", "overdetermined initial active set")
    else:
        assert a.found, a.status
        P = q.problem()
        kkt = P.kkt_residuals(a.x, a.z, a.y, a.z_box)
        assert kkt["primal"] < 1e-6 and kkt["dual"] < 1e-6, kkt


@needs_c_api
@pytest.mark.parametrize("kind", ("mixed", "equality", "rows_only", "bounds_only"))
@pytest.mark.parametrize("seed", range(8))
def test_sequence_of_solves_on_arrays_changed_in_place(seed, kind, monkeypatch):
    """The assembly writes new values into the same arrays before every solve: the cached structs must
    read them (one build for the whole sequence, answers that follow every change)."""
    q, rng = random_case(100 + seed, kind)
    c_api, python = DaqpSolver(), DaqpSolver(binding="python")
    builds = []
    bind = c_api._bind
    monkeypatch.setattr(c_api, "_bind", lambda *arrays: builds.append(1) or bind(*arrays))
    problem = q.problem()  # one problem object, as the assembly's, over the live arrays
    previous = None
    for step in range(12):
        if step % 3:  # small moves
            q.c += 0.05 * rng.standard_normal(q.nx)
            q.upper[q.nx:] += 0.02 * rng.uniform(0.0, 1.0, q.m)
        else:
            fill(q, rng, kind)
        a, b = c_api.solve(problem), python.solve(problem)
        assert_same(a, b)
        assert a.found, a.status
        fresh = DaqpSolver(binding="python").solve(q.problem())  # cold, from the same values
        np.testing.assert_allclose(a.x, fresh.x, rtol=1e-9, atol=1e-9)
        if previous is not None and step % 3 == 0:  # new values everywhere: a stale struct would show
            assert np.max(np.abs(a.x - previous)) > 1e-6
        previous = a.x.copy()
    assert len(builds) == (1 if kind != "equality" else 12)  # equality rows are stacked per call


@needs_c_api
def test_failures_agree_and_leave_nothing_behind():
    """A nonconvex H (DAQP's setup fails: no iteration, x and lam unwritten), NaN in H, crossed
    bounds, then the original values: both bindings give the same results, and nothing of the failures
    stays in the solver."""
    q, _ = random_case(5, "mixed")
    H = q.H.copy()
    c_api, python = DaqpSolver(), DaqpSolver(binding="python")
    problem = q.problem()
    cold = c_api.solve(problem)
    assert_same(cold, python.solve(problem))
    assert cold.found and cold.iterations > 1
    q.H[:] = -np.eye(q.nx)
    failed = c_api.solve(problem)
    assert_same(failed, python.solve(problem))
    assert (failed.status, failed.raw_status, failed.iterations, failed.z) == ("numerical_error", "nonconvex", 0,
                                                                               None)
    q.H[:] = H
    q.H[0, 0] = np.nan
    non_finite = c_api.solve(problem)
    assert_same(non_finite, python.solve(problem))
    assert (non_finite.found, non_finite.status, non_finite.x) == (False, "non_finite", None)
    q.H[:] = H
    upper0, lower0 = q.upper[0], q.lower[0]
    q.lower[0] = q.upper[0] + 1.0  # crossed bounds: DAQP iterates into a working set, then gives up
    infeasible = c_api.solve(problem)
    assert_same(infeasible, python.solve(problem))
    assert (infeasible.status, infeasible.x) == ("infeasible", None) and infeasible.iterations > 0
    q.upper[0], q.lower[0] = upper0, lower0
    again = c_api.solve(problem)
    assert_same(again, python.solve(problem))
    assert_same(again, cold)


@pytest.mark.parametrize("binding", HERE)
def test_a_wrong_shape_is_a_failed_result_not_a_read_out_of_bounds(binding):
    q, _ = random_case(2, "mixed")
    problem = q.problem()
    problem.H = np.eye(q.nx + 1)
    result = DaqpSolver(binding=binding).solve(problem)
    assert (result.found, result.status) == (False, "numerical_error")
    assert "InvalidShapeError" in result.raw_status and f"({q.nx}, {q.nx})" in result.raw_status


@pytest.mark.parametrize("binding", HERE)
def test_a_kept_result_is_unchanged_by_the_next_solve(binding):
    q, rng = random_case(7, "mixed")
    solver = DaqpSolver(binding=binding)
    problem = q.problem()
    first = solver.solve(problem)
    kept = {name: getattr(first, name).copy() for name in ("x", "z", "y", "z_box")}
    fill(q, rng, "mixed")
    second = solver.solve(problem)
    assert first.found and second.found
    assert np.max(np.abs(second.x - kept["x"])) > 1e-6
    for name, value in kept.items():
        np.testing.assert_array_equal(getattr(first, name), value, err_msg=name)


@pytest.mark.parametrize("binding", HERE)
def test_settings_by_name_reach_the_solver(binding):
    q, _ = random_case(3, "mixed")
    cold = DaqpSolver(binding=binding).solve(q.problem())
    assert cold.found and cold.iterations > 1
    limited = DaqpSolver(binding=binding, iter_limit=1).solve(q.problem())
    assert (limited.found, limited.status, limited.x) == (False, "iteration_limit", None)
    relaxed = DaqpSolver(binding=binding, primal_tol=1e-3, iter_limit=cold.iterations + 5).solve(q.problem())
    assert relaxed.found


def test_setting_names_and_values_are_checked_at_construction():
    with pytest.raises(UnknownOptionError, match="iteration_limit.*iter_limit"):
        DaqpSolver(iteration_limit=10)
    for bad in (1.5, 2**40):
        with pytest.raises(InvalidValueError, match="iter_limit must be a 32-bit integer"):
            DaqpSolver(iter_limit=bad)
    with pytest.raises(InvalidValueError, match="primal_tol must be a float"):
        DaqpSolver(primal_tol="tight")
    assert DaqpSolver(iter_limit=np.int64(7), primal_tol=1e-7).settings == {"iter_limit": 7, "primal_tol": 1e-7}
    with pytest.raises(UnknownOptionError, match="DAQP binding 'cython'"):
        DaqpSolver(binding="cython")


@pytest.mark.parametrize("binding", HERE)
def test_non_contiguous_and_float32_inputs(binding):
    """Arrays DAQP cannot read in place are converted, and their values are read again at every
    solve."""
    q, rng = random_case(11, "mixed")
    nx = q.nx
    wide_H = np.zeros((nx, 2 * nx))
    wide_c = np.zeros(2 * nx)
    G_fortran = np.asfortranarray(q.G)
    upper32, lower32 = q.upper.astype(np.float32), q.lower.astype(np.float32)
    odd = QPProblem(H=wide_H[:, ::2], c=wide_c[::2], G=G_fortran, h=upper32[nx:], A=q.A, b=q.b,
                    lb=lower32[:nx], ub=upper32[:nx], h_lower=lower32[nx:], nv=nx,
                    stacked=None if q.A.shape[0] else (upper32, lower32, G_fortran))
    solver = DaqpSolver(binding=binding)
    for _ in range(3):
        wide_H[:, ::2], wide_c[::2], G_fortran[:] = q.H, q.c, q.G
        q.upper[:], q.lower[:] = upper32, lower32  # the float32 values, exactly, in the reference
        result = solver.solve(odd)
        reference = DaqpSolver(binding=binding).solve(q.problem())
        assert result.found
        np.testing.assert_allclose(result.x, reference.x, rtol=1e-10, atol=1e-12)
        fill(q, rng, "mixed")
        upper32[:], lower32[:] = q.upper, q.lower


@needs_c_api
def test_the_closed_loop_gives_the_same_commands_with_both_bindings():
    """The benchmark's scene servoed for 30 steps (q += q_dot dt): the same commands, bit for bit."""
    import qpservo as qs
    from qpservo.bench.step import DT, GAIN, scene, three_limits
    from qpservo.features.projection import transform_points
    from qpservo.spatial import inverse

    robot, camera, q0, cP0, desired = scene(4)
    wP = transform_points(robot.fMc(q0), cP0)
    commands = {}
    for binding in daqp_solver.BINDINGS:
        law = qs.QPLaw(gain=GAIN, dt=DT, limits=three_limits(robot, camera), solver="daqp",
                       solver_options={"binding": binding})
        assert law.solver.binding == binding
        task = qs.VisualTask()
        task.add(qs.ImagePoint.from_points(cP0), desired)
        q, steps = q0.copy(), []
        for _ in range(30):
            task.update(0, qs.ImagePoint.from_points(transform_points(inverse(robot.fMc(q)), wP)))
            step = law.step(task, robot, q)
            steps.append(step.q_dot.copy())
            q = q + DT * step.q_dot
        commands[binding] = np.array(steps)
    np.testing.assert_array_equal(commands["c_api"], commands["python"])
    assert np.linalg.norm(commands["c_api"][-1]) > 0  # the loop moved: the comparison compared something


@pytest.mark.parametrize("binding", HERE)
def test_a_copy_with_new_bounds_or_a_reassigned_bound_is_solved_with_them(binding):
    """``stacked`` (the buffer DAQP reads) holds only while it is made of the problem's own arrays:
    ``dataclasses.replace`` with new bounds, or a bound assigned later, is solved with those."""
    import dataclasses

    q, rng = random_case(5, "mixed")
    fill(q, rng, "mixed")
    problem = q.problem()
    assert problem.stacked is not None
    solver = DaqpSolver(binding=binding)
    assert solver.solve(problem).found
    tight, m = np.full(q.nx, 1e-3), q.G.shape[0]
    free = {"h": np.full(m, np.inf), "h_lower": np.full(m, -np.inf), "A": np.zeros((0, q.nx)), "b": np.zeros(0)}
    copied = dataclasses.replace(problem, lb=-tight, ub=tight, **free)
    for name, value in {"ub": tight.copy(), "lb": -tight, **free}.items():
        setattr(problem, name, value)
    for p in (copied, problem):
        assert p.stacked is None
        result = solver.solve(p)
        assert result.found and np.abs(result.x).max() <= 1e-3 + 1e-9
    assert dataclasses.replace(q.problem(), c=np.ones(q.nx)).stacked is not None  # the cost is not stacked
