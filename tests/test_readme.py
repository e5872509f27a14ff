"""The README's Python examples run and do what they say."""

import re
from pathlib import Path

import numpy as np

README = Path(__file__).resolve().parents[1] / "README.md"


def python_blocks():
    return re.findall(r"```python\n(.*?)```", README.read_text(), flags=re.S)


def test_readme_starts_with_the_two_commands():
    text = README.read_text()
    first_block = re.search(r"```bash\n(.*?)```", text, flags=re.S).group(1).strip().splitlines()
    assert first_block == ['pip install -e . && qpservo demo', 'pip install -e ".[test]" && python -m pytest -q']
    ci = (README.parent / ".ci" / "run").read_text()
    assert 'pip install -q -e ".[test]"' in ci and "pytest -q" in ci


def test_readme_qp_example_converges_inside_its_limits():
    ns = {}
    exec(python_blocks()[0], ns)
    robot, task, step = ns["robot"], ns["task"], ns["step"]
    assert step.status == "optimal"
    assert np.max(np.abs(task.error())) * 600 < 0.5  # [px]
    assert np.all(ns["q"] >= robot.q_min) and np.all(ns["q"] <= robot.q_max)


def test_readme_classic_example_is_the_visp_tutorial():
    ns = {}
    exec(python_blocks()[1], ns)
    e = ns["task"].error()
    assert e @ e < 1e-3
    np.testing.assert_allclose(ns["v"].shape, (6,))
