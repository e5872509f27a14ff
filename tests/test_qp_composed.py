"""The composed build (every kernel of a step in one compiled call) gives the problem of the kernels
called one by one, bit for bit, for the shipped terms alone and mixed with user terms; it follows
parameter changes, new point counts and new kernels, and its module is cached on disk under a name
that changes with the kernels' sources."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import numba
import numpy as np
import pytest

import qpservo as qs
from qpservo.errors import TermDefinitionError
from qpservo.qp import QPAssembly, StepContext, composed

pytestmark = pytest.mark.skipif(not qs._compiled.COMPILED, reason="composition needs numba")

CAMERA = qs.PinholeCamera(width=640, height=480, px=600, py=600, u0=320, v0=240)
DT = 0.01


@pytest.fixture(scope="module")
def robot():
    return qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")


class Band(qs.Limit):
    """A user limit (rows from compute_qp_inequalities: filled in Python before the composed call)."""

    def compute_qp_inequalities(self, context, dt):
        G = np.zeros((1, context.nv))
        G[0, 0] = 1.0
        return qs.qp.Constraint(G, np.array([0.05]), np.array([-0.05]))


def setup_terms(robot, name):
    """Limits and objectives of a named setup."""
    fov = qs.FieldOfViewLimit(CAMERA, margin=20.0, gain=0.6)
    base = [qs.JointPositionLimit(robot, gain=0.8), qs.JointVelocityLimit(robot), fov]
    if name == "default":
        return base, []
    if name == "posture and acceleration":
        return base + [qs.JointAccelerationLimit(a_max=5.0)], [qs.PostureObjective(rate=2.0, weight=0.05)]
    if name == "soft":
        return ([qs.JointPositionLimit(robot, soft=True), qs.JointVelocityLimit(robot),
                 qs.FieldOfViewLimit(CAMERA, soft=True, slack_weight=50.0), qs.JointAccelerationLimit(3.0, soft=True)],
                [qs.PostureObjective()])
    if name == "user terms":
        J = np.zeros((2, robot.nq))
        J[0, 0] = J[1, 6] = 1.0
        return base + [Band()], [qs.LinearObjective(J, [0.2, -0.1], weight=0.3)]
    if name == "wheel rows, forward speed, callable linear task":  # every other shipped term's kernel
        def J(context):
            return context.camera_jacobian[:2]

        def b(context):
            return -0.5 * context.error[:2]

        return (base + [qs.WheelSpeedLimit(wheel_radius=0.1, track=0.4, wheel_speed_max=40.0)],
                [qs.LinearObjective(J, b, weight=0.3), qs.ForwardSpeedObjective(0.05, weight=0.5)])
    if name == "uncertainty":
        fov.uncertainty = qs.Uncertainty(focal=0.02, depth=0.1)
        return base, []
    raise KeyError(name)


def states(robot, steps, seed=0):
    """Seeded (q, task) pairs near the joint limits and the image border."""
    rng = np.random.default_rng(seed)
    for _ in range(steps):
        q = robot.q_home + rng.uniform(-0.3, 0.3, robot.nq)
        q[::2] = np.where(rng.random(4) < 0.5, robot.q_max[::2] - 0.003, q[::2])
        xy = np.array([[-0.4, -0.3], [0.42, -0.3], [0.42, 0.32], [-0.4, 0.32]]) + rng.normal(0, 0.02, (4, 2))
        task = qs.VisualTask()
        task.add(qs.ImagePoint(xy[:, 0], xy[:, 1], rng.uniform(0.4, 0.7, 4)),
                 qs.ImagePoint(1.5 * xy[:, 0] + 0.05, 1.5 * xy[:, 1], np.full(4, 0.5)))
        yield q, task


def run(robot, name, monkeypatch, compose_after):
    """Commands and problem buffers of a law over seeded steps, with a parameter change halfway; and
    whether its assembly composed."""
    monkeypatch.setattr(composed, "COMPOSE_AFTER", compose_after)
    limits, objectives = setup_terms(robot, name)
    law = qs.QPLaw(gain=20.0, dt=DT, limits=limits, objectives=objectives, damping=1e-3,
                   weight=np.linspace(0.5, 1.5, 8))
    out = []
    for i, (q, task) in enumerate(states(robot, 6)):
        if i == 3:  # the terms' parameters change after the composition: the next step reads them
            law.limits[0].gain = 0.3
            law.limits[2].margin = 35.0
            law.weight = 2.0
            for objective in law.objectives:
                objective.weight = 0.2
        step = law.step(task, robot, q)
        P = step.problem
        out.append((step.q_dot, step.status, [P.H, P.c, P.G, P.h_lower, P.h, P.lb, P.ub]))
    return out


@pytest.mark.parametrize("name", ["default", "posture and acceleration", "soft", "user terms", "uncertainty",
                                  "wheel rows, forward speed, callable linear task"])
def test_composed_build_is_the_kernels_one_by_one_bit_for_bit(robot, name, made, monkeypatch):
    one_by_one = run(robot, name, monkeypatch, compose_after=None)
    assert not made
    together = run(robot, name, monkeypatch, compose_after=1)
    assert made and all(f is not None for f in made)  # the law's assemblies composed at their first build
    for (q1, s1, arrays1), (q2, s2, arrays2) in zip(one_by_one, together):
        assert s1 == s2
        np.testing.assert_array_equal(q1, q2)
        for a, b in zip(arrays1, arrays2):
            np.testing.assert_array_equal(a, b)
        assert np.all(np.isfinite(q2))
    assert not np.array_equal(together[2][2][4], together[3][2][4])  # the parameter change reached the rows


def test_composition_follows_the_point_count_and_reuses_its_function(robot, made, monkeypatch):
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 2)
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", False)  # composed by the second build itself
    (q, task), = states(robot, 1)
    terms = ([qs.qp.VisualObjective(), qs.qp.DampingObjective(1e-3)],
             [qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA)])
    assembly = QPAssembly(*terms)
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    assembly.build(ctx)
    four = assembly.build(ctx).G.copy()
    assert assembly.composed  # by the second build
    function = made[-1]
    p = task.pairs[0][0]
    three = qs.VisualTask()
    three.add(qs.ImagePoint(p.x[:3], p.y[:3], p.Z[:3]), qs.ImagePoint(p.x[:3], p.y[:3], p.Z[:3]))
    ctx3 = StepContext(robot, q, three, dt=DT, gain=1.0)
    G3 = assembly.build(ctx3).G
    assert G3.shape == (6, robot.nq)
    assert assembly.composed and made[-1] is function  # a new layout, the same function, at once
    np.testing.assert_array_equal(G3, four[:6])  # the same first three points' rows
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 10**9)
    again = QPAssembly(*terms)
    np.testing.assert_array_equal(again.build(ctx3).G, G3)
    assert again.composed  # a function at hand is used from the first build on
    monkeypatch.setattr(composed, "COMPOSE_AFTER", None)
    reference = QPAssembly(*terms)
    np.testing.assert_array_equal(reference.build(ctx3).G, G3)
    assert not reference.composed


def test_a_new_kernel_takes_effect_after_composition(robot, monkeypatch):
    """Giving the field of view an uncertainty switches its kernel: the layout is composed again."""
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    (q, task), = states(robot, 1)
    fov = qs.FieldOfViewLimit(CAMERA)
    assembly = QPAssembly([qs.qp.VisualObjective()], [fov])
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    rows = assembly.build(ctx).G.shape[0]
    fov.uncertainty = qs.Uncertainty(focal=0.05)
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    problem = assembly.build(ctx)
    assert assembly.composed and problem.G.shape[0] == rows + 6  # the twist rows of the tightening


KERNEL_MODULE = '''
import numpy as np
from numba import njit
import qpservo as qs


@njit(cache=True)
def scaled_rows(G, lower, upper, scale):
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = scale if r == j else 0.0
        lower[r] = -{bound}
        upper[r] = {bound}


class Scaled(qs.Limit):
    row_kernel = staticmethod(scaled_rows)

    def num_rows(self, context):
        return 2

    def row_kernel_args(self, context, dt):
        return (2.0,)
'''

SCRIPT = '''
import json, sys
import numpy as np
import qpservo as qs
from qpservo._compiled import NumbaError
from qpservo.qp import QPAssembly, StepContext, composed
from user_kernel import Scaled
composed.COMPOSE_AFTER = int(sys.argv[1])
robot = qs.Robot.from_mjcf(qs.models.path("panda"), camera_frame="camera")
assembly = QPAssembly([qs.qp.DampingObjective(1.0)], [Scaled()])
problem = assembly.build(StepContext(robot, robot.q_home, dt=0.01))
print(json.dumps({"composed": assembly.composed, "h": problem.h.tolist()}))
'''


@numba.njit(cache=True)
def _diagonal_rows(G, lower, upper, diagonal, bound):
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = diagonal if r == j else 0.0
        lower[r], upper[r] = -bound, bound


class DiagonalRows(qs.Limit):
    """A user limit with its own row kernel (a function no other test composes)."""

    row_kernel = staticmethod(_diagonal_rows)

    def __init__(self, diagonal: float = 1.0):
        super().__init__()
        self.diagonal = diagonal

    def num_rows(self, context):
        return 1

    def row_kernel_args(self, context, dt):
        return (self.diagonal, 0.3)


def test_old_versions_leave_the_cache(robot, tmp_path, monkeypatch):
    """Writing a composed module for a new version of the sources removes all but the newest other
    version folders of the cache."""
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    root = tmp_path / "composed"
    for i in range(6):
        old = root / f"{i:016x}"
        (old / "__pycache__").mkdir(parents=True)
        (old / "qpservo_composed_x.py").write_text("")
        os.utime(old, (1000 + i, 1000 + i))
    (root / "not-a-version").mkdir()
    assembly = QPAssembly([qs.qp.DampingObjective(1.0)], [DiagonalRows()])
    problem = assembly.build(StepContext(robot, robot.q_home, dt=DT))
    assert assembly.composed and problem.h.tolist() == [0.3]
    new = [d for d in root.iterdir() if d.name not in {f"{i:016x}" for i in range(6)} | {"not-a-version"}]
    assert len(new) == 1 and list(new[0].glob("qpservo_composed_*.py"))
    kept = sorted(d.name for d in root.iterdir() if d not in new)
    assert kept == [f"{i:016x}" for i in (3, 4, 5)] + ["not-a-version"]  # KEEP_VERSIONS = 4 with the new one


def test_composed_module_is_cached_and_named_by_the_kernels_sources(tmp_path):
    """A fresh process writes the composed module (and numba its machine code) into the cache; a
    change in a kernel's source gives a new module, never the old machine code."""
    (tmp_path / "script.py").write_text(SCRIPT)
    env = dict(os.environ, QPSERVO_CACHE=str(tmp_path / "cache"), PYTHONPATH=os.pathsep.join(
        [str(tmp_path), os.environ.get("PYTHONPATH", "")] + sys.path))

    def run_script(bound, compose_after=1):
        (tmp_path / "user_kernel.py").write_text(textwrap.dedent(KERNEL_MODULE.format(bound=bound)))
        out = subprocess.run([sys.executable, str(tmp_path / "script.py"), str(compose_after)], env=env,
                             capture_output=True, text=True, timeout=300, check=True)
        return json.loads(out.stdout.strip().splitlines()[-1])

    first = run_script(0.5)
    assert first == {"composed": True, "h": [0.5, 0.5]}
    folder = tmp_path / "cache" / "composed"
    modules = sorted(p.name for p in folder.rglob("qpservo_composed_*.py"))
    assert len(modules) == 1
    index_folder = Path(numba.config.CACHE_DIR) if numba.config.CACHE_DIR else folder  # NUMBA_CACHE_DIR: there
    assert list(index_folder.rglob("qpservo_composed_*.nbi")), "numba's cache index of the composed function"
    assert run_script(0.5, compose_after=32) == first  # cached: composed at the first build, not the 32nd
    assert sorted(p.name for p in folder.rglob("qpservo_composed_*.py")) == modules  # loaded, not new
    assert run_script(0.75, compose_after=32) == {"composed": False, "h": [0.75, 0.75]}  # a new kernel: one by one
    second = run_script(0.75)
    assert second == {"composed": True, "h": [0.75, 0.75]}  # the new kernel, not the cached one
    assert len(list(folder.rglob("qpservo_composed_*.py"))) == 2


