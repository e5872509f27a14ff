"""The sweep executor: results in input order on any executor; a --quick montecarlo sweep on a local
Dask cluster gives the same rows as the process pool for the same seed."""

import pytest

from qpservo.bench import montecarlo
from qpservo.errors import InvalidValueError
from qpservo.sim.config import Drift
from qpservo.sim.scenarios import scenario, trial_metrics
from qpservo.sim.sweep import run_trials


def _square(config, seed):
    return (config, seed * seed)


def test_results_come_back_in_input_order_in_process_and_on_a_thread_pool():
    from concurrent.futures import ThreadPoolExecutor

    items = [(f"c{i}", i) for i in range(12)]
    expected = [(f"c{i}", i * i) for i in range(12)]
    assert run_trials(items, fn=_square, workers=1, progress=False) == expected
    with ThreadPoolExecutor(4) as pool:
        assert run_trials(items, fn=_square, executor=pool, progress=False) == expected
    with pytest.raises(InvalidValueError, match="pairs"):
        run_trials([("c", 1, 2)], fn=_square, progress=False)
    with pytest.raises(InvalidValueError, match="workers"):
        run_trials(items, fn=_square, workers=0, progress=False)


def test_a_trial_that_raises_raises_here():
    bad = scenario("eye_to_hand").replace(steps=2, motion=Drift())
    with pytest.raises(InvalidValueError, match="motion"):
        run_trials([(bad, 0)], fn=trial_metrics, workers=1, progress=False)


def test_dask_cluster_gives_the_process_pool_rows():
    from dask import distributed  # the test extra installs it
    planned = montecarlo.plan(1, 0, quick=True)
    pairs = [(c, s) for _, c, s in planned]
    pool = montecarlo.rows(planned, run_trials(pairs, workers=2, progress=False))
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=None) as cluster:
        dask = montecarlo.rows(planned, run_trials(pairs, scheduler=cluster.scheduler_address, progress=False))
    assert len(pool) == 18 and pool == dask
    # the rows hold the trials' results: every trial ran its steps, the laws' results differ
    assert all(r["trials"] == 1 and r["steps"] > 0 and r["final_error_px_median"] is not None for r in pool)
    assert len({r["final_error_px_median"] for r in pool}) > 1
