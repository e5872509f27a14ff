"""Shared test factories."""

import os

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402


@pytest.fixture
def made(monkeypatch):
    """The functions :func:`qpservo.qp.composed.compose` returns during the test, in order."""
    from qpservo.qp import composed

    out = []
    compose = composed.compose

    def spy(*args):
        out.append(compose(*args))
        return out[-1]

    monkeypatch.setattr(composed, "compose", spy)
    return out
