"""The device option: the networks, the replay buffer and the updates on a CUDA device, the simulators on the host.

The CUDA tests run where a CUDA device is present and are skipped cleanly elsewhere.
"""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
import torch

from spikerl import SpikingMLP, TSLIF, uniform_encode
from spikerl.agents import DDPG, HDDPG, AgentConfig, load_agent
from spikerl.agents.config import resolve_device
from spikerl.randomness import draw

CUDA = torch.cuda.is_available()
needs_cuda = pytest.mark.skipif(not CUDA, reason="no CUDA device here")
TINY = {"actor_hidden": (16,), "critic_hidden": (16,), "batch_size": 16, "learning_starts": 32, "buffer_size": 500,
        "log_interval": 50}


@pytest.mark.parametrize("name, message", [("tpu", "device must be 'cpu', 'cuda', 'cuda:N' or 'auto', got 'tpu'"),
                                           ("cuda:x", "got 'cuda:x'"), (3, "got 3")])
def test_a_device_that_names_none_is_refused_by_name(name, message):
    with pytest.raises(ValueError, match=message):
        AgentConfig(device=name)


def test_a_cuda_device_this_machine_lacks_is_refused_when_the_agent_is_made():
    missing = f"cuda:{torch.cuda.device_count() if CUDA else 0}"
    config = AgentConfig(device=missing, **TINY)  # a config names a device, it may travel to a machine with one
    with pytest.raises(ValueError, match=f"device '{missing}' is not available here"):
        DDPG(gym.spaces.Box(-1, 1, (3,)), gym.spaces.Box(-1, 1, (1,)), config)


def test_auto_is_cuda_where_there_is_one_and_the_cpu_elsewhere():
    assert resolve_device("auto").type == ("cuda" if CUDA else "cpu")
    assert resolve_device("cpu") == torch.device("cpu")


def test_a_cpu_generator_feeds_any_device_with_the_numbers_it_gives_the_cpu():
    like = torch.zeros(2, 3)
    a = draw(torch.rand, (4, 5), torch.Generator().manual_seed(0), like)
    assert torch.equal(a, torch.rand((4, 5), generator=torch.Generator().manual_seed(0)))
    if CUDA:
        b = draw(torch.rand, (4, 5), torch.Generator().manual_seed(0), like.cuda())
        assert b.is_cuda and torch.equal(b.cpu(), a)


@needs_cuda
@pytest.mark.parametrize("backend, compile", [("bptt", False), ("stbp", False), ("slayer", False), ("stbp", True)])
def test_every_backend_runs_on_cuda_with_the_cpus_spikes_and_gradient(backend, compile, request):
    if compile:
        request.getfixturevalue("compiled")
    torch.manual_seed(0)
    net = SpikingMLP([6, 24, 3], TSLIF(0.5, 0.75, 0.5), backend=backend, compile=compile)
    with torch.no_grad():
        for layer in net.layers:
            layer.weight.mul_(3.0)
    spikes = uniform_encode(torch.rand(5, 6, generator=torch.Generator().manual_seed(1)), 7,
                            torch.Generator().manual_seed(2))
    upstream = torch.randn(7, 5, 3, generator=torch.Generator().manual_seed(3))

    def run(device: str):
        net.to(device).zero_grad()
        out = net(spikes.to(device))
        (out * upstream.to(device)).sum().backward()
        return out.cpu(), [p.grad.cpu() for p in net.parameters()]

    out_cpu, grads_cpu = run("cpu")
    out_cuda, grads_cuda = run("cuda")
    assert torch.equal(out_cpu, out_cuda)
    for a, b in zip(grads_cpu, grads_cuda):
        torch.testing.assert_close(b, a, rtol=1e-4, atol=1e-5)


@needs_cuda
@pytest.mark.parametrize("agent_class", [HDDPG, DDPG])
def test_an_agent_trains_on_cuda_and_its_checkpoint_loads_on_the_cpu(agent_class, tmp_path):
    env = gym.make("Pendulum-v1")
    agent = agent_class(env.observation_space, env.action_space, AgentConfig(device="cuda", **TINY))
    assert next(agent.actor.parameters()).is_cuda and agent.generator.device.type == "cuda"
    agent.learn(env, 120, progress_bar=False)
    assert agent.num_updates > 0 and agent.replay.states.is_cuda and agent.replay.sample(4, np.random.default_rng(0)).states.is_cuda
    agent.save(tmp_path / "a.pt")
    on_cpu = load_agent(tmp_path / "a.pt", device="cpu")
    assert not next(on_cpu.actor.parameters()).is_cuda
    observations = np.stack([env.observation_space.sample() for _ in range(4)])
    seeds = lambda: [torch.Generator().manual_seed(k) for k in range(4)]  # noqa: E731
    np.testing.assert_allclose(agent.predict(observations, generator=seeds())[0],
                               on_cpu.predict(observations, generator=seeds())[0], rtol=1e-5, atol=1e-6)
    again = load_agent(tmp_path / "a.pt")  # on its own device: the exact training state, generators included
    assert torch.equal(again.generator.get_state(), agent.generator.get_state())


def test_a_checkpoint_from_another_device_type_loads_with_fresh_generators(tmp_path):
    """A generator's state fits its device type only (a CUDA one is 16 bytes, a CPU one 5 056):
    across types the networks, optimizers and buffer load and the generators start from the seed."""
    from spikerl.agents.checkpoint import read_checkpoint, save_checkpoint

    env = gym.make("Pendulum-v1")
    agent = DDPG(env.observation_space, env.action_space, AgentConfig(**TINY))
    agent.learn(env, 60, progress_bar=False)
    agent.save(tmp_path / "cpu.pt")
    record, tensors = read_checkpoint(tmp_path / "cpu.pt")
    assert record["generator_device"] == "cpu"
    for key in ("generator", "predict_generator"):
        tensors[key] = torch.zeros(16, dtype=torch.uint8)  # the size of a CUDA generator's state
    save_checkpoint(tmp_path / "gpu.pt", {**record, "generator_device": "cuda"}, tensors)
    loaded = load_agent(tmp_path / "gpu.pt")
    assert loaded.num_timesteps == agent.num_timesteps and len(loaded.replay) == len(agent.replay)
    assert torch.equal(loaded.generator.get_state(), torch.Generator().manual_seed(agent.config.seed).get_state())
    for a, b in zip(loaded.actor.parameters(), agent.actor.parameters()):
        assert torch.equal(a, b)
