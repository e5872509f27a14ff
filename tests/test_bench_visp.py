"""ViSP's C++ classic IBVS step (benchmarks/visp) on the step suite's problem: where ViSP is installed
its q_dot equals qpservo's classic law; where it is not, ``visp_step`` returns None and the reason
names what is missing. No timing is asserted."""

from __future__ import annotations

import subprocess

import numpy as np
import pytest

from qpservo.bench import visp
from qpservo.errors import InvalidDepthError, InvalidShapeError, InvalidValueError, NonFiniteError
from qpservo.laws.classic import ClassicLaw


@pytest.fixture(scope="module")
def reason():
    """None when ViSP's program builds (built once, cached across sessions), else why not."""
    return visp.visp_unavailable_reason()


def test_visp_step_equals_the_classic_law_or_names_what_is_missing(reason):
    out = visp.visp_step(repeats=50, quick=True, blocks=5)
    if reason is not None:
        assert out is None
        assert any(word in reason for word in ("ViSP", "compiler", "make", "source")), reason
        return
    p = visp.benchmark_problem()
    reference = ClassicLaw(gain=0.5).joint_velocity(p["task"], p["cVe"], p["eJe"])
    np.testing.assert_allclose(out["q_dot"], reference, rtol=0, atol=1e-9)
    assert out["max_diff_vs_classic"] < 1e-9 and out["by_hand_max_diff_vs_classic"] < 1e-9
    assert out["lapack"] is None or "lapack" in out["lapack"].lower() or "blas" in out["lapack"].lower()
    assert out["visp_version"].startswith("3.")
    assert out["rank"] == 6  # 8 x 7 task Jacobian of rank 6: L is 8 x 6
    assert out["calls"] == len(out["times_us"]) == 50
    assert all(np.isfinite([out["median_us"], out["p90_us"], out["pinv_median_us"], out["by_hand_median_us"]]))


def test_python_blocks_alternate_with_visp_runs(reason):
    calls = []
    times, out = visp.interleaved_with_visp({"a": lambda: calls.append(1), "b": lambda: None}, 10, rounds=2,
                                            quick=True, blocks=2)
    assert len(times["a"]) == len(times["b"]) == 10 and len(calls) > 10  # timed + warm-ups
    if reason is not None:
        assert out is None
        return
    assert out["runs"] == 2 and out["calls"] == len(out["times_us"]) == 10
    assert out["max_diff_vs_classic"] < 1e-9


def test_the_program_refuses_bad_numbers_with_a_message(reason):
    p = visp.benchmark_problem()
    if reason is not None:
        with pytest.raises(visp.VispUnavailable):
            visp.visp_law(p["cVe"], p["eJe"], p["cP"], p["cdP"], repeats=1)
        return
    binary = visp.build()
    bad = subprocess.run([str(binary)], input="n 7 points 4 gain nan", capture_output=True, text=True, timeout=60)
    assert bad.returncode == 2 and "non-finite number for gain" in bad.stderr
    behind = subprocess.run([str(binary)], input="n 1 points 1 gain 0.5 warmup 0 repeats 1 blocks 1 cVe "
                            + " ".join(["0"] * 36) + " eJe 0 0 0 0 0 0 current 0 0 -1 desired 0 0 1",
                            capture_output=True, text=True, timeout=60)
    assert behind.returncode == 2 and "Z <= 0" in behind.stderr
    one = visp.visp_law(p["cVe"], p["eJe"], p["cP"], p["cdP"], repeats=3, warmup=0, blocks=1)
    assert len(one["step"]["times_us"]) == len(one["pinv"]["times_us"]) == 3


def test_visp_law_checks_its_input_before_running():
    p = visp.benchmark_problem()
    args = [p["cVe"], p["eJe"], p["cP"], p["cdP"]]
    with pytest.raises(InvalidShapeError, match="cVe"):
        visp.visp_law(np.eye(5), *args[1:])
    with pytest.raises(NonFiniteError, match="eJe"):
        visp.visp_law(args[0], np.full((6, 7), np.nan), *args[2:])
    with pytest.raises(InvalidShapeError, match="cP and cdP"):
        visp.visp_law(*args[:3], p["cdP"][:3])
    behind = p["cP"].copy()
    behind[1, 2] = -0.5
    with pytest.raises(InvalidDepthError, match="cP depths Z"):
        visp.visp_law(args[0], args[1], behind, args[3])
    with pytest.raises(InvalidValueError, match="gain"):
        visp.visp_law(*args, gain=0.0)
    with pytest.raises(InvalidValueError, match="repeats"):
        visp.visp_law(*args, repeats=0)


def test_a_missing_compiler_is_named(tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_VISP_CACHE", str(tmp_path))
    monkeypatch.setenv("CXX", "no-such-c++-compiler")
    reason = visp.visp_unavailable_reason()
    assert "no C++ compiler" in reason and "no-such-c++-compiler" in reason
    assert visp.visp_step() is None


def test_missing_visp_libraries_are_named(tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_VISP_CACHE", str(tmp_path))
    monkeypatch.setenv("VISP_LIBS", "-lvisp_qpservo_absent")
    monkeypatch.setenv("CXXFLAGS", "-O0")  # a faster compile: the link is what fails
    reason = visp.visp_unavailable_reason()
    assert reason is not None
    # without ViSP's headers the build stops before linking; without a compiler, at once
    assert "visp_qpservo_absent" in reason or "ViSP's headers" in reason or "compiler" in reason, reason
    assert not list(tmp_path.glob("ibvs_step-*"))  # nothing half-built left in the cache


def test_missing_visp_headers_are_named(tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_VISP_CACHE", str(tmp_path))
    monkeypatch.setenv("CXX", "g++ --sysroot=/nonexistent")  # no system headers: ViSP's first include fails
    reason = visp.visp_unavailable_reason()
    assert reason is not None and visp.visp_step() is None
    assert "ViSP's headers are not installed" in reason or "no C++ compiler" in reason, reason
    assert "libvisp" in reason or "compiler" in reason, reason
