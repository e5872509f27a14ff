"""`qpservo bench peers --quick` end to end: the output contract, both pairs, the peers' agreement
with qpservo, and a peer that is not installed reported as such. No timing is asserted."""

import argparse
import json
import math

import pytest

import qpservo.bench.peers as peers
from qpservo.bench.peers import PAIRS, main


@pytest.fixture(scope="module")
def result(tmp_path_factory):
    out = tmp_path_factory.mktemp("peers") / "peers.json"
    assert main(argparse.Namespace(quick=True, trials=20, seed=0, out=str(out), progress=False)) == 0
    return out, json.loads(out.read_text())


def test_the_json_follows_the_contract(result):
    out, data = result
    assert {"suite", "machine", "date", "seed", "trials", "rows"} <= set(data)
    assert data["suite"] == "peers" and data["trials"] == 20 and isinstance(data["date"], str)
    assert "NaN" not in out.read_text()
    assert [(r["pair"], r["package"]) for r in data["rows"]] == [
        (pair, package) for pair, *_, peer, _l, _f, _u in PAIRS for package in ("qpservo", peers.PEERS[peer][1])]
    for r in data["rows"]:
        if r["status"] == "ok":  # the calls asked for (20 fit in any budget: it cuts to no fewer than 20)
            assert isinstance(r["calls"], int) and r["calls"] == data["trials"] == 20
            assert all(isinstance(r[k], float) and math.isfinite(r[k]) and r[k] > 0
                       for k in ("median_us", "p90_us", "p99_us", "shifted_geomean_us"))
        else:
            assert r["status"] == "not installed" and r["median_us"] is None
    md = out.with_suffix(".md").read_text()
    assert "| pair |" in md and "free camera IBVS" in md and "Panda QP step" in md
    assert out.with_suffix(".png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.parametrize("peer, tolerance", [("mvtb", 1e-9), ("mink", 1e-7)])
def test_an_installed_peer_computes_the_same_command(result, peer, tolerance):
    """With the peer installed (extra ``peers``) its command agrees with qpservo's; without it, its row
    says "not installed" (no skip: both cases assert)."""
    _, data = result
    row = next(r for r in data["rows"] if r["package"] == peers.PEERS[peer][1])
    if not peers.installed(peer):
        assert row["status"] == "not installed" and row["median_us"] is None
        return
    assert row["status"] == "ok" and row["version"]
    assert row["max_diff_vs_qpservo"] < tolerance  # the same twist / joint velocity [m/s, rad/s]
    ours = next(r for r in data["rows"] if r["pair"] == row["pair"] and r["package"] == "qpservo")
    # the ratio is of the two rows' own medians, measured alike (the same calls, alternated)
    assert row["ratio_to_qpservo"] == pytest.approx(row["median_us"] / ours["median_us"], rel=1e-12)
    assert row["calls"] == ours["calls"] == data["trials"]


def test_a_missing_peer_is_a_row_that_says_so(monkeypatch):
    monkeypatch.setattr(peers, "installed", lambda peer: False)
    rows = peers.measure_pair(*PAIRS[0], calls=5, budget_s=0.05)
    ours, theirs = rows
    assert ours["status"] == "ok" and ours["median_us"] > 0 and ours["calls"] == 5
    assert theirs["status"] == "not installed" and theirs["median_us"] is None and theirs["calls"] is None
    assert "peers" in theirs["note"]
