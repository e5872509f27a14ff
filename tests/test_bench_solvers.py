"""`qpservo bench solvers --quick` end to end: the output contract, every installed solver on every
scenario and path, the replay of the identical problems, the export as qpsolvers Problem files.
No timing is asserted (benchmarks report; machines differ)."""

import argparse
import json
import math

import numpy as np
import pytest
import qpsolvers

import qpservo as qs
from qpservo.bench import solvers as bench
from qpservo.laws.qp import QPLaw

CLOSED = ("adapter", "qpsolvers")


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    root = tmp_path_factory.mktemp("solvers")
    out = root / "solvers.json"
    args = argparse.Namespace(quick=True, trials=None, seed=1, out=str(out), progress=False,
                              export=str(root / "export"), export_every=10)
    assert bench.main(args) == 0
    return root, json.loads(out.read_text())


def _rows(data):
    return {(r["scenario"], r["solver"], r["path"], r["replay_via"]): r for r in data["rows"]}


def test_the_json_follows_the_contract(result):
    root, data = result
    assert {"suite", "machine", "date", "seed", "trials", "rows"} <= set(data)
    assert data["suite"] == "solvers" and data["seed"] == 1 and data["trials"] == 1
    assert isinstance(data["date"], str) and data["machine"]["packages"]["qpsolvers"]
    text = (root / "solvers.json").read_text()
    assert "NaN" not in text and "Infinity" not in text
    for r in data["rows"]:
        assert isinstance(r["solver"], str) and r["path"] in ("adapter", "qpsolvers", "replay")
        assert isinstance(r["calls"], int) and r["calls"] >= 1
        for key in ("success_rate", "over_time_limit"):
            assert isinstance(r[key], float) and 0.0 <= r[key] <= 1.0
        for key in ("solve_us_median", "solve_us_p90", "solve_us_p99", "solve_us_max", "solve_us_shifted_geomean"):
            assert isinstance(r[key], float) and math.isfinite(r[key]) and r[key] > 0
        assert r["solve_us_median"] <= r["solve_us_p99"] <= r["solve_us_max"]
        assert (r["step_us_median"] is None) == (r["path"] == "replay")
        assert r["max_violation"] is None or r["max_violation"] >= 0.0
        assert sum(r["statuses"].values()) == r["calls"]


def test_every_installed_solver_on_every_scenario_and_path(result):
    _, data = result
    rows = _rows(data)
    assert data["solvers"] == list(qs.available_solvers())
    for name in qs.available_solvers():
        for sc in (*bench.SCENARIOS, bench.POOLED):
            for path in CLOSED:
                assert (sc, name, path, None) in rows
            for via in ("adapter", "qpsolvers"):
                assert (sc, name, "replay", via) in rows
        for path in CLOSED:
            assert (bench.ONE_STEP, name, path, None) in rows
    assert len(rows) == len(data["rows"])
    for sc in bench.SCENARIOS:  # closed loops: the quick run's steps, then the metrics of each run
        r = rows[(sc, "daqp", "adapter", None)]
        assert r["calls"] == bench.QUICK_STEPS and isinstance(r["converged"], bool)
        assert r["final_error_px"] >= 0 and r["fov_violation_steps"] >= 0 and r["joint_violation_steps"] >= 0
        assert data["replayed_problems"][sc] == bench.QUICK_STEPS
    pooled = rows[(bench.POOLED, "daqp", "replay", "adapter")]
    assert pooled["calls"] == sum(data["replayed_problems"].values())


