"""What a user sees and keeps while training: verbose summaries, wall time across calls, the
execution settings a checkpoint records (and the warning when a resume changes them), the
TensorBoard warning, evaluation with success rates, and the periodic callbacks."""

from __future__ import annotations

import json
import sys
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch

from spikerl.agents import (DDPG, HDDPG, AgentConfig, CheckpointCallback, EvalCallback, ReproducibilityWarning, chain,
                            mean_return, run_episodes)
from spikerl.agents.metrics import training_summary

TINY = dict(actor_hidden=(16,), critic_hidden=(16,), batch_size=16, learning_starts=32, log_interval=25,
            time_steps=3, actor_lr=1e-3, critic_lr=1e-3, buffer_size=1000)


class ReachEnv(gym.Env):
    """A point on a line that succeeds (``info["is_success"]``) when it steps past 0.5 within 4 steps."""

    def __init__(self, reports_success: bool = True):
        self.reports_success = reports_success
        self.observation_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x, self.t = 0.0, 0
        return np.array([self.x], np.float32), {}

    def step(self, action):
        self.x, self.t = float(np.clip(self.x + 0.3 * float(action[0]), -1, 1)), self.t + 1
        success = self.x > 0.5
        info = {"is_success": success} if self.reports_success else {}
        return np.array([self.x], np.float32), float(success), success, self.t >= 4 and not success, info


def make(cls=DDPG, env=None, **kw):
    env = env or ReachEnv()
    return cls(env.observation_space, env.action_space, AgentConfig(**{**TINY, **kw}))


def test_verbose_prints_a_summary_every_log_interval_with_the_success_rate(capsys):
    agent = make(log_interval=40)
    agent.learn(ReachEnv(), 120, progress_bar=False, verbose=1)
    out = capsys.readouterr().out
    assert out.count("| total_timesteps") == 3
    for key in ("episodes", "ep_rew_mean", "ep_len_mean", "success_rate", "steps_per_s", "critic_loss"):
        assert f"| {key}" in out
    agent.learn(ReachEnv(), 40, progress_bar=False)
    assert capsys.readouterr().out == ""  # quiet by default
    with pytest.raises(ValueError, match="verbose must be 0 or 1, got 2"):
        agent.learn(ReachEnv(), 1, verbose=2)


def test_the_summary_averages_the_last_episodes_and_leaves_out_what_was_not_reported():
    row = {"episodes": 3, "step": 300, "updates": 250, "noise_std": 0.4, "wall_time": 12.0, "critic_loss": 0.5}
    table = training_summary(row, [(1.0, 10, None), (3.0, 30, None)], (100, 2.0))
    assert "| ep_rew_mean     | 2 " in table and "| ep_len_mean     | 20 " in table
    assert "| steps_per_s     | 20 " in table  # 200 steps in 10 s
    assert "success_rate" not in table and "actor_loss" not in table


def test_wall_time_continues_across_learn_calls_and_a_save(tmp_path):
    agent = make()
    agent.learn(ReachEnv(), 60, progress_bar=False)
    first = agent.wall_time
    assert first > 0
    agent.learn(ReachEnv(), 60, progress_bar=False, log_path=tmp_path / "metrics.jsonl")
    rows = [json.loads(line) for line in (tmp_path / "metrics.jsonl").read_text().splitlines()]
    assert min(row["wall_time"] for row in rows if row["kind"] == "train") > first
    agent.save(tmp_path / "agent.pt")
    assert DDPG.load(tmp_path / "agent.pt").wall_time == agent.wall_time


