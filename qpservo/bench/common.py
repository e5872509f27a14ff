"""What every benchmark suite shares: the machine and versions it ran on, wall-clock timing in
alternating blocks, summaries (median, p90, p99, shifted geometric mean as qpbenchmark), and the
output contract: ``{"suite", "machine", "date", "seed", "trials", "rows"}`` written as JSON that any
parser reads (``null``, never ``NaN``), with a Markdown table beside it."""

from __future__ import annotations

import datetime
import json
import math
import os
import platform
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from ..qp import composed

PACKAGES = ("numpy", "scipy", "numba", "pin", "qpsolvers", "daqp", "proxsuite", "osqp", "clarabel", "piqp",
            "highspy", "quadprog", "mujoco", "matplotlib")
# -- measurement helpers ----------------------------------------------------------------------


def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def _load() -> list[float] | None:
    return [round(x, 2) for x in os.getloadavg()] if hasattr(os, "getloadavg") else None


def machine() -> dict:
    """Platform, CPU, cores, load average, Python and package versions, threading settings, date."""
    versions = {}
    for name in PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = None
    return {
        "platform": platform.platform(),
        "cpu": _cpu_model(),
        "cores": os.cpu_count(),
        "load_average": _load(),
        "python": platform.python_version(),
        "packages": versions,
        "versions": versions,  # the output contract's name for the same package -> version map
        "env": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MUJOCO_GL")},
        "date": datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds"),
    }


def warm_up(fns, calls: int) -> None:
    """``calls`` untimed calls of each function; when they started a background compile of a composed
    step (:mod:`qpservo.qp.composed`, from a layout's 32nd build), wait for it and warm up again, so
    that the timed calls are the composed steps and share no core with the compiler."""
    for fn in fns:
        for _ in range(calls):
            fn()
    if calls and composed.compiling():
        composed.wait_for_compiles()
        for fn in fns:
            for _ in range(calls):
                fn()


def timings(fn, repeats: int, warmup: int = 50, budget_s: float | None = None) -> np.ndarray:
    """Per-call wall times [us] of ``fn()`` after ``warmup`` untimed calls. With ``budget_s`` the
    number of timed calls is cut so that the row takes about that long (at least 20 calls)."""
    t0 = time.perf_counter()
    warm_up((fn,), warmup)
    if budget_s is not None and warmup:
        per_call = (time.perf_counter() - t0) / warmup
        repeats = max(min(repeats, int(budget_s / max(per_call, 1e-9))), min(repeats, 20))
    out = np.empty(repeats)
    clock = time.perf_counter_ns
    for i in range(repeats):
        t0 = clock()
        fn()
        out[i] = clock() - t0
    return out * 1e-3


def interleaved(fns: dict, repeats: int, blocks: int = 10, warmup: int = 50,
                budget_s: float | None = None) -> dict:
    """:func:`timings` of several functions in ``blocks`` alternating blocks (``repeats`` calls each in
    all; with ``budget_s``, fewer so that all take about that long, at least 20 each):
    ``{name: times [us]}``."""
    t0 = time.perf_counter()
    warm_up(fns.values(), warmup)
    if budget_s is not None and warmup:
        per_round = (time.perf_counter() - t0) / warmup
        repeats = max(min(repeats, int(budget_s / max(per_round, 1e-9))), min(repeats, 20))
    blocks = max(min(blocks, repeats), 1)
    sizes = [repeats // blocks + (1 if b < repeats % blocks else 0) for b in range(blocks)]
    out = {name: [] for name in fns}
    for size in sizes:
        for name, fn in fns.items():
            out[name].append(timings(fn, size, warmup=2))
    return {name: np.concatenate(parts) for name, parts in out.items()}


def shifted_geomean(t, shift: float = 10.0) -> float:
    r"""Shifted geometric mean :math:`\exp(\mathrm{mean}(\log(t + s))) - s` of times ``t`` [us] with
    shift ``s`` [us] (qpbenchmark's summary: a few fast outliers do not dominate it)."""
    t = np.asarray(t, dtype=float)
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def summary(t, shift: float = 10.0) -> dict:
    """Median, shifted geometric mean (shift in us, as qpbenchmark), p90, p99, min and max of times
    ``t`` [us]."""
    t = np.asarray(t, dtype=float)
    return {
        "calls": int(t.size),
        "median_us": float(np.median(t)),
        "shifted_geomean_us": shifted_geomean(t, shift),
        "p90_us": float(np.percentile(t, 90)),
        "p99_us": float(np.percentile(t, 99)),
        "min_us": float(np.min(t)),
        "max_us": float(np.max(t)),
    }




def finite_or_none(value):
    """``value`` with every non-finite float (NaN, inf) replaced by ``None``, through dicts, lists,
    tuples and numpy scalars and arrays: what the JSON outputs hold (``null``, never ``NaN``)."""
    if isinstance(value, dict):
        return {str(k): finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [finite_or_none(v) for v in value]
    if isinstance(value, np.ndarray):
        return finite_or_none(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        return float(value) if math.isfinite(value) else None
    return value


def report(suite: str, rows: list[dict], seed: int | None = None, trials: int | None = None, **extra) -> dict:
    """The output contract of a suite: ``{"suite", "machine", "date", "seed", "trials", "rows", ...}``."""
    info = machine()
    return finite_or_none({"suite": suite, "machine": info, "date": info["date"], "seed": seed,
                           "trials": trials, "rows": rows, **extra})


def write_json(data: dict, path: str | Path) -> Path:
    """Write ``data`` as JSON with non-finite floats as ``null`` (``allow_nan=False`` checks it)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(finite_or_none(data), indent=2, allow_nan=False) + "\n")
    return path


def markdown_table(rows: list[dict], columns: list[str], formats: dict | None = None) -> str:
    """``rows`` as a Markdown table of ``columns`` (``formats``: column -> format spec; None -> "-")."""
    formats = formats or {}
    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    for r in rows:
        cells = []
        for c in columns:
            v = r.get(c)
            cells.append("-" if v is None else format(v, formats.get(c, "")))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def output_path(args, suite: str) -> Path:
    """The JSON path of ``args.out``: a ``.json`` file, or a folder to write ``<suite>.json`` in
    (default ``benchmarks/results/<suite>.json``)."""
    out = Path(getattr(args, "out", None) or f"benchmarks/results/{suite}.json")
    return out if out.suffix == ".json" else out / f"{suite}.json"


def write_outputs(data: dict, out: Path, markdown: str, plot=None, extra: str = "") -> int:
    """Write a suite's report: ``out`` (JSON, null never NaN), the Markdown beside it (``.md``) and,
    with ``plot(data, path)``, its PNG (``.png``); print the Markdown and what was written (``extra``
    appended). Returns 0 (the suite's exit code)."""
    write_json(data, out)
    out.with_suffix(".md").write_text(markdown)
    written = [out, out.with_suffix(".md")]
    if plot is not None:
        plot(data, out.with_suffix(".png"))
        written.append(out.with_suffix(".png"))
    print(markdown)
    print("wrote " + ", ".join(str(p) for p in written) + extra)
    return 0