def test_an_unwritable_cache_compiles_in_memory(robot, tmp_path, monkeypatch):
    """A cache directory that cannot be made (here a file is in its way) costs the disk cache, not
    the composition."""
    blocked = tmp_path / "file"
    blocked.write_text("")
    monkeypatch.setenv("QPSERVO_CACHE", str(blocked))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    # two of the limits: a layout no other test composes, so its function is compiled here
    assembly = QPAssembly([qs.qp.DampingObjective(1.0)], [DiagonalRows(0.5), DiagonalRows(0.5)])
    problem = assembly.build(StepContext(robot, robot.q_home, dt=DT))
    assert assembly.composed and problem.G[:, 0].tolist() == [0.5, 0.5] and problem.h.tolist() == [0.3, 0.3]


@numba.njit(cache=True)
def _background_rows(G, lower, upper, bound):
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = 1.0 if j == r + 1 else 0.0
        lower[r], upper[r] = -bound, bound


class BackgroundRows(qs.Limit):
    """A user limit whose composed function only the background test asks for."""

    row_kernel = staticmethod(_background_rows)

    def num_rows(self, context):
        return 3

    def row_kernel_args(self, context, dt):
        return (0.25,)


def test_a_new_function_compiles_in_the_background_while_the_builds_go_on(robot, tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 2)
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", True)
    (q, task), = states(robot, 1)
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    assembly = QPAssembly([qs.qp.VisualObjective(), qs.qp.DampingObjective(1e-3)],
                          [qs.JointVelocityLimit(robot), BackgroundRows()])
    first = [a.copy() for a in _arrays(assembly.build(ctx))]  # one by one (nothing to load)
    second = _arrays(assembly.build(ctx))  # asks for the compile: in a thread, this build one by one
    assert not assembly.composed
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a, b)
    composed.wait_for_compiles()
    third = _arrays(assembly.build(ctx))
    assert assembly.composed  # the next build after the compile uses the function
    for a, b in zip(first, third):
        np.testing.assert_array_equal(a, b)
    assert list(tmp_path.rglob("qpservo_composed_*.py"))  # its module is in the cache for the next process


