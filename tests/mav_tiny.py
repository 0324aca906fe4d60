"""A tiny world and agent config for end-to-end runs of ``python -m mav_nav`` in tests."""

from __future__ import annotations

import json
from pathlib import Path

TINY = {"actor_hidden": [16], "critic_hidden": [16], "batch_size": 16, "learning_starts": 20,
        "buffer_size": 2000, "log_interval": 20}
WORLD = {
    "name": "tiny", "arena": {"size": [5.0, 5.0], "height": 3.0, "walls": True},
    "pillars": [{"center": [0.0, 0.0], "size": [0.4, 0.4], "height": 3.0}],
    "height_band": [0.3, 3.1], "takeoff_altitude": 1.2,
    "sampling": {"pillar_clearance": 0.8, "wall_clearance": 0.8, "goal_height": [0.8, 2.0], "min_distance": 2.0},
}


def write_tiny_files(directory: Path) -> Path:
    """Write ``tiny.json`` (the world) and ``tiny-config.json`` (the agent) into ``directory``."""
    (directory / "tiny.json").write_text(json.dumps(WORLD))
    (directory / "tiny-config.json").write_text(json.dumps(TINY))
    return directory


def tiny_schedule(files: Path, episodes: tuple[int, ...] = (2, 2)) -> list[str]:
    """``train`` arguments for stages of ``episodes`` episodes on the tiny world with 2 envs and tiny nets."""
    return ["--curriculum", *(f"{files / 'tiny.json'}:{count}" for count in episodes), "--envs", "2",
            "--max-steps", "25", "--config", str(files / "tiny-config.json")]


def tiny_overrides(files: Path) -> dict:
    """The spec overrides of :func:`tiny_schedule`: two 2-episode stages on the tiny world, 2 envs, tiny nets."""
    world = str(files / "tiny.json")
    return {"config": TINY, "num_envs": 2, "max_steps": 25, "curriculum": [{"world": world, "episodes": 2}] * 2}


def tiny_spec(files: Path, agent: str = "hddpg", **overrides):
    """The run spec that :func:`train_args` makes (the task preset with the tiny schedule and nets),
    with ``overrides`` (dotted spec field names)."""
    from mav_nav.experiment.spec import resolve

    return resolve(overrides={"agent": agent, **tiny_overrides(files), **overrides})


def train_args(files: Path, out: Path, *extra: str, episodes: tuple[int, ...] = (2, 2)) -> list[str]:
    """The whole ``train`` command line of a tiny HDDPG run into ``out``."""
    return ["train", "--agent", "hddpg", *tiny_schedule(files, episodes), "--out", str(out), "--no-progress", *extra]


def refused(capsys, argv: list[str], message: str) -> str:
    """``python -m mav_nav``'s ``main(argv)`` exits with status 2 after one line on stderr,
    ``python -m mav_nav: error: ...``, in which ``message`` (a regex) is found; returns the line."""
    import re

    import pytest

    from mav_nav.experiment.cli import main

    capsys.readouterr()
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.startswith("python -m mav_nav: error: ") and err.count("\n") == 1, err
    assert re.search(message, err), err
    return err


# A value of another JSON type than a field's, by the type of the task preset's value.
WRONG_TYPED = {bool: 1, int: 1.5, float: "x", str: [1], list: 5, type(None): 5}

# ``--set`` assignments of a value of the wrong type, each with (a regex of) the one line that
# must refuse it: the tests and the fault suite (benchmarks/fault_injection.py) probe the same.
SET_PROBES: list[tuple[str, str]] = [
    ("config.batch_size=x", 'config.batch_size must be an int, got "x"'),
    ("config.actor_hidden=5", "config.actor_hidden must be a list of ints, got 5"),
    ("config.seed=1.5", r"config.seed must be an int or null, got 1.5"),
    ("config.twin_critics=1", "config.twin_critics must be true or false, got 1"),
    ("task.history=5", "task.history must be a list of ints, got 5"),
    ("task.sensor=[1]", r"task.sensor must be a string, got \[1\]"),
    ("num_envs=true", "num_envs must be an int, got true"),
    ("num_envs=1e9", r"num_envs must be an int, got 1000000000.0"),
    ('curriculum=[{"world": "train-1", "episodes": "x"}]', r'curriculum\[0\].episodes must be an int, got "x"'),
    ('task.proximity_penalty={"weight": 1, "bnd": 2}', r"task.proximity_penalty has no field 'bnd'"),
    ('task.proximity_penalty={"band": 2}', r"task.proximity_penalty.weight is missing"),
]
