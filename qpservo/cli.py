"""The ``qpservo`` command: ``qpservo demo`` (default scenario), ``qpservo bench`` (solver benchmark),
``qpservo info`` (versions, solvers, models, GL backend) and ``qpservo --version``."""

from __future__ import annotations

import argparse
import importlib.metadata as metadata
import json
import os
import platform
import re
import sys
from pathlib import Path

#: ``MUJOCO_GL`` as the process started (``qpservo.sim`` sets it to ``egl`` when unset, on import).
MUJOCO_GL_AT_START = os.environ.get("MUJOCO_GL")

#: ``qpservo info``'s packages: (label, distribution).
PACKAGES = (
    ("numpy", "numpy"),
    ("pinocchio", "pin"),
    ("qpsolvers", "qpsolvers"),
    ("scipy", "scipy"),
    ("mujoco", "mujoco"),
    ("mink", "mink"),
    ("numba", "numba"),
    ("opencv", "opencv-python-headless"),
    ("matplotlib", "matplotlib"),
)


def _version(distribution: str) -> str | None:
    try:
        return metadata.version(distribution)
    except metadata.PackageNotFoundError:
        return None


def _requirement_name(requirement: str) -> str:
    return re.split(r"[\s\[<>=!~;(]", requirement.strip(), maxsplit=1)[0]


def _solver_distributions() -> dict[str, str]:
    """qpsolvers' solver name (its extra) -> the distribution that provides it, from qpsolvers' metadata."""
    out: dict[str, str] = {}
    for req in metadata.requires("qpsolvers") or []:
        if "extra ==" not in req:
            continue
        extra = req.split("extra ==", 1)[1].strip().strip("'\"")
        name = _requirement_name(req)
        if name.lower() != "qpsolvers" and (extra not in out or extra in name.lower()):
            out[extra] = name
    out.setdefault("proxqp", "proxsuite")
    out.setdefault("highs", "highspy")
    return out


def _declared_solvers() -> list[str]:
    """The solver extras of qpservo's ``qpsolvers[...]`` requirement (empty when not installed)."""
    try:
        requires = metadata.requires("qpservo") or []
    except metadata.PackageNotFoundError:
        return []
    for req in requires:
        if _requirement_name(req).lower() == "qpsolvers" and "[" in req and "extra ==" not in req:
            return sorted(e.strip() for e in req.split("[", 1)[1].split("]", 1)[0].split(","))
    return []


def info() -> dict:
    """What ``qpservo info`` reports: versions of qpservo, Python and its packages (``None``: not
    installed), every QP solver (declared by qpservo or installed) with its version and availability,
    the models folder and the MuJoCo GL backend."""
    from . import __version__, models
    from ._compiled import COMPILED
    from .qp.solvers import DIRECT_SOLVERS, available_solvers

    available = available_solvers()
    providers = _solver_distributions()
    solvers = {}
    for name in sorted(set(_declared_solvers()) | set(available)):
        dist = providers.get(name, name)
        solvers[name] = {"distribution": dist, "version": _version(dist), "available": name in available,
                         "direct_adapter": name in DIRECT_SOLVERS}
    if "daqp" in available:  # which of DAQP's bindings the adapter calls (its C API where verified)
        from .qp.solvers.daqp_solver import default_binding

        solvers["daqp"]["binding"] = default_binding()
    gl = MUJOCO_GL_AT_START
    return {
        "qpservo": {"version": __version__, "path": str(Path(__file__).resolve().parent)},
        "python": {"version": platform.python_version(), "platform": f"{platform.system()} {platform.machine()}"},
        "packages": {label: {"distribution": dist, "version": _version(dist)} for label, dist in PACKAGES},
        "numba_compiles_kernels": COMPILED,
        "solvers": solvers,
        "available_solvers": list(available),
        "models": {"path": str(models.MODELS_DIR), "count": len(models.names())},
        "gl_backend": {"MUJOCO_GL": gl, "backend": gl or "egl",
                       "note": "set by the user" if gl else "MUJOCO_GL unset: qpservo.sim sets egl, headless"},
    }


def format_info(report: dict) -> str:
    """``info()`` as the text ``qpservo info`` prints."""
    q, py = report["qpservo"], report["python"]
    lines = [f"qpservo {q['version']} ({q['path']})", f"python {py['version']} ({py['platform']})",
             f"models: {report['models']['count']} in {report['models']['path']}", "", "packages:"]
    for label, p in report["packages"].items():
        note = f"  [{p['distribution']}]" if p["distribution"] != label else ""
        if label == "numba" and p["version"]:
            note += "  (compiles the step kernels)" if report["numba_compiles_kernels"] else "  (not importable)"
        lines.append(f"  {label:<12} {p['version'] or 'not installed'}{note}")
    lines += ["", "QP solvers (* direct adapter, else through qpsolvers):"]
    for name, s in report["solvers"].items():
        state = "available" if s["available"] else "not available"
        star = "*" if s["direct_adapter"] else " "
        binding = {"c_api": " (C API)", "python": " (daqp.solve)"}.get(s.get("binding"), "")
        lines.append(f"  {name + star:<12} {s['version'] or 'not installed':<12} [{s['distribution']}] {state}{binding}")
    lines.append(f"available solvers: {', '.join(report['available_solvers']) or 'none'}")
    gl = report["gl_backend"]
    lines += ["", f"GL backend: {gl['backend']} ({'MUJOCO_GL=' + gl['MUJOCO_GL'] if gl['MUJOCO_GL'] else gl['note']})"]
    return "\n".join(lines)


def _info(args: argparse.Namespace) -> int:
    report = info()
    print(json.dumps(report, indent=2) if args.json else format_info(report))
    return 0


def _demo(args: argparse.Namespace) -> int:
    from .sim import demo  # imported lazily: MuJoCo and OpenCV are only needed here

    return demo.main(args)


def _bench(args: argparse.Namespace) -> int:
    from .bench import main as bench_main

    return bench_main(args)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="qpservo",
        description="Constrained visual servoing with a QP solved at every control step.",
    )
    parser.add_argument("--version", action="store_true", help="print the version and exit")
    sub = parser.add_subparsers(dest="command")

    demo = sub.add_parser(
        "demo", help="run the default scenario (Panda 4-point IBVS, classic vs QP) headless"
    )
    from .sim.demo import (
        add_arguments,  # one definition of the demo's options (loads MuJoCo lazily)
    )

    add_arguments(demo)
    demo.set_defaults(func=_demo)

    bench = sub.add_parser(
        "bench", help="benchmark suites: step timing, solvers, Monte Carlo, faults, scaling, peers"
    )
    from .bench import add_arguments as add_bench_arguments

    add_bench_arguments(bench)
    bench.set_defaults(func=_bench)

    info_parser = sub.add_parser(
        "info", help="versions of qpservo and its packages, QP solvers, models folder, GL backend"
    )
    info_parser.add_argument("--json", action="store_true", help="print the report as JSON")
    info_parser.set_defaults(func=_info)
    return parser


def _print_version() -> int:
    from . import __version__

    print(__version__)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv == ["--version"]:  # without building the parser, which imports the demo and the benchmarks
        return _print_version()
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.version:
        return _print_version()
    if args.command is None:
        parser.print_help()
        return 0
    from .errors import QpServoError

    try:
        return int(args.func(args) or 0)
    except QpServoError as exc:  # a bad option or input: say it, without a traceback
        parser.exit(2, f"qpservo: error: {exc}\n")


if __name__ == "__main__":
    sys.exit(main())
