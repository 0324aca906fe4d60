"""The studies' runner: every study imports in the layered package and is run by its name."""

import functools
import importlib
import subprocess
import sys

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from mav_nav.studies.__main__ import STUDIES, main


def run_study(monkeypatch, module, args: list[str]) -> None:
    """Run a study's ``main`` as ``python -m mav_nav.studies NAME args`` would."""
    monkeypatch.setattr(sys, "argv", [module.__name__.rsplit(".", 1)[-1], *args])
    module.main()


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    """The tiny world's files and two finished tiny runs on it, a DDPG one and an HDDPG one, each
    with its replay buffer and its buffer-less stage snapshots; the studies only read them."""
    from mav_nav.experiment.cli import main as mav_nav
    from mav_tiny import train_args, write_tiny_files

    files = write_tiny_files(tmp_path_factory.mktemp("tiny"))
    ddpg, hddpg = files / "ddpg", files / "hddpg"
    mav_nav([*train_args(files, ddpg), "--agent", "ddpg"])  # the last --agent wins
    mav_nav(train_args(files, hddpg))
    return files, ddpg, hddpg


@pytest.mark.parametrize("name", STUDIES)
def test_every_study_imports_as_a_module_of_the_package(name):
    module = importlib.import_module(f"mav_nav.studies.{name}")
    assert module.__doc__, f"mav_nav.studies.{name} says nothing of what it studies"


def test_the_runner_lists_the_studies_and_refuses_an_unknown_one():
    assert {"sensor_sensitivity", "failure_modes", "world_map"} <= set(STUDIES) and "common" not in STUDIES
    with pytest.raises(SystemExit, match="unknown study 'nope'; usage: python -m mav_nav.studies NAME"):
        main(["nope"])
    shown = subprocess.run([sys.executable, "-m", "mav_nav.studies", "sensor_sensitivity", "--help"],
                           capture_output=True, text=True, timeout=120)
    assert shown.returncode == 0 and "usage: python -m mav_nav.studies sensor_sensitivity" in shown.stdout, shown.stderr



def test_the_sensor_study_flies_only_sensors_on_the_grid_the_scripted_reflexes_read():
    from mav_nav.sim.camera import SENSORS
    from mav_nav.studies.sensor_sensitivity import KINECT_60, cameras

    chosen = cameras(with_fov=True)
    assert {"kinect", "all-pixels", "kinect-far-5", KINECT_60} <= set(chosen)
    assert "kinect-2x6" in SENSORS and "kinect-2x6" not in chosen and "kinect-1x12" not in chosen
    assert all(camera.grid == (3, 4) for camera in chosen.values())

def test_band_exits_groups_seeds_of_one_setting_and_sensor_and_never_merges_others():
    from mav_nav.studies.band_exits import groups

    def row(seed, variant="", sensor="kinect", success=0.5, exits=0.1, worlds=("eval-1", "eval-2")):
        return {"method": "DDPG", "time_steps": None, "variant": variant, "sensor": sensor, "seed": seed,
                "evaluation": {w: {"success_rate": success, "out_of_bounds_rate": exits} for w in worlds}}

    rows = [row(0, success=0.9, exits=0.0), row(1, success=0.5, exits=0.3), row(1, success=0.7, exits=0.2),
            row(2, success=0.6, exits=0.1, worlds=("eval-1",)),
            row(0, sensor="all-pixels"), row(0, variant="actor_lr=1e-05")]
    by_setting = {(g["variant"], g["sensor"]): g for g in groups(rows)}
    assert len(by_setting) == 3  # another sensor or setting is a group of its own
    task = by_setting[("", "kinect")]
    assert task["seeds"] == [0, 1, 2]
    eval_1 = task["worlds"]["eval-1"]  # seed 1's later row stands for it
    assert eval_1["success"] == [90.0, 70.0, 60.0] and eval_1["success_std"] == pytest.approx(15.2753, abs=1e-4)
    assert eval_1["band_exits_mean"] == pytest.approx(10.0) and eval_1["band_exits_max"] == pytest.approx(20.0)
    assert "eval-2" not in task["worlds"]  # seed 2 was not flown there: the world is not compared
    assert by_setting[("", "all-pixels")]["worlds"]["eval-1"]["success_std"] is None  # one seed has no spread


