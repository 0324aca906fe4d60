"""Small gymnasium envs shared by the agents' and the SB3 integration's tests."""

from __future__ import annotations

import gymnasium as gym
import numpy as np


class FarOffEnv(gym.Env):
    """Unbounded observations around 100 ± 30 that no Box bound describes; 10 steps an episode."""

    observation_space = gym.spaces.Box(-np.inf, np.inf, (3,), np.float32)
    action_space = gym.spaces.Box(-1.0, 1.0, (1,), np.float32)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return self.np_random.normal(100.0, 30.0, 3).astype(np.float32), {}

    def step(self, action):
        self.t += 1
        return self.np_random.normal(100.0, 30.0, 3).astype(np.float32), -float(action[0]) ** 2, False, self.t >= 10, {}
