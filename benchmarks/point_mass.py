"""A 2-D point mass that must reach a goal: the new-user trial's custom task, as a benchmark env.

Observation ``Box(-1, 1, (6,))``: position (x, y), velocity (vx, vy), goal (gx, gy). Action
``Box(-1, 1, (2,))``: an acceleration. Each step lasts 0.1 s; the velocity is kept within ±1
and the position within the unit square (a wall stops the motion across it). The start and
the goal are drawn uniformly in [-0.9, 0.9]². The reward is minus the distance to the goal; an
episode ends with success (``info["is_success"]``, and a bonus of 10) when the mass is within
0.1 of the goal, or is truncated after 100 steps.
"""

from __future__ import annotations

from typing import Any, Optional

import gymnasium as gym
import numpy as np

DT = 0.1
GOAL_RADIUS = 0.1
SUCCESS_BONUS = 10.0
MAX_STEPS = 100
ENV_ID = "PointMass-v0"


class PointMass(gym.Env):
    """See the module docstring."""

    metadata = {"render_modes": []}
    observation_space = gym.spaces.Box(-1.0, 1.0, (6,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)

    def reset(self, *, seed: Optional[int] = None, options: Optional[dict] = None) -> tuple[np.ndarray, dict]:
        super().reset(seed=seed)
        self.position = self.np_random.uniform(-0.9, 0.9, 2)
        self.velocity = np.zeros(2)
        self.goal = self.np_random.uniform(-0.9, 0.9, 2)
        self.steps = 0
        return self._observation(), {}

    def _observation(self) -> np.ndarray:
        return np.concatenate((self.position, self.velocity, self.goal)).astype(np.float32)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        acceleration = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self.velocity = np.clip(self.velocity + DT * acceleration, -1.0, 1.0)
        moved = self.position + DT * self.velocity
        self.position = np.clip(moved, -1.0, 1.0)
        self.velocity[moved != self.position] = 0.0  # the wall stops the motion across it
        self.steps += 1
        distance = float(np.linalg.norm(self.position - self.goal))
        success = distance < GOAL_RADIUS
        reward = -distance + (SUCCESS_BONUS if success else 0.0)
        return self._observation(), reward, success, self.steps >= MAX_STEPS and not success, {"is_success": success}


def make() -> gym.Env:
    """A PointMass with gymnasium's checks, as ``gym.make`` gives a registered env."""
    if ENV_ID not in gym.registry:
        gym.register(ENV_ID, entry_point=PointMass)
    return gym.make(ENV_ID)
