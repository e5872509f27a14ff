"""qpservo.bench.common's timing: the timed calls' return values (and only theirs), the first warm-up
that holds the composed step's compile (none runs beside a timed call), the time budget cut at the
cost of the warm-up's last pass; the integer options. No wall-clock time is asserted."""

import argparse
import json
import os
import subprocess
import sys
import textwrap
import time

import pytest

from qpservo.bench import common
from qpservo.cli import build_parser
from qpservo.errors import InvalidValueError
from qpservo.qp import composed


class ToggleClock:
    """A stand-in for the timed calls' clock: each read toggles ``timing`` (a timed call is the one
    between two reads), and returns a count [ns]."""

    def __init__(self):
        self.timing, self.reads = False, 0

    def __call__(self):
        self.timing = not self.timing
        self.reads += 1
        return self.reads


def test_interleaved_results_are_the_timed_calls_only(monkeypatch):
    clock = ToggleClock()
    monkeypatch.setattr(common, "_clock", clock)
    calls = {"a": 0, "b": 0}

    def fn(name):
        def call():
            calls[name] += 1
            return (name, clock.timing, calls[name])
        return call

    results = {}
    t = common.interleaved({"a": fn("a"), "b": fn("b")}, 23, blocks=4, warmup=3, results=results)
    for name in ("a", "b"):
        assert len(t[name]) == len(results[name]) == 23
        assert all(timed and n == name for n, timed, _ in results[name])  # each made inside a timed interval
        # every call made while timing is kept, in order; the warm-up calls (first warm-up, and 2 at the
        # start of each of the 4 blocks) are not
        indices = [i for _, _, i in results[name]]
        assert indices == sorted(indices) and calls[name] == 23 + common.first_warm_up_calls(3) + 4 * 2


def test_the_one_step_rows_keep_the_timed_calls_steps(monkeypatch):
    """solvers.one_step_samples summarizes the steps of the timed calls, not the (slower) warm-up calls':
    each step is marked by whether the clock was timing when it was made."""
    import qpservo.bench.step as step_module
    from qpservo.bench import solvers

    clock = ToggleClock()
    monkeypatch.setattr(common, "_clock", clock)
    real = step_module.qp_step_fn

    class Marked:
        def __init__(self, step, timed):
            self._step, self.solve_time = step, 1.0 if timed else 2.0  # [s]: 1e6 us timed, 2e6 us not

        def __getattr__(self, name):
            return getattr(self._step, name)

    def marked_step_fn(*args):
        fn = real(*args)
        return lambda: Marked(fn(), clock.timing)

    monkeypatch.setattr(step_module, "qp_step_fn", marked_step_fn)
    out = solvers.one_step_samples(["daqp"], 12, 30.0)
    for key, s in out.items():
        assert len(s.wall_us) == len(s.solve_us) == 12, key
        assert set(s.solve_us) == {1e6}, key  # no warm-up call's step among them


def fake_compile(monkeypatch, after: int = 32, wait_s: float = 0.0):
    """composed's compile stood in for: the ``after``-th call of a function starts a 'compile' that runs
    until ``composed.wait_for_compiles()`` (which takes ``wait_s``)."""
    state = {"compiling": False, "started": 0, "waits": 0}

    def wait_for_compiles(timeout=None):
        if state["compiling"]:
            time.sleep(wait_s)
            state["waits"] += 1
        state["compiling"] = False

    monkeypatch.setattr(composed, "COMPOSE_AFTER", after)
    monkeypatch.setattr(composed, "compiling", lambda: state["compiling"])
    monkeypatch.setattr(composed, "wait_for_compiles", wait_for_compiles)

    def make():
        n = [0]

        def fn():
            n[0] += 1
            if n[0] == after:
                state["compiling"] = True
                state["started"] += 1
            return state["compiling"]
        return fn, n

    return state, make


@pytest.mark.parametrize("warmup", [0, 5, 10])
def test_the_first_warm_up_holds_the_compile(monkeypatch, warmup):
    """A first warm-up of fewer calls than the compose threshold is lengthened to COMPOSE_AFTER + 1: the
    compile starts in it and is waited for, so no timed call runs while it compiles."""
    state, make = fake_compile(monkeypatch)
    (f, nf), (g, ng) = make(), make()
    results = {}
    t = common.interleaved({"f": f, "g": g}, 100, blocks=5, warmup=warmup, results=results)
    assert state["started"] == 2 and state["waits"] >= 1
    assert len(t["f"]) == len(results["f"]) == 100 and not any(results["f"]) and not any(results["g"])
    assert nf[0] >= 33 + 100 and ng[0] >= 33 + 100