def test_a_checkpoint_records_its_execution_and_a_resume_under_another_warns(tmp_path):
    agent = make(HDDPG, compile=False)
    agent.learn(ReachEnv(), 40, progress_bar=False)
    agent.save(tmp_path / "agent.pt")
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # the same settings resume silently
        HDDPG.load(tmp_path / "agent.pt").learn(ReachEnv(), 5, progress_bar=False)
    with pytest.warns(ReproducibilityWarning, match=r"compile False -> True.*will not repeat bit for bit"):
        HDDPG.load(tmp_path / "agent.pt", compile=True).learn(ReachEnv(), 5, progress_bar=False)
    threads = torch.get_num_threads()
    resumed = HDDPG.load(tmp_path / "agent.pt")
    try:
        torch.set_num_threads(threads + 1)
        with pytest.warns(ReproducibilityWarning, match=rf"threads {threads} -> {threads + 1}"):
            resumed.learn(ReachEnv(), 5, progress_bar=False)
    finally:
        torch.set_num_threads(threads)


def test_a_tensorboard_dir_without_tensorboard_warns(monkeypatch, tmp_path):
    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # as if it were not installed
    with pytest.warns(UserWarning, match="tensorboard_dir=.* TensorBoard is not installed"):
        make().learn(ReachEnv(), 5, progress_bar=False, tensorboard_dir=tmp_path / "tb")


def test_run_episodes_reports_returns_lengths_and_the_success_rate():
    agent = make()
    results = run_episodes(agent, ReachEnv(), episodes=3, seed=0)
    assert len(results.returns) == len(results.lengths) == 3 and all(1 <= n <= 4 for n in results.lengths)
    assert results.success_rate == float(np.mean(results.successes))
    assert run_episodes(agent, ReachEnv(reports_success=False), episodes=2).success_rate is None
    assert run_episodes(agent, ReachEnv(), episodes=3, seed=0) == results  # repeatable


def test_an_env_id_in_place_of_an_env_is_refused_by_name():
    with pytest.raises(TypeError, match=r"env must be a gymnasium Env \(for example gymnasium.make\('Pendulum-v1'\)"):
        mean_return(make(), "Pendulum-v1")


def test_the_checkpoint_callback_saves_every_n_steps_files_that_resume(tmp_path):
    callback = CheckpointCallback(every=30, directory=tmp_path, prefix="reach")
    agent = make().learn(ReachEnv(), 100, callback=callback, progress_bar=False)
    assert [p.name for p in callback.saved] == ["reach_30_steps.pt", "reach_60_steps.pt", "reach_90_steps.pt"]
    assert DDPG.load(callback.saved[-1]).num_timesteps == 90 <= agent.num_timesteps


def test_the_eval_callback_keeps_the_best_policy_and_leaves_training_as_it_was(tmp_path):
    plain = make().learn(ReachEnv(), 120, progress_bar=False)
    callback = EvalCallback(ReachEnv(), every=40, episodes=3, best_model_path=tmp_path / "best.pt",
                            log_path=tmp_path / "eval.jsonl")
    evaluated = make().learn(ReachEnv(), 120, callback=callback, progress_bar=False)
    for a, b in zip(plain.actor.parameters(), evaluated.actor.parameters()):
        assert torch.equal(a, b)  # evaluating drew from nothing training uses
    assert [row["step"] for row in callback.evaluations] == [40, 80, 120]
    assert len((tmp_path / "eval.jsonl").read_text().splitlines()) == 3
    best = max(callback.evaluations, key=lambda row: row["mean_return"])
    assert callback.best_mean_return == best["mean_return"]
    assert DDPG.load(tmp_path / "best.pt").num_timesteps == best["step"]
    assert run_episodes(DDPG.load(tmp_path / "best.pt"), ReachEnv(), 3).mean_return == best["mean_return"]


def test_the_eval_callback_can_stop_training_and_chains_with_others(tmp_path):
    stop = EvalCallback(ReachEnv(), every=10, episodes=1, stop_at_success_rate=1.0)
    seen = []
    agent = make(learning_starts=10**6)
    stop.act = lambda agent: False  # an evaluation that met its target
    agent.learn(ReachEnv(), 100, callback=chain(lambda a, info: seen.append(a.num_timesteps), stop), progress_bar=False)
    assert agent.num_timesteps == 10 and seen[-1] == 10  # both ran on the step that stopped it
    with pytest.raises(ValueError, match=r"stop_at_success_rate must be in \(0, 1\] or None, got 2"):
        EvalCallback(ReachEnv(), stop_at_success_rate=2)
    with pytest.raises(TypeError, match="env must be a gymnasium Env to evaluate on, got str"):
        EvalCallback("ReachEnv")


