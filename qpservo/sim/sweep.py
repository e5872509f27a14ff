"""Sweeps: independent trials ``fn(config, seed)`` run on any :mod:`concurrent.futures` executor.

A trial of the simulator is the pure function :func:`~.scenarios.run_trial` of a configuration
(:class:`~.scenarios.Scenario`) and a seed, so a sweep is a list of ``(config, seed)`` pairs and the
trials may run anywhere, in any order: :func:`run_trials` runs them on a process pool (default), on a
Dask cluster (``scheduler=`` its address; the optional extra ``cluster``, ``pip install
qpservo[cluster]``), on an executor given, or one after the other in this process (``workers=1``), and
returns the results in input order. The configurations travel pickled (they hold only tuples,
numbers, names, classes and small motion objects).
"""

from __future__ import annotations

import multiprocessing
import os
from collections.abc import Callable, Iterable
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed

from ..errors import InvalidValueError, QpServoError
from .scenarios import trial_metrics


class ClusterUnavailableError(QpServoError, ImportError):
    """``scheduler=`` was given but ``dask.distributed`` is not installed (extra ``cluster``), or the
    scheduler at that address cannot be reached (the message names the address)."""


def _client(scheduler: str):
    try:
        from dask.distributed import Client
    except ImportError as exc:  # the optional extra
        raise ClusterUnavailableError(
            "running trials on a Dask cluster needs dask.distributed: pip install 'qpservo[cluster]'"
        ) from exc
    try:
        return Client(scheduler)
    except (OSError, ValueError) as exc:  # refused, unknown host, timed out (dask's connect timeout, 30 s by
        raise ClusterUnavailableError(       # default), or not an address (no port, unknown scheme)
            f"cannot reach the Dask scheduler at {scheduler!r} ({type(exc).__name__}: {exc}); is it running, "
            "and is the address its own (tcp://host:8786)?"
        ) from None


def run_trials(configs_and_seeds: Iterable, fn: Callable = trial_metrics, executor: Executor | None = None,
               workers: int | None = None, scheduler: str | None = None, progress: bool = True,
               desc: str = "trials") -> list:
    """Run ``fn(config, seed)`` for every pair and return the results in input order.

    Args:
        configs_and_seeds: ``(config, seed)`` pairs.
        fn: a module-level (picklable) function of ``(config, seed)``; default
            :func:`~.scenarios.trial_metrics` (the trial's :class:`~.metrics.Metrics`).
        executor: a :class:`concurrent.futures.Executor` to submit to (kept open); else
        scheduler: address of a Dask scheduler (``tcp://host:8786``): the trials run on its workers
            (:class:`ClusterUnavailableError` when dask is not installed or the scheduler cannot be
            reached within dask's connect timeout, ``distributed.comm.timeouts.connect``); else
        workers: processes of a local pool (default: the machine's cores; 1: no pool, the trials run
            one after the other in this process).
        progress: show a tqdm progress bar (one tick per finished trial); desc: its label.

    A trial that raises re-raises here (the trials not started yet are cancelled).
    """
    from tqdm import tqdm

    items = [tuple(item) for item in configs_and_seeds]
    for item in items:
        if len(item) != 2:
            raise InvalidValueError(f"run_trials takes (config, seed) pairs, got {item!r}")
    if workers is not None and (int(workers) != workers or workers < 1):
        raise InvalidValueError(f"workers must be an integer >= 1, got {workers!r}")
    bar = tqdm(total=len(items), desc=desc, unit="trial", disable=not progress)
    try:
        if executor is None and scheduler is None and (workers == 1 or len(items) <= 1):
            results = []
            for config, seed in items:
                results.append(fn(config, seed))
                bar.update()
            return results
        owned = client = None
        if executor is None:
            if scheduler is not None:
                client = _client(scheduler)
                executor = client.get_executor(pure=False)
            else:
                # spawn: a fresh interpreter per worker (no inherited MuJoCo / OpenGL / thread state)
                owned = executor = ProcessPoolExecutor(max_workers=min(workers or os.cpu_count() or 1, len(items)),
                                                       mp_context=multiprocessing.get_context("spawn"))
        try:
            futures = [executor.submit(fn, config, seed) for config, seed in items]
            index = {f: i for i, f in enumerate(futures)}
            results = [None] * len(items)
            for f in as_completed(futures):
                try:
                    results[index[f]] = f.result()
                except BaseException:
                    for other in futures:
                        other.cancel()
                    raise
                bar.update()
            return results
        finally:
            if owned is not None:
                owned.shutdown(wait=True, cancel_futures=True)
            if client is not None:
                client.close()
    finally:
        bar.close()
