"""`qpservo bench` runs end to end and reports every solver beside the classic law (no timing asserted)."""

import argparse
import json

import qpservo as qs
from qpservo.bench import main


def test_bench_writes_a_row_per_solver(tmp_path):
    assert main(argparse.Namespace(repeats=5, out=str(tmp_path))) == 0
    report = json.loads((tmp_path / "step.json").read_text())
    cases = {(r["case"], r["solver"]) for r in report["results"]}
    assert ("classic law step", "-") in cases
    assert ("QPLaw.step, fast path", "daqp (direct)") in cases
    for name in qs.available_solvers():
        assert ("QPLaw.step, generic", name) in cases
        assert ("solve only, qpsolvers.solve_qp", name) in cases
    generic = [r for r in report["results"] if r["case"] == "QPLaw.step, generic"]
    assert all(r["status"] == "optimal" and r["max_diff_vs_fast"] < 1e-5 for r in generic)
    assert report["machine"]["cores"] >= 1 and report["machine"]["packages"]["numpy"]
    assert "| case |" in (tmp_path / "step.md").read_text()
