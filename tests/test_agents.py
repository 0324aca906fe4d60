"""HDDPG / DDPG: reproducibility, exact resume, the update's pieces, refusals and failure modes."""

from __future__ import annotations

import copy
import json

import gymnasium as gym
import numpy as np
import pytest
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from hypothesis import given, settings
from hypothesis import strategies as st

import safetensors.torch

import spikerl.agents.agent as agent_module
from toy_envs import FarOffEnv
from spikerl.agents.checkpoint import CheckpointError, read_checkpoint
from spikerl.agents import (CRITIC_OBSERVATION_KEY, DDPG, HDDPG, AgentConfig, actor_loss, clipped_double_q, critic_loss, inverted_gradients,
                           smoothed_rates, soft_update_, td_target)

TINY = dict(actor_hidden=(16,), critic_hidden=(16,), batch_size=16, learning_starts=32, log_interval=25,
            time_steps=3, actor_lr=1e-3, critic_lr=1e-3, buffer_size=1000)


def pendulum(steps: int = 25) -> gym.Env:
    return gym.make("Pendulum-v1", max_episode_steps=steps)


class CounterEnv(gym.Env):
    """obs = t/length; an episode ends after ``length`` steps, by termination or by truncation."""

    def __init__(self, length: int = 5, terminate: bool = False, bad: str | None = None, bad_at: int = 3):
        self.observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.length, self.terminate, self.bad, self.bad_at = length, terminate, bad, bad_at
        self.t = 0

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.array([0.0], np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.array([self.t / self.length], np.float32)
        reward = 1.0
        if self.bad == "obs" and self.t == self.bad_at:
            obs[0] = np.nan
        if self.bad == "reward" and self.t == self.bad_at:
            reward = float("inf")
        end = self.t >= self.length
        return obs, reward, end and self.terminate, end and not self.terminate, {}


def make(cls, env, **kw):
    return cls(env.observation_space, env.action_space, AgentConfig(**{**TINY, **kw}))


def rows(path, kind):
    return [r for r in map(json.loads, open(path)) if r["kind"] == kind]


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_same_seed_gives_identical_losses(cls, tmp_path):
    for name in ("a", "b"):
        make(cls, pendulum(), seed=3).learn(pendulum(), 150, log_path=tmp_path / f"{name}.jsonl", progress_bar=False)
    a, b = rows(tmp_path / "a.jsonl", "train"), rows(tmp_path / "b.jsonl", "train")
    assert len(a) >= 3 and "critic_loss" in a[-1]
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra.get("critic_loss") == rb.get("critic_loss") and ra.get("actor_loss") == rb.get("actor_loss")
    make(cls, pendulum(), seed=4).learn(pendulum(), 150, log_path=tmp_path / "c.jsonl", progress_bar=False)
    assert rows(tmp_path / "c.jsonl", "train")[-1]["critic_loss"] != a[-1]["critic_loss"]


TD3 = dict(twin_critics=True, target_noise_std=0.1, policy_delay=2)
RUNNING = dict(observation_normalizer="running")


@pytest.mark.parametrize("options", [{}, TD3, RUNNING], ids=["ddpg-update", "td3-update", "running-normalizer"])
@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_resume_equals_uninterrupted_run(cls, options, tmp_path):
    whole = make(cls, pendulum(), seed=1, **options).learn(pendulum(), 100, progress_bar=False)
    first = make(cls, pendulum(), seed=1, **options).learn(pendulum(), 50, progress_bar=False)
    first.save(tmp_path / "ckpt.pt")
    resumed = cls.load(tmp_path / "ckpt.pt").learn(pendulum(), 50, progress_bar=False)
    assert resumed.num_timesteps == whole.num_timesteps == 100
    assert resumed.num_updates == whole.num_updates > 0
    for name, module in whole._modules().items():
        for (key, p), q in zip(module.state_dict().items(), resumed._modules()[name].state_dict().values()):
            assert torch.equal(p, q), f"{name}.{key} differs after resume"
    for a, b in zip(whole.actor_optimizer.state_dict()["state"].values(), resumed.actor_optimizer.state_dict()["state"].values()):
        assert torch.equal(a["exp_avg"], b["exp_avg"]) and torch.equal(a["exp_avg_sq"], b["exp_avg_sq"])
    assert torch.equal(whole.generator.get_state(), resumed.generator.get_state())
    assert whole.rng.bit_generator.state == resumed.rng.bit_generator.state
    np.testing.assert_array_equal(whole.replay.states[:100], resumed.replay.states[:100])
    assert whole.normalizer.spec() == resumed.normalizer.spec()


def test_td_target_terminated_and_truncated():
    rewards = torch.tensor([1.0, 2.0, -1.0])
    terminated = torch.tensor([0.0, 1.0, 0.0])  # the third is a truncated step: it bootstraps
    next_q = torch.tensor([10.0, 10.0, 4.0])
    assert torch.allclose(td_target(rewards, terminated, next_q, 0.5), torch.tensor([6.0, 2.0, 1.0]))


def test_losses_on_hand_numbers():
    q, target = torch.tensor([1.0, 3.0]), torch.tensor([2.0, 0.0])
    assert critic_loss(q, target).item() == pytest.approx((1 + 9) / 2)
    assert actor_loss(torch.tensor([2.0, 4.0])).item() == pytest.approx(-3.0)


def test_soft_update_on_hand_numbers():
    target, source = torch.nn.Linear(1, 1), torch.nn.Linear(1, 1)
    with torch.no_grad():
        target.weight.fill_(1.0), target.bias.fill_(0.0), source.weight.fill_(3.0), source.bias.fill_(10.0)
    soft_update_(target, source, 0.25)
    assert target.weight.item() == pytest.approx(1.5) and target.bias.item() == pytest.approx(2.5)


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(-1e3, 1e3), st.floats(-1e3, 1e3)), min_size=1, max_size=8))
def test_clipped_double_q_is_the_smaller_value_per_sample(pairs):
    a, b = (torch.tensor(column, dtype=torch.float64) for column in zip(*pairs))
    smaller = clipped_double_q(a, b)
    assert torch.equal(smaller, clipped_double_q(b, a))
    assert bool(((smaller == a) | (smaller == b)).all()) and bool((smaller <= a).all() and (smaller <= b).all())


