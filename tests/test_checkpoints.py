"""Checkpoints hold only data: no load path runs code, and a bad file is refused whole, by name.

Faults injected here: crafted pickles, truncated, bit-flipped, empty, random and foreign files,
records that lie (negative counters, NaN weights, another T or normalizer), writes that fail
mid-save, and kill -9 during training and during a save.
"""

from __future__ import annotations

import json
import os
import pickle
import signal
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
import safetensors.torch
import torch
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spikerl.agents import DDPG, HDDPG, AgentConfig, load_agent
from spikerl.agents.checkpoint import (CheckpointError, read_checkpoint, remove_stale_temporaries, save_checkpoint,
                                       stale_temporaries)
from spikerl.agents.metrics import truncate_metrics
from spikerl.convert import convert, main as convert_main

TINY = dict(actor_hidden=(8,), critic_hidden=(8,), batch_size=8, learning_starts=16, buffer_size=200, time_steps=3)


def pendulum() -> gym.Env:
    return gym.make("Pendulum-v1", max_episode_steps=20)


def trained(cls=HDDPG, steps: int = 40, **overrides) -> HDDPG | DDPG:
    env = pendulum()
    return cls(env.observation_space, env.action_space, AgentConfig(**{**TINY, **overrides})).learn(
        env, steps, progress_bar=False)


def snapshot(agent) -> dict:
    """Everything a load could change, as plain values."""
    return {"modules": {n: {k: v.clone() for k, v in m.state_dict().items()} for n, m in agent._modules().items()},
            "counters": (agent.num_timesteps, agent.num_updates, agent.num_episodes, agent.exploration_start),
            "generator": agent.generator.get_state().clone(), "rng": agent.rng.bit_generator.state,
            "replay": agent.replay.states[:len(agent.replay)].clone(), "size": len(agent.replay),
            "optimizer": {k: v.clone() for s in agent.actor_optimizer.state_dict()["state"].values() for k, v in s.items()}}


def assert_unchanged(before: dict, agent) -> None:
    after = snapshot(agent)
    assert after["counters"] == before["counters"] and after["rng"] == before["rng"] and after["size"] == before["size"]
    assert torch.equal(after["generator"], before["generator"])
    assert torch.equal(after["replay"], before["replay"])
    for name, state in before["modules"].items():
        for key, value in state.items():
            assert torch.equal(after["modules"][name][key], value), f"{name}.{key} changed"
    for key, value in before["optimizer"].items():
        assert torch.equal(after["optimizer"][key], value)


