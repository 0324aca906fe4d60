"""Seeded flights of the env, step by step, against a recording: what a speed-up must leave alone.

Each flight steps :func:`~mav_nav.task.pieces.make_env` with seeded random actions through several
episodes (resets drawn from the env's own generator, take-off included) and records, per step, the
exact bytes of the observation, the reward, the end flags and the info's numbers. The recording
(tests/data/env-flights.json) was made by the code before the env was profiled for speed (0c20cd3);
a change to the flight itself (physics, controller, camera, reward) changes it too: then rewrite it
with ``python tests/test_mav_env_recorded.py``.
"""

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest

from mav_nav.sim.camera import sensor_camera
from mav_nav.task.pieces import make_env

RECORDED = Path(__file__).parent / "data" / "env-flights.json"
# (name, world, make_env arguments, steps): the plain env, the shipped configuration on both
# sensors and the controller at every physics step; eval-2 for its size and its 21 pillars
FLIGHTS = [
    ("plain train-4", "train-4", {}, 400),
    ("plain eval-2", "eval-2", {}, 300),
    ("controller 240 Hz train-4", "train-4", {"rates": {"controller_hz": 240}}, 150),
    ("shipped all-pixels eval-1", "eval-1", {"history": (10, 20, 40), "obstacle_memory": True, "sensor": "all-pixels"}, 400),
    ("shipped kinect eval-2", "eval-2", {"history": (10, 20, 40), "obstacle_memory": True, "sensor": "kinect"}, 300),
    ("critic surroundings train-3", "train-3", {"critic_observation": True}, 150),
]
INFO_NUMBERS = ("position", "yaw", "velocity", "yaw_rate", "goal", "distance_to_goal", "path_length", "mean_speed",
                "steps", "state")


def _digest(*arrays) -> str:
    h = hashlib.sha256()
    for a in arrays:
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _info_digest(info: dict) -> str:
    parts = [np.asarray(info[key], dtype=np.float64) for key in INFO_NUMBERS]
    parts += [np.asarray([info["is_success"], info["collision"], info["out_of_bounds"]], dtype=bool)]
    if "critic_observation" in info:
        parts.append(np.asarray(info["critic_observation"]))
    return _digest(*parts)


def fly(world: str, kwargs: dict, steps: int, seed: int = 0) -> list[list]:
    """Per step (the reset's first): [observation digest, reward hex, terminated, truncated, info digest]."""
    from mav_nav.sim.vehicle import Rates

    kwargs = dict(kwargs)
    if "sensor" in kwargs:
        kwargs["camera"] = sensor_camera(kwargs.pop("sensor"))
    if "rates" in kwargs:
        kwargs["rates"] = Rates(**kwargs["rates"])
    env = make_env(world, max_steps=120, **kwargs)
    try:
        env.action_space.seed(seed)
        obs, info = env.reset(seed=seed)
        rows = [[_digest(obs), None, False, False, _info_digest(info)]]
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
            rows.append([_digest(obs), float(reward).hex(), bool(terminated), bool(truncated), _info_digest(info)])
            if terminated or truncated:
                obs, info = env.reset()
                rows.append([_digest(obs), None, False, False, _info_digest(info)])
        return rows
    finally:
        env.close()


@pytest.mark.parametrize("name, world, kwargs, steps", FLIGHTS, ids=[f[0] for f in FLIGHTS])
def test_a_seeded_flight_is_the_recorded_one_bit_for_bit(name, world, kwargs, steps):
    recorded = json.loads(RECORDED.read_text())[name]
    flown = fly(world, kwargs, steps)
    assert sum(row[1] is None for row in recorded) > 2  # several episodes, resets included
    assert len(flown) == len(recorded)
    for step, (row, before) in enumerate(zip(flown, recorded)):
        assert row == before, f"{name}: row {step}"


def dump(flights: dict[str, list[list]]) -> str:
    """The recording as JSON with one step a line."""
    return "{\n" + ",\n".join(f"{json.dumps(name)}: [\n" + ",\n".join(json.dumps(row) for row in rows) + "\n]"
                               for name, rows in flights.items()) + "\n}\n"


if __name__ == "__main__":
    RECORDED.write_text(dump({name: fly(world, kwargs, steps) for name, world, kwargs, steps in FLIGHTS}))
