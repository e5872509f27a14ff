r"""ViSP's C++ classic IBVS step, timed on this machine: the in-run reference of ``qpservo bench step``.

The law (Chaumette & Hutchinson 2006; Chaumette 2014, eq. 8) as ViSP 3.5 ``vpServo`` computes it,
eye-in-hand with ``cVe`` and ``eJe`` given (``EYEINHAND_L_cVe_eJe``), interaction matrix at the current
features (``CURRENT``):

.. math::
    \dot q = -\lambda\, J^+ (s - s^*), \qquad J = L_s(x, y, Z)\; {}^cV_e\; {}^eJ_e(q)

on the step suite's problem (:func:`qpservo.bench.step.scene`: the Panda 0.5 rad from the goal on
joint 7, the 4 corners of a 0.2 m square 0.5 m ahead of the goal camera, :math:`\lambda` = 0.5 /s).

The program ``benchmarks/visp/ibvs_step.cpp`` is built with its Makefile (``pkg-config visp``, or
the module libraries ``libvisp-{core,vs,visual-features}``) into a cache folder outside the
repository (``$QPSERVO_VISP_CACHE``, else ``$XDG_CACHE_HOME/qpservo/visp``, else
``~/.cache/qpservo/visp``), once per version of its source. It reads the exact numbers from its
standard input and times, in alternating blocks after a warm-up, one ``vpServo`` step (the point
features rebuilt from the points' camera coordinates + ``set_cVe`` + ``set_eJe`` +
``computeControlLaw()``), the pseudo-inverse of the (8 x 7) task Jacobian alone (as ``vpServo``
calls it) and the same law written with ``vpMatrix`` without ``vpServo``. The q_dot it computes is
checked against :class:`~qpservo.laws.classic.ClassicLaw` on the same inputs.

Times are in microseconds, per call (``std::chrono::steady_clock``), summarized as the suites are
(:func:`qpservo.bench.common.summary`). Benchmarks report; nothing here is a timed test.
"""

from __future__ import annotations

import hashlib
import json
import os
import re
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np

from .._validation import as_finite, positive_depth, positive_number
from ..errors import InvalidShapeError, InvalidValueError
from .common import interleaved, summary

#: The C++ program's folder (in a source checkout; an installed wheel does not ship it).
SOURCE_DIR = Path(__file__).resolve().parents[2] / "benchmarks" / "visp"
PROGRAM = "ibvs_step"
INSTALL_HINT = ("Debian: apt-get install libvisp-dev (or libvisp-core-dev libvisp-vs-dev "
                "libvisp-visual-features-dev); see benchmarks/visp/README.md")
BUILD_TIMEOUT_S = 300.0
RUN_TIMEOUT_S = 600.0
#: The environment variables the build reads (the Makefile's overridable ones).
BUILD_VARIABLES = ("CXX", "CXXFLAGS", "VISP_CFLAGS", "VISP_LIBS", "PKG_CONFIG_PATH")


class VispUnavailable(Exception):
    """ViSP, a compiler, make or the program's source is missing (the message says which)."""


