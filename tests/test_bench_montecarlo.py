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
    keys = [(r["law"], r["mode"], r["integration"]) for r in data["rows"]]
    assert sorted(keys) == sorted((law, mode, integration) for law in montecarlo.LAWS
                                  for mode, integration in montecarlo.CONDITIONS)
    assert all(r["scenario"] == "panda_random_points" and r["trials"] == 1 for r in data["rows"])
    steps = {(r["mode"]): r["steps"] for r in data["rows"]}
    assert steps == {"geometric": montecarlo.QUICK_STEPS, "image": montecarlo.QUICK_IMAGE_STEPS}
    md = out.with_suffix(".md").read_text()
    assert md.count("| panda_random_points |") == len(data["rows"]) and "redundancy" in md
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
