"""RunSpec: one record of a training run, its presets, and the CLI flags that are its fields."""

from __future__ import annotations

import argparse
import json
import shutil

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mav_nav.experiment.cli import build_parser
from mav_nav.experiment.spec import (DEFAULT_PRESET, FLAGS, GRID_AXES, RunSpec, Stage, flag_overrides, preset_names,
                                     resolve, spec_from_progress)
from mav_nav.task.task_settings import TaskSettings

# A value other than the task preset's for each field a flag sets: applying it must change the field.
OTHER_VALUES = {
    "agent": "ddpg", "config.backend": "bptt", "config.compile": False, "config.device": "cuda:1", "config.time_steps": 7, "config.seed": 3, "config.gradient_steps": 2,
    "config": {"batch_size": 64, "tau": 0.02}, "num_envs": 3, "max_steps": 99,
    "curriculum": [{"world": "train-2", "episodes": 5}, {"world": "eval-1", "episodes": 1}], "restart_noise": True,
    "task.history": [], "task.collision_distance": 0.75, "task.proximity_penalty": {"weight": 0.3, "band": 1.5, "over_pillars": True},
    "task.proximity_penalty.over_pillars": False, "task.privileged_critic": True, "task.obstacle_memory": True,
    "task.sensor": "all-pixels", "task.action_map": "box", "task.vz_limit": 0.1, "task.collision_rule": "eq13",
}


def subcommand(name: str) -> argparse.ArgumentParser:
    return next(a for a in build_parser()._subparsers._group_actions[0].choices.items() if a[0] == name)[1]


def spec_group_options(parser: argparse.ArgumentParser) -> set[str]:
    """The options of ``parser``'s run-spec group (its title names it), but --spec and --set."""
    group = next(g for g in parser._action_groups if (g.title or "").startswith("the run spec"))
    return {a.option_strings[0] for a in group._group_actions} - {"--spec", "--set"}


def value_of(spec: RunSpec, field: str):
    if field == "config":
        return {k: spec.flat()[f"config.{k}"] for k in OTHER_VALUES["config"]}
    if field == "task.proximity_penalty.over_pillars":
        return spec.flat()["task.proximity_penalty"]["over_pillars"]
    return spec.flat()[field]


@pytest.mark.parametrize("command", ["train", "sweep"])
def test_every_spec_flag_of_train_and_sweep_maps_to_a_spec_field_and_back(command):
    parser = subcommand(command)
    skip = tuple(GRID_AXES) if command == "sweep" else ()
    # the parser's spec options are exactly FLAGS (the sweep's grid axes aside): no flag sets a field by hand
    assert spec_group_options(parser) == {f.flag for f in FLAGS if f.field not in skip}
    base = resolve(DEFAULT_PRESET, {"task.proximity_penalty": {"weight": 0.5, "band": 1.0, "over_pillars": True}})
    operational = ["--out", "o"] if command == "train" else []
    for flag in FLAGS:
        if flag.field in skip:
            continue
        wanted = OTHER_VALUES[flag.field]
        tokens = flag.tokens(wanted)
        parsed = vars(parser.parse_args([*operational, flag.flag, *tokens]))
        overrides = flag_overrides(parsed, skip=skip)
        assert list(overrides) == [flag.field], flag.flag
        changed = base.override(overrides)
        assert value_of(changed, flag.field) == wanted != value_of(base, flag.field), flag.flag
        # and back: the field's value turns into the same flag tokens
        assert flag.tokens(value_of(changed, flag.field))[:len(tokens)] == tokens or flag.field == "config", flag.flag
    # the sweep's grid axes are the same fields, as lists
    if command == "sweep":
        parsed = vars(parser.parse_args(["--agents", "ddpg", "--backends", "bptt", "--time-steps", "7", "--seeds", "3"]))
        assert [parsed[a.lstrip("-").replace("-", "_")] for a in GRID_AXES.values()] == [["ddpg"], ["bptt"], [7], [3]]


def test_set_reaches_any_field_with_a_json_value_and_refuses_unknown_ones():
    parser = subcommand("train")
    parsed = vars(parser.parse_args(["--out", "o", "--set", "config.actor_lr=2e-4", "--set", "config.backend=slayer",
                                     "--set", "task.history=[5]", "--set", "curriculum=[{\"world\": \"train-1\", \"episodes\": 3}]"]))
    spec = resolve(DEFAULT_PRESET, flag_overrides(parsed, parsed["set"]))
    assert (spec.config.actor_lr, spec.config.backend, spec.task.history) == (2e-4, "slayer", (5,))
    assert spec.curriculum == (Stage("train-1", 3),)
    with pytest.raises(ValueError, match="unknown run spec field 'config.actor_rate'; fields: .*'config.actor_lr'"):
        resolve(DEFAULT_PRESET, {"config.actor_rate": 1.0})
    with pytest.raises(ValueError, match="unknown run spec field 'wheels'"):
        resolve(DEFAULT_PRESET, {"wheels": 4})
    with pytest.raises(ValueError, match="--set takes FIELD=VALUE"):
        flag_overrides({}, ["config.actor_lr"])
    with pytest.raises(ValueError, match="actor_lr must be"):
        resolve(DEFAULT_PRESET, {"config.actor_lr": -1})