@settings(max_examples=100, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=16), st.floats(0.0, 2.0), st.floats(0.0, 0.5),
       st.integers(0, 2**31 - 1))
def test_smoothed_rates_stay_rates_and_move_at_most_the_clip(rates, std, clip, seed):
    rates = torch.tensor(rates)
    smoothed = smoothed_rates(rates, std, clip, torch.Generator().manual_seed(seed))
    assert bool(((smoothed >= 0) & (smoothed <= 1)).all())
    assert bool(((smoothed - rates).abs() <= clip + 1e-6).all())


@settings(max_examples=100, deadline=None)
@given(st.lists(st.tuples(st.floats(0.0, 1.0), st.floats(-1e3, 1e3)), min_size=1, max_size=16))
def test_inverted_gradients_scale_each_push_by_the_room_left_to_its_bound(pairs):
    rates = torch.tensor([r for r, _ in pairs], requires_grad=True)
    grad = torch.tensor([g for _, g in pairs])
    out = inverted_gradients(rates)
    assert torch.equal(out, rates)  # the identity forward
    out.backward(grad)
    expected = torch.where(grad < 0, grad * (1 - rates.detach()), grad * rates.detach())
    assert torch.allclose(rates.grad, expected)
    assert bool((rates.grad.abs() <= grad.abs()).all()) and bool((rates.grad * grad >= 0).all())


def test_inverted_gradients_drop_the_push_past_a_bound_and_keep_the_push_back():
    pinned = torch.tensor([1.0, 1.0, 0.0, 0.0], requires_grad=True)
    # dL/d(rate) < 0: a descent step moves the rate up; > 0: down
    inverted_gradients(pinned).backward(torch.tensor([-2.0, 2.0, 2.0, -2.0]))  # up, down, down, up
    assert pinned.grad.tolist() == [0.0, 2.0, 0.0, -2.0]
    with pytest.raises(TypeError, match="invert_gradients must be a bool, got 1"):
        AgentConfig(invert_gradients=1)


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
@pytest.mark.parametrize("invert", [False, True])
def test_invert_gradients_stands_between_the_actor_and_the_critic_in_the_actor_update(cls, invert, monkeypatch):
    # a stand-in that cuts the gradient (to zeros: the loss still has a graph to run backward
    # through): if its output is what the critic reads, the actor cannot move
    monkeypatch.setattr(agent_module, "inverted_gradients", lambda rates: rates * 0 + rates.detach())
    env = pendulum()
    agent = make(cls, env, invert_gradients=invert, learning_starts=10**6)
    agent.learn(env, 40, progress_bar=False)
    before = copy.deepcopy(agent.actor.state_dict())
    assert "actor_loss" in agent.train_step()
    moved = any(not torch.equal(v, agent.actor.state_dict()[k]) for k, v in before.items())
    assert moved is not invert


def _constant_output(critic: torch.nn.Module, value: float) -> None:
    with torch.no_grad():
        critic.net[-1].weight.zero_()
        critic.net[-1].bias.fill_(value)


@pytest.mark.parametrize("twin_value, expected_next_q", [(2.0, 2.0), (8.0, 5.0)])
def test_twin_critics_bootstrap_from_the_smaller_target_and_both_fit_it(twin_value, expected_next_q):
    env = pendulum()
    agent = make(DDPG, env, twin_critics=True, learning_starts=10**6)
    agent.learn(env, 40, progress_bar=False)  # fills the buffer, no update yet
    _constant_output(agent.critic_target, 5.0)
    _constant_output(agent.twin_critic_target, twin_value)
    batch = agent.replay.sample(agent.config.batch_size, copy.deepcopy(agent.rng))  # the batch train_step draws
    target = batch.rewards + agent.config.gamma * expected_next_q * (1 - batch.terminated)
    with torch.no_grad():
        expected = (critic_loss(agent.critic(batch.states, batch.rates), target)
                    + critic_loss(agent.twin_critic(batch.states, batch.rates), target)).item()
    twin_before = [p.clone() for p in agent.twin_critic.parameters()]
    row = agent.train_step()
    assert row["critic_loss"] == pytest.approx(expected, rel=1e-6)
    assert any(not torch.equal(a, b) for a, b in zip(twin_before, agent.twin_critic.parameters()))


def test_policy_delay_updates_the_actor_and_targets_on_every_dth_critic_update(tmp_path):
    env = pendulum()
    agent = make(DDPG, env, policy_delay=3, learning_starts=10**6)
    agent.learn(env, 40, progress_bar=False)
    moved = []
    for _ in range(6):
        actor, target, critic = (copy.deepcopy(m.state_dict()) for m in (agent.actor, agent.actor_target, agent.critic))
        row = agent.train_step()
        changed = [any(not torch.equal(v, m.state_dict()[k]) for k, v in before.items())
                   for before, m in ((actor, agent.actor), (target, agent.actor_target), (critic, agent.critic))]
        assert changed[2], "the critic learns on every update"
        assert changed[0] == changed[1] == ("actor_loss" in row)
        moved.append(changed[0])
    assert moved == [False, False, True, False, False, True] and agent.num_updates == 6
    log = tmp_path / "m.jsonl"
    make(DDPG, env, policy_delay=3).learn(env, 120, log_path=log, progress_bar=False)
    assert all("critic_loss" in r for r in rows(log, "train")[1:]) and "actor_loss" in rows(log, "train")[-1]


