"""The studies' runner: every study imports in the layered package and is run by its name."""

import importlib
import subprocess
import sys

import pytest

from mav_nav.studies.__main__ import STUDIES, main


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
