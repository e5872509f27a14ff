"""``qpservo bench <suite>``: the benchmark suites, each one module of this package with a
``main(args) -> int`` (and optionally ``add_arguments(parser)`` for its own options).

Every suite takes ``--quick`` (under a minute), ``--seed`` (an integer >= 0) and ``--out FILE.json``
(a Markdown table and PNG plots are written beside it); every suite but ``step`` takes ``--trials``
(an integer >= 1: trials, or timed calls, per row; ``step`` refuses it and takes ``--repeats``); the
trial sweeps (``montecarlo``, ``faults``) take ``--workers N`` (process pool) and ``--scheduler
ADDRESS`` (a Dask cluster), ``solvers`` ``--export DIR`` and ``--export-every K``; a suite given an
option it does not read refuses it (:data:`ONLY_FOR`). The JSON follows the contract of :mod:`.common`.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util

from .._validation import non_negative_int, positive_int

#: Suite names in the order ``qpservo bench --help`` lists them (a suite whose module is absent is
#: not offered).
SUITES = tuple(name for name in ("step", "solvers", "montecarlo", "faults", "scaling", "peers")
               if importlib.util.find_spec(f"{__name__}.{name}") is not None)
DEFAULT_SUITE = "step"
RESULTS = "benchmarks/results"


def suite(name: str):
    """The module of suite ``name``."""
    from ..errors import UnknownOptionError

    if name not in SUITES:
        raise UnknownOptionError("benchmark suite", name, list(SUITES))
    return importlib.import_module(f"{__name__}.{name}")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """The options every suite shares (a suite reads the ones it needs)."""
    parser.add_argument("suite", nargs="?", default=DEFAULT_SUITE, choices=SUITES,
                        help=f"which suite to run (default: {DEFAULT_SUITE})")
    parser.add_argument("--quick", action="store_true", help="a short run (under a minute)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="seed of the random draws (an integer >= 0; default 0)")
    parser.add_argument("--trials", type=positive_int, default=None,
                        help="trials per row, an integer >= 1 (suite default if omitted; the step suite has none: "
                             "its count is --repeats)")
    parser.add_argument("--out", default=None,
                        help=f"output JSON file (default {RESULTS}/<suite>.json; Markdown and PNG beside it)")
    parser.add_argument("--workers", type=int, default=None, help="processes of the local pool (default: cores)")
    parser.add_argument("--scheduler", default=None,
                        help="address of a Dask scheduler to run the trials on (extra 'cluster')")
    parser.add_argument("--repeats", type=positive_int, default=None,
                        help="step suite: timed control steps per row, an integer >= 1 (default 2000; --quick 50)")
    for name in SUITES:  # each suite's own options (its module's add_arguments, when it has one)
        own = getattr(importlib.import_module(f"{__name__}.{name}"), "add_arguments", None)
        if own is not None:
            own(parser)


#: The options that only some suites read (option attribute -> (flag, the suites)): any other suite
#: refuses them when given, rather than run as if they were unset (``--trials`` is refused by the step
#: suite itself, which names ``--repeats``).
ONLY_FOR = {"repeats": ("--repeats", ("step",)), "workers": ("--workers", ("montecarlo", "faults")),
            "scheduler": ("--scheduler", ("montecarlo", "faults")), "export": ("--export", ("solvers",)),
            "export_every": ("--export-every", ("solvers",))}


def main(args: argparse.Namespace) -> int:
    """Run the suite ``args.suite`` (default ``step``).

    Raises:
        InvalidValueError: an option of :data:`ONLY_FOR` given to a suite that does not read it.
    """
    from ..errors import InvalidValueError

    name = getattr(args, "suite", None) or DEFAULT_SUITE
    for option, (flag, suites) in ONLY_FOR.items():
        if getattr(args, option, None) is not None and name not in suites:
            raise InvalidValueError(f"qpservo bench {name} takes no {flag} (got {getattr(args, option)!r}): it "
                                    f"is an option of {' and '.join(suites)} only")
    if getattr(args, "out", None) is None:
        args.out = f"{RESULTS}/{name}.json"
    return suite(name).main(args)