def _arrays(problem):
    return [problem.H, problem.c, problem.G, problem.h_lower, problem.h, problem.lb, problem.ub]


def _python_rows(G, lower, upper, bound):  # a plain Python kernel: it fills in Python, never composed
    G[:] = 0.0
    G[0, 0] = 1.0
    lower[:], upper[:] = -bound, bound


class PythonKernelRows(qs.Limit):
    row_kernel = staticmethod(_python_rows)

    def num_rows(self, context):
        return 1

    def row_kernel_args(self, context, dt):
        return (0.3,)


def test_a_plain_python_kernel_fills_in_python_beside_the_composed_call(robot, made, monkeypatch):
    one_by_one, together = [], []
    for out, after in ((one_by_one, None), (together, 1)):
        monkeypatch.setattr(composed, "COMPOSE_AFTER", after)
        law = qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), PythonKernelRows()])
        for q, task in states(robot, 3):
            step = law.step(task, robot, q)
            out.append((step.q_dot, step.problem.G.copy(), step.problem.h.copy()))
    assert made and all(f is not None for f in made)  # the other terms composed around it
    for a, b in zip(one_by_one, together):
        for x, y in zip(a, b):
            np.testing.assert_array_equal(x, y)
    assert together[0][2][0] == 0.3


def test_a_failed_background_compile_warns_and_the_builds_go_on(robot, tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 2)
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", True)

    def broken(*args):
        raise RuntimeError("no compiler here")

    monkeypatch.setattr(composed, "_load", broken)
    (q, task), = states(robot, 1)
    ctx = StepContext(robot, q, task, dt=DT, gain=1.0)
    assembly = QPAssembly([qs.qp.VisualObjective()], [qs.JointVelocityLimit(robot), BackgroundRows(), Band()])
    first = assembly.build(ctx).G.copy()
    assembly.build(ctx)  # asks for the compile, which fails in its thread
    composed.wait_for_compiles()
    with pytest.warns(RuntimeWarning, match="no compiler here"):
        G = assembly.build(ctx).G
    np.testing.assert_array_equal(G, first)
    assert not assembly.composed
    np.testing.assert_array_equal(assembly.build(ctx).G, first)  # and on, one by one, without a warning


