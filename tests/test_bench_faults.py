"""`qpservo bench faults --quick` end to end: every (scenario, fault, law) has a row, a fault that does
not apply is reported as such with no trials (never run as nominal), the JSON contract."""

import json

import pytest
from test_bench_montecarlo import check_contract

from qpservo.bench import faults
from qpservo.cli import build_parser
from qpservo.sim.scenarios import scenario


@pytest.fixture(scope="module")
def quick(tmp_path_factory):
    out = tmp_path_factory.mktemp("faults") / "faults.json"
    args = build_parser().parse_args(["bench", "faults", "--quick", "--workers", "1", "--out", str(out)])
    assert args.func(args) == 0
    return out, json.loads(out.read_text())


def test_every_scenario_fault_and_law_has_a_row(quick):
    out, data = quick
    check_contract(data, "faults", 1)
    keys = [(r["scenario"], r["fault"], r["law"]) for r in data["rows"]]
    assert keys == [(s, f, law) for s in faults.SCENARIOS for f in faults.FAULTS for law in faults.LAWS
                    if law != "qp+bounds" or f in faults.MATCHING]
    assert len(faults.FAULTS) == 14
    md = out.with_suffix(".md").read_text()
    assert "Not applicable today" in md and out.with_suffix(".png").read_bytes()[:4] == b"\x89PNG"


def test_a_fault_that_does_not_apply_is_reported_not_run(quick):
    rows = {(r["scenario"], r["fault"], r["law"]): r for r in quick[1]["rows"]}
    for (name, fault, law), r in rows.items():
        reason = faults.not_applicable(scenario(name) if name != "panda_random_points" else
                                       faults.Starts(name)(0), fault, "qp" if law == "qp+bounds" else law)
        assert r["applies"] == (reason is None) and r["note"] == reason
        assert (r["trials"] == 0) == (reason is not None)
    r = rows[("eye_to_hand", "unexpected target motion", "qp")]
    assert not r["applies"] and "eye-to-hand" in r["note"] and r["converged"] == 0
    assert r["final_error_px_median"] is None
    # what applies today: the depth reaches PBVS only through the QP's field-of-view rows
    assert rows[("panda_pbvs", "depth +50 %", "qp")]["applies"]
    assert not rows[("panda_pbvs", "depth +50 %", "classic")]["applies"]
    assert rows[("eye_to_hand", "hand-eye 5 deg / 2 cm", "classic")]["trials"] == 1
    assert rows[("panda_random_points", "latency 3 frames", "classic")]["trials"] == 1


def test_a_fault_changes_the_trial_it_applies_to():
    """The fault's changes reach the trial's configuration (the table is not decoration)."""
    _, planned = faults.plan(1, 0, quick=True)
    by_fault = {key["fault"]: config for key, config, _ in planned
                if key["scenario"] == "panda_random_points" and key["law"] == "qp"}
    assert by_fault["none"].sensor == faults.Starts("panda_random_points")(0).sensor
    assert by_fault["latency 3 frames"].sensor.latency_frames == 3
    assert by_fault["depth Z* for Z"].sensor.depth == "desired"
    assert by_fault["unexpected target motion"].target.motion is not None
    # qp+bounds: the same fault, and the law told its bound
    stated = {key["fault"]: config for key, config, _ in planned
              if key["scenario"] == "panda_random_points" and key["law"] == "qp+bounds"}
    assert set(stated) == set(faults.MATCHING)
    assert stated["depth -50 %"].sensor.depth_scale == 0.5
    assert stated["depth -50 %"].controller.uncertainty.depth == 0.5
    assert stated["latency 3 frames"].controller.compensate_latency
    assert by_fault["latency 3 frames"].controller.compensate_latency is False
    with pytest.raises(Exception, match="cosmic rays"):
        faults.not_applicable(by_fault["none"], "cosmic rays", "qp")
