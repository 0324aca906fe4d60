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