def test_the_replayed_problems_are_solved_alike(result):
    """Strictly convex, feasible QPs: the reference solves them all, and every solution another solver
    finds has the reference's optimal cost (x itself may wander along a direction whose only curvature is
    the damping, as OSQP's does on PBVS). A solver may miss a few (ProxQP through qpsolvers stops at its
    iteration limit, 3000, on 5 of the 15 PBVS problems at 1e-11; HiGHS returns feasible points 5-7 above the optimal
    cost on 9 of panda_ibvs's 200, counted as failures): the rate says so, and most are found."""
    _, data = result
    rows = _rows(data)
    for via in ("adapter", "qpsolvers"):
        assert rows[(bench.POOLED, bench.REFERENCE, "replay", via)]["success_rate"] == 1.0
    for r in data["rows"]:
        if r["path"] == "replay":
            where = (r["scenario"], r["solver"], r["replay_via"], r["statuses"])
            assert r["success_rate"] >= 0.5, where
            if r["solver"] != "highs":  # HiGHS calls some feasible, far from optimal points solutions
                assert abs(r["max_objective_gap"]) < 1e-7, where
            found = sum(n for status, n in r["statuses"].items() if status == "optimal")
            assert found >= r["success_rate"] * r["calls"] - 1e-9  # a success is a found solution
    ref = rows[(bench.POOLED, bench.REFERENCE, "replay", "adapter")]
    assert ref["max_diff_vs_reference"] == 0.0 == ref["max_objective_gap"]  # the same solver, same problems


def test_the_exported_problems_load_and_solve_to_the_recorded_command(result):
    """Every exported file is the reference run's problem of its step: solved (DAQP through qpsolvers),
    it gives the command the reference recorded at that step (the loop rerun: it is deterministic)."""
    root, data = result
    files = sorted((root / "export").glob("*.npz"))
    per_scenario = math.ceil(bench.QUICK_STEPS / 10)
    assert data["exported"] == len(files) == per_scenario * len(bench.SCENARIOS)
    assert {f.name.rsplit("_", 1)[0] for f in files} == set(bench.SCENARIOS)
    for sc in bench.SCENARIOS:
        rec = bench.Recorded(sc, 0.0)
        bench.closed_loop(sc, bench.REFERENCE, bench.QUICK_STEPS, data["seed"], rec)
        for k in range(0, bench.QUICK_STEPS, 10):
            problem = qpsolvers.Problem.load(str(root / "export" / f"{sc}_{k:04d}.npz"))
            x = qpsolvers.solve_problem(problem, solver="daqp").x
            assert x is not None and rec.x[k] is not None, (sc, k)
            np.testing.assert_allclose(x, rec.x[k], rtol=0, atol=1e-9, err_msg=f"{sc} step {k}")
            assert rec.problems[k].primal_residual(x) < 1e-9


def test_the_committed_qpbenchmark_problems_are_the_ones_exported_now(result):
    """benchmarks/qpbenchmark/data holds what `qpservo bench solvers --export ... --export-every 10`
    writes with the code of today: its files of steps 0 and 10 equal the quick run's (a quick loop's
    first 15 steps are the full loop's). Failing here: the loops' problems changed; re-export the test
    set (benchmarks/qpbenchmark/README.md) and rerun qpbenchmark on it."""
    from pathlib import Path

    root, _ = result
    committed = Path(__file__).resolve().parents[1] / "benchmarks" / "qpbenchmark" / "data"
    assert len(list(committed.glob("*.npz"))) == 120
    for path in sorted((root / "export").glob("*.npz")):
        now, then = np.load(path), np.load(committed / path.name)
        for key in ("P", "q", "G", "h", "lb", "ub"):
            np.testing.assert_allclose(then[key], now[key], rtol=1e-9, atol=1e-9,
                                       err_msg=f"{path.name} {key}: re-export benchmarks/qpbenchmark/data")


