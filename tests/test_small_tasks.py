"""The small-task benchmark's point-mass env and its named variants (benchmarks/small_tasks.py)."""

from __future__ import annotations

import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from benchmarks import point_mass
from benchmarks.small_tasks import VARIANTS, variant_config


def steer(observation: np.ndarray) -> np.ndarray:
    """A hand-tuned PD controller towards the goal."""
    position, velocity, goal = observation[:2], observation[2:4], observation[4:]
    return np.clip(3.0 * (goal - position) - 2.0 * velocity, -1.0, 1.0)


def fly(env, policy, seed: int) -> tuple[float, int, bool]:
    observation, _ = env.reset(seed=seed)
    total, steps, done, info = 0.0, 0, False, {}
    while not done:
        observation, reward, terminated, truncated, info = env.step(policy(observation))
        total, steps, done = total + reward, steps + 1, terminated or truncated
    return total, steps, info["is_success"]


def test_the_point_mass_is_a_valid_gymnasium_env():
    check_env(point_mass.PointMass(), skip_render_check=True)


@pytest.mark.parametrize("seed", range(8))
def test_steering_to_the_goal_succeeds_and_standing_still_does_not(seed):
    env = point_mass.make()
    total, steps, success = fly(env, steer, seed)
    assert success and steps < point_mass.MAX_STEPS
    observation, _ = env.reset(seed=seed)
    far = np.linalg.norm(observation[:2] - observation[4:]) >= point_mass.GOAL_RADIUS
    still, steps, success = fly(env, lambda _: np.zeros(2, np.float32), seed)
    assert success == (not far) and (steps == point_mass.MAX_STEPS or not far)
    assert total > still  # reaching the goal earns more than waiting beside it


def test_a_wall_stops_the_motion_across_it():
    env = point_mass.PointMass()
    env.reset(seed=0)
    env.position, env.velocity, env.goal = np.array([0.99, 0.0]), np.array([1.0, 0.5]), np.array([-0.5, -0.5])
    observation, *_ = env.step(np.array([1.0, 0.0]))
    assert observation[0] == 1.0 and observation[2] == 0.0 and observation[3] == pytest.approx(0.5)


def test_a_variant_changes_the_spiking_agent_only():
    assert variant_config("hddpg", "bernoulli-encoder", 1).encoder == "bernoulli"
    assert variant_config("hddpg", "preset", 1).encoder == "regular"
    assert variant_config("ddpg", "bernoulli-encoder", 1) == variant_config("ddpg", "preset", 1)
    assert set(VARIANTS) >= {"preset", "bernoulli-encoder"}