def _band_factory(bound):
    @numba.njit
    def band_rows(G, lower, upper, unused):  # one name for every bound: a factory's kernels
        for r in range(G.shape[0]):
            for j in range(G.shape[1]):
                G[r, j] = 1.0 if j == 0 else 0.0
            lower[r], upper[r] = -bound, bound

    class FactoryBand(qs.Limit):
        row_kernel = staticmethod(band_rows)

        def num_rows(self, context):
            return 1

        def row_kernel_args(self, context, dt):
            return (0.0,)

    return FactoryBand()


def test_kernels_of_one_name_from_a_factory_each_compose_their_own(robot, made, tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    (q, task), = states(robot, 1)
    for bound in (1e-3, 5e-2):
        law = qs.QPLaw(gain=20.0, dt=DT, limits=[_band_factory(bound)])
        step = law.step(task, robot, q)
        assert made[-1] is not None and step.problem.h.tolist() == [bound]  # composed, with its own kernel
        assert abs(step.q_dot[0]) <= bound + 1e-12
    assert not list(tmp_path.rglob("qpservo_composed_*.py"))  # not cached by name: compiled in memory


@numba.njit(cache=True)
def _offset_rows(G, lower, upper, bound, offset=0.0):  # a defaulted parameter
    for r in range(G.shape[0]):
        for j in range(G.shape[1]):
            G[r, j] = 1.0 if j == r else 0.0
        lower[r], upper[r] = offset - bound, offset + bound


class OffsetRows(qs.Limit):
    """Rows whose kernel has a defaulted parameter; ``more`` makes its arguments one longer."""

    row_kernel = staticmethod(_offset_rows)
    more = False

    def num_rows(self, context):
        return 2

    def row_kernel_args(self, context, dt):
        return (0.02, 0.01) if self.more else (0.02,)


def test_a_kernel_with_a_defaulted_parameter_composes(robot, made, monkeypatch):
    (q, task), = states(robot, 1)
    problems = []
    for after in (None, 1):
        monkeypatch.setattr(composed, "COMPOSE_AFTER", after)
        law = qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), OffsetRows()])
        problems.append([a.copy() for a in _arrays(law.step(task, robot, q).problem)])
    assert made[-1] is not None  # composed: the kernel called with the one argument it is given
    for a, b in zip(*problems):
        np.testing.assert_array_equal(a, b)