def test_the_report_files(result):
    root, _ = result
    md = (root / "solvers.md").read_text()
    assert f"## {bench.POOLED}" in md and "## panda_ibvs" in md and f"## {bench.ONE_STEP}" in md
    assert "replay via qpsolvers" in md
    png = (root / "solvers.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_to_qpsolvers_is_the_same_problem():
    from qpservo.bench.step import qp_law, scene

    robot, camera, q, cP, desired = scene(4, "panda")
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    step = qp_law(robot, camera).step(task, robot, q)
    converted = bench.to_qpsolvers(step.problem)
    x = qpsolvers.solve_problem(converted, solver="quadprog").x
    np.testing.assert_allclose(x, step.x, atol=1e-8)
    assert step.problem.primal_residual(x) < 1e-9


def test_observed_steps_sees_each_step_and_restores_the_law():
    from qpservo.bench.step import qp_law, scene

    original = QPLaw.step
    robot, camera, q, cP, desired = scene(4, "panda")
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    law = qp_law(robot, camera)
    with pytest.raises(RuntimeError), bench.observed_steps() as seen:
        first = law.step(task, robot, q)
        law.step(task, robot, q)
        raise RuntimeError("the block fails")
    assert QPLaw.step is original and len(seen) == 2 and seen[0] is first
    law.step(task, robot, q)
    assert len(seen) == 2  # no longer observed


def test_the_qpbenchmark_test_set_reads_the_exported_problems(tmp_path):
    """benchmarks/qpbenchmark/qpservo_replay.py: a qpbenchmark TestSet over the committed problem files,
    run by qpbenchmark itself for one solver and settings group."""
    import importlib.util
    from pathlib import Path

    import qpbenchmark  # the test extra installs it
    path = Path(__file__).resolve().parents[1] / "benchmarks" / "qpbenchmark" / "qpservo_replay.py"
    spec = importlib.util.spec_from_file_location("qpservo_replay", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    test_set = module.QpservoReplay()
    files = sorted(module.DATA.glob("*.npz"))
    assert test_set.count_problems() == len(files) >= 4 * 10
    assert {p.name.rsplit("_", 1)[0] for p in test_set} == set(bench.SCENARIOS)
    assert test_set.tolerances["default"].runtime == module.TIME_LIMIT
    results = qpbenchmark.Results(str(tmp_path / "results.csv"), test_set)
    qpbenchmark.run(test_set, results, only_solver="daqp", only_settings="high_accuracy")
    df = results.df
    assert len(df) == len(files) and df["found"].all()
    assert (df["primal_residual"] < 1e-9).all() and (df["dual_residual"] < 1e-9).all()


def test_a_failed_hard_solve_is_no_success():
    """A step whose hard problem the solver did not solve (then relaxed or stopped) counts as a failure."""
    from types import SimpleNamespace

    from qpservo.qp.solvers import SolverResult

    ok, failed = SolverResult(np.zeros(2), True), SolverResult(None, False, "infeasible")
    assert bench.hard_solved(SimpleNamespace(results=(("hard", ok),), x=np.zeros(2)))
    assert not bench.hard_solved(SimpleNamespace(results=(("hard", failed), ("relaxed", ok)), x=np.zeros(2)))
    assert not bench.hard_solved(SimpleNamespace(results=(("hard", failed),), x=None))


def _samples(limit_us, solve_us, success, fov=0, joint=0):
    from types import SimpleNamespace

    n = len(solve_us)
    metrics = SimpleNamespace(final_error_px=1.0, converged=True, converged_at=1.0, fov_violations=fov,
                              joint_violations=joint, worst_fov_margin_px=1.0, worst_joint_margin_rad=0.1,
                              lost_steps=0, statuses={"optimal": n}, steps=n)
    return bench.Samples(solve_us=list(solve_us), success=list(success), violation=[0.0] * n, late=[False] * n,
                         limit_us=[limit_us] * n, metrics=[metrics])


def test_a_pooled_row_counts_each_failure_at_its_own_time_limit():
    """Pooling scenarios of 25 Hz and 100 Hz: a failure counts at its own scenario's period, so the pooled
    shifted geometric mean is the scenario rows' pooled (the calls-weighted mean of log(g + shift))."""
    a = _samples(40_000.0, [10.0, 12.0, 11.0, 9.0], [True, False, True, True])
    b = _samples(10_000.0, [20.0, 25.0, 30.0], [False, True, True])
    rows = [bench.summarize(sc, "daqp", "adapter", s, 1) for sc, s in (("a", a), ("b", b))]
    pooled = bench.Samples()
    pooled.extend(a)
    pooled.extend(b)
    row = bench.summarize(bench.POOLED, "daqp", "adapter", pooled, 1)
    shift = bench.SHIFT_US
    expect = math.exp(sum(r["calls"] * math.log(r["solve_us_shifted_geomean"] + shift) for r in rows)
                      / sum(r["calls"] for r in rows)) - shift
    assert row["solve_us_shifted_geomean"] == pytest.approx(expect, rel=1e-12)
    assert row["time_limits_us"] == [10_000.0, 40_000.0] and row["time_limit_us"] is None
    assert rows[0]["time_limits_us"] == [40_000.0] and rows[0]["time_limit_us"] == 40_000.0


def test_a_failure_slower_than_its_time_limit_counts_at_its_own_time():
    """The solvers are given no time limit: a failure after 150 ms at a 20 ms period counts 150 ms (it
    counted 20 ms, which ranked a solver failing half its solves slowly above one solving them all)."""
    shift = bench.SHIFT_US
    slow = bench.summarize("a", "x", "adapter", _samples(20_000.0, [150_000.0, 10.0], [False, True]), 1)
    assert slow["solve_us_shifted_geomean"] == pytest.approx(
        math.exp((math.log(150_000.0 + shift) + math.log(10.0 + shift)) / 2) - shift, rel=1e-12)
    fast = bench.summarize("a", "x", "adapter", _samples(20_000.0, [5.0, 10.0], [False, True]), 1)
    assert fast["solve_us_shifted_geomean"] == pytest.approx(
        math.exp((math.log(20_000.0 + shift) + math.log(10.0 + shift)) / 2) - shift, rel=1e-12)
    every = bench.summarize("a", "y", "adapter", _samples(20_000.0, [25_000.0, 10.0], [True, True]), 1)
    assert every["solve_us_shifted_geomean"] < slow["solve_us_shifted_geomean"]


def test_violation_steps_are_summed_over_the_runs():
    """fov_violation_steps / joint_violation_steps sum the runs (and the scenarios of a pooled row), as
    montecarlo and faults sum them."""
    from qpservo.bench import montecarlo

    a, b = _samples(40_000.0, [1.0], [True], fov=3, joint=1), _samples(40_000.0, [1.0], [True], fov=5, joint=0)
    pooled = bench.Samples()
    pooled.extend(a)
    pooled.extend(b)
    row = bench.summarize(bench.POOLED, "daqp", "adapter", pooled, 1)
    assert row["fov_violation_steps"] == 8 and row["joint_violation_steps"] == 1
    assert montecarlo.summarize(pooled.metrics)["fov_violation_steps"] == row["fov_violation_steps"]


def test_a_re_export_replaces_the_earlier_files_of_its_scenarios(tmp_path):
    sc = bench.SCENARIOS[0]
    rec = bench.Recorded(sc, 0.0)
    bench.closed_loop(sc, bench.REFERENCE, 4, 0, rec)
    other = tmp_path / "mine.npz"
    other.write_bytes(b"not an export")
    assert len(bench.export([rec], tmp_path, every=1)) == 4
    again = bench.export([rec], tmp_path, every=3)
    assert sorted(p.name for p in tmp_path.glob(f"{sc}_*.npz")) == [f"{sc}_0000.npz", f"{sc}_0003.npz"]
    assert sorted(again) == sorted(tmp_path.glob(f"{sc}_*.npz")) and other.exists()


def test_export_every_without_a_folder_is_refused_before_the_run(tmp_path):
    from qpservo.errors import InvalidValueError

    args = argparse.Namespace(quick=True, trials=None, seed=0, out=str(tmp_path / "s.json"), progress=False,
                              export=None, export_every=3)
    with pytest.raises(InvalidValueError, match="--export-every 3 needs --export DIR"):
        bench.main(args)
    assert not (tmp_path / "s.json").exists()
