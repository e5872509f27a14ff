#!/usr/bin/env python3
"""qpbenchmark test set: the QPs of qpservo's visual-servoing control loops.

Every problem is one control step of ``qpservo.QPLaw`` (``min 1/2 |J q_dot + lambda e|^2 + 1/2 mu
|q_dot|^2`` under joint position dampers, the joint velocity box and the field-of-view rows of every
tracked image point; docs/conventions.md, "QP law"), recorded in the closed loops of the scenarios
panda_ibvs, panda_pbvs, eye_to_hand and pan_tilt_tracking (MuJoCo physics, geometric measurements, DAQP)
and saved as qpsolvers ``Problem`` files (``data/<scenario>_<step>.npz``: every 10th step) by::

    qpservo bench solvers --export benchmarks/qpbenchmark/data --export-every 10

Run qpbenchmark on it (results and its report in ``results/``)::

    python benchmarks/qpbenchmark/qpservo_replay.py run --author qpservo
    qpbenchmark benchmarks/qpbenchmark/qpservo_replay.py \\
        --results-path benchmarks/qpbenchmark/results/qpservo_replay.csv run --author qpservo

The time limit of every settings group is the control period of a 50 Hz servo loop
(:data:`TIME_LIMIT`): a solve that does not fit in it is of no use to the loop. qpbenchmark's report
ranks the solvers by its shifted geometric means with its own shift, 10 on runtimes in seconds (10 s:
far above these solves, so its runtime means are close to arithmetic ones); ``qpservo bench``'s
summaries shift times in microseconds by 10 us.
"""

from __future__ import annotations

import os
from collections.abc import Iterator
from pathlib import Path

import qpbenchmark
from qpbenchmark import Problem
from qpbenchmark.benchmark import main

HERE = Path(__file__).resolve().parent
DATA = HERE / "data"
RESULTS = HERE / "results" / "qpservo_replay.csv"
#: Time limit of a solve [s]: the period of a 50 Hz control loop.
TIME_LIMIT = 0.02


class QpservoReplay(qpbenchmark.TestSet):
    """The recorded control-step QPs of qpservo's closed loops (small and dense: 2 joint velocities
    (pan-tilt) or 7; 8 two-sided field-of-view rows, one per coordinate of the 4 tracked points, written
    as 16 one-sided rows ``G x <= h``; the joint limits as bounds ``lb``, ``ub``; no equalities)."""

    @property
    def description(self) -> str:
        return ("Control-step QPs of qpservo's visual-servoing loops (Panda eye-in-hand IBVS and PBVS, "
                "eye-to-hand, pan-tilt tracking): a least-squares visual task under joint position "
                "dampers, joint velocity bounds and field-of-view rows, recorded every 10th step of "
                f"closed loops in MuJoCo. Time limit {TIME_LIMIT * 1e3:g} ms, the period of a 50 Hz loop.")

    @property
    def title(self) -> str:
        return "qpservo visual-servoing test set"

    @property
    def sparse_only(self) -> bool:
        return False

    def define_tolerances(self, runtime: float = TIME_LIMIT) -> None:
        super().define_tolerances(runtime=runtime)

    def __iter__(self) -> Iterator[Problem]:
        files = sorted(DATA.glob("*.npz"))
        if not files:
            raise FileNotFoundError(f"no problem files in {DATA}: export them with `qpservo bench solvers "
                                    f"--export {DATA} --export-every 10`")
        for path in files:
            yield Problem.load(str(path))


if __name__ == "__main__":
    RESULTS.parent.mkdir(exist_ok=True)
    main(test_set_path=os.path.abspath(__file__), results_path=str(RESULTS))
