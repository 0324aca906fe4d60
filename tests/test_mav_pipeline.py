"""The experiment pipeline on tiny settings: sweep → digest → figures and table → ship → demo."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import numpy as np
import pytest
import torch

from spikerl.agents import load_agent

from mav_nav.experiment.cli import main
from mav_nav.task.pieces import make_env
from mav_nav.task.reward import ProximityPenalty
from mav_nav.task.task_settings import TaskSettings
from mav_nav.experiment.spec import CURRICULUM, RunSpec, resolve
from mav_nav.experiment.training import SHIPPED_KEY, checkpoint_spec, evaluation_settings
from mav_nav.experiment.demo import POLICY_DIR, SHIPPED_POLICIES, run_demo
from mav_nav.experiment.provenance import TRAINING_CODE
from mav_nav.experiment.results import (PAPER_SUCCESS, add_to_digest, digest, evaluated_worlds, markdown_table, merge_digests,
                             method_label, method_rows, select_variants, spec_variant, variant)
from mav_nav.experiment.plots import variant_dashes
from mav_nav.experiment.sweep import cell_finished, cell_status, check_cell_dirs, grid, run_sweep
from mav_tiny import tiny_overrides, write_tiny_files
from recorded import assert_matches_record

CONFIGS = Path(__file__).resolve().parents[1] / "examples" / "mav_nav" / "configs"
DEFAULT_ENVS = resolve().num_envs

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def test_grid_spans_agent_backend_t_and_seed():
    cells = grid(["ddpg", "hddpg"], ["stbp", "slayer"], [5, 25], [0, 1])
    names = [c.name for c in cells]
    assert names[:2] == ["ddpg-s0", "ddpg-s1"]  # DDPG has no backend or T: one cell per seed
    assert len(cells) == 2 + 2 * 2 * 2 and len(set(names)) == len(names)
    assert "hddpg-slayer-compiled-T25-s1" in names  # fused by default, and named so
    slayer = cells[names.index("hddpg-slayer-compiled-T25-s1")].spec
    assert (slayer.agent, slayer.config.backend, slayer.config.time_steps, slayer.config.seed) == ("hddpg", "slayer", 25, 1)
    eager = grid(["hddpg"], ["slayer"], [25], [1], overrides={"config.compile": False})[0]
    assert eager.name == "hddpg-slayer-T25-s1" and eager.spec.config.compile is False
    # every cell is the preset with the sweep's overrides, its own fields on top
    paper = grid(["ddpg"], [], [], [2], "paper", {"task.sensor": "all-pixels"})[0].spec
    assert paper == resolve("paper", {"agent": "ddpg", "config.seed": 2, "task.sensor": "all-pixels"})
    with pytest.raises(ValueError, match="seeds must not be empty"):
        grid(["ddpg"], ["stbp"], [5], [])
    with pytest.raises(ValueError, match="needs at least one backend"):
        grid(["hddpg"], [], [5], [0])
    # a value given twice is one cell: two trainings must not share a run directory
    assert [c.name for c in grid(["ddpg", "ddpg"], [], [], [1, 1, 0])] == ["ddpg-s1", "ddpg-s0"]


def _progress(run_dir, spec: RunSpec, done: int):
    run_dir.mkdir(parents=True, exist_ok=True)
    spec.write(run_dir / "spec.json")
    (run_dir / "progress.json").write_text(json.dumps({"completed": [{}] * done, "stage_start_episode": 0,
                                                       "stage_seconds": 0.0}))
    (run_dir / "checkpoint.pt").write_bytes(b"")


def test_a_sweep_refuses_cell_directories_of_other_specs_and_skips_finished_cells(tmp_path):
    cell = grid(["ddpg"], [], [], [0])[0]
    check_cell_dirs([cell], tmp_path)  # nothing there yet
    _progress(tmp_path / cell.name, cell.spec, done=1)
    check_cell_dirs([cell], tmp_path)  # a stopped run of the cell's own spec: resumed
    assert not cell_finished(cell, tmp_path, ["eval-1"], None)
    # a cell directory of another spec is not one of this sweep's cells: each field that differs is named
    other = grid(["ddpg"], [], [], [0], overrides={"task.history": [], "task.sensor": "all-pixels"})[0]
    with pytest.raises(ValueError, match='task.history: \\[10, 20, 40\\] → \\[\\]; task.sensor: "kinect" → "all-pixels"'):
        run_sweep([other], tmp_path)  # refused before Ray starts
    # a run made before specs is read through its progress.json (what such runs had is implied)
    (tmp_path / cell.name / "spec.json").unlink()
    legacy = {"agent": "ddpg", "config": cell.spec.config.to_dict(), "stages": [vars(s) for s in CURRICULUM],
              "completed": [{}], "num_envs": 8, "max_steps": 1200, "history": [10, 20, 40], "sensor": "kinect"}
    (tmp_path / cell.name / "progress.json").write_text(json.dumps(legacy))
    check_cell_dirs([cell], tmp_path)
    (tmp_path / cell.name / "progress.json").write_text(json.dumps({**legacy, "history": []}))
    with pytest.raises(ValueError, match="task.history: \\[\\] → \\[10, 20, 40\\]"):
        check_cell_dirs([cell], tmp_path)
    _progress(tmp_path / cell.name, cell.spec, done=len(cell.spec.curriculum))
    assert cell_finished(cell, tmp_path, [], None) and not cell_finished(cell, tmp_path, ["eval-1"], None)
    (tmp_path / cell.name / "eval").mkdir()
    for world in ("eval-1", "eval-2", "eval-3"):  # evaluated on the first 2 pairs only
        (tmp_path / cell.name / "eval" / f"summary-{world}.json").write_text('{"episodes": 2}')
    worlds = ["eval-1", "eval-2", "eval-3"]
    assert cell_finished(cell, tmp_path, worlds, 2)
    assert not cell_finished(cell, tmp_path, worlds, None)  # all 100 pairs asked for: not done
    for world in ("eval-1", "eval-2"):
        (tmp_path / cell.name / "eval" / f"summary-{world}.json").write_text('{"episodes": 100}')
    assert not cell_finished(cell, tmp_path, worlds, None)  # eval-3 still on 2 pairs
    (tmp_path / cell.name / "eval" / "summary-eval-3.json").write_text('{"episodes": 100}')
    assert run_sweep([cell], tmp_path, worlds=worlds) == {cell.name: "done"}  # nothing left: Ray never starts
    for bad, message in (({"workers": 0}, "workers must be an int >= 1 or None, got 0"),
                         ({"scheduler": "hyperband"}, "scheduler must be one of")):
        with pytest.raises(ValueError, match=message):
            run_sweep([cell], tmp_path, **bad)


def _trained(run_dir, spec: RunSpec, successes: list[list[int]], running: list[int] = ()):
    """A run directory as training leaves it: ``successes`` per completed stage, then the episodes
    of the stage in progress (``running``), one metrics row each."""
    run_dir.mkdir(parents=True, exist_ok=True)
    spec.write(run_dir / "spec.json")
    completed, episode = [], 0
    rows = []
    for stage in successes:
        completed.append({"first_episode": episode + 1, "last_episode": episode + len(stage)})
        rows += [{"kind": "episode", "episode": episode + i + 1, "success": bool(s)} for i, s in enumerate(stage)]
        episode += len(stage)
    rows += [{"kind": "episode", "episode": episode + i + 1, "success": bool(s)} for i, s in enumerate(running)]
    (run_dir / "progress.json").write_text(json.dumps({"completed": completed, "stage_start_episode": episode,
                                                       "stage_seconds": 0.0}))
    (run_dir / "metrics.jsonl").write_text("".join(json.dumps(row) + "\n" for row in rows))


def test_sweep_status_tells_each_cell_state_from_its_directory_alone(tmp_path, monkeypatch, capsys):
    two = [{"world": "train-1", "episodes": 4}, {"world": "train-2", "episodes": 4}]
    cells = grid(["ddpg"], [], [], [0, 1, 2, 3], overrides={"curriculum": two})
    fresh, stopped, trained, foreign = cells
    _trained(tmp_path / stopped.name, stopped.spec, [[1, 0, 0, 1]], running=[1, 1])
    _trained(tmp_path / trained.name, trained.spec, [[0, 0, 0, 1], [1, 1, 1, 0]])
    (tmp_path / trained.name / "eval").mkdir()
    (tmp_path / trained.name / "eval" / "summary-eval-1.json").write_text('{"episodes": 100, "success_rate": 0.3}')
    _trained(tmp_path / foreign.name, foreign.spec.override({"task.history": []}), [[1, 1, 1, 1]])
    worlds = ["eval-1", "eval-2"]
    status = {cell.name: cell_status(cell, tmp_path, worlds) for cell in cells}
    assert status[fresh.name]["state"] == "not started" and status[fresh.name]["episodes"] == 8
    assert not (tmp_path / fresh.name).exists()  # reading a cell makes nothing
    assert {k: status[stopped.name][k] for k in ("state", "stages_done", "stages", "episodes_done", "stage_success")} \
        == {"state": "training", "stages_done": 1, "stages": 2, "episodes_done": 6, "stage_success": [0.5]}
    assert 0.0 <= status[stopped.name]["idle_seconds"] < 60
    assert status[trained.name]["state"] == "evaluating" and status[trained.name]["success"] == {"eval-1": 0.3}
    assert status[trained.name]["stage_success"] == [0.25, 0.75]
    assert cell_status(trained, tmp_path, ["eval-1"])["state"] == "done"
    assert status[foreign.name]["state"] == "another spec"
    assert status[foreign.name]["problems"] == ["task.history: [] → [10, 20, 40]"]
    # a cell that appends a stage to a finished run's curriculum is not finished: the sweep trains it on
    three = grid(["ddpg"], [], [], [2], overrides={"curriculum": [*two, {"world": "train-3", "episodes": 4}]})[0]
    assert cell_finished(trained, tmp_path, [], None) and not cell_finished(three, tmp_path, [], None)
    assert cell_status(three, tmp_path, ["eval-1"])["state"] == "training"
    # the command line prints the same, without Ray
    monkeypatch.setitem(sys.modules, "ray", None)
    main(["sweep", "--agents", "ddpg", "--seeds", "0", "1", "2", "3", "--curriculum", "train-1:4", "train-2:4",
          "--worlds", *worlds, "--root", str(tmp_path), "--status"])
    out = capsys.readouterr().out
    assert "ddpg-s1  training     1 of 2      6 of 8     50 " in out
    assert "25 / 75" in out and "30%" in out and "holds another spec: task.history: [] → [10, 20, 40]" in out
    assert out.strip().endswith("4 cells under " + str(tmp_path) + ": 1 evaluating, 1 training, 1 not started, 1 another spec")


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """Two tiny cells (DDPG and HDDPG-STBP T=5) trained and evaluated on 2 pairs of eval-1 by the sweep."""
    root = tmp_path_factory.mktemp("sweep")
    files = write_tiny_files(root)
    cells = grid(["ddpg", "hddpg"], ["stbp"], [5], [0], overrides=tiny_overrides(files))
    status = run_sweep(cells, root / "runs", worlds=["eval-1"], pairs=2)
    assert status == {"ddpg-s0": "done", "hddpg-stbp-compiled-T5-s0": "done"}, [(root / "runs" / n / "sweep.log").read_text() for n in status]
    return root / "runs", cells


def test_sweep_trains_evaluates_and_then_skips_finished_cells(swept, capsys):
    runs, cells = swept
    for cell in cells:
        progress = json.loads((runs / cell.name / "progress.json").read_text())
        assert len(progress["completed"]) == 2
        assert json.loads((runs / cell.name / "eval" / "summary-eval-1.json").read_text())["episodes"] == 2
    stamps = {c.name: (runs / c.name / "checkpoint.pt").stat().st_mtime_ns for c in cells}
    assert run_sweep(cells, runs, worlds=["eval-1"], pairs=2) == {c.name: "done" for c in cells}
    assert "ddpg-s0: finished, skipped" in capsys.readouterr().out
    assert stamps == {c.name: (runs / c.name / "checkpoint.pt").stat().st_mtime_ns for c in cells}


def test_digest_and_table_aggregate_runs_by_method(swept):
    runs, cells = swept
    result = digest(runs / c.name for c in cells)
    assert [r["method"] for r in result["runs"]] == ["DDPG", "HDDPG-STBP"]
    hddpg = result["runs"][1]
    assert hddpg["time_steps"] == 5 and hddpg["finished"] and len(hddpg["stages"]) == 2
    assert hddpg["training_seconds"] == pytest.approx(sum(s["seconds"] for s in hddpg["stages"]))
    curve = hddpg["stages"][0]["success_curve"]
    assert len(curve) == len(hddpg["stages"][0]["reward_curve"]) and all(0 <= x <= 1 for x in curve)
    kept = hddpg["trajectories"]["eval-1"]
    assert len(kept["success"]) + len(kept["failure"]) == 2 and np.asarray(kept["failure"][0]["xyz"]).shape[1] == 3
    rows = method_rows(result, worlds=["eval-1"])
    assert [(r["method"], r["time_steps"], r["seeds"]) for r in rows] == [("DDPG", None, [0]), ("HDDPG-STBP", 5, [0])]
    tiny = ("actor_hidden=[16], batch_size=16, buffer_size=2000, critic_hidden=[16], learning_starts=20, envs=2, "
            "curriculum tiny x2 + tiny x2")
    assert hddpg["variant"] == tiny  # every departure from the task's config, so unlike runs are not averaged
    table = markdown_table(result, worlds=["eval-1"])
    assert table.splitlines()[0].startswith("| method | T | seeds | eval-1 success %")
    assert f"| HDDPG-STBP ({tiny}, code of {TRAINING_CODE}) | 5 | 0 |" in table  # the code it trained on, too
    assert result["paper_success"] == PAPER_SUCCESS
    with pytest.raises(FileNotFoundError, match="no spec.json"):
        digest([runs])


def test_seeds_of_one_setup_are_averaged_with_their_sample_std_and_other_setups_kept_apart():
    def run(seed, success, variant=""):
        evaluation = {"eval-1": {"success_rate": success, "mean_path_length": 8.0, "mean_speed": 0.4, "episodes": 100}}
        return {"method": "HDDPG-STBP", "time_steps": 5, "variant": variant, "seed": seed, "finished": True,
                "training_seconds": 60.0 * (40 + seed), "evaluation": evaluation}

    result = {"runs": [run(0, 0.24), run(1, 0.17), run(2, 0.17), run(0, 0.5, "actor_lr=3e-05"),
                       {**run(3, 0.9), "finished": False}]}
    rows = method_rows(result)
    assert [(r["variant"], r["seeds"]) for r in rows] == [("", [0, 1, 2]), ("actor_lr=3e-05", [0])]
    mean, std, n = rows[0]["eval-1"]["success_rate"]
    assert (mean, n) == (pytest.approx(0.19333, abs=1e-4), 3) and std == pytest.approx(0.040415, abs=1e-5)
    assert "| HDDPG-STBP | 5 | 0,1,2 | 19.3 ± 4.0 | 8.00 ± 0.00 | 0.40 ± 0.00 | 41 ± 1 |" in markdown_table(result)


def _evaluated(seed, success, worlds=("eval-1",), episodes=100):
    evaluation = {w: {"success_rate": success, "mean_path_length": 8.0, "mean_speed": 0.4, "episodes": episodes}
                  for w in worlds}
    return {"method": "DDPG", "time_steps": None, "variant": "", "seed": seed, "finished": True,
            "training_seconds": 60.0, "evaluation": evaluation}


def test_a_run_evaluated_on_one_more_world_keeps_the_others_in_the_table():
    result = {"runs": [_evaluated(0, 0.2), _evaluated(1, 0.4, worlds=("eval-1", "train-4")),
                       {**_evaluated(2, 0.9, worlds=("train-4",)), "finished": False}]}
    assert evaluated_worlds(result) == ["eval-1"]  # what every finished, evaluated run has
    (row,) = method_rows(result)
    assert row["seeds"] == [0, 1] and row["eval-1"]["success_rate"][0] == pytest.approx(0.3)


def test_runs_evaluated_on_fewer_pairs_are_not_averaged_with_full_evaluations():
    result = {"runs": [_evaluated(0, 0.2), _evaluated(1, 0.4), _evaluated(2, 1.0, episodes=2)]}
    rows = method_rows(result)
    assert [(r["variant"], r["seeds"]) for r in rows] == [("", [0, 1]), ("eval-1 on 2 pairs", [2])]
    assert "| DDPG (eval-1 on 2 pairs) | – | 2 | 100.0 |" in markdown_table(result)


def test_success_figure_draws_a_world_the_paper_does_not_report(tmp_path):
    from mav_nav.experiment.plots import success_rates

    result = {"runs": [_evaluated(0, 0.2, worlds=("train-4",))], "paper_success": PAPER_SUCCESS}
    assert success_rates(result, tmp_path / "f.png").read_bytes().startswith(PNG_SIGNATURE)


def test_reward_figure_has_a_panel_per_stage_and_all_figures_wait_for_a_finished_stage(tmp_path):
    from mav_nav.experiment.plots import all_figures, reward_curves, stage_curves

    stage = {"world": "tiny", "reward_curve": [1.0, 2.0]}
    run = {**_evaluated(0, 0.2), "stages": [stage, {**stage, "reward_curve": [5.0]}], "trajectories": {}}
    panels, curves = stage_curves({"runs": [run, {**run, "seed": 1}]})
    assert panels == [(0, "tiny"), (1, "tiny")]  # a world trained on twice is two stages, not one averaged panel
    assert curves[("reward_curve", "DDPG", None, (1, "tiny"))] == [[5.0], [5.0]]
    assert reward_curves({"runs": [run]}, tmp_path / "fig8.png").read_bytes().startswith(PNG_SIGNATURE)
    starting = {**run, "stages": [], "finished": False, "evaluation": {}}
    assert all_figures({"runs": [starting], "paper_success": PAPER_SUCCESS}, tmp_path / "none") == []
    with pytest.raises(ValueError, match="no completed curriculum stage"):
        reward_curves({"runs": [starting]}, tmp_path / "x.png")


def test_variant_names_every_departure_from_the_task_setup():
    config = resolve(overrides={"agent": "hddpg"}).config.to_dict()
    assert variant("hddpg", config, DEFAULT_ENVS) == ""
    assert variant("hddpg", {**config, "seed": 3, "backend": "bptt"}, DEFAULT_ENVS) == ""  # the cell, not the setup
    exponential = {**config, "surrogate": "exponential"}
    assert variant("hddpg", exponential, DEFAULT_ENVS) == "surrogate=exponential"
    # slayer's gradient uses its own surrogate whatever the neuron's: the field shapes nothing there
    assert variant("hddpg", {**exponential, "backend": "slayer-compiled"}, DEFAULT_ENVS) == ""
    assert variant("hddpg", {**config, "actor_lr": 3e-5}, 4, restart_noise=True) == (
        "actor_lr=3e-05, envs=4, noise restarted each stage")
    ddpg = resolve(overrides={"agent": "ddpg"}).config.to_dict()
    stored = {"history": [10, 20, 40], "sensor": "kinect"}
    assert variant("ddpg", ddpg, DEFAULT_ENVS, settings=TaskSettings.of_record(stored)) == ""  # as stored
    assert variant("ddpg", ddpg, DEFAULT_ENVS, settings=TaskSettings.of_record({**stored, "sensor": "kinect-1x12"})) == (
        "1 × 12 depth patches")
    # a run from before the sensor was recorded had the all-pixel one, and says so
    assert variant("ddpg", ddpg, DEFAULT_ENVS, settings=TaskSettings.of_record({"history": [10, 20, 40]})) == (
        "old sensor: all pixels, misses at 10 m")
    assert variant("ddpg", ddpg, DEFAULT_ENVS, settings=TaskSettings(history=())) == "the paper's memoryless state"
    assert variant("ddpg", ddpg, DEFAULT_ENVS, settings=TaskSettings(history=(5, 10))) == "history 5/10 steps"
    older = {k: v for k, v in config.items() if k != "observation_population"}  # a run from before the field
    assert variant("hddpg", older, DEFAULT_ENVS) == "observation_population=None"
    # ... except a field whose value every run before it had by construction
    for field in ("detach_reset", "twin_critics", "target_noise_std", "target_noise_clip", "policy_delay",
                  "invert_gradients"):
        assert variant("hddpg", {k: v for k, v in config.items() if k != field}, DEFAULT_ENVS) == ""
    td3 = json.loads((CONFIGS / "td3.json").read_text())
    assert variant("ddpg", {**ddpg, **td3}, DEFAULT_ENVS) == (
        "policy_delay=2, target_noise_std=0.1, twin_critics=True")
    assert variant("hddpg", {**config, "detach_reset": True}, DEFAULT_ENVS) == "detach_reset=True"
    inverted = json.loads((CONFIGS / "invert-gradients.json").read_text())
    assert variant("hddpg", {**config, **inverted}, DEFAULT_ENVS) == "invert_gradients=True"
    assert variant("ddpg", {**ddpg, "detach_reset": True}, DEFAULT_ENVS) == ""
    curriculum = [{"world": s.world, "episodes": s.episodes} for s in CURRICULUM]
    assert variant("hddpg", config, DEFAULT_ENVS, stages=curriculum) == ""
    def departure(**settings) -> str:
        return variant("hddpg", config, DEFAULT_ENVS, settings=TaskSettings(**settings))

    assert departure(collision_distance=0.5) == ""
    assert departure(collision_distance=0.75) == "trained to a 0.75 m collision distance"
    assert departure(proximity_penalty=ProximityPenalty(0.5, 1.0)) == "proximity penalty 0.5 within 1 m"
    assert departure(proximity_penalty=ProximityPenalty(0.5, 1.0, over_pillars=False)) == (
        "in-plane proximity penalty 0.5 within 1 m")
    assert departure(privileged_critic=True) == "privileged critic"
    assert departure(obstacle_memory=True) == "obstacle memory"
    assert departure(obstacle_memory=True, privileged_critic=True) == "obstacle memory, privileged critic"
    assert variant("hddpg", config, DEFAULT_ENVS, stages=curriculum + [{"world": "train-4", "episodes": 400}]) == (
        "curriculum train-1 x100 + train-2 x200 + train-3 x300 + train-4 x400 + train-4 x400")


def test_select_variants_keeps_the_task_config_and_the_named_variants_only():
    result = {"runs": [_evaluated(0, 0.2), {**_evaluated(1, 0.3), "variant": "noise_std=0.2"},
                       {**_evaluated(2, 0.4), "variant": "the paper's memoryless state"}], "paper_success": PAPER_SUCCESS}
    assert [r["seed"] for r in select_variants(result, [])["runs"]] == [0]
    chosen = select_variants(result, ["the paper's memoryless state"])
    assert [r["seed"] for r in chosen["runs"]] == [0, 2] and chosen["paper_success"] == PAPER_SUCCESS
    assert len(result["runs"]) == 3  # the digest itself is left whole
    with pytest.raises(ValueError, match=r"among the digest's \['noise_std=0.2', \"the paper's memoryless state\"\]; "
                                         r"got \['memoryless'\]"):
        select_variants(result, ["memoryless"])  # a name, not a pattern: no silent partial match


def test_merging_digests_replaces_a_run_of_the_same_method_variant_t_and_seed_and_keeps_the_rest():
    old = {"runs": [_evaluated(1, 0.2), _evaluated(0, 0.1), {**_evaluated(0, 0.5), "variant": "noise_std=0.2"}],
           "paper_success": {}}
    merged, replaced = merge_digests(old, {"runs": [_evaluated(0, 0.3), _evaluated(2, 0.4)]})
    assert [(r["variant"], r["seed"], r["evaluation"]["eval-1"]["success_rate"]) for r in merged["runs"]] == [
        ("", 0, 0.3), ("", 1, 0.2), ("", 2, 0.4), ("noise_std=0.2", 0, 0.5)]
    assert replaced == [_evaluated(0, 0.1)] and merged["paper_success"] == PAPER_SUCCESS
    assert len(old["runs"]) == 3  # the old digest is left as it was
    with pytest.raises(ValueError, match="each method, variant, T, seed and code once"):
        merge_digests(old, {"runs": [_evaluated(0, 0.3), _evaluated(0, 0.4)]})


def test_runs_of_different_training_code_are_never_averaged_nor_replace_one_another():
    from mav_nav.experiment.provenance import FIRST_RECORDED_REVISION

    def on(revision, seed, success):  # a run whose progress.json recorded this revision of the training code
        return {**_evaluated(seed, success), "code": [{"first_episode": 1, "training_code": revision, "commit": "a" * 40}]}

    unrecorded = [_evaluated(0, 0.2), _evaluated(1, 0.4)]  # trained before runs recorded their code
    older = {**_evaluated(2, 0.6), "code": [{"first_episode": 1, "commit": "b" * 40}]}  # a record without a revision
    merged, replaced = merge_digests({"runs": unrecorded + [older]}, {"runs": [on("2027-01-05", 0, 0.9), on("2027-01-05", 1, 0.7)]})
    assert replaced == [] and len(merged["runs"]) == 5  # retrained on new code: new runs, the old ones kept
    rows = method_rows(merged)
    assert [(r["variant"], r["seeds"]) for r in rows] == [
        ("", [0, 1]), (f"code of {FIRST_RECORDED_REVISION}", [2]), ("code of 2027-01-05", [0, 1])]
    assert rows[2]["eval-1"]["success_rate"][0] == pytest.approx(0.8)
    assert "| DDPG (code of 2027-01-05) | – | 0,1 | 80.0 ± 14.1 |" in markdown_table(merged)
    # a run trained further on other code is the same run: it replaces its entry, and its row names both revisions
    resumed = {**on("2027-01-05", 0, 0.95), "code": on("2027-01-05", 0, 0)["code"] + [{"first_episode": 9, "training_code": "2027-02-01"}]}
    merged, replaced = merge_digests(merged, {"runs": [resumed]})
    assert [r["evaluation"]["eval-1"]["success_rate"] for r in replaced] == [0.9]
    assert ("code of 2027-01-05 → 2027-02-01", [0]) in [(r["variant"], r["seeds"]) for r in method_rows(merged)]


def test_every_variant_of_a_figure_gets_its_own_dashes():
    styles = [variant_dashes(i) for i in range(12)]  # more variants than the four named patterns
    assert len({repr(s) for s in styles}) == len(styles)


def test_method_label_names_the_gradient_not_the_compilation():
    assert method_label("hddpg", "stbp-compiled") == method_label("hddpg", "stbp") == "HDDPG-STBP"
    assert method_label("ddpg", None) == "DDPG" and method_label("hddpg", "slayer") == "HDDPG-SLAYER"


def test_plot_draws_every_figure_from_runs_and_again_from_the_digest(swept, tmp_path, capsys):
    runs, cells = swept
    figures = tmp_path / "figures"
    main(["plot", "--runs", *[str(runs / c.name) for c in cells], "--out", str(figures)])
    drawn = sorted(p.name for p in figures.glob("*.png"))
    assert drawn == ["fig10-success.png", "fig11-distance-speed.png", "fig12-trajectories-eval-1.png",
                     "fig8-rewards.png", "fig9-training-time.png"]
    assert all((figures / name).read_bytes().startswith(PNG_SIGNATURE) for name in drawn)
    assert "| HDDPG-STBP (actor_hidden=[16]" in capsys.readouterr().out
    again = tmp_path / "again"
    main(["plot", "--results", str(figures / "results.json"), "--out", str(again)])
    assert sorted(p.name for p in again.glob("*.png")) == drawn
    with pytest.raises(SystemExit, match="no progress.json"):
        main(["plot", "--runs", str(tmp_path), "--out", str(again)])
    variants = sorted({r["variant"] for r in json.loads((figures / "results.json").read_text())["runs"]})
    chosen = tmp_path / "chosen"
    main(["plot", "--results", str(figures / "results.json"), "--out", str(chosen), "--variants", *variants])
    assert sorted(p.name for p in chosen.glob("*.png")) == drawn
    with pytest.raises(SystemExit, match="--variants: variants must be among"):
        main(["plot", "--results", str(figures / "results.json"), "--out", str(chosen), "--variants", "bogus"])
    with pytest.raises(SystemExit, match="nothing to draw"):  # every fixture run departs from the task config
        main(["plot", "--results", str(figures / "results.json"), "--out", str(chosen), "--variants"])


def test_plot_add_grows_a_digest_run_by_run_without_the_earlier_run_directories(swept, tmp_path, capsys):
    runs, cells = swept
    whole = digest([runs / c.name for c in cells])
    grown = tmp_path / "results.json"
    main(["plot", "--runs", str(runs / cells[0].name), "--results", str(grown), "--out", str(tmp_path / "first")])
    capsys.readouterr()
    main(["plot", "--add", "--runs", str(runs / cells[1].name), "--results", str(grown), "--out", str(tmp_path / "f")])
    assert json.loads(grown.read_text()) == json.loads(json.dumps(whole))
    assert "replaced" not in capsys.readouterr().out
    main(["plot", "--add", "--runs", str(runs / cells[1].name), "--results", str(grown), "--out", str(tmp_path / "f")])
    assert "replaced ('HDDPG-STBP'" in capsys.readouterr().out  # trained again: one entry, the newer
    assert len(json.loads(grown.read_text())["runs"]) == len(cells)
    with pytest.raises(SystemExit, match="--add needs"):
        main(["plot", "--add", "--runs", str(runs / cells[1].name), "--out", str(tmp_path / "f")])
    with pytest.raises(SystemExit, match="--add: path must be an existing results digest"):
        main(["plot", "--add", "--runs", str(runs / cells[1].name), "--results", str(tmp_path / "none.json"),
              "--out", str(tmp_path / "f")])
    with pytest.raises(FileNotFoundError, match="existing results digest"):
        add_to_digest([runs / cells[1].name], tmp_path / "none.json")


def test_plot_with_a_refused_variant_leaves_the_digest_as_it_was(swept, tmp_path):
    runs, cells = swept
    grown = tmp_path / "results.json"
    main(["plot", "--runs", str(runs / cells[0].name), "--results", str(grown), "--out", str(tmp_path / "first")])
    before = grown.read_bytes()
    with pytest.raises(SystemExit, match="--variants: variants must be among"):
        main(["plot", "--add", "--runs", str(runs / cells[1].name), "--results", str(grown), "--out",
              str(tmp_path / "f"), "--variants", "bogus"])
    assert grown.read_bytes() == before
    fresh = tmp_path / "fresh"
    with pytest.raises(SystemExit, match="--variants: variants must be among"):
        main(["plot", "--runs", str(runs / cells[0].name), "--out", str(fresh), "--variants", "bogus"])
    assert not (fresh / "results.json").exists()


def test_ship_writes_a_small_policy_that_acts_like_the_run_and_demo_evaluates_it(swept, tmp_path, capsys):
    runs, _ = swept
    policies = tmp_path / "policies"
    policies.mkdir()
    main(["ship", "--run", str(runs / "hddpg-stbp-compiled-T5-s0"), "--out", str(policies / "hddpg-stbp-T5.pt"),
          "--command-line", "python -m mav_nav train ..."])
    main(["ship", "--run", str(runs / "ddpg-s0"), "--out", str(policies / "ddpg.pt"), "--command-line", "ddpg cmd"])
    from spikerl.agents.checkpoint import checkpoint_metadata

    assert checkpoint_spec(policies / "hddpg-stbp-T5.pt") == checkpoint_spec(runs / "hddpg-stbp-compiled-T5-s0" / "checkpoint.pt")
    assert checkpoint_metadata(policies / "hddpg-stbp-T5.pt")[SHIPPED_KEY]["command"] == "python -m mav_nav train ..."
    full, shipped = load_agent(runs / "hddpg-stbp-compiled-T5-s0" / "checkpoint.pt"), load_agent(policies / "hddpg-stbp-T5.pt")
    full.observation_space.seed(0)
    observations = np.stack([full.observation_space.sample() for _ in range(6)])
    generator = lambda: [torch.Generator().manual_seed(k) for k in range(6)]  # noqa: E731
    np.testing.assert_array_equal(full.predict(observations, deterministic=True, generator=generator())[0],
                                  shipped.predict(observations, deterministic=True, generator=generator())[0])
    assert (policies / "hddpg-stbp-T5.pt").stat().st_size < (runs / "hddpg-stbp-compiled-T5-s0" / "checkpoint.pt").stat().st_size / 2

    result = run_demo(tmp_path / "demo", pairs=2, policy_dir=policies, worlds=["eval-1"])
    out = capsys.readouterr().out
    assert "| HDDPG-STBP T=5 | eval-1 |" in out and f"| {PAPER_SUCCESS['eval-1']['DDPG']:.1f} |" in out
    # the tiny runs depart from the task's config in their sizes, and the demo says so
    assert result["runs"][0]["variant"] == spec_variant(checkpoint_spec(runs / "hddpg-stbp-compiled-T5-s0" / "checkpoint.pt"))
    assert "actor_hidden=" in result["runs"][0]["variant"] and f"HDDPG-STBP T=5, seed 0: trained with {result['runs'][0]['variant']}" in out
    assert [r["method"] for r in result["runs"]] == ["HDDPG-STBP", "DDPG"]
    assert (tmp_path / "demo" / "trajectories-eval-1.png").read_bytes().startswith(PNG_SIGNATURE)


def test_ship_refuses_an_unfinished_run(tmp_path):
    _progress(tmp_path / "half", resolve(), done=1)
    with pytest.raises(SystemExit, match="finished 1 of 4 stages"):
        main(["ship", "--run", str(tmp_path / "half"), "--command-line", "x"])


def test_load_for_inference_flies_a_compiled_backend_as_its_eager_twin(tmp_path):
    from mav_nav.experiment.training import load_for_inference, make_agent
    from mav_tiny import TINY

    make_agent(resolve(overrides={"config": {**TINY, "backend": "stbp", "compile": True}})).save(tmp_path / "h.pt")
    agent = load_for_inference(tmp_path / "h.pt")
    assert agent.actor.net.compile is False and agent.config.compile is True and agent.actor.net.backend == "stbp"
    make_agent(resolve(overrides={"config": {**TINY, "backend": "slayer"}})).save(tmp_path / "s.pt")
    assert load_for_inference(tmp_path / "s.pt").actor.net.backend == "slayer"


@pytest.mark.parametrize("name", SHIPPED_POLICIES)
def test_shipped_policies_load_into_the_current_code_and_fly(name):
    from mav_nav.experiment.training import load_for_inference

    from spikerl.agents.checkpoint import checkpoint_metadata

    spec = checkpoint_spec(POLICY_DIR / name)
    agent = load_for_inference(POLICY_DIR / name)  # the eager twin of a compiled backend: no compile in the test
    assert agent.spiking == (spec.agent == "hddpg")
    assert agent.num_episodes == checkpoint_metadata(POLICY_DIR / name)[SHIPPED_KEY]["episodes"]
    # the shipped-kinect-exponential preset is their recipe, field by field (the cell's backend aside)
    assert spec == resolve("shipped-kinect-exponential", {"agent": spec.agent, "config.backend": spec.config.backend,
                                       "config.compile": spec.config.compile})
    if agent.spiking:
        assert agent.config.time_steps == 5
    env = make_env("eval-1", **evaluation_settings(POLICY_DIR / name))  # the observations it was trained on
    try:
        observation, _ = env.reset(seed=0)
        action, _ = agent.predict(observation, deterministic=True)
        assert env.action_space.contains(action)
    finally:
        env.close()


def test_the_committed_digest_labels_every_run_with_its_sensor_so_sensors_never_average_together():
    from mav_nav.sim.camera import SENSORS
    from mav_nav.experiment.results import SENSOR_LABELS

    digest = json.loads((Path(__file__).resolve().parents[1] / "examples/mav_nav/results/results.json").read_text())
    assert digest["runs"] and all(run["sensor"] in SENSORS for run in digest["runs"])
    for run in digest["runs"]:
        label = SENSOR_LABELS.get(run["sensor"])
        assert (label in run["variant"]) if label else not any(l in run["variant"] for l in SENSOR_LABELS.values())
    # the table groups by variant: one group never holds two sensors
    groups = {}
    for run in digest["runs"]:
        groups.setdefault((run["method"], run["variant"], run["time_steps"]), set()).add(run["sensor"])
    assert all(len(sensors) == 1 for sensors in groups.values())


def test_the_paper_preset_is_the_paper_as_printed():
    """presets/paper.json against the paper (Table I, Sec. III-IV), field by field, for both agents."""
    table_1 = {"actor_lr": 1e-5, "critic_lr": 1e-4, "buffer_size": 100_000, "tau": 0.01, "batch_size": 256,
               "actor_hidden": (512, 512, 512), "critic_hidden": (512, 512, 512), "threshold": 0.5,
               "decay_current": 0.5, "decay_voltage": 0.75, "time_steps": 5}
    for agent in ("hddpg", "ddpg"):
        spec = resolve("paper", {"agent": agent})
        assert {k: getattr(spec.config, k) for k in table_1} == table_1
        assert spec.config.observation_population == 0  # eq. 2's 21 channels straight into eq. 3
        assert spec.config.gradient_steps == spec.num_envs  # one update per environment step
        assert spec.task.history == () and not spec.task.obstacle_memory and spec.task.proximity_penalty is None
        assert spec.task.collision_distance == 0.5 and not spec.task.privileged_critic  # eq. 13 and Fig. 6 as printed
        assert [(s.world, s.episodes) for s in spec.curriculum] == [("train-1", 100), ("train-2", 200),
                                                                   ("train-3", 300), ("train-4", 400)]


@pytest.mark.parametrize("pairs", [1, pytest.param(4, marks=pytest.mark.slow)])
def test_the_old_sensors_shipped_policies_fly_as_they_did_before_their_files_embedded_a_spec(tmp_path, pairs):
    """The policies shipped before the Kinect sensor (``policies/old-sensor/``), on the first
    stored pairs: the code before run specs recorded each episode of both flown as one batch of four
    (tests/data/shipped-policies-first-pairs.json); flown again from their converted files, in a
    batch of ``pairs``, every episode ends the same way after as many steps, as far to the
    recording's tolerance (an episode's actions do not depend on the other rows of its batch)."""
    from mav_nav.experiment.training import evaluate

    recorded = json.loads((Path(__file__).parent / "data" / "shipped-policies-first-pairs.json").read_text())
    for key, before in recorded["episodes"]["4"].items():
        name, world = key.split()
        before = before[:pairs]
        evaluate(POLICY_DIR / "old-sensor" / name, world, tmp_path / name, pairs=pairs)
        after = [json.loads(line) for line in open(tmp_path / name / f"episodes-{world}.jsonl")]
        assert_matches_record([{k: e[k] for k in before[0]} for e in after], before)