def test_the_budget_is_cut_at_the_last_warm_up_pass(monkeypatch):
    """The wait for a compile (0.4 s here) is not a per-call cost: a row whose calls take microseconds
    keeps all its calls in a 1 s budget (it kept 2000 / (0.4 s / 33 calls) ~ 80 before)."""
    _, make = fake_compile(monkeypatch, wait_s=0.4)
    f, _ = make()
    t = common.interleaved({"f": f}, 2000, warmup=50, budget_s=1.0)["f"]
    assert len(t) == 2000


def test_no_timed_call_runs_while_a_composed_step_compiles(tmp_path):
    """A machine whose cache lacks the layout (an empty QPSERVO_CACHE, a fresh process): the composed
    step's compile starts and ends in the first warm-up of the scaling sweep's interleaved rows (warmup=10,
    as scaling asks), never beside a timed call."""
    if composed.COMPOSE_AFTER is None:
        pytest.skip("composing is off")
    script = textwrap.dedent("""
        import json
        from qpservo.qp import composed
        from qpservo.bench.common import interleaved
        from qpservo.bench.scaling import _Case

        case = _Case("panda", 4)
        seen = []
        def probe(fn):
            def call():
                fn()
                seen.append(composed.compiling())
                return seen[-1]
            return call
        fns = {law: probe(case.fns[law]) for law in ("qp", "qp, joint limits")}
        results = {}
        t = interleaved(fns, 120, blocks=6, warmup=10, results=results)
        print(json.dumps({"compiled": composed.COMPILED, "calls_seen_compiling": sum(seen),
                          "timed": {k: len(v) for k, v in t.items()},
                          "timed_while_compiling": {k: sum(v) for k, v in results.items()}}))
    """)
    env = {**os.environ, "QPSERVO_CACHE": str(tmp_path), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    data = json.loads(out.stdout.strip().splitlines()[-1])
    if not data["compiled"]:
        pytest.skip("numba is not installed: nothing is composed")
    assert data["calls_seen_compiling"] > 0  # the compile ran: in the warm-up
    assert data["timed"] == {"qp": 120, "qp, joint limits": 120}
    assert data["timed_while_compiling"] == {"qp": 0, "qp, joint limits": 0}


# -- the integer options --------------------------------------------------------------------------


@pytest.mark.parametrize("argv", [
    ["peers", "--trials", "0"], ["montecarlo", "--trials", "-1"], ["faults", "--trials", "-2"],
    ["scaling", "--trials", "-5"], ["montecarlo", "--seed", "-1"], ["step", "--repeats", "0"],
    ["solvers", "--export-every", "0"], ["solvers", "--trials", "two"],
])
def test_bad_integer_options_are_refused_by_the_parser(argv, capsys):
    with pytest.raises(SystemExit) as exc:
        build_parser().parse_args(["bench", *argv, "--quick"])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert argv[1] in err and ("must be an integer" in err or "is not an integer" in err), err


def test_good_integer_options_parse():
    args = build_parser().parse_args(["bench", "montecarlo", "--trials", "3", "--seed", "0"])
    assert args.trials == 3 and args.seed == 0 and args.repeats is None
    assert build_parser().parse_args(["bench", "step", "--repeats", "7"]).repeats == 7


@pytest.mark.parametrize("suite", ["peers", "montecarlo", "faults", "scaling", "solvers"])
@pytest.mark.parametrize("options, flag", [({"trials": 0}, "--trials"), ({"trials": -2}, "--trials"),
                                           ({"seed": -1}, "--seed")])
def test_a_suite_refuses_bad_counts_given_in_code(suite, options, flag):
    """main(Namespace) (no parser): a 0 is not taken for 'the default', a negative is refused, before
    anything runs."""
    from qpservo.bench import suite as get_suite

    args = argparse.Namespace(quick=True, out=None, progress=False, workers=1, scheduler=None, **options)
    with pytest.raises(InvalidValueError, match=flag):
        get_suite(suite).main(args)


def test_int_option():
    ns = argparse.Namespace(trials=None, seed=0, zero=0)
    assert common.int_option(ns, "trials", 5) == 5 and common.int_option(ns, "absent", 4) == 4
    assert common.int_option(ns, "seed", 3, minimum=0) == 0  # a 0 given stays 0
    with pytest.raises(InvalidValueError, match="--zero must be an integer >= 1"):
        common.int_option(ns, "zero", 1)
    with pytest.raises(InvalidValueError):
        common.int_option(argparse.Namespace(n=1.5), "n", 1)


def test_an_upper_case_json_out_is_a_file(tmp_path):
    import argparse

    from qpservo.bench.common import output_path

    assert output_path(argparse.Namespace(out=str(tmp_path / "RUN.JSON")), "step") == tmp_path / "RUN.JSON"
    assert output_path(argparse.Namespace(out=str(tmp_path / "runs")), "step") == tmp_path / "runs" / "step.json"
