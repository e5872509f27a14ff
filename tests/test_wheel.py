"""The wheel works outside the repository: it holds every model file and every module, and an install
of it (no checkout on the path, another working directory) finds and loads the models.

Also: ``pyproject.toml`` declares exactly the third-party packages the code imports.
"""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

try:
    import tomllib
except ModuleNotFoundError:  # Python 3.10: the TOML reader pip vendors
    from pip._vendor import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
MODELS = ROOT / "models"
PACKAGE = ROOT / "qpservo"
DATA = "qpservo/models_data"


def _source_files(top: Path, suffixes: tuple[str, ...] | None = None) -> list[str]:
    files = []
    for p in sorted(top.rglob("*")):
        if p.is_file() and "__pycache__" not in p.parts and (suffixes is None or p.suffix in suffixes):
            files.append(p.relative_to(top).as_posix())
    return files


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """``pip wheel . --no-deps`` of a copy of the project (so that concurrent runs never share a build
    directory in the checkout)."""
    tmp = tmp_path_factory.mktemp("wheel")
    src = tmp / "src"
    src.mkdir()
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, src / name)
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info", "build")
    for name in ("qpservo", "models"):
        shutil.copytree(ROOT / name, src / name, ignore=ignore)
    out = subprocess.run([sys.executable, "-m", "pip", "wheel", str(src), "--no-deps", "-q", "-w", str(tmp / "dist")],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    (whl,) = (tmp / "dist").glob("qpservo-*.whl")
    return whl


def test_wheel_holds_every_model_file_and_module(wheel):
    names = set(zipfile.ZipFile(wheel).namelist())
    models = _source_files(MODELS)
    assert {"panda.xml", "scenes/panda_aruco.xml", "targets/aruco_4x4_50_id0.png"} <= set(models)
    missing_models = [m for m in models if f"{DATA}/{m}" not in names]
    assert missing_models == []
    modules = _source_files(PACKAGE, (".py", ".typed"))
    missing_modules = [m for m in modules if f"qpservo/{m}" not in names]
    assert missing_modules == [], "add the new package to [tool.setuptools] packages in pyproject.toml"
    # one copy in the wheel, under the package: no top-level models/, no tests
    assert not [n for n in names if n.startswith(("models/", "tests/", "examples/"))]


def test_installed_wheel_loads_models_outside_the_checkout(wheel, tmp_path):
    site = tmp_path / "site"
    out = subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps", "--target", str(site), str(wheel)],
                         capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    elsewhere = tmp_path / "elsewhere"
    elsewhere.mkdir()
    code = """
import sys
import mujoco
import qpservo as qs
print(qs.__file__)
print(qs.models.MODELS_DIR)
p = qs.models.path("panda")
robot = qs.Robot.from_mjcf(p, camera_frame="camera")
print(robot.nq, robot.camera_jacobian(robot.q_home).shape)
scene = qs.models.path("scenes/panda_aruco")  # includes, and the marker's PNG texture
m = mujoco.MjModel.from_xml_path(str(scene))
print(m.ntex, m.nq)
print(len(qs.models.names()))
"""
    # NUMBA_DISABLE_JIT: the fresh install has no numba cache beside its modules, and compiling the step
    # kernels there cost the demo below over a minute; kernels run as written (the same numbers), and
    # what this test checks, the installed package data, is the same either way
    env = {**os.environ, "PYTHONPATH": str(site), "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl"),
           "NUMBA_DISABLE_JIT": "1"}
    run = subprocess.run([sys.executable, "-c", code], cwd=elsewhere, env=env, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    lines = run.stdout.splitlines()
    assert Path(lines[0]).resolve().is_relative_to(site.resolve())  # the installed copy, not the checkout
    assert Path(lines[1]) == (site / "qpservo" / "models_data").resolve()
    assert lines[2] == "7 (6, 7)"
    assert lines[3].split()[0] != "0"  # the ArUco texture was found and loaded
    assert int(lines[4]) == len([m for m in _source_files(MODELS) if m.endswith(".xml")])
    version = subprocess.run([sys.executable, "-m", "qpservo.cli", "--version"], cwd=elsewhere, env=env,
                             capture_output=True, text=True)
    assert version.returncode == 0 and version.stdout.strip() == "0.1.0", version.stderr
    demo = subprocess.run([sys.executable, "-m", "qpservo.cli", "demo", "--steps", "3", "--no-video", "--mode",
                           "geometric", "--out", str(tmp_path / "out")], cwd=elsewhere, env=env,
                          capture_output=True, text=True)
    assert demo.returncode == 0, demo.stderr  # the scenes are found in the installed package data
    assert (tmp_path / "out" / "panda_ibvs.png").is_file()


def test_checkout_reads_the_top_level_models_folder():
    import qpservo as qs

    if Path(qs.__file__).resolve().parent == PACKAGE:  # the editable install or the checkout
        assert qs.models.MODELS_DIR == MODELS
        assert qs.models.path("panda") == MODELS / "panda.xml"


# -- dependencies ---------------------------------------------------------------------------------

#: import name -> distribution, where they differ (packages_distributions() misses compiled layouts)
_DISTRIBUTION = {"cv2": "opencv-python-headless", "pinocchio": "pin", "PIL": "pillow", "proxsuite": "proxsuite",
                 "highspy": "highspy", "machinevisiontoolbox": "machinevision-toolbox-python",
                 "spatialmath": "spatialmath-python"}  # the last two: the `peers` extra, maybe not installed


def _third_party_imports(top: Path) -> set[str]:
    """Top-level names of every non-stdlib module imported anywhere in ``top`` (lazy imports too)."""
    found = set()
    for path in top.rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                found |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                found.add(node.module.split(".")[0])
    return {n for n in found if n not in sys.stdlib_module_names and n not in ("qpservo", "__future__")}


def _requirement_name(spec: str) -> tuple[str, set[str]]:
    """``("qpsolvers", {"osqp", ...})`` of ``"qpsolvers[osqp,...]>=4.3"``."""
    name = spec.split(";")[0]
    for sep in "<>=!~ ":
        name = name.split(sep)[0]
    extras = set()
    if "[" in name:
        name, rest = name.split("[", 1)
        extras = {e.strip() for e in rest.rstrip("]").split(",")}
    return name.lower(), extras


def test_pyproject_declares_exactly_what_the_code_imports():
    import importlib.metadata as md

    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    declared = dict(_requirement_name(s) for s in project["dependencies"])
    # what qpsolvers' extras bring (the solver backends the adapters import directly)
    extra_dists = set()
    for req in md.requires("qpsolvers") or []:
        if "extra ==" in req:
            name, _ = _requirement_name(req)
            extra = req.split("extra ==")[1].strip().strip("'\"")
            if extra in declared.get("qpsolvers", set()):
                extra_dists.add(name)
    mapping = md.packages_distributions()

    def distribution(module: str) -> str:
        if module in _DISTRIBUTION:
            return _DISTRIBUTION[module]
        candidates = [d.lower() for d in mapping.get(module, [module])]  # e.g. mujoco, mujoco-core
        return next((d for d in candidates if d in declared), candidates[0])

    imported = {m: distribution(m) for m in _third_party_imports(PACKAGE)}
    # an optional extra (e.g. `peers`) declares what the modules behind it import
    optional = {_requirement_name(s)[0] for specs in project.get("optional-dependencies", {}).values() for s in specs}
    undeclared = {m: d for m, d in imported.items()
                  if d not in declared and d not in extra_dists and d not in optional}
    assert undeclared == {}, "imported by qpservo/ but not declared in pyproject.toml"
    unused = set(declared) - set(imported.values())
    assert unused == set(), "declared in pyproject.toml but imported nowhere in qpservo/"
    # the test extra: every package listed there is imported by the tests
    tests_use = {distribution(m) for m in _third_party_imports(ROOT / "tests")}
    test_extra = {_requirement_name(s)[0] for s in project["optional-dependencies"]["test"]}
    assert test_extra <= tests_use, f"test extras not used by any test: {test_extra - tests_use}"
