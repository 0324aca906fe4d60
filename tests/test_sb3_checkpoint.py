"""spikerl.integrations.sb3_checkpoint: SB3 TD3/DDPG models as data-only checkpoints."""

from __future__ import annotations

import numpy as np
import pytest
import torch

sb3 = pytest.importorskip("stable_baselines3")

from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.noise import NormalActionNoise, OrnsteinUhlenbeckActionNoise, VectorizedActionNoise

from spikerl.agents.checkpoint import CheckpointError, checkpoint_metadata, read_checkpoint
from spikerl.integrations.sb3 import SpikingTD3Policy
from spikerl.integrations.sb3_checkpoint import load_model, save_model

OBS = np.array([[1.0, 0.0, 0.3], [0.5, -0.8, -2.0], [-0.2, 0.98, 7.5]], dtype=np.float32)


def envs(seed: int = 0):
    return make_vec_env("Pendulum-v1", n_envs=2, seed=seed, env_kwargs={"max_episode_steps": 40})


def td3(**kwargs):
    noise = VectorizedActionNoise(NormalActionNoise(np.zeros(1), np.full(1, 0.3)), 2)
    return sb3.TD3("MlpPolicy", envs(), **{"learning_starts": 50, "batch_size": 16, "buffer_size": 600, "seed": 3,
                                           "device": "cpu", "action_noise": noise,
                                           "policy_kwargs": {"net_arch": [16, 16]}, **kwargs})


@pytest.fixture(scope="module")
def trained():
    model = td3()
    model.learn(300)
    return model


def parameters(model) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in model.policy.state_dict().items()}


def test_a_loaded_model_acts_holds_and_trains_on_as_the_saved_one(trained, tmp_path):
    path = save_model(trained, tmp_path / "td3.safetensors", metadata={"task": "pendulum"})
    assert checkpoint_metadata(path) == {"task": "pendulum"}
    before = parameters(trained)
    trained.set_env(envs(seed=9))
    trained.learn(120, reset_num_timesteps=False)  # from the global random state it was saved in
    loaded = load_model(path, envs(seed=9), device="cpu", restore_rng=True)
    assert all(torch.equal(before[k], v) for k, v in loaded.policy.state_dict().items())
    assert (loaded.num_timesteps, loaded._n_updates) == (300, 125)  # one update per vector step after 50 steps
    assert loaded.replay_buffer.pos == 150 and not loaded.replay_buffer.full
    loaded.learn(120, reset_num_timesteps=False)
    # the same noise, minibatches and Adam steps: the resumed model is the one that never stopped
    after = loaded.policy.state_dict()
    assert all(torch.equal(v, after[k]) for k, v in trained.policy.state_dict().items())
    np.testing.assert_array_equal(loaded.predict(OBS, deterministic=True)[0], trained.predict(OBS, deterministic=True)[0])


def test_a_spiking_policy_and_ddpg_round_trip(tmp_path):
    model = sb3.DDPG(SpikingTD3Policy, envs(), learning_starts=30, batch_size=8, buffer_size=200, seed=1, device="cpu",
                     policy_kwargs={"time_steps": 3, "hidden": [8], "net_arch": [8], "compile": False})
    model.learn(60)
    save_model(model, tmp_path / "ddpg.safetensors", include_replay_buffer=False)
    loaded = load_model(tmp_path / "ddpg.safetensors")
    assert type(loaded) is sb3.DDPG and loaded.policy_delay == 1 and loaded.replay_buffer.pos == 0
    model.policy.seed_encoder(5)
    loaded.policy.seed_encoder(5)
    np.testing.assert_array_equal(loaded.predict(OBS, deterministic=True)[0], model.predict(OBS, deterministic=True)[0])