def cache_dir() -> Path:
    """Where the program is built: ``$QPSERVO_VISP_CACHE``, else ``$XDG_CACHE_HOME/qpservo/visp``,
    else ``~/.cache/qpservo/visp``."""
    if os.environ.get("QPSERVO_VISP_CACHE"):
        return Path(os.environ["QPSERVO_VISP_CACHE"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "qpservo" / "visp"


def _build_settings() -> dict:
    """The build's inputs besides the source: the compiler and the Makefile's overridable flags (the
    ones set and not empty: an empty one means the Makefile's default)."""
    return {k: os.environ[k] for k in BUILD_VARIABLES if os.environ.get(k, "").strip()}


def _reason_from_build_log(log: str) -> str:
    """What a failed build says is missing, in a sentence that names it."""
    missing_header = re.search(r"fatal error: (visp3/\S+): No such file", log)
    if missing_header:
        return f"ViSP's headers are not installed ({missing_header.group(1)} not found); {INSTALL_HINT}"
    missing_lib = re.findall(r"cannot find -l([\w.+-]+)", log)
    if missing_lib:
        return f"ViSP's libraries are not installed (cannot link {', '.join(missing_lib)}); {INSTALL_HINT}"
    tail = " | ".join(line.strip() for line in log.strip().splitlines()[-5:])
    return f"building {PROGRAM} against ViSP failed: {tail}"


def build() -> Path:
    """The built program (built now unless the cache holds it for this source and these settings).

    Raises:
        VispUnavailable: the source, ``make``, the C++ compiler or ViSP is missing, or the build
            failed (the message names what and how to install it).
    """
    source, makefile = SOURCE_DIR / f"{PROGRAM}.cpp", SOURCE_DIR / "Makefile"
    if not (source.is_file() and makefile.is_file()):
        raise VispUnavailable(f"the ViSP benchmark's source ({source}) is not in this installation: "
                              "run it from a qpservo source checkout")
    if shutil.which("make") is None:
        raise VispUnavailable("make is not installed (Debian: apt-get install make)")
    settings = _build_settings()
    compiler = settings.get("CXX", "g++").split()[0]  # make's default CXX: g++
    if shutil.which(compiler) is None:
        raise VispUnavailable(f"no C++ compiler: {compiler!r} not found (Debian: apt-get install g++)")
    digest = hashlib.sha256(source.read_bytes() + makefile.read_bytes() +
                            json.dumps(settings, sort_keys=True).encode()).hexdigest()[:16]
    folder = cache_dir()
    binary = folder / f"{PROGRAM}-{digest}"
    if binary.is_file():
        return binary
    folder.mkdir(parents=True, exist_ok=True)
    # build in a private folder, then move into place: concurrent builds never see half a binary
    with tempfile.TemporaryDirectory(dir=folder, prefix="build-") as tmp:
        env = {k: v for k, v in os.environ.items() if k not in BUILD_VARIABLES} | settings
        try:
            out = subprocess.run(["make", "--no-print-directory", "-C", str(SOURCE_DIR), f"BUILD_DIR={tmp}"],
                                 capture_output=True, text=True, timeout=BUILD_TIMEOUT_S, env=env)
        except subprocess.TimeoutExpired as exc:
            raise VispUnavailable(f"building {PROGRAM} took over {BUILD_TIMEOUT_S:.0f} s") from exc
        built = Path(tmp) / PROGRAM
        if out.returncode != 0 or not built.is_file():
            raise VispUnavailable(_reason_from_build_log(out.stdout + out.stderr))
        os.replace(built, binary)
    return binary


def visp_unavailable_reason() -> str | None:
    """Why ViSP's step cannot be measured here (what is missing, and how to install it), or ``None``
    when it can (the program is then built)."""
    try:
        binary = build()
    except VispUnavailable as exc:
        return str(exc)
    # a cached binary whose ViSP libraries were removed since does not start
    probe = subprocess.run([str(binary)], input="", capture_output=True, text=True, timeout=60)
    if "error while loading shared libraries" in probe.stderr:
        return f"ViSP's libraries are not installed ({probe.stderr.strip()}); {INSTALL_HINT}"
    return None


def linked_lapack(binary: Path) -> str | None:
    """The LAPACK library the program loads (``ldd``, links resolved), or None where ``ldd`` cannot
    tell: ViSP's pseudo-inverse is LAPACK's SVD, so its time depends on which one (on Debian,
    the ``liblapack.so.3`` alternative: reference LAPACK, OpenBLAS, ...)."""
    if shutil.which("ldd") is None:
        return None
    out = subprocess.run(["ldd", str(binary)], capture_output=True, text=True, timeout=60)
    found = re.search(r"liblapack\S*\s+=>\s+(\S+)", out.stdout)
    return os.path.realpath(found.group(1)) if found else None


def _numbers(a) -> str:
    return " ".join(repr(float(v)) for v in np.ravel(a))


def visp_law(cVe, eJe, cP, cdP, gain: float = 0.5, repeats: int = 2000, warmup: int = 200,
             blocks: int = 10) -> dict:
    r"""Run ViSP's eye-in-hand IBVS step on the given numbers and time it.

    Args:
        cVe: twist transform (6, 6) from end-effector to camera frame.
        eJe: end-effector Jacobian (6, n), twist in the end-effector frame.
        cP: the points (N, 3) [m] in the current camera frame (Z > 0).
        cdP: the same points (N, 3) [m] in the desired camera frame (Z > 0).
        gain: :math:`\lambda` [1/s] > 0.
        repeats: timed calls of each kind (>= 1), in ``blocks`` alternating blocks after ``warmup``
            untimed calls of each.

    Returns:
        The program's output: ``visp_version``, ``rank``, ``q_dot`` (n,) [rad/s] of ``vpServo`` and
        ``q_dot_by_hand`` of the ``vpMatrix`` law, and per kind (``step``, ``pinv``, ``by_hand``)
        ``times_us`` with their ``median_us`` and ``p90_us``.

    Raises:
        InvalidShapeError, NonFiniteError, InvalidDepthError, InvalidValueError: bad input.
        VispUnavailable: ViSP or a compiler is missing (see :func:`visp_unavailable_reason`).
    """
    cVe = as_finite("cVe", cVe, shape=(6, 6))
    eJe = as_finite("eJe", eJe, shape=(6, None))
    cP = as_finite("cP", cP, shape=(None, 3))
    cdP = as_finite("cdP", cdP, shape=(None, 3))
    if cP.shape != cdP.shape or cP.shape[0] == 0:
        raise InvalidShapeError(f"cP and cdP must both be (N, 3) with N >= 1, got {cP.shape} and {cdP.shape}")
    positive_depth("cP depths Z", cP[:, 2])
    positive_depth("cdP depths Z", cdP[:, 2])
    gain = positive_number("gain", gain)
    counts = {"repeats": repeats, "warmup": warmup, "blocks": blocks}
    for name, value in counts.items():
        if int(value) != value or value < (0 if name == "warmup" else 1):
            raise InvalidValueError(f"{name} must be an integer >= {0 if name == 'warmup' else 1}, got {value}")
    binary = build()
    text = (f"n {eJe.shape[1]} points {cP.shape[0]} gain {gain!r} warmup {int(warmup)} "
            f"repeats {int(repeats)} blocks {int(blocks)}\n"
            f"cVe {_numbers(cVe)}\neJe {_numbers(eJe)}\ncurrent {_numbers(cP)}\ndesired {_numbers(cdP)}\n")
    out = subprocess.run([str(binary)], input=text, capture_output=True, text=True, timeout=RUN_TIMEOUT_S)
    if out.returncode != 0:
        if "error while loading shared libraries" in out.stderr:
            raise VispUnavailable(f"ViSP's libraries are not installed ({out.stderr.strip()}); {INSTALL_HINT}")
        raise RuntimeError(f"{binary.name} exited with status {out.returncode}: {out.stderr.strip()}")
    return json.loads(out.stdout)


def benchmark_problem() -> dict:
    """The step suite's problem as ViSP's inputs: ``cVe`` (6, 6), ``eJe`` (6, 7) at q, ``cP`` (4, 3)
    [m] (the points in the current camera), ``cdP`` (4, 3) [m] (in the goal camera), ``gain`` and, for
    the comparison, qpservo's ``task``, ``robot`` and ``q``."""
    import qpservo as qs

    from .step import GAIN, scene

    robot, _, q, cP, desired = scene()
    task = qs.VisualTask()
    task.add(qs.ImagePoint.from_points(cP), desired)
    cdP = np.column_stack([desired.x * desired.Z, desired.y * desired.Z, desired.Z])
    return {"cVe": robot.cVe, "eJe": robot.eJe(q), "cP": cP, "cdP": cdP, "gain": GAIN,
            "task": task, "robot": robot, "q": q}


def _result(outs: list[dict], problem: dict) -> dict:
    """The pooled result of one or more :func:`visp_law` runs on :func:`benchmark_problem`."""
    from ..laws.classic import ClassicLaw

    reference = ClassicLaw(gain=problem["gain"]).joint_velocity(problem["task"], problem["cVe"], problem["eJe"])
    step, pinv, by_hand = (np.concatenate([o[k]["times_us"] for o in outs]) for k in ("step", "pinv", "by_hand"))
    q_dot = np.asarray(outs[-1]["q_dot"])
    return {
        **summary(step),
        "times_us": step.tolist(),
        "q_dot": q_dot.tolist(),
        "visp_version": outs[-1]["visp_version"],
        "pinv_median_us": float(np.median(pinv)),
        "pinv_p90_us": float(np.percentile(pinv, 90)),
        "by_hand_median_us": float(np.median(by_hand)),
        "by_hand_p90_us": float(np.percentile(by_hand, 90)),
        "max_diff_vs_classic": float(max(np.max(np.abs(np.asarray(o["q_dot"]) - reference)) for o in outs)),
        "by_hand_max_diff_vs_classic": float(max(np.max(np.abs(np.asarray(o["q_dot_by_hand"]) - reference))
                                                 for o in outs)),
        "rank": outs[-1]["rank"],
        "gain": problem["gain"],
        "runs": len(outs),
        "lapack": linked_lapack(build()),
    }


def visp_step(repeats: int = 2000, quick: bool = False, blocks: int = 10) -> dict | None:
    """ViSP's classic step on the step suite's 4-point problem, timed; ``None`` when ViSP, a C++
    compiler or make is missing (:func:`visp_unavailable_reason` says which).

    ``quick``: at most 200 timed calls of each kind after 20 warm-up calls (else 200 warm-up calls).

    Returns ``{"median_us", "p90_us", "q_dot", "visp_version", "pinv_median_us", ...}``: the step's
    :func:`~qpservo.bench.common.summary` (``calls``, ``median_us``, ``p90_us``, ...) and its
    ``times_us``; ``pinv_median_us`` / ``pinv_p90_us`` (the (8 x 7) pseudo-inverse alone) and
    ``by_hand_median_us`` / ``by_hand_p90_us`` (the law with ``vpMatrix``, without ``vpServo``);
    ``q_dot`` (7,) [rad/s]; ``max_diff_vs_classic``: its max abs difference with
    ``ClassicLaw(gain=0.5).joint_velocity(task, cVe, eJe)`` on the same inputs (~1e-15).
    """
    if visp_unavailable_reason() is not None:
        return None
    if quick:
        repeats = min(repeats, 200)
    p = benchmark_problem()
    out = visp_law(p["cVe"], p["eJe"], p["cP"], p["cdP"], p["gain"], repeats=repeats,
                   warmup=20 if quick else 200, blocks=blocks)
    return _result([out], p)


def interleaved_with_visp(fns: dict, repeats: int, rounds: int = 5, quick: bool = False,
                          blocks: int = 10) -> tuple[dict, dict | None]:
    """:func:`~qpservo.bench.common.interleaved` of the Python step functions ``fns`` alternated,
    round by round, with runs of ViSP's program, so that a drift of the machine hits both alike.

    ``rounds`` rounds of ``repeats / rounds`` calls of each function (in ``blocks / rounds``
    alternating blocks), each followed by one ViSP run of as many calls. Returns
    ``({name: times [us]}, the pooled ViSP result as :func:`visp_step`'s or None)``.
    """
    rounds = max(min(int(rounds), int(repeats)), 1)
    available = visp_unavailable_reason() is None
    p = benchmark_problem() if available else None
    times: dict = {name: [] for name in fns}
    outs = []
    for r in range(rounds):
        size = repeats // rounds + (1 if r < repeats % rounds else 0)
        for name, t in interleaved(fns, size, blocks=max(blocks // rounds, 1), warmup=50 if r == 0 else 2,
                                   first=r == 0).items():
            times[name].append(t)
        if available:
            outs.append(visp_law(p["cVe"], p["eJe"], p["cP"], p["cdP"], p["gain"], repeats=size,
                                 warmup=20 if quick else 200, blocks=max(blocks // rounds, 1)))
    pooled = {name: np.concatenate(parts) for name, parts in times.items()}
    return pooled, (_result(outs, p) if available else None)