def test_help_shows_every_config_field_and_that_the_agents_take_them_as_keywords():
    import dataclasses
    import pydoc

    doc = AgentConfig.__doc__
    undocumented = [f.name for f in dataclasses.fields(AgentConfig) if f"\n        {f.name}: " not in doc]
    assert not undocumented
    for cls in (HDDPG, DDPG):
        text = pydoc.render_doc(cls, renderer=pydoc.plaintext)
        assert "help(AgentConfig)" in text and "keyword override" in text  # what the constructor takes


def test_the_small_task_preset_is_a_named_config_for_each_agent():
    spiking, plain = AgentConfig.preset("small-task"), AgentConfig.preset("small-task", "ddpg", seed=4)
    assert spiking.actor_hidden == (256, 256) and spiking.observation_population == 10 and spiking.action_population == 5
    assert spiking.encoder == "regular" and AgentConfig().encoder == "bernoulli"  # Table I's default keeps eq. 3
    assert plain.seed == 4 and plain.observation_population == 0 and plain.actor_lr == 1e-3
    with pytest.raises(ValueError, match=r"preset must be one of \['small-task'\], got 'tiny'"):
        AgentConfig.preset("tiny")
    with pytest.raises(ValueError, match=r"agent must be one of \['ddpg', 'hddpg'\] for preset 'small-task', got 'td3'"):
        AgentConfig.preset("small-task", "td3")


def test_the_energy_of_a_spiking_agent_on_an_env_is_one_call_and_agrees_with_the_counter():
    from spikerl.coding import regular_encode, uniform_encode
    from spikerl.deploy import actor_energy, energy_report, episode_energy

    agent = make(HDDPG, compile=False)
    report = episode_energy(agent, ReachEnv(), episodes=2, seed=3)
    seen = []
    run_episodes(agent, ReachEnv(), 2, seed=3, observe=seen.append)
    assert report.observations == len(seen) == sum(run_episodes(agent, ReachEnv(), 2, seed=3).lengths)
    spikes = uniform_encode(agent._states(np.stack(seen)), agent.config.time_steps, torch.Generator().manual_seed(3))
    assert report.sops == energy_report(agent.actor.net, spikes).sops == actor_energy(agent, np.stack(seen), 3).sops
    with pytest.raises(TypeError, match="agent must have a spiking actor \\(HDDPG\\), got DDPG"):
        episode_energy(make(DDPG), ReachEnv())
    regular = make(HDDPG, compile=False, encoder="regular")  # its own encoder's spikes are what it counts
    observations = np.stack(seen)
    spikes = regular_encode(regular._states(observations), regular.config.time_steps)
    assert actor_energy(regular, observations).sops == energy_report(regular.actor.net, spikes).sops


def test_an_env_returning_an_observation_of_another_shape_is_named():
    class Wider(ReachEnv):
        def step(self, action):
            observation, *rest = super().step(action)
            return np.append(observation, 0.0), *rest

    with pytest.raises(ValueError, match=r"env.step\(\) returned an observation of shape \(2,\), but the env's "
                                         r"observation_space .* has shape \(1,\)"):
        make().learn(Wider(), 5, progress_bar=False)


def test_a_scalar_action_space_is_named_not_blamed_on_an_action_map():
    with pytest.raises(ValueError, match=r"DDPG: the action space must have at least one dimension, got Box.* of shape \(\); "
                                         r"for a single number use shape \(1,\)"):
        DDPG(gym.spaces.Box(-1.0, 1.0, (3,)), gym.spaces.Box(-1.0, 1.0, ()))