def test_what_a_checkpoint_cannot_hold_is_refused_before_writing(tmp_path):
    ou = td3(action_noise=OrnsteinUhlenbeckActionNoise(np.zeros(1), np.full(1, 0.1)))
    with pytest.raises(ValueError, match="action_noise must be None, NormalActionNoise .* got OrnsteinUhlenbeckActionNoise"):
        save_model(ou, tmp_path / "ou.safetensors")
    scheduled = td3(learning_rate=lambda progress: 1e-3 * progress)
    with pytest.raises(ValueError, match="learning_rate must be a constant"):
        save_model(scheduled, tmp_path / "schedule.safetensors")
    assert not list(tmp_path.iterdir())


def test_files_that_are_not_such_a_checkpoint_are_refused_naming_them(trained, tmp_path):
    trained.save(tmp_path / "sb3.zip")  # SB3's own format: a zip of pickles, never unpickled here
    with pytest.raises(CheckpointError, match="sb3.zip is a zip, as SB3's own model.save writes, .* it was not read"):
        load_model(tmp_path / "sb3.zip")
    from spikerl.agents import DDPG, HDDPG
    from spikerl.convert import main as convert_main

    # spikerl's own loaders and its converter of old pickles point an SB3 zip to the SB3 checkpoints
    with pytest.raises(CheckpointError, match=r"sb3.zip is a Stable-Baselines3 model zip, .* not read.*integrations.sb3_checkpoint.save_model"):
        HDDPG.load(tmp_path / "sb3.zip")
    assert convert_main(["--trust", str(tmp_path / "sb3.zip"), str(tmp_path / "converted.pt")]) == 2
    assert not (tmp_path / "converted.pt").exists()

    agent = DDPG(trained.observation_space, trained.action_space)
    agent.save(tmp_path / "agent.pt")
    with pytest.raises(CheckpointError, match="agent.pt is not an SB3 model checkpoint"):
        load_model(tmp_path / "agent.pt")
    path = save_model(trained, tmp_path / "td3.safetensors")
    record, tensors = read_checkpoint(path)
    from spikerl.agents.checkpoint import save_checkpoint

    narrower = {**record, "policy_kwargs": {"net_arch": [8, 8]}}  # the weights no longer fit the policy
    save_checkpoint(tmp_path / "narrow.safetensors", narrower, tensors)
    with pytest.raises(CheckpointError, match="narrow.safetensors does not hold a loadable TD3 model: .*size mismatch"):
        load_model(tmp_path / "narrow.safetensors")


def test_only_the_filled_rows_of_the_buffer_are_written_and_a_wrapped_buffer_round_trips(trained, tmp_path):
    path = save_model(trained, tmp_path / "td3.safetensors")
    record, tensors = read_checkpoint(path)
    filled = trained.replay_buffer.pos
    assert tensors["replay/observations"].shape == (filled, 2, 3) < trained.replay_buffer.observations.shape
    wrapped = td3(buffer_size=60)  # 30 rows per env: 300 steps wrap it
    wrapped.learn(100)
    assert wrapped.replay_buffer.full
    loaded = load_model(save_model(wrapped, tmp_path / "wrapped.safetensors"), device="cpu")
    for name in ("observations", "actions", "rewards", "dones"):
        np.testing.assert_array_equal(getattr(loaded.replay_buffer, name), getattr(wrapped.replay_buffer, name))
    assert (loaded.replay_buffer.pos, loaded.replay_buffer.full) == (wrapped.replay_buffer.pos, True)


def test_a_file_holding_every_row_of_capacity_as_earlier_ones_did_still_loads(trained, tmp_path):
    from spikerl.agents.checkpoint import save_checkpoint

    record, tensors = read_checkpoint(save_model(trained, tmp_path / "td3.safetensors"))
    for name in ("observations", "next_observations", "actions", "rewards", "dones", "timeouts"):
        tensors[f"replay/{name}"] = torch.from_numpy(getattr(trained.replay_buffer, name).copy())
    loaded = load_model(save_checkpoint(tmp_path / "old.safetensors", record, tensors), device="cpu")
    np.testing.assert_array_equal(loaded.replay_buffer.observations, trained.replay_buffer.observations)
