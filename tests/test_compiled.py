"""The fused (torch.compile) backends, the default, agree with the eager loops they fuse, and
fall back to them where compiling is unavailable."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from spikerl import SpikingMLP, TSLIF
from spikerl.backends.common import FusedOrEager, use_persistent_compile_cache


# Tests that compile run in fresh child processes: in this suite torch.compile is disabled
# (tests/conftest.py), and once dynamo has seen a function disabled it skips it for the rest of
# the process, so an in-process "compiled" run would compare the eager loop with itself.
def run_script(script: str, cache: Path, *args: str, **env: str) -> tuple[dict, str]:
    """Run ``script`` in a fresh Python with compiling on and inductor's cache under ``cache``; its
    last stdout line as JSON, and its stderr."""
    environment = {**os.environ, "TORCH_COMPILE_DISABLE": "0", "XDG_CACHE_HOME": str(cache), **env}
    environment.pop("TORCHINDUCTOR_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", script, *args], capture_output=True, text=True, env=environment,
                          timeout=600, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


MATCH = """
import json, sys, torch
from torch._dynamo.utils import counters
from spikerl import SpikingMLP, TSLIF
backend, detach_reset = sys.argv[1], sys.argv[2] == "detached"
generator = torch.Generator().manual_seed(0)
torch.manual_seed(0)
net = SpikingMLP([6, 24, 3], TSLIF(0.5, 0.75, 0.5, detach_reset=detach_reset), backend=backend)
with torch.no_grad():
    for layer in net.layers:
        layer.weight.mul_(3.0)  # make the neurons fire
x = (torch.rand(7, 5, 6, generator=generator) < 0.5).float()
upstream = torch.randn(7, 5, 3, generator=generator)
def run(compile):
    net.compile = compile
    net.zero_grad()
    spikes = net.layer_spikes(x)
    (spikes[-1] * upstream).sum().backward()
    return spikes, [p.grad.clone() for p in net.parameters()]
(spikes_e, grads_e), (spikes_c, grads_c) = run(False), run(True)
print(json.dumps({"firing": spikes_e[0].mean().item(), "spikes_equal": all(torch.equal(a, b) for a, b in zip(spikes_e, spikes_c)),
                  "grad_sum": sum(g.abs().sum().item() for g in grads_e),
                  "grads_close": all(torch.allclose(b, a, rtol=1e-5, atol=1e-6) for a, b in zip(grads_e, grads_c)),
                  "compiled_frames": counters["frames"]["ok"]}))
"""


@pytest.fixture(scope="module")
def compile_cache(tmp_path_factory) -> Path:
    """One inductor cache for the module's children: the later ones reuse what the first compiled."""
    return tmp_path_factory.mktemp("compile-cache")


@pytest.mark.parametrize("backend,reset", [("stbp", "attached"), ("stbp", "detached"), ("slayer", "attached")])
def test_compiled_backend_matches_eager(backend, reset, compile_cache):
    result, _ = run_script(MATCH, compile_cache, backend, reset)
    assert result["compiled_frames"] > 0  # the fused form really ran compiled
    assert 0.05 < result["firing"] < 0.95 and result["grad_sum"] > 0
    assert result["spikes_equal"] and result["grads_close"]


# A child process: a fresh torch compiles for real (nothing cached in this process), so what it
# prints is the default network's behaviour on a machine configured as the test sets it up.
CHILD = """
import json, torch
from spikerl import SpikingMLP, TSLIF
from spikerl.backends.common import fused, tslif_fire, tslif_fire_eagerly
torch.manual_seed(0)
net = SpikingMLP([6, 24, 3], TSLIF(0.5, 0.75, 0.5))  # the defaults: stbp, fused
with torch.no_grad():
    for layer in net.layers:
        layer.weight.mul_(3.0)
x = (torch.rand(7, 5, 6, generator=torch.Generator().manual_seed(1)) < 0.5).float()
def run(compile):
    net.compile = compile
    net.zero_grad()
    spikes = net.layer_spikes(x)
    (spikes[-1] * torch.linspace(-1, 1, 3)).sum().backward()
    return [s.tolist() for s in spikes], [p.grad.tolist() for p in net.parameters()]
default, eager = run(True), run(False)
print(json.dumps({"equal": default == eager, "compiled": fused(tslif_fire, tslif_fire_eagerly).available}))
"""


def test_without_a_cpp_compiler_the_default_runs_eager_silently_with_the_same_spikes_and_gradient(tmp_path):
    result, stderr = run_script(CHILD, tmp_path / "cache", CXX=str(tmp_path / "no-such-compiler"))
    assert result == {"equal": True, "compiled": False}  # bit for bit: the fallback is the eager loop itself
    assert stderr.strip() == ""  # silent: no warning, no traceback


def test_the_default_compiles_into_a_cache_folder_that_outlives_the_process(tmp_path):
    result, _ = run_script(CHILD, tmp_path / "cache")
    assert result["compiled"] is True
    cache = tmp_path / "cache" / "spikerl" / "torchinductor"
    assert any(cache.rglob("*")), "nothing was written to the persistent compile cache"


def test_the_compile_cache_folder_is_the_users_choice_first(monkeypatch, tmp_path):
    monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert use_persistent_compile_cache() == str(tmp_path / "spikerl" / "torchinductor")
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "mine"))
    assert use_persistent_compile_cache() == str(tmp_path / "mine")


AGENT_FIRST = """
import json, os
import numpy as np
from gymnasium import spaces
from spikerl.agents import HDDPG
HDDPG(spaces.Box(-1, 1, (3,), np.float32), spaces.Box(-1, 1, (1,), np.float32), actor_hidden=(8,), critic_hidden=(8,))
print(json.dumps({"cache": os.environ.get("TORCHINDUCTOR_CACHE_DIR")}))
"""


def test_a_process_whose_first_torch_work_is_an_agent_compiles_into_the_persistent_cache(tmp_path):
    # the agent's fused Adam would otherwise point inductor at the temp folder before any
    # spiking layer asks for the persistent one
    result, _ = run_script(AGENT_FIRST, tmp_path)
    assert result["cache"] == str(tmp_path / "spikerl" / "torchinductor")


def test_a_failure_the_eager_loop_shares_is_raised_not_swallowed():
    def broken(*args):
        raise ValueError("bad input")

    wrapper = FusedOrEager(broken, broken)
    with pytest.raises(ValueError, match="bad input"):
        wrapper(torch.zeros(1))
    assert wrapper.available  # a shared failure says nothing about the compiler


MANY_T = """
import json, torch
from torch._dynamo.utils import counters
from spikerl import SpikingMLP, TSLIF
net = SpikingMLP([3, 4, 2], TSLIF(0.5, 0.75, 0.5))
with torch.no_grad():
    for steps in range(1, 11):
        net((torch.rand(steps, 2, 3, generator=torch.Generator().manual_seed(steps)) < 0.5).float())
print(json.dumps({"compiled_frames": counters["frames"]["ok"]}))
"""


def test_many_time_steps_in_one_process_stay_compiled(tmp_path):
    """Every T unrolls to a graph of its own; past dynamo's default limit of 8 graphs per function
    the fused forward would run eagerly (a fresh process: one where dynamo has seen the function
    disabled, as in this suite, skips it for good)."""
    result, _ = run_script(MANY_T, tmp_path / "cache")
    assert result["compiled_frames"] >= 10  # none sent back to eager
