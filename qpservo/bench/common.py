"""What every benchmark suite shares: the machine and versions it ran on, wall-clock timing in
alternating blocks, summaries (median, p90, p99, shifted geometric mean: qpbenchmark's summary with
a 10 us shift, :func:`shifted_geomean`), the checks of the integer options, and the output contract:
``{"suite", "machine", "date", "seed", "trials", "rows"}`` written as JSON that any parser reads
(``null``, never ``NaN``), with a Markdown table beside it."""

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

from .._validation import whole_number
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


#: The clock of the timed calls [ns] (a module name, so that a test can stand in for it).
_clock = time.perf_counter_ns
#: Most warm-up passes :func:`warm_up` makes while each of them sees a background compile.
WARM_UP_PASSES = 4


def first_warm_up_calls(calls: int) -> int:
    """The calls of a first warm-up asked to make ``calls``: at least :data:`~qpservo.qp.composed.
    COMPOSE_AFTER` + 1 when composing is on, so that the compile of every layout's composed step
    (asked for at its 32nd build) starts in the warm-up, not in the timed calls."""
    after = composed.COMPOSE_AFTER
    return max(int(calls), after + 1) if after is not None else int(calls)


def warm_up(fns, calls: int, first: bool = True) -> float:
    """Untimed calls of each function, ``calls`` of each per pass; returns the wall time of one round
    (one call of each) of the last pass [s] (0.0 without calls), the per-call cost a time budget is
    cut by.

    ``first`` (the functions' first warm-up): at least :func:`first_warm_up_calls` calls, so that the
    background compile of a composed step (:mod:`qpservo.qp.composed`, asked for at a layout's 32nd
    build, or the load of one cached at its first) starts here. A pass during which a compile ran
    (:func:`~qpservo.qp.composed.compiling` after any of its calls) is followed by a wait for the
    compiles and another pass (at most :data:`WARM_UP_PASSES` passes): the last pass, the one timed,
    ran the composed steps with no compiler sharing the core, and so do the timed calls after it."""
    fns = tuple(fns)
    calls = first_warm_up_calls(calls) if first else int(calls)
    if calls <= 0 or not fns:
        return 0.0
    compiling = composed.compiling
    per_round = 0.0
    for _ in range(WARM_UP_PASSES):
        seen = False
        t0 = time.perf_counter()
        for fn in fns:
            for _ in range(calls):
                fn()
                seen = seen or compiling()
        per_round = (time.perf_counter() - t0) / calls
        if not seen:
            break
        composed.wait_for_compiles()
    return per_round


def _timed(fn, repeats: int, results: list | None) -> np.ndarray:
    """``repeats`` timed calls of ``fn()`` [ns]; their return values appended to ``results``."""
    out = np.empty(repeats)
    clock = _clock
    for i in range(repeats):
        t0 = clock()
        value = fn()
        out[i] = clock() - t0
        if results is not None:
            results.append(value)
    return out


def _budgeted(repeats: int, per_call_s: float, budget_s: float | None) -> int:
    """The timed calls that fit in ``budget_s`` at ``per_call_s`` each (at most ``repeats``, at least
    20 or ``repeats``)."""
    if budget_s is None or per_call_s <= 0.0:
        return repeats
    return max(min(repeats, int(budget_s / max(per_call_s, 1e-9))), min(repeats, 20))


def interleaved(fns: dict, repeats: int, blocks: int = 10, warmup: int = 50,
                budget_s: float | None = None, results: dict | None = None, first: bool = True) -> dict:
    """Per-call wall times [us] (``time.perf_counter_ns`` around each call) of several functions, timed
    in ``blocks`` alternating blocks (``repeats`` calls each in all; with ``budget_s``, fewer so that
    all take about that long, at least 20 each, at the cost of a round in the last pass of the first
    warm-up: a compile's wait and the pass before it do not count): ``{name: times [us]}``. One
    function is ``interleaved({"f": fn}, ...)["f"]``.

    A :func:`warm_up` of ``warmup`` calls of each function comes first (``first``: at least
    :func:`first_warm_up_calls`), then 2 untimed calls of each function at the start of each block.
    ``results``: a dict whose list ``results[name]`` (made if missing) receives the return values of
    the timed calls of ``fns[name]``, in order, and only those."""
    per_round = warm_up(fns.values(), warmup, first)
    repeats = _budgeted(repeats, per_round, budget_s)
    blocks = max(min(blocks, repeats), 1)
    sizes = [repeats // blocks + (1 if b < repeats % blocks else 0) for b in range(blocks)]
    out = {name: [] for name in fns}
    kept = None if results is None else {name: results.setdefault(name, []) for name in fns}
    for size in sizes:
        for name, fn in fns.items():
            warm_up((fn,), 2, first=False)
            if composed.compiling():  # a compile a block's call started: none runs beside timed calls
                composed.wait_for_compiles()
            out[name].append(_timed(fn, size, None if kept is None else kept[name]))
    return {name: np.concatenate(parts) * 1e-3 for name, parts in out.items()}


def shifted_geomean(t, shift: float = 10.0) -> float:
    r"""Shifted geometric mean :math:`\exp(\mathrm{mean}(\log(t + s))) - s` of times ``t`` [us] with
    shift ``s`` [us]: qpbenchmark's summary (``qpbenchmark.shgeom``), neither dominated by a few large
    outliers (as a mean) nor by a few tiny ones (as a geometric mean). The shift is not qpbenchmark's:
    qpbenchmark shifts runtimes in seconds by 10 (10 s, so far above a control step's solve that its
    runtime mean is nearly the arithmetic one); here 10 us, of the order of the times summarized."""
    t = np.asarray(t, dtype=float)
    return float(np.exp(np.mean(np.log(t + shift))) - shift)


def summary(t, shift: float = 10.0) -> dict:
    """Median, shifted geometric mean (:func:`shifted_geomean`, ``shift`` [us]), p90, p99, min and max
    of times ``t`` [us]."""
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




def int_option(args, name: str, default: int, minimum: int = 1) -> int:
    """The integer option ``args.<name>``: ``default`` when absent or ``None`` (never in place of a
    0 given); raises :class:`~qpservo.errors.InvalidValueError` (the CLI prints it without a
    traceback) unless it is an integer >= ``minimum``."""
    value = getattr(args, name, None)
    if value is None:
        return int(default)
    return whole_number("--" + name.replace("_", "-"), value, minimum)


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


def output_folder(path: str | Path) -> Path:
    """The folder ``path``, made if needed, before a run writes into it: one that cannot be made or
    written raises :class:`~qpservo.errors.InvalidValueError` saying why (at once, not after the run)."""
    import tempfile

    from ..errors import InvalidValueError

    folder = Path(path)
    try:
        folder.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=folder):  # (a file of its own: runs that check at once do not race)
            pass
    except OSError as exc:
        raise InvalidValueError(f"cannot write the outputs to {folder}: {exc.strerror or exc}") from None
    return folder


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
    (default ``benchmarks/results/<suite>.json``); its folder is made and checked writable here
    (:func:`output_folder`), before the suite runs."""
    out = Path(getattr(args, "out", None) or f"benchmarks/results/{suite}.json")
    out = out if out.suffix.lower() == ".json" else out / f"{suite}.json"  # (X.JSON is a file too)
    output_folder(out.parent)
    return out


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