def test_band_exits_keeps_runs_of_different_training_code_apart(tmp_path):
    import json

    from mav_nav.studies.band_exits import digest_rows, groups

    def run(seed, code):
        return {"run": f"ddpg-s{seed}", "method": "DDPG", "variant": "obstacle memory", "sensor": "kinect",
                "time_steps": None, "seed": seed, "finished": True, "code": code,
                "evaluation": {"eval-1": {"success_rate": 0.5, "out_of_bounds_rate": 0.1}}}

    recorded = [{"first_episode": 1, "training_code": "2027-01-05", "commit": "a" * 40}]
    digest = tmp_path / "results.json"
    digest.write_text(json.dumps({"runs": [run(0, []), run(1, []), run(0, recorded)]}))
    assert [(g["variant"], g["seeds"]) for g in groups(digest_rows(digest))] == [
        ("obstacle memory", [0, 1]), ("obstacle memory, code of 2027-01-05", [0])]


def test_actor_saturation_probes_every_actor_on_the_states_of_one_buffer_and_refuses_another_observation(
        tmp_path, monkeypatch, tiny_runs):
    import json

    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.studies import actor_saturation
    from mav_tiny import train_args

    study = functools.partial(run_study, monkeypatch, actor_saturation)
    files, run, hddpg = tiny_runs
    other = tmp_path / "memoryless"
    snapshot = run / "stage-1-tiny.pt"  # saved without its buffer, as shipped policies are
    with pytest.raises(SystemExit, match="holds 0 stored transitions"):
        study(["--checkpoints", str(snapshot), "--states", "40"])
    out = tmp_path / "saturation.json"
    study(["--checkpoints", str(snapshot), str(run / "checkpoint.pt"), "--states", "40",
           "--states-from", str(run / "checkpoint.pt"), "--json", str(out)])
    measured = json.loads(out.read_text())
    assert measured["states_from"] == str(run / "checkpoint.pt") and len(measured["rows"]) == 2
    for row in measured["rows"]:
        assert len(row["pinned_high"]) == 4 and 0 <= row["pinned"] <= 1 and abs(row["v_z_mean"]) <= 0.18
        assert row["v_z_limit"] == pytest.approx(0.18) and 0 <= row["v_z_at_limit"] <= 1  # eq. 7's α3
    # the run's own buffer under the same seed: the very states --states-from gave it
    study(["--checkpoints", str(run / "checkpoint.pt"), "--states", "40", "--json", str(out)])
    assert json.loads(out.read_text())["rows"][0] == measured["rows"][1]
    # HDDPG codes the same observations by a population code
    study(["--checkpoints", str(hddpg / "checkpoint.pt"), "--states", "40",
           "--states-from", str(run / "checkpoint.pt"), "--json", str(out)])
    assert json.loads(out.read_text())["rows"][0]["agent"] == "HDDPG"
    with pytest.raises(SystemExit, match="coded by a PopulationNormalizer, which cannot be read back as observations"):
        study(["--checkpoints", str(snapshot), "--states", "40", "--states-from", str(hddpg / "checkpoint.pt")])
    mav_nav([*train_args(files, other, "--history"), "--agent", "ddpg"])  # the paper's 21 values, not the history's 84
    with pytest.raises(SystemExit, match=r"--states-from's observations are of Box\(.*\(84,\).*observes Box\(.*\(21,\)"):
        study(["--checkpoints", str(other / "checkpoint.pt"), "--states", "40",
               "--states-from", str(run / "checkpoint.pt")])


