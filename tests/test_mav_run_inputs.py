"""The run spec's bad inputs and a run directory edited before ``--resume`` are refused in one
line naming the field or the file, and leave the run as it was (issue 48, item 4)."""

from __future__ import annotations

import json
import re
import shutil
from pathlib import Path

import pytest

from spikerl.agents.checkpoint import checkpoint_metadata, replace_metadata

from mav_nav.experiment.cli import main
from mav_nav.experiment.spec import RunSpec, resolve
from mav_tiny import SET_PROBES, WRONG_TYPED, refused, train_args, write_tiny_files

HISTORY = ("--history", "5")  # shorter than the tiny episodes' 25 steps



def contents(run_dir: Path) -> dict[str, bytes]:
    """Every file of a run directory but its lock, by name."""
    return {p.name: p.read_bytes() for p in sorted(run_dir.iterdir()) if p.name != "train.lock"}




def test_set_refuses_a_wrong_typed_value_of_every_field_by_its_name(tmp_path, capsys):
    for name, value in RunSpec().flat().items():
        wrong = WRONG_TYPED[type(value)]
        refused(capsys, ["train", "--set", f"{name}={json.dumps(wrong)}", "--out", str(tmp_path / "r")], re.escape(name))
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("assignment, message", SET_PROBES)
def test_set_of_a_wrong_typed_value_names_the_field_and_the_type(tmp_path, capsys, assignment, message):
    refused(capsys, ["train", "--set", assignment, "--out", str(tmp_path / "r")], message)
    assert not (tmp_path / "r").exists()


def test_a_valid_spec_of_every_kind_still_resolves():
    spec = resolve(overrides={"config.seed": None, "config.tau": 1, "task.history": [], "task.collision_distance": 1,
                              "task.proximity_penalty": {"weight": 1, "band": 2}})
    assert spec.config.tau == 1.0 and spec.task.proximity_penalty.over_pillars is False  # of_record's default
    assert RunSpec.from_json(spec.to_json()) == spec


@pytest.mark.parametrize("presets, message", [
    ({"p": {"config": [1]}}, r"spec file .*p.json: config must be an object of AgentConfig fields, got \[1\]"),
    ({"p": {"task": 5}}, r"spec file .*p.json: task must be an object of TaskSettings fields, got 5"),
    ({"p": {"config_by_agent": [1]}}, r"spec file .*p.json: config_by_agent must be an object from agent names"),
    ({"p": {"config_by_agent": {"hddpg": 5}}}, r"spec file .*p.json: config_by_agent .* got \{\"hddpg\": 5\}"),
    ({"p": {"config_by_agent": {"hdpg": {}}}}, r"spec file .*p.json: config_by_agent .* got \{\"hdpg\": \{\}\}"),
    ({"p": {"extends": 5}}, r"spec file .*p.json: extends must be a preset name or a spec file's path, got 5"),
    ({"p": {"extends": "{dir}/p.json"}}, r"spec file .*p.json: its extends chain runs in a cycle \(p.json → p.json\)"),
    ({"p": {"extends": "{dir}/q.json"}, "q": {"extends": "{dir}/p.json"}},
     r"spec file .*p.json: its extends chain runs in a cycle \(p.json → q.json → p.json\)"),
    ({"p": {"config": {"batch_size": "big"}}}, r"spec '.*p.json': config.batch_size must be an int, got \"big\""),
])
def test_a_preset_of_the_wrong_shape_or_an_extends_cycle_is_refused_naming_the_file(tmp_path, capsys, presets, message):
    for name, preset in presets.items():
        (tmp_path / f"{name}.json").write_text(json.dumps(preset).replace("{dir}", str(tmp_path)))
    refused(capsys, ["train", "--spec", str(tmp_path / "p.json"), "--out", str(tmp_path / "r")], message)
    assert not (tmp_path / "r").exists()


def test_a_config_file_of_a_wrong_typed_field_is_refused_naming_the_file_and_field(tmp_path, capsys):
    (tmp_path / "c.json").write_text(json.dumps({"batch_size": "big"}))
    refused(capsys, ["train", "--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")],
            r"--config .*c.json: batch_size must be an int, got \"big\"")
    (tmp_path / "c.json").write_text(json.dumps({"batch_sise": 8}))
    refused(capsys, ["train", "--config", str(tmp_path / "c.json"), "--out", str(tmp_path / "r")],
            r"--config .*c.json: AgentConfig has no field 'batch_sise'")
    assert not (tmp_path / "r").exists()