def test_twin_critics_shape_the_checkpoint_and_td3_fields_are_validated(tmp_path):
    agent = make(HDDPG, pendulum(), twin_critics=True)
    agent.save(tmp_path / "h.pt")
    assert HDDPG.load(tmp_path / "h.pt").twin_critic is not None
    assert make(HDDPG, pendulum()).twin_critic is None
    with pytest.raises(ValueError, match=r"cannot override \['twin_critics'\]"):
        HDDPG.load(tmp_path / "h.pt", twin_critics=False)
    with pytest.raises(TypeError, match="twin_critics"):
        AgentConfig(twin_critics=1)
    with pytest.raises(ValueError, match="target_noise_std"):
        AgentConfig(target_noise_std=-0.1)
    with pytest.raises(ValueError, match="policy_delay"):
        AgentConfig(policy_delay=0)


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_batched_predict_equals_per_sample(cls):
    env = pendulum()
    agent = make(cls, env)
    obs = np.stack([env.observation_space.sample() for _ in range(6)])
    batched, _ = agent.predict(obs, generator=torch.Generator().manual_seed(5))
    gen = torch.Generator().manual_seed(5)
    single = np.stack([agent.predict(o, generator=gen)[0] for o in obs])
    assert batched.shape == (6, 1) and single.shape == (6, 1)
    # a batched matmul rounds differently from six single-row ones; the encoder draws are identical
    np.testing.assert_allclose(batched, single, rtol=0, atol=1e-5)
    assert env.action_space.contains(single[0])


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
@pytest.mark.parametrize("observation, message", [
    ("abc", r"observation must be real numbers of shape \(3,\) or \(B, \*\(3,\)\), got a str of dtype <U3"),
    (["a", "b", "c"], r"observation must be real numbers of shape \(3,\) .*got a list of dtype <U1"),
    ([[0.0, 0.0, 0.0], [0.0, 0.0]], r"observation must be real numbers of shape \(3,\) .*as an array or lists of "
                                    r"equal length; got a list that numpy cannot read as an array"),
    (np.array([0.1, 0.2, 0.3]) + 1j, r"observation must be real numbers .*got a ndarray of dtype complex128"),
])
def test_predict_refuses_strings_and_ragged_lists_naming_the_observation(cls, observation, message):
    with pytest.raises(ValueError, match=message):
        make(cls, pendulum()).predict(observation)


@pytest.mark.parametrize("generator, error, message", [
    ([torch.Generator(), torch.Generator()], ValueError, r"generator must be None, one torch.Generator or 1 of them "
                                                          r"\(one per row\), got a sequence of 2"),
    (5, TypeError, r"generator must be None, one torch.Generator or 1 of them \(one per row\), got int 5"),
    ("abc", TypeError, "generator must be .*, got str 'abc'"),
    (["x"], TypeError, "generator\\[0\\] must be a torch.Generator, got str 'x'"),
])
def test_ddpg_and_hddpg_refuse_the_same_generators_in_predict(generator, error, message):
    env = pendulum()
    obs = env.observation_space.sample()
    for cls in (DDPG, HDDPG):  # an ANN actor draws nothing in deterministic predict, and still refuses
        with pytest.raises(error, match=message):
            make(cls, env).predict(obs, generator=generator)
    assert make(DDPG, env).predict(obs, generator=[torch.Generator()])[0].shape == (1,)  # one per row is fine


def test_save_to_a_directory_says_a_file_path_is_needed_and_writes_nothing(tmp_path, monkeypatch):
    agent = make(DDPG, pendulum())
    monkeypatch.setattr(agent_module, "save_checkpoint", lambda *a: pytest.fail("the checkpoint was made first"))
    for save in (agent.save, agent.save_policy):
        with pytest.raises(IsADirectoryError, match=f"path must be a file path, got '{tmp_path}', which is a "
                                                    f"directory; name a file in it"):
            save(tmp_path)
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("tau", [0.0, -0.1, 1.5])
def test_a_tau_that_would_leave_the_targets_still_or_overshoot_is_refused(tau):
    with pytest.raises(ValueError, match=rf"tau must lie in \(0, 1\], got {tau}"):
        AgentConfig(tau=tau)
    assert AgentConfig(tau=1.0).tau == 1.0  # a hard copy every update is a valid η


@pytest.mark.parametrize("backend", ["bptt", "slayer", "stbp"])
def test_hddpg_trains_with_every_backend(backend, tmp_path):
    agent = make(HDDPG, pendulum(), backend=backend)
    before = [p.clone() for p in agent.actor.parameters()]
    agent.learn(pendulum(), 60, log_path=tmp_path / "m.jsonl", progress_bar=False)
    assert agent.num_updates > 0
    assert any(not torch.equal(a, b) for a, b in zip(before, agent.actor.parameters()))
    train = rows(tmp_path / "m.jsonl", "train")
    assert len(train[-1]["spike_rates"]) == 2 and all(0 <= r <= 1 for r in train[-1]["spike_rates"])


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED])
@pytest.mark.parametrize("terminate", [False, True])
def test_vector_env_never_stores_across_a_reset(terminate, mode):
    envs = SyncVectorEnv([lambda: CounterEnv(5, terminate) for _ in range(2)], autoreset_mode=mode)
    agent = make(DDPG, CounterEnv(), learning_starts=10_000)
    agent.learn(envs, 40, progress_bar=False)
    n = len(agent.replay)
    assert n == 40
    stored = agent.replay.state_dict()
    steps = stored["next_states"][:, 0] - stored["states"][:, 0]
    np.testing.assert_allclose(steps, 0.2, atol=1e-6)  # a transition across a reset would go back to 0
    ends = stored["next_states"][:, 0] > 0.99
    assert ends.sum() == 8
    np.testing.assert_array_equal(stored["terminated"], ends.astype(np.float32) * terminate)


