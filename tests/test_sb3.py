"""spikerl.integrations.sb3: the spiking actor as a Stable-Baselines3 TD3/DDPG policy."""

from __future__ import annotations

import numpy as np
import pytest
import torch

sb3 = pytest.importorskip("stable_baselines3")

import gymnasium as gym
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.evaluation import evaluate_policy
from stable_baselines3.common.monitor import Monitor

from spikerl.agents import SpikingActor
from toy_envs import FarOffEnv
from spikerl.coding import BoxActionMap, BoxNormalizer, RunningNormalizer, rate_decode, uniform_encode
from spikerl.deploy import deployment_metadata, load_nir, nir_metadata, save_nir
from spikerl.integrations.sb3 import SpikingTD3Policy, as_agent, make_normalizer
from spikerl.neurons import TSLIF

TINY = dict(time_steps=3, backend="stbp", hidden=[16], net_arch=[16], observation_population=3, action_population=2)
OBS = np.array([[1.0, 0.0, 0.3], [0.5, -0.8, -2.0], [-0.2, 0.98, 7.5], [0.0, -1.0, -8.0]], dtype=np.float32)


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1", max_episode_steps=50)


def td3(seed: int = 0, **policy_kwargs) -> "sb3.TD3":
    return sb3.TD3(SpikingTD3Policy, pendulum(), seed=seed, learning_starts=40, batch_size=16, buffer_size=500,
                   device="cpu", policy_kwargs={**TINY, **policy_kwargs})


class CountSteps(BaseCallback):
    def __init__(self) -> None:
        super().__init__()
        self.calls = 0

    def _on_step(self) -> bool:
        self.calls += 1
        return True


@pytest.fixture(scope="module")
def trained():
    """A TD3 model with the spiking policy after 200 steps (160 updates), its callback and first actor."""
    model = td3(seed=0)
    initial = {k: v.clone() for k, v in model.policy.actor.state_dict().items()}
    callback = CountSteps()
    model.learn(200, callback=callback)
    return model, callback, initial


def test_td3_learns_saves_loads_and_predicts_the_same(trained, tmp_path):
    model, callback, initial = trained
    assert model.num_timesteps == 200 and callback.calls == 200
    moved = [k for k, v in model.policy.actor.state_dict().items() if not torch.equal(v, initial[k])]
    assert moved, "the spiking actor's parameters did not change in 160 updates"
    assert all(torch.isfinite(p).all() for p in model.policy.parameters())

    model.save(tmp_path / "model.zip")
    loaded = sb3.TD3.load(tmp_path / "model.zip", device="cpu")
    assert isinstance(loaded.policy, SpikingTD3Policy) and loaded.policy.settings == model.policy.settings
    for key, value in model.policy.state_dict().items():
        other = loaded.policy.state_dict()[key]
        assert (torch.equal(value["encoder_generator"], other["encoder_generator"]) if key == "_extra_state"
                else torch.equal(value, other)), key
    # the generator state came back with the parameters: the next encodings are the same ones
    first, _ = model.predict(OBS, deterministic=True)
    again, _ = loaded.predict(OBS, deterministic=True)
    np.testing.assert_array_equal(first, again)
    assert first.shape == (len(OBS), 1) and np.all(np.abs(first) <= 2.0)
    model.policy.seed_encoder(7)
    loaded.policy.seed_encoder(7)
    np.testing.assert_array_equal(model.predict(OBS, deterministic=True)[0], loaded.predict(OBS, deterministic=True)[0])

    # the policy on its own (SB3's BasePolicy.save/load) rebuilds the same actor too
    model.policy.save(tmp_path / "policy.pt")
    policy = SpikingTD3Policy.load(tmp_path / "policy.pt", device="cpu")
    model.policy.seed_encoder(3)
    policy.seed_encoder(3)
    np.testing.assert_array_equal(model.predict(OBS, deterministic=True)[0], policy.predict(OBS, deterministic=True)[0])

    loaded.policy.seed_encoder(0)
    mean, std = evaluate_policy(loaded, Monitor(pendulum()), n_eval_episodes=2, deterministic=True)
    assert np.isfinite(mean) and np.isfinite(std)


