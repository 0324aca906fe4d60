"""Seeded flights of the env, step by step, against a recording: what a speed-up must leave alone.

Each flight steps :func:`~mav_nav.task.pieces.make_env` with seeded random actions through several
episodes (resets drawn from the env's own generator, take-off included) and records, per step, a
summary of the observation and of the info's numbers (their count, sum and a fixed weighted sum:
any element that moves moves them), the reward and the end flags. The flights were first recorded
as exact bytes by the code before the env was profiled for speed (0c20cd3); the summaries were
taken from the code that still flew those bytes. Floats are compared to 1e-6 relative: the
recording was made on one CPU, and another's vector kernels may round the last bits otherwise,
where a change to the flight itself (physics, controller, camera, reward) moves them by far more;
counts, flags and the end of every episode are compared exactly. A change to the flight rewrites
it with ``python tests/test_mav_env_recorded.py``.
"""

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


def _summary(*arrays) -> list[float]:
    """[count, sum, sum weighted by sin(1), sin(2), ...] of the arrays' elements."""
    values = np.concatenate([np.asarray(a, dtype=np.float64).ravel() for a in arrays])
    return [len(values), float(values.sum()), float(values @ np.sin(np.arange(1, len(values) + 1)))]


def _info_summary(info: dict) -> list:
    parts = [info[key] for key in INFO_NUMBERS] + ([info["critic_observation"]] if "critic_observation" in info else [])
    return [*_summary(*parts), bool(info["is_success"]), bool(info["collision"]), bool(info["out_of_bounds"])]


def fly(world: str, kwargs: dict, steps: int, seed: int = 0) -> list[list]:
    """Per step (the reset's first): [observation summary, reward, terminated, truncated, info summary]."""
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
        rows = [[_summary(obs), None, False, False, _info_summary(info)]]
        for _ in range(steps):
            obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
            assert obs.dtype == np.float32 and obs.shape == env.observation_space.shape
            rows.append([_summary(obs), float(reward), bool(terminated), bool(truncated), _info_summary(info)])
            if terminated or truncated:
                obs, info = env.reset()
                rows.append([_summary(obs), None, False, False, _info_summary(info)])
        return rows
    finally:
        env.close()


def row_problems(row: list, recorded: list) -> list[str]:
    """Where a flown step differs from its recording: a float by more than 1e-6 relative (1e-7
    absolute), anything else at all."""
    flat = lambda r: [*r[0], r[1], r[2], r[3], *r[4]]
    problems = []
    for index, (value, before) in enumerate(zip(flat(row), flat(recorded))):
        if isinstance(before, float) and not isinstance(before, bool) and isinstance(value, float):
            if not np.isclose(value, before, rtol=1e-6, atol=1e-7):
                problems.append(f"entry {index}: {value!r} against {before!r}")
        elif value != before or type(value) is not type(before):
            problems.append(f"entry {index}: {value!r} against {before!r}")
    if len(flat(row)) != len(flat(recorded)):
        problems.append(f"{len(flat(row))} entries against {len(flat(recorded))}")
    return problems


@pytest.mark.parametrize("name, world, kwargs, steps", FLIGHTS, ids=[f[0] for f in FLIGHTS])
def test_a_seeded_flight_is_the_recorded_one(name, world, kwargs, steps):
    recorded = json.loads(RECORDED.read_text())[name]
    flown = fly(world, kwargs, steps)
    assert sum(row[1] is None for row in recorded) > 2  # several episodes, resets included
    assert len(flown) == len(recorded)
    for step, (row, before) in enumerate(zip(flown, recorded)):
        assert not row_problems(row, before), f"{name}: row {step}: {row_problems(row, before)}"


def test_the_comparison_passes_float_rounding_and_fails_a_changed_flight():
    row = [[21, 10.5, -3.25], -0.125, False, False, [40, 12.0, 1.5, False, False, False]]
    rounded = [[21, 10.5 * (1 + 1e-9), -3.25], -0.125 * (1 - 1e-9), False, False, [40, 12.0, 1.5, False, False, False]]
    assert not row_problems(rounded, row)
    moved = [[21, 10.5 * (1 + 1e-4), -3.25], -0.125, False, False, [40, 12.0, 1.5, False, False, False]]
    ended = [[21, 10.5, -3.25], -0.125, True, False, [40, 12.0, 1.5, False, True, False]]
    assert row_problems(moved, row) and row_problems(ended, row)


def dump(flights: dict[str, list[list]]) -> str:
    """The recording as JSON with one step a line."""
    return "{\n" + ",\n".join(f"{json.dumps(name)}: [\n" + ",\n".join(json.dumps(row) for row in rows) + "\n]"
                               for name, rows in flights.items()) + "\n}\n"


if __name__ == "__main__":
    RECORDED.write_text(dump({name: fly(world, kwargs, steps) for name, world, kwargs, steps in FLIGHTS}))
