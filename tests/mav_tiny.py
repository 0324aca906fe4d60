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