def test_gradient_steps_per_env_step():
    envs = SyncVectorEnv([lambda: CounterEnv() for _ in range(2)], autoreset_mode=AutoresetMode.DISABLED)
    agent = make(DDPG, CounterEnv(), learning_starts=20, gradient_steps=3)
    agent.learn(envs, 40, progress_bar=False)
    assert agent.num_timesteps == 40 and agent.num_updates == 3 * 11  # vector steps at 20, 22, ..., 40


def test_refuses_discrete_and_unbounded_spaces():
    box = gym.spaces.Box(-1.0, 1.0, (2,))
    with pytest.raises(TypeError, match="Box observation space"):
        HDDPG(gym.spaces.Discrete(3), box)
    with pytest.raises(TypeError, match="Box action space"):
        DDPG(box, gym.spaces.Discrete(3))
    with pytest.raises(ValueError, match="bounded"):
        HDDPG(gym.spaces.Box(-np.inf, np.inf, (2,)), box)
    agent = HDDPG(gym.spaces.Box(-np.inf, np.inf, (2,)), box, AgentConfig(**TINY),
                  normalizer=lambda_normalizer())
    assert agent.actor.net.sizes[0] == 2


def test_an_unbounded_space_is_refused_naming_the_running_normalizer():
    with pytest.raises(ValueError, match=r"infinite bounds\. An agent codes such a space with observation_normalizer='running'"):
        HDDPG(FarOffEnv.observation_space, FarOffEnv.action_space, AgentConfig(**TINY))


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_the_running_normalizer_learns_from_training_alone_and_codes_replay_when_sampled(cls, tmp_path):
    agent = make(cls, FarOffEnv(), observation_normalizer="running", observation_clip=3.0)
    agent.learn(FarOffEnv(), 60, progress_bar=False)
    normalizer = agent.normalizer
    assert normalizer.count == 60 + 6  # every step's observation and each episode's first
    np.testing.assert_allclose(normalizer.mean.numpy(), 100.0, atol=12.0)
    np.testing.assert_allclose(normalizer.var.sqrt().numpy(), 30.0, rtol=0.35)
    # the buffer keeps raw observations; their states are coded with the statistics of the moment
    assert agent.replay.states.shape[1] == 3 and float(agent.replay.states[:60].mean()) > 50
    batch = agent.replay.sample(4, np.random.default_rng(0))
    torch.testing.assert_close(agent._replayed_states(batch.states), normalizer(batch.states).float())
    before = normalizer.statistics()
    agent.predict(np.full((5, 3), 1e4, np.float32))
    assert normalizer.statistics() == before  # acting leaves them alone
    agent.save(tmp_path / "a.pt")
    fresh = make(cls, FarOffEnv(), observation_normalizer="running", observation_clip=3.0)
    fresh.load_parameters(tmp_path / "a.pt")  # the statistics are training state: loading takes them
    assert fresh.normalizer.statistics() == before


def test_out_of_bounds_clip_is_a_config_field():
    space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    obs = np.array([[5.0]], np.float32)
    with pytest.raises(ValueError, match=r"sample 0 has \[5.0\] in dims \[0\].*out_of_bounds='clip' \(an AgentConfig field\)"):
        DDPG(space, space, AgentConfig(**TINY)).predict(obs)
    clipping = DDPG(space, space, AgentConfig(**TINY, out_of_bounds="clip"))
    np.testing.assert_array_equal(clipping.predict(obs)[0], clipping.predict(np.array([[1.0]], np.float32))[0])
    with pytest.raises(ValueError, match=r"out_of_bounds must be one of \['raise', 'clip'\], got 'wrap'"):
        AgentConfig(out_of_bounds="wrap")
    with pytest.raises(ValueError, match=r"observation_normalizer must be one of \['box', 'running'\], got 'vec'"):
        AgentConfig(observation_normalizer="vec")


class lambda_normalizer:  # noqa: N801 - a tiny user normalizer
    num_channels = 2

    def __call__(self, obs):
        return torch.sigmoid(torch.as_tensor(np.asarray(obs), dtype=torch.float32).reshape(-1, 2))


@pytest.mark.parametrize("bad", ["obs", "reward"])
def test_non_finite_observation_or_reward_names_the_step(bad):
    agent = make(DDPG, CounterEnv())
    with pytest.raises(ValueError, match=f"non-finite {'observation' if bad == 'obs' else 'reward'} at step 3"):
        agent.learn(CounterEnv(bad=bad, bad_at=3), 20, progress_bar=False)


def test_nan_loss_stops_and_leaves_checkpoint_intact(tmp_path):
    agent = make(DDPG, pendulum())
    path = tmp_path / "ckpt.pt"
    agent.learn(pendulum(), 50, checkpoint_path=path, checkpoint_every=25, progress_bar=False)
    saved = path.read_bytes()
    with torch.no_grad():
        agent.critic.net[0].weight.fill_(float("nan"))
    before = agent.num_updates
    with pytest.raises(FloatingPointError, match=f"critic loss became nan at update {before + 1} "):
        agent.learn(pendulum(), 50, checkpoint_path=path, checkpoint_every=25, progress_bar=False)
    assert agent.num_updates == before  # the failed update is not counted
    assert path.read_bytes() == saved
    assert DDPG.load(path).num_timesteps == 50