def test_surrogate_reach_probes_a_snapshot_on_another_buffer_and_refuses_what_it_cannot_measure(
        tmp_path, monkeypatch, tiny_runs):
    import json

    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.studies import surrogate_reach

    study = functools.partial(run_study, monkeypatch, surrogate_reach)
    _, ddpg, hddpg = tiny_runs
    snapshot = hddpg / "stage-1-tiny.pt"  # saved without its buffer: measurable on another's states
    out = tmp_path / "reach.json"
    study(["--checkpoints", str(snapshot), str(hddpg / "checkpoint.pt"), "--states", "40",
           "--states-from", str(ddpg / "checkpoint.pt"), "--json", str(out)])
    measured = json.loads(out.read_text())
    assert measured["states_from"] == str(ddpg / "checkpoint.pt") and measured["states"] == 40
    for row in measured["rows"]:
        assert len(row["outside_window"]) == 2 and all(0 <= x <= 1 for x in row["outside_window"])  # the tiny actor's layers
        assert set(row["gradient_norm"]) == {"rectangular", "exponential"} and row["gradient_norm"]["exponential"] > 0
    # without --states-from a checkpoint with its buffer is probed on its own states, 2 000 by default
    with pytest.raises(SystemExit, match="fewer than --states 2000"):
        study(["--checkpoints", str(hddpg / "checkpoint.pt")])
    with pytest.raises(SystemExit, match="holds a DDPG: this measures spiking actors only"):
        study(["--checkpoints", str(ddpg / "checkpoint.pt"), "--states", "40"])
    policy = tmp_path / "policy.pt"
    mav_nav(["ship", "--run", str(hddpg), "--out", str(policy), "--command-line", "train"])
    with pytest.raises(SystemExit, match="holds no critic"):
        study(["--checkpoints", str(policy), "--states", "40", "--states-from", str(ddpg / "checkpoint.pt")])


@settings(max_examples=50, deadline=None)
@given(rates=st.lists(st.floats(0.25, 0.75), min_size=4, max_size=4), step=st.floats(-0.25, 0.25))
def test_the_direction_eq7_ignores_changes_no_velocity_and_is_the_sum_of_the_v_z_pair(rates, step):
    from mav_nav.studies.ignored_action import map_directions
    from mav_nav.task.action_map import NeuroPlannerVelocityMap

    eq7 = NeuroPlannerVelocityMap()
    ignored, v_z = map_directions(eq7, 4)
    assert ignored == pytest.approx(np.array([0, 0, 1, 1]) / np.sqrt(2), abs=1e-12)
    assert v_z == pytest.approx(np.array([0, 0, -1, 1]) / np.sqrt(2), abs=1e-12)
    r = torch.tensor([rates], dtype=torch.float64)
    assert torch.allclose(eq7(r + step * torch.as_tensor(ignored)), eq7(r), atol=1e-12)


