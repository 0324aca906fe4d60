"""The fused (torch.compile) backends, the default, agree with the eager loops they fuse, and
fall back to them where compiling is unavailable."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest
import torch

from spikerl import SpikingMLP, TSLIF
from spikerl.backends.common import FusedOrEager, use_persistent_compile_cache


@pytest.mark.parametrize("backend,detach_reset", [("stbp", False), ("stbp", True), ("slayer", False)])
def test_compiled_backend_matches_eager(backend, detach_reset, compiled):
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

    spikes_e, grads_e = run(False)
    spikes_c, grads_c = run(True)
    assert 0.05 < spikes_e[0].mean() < 0.95
    for a, b in zip(spikes_e, spikes_c):
        assert torch.equal(a, b)
    assert any(g.abs().sum() > 0 for g in grads_e)
    for a, b in zip(grads_e, grads_c):
        torch.testing.assert_close(b, a, rtol=1e-5, atol=1e-6)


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


def run_child(tmp_path, **env) -> tuple[dict, str]:
    environment = {**os.environ, "TORCH_COMPILE_DISABLE": "0", "XDG_CACHE_HOME": str(tmp_path / "cache"), **env}
    environment.pop("TORCHINDUCTOR_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", CHILD], capture_output=True, text=True, env=environment,
                          timeout=600, check=True)
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_without_a_cpp_compiler_the_default_runs_eager_silently_with_the_same_spikes_and_gradient(tmp_path):
    result, stderr = run_child(tmp_path, CXX=str(tmp_path / "no-such-compiler"))
    assert result == {"equal": True, "compiled": False}  # bit for bit: the fallback is the eager loop itself
    assert stderr.strip() == ""  # silent: no warning, no traceback


def test_the_default_compiles_into_a_cache_folder_that_outlives_the_process(tmp_path):
    result, _ = run_child(tmp_path)
    assert result["compiled"] is True
    cache = tmp_path / "cache" / "spikerl" / "torchinductor"
    assert any(cache.rglob("*")), "nothing was written to the persistent compile cache"


def test_the_compile_cache_folder_is_the_users_choice_first(monkeypatch, tmp_path):
    monkeypatch.delenv("TORCHINDUCTOR_CACHE_DIR", raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    assert use_persistent_compile_cache() == str(tmp_path / "spikerl" / "torchinductor")
    monkeypatch.setenv("TORCHINDUCTOR_CACHE_DIR", str(tmp_path / "mine"))
    assert use_persistent_compile_cache() == str(tmp_path / "mine")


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
    environment = {**os.environ, "TORCH_COMPILE_DISABLE": "0", "XDG_CACHE_HOME": str(tmp_path / "cache")}
    environment.pop("TORCHINDUCTOR_CACHE_DIR", None)
    done = subprocess.run([sys.executable, "-c", MANY_T], capture_output=True, text=True, env=environment,
                          timeout=600, check=True)
    assert json.loads(done.stdout.strip().splitlines()[-1])["compiled_frames"] >= 10  # none sent back to eager