class Payload:
    """Unpickling this runs ``os.system``: what a malicious checkpoint would do."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return os.system, (f"touch {self.marker}",)


def malicious(path: Path, marker: Path, zipped: bool) -> Path:
    if zipped:
        torch.save({"format": 1, "agent_class": "HDDPG", "payload": Payload(marker)}, path)  # torch's zip archive
    else:
        path.write_bytes(pickle.dumps(Payload(marker), protocol=2))
    return path


@pytest.mark.parametrize("zipped", [True, False], ids=["torch-zip", "bare-pickle"])
def test_a_crafted_pickle_runs_nothing_on_any_library_load_path(tmp_path, zipped):
    marker = tmp_path / "pwned"
    bad = malicious(tmp_path / "evil.pt", marker, zipped)
    agent = trained()
    loads = [lambda: HDDPG.load(bad), lambda: DDPG.load(bad), lambda: load_agent(bad),
             lambda: agent.load_parameters(bad), lambda: read_checkpoint(bad)]
    for load in loads:
        with pytest.raises(CheckpointError, match=r"evil.pt is a pickle checkpoint .* it was not read. .*"
                                                  r"python -m spikerl.convert --trust OLD.pt NEW.pt"):
            load()
    assert not marker.exists()
    # the crafted file is a real exploit: unpickling it does run the command
    pickle.loads(pickle.dumps(Payload(marker)))
    assert marker.exists()


def test_a_crafted_pickle_runs_nothing_on_any_cli_path(tmp_path):
    from mav_nav.experiment.cli import main
    from mav_nav.experiment.demo import run_demo

    marker = tmp_path / "pwned"
    policies = tmp_path / "policies"
    policies.mkdir()
    for name in ("hddpg-stbp-T5.pt", "ddpg.pt"):
        malicious(policies / name, marker, zipped=True)
    (policies / "policies.json").write_text(json.dumps({"hddpg-stbp-T5.pt": {}, "ddpg.pt": {}}))
    from mav_tiny import train_args, write_tiny_files

    run = tmp_path / "run"
    main(train_args(write_tiny_files(tmp_path), run))  # a real run, whose checkpoint is then swapped
    malicious(run / "checkpoint.pt", marker, zipped=True)
    evil = str(policies / "ddpg.pt")
    commands = [["evaluate", "--checkpoint", evil, "--worlds", "eval-1", "--pairs", "1", "--out", str(tmp_path / "e")],
                ["export", "--checkpoint", evil, "--out", str(tmp_path / "a.nir")],
                ["energy", "--checkpoint", evil, "--pairs", "1"],
                ["train", "--out", str(run), "--resume", "--no-progress"],
                ["ship", "--run", str(run), "--out", str(tmp_path / "s.pt"), "--command-line", "x"]]
    for command in commands:
        with pytest.raises((CheckpointError, SystemExit)) as refused:
            main(command)
        assert "pickle checkpoint" in str(refused.value) or refused.value.code == 2
    with pytest.raises(CheckpointError, match="pickle checkpoint"):
        run_demo(tmp_path / "demo", pairs=1, policy_dir=policies)
    assert not marker.exists()


@pytest.mark.parametrize("damage", ["empty", "truncated", "random", "torn-header", "foreign-safetensors",
                                    "record-list", "record-foreign", "not-json", "one-bit-in-a-weight"])
def test_a_corrupt_or_foreign_file_is_refused_by_name(tmp_path, damage):
    agent = trained()
    good = tmp_path / "good.pt"
    agent.save(good)
    data = good.read_bytes()
    path = tmp_path / f"{damage}.pt"
    if damage == "empty":
        path.write_bytes(b"")
    elif damage == "truncated":
        path.write_bytes(data[:len(data) // 2])
    elif damage == "random":
        path.write_bytes(np.random.default_rng(0).bytes(4096))
    elif damage == "torn-header":
        path.write_bytes(data[:40])
    elif damage == "one-bit-in-a-weight":  # still a well-formed file: only the checksum tells
        flipped = bytearray(data)
        flipped[-7] ^= 1
        path.write_bytes(bytes(flipped))
    elif damage == "foreign-safetensors":
        path.write_bytes(safetensors.torch.save({"w": torch.zeros(3)}))
    elif damage == "not-json":
        path.write_bytes(safetensors.torch.save({"w": torch.zeros(3)}, metadata={"spikerl": "{not json"}))
    else:
        record = [1, 2] if damage == "record-list" else {"hello": "world"}
        path.write_bytes(safetensors.torch.save({"w": torch.zeros(3)}, metadata={"spikerl": json.dumps(record)}))
    before = snapshot(agent)
    for load in (lambda: HDDPG.load(path), lambda: load_agent(path), lambda: agent.load_parameters(path)):
        with pytest.raises(CheckpointError, match=f"{damage}.pt"):
            load()
    assert_unchanged(before, agent)


@pytest.fixture(scope="module")
def good_checkpoint(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("bytes") / "good.pt"
    trained(DDPG, steps=30).save(path)
    return path


@settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.data())
def test_any_damage_to_the_bytes_loads_or_is_the_named_error(good_checkpoint, data):
    """Hypothesis over checkpoint bytes: truncations, flipped bits, overwritten runs of bytes."""
    directory = good_checkpoint.parent
    raw = bytearray(good_checkpoint.read_bytes())
    kind = data.draw(st.sampled_from(["truncate", "flip", "overwrite"]))
    if kind == "truncate":
        raw = raw[:data.draw(st.integers(0, len(raw) - 1))]
    elif kind == "flip":
        for _ in range(data.draw(st.integers(1, 8))):
            raw[data.draw(st.integers(0, len(raw) - 1))] ^= 1 << data.draw(st.integers(0, 7))
    else:
        start = data.draw(st.integers(0, len(raw) - 1))
        chunk = data.draw(st.binary(min_size=1, max_size=64))
        raw[start:start + len(chunk)] = chunk
    damaged = directory / "damaged.pt"
    damaged.write_bytes(bytes(raw))
    try:
        agent = load_agent(damaged)
    except CheckpointError as error:
        assert "damaged.pt" in str(error)
    else:  # a change the checksum does not cover (the header's padding, say) must still act finitely
        action, _ = agent.predict(np.zeros(3, np.float32))
        assert np.isfinite(action).all()


def lying(tmp_path: Path, agent, change) -> Path:
    """A checkpoint of ``agent`` whose record or tensors ``change(record, tensors)`` altered."""
    agent.save(tmp_path / "true.pt")
    record, tensors = read_checkpoint(tmp_path / "true.pt")
    change(record, tensors)
    return save_checkpoint(tmp_path / "lying.pt", record, tensors)


@pytest.mark.parametrize("change, message", [
    (lambda r, t: r["counters"].update(num_timesteps=-7), r"counters must hold .* ints >= 0"),
    (lambda r, t: r["counters"].update(num_updates=True), r"counters must hold .* ints >= 0"),
    (lambda r, t: t["modules/actor/net.layers.0.weight"].view(-1).__setitem__(0, float("nan")),
     r"actor.net.layers.0.weight is not finite"),
    (lambda r, t: t.pop("modules/critic/net.0.bias"), r"critic: net.0.bias missing from the checkpoint"),
    (lambda r, t: r["replay"].update(size=10_000), r"replay size 10000 and position .* capacity 200"),
    (lambda r, t: t.__setitem__("generator", torch.zeros(3, dtype=torch.uint8)), r"generator must be a torch.uint8 state"),
    (lambda r, t: r.update(rng={"bit_generator": "MT19937"}), r"rng is not a PCG64 state"),
    (lambda r, t: r.update(format=7), r"not a spikerl agent checkpoint of format 2 \(found format 7\)"),
    # the same bytes read as other numbers: only the dtype tells
    (lambda r, t: t.__setitem__("modules/actor/net.layers.0.weight", t["modules/actor/net.layers.0.weight"].view(torch.int32)),
     r"actor: net.layers.0.weight is torch.int32 in the checkpoint but torch.float32 here"),
])
def test_a_checkpoint_that_lies_is_refused_whole_and_leaves_the_agent_untouched(tmp_path, change, message):
    agent = trained()
    path = lying(tmp_path, agent, change)
    other = trained(steps=30)
    before = snapshot(other)
    with pytest.raises(CheckpointError, match=message):
        other.load_parameters(path)
    assert_unchanged(before, other)
    with pytest.raises(CheckpointError, match=message):
        HDDPG.load(path)


@pytest.mark.parametrize("field, network", [("actor_hidden", "actor"), ("critic_hidden", "critic")])
def test_a_forged_width_is_refused_before_anything_is_built(tmp_path, field, network):
    # 10**9 units: building it would try to allocate about 24 GB
    path = lying(tmp_path, trained(), lambda r, t: r["config"].update({field: [10**9]}))
    with pytest.raises(CheckpointError, match=rf"lying.pt .*config.{field} is \[1000000000\] but the file's {network} "
                                              r"weights have hidden widths \[8\]"):
        load_agent(path)


def test_a_policy_file_naming_a_critic_wider_than_any_tensor_confirms_is_refused(tmp_path):
    trained().save_policy(tmp_path / "policy.pt")
    record, tensors = read_checkpoint(tmp_path / "policy.pt")
    record["config"]["critic_hidden"] = [10**9]
    with pytest.raises(CheckpointError, match=r"config.critic_hidden is \[1000000000\]: wider than 4096 for a critic the "
                                              "file does not hold"):
        load_agent(save_checkpoint(tmp_path / "wide.pt", record, tensors))
    record["config"]["critic_hidden"] = [32]  # a narrower fresh critic is the file's to choose
    assert load_agent(save_checkpoint(tmp_path / "narrow.pt", record, tensors)).config.critic_hidden == (32,)


def test_a_file_without_a_checksum_is_refused_unless_trusted_then_given_one(tmp_path):
    from spikerl.agents.checkpoint import RECORD_KEY, add_checksum

    agent = trained()
    agent.save(tmp_path / "good.pt")
    record, tensors = read_checkpoint(tmp_path / "good.pt")
    bare = tmp_path / "bare.pt"
    bare.write_bytes(safetensors.torch.save(tensors, metadata={RECORD_KEY: json.dumps(record)}))
    for load in (lambda: load_agent(bare), lambda: agent.load_parameters(bare)):
        with pytest.raises(CheckpointError, match=r"bare.pt has no 'sha256' checksum, so it cannot be verified; .*add_checksum"):
            load()
    assert read_checkpoint(bare, trust_unverified=True)[0] == record
    add_checksum(bare)
    loaded = load_agent(bare)
    assert all(torch.equal(a, b) for a, b in zip(loaded.actor.parameters(), agent.actor.parameters()))
    before = bare.read_bytes()
    add_checksum(bare)  # a verified file is left as it is
    assert bare.read_bytes() == before


def test_several_problems_are_named_together(tmp_path):
    def change(record, tensors):
        record["counters"]["num_episodes"] = -1
        tensors["modules/actor/net.layers.0.bias"][0] = float("inf")

    with pytest.raises(CheckpointError, match=r"actor.net.layers.0.bias is not finite; .*counters must hold"):
        HDDPG.load(lying(tmp_path, trained(), change))


def test_load_parameters_refuses_another_t_normalizer_or_critic_before_changing_anything(tmp_path):
    trained().save(tmp_path / "plain.pt")
    for other, message in [(trained(twin_critics=True), "config field twin_critics is False in the checkpoint but True"),
                           (trained(time_steps=5), "config field time_steps is 3 in the checkpoint but 5"),
                           (trained(observation_population=4), "normalizer is .* in the checkpoint but")]:
        before = snapshot(other)
        with pytest.raises(CheckpointError, match=f"plain.pt does not fit this HDDPG: .*{message}"):
            other.load_parameters(tmp_path / "plain.pt")
        assert_unchanged(before, other)


def test_nan_weights_are_refused_on_predict_not_acted_on_as_silence():
    agent = trained(steps=20)
    with torch.no_grad():
        agent.actor.net.layers[0].weight[0, 0] = float("nan")
    with pytest.raises(FloatingPointError, match="actor parameter net.layers.0.weight is not finite"):
        agent.predict(np.zeros(3, np.float32))
    with pytest.raises(FloatingPointError, match="refusing to save: actor.net.layers.0.weight is not finite"):
        agent.save("/nonexistent/never-written.pt")
    with torch.no_grad():
        agent.actor.net.layers[0].weight[0, 0] = 3e38  # finite, but the weights' norm overflows
        agent.actor.net.layers[1].bias[0] = -float("inf")
    with pytest.raises(FloatingPointError, match="actor parameter net.layers.1.bias is not finite"):
        agent.predict(np.zeros(3, np.float32))
    with torch.no_grad():
        agent.actor.net.layers[1].bias[0] = 0.0
    assert agent.predict(np.zeros(3, np.float32))[0].shape == agent.action_space.shape  # huge is not broken


def test_an_empty_batch_predicts_no_actions():
    actions, _ = trained(steps=20).predict(np.zeros((0, 3), np.float32))
    assert actions.shape == (0, 1) and actions.dtype == np.float32


def test_a_write_that_fails_mid_save_keeps_the_previous_checkpoint(tmp_path, monkeypatch):
    """A full disk: the file write raises half-way through the payload."""
    path = tmp_path / "ckpt.pt"
    agent = trained()
    agent.save(path)
    saved = path.read_bytes()
    real_write = os.fdopen

    def filling(fd, mode="r", *args, **kwargs):
        handle = real_write(fd, mode, *args, **kwargs)
        original = handle.write

        def write(data):
            original(data[:len(data) // 2])
            raise OSError(28, "No space left on device")

        handle.write = write
        return handle

    monkeypatch.setattr(os, "fdopen", filling)
    agent.learn(pendulum(), 20, progress_bar=False)
    with pytest.raises(OSError, match="No space left"):
        agent.save(path)
    monkeypatch.undo()
    assert path.read_bytes() == saved and stale_temporaries(path) == []
    assert HDDPG.load(path).num_timesteps == 40


def test_stale_temporaries_of_killed_saves_are_found_and_removed(tmp_path):
    path = tmp_path / "checkpoint.pt"
    leftovers = [tmp_path / ".checkpoint.pt.abc123.tmp", tmp_path / ".checkpoint.pt.x_y.tmp"]
    for leftover in leftovers:
        leftover.write_bytes(b"half a checkpoint")
    (tmp_path / ".progress.json.q.tmp").write_bytes(b"{")  # another file's: not this one's
    assert stale_temporaries(path) == sorted(leftovers)
    assert remove_stale_temporaries(path) == sorted(leftovers)
    assert stale_temporaries(path) == [] and (tmp_path / ".progress.json.q.tmp").exists()


def test_metrics_are_truncated_to_the_checkpoint(tmp_path):
    path = tmp_path / "metrics.jsonl"
    rows = [{"kind": "episode", "step": s} for s in (10, 20, 30, 40)]
    path.write_text("".join(json.dumps(r) + "\n" for r in rows) + '{"kind": "epi')  # torn by a kill mid-write
    assert truncate_metrics(path, 20) == 3
    assert [json.loads(line)["step"] for line in path.read_text().splitlines()] == [10, 20]
    assert truncate_metrics(path, 20) == 0 and truncate_metrics(tmp_path / "none.jsonl", 5) == 0


def legacy_dict(agent) -> dict:
    """A checkpoint as spikerl's first format (``torch.save`` of this dict) wrote it, with the
    fields files from before ``critic_observation_space`` and ``exploration_start`` lacked left out."""
    replay = agent.replay.state_dict()
    del replay["critic_extras"], replay["next_critic_extras"]
    return {"format": 1, "agent_class": type(agent).__name__, "config": agent.config.to_dict(),
            "observation_space": agent._description()["observation_space"],
            "action_space": agent._description()["action_space"],
            "normalizer": agent.normalizer, "action_map": agent.action_map,
            "modules": {n: m.state_dict() for n, m in agent._modules().items()},
            "optimizers": {"actor": agent.actor_optimizer.state_dict(), "critic": agent.critic_optimizer.state_dict()},
            "generator": agent.generator.get_state(), "predict_generator": agent.predict_generator.get_state(),
            "rng": agent.rng.bit_generator.state,
            "counters": {"num_timesteps": agent.num_timesteps, "num_updates": agent.num_updates,
                         "num_episodes": agent.num_episodes},
            "replay": replay}


@pytest.mark.parametrize("cls", [HDDPG, DDPG])
def test_an_old_pickle_is_refused_and_converts_once_trusted_into_the_same_agent(tmp_path, cls, capsys):
    agent = trained(cls, observation_population=3)
    old, new = tmp_path / "old.pt", tmp_path / "new.pt"
    torch.save(legacy_dict(agent), old)
    with pytest.raises(CheckpointError, match="pickle checkpoint"):
        cls.load(old)
    assert convert_main([str(old), str(new)]) == 2  # no --trust: warned, refused, nothing read
    assert "runs whatever code it carries" in capsys.readouterr().err and not new.exists()
    assert convert_main(["--trust", str(old), str(new)]) == 0
    converted = cls.load(new)
    assert_unchanged(snapshot(agent), converted)
    assert converted.critic_observation_space is None and converted.exploration_start == 0
    obs = np.stack([pendulum().observation_space.sample() for _ in range(4)])
    np.testing.assert_array_equal(agent.predict(obs, generator=torch.Generator().manual_seed(5))[0],
                                  converted.predict(obs, generator=torch.Generator().manual_seed(5))[0])
    # and it trains on exactly as the original would
    for a, b in zip(agent.learn(pendulum(), 20, progress_bar=False).actor.parameters(),
                    converted.learn(pendulum(), 20, progress_bar=False).actor.parameters()):
        assert torch.equal(a, b)


def test_converting_something_else_is_refused(tmp_path):
    torch.save({"weights": torch.zeros(2)}, tmp_path / "foreign.pt")
    with pytest.raises(CheckpointError, match="not a format-1 spikerl checkpoint"):
        convert(tmp_path / "foreign.pt", tmp_path / "out.pt")
    assert convert_main(["--trust", str(tmp_path / "missing.pt"), str(tmp_path / "out.pt")]) == 2


def test_no_weights_only_false_outside_the_guarded_converter():
    root = Path(__file__).resolve().parents[1]
    hits = [str(path.relative_to(root)) for folder in ("spikerl", "examples") for path in (root / folder).rglob("*.py")
            if "weights_only=False" in path.read_text()]
    assert hits == ["spikerl/convert.py"]


def kill_during(tmp_path: Path, files: Path, when: str) -> tuple[Path, int]:
    """Start a tiny MAV run, SIGKILL it once its first checkpoint exists (``"training"``) or while
    a save is being written (``"save"``); return the run directory and the steps of its checkpoint."""
    from mav_tiny import train_args

    out = tmp_path / when
    cmd = [sys.executable, "-m", "mav_nav", *train_args(files, out, "--checkpoint-seconds", "0.01", episodes=(8, 2))]
    process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    def ready() -> bool:  # a checkpoint exists, and for "save" the next one is being written
        return (out / "checkpoint.pt").exists() and (when != "save" or bool(stale_temporaries(out / "checkpoint.pt")))

    while not ready() and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.002)
    process.send_signal(signal.SIGKILL)
    process.wait()
    assert (out / "checkpoint.pt").exists(), f"the run ended before a checkpoint ({process.returncode})"
    return out, load_agent(out / "checkpoint.pt").num_timesteps


@pytest.mark.parametrize("when", ["training", "save"])
def test_kill_9_then_resume_loses_at_most_the_steps_since_the_last_checkpoint(tmp_path, when, capsys):
    from mav_nav.experiment.cli import main
    from mav_tiny import write_tiny_files

    files = write_tiny_files(tmp_path)
    out, saved_steps = kill_during(tmp_path, files, when)
    main(["train", "--out", str(out), "--resume", "--no-progress"])
    assert "which is not running: that training was interrupted" in capsys.readouterr().err
    agent = load_agent(out / "checkpoint.pt")
    progress = json.loads((out / "progress.json").read_text())
    assert [s["episodes"] for s in progress["completed"]] == [8, 2] and agent.num_episodes >= 10
    rows = [json.loads(line) for line in open(out / "metrics.jsonl")]
    steps = [r["step"] for r in rows if r["kind"] == "episode"]
    assert steps == sorted(steps), "the step column went backwards: lost episodes were logged twice"
    episodes = [r["episode"] for r in rows if r["kind"] == "episode"]
    assert episodes == list(range(1, len(episodes) + 1))
    # nothing before the checkpoint was lost: the resumed run went on from its steps
    assert saved_steps > 0 and agent.num_timesteps > saved_steps
    assert stale_temporaries(out / "checkpoint.pt") == []


def test_a_checkpoint_made_before_adams_fused_step_resumes_with_the_fused_step(tmp_path):
    agent = trained(DDPG, steps=300, learning_starts=100, batch_size=32)
    path = agent.save(tmp_path / "a.pt")
    record, tensors = read_checkpoint(path)
    for groups in record["optimizers"].values():
        for group in groups:
            group["fused"] = None  # what files written by the loop-over-parameters Adam hold
    save_checkpoint(tmp_path / "old.pt", record, tensors)
    loaded = DDPG.load(tmp_path / "old.pt")
    assert all(g["fused"] is True for opt in (loaded.actor_optimizer, loaded.critic_optimizer) for g in opt.param_groups)
    state = agent.critic_optimizer.state_dict()["state"]
    assert all(torch.equal(state[i]["exp_avg"], entry["exp_avg"])
               for i, entry in loaded.critic_optimizer.state_dict()["state"].items())
    loaded.train_step()  # and the fused step runs on the restored moments