def test_ignored_action_measures_eq7_runs_with_or_without_their_critic_and_refuses_a_map_that_ignores_nothing(
        tmp_path, monkeypatch, tiny_runs):
    import json

    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.experiment.training import load_agent
    from mav_nav.studies import ignored_action
    from mav_nav.studies.ignored_action import map_directions
    from mav_tiny import train_args
    from spikerl.coding import BoxActionMap

    with pytest.raises(ValueError, match="must ignore exactly one direction of its 3 rates, it ignores 0"):
        map_directions(BoxActionMap([0.05, -1.8, -0.18], [0.5, 1.8, 0.18], pairs=False), 3)  # --action-map box
    with pytest.raises(ValueError, match="of its 6 rates, it ignores 3"):  # a pair per velocity: each pair's sum
        map_directions(BoxActionMap([0.05, -1.8, -0.18], [0.5, 1.8, 0.18]), 6)

    study = functools.partial(run_study, monkeypatch, ignored_action)

    files, run, _ = tiny_runs
    box = tmp_path / "box"
    out = tmp_path / "ignored.json"
    study(["--checkpoints", str(run / "checkpoint.pt"), str(run / "stage-1-tiny.pt"), "--states", "40",
           "--states-from", str(run / "checkpoint.pt"), "--json", str(out)])
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 2 and rows[0]["ignored"] == pytest.approx([0, 0, 0.7071, 0.7071])
    for row in rows:
        assert 0 <= row["pair_pinned_apart"] <= row["pair_pinned"] <= 1 and 0 <= row["pair_level_mean"] <= 1
        assert 0 <= row["slope_ratio_median"] <= row["slope_ratio_p90"]
    policy = tmp_path / "policy.pt"  # a shipped policy: its actor is measured, its untrained critic is not
    load_agent(run / "checkpoint.pt").save_policy(policy)
    study(["--checkpoints", str(policy), "--states", "40", "--states-from", str(run / "checkpoint.pt"), "--json", str(out)])
    (row,) = json.loads(out.read_text())["rows"]
    assert row["pair_pinned"] == rows[0]["pair_pinned"] and row["slope_ratio_median"] is row["slope_ratio_p90"] is None
    mav_nav([*train_args(files, box, "--action-map", "box"), "--agent", "ddpg"])
    with pytest.raises(SystemExit, match="it ignores 0"):
        study(["--checkpoints", str(box / "checkpoint.pt"), "--states", "40"])


def test_band_exit_anatomy_tells_top_bottom_and_side_exits_and_how_they_were_flown(tmp_path, capsys):
    import json

    from mav_nav.sim.worlds import load_world
    from mav_nav.studies.band_exit_anatomy import anatomy, main as study

    world = load_world("eval-2")  # height band 0.3-3.6 m, arena ±10 m
    low, high = world.height_band

    def episode(outcome, end, climb, goal_z):  # 40 steps at 10 Hz ending at ``end``, climbing at ``climb`` m/s
        z = end[2] - climb * 0.1 * np.arange(40)[::-1]
        return {"outcome": outcome, "goal": [0.0, 0.0, goal_z], "steps": 39,
                "trajectory": [[end[0], end[1], float(h), 0.0] for h in z]}

    episodes = [episode("out_of_bounds", (0, 0, high + 0.01), 0.2, 3.5),  # climbs on toward a high goal
                episode("out_of_bounds", (0, 0, low - 0.01), -0.1, 2.0),  # sinks away from its goal
                episode("out_of_bounds", (10.05, 0, 1.5), 0.0, 1.5),  # out of the arena's side
                episode("success", (0, 0, 1.0), 0.3, 1.0)]
    row = anatomy(world, episodes, window_seconds=3.0)
    assert (row["episodes"], row["band_exits"], row["top"], row["bottom"], row["side"]) == (4, 3, 1, 1, 1)
    assert row["median_vertical_speed"] == pytest.approx(0.05)  # the median of +0.2 and -0.1
    assert row["toward_goal_height"] == pytest.approx(0.5)
    assert row["median_exit_seconds"] == row["median_success_seconds"] == pytest.approx(3.9)  # 39 steps at 10 Hz
    assert anatomy(world, episodes[3:], 3.0)["median_vertical_speed"] is None  # no exit: nothing to take
    folder = tmp_path / "eval"
    folder.mkdir()
    (folder / "episodes-eval-2.jsonl").write_text("\n".join(json.dumps(e) for e in episodes) + "\n")
    study(["--eval", str(folder), "--json", str(tmp_path / "anatomy.json")])
    assert json.loads((tmp_path / "anatomy.json").read_text())["rows"][0] == {"eval": str(folder), "world": "eval-2", **row}
    with pytest.raises(SystemExit, match="holds no episodes-<world>.jsonl"):
        study(["--eval", str(tmp_path)])
    with pytest.raises(SystemExit):
        study(["--eval", str(folder), "--window", "0"])
    assert "--window: must be > 0 seconds, got 0.0" in capsys.readouterr().err