def test_a_composed_call_that_fails_warns_and_the_terms_fill_one_by_one(robot, made, tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    for name in ("_FUNCTIONS", "_BROKEN"):  # this process's state of the other tests, restored after
        monkeypatch.setattr(composed, name, type(getattr(composed, name))(getattr(composed, name)))
    (q, task), = states(robot, 1)
    limit = OffsetRows()
    law = qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), limit])
    law.step(task, robot, q)
    assert made[-1] is not None  # composed
    limit.more = True  # one argument more than the composed function takes
    with pytest.warns(RuntimeWarning, match="fill one by one"):
        step = law.step(task, robot, q)
    np.testing.assert_allclose(step.problem.h_lower[-2:], [-0.01, -0.01])  # this step's arguments
    np.testing.assert_allclose(step.problem.h[-2:], [0.03, 0.03])
    assert step.status == "optimal" and np.all(np.isfinite(step.q_dot))
    # its module is replaced by a marker naming the failing arguments' types; a new law (or process)
    # whose term was fixed has other types: it composes again
    assert list(tmp_path.rglob("qpservo_composed_*.failed")) and not list(tmp_path.rglob("qpservo_composed_*.py"))
    for name in ("_FUNCTIONS", "_BROKEN"):  # as a new process: only the cache directory knows
        monkeypatch.setattr(composed, name, type(getattr(composed, name))())
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", False)
    made.clear()
    fixed = qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), OffsetRows()])
    np.testing.assert_allclose(fixed.step(task, robot, q).problem.h[-2:], [0.02, 0.02])
    assert made[-1] is not None and not list(tmp_path.rglob("qpservo_composed_*.failed"))


class TextOffsetRows(OffsetRows):
    """Its offset passed as text (a user's mistake the kernel cannot type), or as a number once fixed."""

    text = True

    def row_kernel_args(self, context, dt):
        return ("0.02",) if self.text else (0.02,)


def test_a_failed_function_is_not_tried_again_for_the_same_arguments(robot, made, tmp_path, monkeypatch):
    monkeypatch.setenv("QPSERVO_CACHE", str(tmp_path))
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    monkeypatch.setattr(composed, "COMPOSE_IN_BACKGROUND", False)
    (q, task), = states(robot, 1)

    def step(text):
        limit = TextOffsetRows()
        limit.text = text
        made.clear()
        return qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), limit]).step(task, robot, q)

    for name in ("_FUNCTIONS", "_BROKEN"):
        monkeypatch.setattr(composed, name, type(getattr(composed, name))())
    with pytest.warns(RuntimeWarning, match="fill one by one"):
        with pytest.raises(TermDefinitionError, match="TextOffsetRows.row_kernel.*str"):  # nor one by one
            step(True)
    assert list(tmp_path.rglob("qpservo_composed_*.failed"))
    for name in ("_FUNCTIONS", "_BROKEN"):  # a new process
        monkeypatch.setattr(composed, name, type(getattr(composed, name))())
    with pytest.raises(TermDefinitionError):
        step(True)
    assert made == [None]  # the same types: not compiled again
    np.testing.assert_allclose(step(False).problem.h[-2:], [0.02, 0.02])
    assert made[-1] is not None  # the fixed term's types: composed


