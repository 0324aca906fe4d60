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


def tiny_schedule(files: Path) -> list[str]:
    """``train`` arguments for two 2-episode stages on the tiny world with 2 envs and tiny nets."""
    return ["--worlds", str(files / "tiny.json"), str(files / "tiny.json"), "--episodes", "2", "2", "--envs", "2",
            "--max-steps", "25", "--config", str(files / "tiny-config.json")]


def train_args(files: Path, out: Path, *extra: str) -> list[str]:
    """The whole ``train`` command line of a tiny HDDPG run into ``out``."""
    return ["train", "--agent", "hddpg", *tiny_schedule(files), "--out", str(out), "--no-progress", *extra]
