"""The suite runs the fused backends' torch.compile forms disabled, except where a test asks.

The library compiles the stbp and slayer loops by default. Each network shape, T, dtype and
neuron a test builds would compile anew (about 20 s cold, as on a fresh CI machine), so the
suite sets torch's own switch, ``TORCH_COMPILE_DISABLE`` (read once, when torch is imported;
child processes inherit it): the compiled functions then run their Python eagerly, which is the
same maths (tests/test_backends.py checks both storage plans step for step). The tests that
compare the compiled kernels with the eager ones run them in fresh child processes with the
switch off (tests/test_compiled.py): once dynamo has seen a function disabled it skips it for
the rest of the process.
"""

from __future__ import annotations

import os

os.environ.setdefault("TORCH_COMPILE_DISABLE", "1")  # before any test module imports torch
