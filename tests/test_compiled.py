"""The opt-in torch.compile paths agree with the eager backends they fuse."""

from __future__ import annotations

import pytest
import torch

from spikerl import SpikingMLP, TSLIF


@pytest.mark.parametrize("backend,detach_reset", [("stbp", False), ("stbp", True), ("slayer", False)])
def test_compiled_backend_matches_eager(backend, detach_reset):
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
