"""`qpservo bench step --quick` runs end to end: every row, the in-loop probes, the output contract.
No timing is asserted (benchmarks report; machines differ)."""

import argparse
import json

import pytest

from qpservo.bench.step import REPLAYS, main


@pytest.fixture(scope="module")
def report(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    assert main(argparse.Namespace(repeats=2000, out=str(out / "step.json"), quick=True, progress=False)) == 0
    return out, json.loads((out / "step.json").read_text())


def _cases(report):
    return {(r["case"], r["solver"], r["points"]): r for r in report["rows"]}


def test_every_row_is_there(report):
    _, rep = report
    cases = _cases(rep)
    expected = [("classic law step", "-", 4), ("QP step, 4 points, 3 limits", "daqp", 4),
                ("QP step, 4 points, 4 limits + posture", "daqp", 4), ("QP step, 1024 points, 3 limits", "daqp", 1024),
                ("QP step, 4 points, 3 limits, camera Jacobian given", "daqp", 4), ("feature update only", "-", 4)]
    loop = ["in-loop: recorded solve + build", "micro: recorded solve + build",
            "in-loop: controller call, first after physics", "in-loop: controller call, again at once",
            "in-loop: recorded, image mode", "in-loop, image mode: controller call, first after render",
            "in-loop, image mode: controller call, again at once", "in-loop: recorded, fresh process",
            "in-loop: recorded, fresh process, OPENBLAS_NUM_THREADS=1"]
    loop += [f"replay: loop states, {label}" + ("" if key == "replay" else " between calls")
             for label, key in REPLAYS.items()]
    expected += [(c, "daqp", 4) for c in loop]
    missing = [e for e in expected if e not in cases]
    assert not missing
    for r in rep["rows"]:
        assert r["median_us"] > 0 and r["min_us"] <= r["shifted_geomean_us"] <= r["max_us"], r["case"]
    extra, qp = cases[("QP step, 4 points, 4 limits + posture", "daqp", 4)], cases[("QP step, 4 points, 3 limits", "daqp", 4)]
    assert extra["ratio_to_3_limits"] == pytest.approx(extra["median_us"] / qp["median_us"], rel=1e-12)
    # the given Jacobian is the one the law computes: the same command
    assert cases[("QP step, 4 points, 3 limits, camera Jacobian given", "daqp", 4)]["max_diff_vs_daqp"] == 0.0


def test_every_row_has_the_calls_it_was_asked_for(report):
    """The counts are the contract: the step rows the timed calls asked (--quick: 50), the loop rows its
    steps times its runs, the replays its states times its cycles."""
    _, rep = report
    loop, repeats = rep["problem"]["loop"], rep["repeats"]
    assert repeats == 50 and rep["trials"] is None and rep["seed"] == 0
    steps, runs = loop["steps"], loop["runs"]
    expected = {"micro: recorded solve + build": (repeats // runs) * runs,
                "in-loop: recorded solve + build": steps * runs,
                "in-loop: controller call, first after physics": steps,
                "in-loop: controller call, again at once": steps,
                "in-loop: recorded, image mode": loop["image_steps"],
                "in-loop, image mode: controller call, first after render": loop["image_steps"],
                "in-loop, image mode: controller call, again at once": loop["image_steps"],
                "in-loop: recorded, fresh process": steps * runs,
                "in-loop: recorded, fresh process, OPENBLAS_NUM_THREADS=1": steps * runs}
    expected.update({f"replay: loop states, {label}" + ("" if key == "replay" else " between calls"):
                     steps * loop["replay_cycles"] for label, key in REPLAYS.items()})
    for r in rep["rows"]:
        want = repeats if r["section"] == "step" else expected[r["case"]]
        assert r["calls"] == want, (r["case"], r["calls"], want)


def test_qp_rows_are_optimal(report):
    _, rep = report
    qp_rows = [r for r in rep["rows"] if "status" in r]
    assert len(qp_rows) > 15
    assert all(r["status"] == "optimal" for r in qp_rows), [(r["case"], r["status"]) for r in qp_rows]
    assert {r["section"] for r in rep["rows"]} == {"step", "in-loop"}  # scaling and solvers: own suites


def test_report_files_and_machine(report):
    out, rep = report
    assert rep["suite"] == "step" and rep["date"] == rep["machine"]["date"] and "seed" in rep
    m = rep["machine"]
    assert m["cores"] >= 1 and m["cpu"] and m["date"] and m["packages"]["numpy"] and m["packages"]["daqp"]
    assert rep["quick"] is True and rep["problem"]["loop"]["scenario"] == "panda_ibvs"
    md = (out / "step.md").read_text()
    assert "| case |" in md and "## Step" in md and "## In the loop" in md


def test_visp_row_and_targets_or_the_reason(report):
    """With ViSP installed, its C++ step is a row and step.md states every target as a multiple of it;
    without it (CI), the report and step.md say what is missing."""
    from qpservo.bench.step import TARGETS, VISP_CASE
    from qpservo.bench.visp import visp_unavailable_reason

    out, rep = report
    md = (out / "step.md").read_text()
    visp = [r for r in rep["rows"] if r["case"] == VISP_CASE]
    reason = visp_unavailable_reason()
    if reason is None:
        assert len(visp) == 1 and visp[0]["median_us"] > 0 and visp[0]["max_diff_vs_classic"] < 1e-9
        assert rep["visp_unavailable"] is None and "## Targets" in md
        assert all(f"| {case} |" in md.split("## Targets")[1] for case in TARGETS)
        grid = next(r for r in rep["rows"] if r["case"] == "QP step, 1024 points, 3 limits")
        assert grid["visp_median_us"] > 0  # the ViSP rounds alternated with the 1024-point step
    else:
        assert not visp and rep["visp_unavailable"] == reason and reason in md


def test_the_seed_reaches_the_replays_and_trials_are_refused(tmp_path, monkeypatch):
    """--seed orders the replays' kinds (probe_loop's one random draw): the seed the JSON records is
    the one used; --trials, which the suite has none of, is refused with a pointer to --repeats."""
    import qpservo.bench.step as step
    from qpservo.errors import InvalidValueError

    seeds = []
    real = step.probe_loop

    def spy(steps, cycles, mode="geometric", seed=0):
        seeds.append(seed)
        return real(5, min(cycles, 1), mode, seed)

    monkeypatch.setattr(step, "probe_loop", spy)
    monkeypatch.setattr(step.Suite, "plan", lambda self: [("probes", self.rows_probe)])
    out = tmp_path / "step.json"
    assert main(argparse.Namespace(quick=True, seed=5, out=str(out), progress=False)) == 0
    assert seeds == [5] and json.loads(out.read_text())["seed"] == 5
    with pytest.raises(InvalidValueError, match="--repeats"):
        main(argparse.Namespace(quick=True, seed=0, trials=7, out=str(out), progress=False))
    with pytest.raises(InvalidValueError, match="--seed"):
        main(argparse.Namespace(quick=True, seed=-1, out=str(out), progress=False))


@pytest.mark.parametrize("argv, flag, owners", [
    (["step", "--export", "x"], "--export", "solvers"),
    (["faults", "--export-every", "3"], "--export-every", "solvers"),
    (["peers", "--repeats", "3"], "--repeats", "step"),
    (["scaling", "--workers", "2"], "--workers", "montecarlo and faults"),
    (["solvers", "--scheduler", "tcp://127.0.0.1:1"], "--scheduler", "montecarlo and faults"),
])
def test_an_option_another_suite_reads_is_refused_before_the_run(argv, flag, owners, tmp_path, capsys):
    """Each suite read only its own options: the others ran as if they were unset."""
    from qpservo.cli import main as cli

    with pytest.raises(SystemExit) as exit_:
        cli(["bench", *argv, "--out", str(tmp_path / "x.json")])
    assert exit_.value.code != 0
    err = capsys.readouterr().err
    assert f"takes no {flag}" in err and f"option of {owners} only" in err
    assert not list(tmp_path.iterdir())  # nothing run, nothing written
