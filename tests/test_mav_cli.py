"""``python -m mav_nav``: train, resume, evaluate, export and energy, end to end on tiny settings."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from spikerl.agents import load_agent

from mav_nav.experiment.cli import main
from mav_nav.task.task_settings import DEFAULT_HISTORY, TaskSettings
from mav_nav.experiment.spec import Stage, resolve
from mav_nav.experiment.training import SPEC_KEY, EvaluationPolicy, checkpoint_spec, hold_run_dir, make_agent, run_spec, train
from mav_tiny import TINY, refused, tiny_spec, train_args, write_tiny_files


def stored(run_dir, field: str):
    """The JSON value of ``field`` (a dotted spec field name) in the spec of the run in ``run_dir``."""
    return run_spec(run_dir).flat()[field]


@pytest.fixture
def files(tmp_path):
    return write_tiny_files(tmp_path)


def test_train_runs_the_curriculum_and_refuses_to_overwrite(files):
    out = files / "run"
    main(train_args(files, out))
    progress = json.loads((out / "progress.json").read_text())
    assert [s["episodes"] for s in progress["completed"]] == [2, 2]
    assert progress["completed"][1]["last_episode"] >= 4
    assert (out / "stage-1-tiny.pt").exists() and (out / "stage-2-tiny.pt").exists()
    # a stage snapshot is for evaluating, so it leaves out the replay buffer that resuming needs
    assert len(load_agent(out / "stage-2-tiny.pt").replay) == 0 < len(load_agent(out / "checkpoint.pt").replay)
    episodes = [r for r in map(json.loads, open(out / "metrics.jsonl")) if r["kind"] == "episode"]
    assert len(episodes) >= 4
    agent = load_agent(out / "checkpoint.pt")
    # the task's 10-field population code of the state and of its default history's 3 earlier ones
    assert stored(out, "task.history") == list(DEFAULT_HISTORY) == [10, 20, 40]
    assert agent.actor.net.sizes == (4 * 21 * 10, 16, 4) and agent.num_updates > 0
    with pytest.raises(SystemExit, match="already holds a run; pass resume=True \\(--resume\\)") as refused:
        main(train_args(files, out))
    assert refused.value.code == 2


def test_a_run_directory_in_training_elsewhere_is_refused_and_released_when_that_ends(files):
    out = files / "held"
    with hold_run_dir(out):
        with pytest.raises(SystemExit, match=f"being trained by another process \\(pid {os.getpid()}\\)"):
            main(train_args(files, out))
        assert not (out / "checkpoint.pt").exists()
    main(train_args(files, out))
    assert (out / "checkpoint.pt").exists()
    with hold_run_dir(out):  # the finished train let go of it
        pass


def test_a_privileged_critic_sees_the_surroundings_the_actor_does_not_and_a_resume_keeps_it(files):
    out, plain = files / "privileged", files / "plain"
    main(train_args(files, out, "--privileged-critic"))
    assert stored(out, "task.privileged_critic") is True
    agent = load_agent(out / "checkpoint.pt")
    assert agent.actor.net.sizes[0] == 4 * 21 * 10  # the observation alone
    assert agent.critic.net[0].in_features == 4 * 21 * 10 + 8 + agent.action_map.channels
    extras = agent.replay.critic_extras[:len(agent.replay)]
    assert extras.shape[1] == 8 and 0 <= extras.min() and extras.max() <= 1 and (extras < 1).any()
    main(["train", "--out", str(out), "--resume", "--add-stage", str(files / "tiny.json"), "1", "--no-progress"])  # no flag: kept
    assert load_agent(out / "checkpoint.pt").critic_observation_space is not None
    main(train_args(files, plain))
    assert stored(plain, "task.privileged_critic") is False
    with pytest.raises(SystemExit, match=r"these differ: task.privileged_critic: false → true"):
        main(train_args(files, plain, "--resume", "--privileged-critic"))


def test_an_obstacle_memory_run_widens_the_actors_input_and_is_evaluated_and_shipped_with_it(files):
    out, plain = files / "memory", files / "plain"
    main(train_args(files, out, "--obstacle-memory"))
    assert stored(out, "task.obstacle_memory") is True
    agent = load_agent(out / "checkpoint.pt")
    assert agent.actor.net.sizes[0] == (4 * 21 + 8) * 10  # the frames and the 8 remembered sectors
    assert agent.replay.states[:len(agent.replay), -8:].max() > 0  # the tiny world's pillar was seen
    main(["train", "--out", str(out), "--resume", "--add-stage", str(files / "tiny.json"), "1", "--no-progress"])  # no flag: kept
    assert stored(out, "task.obstacle_memory") is True
    # evaluate finds it in the checkpoint's embedded spec, and so in a shipped copy
    main(["evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(out / "eval")])
    assert json.loads((out / "eval" / "summary-eval-1.json").read_text())["obstacle_memory"] is True
    main(["ship", "--run", str(out), "--out", str(files / "policies" / "m.pt"), "--command-line", "train --obstacle-memory"])
    assert checkpoint_spec(files / "policies" / "m.pt") == run_spec(out)  # the shipped file carries its spec
    main(["evaluate", "--checkpoint", str(files / "policies" / "m.pt"), "--worlds", "eval-1", "--pairs", "1",
          "--out", str(files / "shipped-eval")])
    assert json.loads((files / "shipped-eval" / "summary-eval-1.json").read_text())["obstacle_memory"] is True
    main(train_args(files, plain))
    assert stored(plain, "task.obstacle_memory") is False
    with pytest.raises(SystemExit, match=r"these differ: task.obstacle_memory: false → true"):
        main(train_args(files, plain, "--resume", "--obstacle-memory"))
    with pytest.raises(ValueError, match="these differ: task.obstacle_memory: false → true"):
        train(plain, tiny_spec(files).replace(task=TaskSettings(obstacle_memory=True)), resume=True)


def test_a_run_records_its_sensor_is_evaluated_through_it_and_refuses_another_on_resume(files):
    kinect, old = files / "kinect", files / "old"
    main(train_args(files, kinect))
    assert stored(kinect, "task.sensor") == "kinect"  # the task's default
    main(train_args(files, old, "--sensor", "all-pixels"))
    assert stored(old, "task.sensor") == "all-pixels"
    main(["evaluate", "--checkpoint", str(old / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(old / "eval")])
    assert json.loads((old / "eval" / "summary-eval-1.json").read_text())["sensor"] == "all-pixels"
    with pytest.raises(SystemExit, match='these differ: task.sensor: "all-pixels" → "kinect"'):
        main(train_args(files, old, "--resume", "--sensor", "kinect"))
    with pytest.raises(ValueError, match='these differ: task.sensor: "kinect" → "all-pixels"'):
        train(kinect, tiny_spec(files).replace(task=TaskSettings(sensor="all-pixels")), resume=True)
    grid = files / "grid-2x6"  # another patch grid trains and flies through the same path
    main(train_args(files, grid, "--sensor", "kinect-2x6"))
    assert stored(grid, "task.sensor") == "kinect-2x6"


def test_a_box_action_map_gives_ddpg_one_rate_per_velocity_and_the_run_flies_and_labels_it(files):
    from mav_nav.experiment.results import spec_variant

    out = files / "box"
    main(train_args(files, out, "--agent", "ddpg", "--action-map", "box"))  # the later --agent wins
    agent = load_agent(out / "checkpoint.pt")
    assert agent.actor_sizes[-1] == 3 and agent.action_map.pairs is False  # (v_xy, v_yaw, v_z), one rate each
    rates = torch.tensor([[0.0, 0.5, 1.0]])
    np.testing.assert_allclose(agent.action_map(rates).numpy(), [[0.05, 0.0, 0.18]], atol=1e-6)  # low, centre, high
    assert "one rate per velocity (box action map)" in spec_variant(run_spec(out))
    main(["evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(out / "eval")])
    assert json.loads((out / "eval" / "summary-eval-1.json").read_text())["episodes"] == 1
    with pytest.raises(SystemExit, match='these differ: task.action_map: "box" → "eq7"'):
        main(train_args(files, out, "--agent", "ddpg", "--resume", "--action-map", "eq7"))


def test_a_vz_limit_narrows_the_commanded_vertical_speed_of_either_action_map_and_is_recorded(files):
    from mav_nav.experiment.results import spec_variant

    for name, rates in (("eq7", [[0.5, 0.5, 0.0, 1.0]]), ("box", [[0.5, 0.5, 1.0]])):
        out = files / name
        main(train_args(files, out, "--agent", "ddpg", "--action-map", name, "--vz-limit", "0.09"))
        agent = load_agent(out / "checkpoint.pt")
        assert agent.action_map(torch.tensor(rates))[0, 2].item() == pytest.approx(0.09)  # full climb: the limit
        assert stored(out, "task.vz_limit") == 0.09 and "v_z within ±0.09 m/s" in spec_variant(run_spec(out))
    with pytest.raises(SystemExit, match=r"vz_limit must be a speed in \(0, 0.18\] m/s"):
        main(train_args(files, files / "faster", "--vz-limit", "0.3"))


def test_history_alone_trains_on_the_papers_memoryless_state(files):
    out = files / "memoryless"
    main(train_args(files, out, "--history"))
    assert stored(out, "task.history") == []
    assert load_agent(out / "checkpoint.pt").actor.net.sizes == (21 * 10, 16, 4)


def test_restart_noise_starts_each_stage_at_the_initial_noise(files):
    out = files / "restarted"
    main(train_args(files, out, "--restart-noise"))
    progress = json.loads((out / "progress.json").read_text())
    assert stored(out, "restart_noise") is True
    agent = load_agent(out / "checkpoint.pt")
    assert agent.exploration_start == progress["completed"][0]["steps_at_end"] > 0
    noise = [r["noise_std"] for r in map(json.loads, open(out / "metrics.jsonl")) if r["kind"] == "train"]
    assert any(later > earlier for earlier, later in zip(noise, noise[1:]))  # σ rose again at the second stage
    with pytest.raises(ValueError, match="these differ: restart_noise: true → false"):
        train(out, tiny_spec(files, restart_noise=False), resume=True)


def test_history_run_trains_on_stacked_observations_and_is_evaluated_with_them(files, capsys):
    out = files / "history"
    main(train_args(files, out, "--history", "3", "6"))
    assert stored(out, "task.history") == [3, 6]
    assert load_agent(out / "checkpoint.pt").actor.net.sizes == (3 * 21 * 10, 16, 4)
    # evaluate flies it on the history its embedded spec names
    main(["evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(out / "eval")])
    assert json.loads((out / "eval" / "summary-eval-1.json").read_text())["history"] == [3, 6]
    with pytest.raises(ValueError, match="these differ: task.history: \\[3, 6\\] → \\[3\\]"):
        train(out, tiny_spec(files).replace(task=TaskSettings(history=(3,))), resume=True)
    # a shipped copy keeps the history in its record, and is flown with it
    main(["ship", "--run", str(out), "--out", str(files / "policies" / "h.pt"), "--command-line", "train --history 3 6"])
    assert checkpoint_spec(files / "policies" / "h.pt").task.history == (3, 6)
    main(["evaluate", "--checkpoint", str(files / "policies" / "h.pt"), "--worlds", "eval-1", "--pairs", "1",
          "--out", str(files / "shipped-eval")])
    assert json.loads((files / "shipped-eval" / "summary-eval-1.json").read_text())["history"] == [3, 6]


def envs_made(monkeypatch, attribute: str) -> list:
    """``attribute`` of every MAVNavEnv that training and evaluation make from now on, in order."""
    from mav_nav.task import pieces

    made = []

    class Recording(pieces.MAVNavEnv):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            made.append(getattr(self, attribute))

    monkeypatch.setattr(pieces, "MAVNavEnv", Recording)  # make_env builds every env training and evaluation fly
    return made


def test_a_training_collision_distance_ends_training_episodes_there_and_evaluation_keeps_table_1s(files, monkeypatch):
    from mav_nav.experiment import training
    from mav_nav.experiment.results import digest_run

    made = envs_made(monkeypatch, "collision_distance")
    out = files / "margin"
    main(train_args(files, out, "--collision-distance", "0.75"))
    assert stored(out, "task.collision_distance") == 0.75
    assert made.count(0.75) == 2 * 2  # both stages' two training envs
    assert ", trained to a 0.75 m collision distance," in digest_run(out)["variant"]  # beside the tiny setup
    made.clear()
    training.evaluate(out / "checkpoint.pt", "eval-1", out / "eval", pairs=1)
    assert made and set(made) == {0.5}
    with pytest.raises(ValueError, match="these differ: task.collision_distance: 0.75 → 0.5"):
        train(out, tiny_spec(files).replace(task=TaskSettings(collision_distance=0.5)), resume=True)
    with pytest.raises(SystemExit, match="these differ: task.collision_distance: 0.75 → 0.6"):
        main(["train", "--out", str(out), "--resume", "--collision-distance", "0.6"])
    with pytest.raises(ValueError, match="collision_distance must be a number of metres >= 0.5 .* got 0.4"):
        TaskSettings(collision_distance=0.4)
    with pytest.raises(SystemExit):
        main(train_args(files, files / "closer", "--collision-distance", "0.4"))
    assert not (files / "closer" / "checkpoint.pt").exists()


def test_a_run_records_its_collision_rule_trains_and_is_judged_by_it_and_refuses_another_on_resume(files, monkeypatch, capsys):
    from mav_nav.experiment.results import digest_run

    made = envs_made(monkeypatch, "collision_rule")
    out = files / "eq13"
    main(train_args(files, out, "--collision-rule", "eq13"))
    assert stored(out, "task.collision_rule") == "eq13"
    assert made == ["eq13"] * 5  # the agent's spaces and both stages' two training envs
    assert "collision rule eq13" in digest_run(out)["variant"]
    made.clear()
    main(["evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(out / "eval")])
    summary = json.loads((out / "eval" / "summary-eval-1.json").read_text())
    assert made and set(made) == {"eq13"} and summary["collision_rule"] == summary["trained_collision_rule"] == "eq13"
    made.clear()
    main(["evaluate", "--checkpoint", str(out / "checkpoint.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(out / "eval"),
          "--collision", "face"])
    assert set(made) == {"face"} and "[re-judged under 'face'; trained under 'eq13']" in capsys.readouterr().out
    rejudged = json.loads((out / "eval" / "summary-eval-1-judged-face.json").read_text())
    assert (rejudged["collision_rule"], rejudged["trained_collision_rule"]) == ("face", "eq13")
    assert json.loads((out / "eval" / "summary-eval-1.json").read_text()) == summary  # its own judgment is kept
    with pytest.raises(SystemExit, match='these differ: task.collision_rule: "eq13" → "face"'):
        main(train_args(files, out, "--resume", "--collision-rule", "face"))
    with pytest.raises(ValueError, match='these differ: task.collision_rule: "eq13" → "face"'):
        train(out, tiny_spec(files), resume=True)
    with pytest.raises(SystemExit):
        main(train_args(files, files / "centre", "--collision-rule", "centre"))
    assert not (files / "centre").exists()
    assert digest_run(files / "eq13")["collision_rule"] == "eq13"


def test_a_proximity_penalty_shapes_the_training_reward_and_not_the_evaluation(files, monkeypatch):
    from mav_nav.experiment import training
    from mav_nav.task.reward import ProximityPenalty
    from mav_nav.experiment.results import digest_run

    made = envs_made(monkeypatch, "proximity_penalty")
    out = files / "penalized"
    main(train_args(files, out, "--proximity-penalty", "0.5", "1.0", "--proximity-in-plane"))
    assert stored(out, "task.proximity_penalty") == {"weight": 0.5, "band": 1.0,
                                                                                    "over_pillars": False}
    assert made.count(ProximityPenalty(0.5, 1.0, over_pillars=False)) == 2 * 2  # both stages' two training envs
    assert ", in-plane proximity penalty 0.5 within 1 m" in digest_run(out)["variant"]
    made.clear()
    training.evaluate(out / "checkpoint.pt", "eval-1", out / "eval", pairs=1)
    assert made and set(made) == {None}
    changed = 'these differ: task.proximity_penalty: {"weight": 0.5, "band": 1.0, "over_pillars": false} → '
    with pytest.raises(ValueError, match=changed):
        train(out, tiny_spec(files).replace(task=TaskSettings(proximity_penalty=ProximityPenalty(0.5, 1.0))), resume=True)
    with pytest.raises(SystemExit, match=changed):
        main(["train", "--out", str(out), "--resume", "--proximity-penalty", "0.5", "1"])
    with pytest.raises(SystemExit, match="task.proximity_penalty is null, which has no 'over_pillars' to set"):
        main(train_args(files, files / "narrow", "--proximity-in-plane"))
    with pytest.raises(SystemExit, match="ProximityPenalty band must exceed the collision distance 0.75 m, got 0.6"):
        main(train_args(files, files / "narrow", "--collision-distance", "0.75", "--proximity-penalty", "1", "0.6"))
    with pytest.raises(ValueError, match="band must exceed the collision distance 0.5 m, got 0.5"):
        TaskSettings(proximity_penalty=ProximityPenalty(1, 0.5))
    assert not (files / "narrow" / "checkpoint.pt").exists()


def test_resume_refuses_flags_that_disagree_with_the_stored_run(files):
    out = files / "stored"
    main(train_args(files, out))
    main(train_args(files, out, "--resume"))  # the same flags again (as a sweep passes them): fine
    for extra, named in ((["--seed", "3"], "config.seed: 0 → 3"), (["--agent", "ddpg"], 'agent: "hddpg" → "ddpg"'),
                         (["--time-steps", "7"], "config.time_steps: 5 → 7")):
        with pytest.raises(SystemExit, match=f"resumes with the spec it was started with; these differ: {named}"):
            main(["train", "--out", str(out), "--resume", *extra])
    changed = files / "changed.json"
    changed.write_text(json.dumps({**TINY, "batch_size": 8}))
    with pytest.raises(SystemExit, match="config.batch_size: 16 → 8"):
        main(["train", "--out", str(out), "--resume", "--config", str(changed)])
    main(["train", "--out", str(out), "--resume", "--config", str(files / "tiny-config.json")])


def test_add_stage_extends_a_finished_run_and_the_digest_names_the_longer_curriculum(files):
    from mav_nav.experiment.results import digest_run

    out = files / "extended"
    main(train_args(files, out))
    before = load_agent(out / "checkpoint.pt")
    world = str(files / "tiny.json")
    main(["train", "--out", str(out), "--resume", "--add-stage", world, "3", "--no-progress"])
    progress = json.loads((out / "progress.json").read_text())
    assert [s["episodes"] for s in progress["completed"]] == [2, 2, 3] and len(run_spec(out).curriculum) == 3
    after = load_agent(out / "checkpoint.pt")
    assert after.num_episodes >= before.num_episodes + 3 and after.num_updates > before.num_updates
    assert (out / "stage-3-tiny.pt").exists()
    assert "curriculum tiny x2 + tiny x2 + tiny x3" in digest_run(out)["variant"]
    with pytest.raises(ValueError, match="these differ: curriculum: "):  # appending only, never changing
        train(out, run_spec(out).replace(curriculum=(Stage(world, 2), Stage(world, 5))), resume=True)
    with pytest.raises(SystemExit, match="--add-stage train-4 0: EPISODES must be an int >= 1, got 0"):
        main(["train", "--out", str(out), "--resume", "--add-stage", "train-4", "0"])
    with pytest.raises(SystemExit, match="use it with --resume"):
        main(["train", "--out", str(files / "fresh"), "--add-stage", "train-4", "10"])


def test_a_run_records_the_code_of_its_start_and_of_every_resume_in_progress_checkpoint_and_digest(files, monkeypatch):
    from mav_nav.experiment import training
    from mav_nav.experiment.provenance import TRAINING_CODE, code_version, training_code
    from mav_nav.experiment.results import digest_run
    from spikerl.agents.checkpoint import checkpoint_metadata

    here = code_version()
    checkout = subprocess.run(["git", "-C", os.path.dirname(__file__), "rev-parse", "HEAD"], capture_output=True, text=True)
    assert here["commit"] == (checkout.stdout.strip() if checkout.returncode == 0 else None)
    assert here["spikerl"] and (here["dirty"] is None) == (here["commit"] is None) and here["training_code"] == TRAINING_CODE
    assert here["libraries"]["torch"] == torch.__version__ and here["libraries"]["pybullet"]
    out = files / "provenance"
    main(train_args(files, out))
    episodes = load_agent(out / "checkpoint.pt").num_episodes
    later = {"spikerl": here["spikerl"], "training_code": "2099-01-01", "commit": "f" * 40, "dirty": True}
    monkeypatch.setattr(training, "code_version", lambda: later)  # the code changed before the resume
    main(["train", "--out", str(out), "--resume", "--add-stage", str(files / "tiny.json"), "1", "--no-progress"])
    code = json.loads((out / "progress.json").read_text())["code"]
    assert code == [{"first_episode": 1, **here}, {"first_episode": episodes + 1, **later}]
    assert checkpoint_metadata(out / "checkpoint.pt")["code"] == later
    assert checkpoint_metadata(out / "stage-3-tiny.pt")["code"] == later
    assert digest_run(out)["code"] == code and training_code(code) == f"{TRAINING_CODE} → 2099-01-01"
    # a run from before runs recorded their code resumes with its code unknown, not taken for this one
    progress = json.loads((out / "progress.json").read_text())
    del progress["code"]
    (out / "progress.json").write_text(json.dumps(progress))
    main(["train", "--out", str(out), "--resume", "--add-stage", str(files / "tiny.json"), "1", "--no-progress"])
    assert [entry["first_episode"] for entry in json.loads((out / "progress.json").read_text())["code"]] \
        == [load_agent(out / "stage-3-tiny.pt").num_episodes + 1]


def test_every_flag_names_its_default_once_in_its_help():
    import argparse

    from mav_nav.experiment.cli import build_parser

    commands = next(a for a in build_parser()._actions if isinstance(a, argparse._SubParsersAction)).choices
    for name, command in commands.items():
        formatter = command._get_formatter()
        for action in command._actions:
            if action.help and action.help is not argparse.SUPPRESS:
                text = formatter._expand_help(action) if "%" in action.help else formatter._get_help_string(action)
                assert text.count("(default:") <= 1, f"{name} {action.option_strings}: {text!r}"


def test_counts_below_one_are_refused_by_flag_name(files, capsys):
    for command in (["evaluate", "--checkpoint", "x.pt", "--out", "o", "--pairs", "0"],
                    ["sweep", "--pairs", "-5"], ["train", "--out", "o", "--envs", "0"]):
        with pytest.raises(SystemExit):
            main(command)
        flag = command[-2]
        assert f"argument {flag}: must be an int >= 1, got {command[-1]}" in capsys.readouterr().err



def test_a_user_error_prints_one_line_and_exits_2(files, capsys):
    bad_json, not_an_object = files / "bad.json", files / "list.json"
    bad_json.write_text("{bad")
    not_an_object.write_text("[1]")
    for argv, message in [
        (["train", "--curriculum", "nowhere:1", "--out", str(files / "r"), "--no-progress"],
         r"world must be a shipped name \[.*\] or a path to a JSON file; got 'nowhere'"),
        (["evaluate", "--checkpoint", str(files / "none.pt"), "--worlds", "eval-1", "--out", str(files / "e")],
         r"checkpoint '.*none.pt' does not exist"),
        (["train", "--backend", "nope", "--out", str(files / "r")],
         r"backend must be one of the registered backends \[.*'stbp'.*\], got 'nope'"),
        (["train", "--config", str(bad_json), "--out", str(files / "r")], r"--config .*bad.json: not valid JSON \(Expecting"),
        (["train", "--config", str(not_an_object), "--out", str(files / "r")],
         r"--config .*list.json must hold a JSON object of AgentConfig fields, got a list"),
        (["train", "--config", str(files / "missing.json"), "--out", str(files / "r")], r"--config .*missing.json: no such file"),
        (["train", "--seed", str(2**64), "--out", str(files / "r")], r"seed must be an int in \[0, 2\*\*63 - 1\]"),
        (["ship", "--run", str(files / "norun"), "--command-line", "x"], r"norun is not a training run directory: it has no spec.json"),
    ]:
        refused(capsys, argv, message)
    assert not (files / "r").exists() and not (files / "e").exists()


def test_ship_beside_a_corrupt_policies_json_names_it_and_writes_nothing(files, capsys):
    out, policies = files / "run", files / "P"
    main(train_args(files, out, episodes=(1,)))
    policies.mkdir()
    for content, message in [("{not json", r"P/policies.json is not valid JSON \(Expecting .*\); repair or remove it"),
                             ("[1, 2]", r"P/policies.json must hold a JSON object of policy file name -> record, got a list")]:
        (policies / "policies.json").write_text(content)
        refused(capsys, ["ship", "--run", str(out), "--out", str(policies / "x.pt"), "--command-line", "x"], message)
        assert sorted(p.name for p in policies.iterdir()) == ["policies.json"]  # no x.pt, no temporary file
        assert (policies / "policies.json").read_text() == content
    (policies / "policies.json").unlink()
    main(["ship", "--run", str(out), "--out", str(policies / "x.pt"), "--command-line", "x"])
    assert set(json.loads((policies / "policies.json").read_text())) == {"x.pt"}


def test_debug_shows_the_traceback_of_a_user_error(files, capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["--debug", "train", "--curriculum", "nowhere:1", "--out", str(files / "r"), "--no-progress"])
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("Traceback (most recent call last):") and "load_world" in err
    assert "mav_nav.sim.worlds.WorldError: world must be a shipped name" in err


def test_python_m_mav_nav_exits_2_with_one_line_for_a_user_error(tmp_path):
    result = subprocess.run([sys.executable, "-m", "mav_nav", "evaluate", "--checkpoint", str(tmp_path / "none.pt"),
                             "--out", str(tmp_path / "e")], capture_output=True, text=True)
    assert result.returncode == 2
    assert result.stderr.splitlines() == [f"python -m mav_nav: error: checkpoint {str(tmp_path / 'none.pt')!r} does not exist"]


def test_a_train_that_fails_to_start_leaves_no_folder_behind(files, capsys, monkeypatch):
    from mav_nav.experiment import training

    nested = files / "new" / "deeper" / "run"
    refused(capsys, ["train", "--curriculum", "nowhere:1", "--out", str(nested), "--no-progress"], "world must be a shipped name")
    assert not (files / "new").exists()  # nor the parents made for it
    with pytest.raises(ValueError, match="world must be a shipped name"):
        train(files / "api", tiny_spec(files).replace(curriculum=(Stage("nowhere", 1),)))
    assert not (files / "api").exists()

    def no_simulators(*args, **kwargs):
        raise RuntimeError("no simulator today")

    monkeypatch.setattr(training, "_vector_env", no_simulators)  # fails once the agent is made, before it trains
    with pytest.raises(RuntimeError, match="no simulator today"):
        train(files / "api", tiny_spec(files, num_envs=1), progress_bar=False)
    assert not (files / "api").exists()
    kept = files / "kept"  # a folder that was there before is never removed
    kept.mkdir()
    refused(capsys, ["train", "--curriculum", "nowhere:1", "--out", str(kept), "--no-progress"], "world must be a shipped name")
    assert kept.is_dir()


def test_checkpoint_seconds_must_be_a_finite_number_of_seconds(files, capsys):
    for value in ("nan", "-1", "inf", "soon"):
        with pytest.raises(SystemExit) as exit_info:
            main(train_args(files, files / "r", "--checkpoint-seconds", value))
        assert exit_info.value.code == 2
        assert f"argument --checkpoint-seconds: must be a finite number of seconds >= 0, got '{value}'" in capsys.readouterr().err
    for value in (float("nan"), -1.0, True):
        with pytest.raises(ValueError, match=f"checkpoint_seconds must be a finite number >= 0 \\(0: after every step\\), got {value}"):
            train(files / "r", tiny_spec(files), checkpoint_seconds=value)
    assert not (files / "r").exists()


def test_resume_of_a_folder_without_a_run_is_refused(files, capsys):
    refused(capsys, ["train", "--out", str(files / "empty"), "--resume"],
            f"--resume: {files / 'empty'} holds no run to resume \\(no progress.json\\); leave out --resume")
    assert not (files / "empty").exists()
    (files / "empty").mkdir()
    refused(capsys, train_args(files, files / "empty", "--resume"), "holds no run to resume")
    assert list((files / "empty").iterdir()) == []


def test_resume_continues_a_killed_run(files):
    out = files / "killed"
    cmd = [sys.executable, "-m", "mav_nav", *train_args(files, out, "--checkpoint-seconds", "0", episodes=(6, 2))]
    process = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env={**os.environ, "PYTHONHASHSEED": "0"})
    deadline = time.monotonic() + 120
    # a run to resume: its progress.json and a checkpoint (--checkpoint-seconds 0 saves after every step)
    while not ((out / "progress.json").exists() and (out / "checkpoint.pt").exists()) \
            and time.monotonic() < deadline and process.poll() is None:
        time.sleep(0.2)
    process.kill()
    process.wait()
    before = load_agent(out / "checkpoint.pt")
    assert before.num_episodes < 8, "the run finished before it could be killed"
    main(["train", "--out", str(out), "--resume"])  # the stored run's own settings
    progress = json.loads((out / "progress.json").read_text())
    assert [s["episodes"] for s in progress["completed"]] == [6, 2]
    after = load_agent(out / "checkpoint.pt")
    assert after.num_episodes >= 8 and after.num_timesteps > before.num_timesteps
    # it continued the killed run: counters and the replay buffer carried over, episodes numbered on
    assert after.num_updates > before.num_updates and len(after.replay) >= len(before.replay)
    numbers = [r["episode"] for r in map(json.loads, open(out / "metrics.jsonl")) if r["kind"] == "episode"]
    assert numbers == list(range(1, len(numbers) + 1))


@pytest.fixture
def checkpoints(tmp_path):
    spec = resolve(overrides={"agent": "hddpg", "config": TINY, "task.history": []})  # the paper's 21 channels
    hddpg = make_agent(spec)
    with torch.no_grad():
        for layer in hddpg.actor.net.layers:
            layer.weight.mul_(4.0)  # an untrained actor that spikes
    hddpg.save(tmp_path / "hddpg.pt", metadata={SPEC_KEY: spec.to_json()})
    ddpg = resolve(overrides={"agent": "ddpg", "config": TINY, "task.history": []})
    make_agent(ddpg).save(tmp_path / "ddpg.pt", metadata={SPEC_KEY: ddpg.to_json()})
    return tmp_path


def test_evaluate_writes_episodes_and_summary(checkpoints, capsys):
    out = checkpoints / "eval"
    main(["evaluate", "--checkpoint", str(checkpoints / "hddpg.pt"), "--worlds", "eval-1", "--pairs", "2", "--out", str(out)])
    rows = [json.loads(line) for line in open(out / "episodes-eval-1.jsonl")]
    assert len(rows) == 2 and {"outcome", "path_length", "mean_speed", "trajectory"} <= set(rows[0])
    assert np.asarray(rows[0]["trajectory"]).shape[1] == 4
    summary = json.loads((out / "summary-eval-1.json").read_text())
    assert summary["episodes"] == 2 and 0 <= summary["success_rate"] <= 1 and summary["agent"] == "HDDPG"
    assert "hddpg.pt on eval-1: success" in capsys.readouterr().out


def test_an_evaluation_without_a_success_writes_strict_json_with_null_means(checkpoints, capsys, monkeypatch):
    from mav_nav.experiment import training
    from mav_nav.experiment.results import digest_evaluation, markdown_table

    flown = training.evaluate_pairs
    monkeypatch.setattr(training, "evaluate_pairs", lambda *args, **kwargs: flown(*args, max_steps=3, **kwargs))  # all time out
    out = checkpoints / "eval"
    main(["evaluate", "--checkpoint", str(checkpoints / "ddpg.pt"), "--worlds", "eval-1", "--pairs", "2", "--out", str(out)])
    assert "timeout 100.0 %), no mean path or speed (no success) over 2 pairs" in capsys.readouterr().out

    def no_constants(name):
        raise AssertionError(f"summary holds {name}, which strict JSON does not allow")

    summary = json.loads((out / "summary-eval-1.json").read_text(), parse_constant=no_constants)
    assert summary["success_rate"] == 0.0 and summary["truncated_rate"] == 1.0
    assert summary["mean_path_length"] is None and summary["mean_speed"] is None and summary["mean_steps"] is None
    evaluation = digest_evaluation(out)[0]  # what the results digest and its tables read
    assert evaluation["eval-1"]["mean_path_length"] is None
    run = {"run": "r", "method": "DDPG", "time_steps": None, "seed": 0, "variant": "", "finished": True,
           "training_seconds": 60.0, "evaluation": evaluation}
    assert "| DDPG | – | 0 | 0.0 | – | – | 1 |" in markdown_table({"runs": [run]})


def test_evaluate_keeps_checkpoints_of_the_same_name_apart(checkpoints):
    for run in ("a", "b"):
        (checkpoints / run).mkdir()
        (checkpoints / run / "checkpoint.pt").write_bytes((checkpoints / "hddpg.pt").read_bytes())
    main(["evaluate", "--checkpoint", str(checkpoints / "a" / "checkpoint.pt"), str(checkpoints / "b" / "checkpoint.pt"),
          str(checkpoints / "ddpg.pt"), "--worlds", "eval-1", "--pairs", "1", "--out", str(checkpoints / "eval")])
    assert sorted(p.name for p in (checkpoints / "eval").iterdir()) == ["a-checkpoint", "b-checkpoint", "ddpg"]
    (checkpoints / "c" / "a").mkdir(parents=True)
    (checkpoints / "c" / "a" / "checkpoint.pt").write_bytes((checkpoints / "hddpg.pt").read_bytes())
    with pytest.raises(SystemExit, match="two would write to one folder of --out \\(\\['a-checkpoint', 'a-checkpoint'\\]\\)"):
        main(["evaluate", "--checkpoint", str(checkpoints / "a" / "checkpoint.pt"),
              str(checkpoints / "c" / "a" / "checkpoint.pt"), "--worlds", "eval-1", "--out", str(checkpoints / "e2")])


def test_evaluate_on_a_world_file_names_its_files_after_the_world(checkpoints):
    from mav_nav.sim.worlds import WORLDS_DIR

    copies = checkpoints / "worlds"
    copies.mkdir()
    for suffix in (".json", ".pairs.json"):  # a world file elsewhere, its name inside it still "eval-1"
        (copies / f"my-world{suffix}").write_text((WORLDS_DIR / f"eval-1{suffix}").read_text())
    out = checkpoints / "eval"
    main(["evaluate", "--checkpoint", str(checkpoints / "ddpg.pt"), "--worlds", str(copies / "my-world.json"),
          "--pairs", "1", "--out", str(out)])
    assert sorted(p.name for p in out.iterdir()) == ["episodes-eval-1.jsonl", "summary-eval-1.json"]
    assert json.loads((out / "summary-eval-1.json").read_text())["world"] == "eval-1"


def test_export_round_trips_the_actor(checkpoints):
    from spikerl.deploy import load_nir, nir_metadata

    main(["export", "--checkpoint", str(checkpoints / "hddpg.pt"), "--out", str(checkpoints / "actor.nir")])
    net = load_nir(checkpoints / "actor.nir")
    actor = load_agent(checkpoints / "hddpg.pt").actor.net
    for a, b in zip(net.parameters(), actor.parameters()):
        assert torch.equal(a, b)
    metadata = nir_metadata(checkpoints / "actor.nir")
    assert metadata["time_steps"] == 5 and metadata["action_map"]["name"] == "neuro_planner_velocity"
    with pytest.raises(SystemExit, match="ANN actor"):
        main(["export", "--checkpoint", str(checkpoints / "ddpg.pt"), "--out", str(checkpoints / "ann.nir")])


def test_energy_prints_sops_macs_and_ratio(checkpoints, capsys):
    out = checkpoints / "energy.json"
    main(["energy", "--checkpoint", str(checkpoints / "hddpg.pt"), str(checkpoints / "ddpg.pt"),
          "--world", "eval-1", "--pairs", "1", "--json", str(out)])
    rows = json.loads(out.read_text())
    snn, ann = rows
    assert snn["actor"] == "SNN T=5" and snn["sops"] > 0 and ann["actor"] == "ANN"
    assert ann["macs"] == 21 * 16 + 16 * 4 and snn["macs"] == 21 * 10 * 16 + 16 * 4  # the SNN sees the population
    assert ann["energy_uj"] == pytest.approx(ann["macs"] * 4.6e-6)
    assert "uJ/inference" in capsys.readouterr().out


def test_energy_refuses_more_pairs_than_the_world_stores(checkpoints, capsys):
    refused(capsys, ["energy", "--checkpoint", str(checkpoints / "ddpg.pt"), "--world", "eval-1", "--pairs", "1000"],
            "pairs must be at most the 100 stored pairs of world 'eval-1', got 1000")


def test_batched_evaluation_of_a_pair_does_not_depend_on_its_batch(checkpoints):
    from mav_nav.task.batched import evaluate_pairs
    from mav_nav.sim.worlds import load_pairs

    agent = load_agent(checkpoints / "hddpg.pt")
    pairs = load_pairs("eval-1")[:3]
    together = evaluate_pairs(EvaluationPolicy(agent, seed=5), "eval-1", pairs, max_steps=40)
    apart = evaluate_pairs(EvaluationPolicy(agent, seed=5), "eval-1", pairs, batch_size=1, max_steps=40)
    for a, b in zip(together, apart):
        np.testing.assert_array_equal(a.trajectory, b.trajectory)
    other_seed = evaluate_pairs(EvaluationPolicy(agent, seed=6), "eval-1", pairs[:1], max_steps=40)
    assert not np.array_equal(other_seed[0].trajectory, together[0].trajectory)


def test_demo_takes_its_worker_and_simulator_counts_from_the_command_line(tmp_path, monkeypatch):
    import mav_nav.experiment.demo as demo

    calls = []
    monkeypatch.setattr(demo, "run_demo", lambda out, **kwargs: calls.append((out, kwargs)))
    main(["demo", "--out", str(tmp_path), "--pairs", "2", "--workers", "1", "--simulators", "3"])
    main(["demo", "--out", str(tmp_path)])
    assert calls == [(tmp_path, {"pairs": 2, "workers": 1, "simulators": 3}),
                     (tmp_path, {"pairs": None, "workers": demo.WORKERS, "simulators": demo.SIMULATORS})]
    with pytest.raises(SystemExit):
        main(["demo", "--workers", "0"])