# ---------------------------------------------------------------------- edited run directories
@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    """A finished tiny run (two stages of two episodes) to copy and edit."""
    files = write_tiny_files(tmp_path_factory.mktemp("tiny"))
    main(train_args(files, files / "run", *HISTORY))
    return files / "run"


@pytest.fixture
def run(trained, tmp_path):
    return Path(shutil.copytree(trained, tmp_path / "run"))


def edit_json(path: Path, change) -> None:
    path.write_text(json.dumps(change(json.loads(path.read_text()))))


def refused_resume(capsys, run: Path, message: str) -> None:
    before = contents(run)
    refused(capsys, ["train", "--out", str(run), "--resume", "--no-progress"], message)
    assert contents(run) == before  # nothing written, nothing cut


def test_a_deleted_spec_json_is_named_and_upgrade_restores_it_from_the_checkpoint(run, capsys):
    spec = (run / "spec.json").read_text()
    (run / "spec.json").unlink()
    refused_resume(capsys, run, rf"{run}/spec.json is missing, .* restore it \(python -m mav_nav upgrade {run} writes it")
    main(["upgrade", str(run)])
    assert RunSpec.read(run / "spec.json") == RunSpec.from_json(json.loads(spec))
    main(["train", "--out", str(run), "--resume", "--no-progress"])


@pytest.mark.parametrize("change, message", [
    (lambda s: {**s, "config": {**s["config"], "batch_size": 8}}, r"config.batch_size: 16 → 8"),
    (lambda s: {**s, "task": {**s["task"], "history": []}}, r"task.history: \[5\] → \[\]"),
    (lambda s: {**s, "num_envs": 3, "max_steps": 30}, r"num_envs: 2 → 3; max_steps: 25 → 30"),
])
def test_an_edited_spec_json_is_refused_naming_the_fields_it_no_longer_shares_with_the_checkpoint(run, capsys, change,
                                                                                                  message):
    edit_json(run / "spec.json", change)
    refused_resume(capsys, run, rf"{run}/spec.json is not the spec {run}/checkpoint.pt embeds, .*\(checkpoint → "
                                rf"spec.json: {message}\)")


def test_a_spec_json_that_is_torn_or_wrong_typed_is_refused_naming_it(run, capsys):
    text = (run / "spec.json").read_text()
    edit_json(run / "spec.json", lambda s: {**s, "config": {**s["config"], "batch_size": "x"}})
    refused_resume(capsys, run, rf"{run}/spec.json: config.batch_size must be an int, got \"x\"")
    (run / "spec.json").write_text(text[:40])
    refused_resume(capsys, run, rf"{run}/spec.json is not valid JSON")


@pytest.mark.parametrize("change, message", [
    (lambda p: [], r"progress.json must hold a JSON object with a list of completed stages, got \[\]"),
    (lambda p: {k: v for k, v in p.items() if k != "stage_seconds"}, r"progress.json: missing keys \['stage_seconds'\]"),
    (lambda p: {**p, "completed": [{**p["completed"][0], "seconds": "x"}, *p["completed"][1:]]},
     r"progress.json: completed\[0\].seconds must be a number of seconds >= 0, got \"x\""),
    (lambda p: {**p, "stage_start_episode": -1}, r"progress.json: stage_start_episode must be an int >= 0, got -1"),
])
def test_a_progress_json_of_the_wrong_shape_is_refused_naming_it(run, capsys, change, message):
    edit_json(run / "progress.json", change)
    refused_resume(capsys, run, rf"{run}/{message}")


def test_a_torn_progress_json_is_refused_naming_it(run, capsys):
    (run / "progress.json").write_text((run / "progress.json").read_text()[:30])
    refused_resume(capsys, run, rf"{run}/progress.json is not valid JSON \(Unterminated string")