@settings(max_examples=100, deadline=None)
@given(rewards=st.lists(st.floats(-100, 100), min_size=1, max_size=40), gamma=st.floats(0.0, 1.0))
def test_a_discounted_return_is_its_reward_plus_the_discounted_return_after_it(rewards, gamma):
    from mav_nav.studies.value_bias import discounted_returns

    returns = discounted_returns(np.array(rewards), gamma)
    assert returns[-1] == rewards[-1]  # nothing follows a termination
    assert returns[:-1] == pytest.approx(np.array(rewards[:-1]) + gamma * returns[1:], rel=1e-12, abs=1e-9)
    if gamma < 1:  # a constant reward's geometric sum
        assert discounted_returns(np.full(len(rewards), 2.0), gamma)[0] == pytest.approx(2 * (1 - gamma ** len(rewards)) / (1 - gamma))


def test_value_bias_sets_each_critic_against_the_return_its_actor_earns_and_refuses_a_policy_file(
        tmp_path, monkeypatch, tiny_runs):
    import json

    from mav_nav.experiment.cli import main as mav_nav
    from mav_nav.studies import value_bias
    from mav_tiny import train_args

    study = functools.partial(run_study, monkeypatch, value_bias)
    files, ddpg, hddpg = tiny_runs
    twin = tmp_path / "twin"
    mav_nav([*train_args(files, twin, "--set", "config.twin_critics=true"), "--agent", "ddpg"])
    out = tmp_path / "bias.json"
    study(["--checkpoints", str(ddpg / "checkpoint.pt"), str(hddpg / "stage-1-tiny.pt"), str(twin / "checkpoint.pt"),
           "--episodes", "6", "--no-progress", "--json", str(out)])
    measured = json.loads(out.read_text())
    rows = measured["rows"]
    assert [row["agent"] for row in rows] == ["DDPG", "HDDPG", "DDPG"] and measured["episodes"] == 6
    assert [row["twin_critics"] for row in rows] == [False, False, True]
    for row in rows:
        assert row["episodes_measured"] + row["episodes_cut"] == 6 and row["world"].endswith("tiny.json")
        if row["episodes_measured"]:  # the bias is the mean estimate less the mean return, step by step
            assert row["steps"] > 0 and row["bias"] == pytest.approx(row["mean_q"] - row["mean_return"], abs=1e-9)
            assert (row["bias_of_min"] is not None) == row["twin_critics"]
            assert (row["bias_episode_se"] is None) == (row["episodes_measured"] < 2)
            assert row["bias_episode_se"] is None or row["bias_episode_se"] >= 0
        else:  # every episode cut by the step limit: nothing to set against
            assert row["steps"] == 0 and row["bias"] is None and row["bias_episode_se"] is None
    assert rows[0]["episodes_measured"] > 0 and rows[2]["episodes_measured"] > 0  # the tiny pillar ends some episodes
    assert rows[2]["bias_of_min"] <= rows[2]["bias"]  # the smaller of two estimates
    # the same seed flies the same episodes
    study(["--checkpoints", str(ddpg / "checkpoint.pt"), "--episodes", "6", "--no-progress", "--json", str(out)])
    assert json.loads(out.read_text())["rows"][0] == rows[0]
    policy = tmp_path / "policy.pt"
    mav_nav(["ship", "--run", str(ddpg), "--out", str(policy), "--command-line", "train"])
    with pytest.raises(SystemExit, match="holds no critic"):
        study(["--checkpoints", str(policy), "--episodes", "2"])
    privileged = tmp_path / "privileged"
    mav_nav([*train_args(files, privileged, "--privileged-critic"), "--agent", "ddpg"])
    with pytest.raises(SystemExit, match="has an asymmetric critic"):
        study(["--checkpoints", str(privileged / "checkpoint.pt"), "--episodes", "2"])