def test_a_spec_round_trips_through_json_and_names_the_fields_it_differs_in(tmp_path):
    spec = resolve("shipped", {"agent": "ddpg", "config.seed": 2})
    assert RunSpec.read(spec.write(tmp_path / "spec.json")) == spec
    assert resolve(tmp_path / "spec.json") == spec  # a spec file is a preset too
    other = spec.override({"task.sensor": "kinect", "config.seed": 1})
    assert spec.differences(other) == ['config.seed: 2 → 1', 'task.sensor: "all-pixels" → "kinect"']
    data = spec.to_json()
    with pytest.raises(ValueError, match=r"unknown fields \['colour'\], missing fields \['restart_noise'\]"):
        RunSpec.from_json({**{k: v for k, v in data.items() if k != "restart_noise"}, "colour": "red"})
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(ValueError, match="bad.json is not valid JSON"):
        RunSpec.read(tmp_path / "bad.json")


@settings(max_examples=30, deadline=None)
@given(history=st.lists(st.integers(1, 60), unique=True, max_size=3).map(sorted), memory=st.booleans(),
       envs=st.integers(1, 16), seed=st.integers(0, 2**31), sensor=st.sampled_from(["kinect", "all-pixels", "kinect-far-5"]))
def test_any_valid_spec_survives_json_and_its_flat_fields(history, memory, envs, seed, sensor):
    spec = resolve(DEFAULT_PRESET, {"task.history": history, "task.obstacle_memory": memory, "num_envs": envs,
                                    "config.seed": seed, "task.sensor": sensor})
    assert RunSpec.from_json(json.loads(json.dumps(spec.to_json()))) == spec
    assert RunSpec().override(spec.flat()) == spec  # every field by its dotted name rebuilds it


def test_presets_resolve_per_agent_and_extend_each_other():
    assert set(preset_names()) >= {"task", "paper", "shipped", "shipped-kinect"}
    task_h, task_d = resolve("task", {"agent": "hddpg"}), resolve("task", {"agent": "ddpg"})
    assert task_h.config.observation_population == 10 and task_d.config.observation_population == 0  # config_by_agent
    shipped, kinect = resolve("shipped"), resolve("shipped-kinect")
    assert shipped.differences(kinect) == ['task.sensor: "all-pixels" → "kinect"']
    # the exponential surrogate is the one named departure, and only the spiking actor has a surrogate to change
    for agent, change in (("hddpg", ['config.surrogate: "rectangular" → "exponential"']), ("ddpg", [])):
        assert resolve("shipped-kinect", {"agent": agent}).differences(
            resolve("shipped-kinect-exponential", {"agent": agent})) == change
    assert shipped.config.twin_critics and shipped.task.obstacle_memory
    with pytest.raises(ValueError, match="spec must be a preset name .* or a JSON path, got 'nope'"):
        resolve("nope")


def test_a_run_made_before_specs_has_the_spec_its_progress_implies():
    progress = {"agent": "hddpg", "config": resolve().config.to_dict(), "stages": [{"world": "train-1", "episodes": 100}],
                "num_envs": 8, "max_steps": 1200}
    old = spec_from_progress(progress)
    # what runs of that time had: the memoryless state and the old all-pixel sensor
    assert old.task == TaskSettings(history=(), sensor="all-pixels") and old.restart_noise is False


def test_a_shipped_policy_evaluates_from_its_file_alone(tmp_path):
    from mav_nav.experiment.demo import POLICY_DIR
    from mav_nav.experiment.training import checkpoint_spec, evaluate

    alone = tmp_path / "empty"
    alone.mkdir()
    shutil.copy(POLICY_DIR / "ddpg.pt", alone / "ddpg.pt")  # no policies.json, no progress.json beside it
    summary = evaluate(alone / "ddpg.pt", "eval-1", tmp_path / "eval", pairs=1)
    spec = checkpoint_spec(alone / "ddpg.pt")
    assert summary["episodes"] == 1 and summary["sensor"] == spec.task.sensor == "kinect"
    assert summary["history"] == [10, 20, 40] and summary["obstacle_memory"] is True
