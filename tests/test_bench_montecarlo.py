"""`qpservo bench montecarlo --quick` end to end: the JSON output contract, the Markdown and the PNG,
the sampler's starts. No timing is asserted (benchmarks report)."""

import json
import math

import numpy as np
import pytest

from qpservo.bench import montecarlo
from qpservo.cli import build_parser

ROW_KEYS = {"scenario": str, "law": str, "mode": str, "integration": str, "trials": int, "converged": int,
            "fov_violation_steps": int, "joint_violation_steps": int}
NULLABLE = ("final_error_px_median", "time_to_converge_s_median", "worst_fov_margin_px", "worst_joint_margin_rad")


def check_contract(data: dict, suite: str, trials: int) -> None:
    """The keys and types every suite's JSON holds (null, never NaN), the counts consistent."""
    assert data["suite"] == suite and data["seed"] == 0 and data["trials"] == trials
    m = data["machine"]
    for key in ("cpu", "cores", "python", "versions"):
        assert key in m
    for package in ("numpy", "qpsolvers", "daqp", "osqp", "proxsuite", "mujoco", "pin"):
        assert isinstance(m["versions"][package], str), package
    assert isinstance(data["date"], str) and data["rows"]
    for r in data["rows"]:
        for key, kind in ROW_KEYS.items():
            assert isinstance(r[key], kind), (key, r)
        for key in NULLABLE:
            assert r[key] is None or (isinstance(r[key], float) and math.isfinite(r[key])), (key, r)
        assert 0 <= r["converged"] <= r["trials"]
        assert r["fov_violation_steps"] >= 0 and r["joint_violation_steps"] >= 0
        assert (r["time_to_converge_s_median"] is None) == (r["converged"] == 0)
        assert r["integration"] in ("physics", "kinematic") and r["mode"] in ("geometric", "image")


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("montecarlo") / "mc.json"
    args = build_parser().parse_args(["bench", "montecarlo", "--quick", "--trials", "1", "--workers", "1",
                                      "--out", str(out)])
    assert args.func(args) == 0
    text = out.read_text()
    return out, text, json.loads(text)


def test_quick_run_follows_the_output_contract(quick):
    out, text, data = quick
    assert "NaN" not in text and "Infinity" not in text
    check_contract(data, "montecarlo", 1)
    scenarios = ("panda_random_points", "ur5e_random_disc")  # --quick runs both robots
    keys = [(r["scenario"], r["law"], r["mode"], r["integration"]) for r in data["rows"]]
    assert sorted(keys) == sorted((sc, law, mode, integration) for sc in scenarios for law in montecarlo.LAWS
                                  for mode, integration in montecarlo.CONDITIONS)
    assert {r["scenario"] for r in data["rows"]} == set(scenarios)
    assert {r["robot"] for r in data["rows"]} == set(montecarlo.ROBOTS)
    assert all(r["trials"] == 1 for r in data["rows"])
    steps = {(r["scenario"], r["mode"]): r["steps"] for r in data["rows"]}
    assert steps == {(sc, mode): montecarlo.QUICK_IMAGE_STEPS if mode == "image" else montecarlo.QUICK_STEPS
                     for sc in scenarios for mode in ("geometric", "image")}
    md = out.with_suffix(".md").read_text()
    assert sum(md.count(f"| {sc} |") for sc in scenarios) == len(data["rows"]) and "redundancy" in md
    assert out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_the_qp_law_holds_its_hard_limits_in_the_quick_rows(quick):
    for r in quick[2]["rows"]:
        if r["law"] == "qp":
            assert r["fov_violation_steps"] == 0 and r["joint_violation_steps"] == 0, r


def test_sampler_is_deterministic_and_starts_in_view():
    sampler = montecarlo.Sampler("panda")
    a, b, c = sampler(7), sampler(7), sampler(8)
    assert a.q_start == b.q_start and a.target.cdMo == b.target.cdMo
    assert a.q_start != c.q_start
    robot = sampler.robot
    for sc in (a, c):
        q0 = robot.q_home + np.asarray(sc.q_start)
        qd = robot.q_home + np.asarray(sc.target.q_desired)
        assert sampler.visible(q0, qd, np.asarray(sc.target.cdMo))
        assert np.all(q0 > robot.q_min) and np.all(q0 < robot.q_max)
    with pytest.raises(Exception, match="nao"):
        montecarlo.base_scenario("nao")


def _metrics(final, converged=False, fov=0):
    from types import SimpleNamespace

    return SimpleNamespace(converged=converged, converged_at=1.0 if converged else None, final_error_px=final,
                           fov_violations=fov, joint_violations=0, worst_fov_margin_px=5.0,
                           worst_joint_margin_rad=0.1, lost_steps=0, statuses={"optimal": 10}, steps=10)


def test_a_trial_ending_with_an_infinite_error_counts_in_the_median():
    """A trial whose last error is infinite (a point behind the camera at the end) is not dropped: with
    two of three, the median is infinite (null in the JSON), and the row counts them."""
    from qpservo.bench.common import finite_or_none

    inf, nan = math.inf, math.nan
    row = montecarlo.summarize([_metrics(0.5, converged=True), _metrics(inf), _metrics(inf)])
    assert row["final_error_px_median"] == inf and row["final_error_px_infinite"] == 2
    assert finite_or_none(row)["final_error_px_median"] is None
    row = montecarlo.summarize([_metrics(0.5), _metrics(0.7), _metrics(inf)])
    assert row["final_error_px_median"] == 0.7 and row["final_error_px_infinite"] == 1
    row = montecarlo.summarize([_metrics(0.5), _metrics(nan), _metrics(None)])  # no final error: dropped
    assert row["final_error_px_median"] == 0.5 and row["final_error_px_infinite"] == 0 and row["trials"] == 3
    empty = montecarlo.summarize([])
    assert empty["final_error_px_median"] is None and empty["final_error_px_infinite"] == 0


def test_an_unreachable_scheduler_is_an_error_that_names_it(capsys, tmp_path):
    """--scheduler at an address where no scheduler listens: a one-line error naming the address, after
    dask's connect timeout (1 s here), not a traceback."""
    pytest.importorskip("distributed")
    import dask

    from qpservo.cli import main
    from qpservo.sim.sweep import ClusterUnavailableError, run_trials

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(ClusterUnavailableError, match="tcp://127.0.0.1:1"):
            run_trials([(None, 0), (None, 1)], fn=max, scheduler="tcp://127.0.0.1:1", progress=False)
        with pytest.raises(SystemExit) as exc:
            main(["bench", "montecarlo", "--quick", "--trials", "1", "--scheduler", "tcp://127.0.0.1:1", "--out",
                  str(tmp_path / "x.json")])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "qpservo: error: cannot reach the Dask scheduler at 'tcp://127.0.0.1:1'" in err
    assert "Traceback" not in err