def test_seeded_runs_repeat_and_ddpg_takes_the_same_policy():
    # SB3 seeds torch's and numpy's global RNGs (its target noise, its minibatches) when it builds
    # a model, so a run repeats when it is built and trained in one go
    runs = [td3(seed=1).learn(80) for _ in range(2)]
    first, second = (m.policy.state_dict() for m in runs)
    assert torch.equal(first["_extra_state"]["encoder_generator"], second["_extra_state"]["encoder_generator"])
    assert all(torch.equal(first[k], second[k]) for k in first if k != "_extra_state")

    ddpg = sb3.DDPG(SpikingTD3Policy, pendulum(), seed=0, learning_starts=20, batch_size=8, buffer_size=200,
                    device="cpu", policy_kwargs=TINY)
    ddpg.learn(40)
    assert ddpg.policy.critic.n_critics == 1 and ddpg.num_timesteps == 40


@pytest.mark.parametrize("backend", ["stbp", "bptt", "slayer"])
def test_actor_gradients_equal_the_agents_spiking_actor(backend):
    # a 2-d action Box that is not [-1, 1]: the channel order and SB3's squashing both matter
    observation_space = gym.spaces.Box(np.array([-1, -1, 0], np.float32), np.array([1, 1, 5], np.float32))
    action_space = gym.spaces.Box(np.array([-2, 0], np.float32), np.array([2, 1], np.float32))
    settings = dict(TINY, backend=backend, hidden=[12, 8])
    policy = SpikingTD3Policy(observation_space, action_space, lambda _: 1e-3, encoder_seed=0, **settings)
    normalizer = make_normalizer(observation_space, policy.settings)
    torch.manual_seed(5)
    reference = SpikingActor([normalizer.num_channels, 12, 8, 8], TSLIF(), backend, time_steps=3)
    policy.actor.spiking.load_state_dict(reference.state_dict())

    observation_space.seed(0)
    obs = torch.as_tensor(np.stack([observation_space.sample() for _ in range(32)]))
    states = normalizer(obs).to(torch.float32)
    expected = BoxActionMap(-np.ones(2), np.ones(2), population=2)(reference(states, torch.Generator().manual_seed(3)))
    policy.seed_encoder(3)
    actions = policy.actor(obs)
    torch.testing.assert_close(actions, expected, rtol=0, atol=0)

    # one actor step's loss, TD3's: −Q₁(s, μ(s)) of the policy's own critic
    expected_grads = torch.autograd.grad(-policy.critic.q1_forward(obs, expected).mean(), list(reference.parameters()))
    grads = torch.autograd.grad(-policy.critic.q1_forward(obs, actions).mean(), list(policy.actor.parameters()))
    assert len(grads) == len(expected_grads) == 6
    # the same operations on the same CPU tensors: equal exactly, not only to float tolerance
    for grad, expected_grad in zip(grads, expected_grads):
        torch.testing.assert_close(grad, expected_grad, rtol=0, atol=0)
    assert any(bool(g.abs().sum() > 0) for g in grads), "vacuous: every gradient is zero"


def test_trained_actor_exports_to_nir_and_round_trips(trained, tmp_path):
    model = trained[0]
    agent = as_agent(model)
    assert agent.actor is model.policy.actor.spiking and agent.spiking
    # the call that exports our own agents' actors (python -m mav_nav export)
    metadata = deployment_metadata(agent.config.time_steps, agent.normalizer, agent.action_map)
    save_nir(agent.actor.net, tmp_path / "actor.nir", dt=1e-3, metadata=metadata)
    net = load_nir(tmp_path / "actor.nir")
    record = nir_metadata(tmp_path / "actor.nir")
    assert record["time_steps"] == 3 and record["encoding"]["normalizer"]["name"] == "population"
    assert record["action_map"]["low"] == [-2.0] and record["action_map"]["high"] == [2.0]
    assert list(net.sizes) == list(agent.actor.net.sizes) == [9, 16, 4]

    # the deployed chain — normalizer, encoder, the NIR network, decoder, action map — acts as SB3's model
    generator = torch.Generator().manual_seed(11)
    spikes = uniform_encode(agent.normalizer(OBS).to(torch.float32), 3, generator)
    with torch.no_grad():
        assert torch.equal(net(spikes), agent.actor.net(spikes))
        deployed = agent.action_map(rate_decode(net(spikes))).numpy()
    model.policy.seed_encoder(11)
    np.testing.assert_allclose(model.predict(OBS, deterministic=True)[0], deployed, rtol=0, atol=1e-6)


BOX = gym.spaces.Box(-1.0, 1.0, (3,), np.float32)


