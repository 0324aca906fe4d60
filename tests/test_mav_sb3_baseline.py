"""SB3's TD3 as the MAV runs' baseline (``agent: sb3-td3``): the same sweep, training and evaluation path."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch

pytest.importorskip("stable_baselines3", reason="the sb3-td3 baseline needs the sb3 extra, which the test extra holds")

from spikerl.agents.checkpoint import read_checkpoint

from mav_nav.experiment.results import digest_run
from mav_nav.experiment.spec import resolve
from mav_nav.experiment.training import episode_rows, load_for_inference, train
from mav_tiny import tiny_overrides, write_tiny_files


def tiny_td3(files, stages=(3, 2), **overrides):
    world = str(files / "tiny.json")
    return resolve(overrides={**tiny_overrides(files), "agent": "sb3-td3",
                              "curriculum": [{"world": world, "episodes": n} for n in stages], **overrides})


def test_the_sb3_td3_cell_trains_and_evaluates_through_the_sweep(tmp_path):
    pytest.importorskip("ray.tune", reason="the sweep's Ray Tune is in the test extra")
    files, root = write_tiny_files(tmp_path), tmp_path / "runs"
    tiny_td3(files).write(files / "tiny-spec.json")
    sweep = subprocess.run([sys.executable, "-m", "mav_nav", "sweep", "--spec", str(files / "tiny-spec.json"),
                            "--agents", "sb3-td3", "--seeds", "0", "--worlds", "eval-1", "--pairs", "2",
                            "--root", str(root), "--workers", "1"], capture_output=True, text=True, timeout=600)
    assert sweep.returncode == 0 and "sb3-td3-s0: done" in sweep.stdout, sweep.stdout + sweep.stderr
    run_dir = root / "sb3-td3-s0"
    row = digest_run(run_dir)
    assert (row["method"], row["agent"], row["finished"], row["backend"]) == ("SB3-TD3", "sb3-td3", True, None)
    assert [s["episodes"] for s in row["stages"]] == [3, 2] and row["evaluation"]["eval-1"]["episodes"] == 2
    summary = json.loads((run_dir / "eval" / "summary-eval-1.json").read_text())
    assert summary["agent"] == "SB3TD3" and summary["sensor"] == "kinect"
    record, _ = read_checkpoint(run_dir / "checkpoint.pt")  # data only: safetensors and a JSON record
    assert record["algorithm"] == "TD3" and record["policy_kwargs"]["n_critics"] == 2
    assert record["metadata"]["spec"]["agent"] == "sb3-td3"


def test_a_run_resumed_at_a_stage_boundary_repeats_the_run_that_never_stopped(tmp_path):
    files = write_tiny_files(tmp_path)
    whole = train(tmp_path / "whole", tiny_td3(files), progress_bar=False)
    train(tmp_path / "resumed", tiny_td3(files, stages=(3,)), progress_bar=False)
    resumed = train(tmp_path / "resumed", tiny_td3(files), resume=True, progress_bar=False)
    assert episode_rows(tmp_path / "whole") == episode_rows(tmp_path / "resumed")
    assert (whole.num_timesteps, whole.num_updates, whole.num_episodes) == (
        resumed.num_timesteps, resumed.num_updates, resumed.num_episodes)
    mine, theirs = whole.model.policy.state_dict(), resumed.model.policy.state_dict()
    assert all(torch.equal(mine[k], theirs[k]) for k in mine)
    flying = load_for_inference(tmp_path / "whole" / "checkpoint.pt")
    observations = torch.rand(4, *whole.model.observation_space.shape).numpy()
    assert (flying.predict(observations)[0] == whole.predict(observations)[0]).all()


@pytest.mark.parametrize("overrides, message", [
    ({"config.actor_lr": 1e-3}, r"config.actor_lr and config.critic_lr must be equal .* got 0.001 and 0.0001"),
    ({"config.noise_std_final": 0.05}, r"config.noise_std_final must equal config.noise_std .* got 0.05 and 0.3"),
    ({"task.privileged_critic": True}, r"task.privileged_critic must be false"),
    ({"restart_noise": True}, r"restart_noise must be false"),
    ({"task.action_map": "box"}, r"task.action_map must be 'eq7', which SB3's actor does not read .* got 'box'"),
    ({"task.vz_limit": 0.1}, r"task.vz_limit must be the env's 0.18: .* got 0.1"),
])
def test_settings_sb3_cannot_honour_are_refused_by_name(overrides, message):
    with pytest.raises(ValueError, match=message):
        resolve(overrides={"agent": "sb3-td3", **overrides})