def test_a_loop_that_starts_passing_a_feedforward_keeps_its_compiled_step(robot, made, monkeypatch):
    """Without a feed-forward the visual term is given zeros, not None: the arguments' types stay, so
    the composed function is not compiled again (a stall of seconds) when desired_rate appears."""
    monkeypatch.setattr(composed, "COMPOSE_AFTER", 1)
    (q, task), = states(robot, 1)
    law = qs.QPLaw(gain=20.0, dt=DT, limits=[qs.JointVelocityLimit(robot), qs.FieldOfViewLimit(CAMERA)])
    plain = law.step(task, robot, q).q_dot
    function = made[-1]
    assert function is not None
    compiled = len(function.signatures)  # (other tests of this process may have compiled others)
    rate = np.full(task.dim, 0.01)
    fed = law.step(task, robot, q, desired_rate=rate).q_dot
    assert len(function.signatures) == compiled and np.abs(fed - plain).max() > 1e-6
    np.testing.assert_array_equal(law.step(task, robot, q, desired_rate=np.zeros(task.dim)).q_dot, plain)


@numba.njit
def two_parameter_rows(G, lower, upper, a, b):
    G[0, 0] = a
    lower[0], upper[0] = -b, b


def one_row_limit(name, kernel, args):
    """A user's limit class ``name`` of one row, ``row_kernel = kernel`` called with ``args``."""
    return type(name, (qs.Limit,), {"row_kernel": kernel, "num_rows": lambda self, context: 1,
                                     "row_kernel_args": lambda self, context, dt: args})


OneArgumentShort = one_row_limit("OneArgumentShort", staticmethod(two_parameter_rows), (1.0,))
# a function in the class body: a bound method of the instance, the term its first argument
KernelWithoutStaticmethod = one_row_limit("KernelWithoutStaticmethod", two_parameter_rows, (1.0, 0.5))
TextArgument = one_row_limit("TextArgument", staticmethod(two_parameter_rows), ("1.0", 0.5))


@pytest.mark.parametrize(("limit", "match"), [
    (OneArgumentShort, r"OneArgumentShort.row_kernel\(G, lower, upper, \*row_kernel_args\(context, dt\)\) failed "
                       r"with the 1 argument\(s\) row_kernel_args gave \(float\): its parameters do not take"),
    (KernelWithoutStaticmethod, r"staticmethod"),
    (TextArgument, r"\(str, float\): it does not compile for these types"),
])
@pytest.mark.parametrize("compose_after", [2, 1])
def test_a_user_kernel_that_does_not_take_its_arguments_is_named(robot, limit, match, compose_after, monkeypatch):
    """A user's kernel called with arguments it does not take raises TermDefinitionError naming the term,
    the kernel, the arguments' types and the likely mistake (it was numba's bare arity or typing error),
    whether the first step fills the terms one by one or composes them (a kernel without staticmethod
    ran composed, the term left out of its arguments, and was refused one by one)."""
    monkeypatch.setattr(composed, "COMPOSE_AFTER", compose_after)
    (q, task), = states(robot, 1)
    law = qs.QPLaw(gain=1.0, dt=DT, limits=[limit()])
    with pytest.raises(TermDefinitionError, match=match):
        law.step(task, robot, q)


class ShortObjective(qs.Objective):
    kernel = staticmethod(two_parameter_rows)  # (H, c, a) given: one short of (G, lower, upper, a, b)

    def kernel_args(self, context, dt):
        return (1.0,)


class RaisingRows(qs.Limit):
    """A kernel that takes its arguments and raises while it runs (a Python one: a user's bug)."""

    def row_kernel(self, G, lower, upper, a, b):
        raise TypeError("inside the kernel")

    def num_rows(self, context):
        return 1

    def row_kernel_args(self, context, dt):
        return (1.0, 0.5)


def test_an_objective_kernel_is_named_and_an_error_inside_a_kernel_passes_through(robot):
    (q, task), = states(robot, 1)
    with pytest.raises(TermDefinitionError, match=r"ShortObjective.kernel\(H, c, \*kernel_args\(context, dt\)\)"):
        qs.QPLaw(gain=1.0, dt=DT, objectives=[ShortObjective()]).step(task, robot, q)
    with pytest.raises(TypeError, match="^inside the kernel$") as info:
        qs.QPLaw(gain=1.0, dt=DT, limits=[RaisingRows()]).step(task, robot, q)
    assert not isinstance(info.value, TermDefinitionError)