@pytest.mark.parametrize(
    "observation_space, action_space, kwargs, error, message",
    [
        (gym.spaces.Box(-np.inf, np.inf, (3,), np.float32), BOX, {},
         ValueError, r"observation_space must be a bounded Box .*got Box\(-inf, inf.*dims \[0, 1, 2\] have infinite bounds\. "
                     r"Wrap the env in SB3's VecNormalize\(venv, clip_obs=c\) and pass normalizer=BoxNormalizer"),
        (gym.spaces.Box(-np.inf, np.inf, (3,), np.float32), BOX, {"normalizer": RunningNormalizer(3)},
         ValueError, r"normalizer must be a fixed coding, got an adaptive RunningNormalizer"),
        (gym.spaces.Box(-np.inf, np.inf, (3,), np.float32), BOX, {"normalizer": BoxNormalizer([-1.0], [1.0])},
         ValueError, r"normalizer does not take observations of Box\(-inf, inf, \(3,\), float32\): observation must have 1 values"),
        (BOX, gym.spaces.Discrete(3), {}, TypeError, r"action_space must be a gymnasium Box, got Discrete\(3\)"),
        (gym.spaces.Discrete(3), BOX, {}, TypeError, r"observation_space must be a gymnasium Box, got Discrete\(3\)"),
        (BOX, gym.spaces.Box(-np.inf, np.inf, (1,), np.float32), {}, ValueError, r"action_space must be a bounded Box"),
        (BOX, BOX, {"backend": "nope"}, ValueError,
         r"backend must be one of the registered backends \[.*'stbp'.*\], got 'nope'"),
        (BOX, BOX, {"time_steps": 0}, ValueError, r"time_steps must be an int >= 1, got 0"),
        (BOX, BOX, {"net_arch": {"pi": [8], "qf": [8]}}, ValueError, r"net_arch sizes the critics only; set the spiking actor's widths with hidden=, not net_arch\['pi'\]"),
        (BOX, BOX, {"share_features_extractor": True}, ValueError, r"share_features_extractor must be False"),
    ],
)
def test_refusals_name_argument_expected_and_received(observation_space, action_space, kwargs, error, message):
    with pytest.raises(error, match=r"^SpikingTD3Policy: " + message):
        SpikingTD3Policy(observation_space, action_space, lambda _: 1e-3, **kwargs)


def test_unknown_backend_is_refused_through_sb3():
    with pytest.raises(ValueError, match=r"SpikingTD3Policy: backend must be one of the registered backends .* got 'nope'"):
        sb3.TD3(SpikingTD3Policy, pendulum(), device="cpu", policy_kwargs=dict(backend="nope"))


def test_an_unbounded_task_trains_through_vecnormalize_with_a_normalizer_of_its_clip_range(tmp_path):
    from stable_baselines3.common.vec_env import DummyVecEnv, VecNormalize

    from spikerl.integrations.sb3_checkpoint import load_model, save_model

    venv = VecNormalize(DummyVecEnv([FarOffEnv]), clip_obs=4.0, norm_reward=False)
    clip_range = BoxNormalizer(np.full(3, -4.0), np.full(3, 4.0))
    model = sb3.TD3(SpikingTD3Policy, venv, learning_starts=20, batch_size=8, buffer_size=200, seed=0, device="cpu",
                    policy_kwargs=dict(TINY, normalizer=clip_range))
    model.learn(40)
    assert model.policy.actor.normalizer is clip_range and model.policy.actor_target.normalizer is clip_range
    loaded = load_model(save_model(model, tmp_path / "m.safetensors"), device="cpu")
    assert loaded.policy.actor.normalizer.spec() == clip_range.spec()
    model.save(tmp_path / "m.zip")
    assert sb3.TD3.load(tmp_path / "m.zip", device="cpu").policy.actor.normalizer.spec() == clip_range.spec()


def test_a_regular_encoder_makes_the_sb3_spiking_actor_deterministic():
    model = sb3.TD3(SpikingTD3Policy, pendulum(), device="cpu", policy_kwargs=dict(TINY, encoder="regular", compile=False))
    assert model.policy.actor.spiking.encoder == "regular" and model.policy.settings.agent_config().encoder == "regular"
    model.policy.seed_encoder(1)
    first = model.predict(OBS, deterministic=True)[0]
    model.policy.seed_encoder(2)
    np.testing.assert_array_equal(model.predict(OBS, deterministic=True)[0], first)
