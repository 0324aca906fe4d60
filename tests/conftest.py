"""The suite runs the fused backends' torch.compile forms disabled, except where a test asks.

The library compiles the stbp and slayer loops by default. Each network shape, T, dtype and
neuron a test builds would compile anew (about 20 s cold, as on a fresh CI machine), so the
suite sets torch's own switch, ``TORCH_COMPILE_DISABLE`` (read once, when torch is imported;
child processes inherit it): the compiled functions then run their Python eagerly, which is the
same maths (tests/test_backends.py checks both storage plans step for step). Tests that compare
the compiled kernels with the eager ones take the ``compiled`` fixture, which turns it back on.
"""

from __future__ import annotations

import os

os.environ.setdefault("TORCH_COMPILE_DISABLE", "1")

import pytest  # noqa: E402
import torch  # noqa: E402


@pytest.fixture
def compiled(monkeypatch):
    """torch.compile enabled for this test (and for the child processes it starts)."""
    monkeypatch.setenv("TORCH_COMPILE_DISABLE", "0")
    with torch._dynamo.config.patch(disable=False):
        yield

