"""`qpservo bench scaling --quick` end to end: the output contract, every (points, law) and (robot, law)
row, the fitted growth, the Markdown and the plot. No timing is asserted (benchmarks report)."""

import argparse
import json
import math

import numpy as np
import pytest

from qpservo.bench.scaling import (
    LAWS,
    POINTS,
    ROBOTS,
    SweepFailedError,
    fit_growth,
    main,
    run_sweep,
)


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("scaling") / "scaling.json"
    args = argparse.Namespace(quick=True, trials=20, seed=3, out=str(out), progress=False)
    assert main(args) == 0
    return out, json.loads(out.read_text())


def test_the_json_follows_the_contract(result):
    out, data = result
    assert {"suite", "machine", "date", "seed", "trials", "rows"} <= set(data)
    assert data["suite"] == "scaling" and data["seed"] == 3 and data["trials"] == 20
    assert isinstance(data["date"], str) and data["machine"]["cores"] >= 1 and data["machine"]["packages"]["daqp"]
    assert "NaN" not in out.read_text() and "Infinity" not in out.read_text()
    for r in data["rows"]:
        assert r["axis"] in ("points", "dof") and r["law"] in LAWS
        # the calls asked for: 20 fit in any budget (a budget cuts to no fewer than 20)
        assert isinstance(r["calls"], int) and r["calls"] == data["trials"] == 20
        for key in ("median_us", "p90_us", "p99_us", "max_us", "shifted_geomean_us"):
            assert isinstance(r[key], float) and math.isfinite(r[key]) and r[key] > 0
        assert r["min_us"] <= r["shifted_geomean_us"] <= r["max_us"]
        assert r["status"] == ("ok" if r["law"] == "classic" else "optimal")


def test_every_row_is_there_with_its_visibility_rows(result):
    _, data = result
    rows = {(r["axis"], r["robot"], r["points"], r["law"]): r for r in data["rows"]}
    assert len(rows) == len(data["rows"]) == len(POINTS) * len(LAWS) + 2 * len(ROBOTS)
    for n in POINTS:
        assert rows[("points", "panda", n, "qp")]["visibility_rows"] == 2 * n
        assert rows[("points", "panda", n, "qp")]["qp_rows"] == 2 * n  # the joint limits are bounds
        assert rows[("points", "panda", n, "qp, joint limits")]["qp_rows"] == 0
        assert rows[("points", "panda", n, "classic")]["solver"] is None
    for name, dof in ROBOTS:
        assert rows[("dof", name, 4, "qp")]["dof"] == dof == rows[("dof", name, 4, "qp")]["variables"]


def test_the_growth_is_fitted_and_stated(result):
    out, data = result
    assert set(data["fits"]) == set(LAWS)
    for fit in data["fits"].values():
        assert all(isinstance(fit[k], float) for k in ("exponent", "exponent_from_64", "fixed_us", "per_point_us"))
    md = out.with_suffix(".md").read_text()
    assert "## Image points" in md and "## Joints" in md and "t ~ N^" in md and "us per point" in md
    assert "QP / classic" in md and "the QP step is the" in md
    png = out.with_suffix(".png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_fit_growth_recovers_a_known_law():
    n = np.array(POINTS, dtype=float)
    fit = fit_growth(n, 3.0 * n**0.75)
    assert fit["exponent"] == pytest.approx(0.75) and fit["exponent_from_64"] == pytest.approx(0.75)
    line = fit_growth(n, 40.0 + 0.2 * n)
    assert line["fixed_us"] == pytest.approx(40.0) and line["per_point_us"] == pytest.approx(0.2)
    assert line["exponent"] < 1.0  # a fixed cost flattens the log-log slope


def test_the_crossover_is_said_as_measured():
    from qpservo.bench.scaling import crossover_sentence

    def rows(qp, classic):
        return [{"axis": "points", "law": law, "points": n, "median_us": t}
                for law, times in (("qp", qp), ("classic", classic)) for n, t in zip(POINTS, times)]

    assert crossover_sentence(rows([50, 55, 60, 80, 170], [35, 40, 45, 90, 230])).endswith("from 256 points on.")
    assert crossover_sentence(rows([50] * 5, [40] * 5)) == "the QP step is the dearer at every count."
    assert crossover_sentence(rows([30, 50, 50, 50, 50], [40] * 5)) == "the QP step is the cheaper at 4 points."


def test_a_failed_sweep_says_why(monkeypatch):
    """The sweep's process fails: the error is a QpServoError (the CLI prints it without a traceback)
    quoting the end of the child's standard error, not a bare CalledProcessError."""
    from qpservo.bench import scaling
    from qpservo.errors import QpServoError

    with pytest.raises(SweepFailedError, match="KeyError: 'no such sweep'") as exc:
        run_sweep("no such sweep", 5, 0.1)
    assert isinstance(exc.value, QpServoError) and "exit status 1" in str(exc.value)
    real = scaling.subprocess.run

    def run(cmd, **kwargs):  # the child's code replaced by one that prints no rows
        return real([cmd[0], "-c", "import sys; print('half a line', file=sys.stderr)"], **kwargs)

    monkeypatch.setattr(scaling.subprocess, "run", run)
    with pytest.raises(SweepFailedError, match="(?s)printed no rows.*half a line"):
        run_sweep("points", 5, 0.1)