@pytest.mark.parametrize("change", [
    lambda p: {**p, "completed": p["completed"][:1]},  # a stage forgotten
    lambda p: {**p, "completed": [], "stage_start_episode": 0},  # started over
    lambda p: {**p, "completed": p["completed"] + p["completed"][-1:]},  # a stage more than the run has
])
def test_a_progress_json_whose_stage_count_the_checkpoint_disagrees_with_is_refused_naming_both(run, capsys, change):
    edit_json(run / "progress.json", change)
    refused_resume(capsys, run, rf"{run}/progress.json disagrees with {run}/checkpoint.pt on where the run is")


def test_a_checkpoint_older_than_recorded_progress_is_held_to_its_episode_count(run, capsys):
    metadata = checkpoint_metadata(run / "checkpoint.pt")
    replace_metadata(run / "checkpoint.pt", {k: v for k, v in metadata.items() if k != "progress"})
    edit_json(run / "progress.json", lambda p: {**p, "completed": [], "stage_start_episode": 0})
    refused_resume(capsys, run, rf"{run}/progress.json disagrees with {run}/checkpoint.pt on where the run is "
                                r"\(progress.json has 0 stages done and stage 1 from episode 0, but the checkpoint holds 4")


def test_a_progress_json_a_save_behind_its_checkpoint_resumes_as_after_a_kill_between_the_two(run, capsys):
    progress = json.loads((run / "progress.json").read_text())
    # as a kill between the checkpoint at stage 2's end and its progress.json leaves it
    edit_json(run / "progress.json", lambda p: {**p, "completed": p["completed"][:1],
                                                "stage_start_episode": p["completed"][0]["last_episode"]})
    main(["train", "--out", str(run), "--resume", "--no-progress"])
    after = json.loads((run / "progress.json").read_text())
    assert [s["last_episode"] for s in after["completed"]] == [s["last_episode"] for s in progress["completed"]]


@pytest.mark.parametrize("row", ["[1, 2]", '{"kind": "train", "step": "x"}', '"a row"'])
def test_a_metrics_row_that_is_not_an_object_with_a_count_is_refused_naming_the_file_and_line(run, capsys, row):
    lines = (run / "metrics.jsonl").read_text().splitlines()
    (run / "metrics.jsonl").write_text("\n".join([*lines[:2], row, *lines[2:]]) + "\n")
    refused_resume(capsys, run, rf"{run}/metrics.jsonl: line 3 must be a JSON object with a count as its step")


def test_a_checkpoint_older_than_specs_is_held_to_spec_json_by_its_config_and_spaces(run, capsys):
    metadata = checkpoint_metadata(run / "checkpoint.pt")
    replace_metadata(run / "checkpoint.pt", {k: v for k, v in metadata.items() if k not in ("spec", "progress")})
    spec = (run / "spec.json").read_text()
    edit_json(run / "spec.json", lambda s: {**s, "task": {**s["task"], "history": []}})
    # what the agent's learn once said as "env spaces ... do not match", naming no file
    refused_resume(capsys, run, rf"{run}/checkpoint.pt holds an agent of observation and action shapes \(42,\) and "
                                rf"\(3,\), but the env {run}/spec.json describes has \(21,\) and \(3,\)")
    edit_json(run / "spec.json", lambda s: {**s, "config": {**json.loads(spec)["config"], "batch_size": 8}})
    refused_resume(capsys, run, rf"{run}/spec.json is not the spec of the agent {run}/checkpoint.pt holds "
                                r"\(checkpoint → spec.json: config.batch_size: 16 → 8\)")


def test_a_resume_of_a_run_stopped_before_its_first_checkpoint_starts_over_without_its_metric_rows(run, capsys):
    for snapshot in run.glob("*.pt"):  # as a kill before the first checkpoint leaves it
        snapshot.unlink()
    (run / "progress.json").write_text(json.dumps({"completed": [], "stage_start_episode": 0, "stage_seconds": 0.0,
                                                   "code": []}))
    stale = sum(1 for _ in open(run / "metrics.jsonl"))
    capsys.readouterr()
    main(["train", "--out", str(run), "--resume", "--no-progress"])
    assert f"no checkpoint to resume from (the earlier start was stopped before its first); starting over, and " \
           f"dropped the {stale} metric rows it logged" in capsys.readouterr().err
    episodes = [r["episode"] for r in map(json.loads, open(run / "metrics.jsonl")) if r["kind"] == "episode"]
    assert episodes == [1, 2, 3, 4]