def test_save_is_atomic(tmp_path, monkeypatch):
    agent = make(DDPG, pendulum())
    path = tmp_path / "ckpt.pt"
    agent.save(path)
    saved = path.read_bytes()

    def broken(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(safetensors.torch, "save", broken)
    with pytest.raises(OSError, match="disk full"):
        agent.save(path)
    assert path.read_bytes() == saved
    assert [p.name for p in tmp_path.iterdir()] == ["ckpt.pt"]


def test_load_refuses_mismatched_architecture_and_class(tmp_path):
    env = pendulum()
    make(HDDPG, env).save(tmp_path / "h.pt")
    with pytest.raises(ValueError, match="holds a HDDPG agent"):
        DDPG.load(tmp_path / "h.pt")
    wider = make(HDDPG, env, actor_hidden=(32,))
    with pytest.raises(CheckpointError, match=r"h.pt does not fit this HDDPG: config field actor_hidden is \[16\] in the "
                                              r"checkpoint but \[32\] here"):
        wider.load_parameters(tmp_path / "h.pt")
    with pytest.raises(FileNotFoundError):
        HDDPG.load(tmp_path / "missing.pt")


def test_load_can_switch_backend(tmp_path):
    env = pendulum()
    agent = make(HDDPG, env, backend="stbp")
    agent.save(tmp_path / "h.pt")
    other = HDDPG.load(tmp_path / "h.pt", backend="bptt")
    obs = np.stack([env.observation_space.sample() for _ in range(4)])
    a, _ = agent.predict(obs, generator=torch.Generator().manual_seed(0))
    b, _ = other.predict(obs, generator=torch.Generator().manual_seed(0))
    np.testing.assert_array_equal(a, b)


def test_callback_can_stop_training():
    agent = make(DDPG, pendulum())
    agent.learn(pendulum(), 100, callback=lambda agent, info: info["step"] < 10, progress_bar=False)
    assert agent.num_timesteps == 10


def test_config_validation_and_json(tmp_path):
    with pytest.raises(ValueError, match="batch_size"):
        AgentConfig(batch_size=0)
    with pytest.raises(ValueError, match="gamma"):
        AgentConfig(gamma=1.5)
    with pytest.raises(ValueError, match="decay_voltage"):
        AgentConfig(decay_voltage=1.0)
    path = tmp_path / "c.json"
    path.write_text(json.dumps({"task": {"batch_size": 8}, "bad": {"batch_sise": 8}}))
    assert AgentConfig.from_json(path, "task").batch_size == 8
    with pytest.raises(ValueError, match="batch_sise"):
        AgentConfig.from_json(path, "bad")
    assert AgentConfig().noise_at(0) == 0.5 and AgentConfig().noise_at(10**9) == pytest.approx(0.05)
    assert AgentConfig(noise_decay_steps=100).noise_at(50) == pytest.approx(0.275)


@pytest.mark.parametrize("fields, error, message", [
    ({"buffer_size": 8, "batch_size": 16}, ValueError, "buffer_size must be >= batch_size=16, got 8"),
    ({"noise_std": float("inf")}, ValueError, "noise_std must be a finite number >= 0, got inf"),
    ({"noise_std_final": float("nan")}, ValueError, "noise_std_final must be a finite number >= 0, got nan"),
    ({"target_noise_std": float("inf")}, ValueError, "target_noise_std must be a finite number >= 0, got inf"),
    ({"target_noise_clip": float("-inf")}, ValueError, "target_noise_clip must be a finite number >= 0, got -inf"),
    ({"backend": "nope"}, ValueError, r"backend must be one of the registered backends \[.*'stbp'.*\], got 'nope'"),
    ({"backend": None}, ValueError, "backend must be one of the registered backends .*, got None"),
    ({"seed": 2**64}, ValueError, r"seed must be an int in \[0, 2\*\*63 - 1\], got 18446744073709551616"),
    ({"seed": 2**63}, ValueError, r"seed must be an int in \[0, 2\*\*63 - 1\]"),
    ({"seed": -1}, ValueError, "seed must be an int >= 0, got -1"),
    ({"check_inputs": "no"}, TypeError, "check_inputs must be a bool, got 'no'"),
    ({"actor_lr": float("nan")}, ValueError, "actor_lr must be finite and > 0, got nan"),
    ({"tau": float("inf")}, ValueError, r"tau must lie in \(0, 1\], got inf"),
    ({"threshold": float("inf")}, ValueError, "threshold"),
])
def test_config_refuses_values_that_would_train_wrongly_or_crash_later(fields, error, message):
    with pytest.raises(error, match=message):
        AgentConfig(**fields)


def test_the_largest_seed_seeds_every_generator_of_an_agent():
    env = CounterEnv()
    agent = make(DDPG, env, seed=2**63 - 1)  # seed + 1 seeds the prediction generator
    assert agent.predict_generator.initial_seed() == 2**63
    assert AgentConfig(buffer_size=16, batch_size=16).buffer_size == 16  # a buffer of exactly one minibatch is enough


def test_restart_exploration_starts_the_noise_schedule_over_and_survives_a_checkpoint(tmp_path):
    env = pendulum()
    agent = make(DDPG, env, noise_std=0.6, noise_std_final=0.1, noise_decay_steps=40)
    agent.learn(env, 40, progress_bar=False)
    assert agent.noise_std == pytest.approx(0.1)
    agent.restart_exploration()
    assert agent.noise_std == pytest.approx(0.6)
    agent.learn(env, 20, progress_bar=False)
    assert agent.noise_std == pytest.approx(0.35)  # halfway down the schedule again, 20 steps after the restart
    agent.save(tmp_path / "a.pt")
    assert DDPG.load(tmp_path / "a.pt").noise_std == pytest.approx(0.35)


def test_population_codes_from_config():
    env = pendulum()
    agent = make(HDDPG, env, observation_population=4, action_population=3)
    assert agent.actor.net.sizes[0] == 3 * 4 and agent.actor.net.sizes[-1] == 2 * 3
    action, _ = agent.predict(env.observation_space.sample())
    assert env.action_space.contains(action)
    with pytest.raises(ValueError, match="observation_population"):
        AgentConfig(observation_population=1)


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_policy_file_acts_like_the_agent_and_keeps_no_training_state(cls, tmp_path):
    from spikerl.agents import load_agent

    env = pendulum()
    agent = make(cls, env, seed=2)
    agent.learn(pendulum(), 60, progress_bar=False)
    agent.save(tmp_path / "full.pt")
    agent.save_policy(tmp_path / "policy.pt")
    shipped = load_agent(tmp_path / "policy.pt")
    obs = np.stack([env.observation_space.sample() for _ in range(5)])
    a, _ = agent.predict(obs, deterministic=True, generator=torch.Generator().manual_seed(1))
    b, _ = shipped.predict(obs, deterministic=True, generator=torch.Generator().manual_seed(1))
    np.testing.assert_array_equal(a, b)
    assert shipped.num_timesteps == agent.num_timesteps == 60 and len(shipped.replay) == 0
    for target, actor in zip(shipped.actor_target.parameters(), shipped.actor.parameters()):
        assert torch.equal(target, actor)
    record, tensors = read_checkpoint(tmp_path / "policy.pt")
    assert record["modules"] == ["actor"] and record["optimizers"] is None and record["replay"] is None
    actor = {f"modules/actor/{key}" for key in agent.actor.state_dict()}
    assert set(tensors) == actor | {"generator", "predict_generator"}  # no critic, optimizer or buffer


def test_episode_rows_report_is_success_when_the_env_does(tmp_path):
    class GoalEnv(CounterEnv):
        def step(self, action):
            obs, reward, terminated, truncated, _ = super().step(action)
            return obs, reward, terminated, truncated, {"is_success": bool(action[0] > 0)}

    make(DDPG, GoalEnv(terminate=True)).learn(GoalEnv(terminate=True), 40, log_path=tmp_path / "g.jsonl", progress_bar=False)
    make(DDPG, CounterEnv()).learn(CounterEnv(), 20, log_path=tmp_path / "c.jsonl", progress_bar=False)
    assert {type(r.get("success")) for r in rows(tmp_path / "g.jsonl", "episode")} == {bool}
    assert all("success" not in r for r in rows(tmp_path / "c.jsonl", "episode"))


def test_load_refuses_policy_shaping_overrides(tmp_path):
    make(HDDPG, pendulum()).save(tmp_path / "h.pt")
    with pytest.raises(ValueError, match=r"cannot override \['time_steps'\]"):
        HDDPG.load(tmp_path / "h.pt", time_steps=10)
    assert HDDPG.load(tmp_path / "h.pt", backend="slayer").config.backend == "slayer"


def test_detach_reset_reaches_every_actor_layer_and_a_checkpoint_keeps_it(tmp_path):
    agent = make(HDDPG, pendulum(), detach_reset=True)
    assert all(neuron.detach_reset for neuron in agent.actor.net.neurons)
    agent.save(tmp_path / "h.pt")
    assert HDDPG.load(tmp_path / "h.pt").actor.net.neurons[0].detach_reset
    with pytest.raises(ValueError, match=r"cannot override \['detach_reset'\]"):
        HDDPG.load(tmp_path / "h.pt", detach_reset=False)
    with pytest.raises(TypeError, match="detach_reset"):
        AgentConfig(detach_reset="no")


def test_load_agent_picks_the_class(tmp_path):
    from spikerl.agents import load_agent

    make(DDPG, pendulum()).save(tmp_path / "d.pt")
    assert type(load_agent(tmp_path / "d.pt")) is DDPG


def test_checkpoint_every_needs_a_path():
    with pytest.raises(ValueError, match="checkpoint_path"):
        make(DDPG, pendulum()).learn(pendulum(), 10, checkpoint_every=5, progress_bar=False)


def test_evaluate_episodes_is_repeatable():
    from spikerl.agents import evaluate_episodes

    agent = make(HDDPG, pendulum())
    first = evaluate_episodes(agent, pendulum(), episodes=2, seed=3)
    assert len(first) == 2 and first == evaluate_episodes(agent, pendulum(), episodes=2, seed=3)


# ----------------------------------------------------------------- an asymmetric critic

class HiddenSignEnv(gym.Env):
    """One-step episodes: the observation is always 0, the reward a sign drawn at reset that only
    ``info["critic_observation"]`` tells (with the step count, so that rows can be traced)."""

    observation_space = gym.spaces.Box(0.0, 1.0, (1,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
    critic_space = gym.spaces.Box(np.array([-1.0, 0.0], np.float32), np.array([1.0, 10.0], np.float32))

    def __init__(self, length: int = 1):
        self.length, self.t, self.sign = length, 0, 1.0

    def _info(self):
        return {CRITIC_OBSERVATION_KEY: np.array([self.sign, self.t], np.float32)}

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.sign = 0, float(self.np_random.choice([-1.0, 1.0]))
        return np.zeros(1, np.float32), self._info()

    def step(self, action):
        self.t += 1
        end = self.t >= self.length
        return np.zeros(1, np.float32), self.sign if end else 0.0, end, False, self._info()


def asymmetric(cls=DDPG, **kw):
    env = HiddenSignEnv()
    return cls(env.observation_space, env.action_space, AgentConfig(**{**TINY, **kw}),
               critic_observation_space=HiddenSignEnv.critic_space)


def test_a_critic_observation_reaches_the_critic_only_and_it_values_by_it():
    agent = asymmetric(learning_starts=16).learn(HiddenSignEnv(), 400, progress_bar=False)
    # eq. 2's bipolar channels of the symmetric sign dimension, one of the step count
    assert agent.actor.net[0].in_features == 1 and agent.critic.net[0].in_features == 1 + 3 + agent.action_map.channels
    state, rates = torch.zeros(1, 1), torch.full((1, agent.action_map.channels), 0.5)
    values = {sign: agent.critic(torch.cat((state, agent.critic_normalizer(np.array([[sign, 1.0]]))), 1), rates).item()
              for sign in (-1.0, 1.0)}
    assert values[1.0] - values[-1.0] > 1.0  # Q = r = ±1 for these one-step episodes


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.DISABLED])
def test_critic_observations_are_stored_with_the_transition_they_belong_to(mode):
    envs = SyncVectorEnv([lambda: HiddenSignEnv(length=3) for _ in range(2)], autoreset_mode=mode)
    agent = asymmetric(learning_starts=10_000)
    agent.learn(envs, 30, progress_bar=False)
    stored = agent.replay.state_dict()
    steps_before = stored["critic_extras"][:, 2] * 10  # the step-count channel, un-normalized
    steps_after = stored["next_critic_extras"][:, 2] * 10
    np.testing.assert_allclose(steps_after - steps_before, 1.0, atol=1e-5)  # never across a reset
    assert sorted(set(np.round(steps_before).astype(int))) == [0, 1, 2]
    # the sign channels hold one episode's sign on both sides of every transition
    np.testing.assert_array_equal(stored["critic_extras"][:, :2], stored["next_critic_extras"][:, :2])
    np.testing.assert_array_equal(stored["rewards"] != 0, np.round(steps_after) == 3)


def test_an_env_without_the_critic_observation_is_refused_by_key_and_shape():
    with pytest.raises(ValueError, match="info has no 'critic_observation'"):
        asymmetric().learn(CounterEnv(), 5, progress_bar=False)

    class WrongShape(HiddenSignEnv):
        def _info(self):
            return {CRITIC_OBSERVATION_KEY: np.zeros(3, np.float32)}

    with pytest.raises(ValueError, match=r"must have shape \(1, 2\)"):
        asymmetric().learn(WrongShape(), 5, progress_bar=False)
    with pytest.raises(ValueError, match="bounded"):
        DDPG(CounterEnv().observation_space, CounterEnv().action_space, AgentConfig(**TINY),
             critic_observation_space=gym.spaces.Box(-np.inf, np.inf, (2,)))
    with pytest.raises(TypeError, match="Box critic observation space"):
        DDPG(CounterEnv().observation_space, CounterEnv().action_space, critic_observation_space=gym.spaces.Discrete(2))


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_an_asymmetric_critic_resumes_exactly(cls, tmp_path):
    whole = asymmetric(cls, seed=2, **TD3).learn(HiddenSignEnv(3), 90, progress_bar=False)
    asymmetric(cls, seed=2, **TD3).learn(HiddenSignEnv(3), 45, progress_bar=False).save(tmp_path / "ckpt.pt")
    resumed = cls.load(tmp_path / "ckpt.pt").learn(HiddenSignEnv(3), 45, progress_bar=False)
    assert resumed.critic_observation_space == HiddenSignEnv.critic_space
    for name, module in whole._modules().items():
        for p, q in zip(module.state_dict().values(), resumed._modules()[name].state_dict().values()):
            assert torch.equal(p, q), f"{name} differs after resume"
    np.testing.assert_array_equal(whole.replay.next_critic_extras[:90], resumed.replay.next_critic_extras[:90])


def test_frozen_stops_weight_gradients_not_the_gradient_through_and_restores_them():
    from spikerl.agents.losses import frozen

    net = torch.nn.Sequential(torch.nn.Linear(3, 4), torch.nn.Linear(4, 1))
    net[1].bias.requires_grad_(False)  # a parameter frozen by its owner stays frozen
    x = torch.randn(5, 3, requires_grad=True)
    with pytest.raises(RuntimeError, match="inside"):
        with frozen(net):
            net(x).sum().backward()
            assert all(p.grad is None for p in net.parameters()) and x.grad is not None
            raise RuntimeError("inside")
    assert [p.requires_grad for p in net.parameters()] == [True, True, True, False]


def test_the_actor_update_leaves_the_critic_gradient_its_own_loss_made(monkeypatch):
    env = pendulum()
    agent = make(DDPG, env, learning_starts=10**6)
    agent.learn(env, 40, progress_bar=False)
    steps = []
    monkeypatch.setattr(agent.critic_optimizer, "step", lambda: steps.append([p.grad.clone() for p in agent.critic.parameters()]))
    agent.train_step()
    after_actor = [p.grad for p in agent.critic.parameters()]
    assert all(torch.equal(a, b) for a, b in zip(steps[0], after_actor))  # the actor's pass added nothing
    assert all(p.requires_grad for p in agent.critic.parameters())


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_sb3s_evaluate_policy_flies_an_agent_through_predicts_sb3_signature(cls):
    from stable_baselines3.common.evaluation import evaluate_policy

    env = pendulum(steps=20)
    agent = make(cls, env)
    mean, std = evaluate_policy(agent, env, n_eval_episodes=2)
    assert np.isfinite(mean) and np.isfinite(std)
    obs, _ = env.reset(seed=0)
    generator = lambda: torch.Generator().manual_seed(1)
    positional, state = agent.predict(obs, None, None, True, generator())
    assert state is None and np.array_equal(positional, agent.predict(obs, generator=generator())[0])
    marker = object()  # a memoryless actor hands back the state it is given
    assert agent.predict(obs, state=marker, episode_start=np.array([True]))[1] is marker


def test_predict_on_what_env_reset_returns_says_to_pass_the_observation():
    env = pendulum()
    with pytest.raises(TypeError, match=r"observation is a tuple \(observation, info\), as env.reset\(\) returns"):
        make(DDPG, env).predict(env.reset(seed=0))


def test_numpy_values_in_a_config_seed_train_and_save_like_python_ones(tmp_path):
    env = pendulum()
    plain = make(HDDPG, env, seed=3, actor_hidden=(16,), actor_lr=1e-3)
    numpy = make(HDDPG, env, seed=np.int64(3), actor_hidden=np.array([16]), actor_lr=np.float64(1e-3))
    assert numpy.config == plain.config and type(numpy.config.seed) is int
    for a, b in zip(plain.actor.parameters(), numpy.actor.parameters()):
        assert torch.equal(a, b)
    numpy.learn(pendulum(), 40, progress_bar=False)
    numpy.save(tmp_path / "numpy.safetensors")
    json.dumps(numpy.config.to_dict())  # JSON-safe, as documented
    assert HDDPG.load(tmp_path / "numpy.safetensors").config.seed == 3


def test_seed_none_draws_a_fresh_seed_that_the_checkpoint_keeps(tmp_path):
    env = pendulum()
    first, second = make(DDPG, env, seed=None), make(DDPG, env, seed=None)
    assert isinstance(first.config.seed, int) and first.config.seed != second.config.seed
    assert not torch.equal(next(first.actor.parameters()), next(second.actor.parameters()))
    first.save(tmp_path / "first.safetensors")
    again = make(DDPG, env, seed=DDPG.load(tmp_path / "first.safetensors").config.seed)  # the run repeats
    assert torch.equal(next(first.actor.parameters()), next(again.actor.parameters()))
    assert first.config.replace(batch_size=8).seed == first.config.seed  # a copy keeps the drawn seed


@pytest.mark.parametrize("field", ["actor_hidden", "critic_hidden"])
def test_a_hidden_width_that_is_not_a_sequence_is_refused_by_name(field):
    with pytest.raises(TypeError, match=rf"{field} must be a sequence of ints such as \(64, 64\), got int 64"):
        AgentConfig(**{field: 64})


@pytest.mark.parametrize("cls", [DDPG, HDDPG])
def test_an_agent_of_an_unbounded_observation_space_saves_and_loads(cls, tmp_path):
    from spikerl.coding import BoxNormalizer

    space = gym.spaces.Box(np.array([-np.inf, -1.0, 0.0]), np.array([np.inf, 1.0, np.inf]), dtype=np.float32)
    agent = cls(space, gym.spaces.Box(-1.0, 1.0, (1,)), AgentConfig(**TINY),
                normalizer=BoxNormalizer([-10.0, -1.0, 0.0], [10.0, 1.0, 5.0], out_of_bounds="clip"))
    agent.save(tmp_path / "unbounded.safetensors")
    loaded = cls.load(tmp_path / "unbounded.safetensors")
    assert loaded.observation_space == space
    obs = np.array([[-30.0, 0.5, 2.0], [3.0, -0.2, 9.0]], np.float32)
    seeded = lambda: torch.Generator().manual_seed(0)
    np.testing.assert_array_equal(loaded.predict(obs, generator=seeded())[0], agent.predict(obs, generator=seeded())[0])


def test_a_regular_encoder_makes_the_spiking_actor_deterministic_and_is_kept_by_its_checkpoint(tmp_path):
    from spikerl.deploy import deployment_metadata

    env = pendulum()
    agent = make(HDDPG, env, encoder="regular")
    obs = np.array([[1.0, 0.0, 0.3], [0.2, -0.9, -4.0]], np.float32)
    first = agent.predict(obs, generator=torch.Generator().manual_seed(0))[0]
    np.testing.assert_array_equal(agent.predict(obs, generator=torch.Generator().manual_seed(1))[0], first)
    states = agent._states(obs)
    spikes = agent.actor.encode(states, torch.Generator().manual_seed(0))
    assert torch.equal(agent.actor.encode(states, torch.Generator().manual_seed(1)), spikes)
    bernoulli = make(HDDPG, env).actor
    assert not torch.equal(bernoulli.encode(states, torch.Generator().manual_seed(0)),
                           bernoulli.encode(states, torch.Generator().manual_seed(1)))  # eq. 3's draws vary
    agent.learn(env, 40, progress_bar=False)
    agent.save(tmp_path / "regular.pt")
    loaded = HDDPG.load(tmp_path / "regular.pt")
    assert loaded.config.encoder == "regular" and loaded.actor.encoder == "regular"
    np.testing.assert_array_equal(loaded.predict(obs)[0], agent.predict(obs)[0])
    with pytest.raises(ValueError, match=r"cannot override \['encoder'\]"):
        HDDPG.load(tmp_path / "regular.pt", encoder="bernoulli")
    assert deployment_metadata(3, encoder=loaded.config.encoder)["encoding"]["name"] == "regular"
    with pytest.raises(ValueError, match=r"encoder must be one of \['bernoulli', 'regular'\], got 'poisson'"):
        AgentConfig(encoder="poisson")
