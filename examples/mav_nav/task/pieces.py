"""What the task adds to the core env, as gymnasium wrappers, and :func:`make_env`, which composes them.

:class:`~mav_nav.task.env.MAVNavEnv` is the paper's env: eq. 2's memoryless state. Each departure
from it that a run may choose is one wrapper here, and a run's task settings name which
(:meth:`~mav_nav.task.task_settings.TaskSettings.env_kwargs`):

- :class:`ObservationHistory`: the observations of k₁, k₂, … steps before, after the current one;
- :class:`RememberedObstacles`: per 45° body-frame sector, the nearest obstacle the episode's depth
  images showed (:mod:`mav_nav.task.obstacle_memory`), appended last;
- :class:`CriticSurroundings`: the obstacles all round the MAV in ``info["critic_observation"]``, for
  an asymmetric critic (:mod:`mav_nav.task.surroundings`); the observation is unchanged.

They read what the core env saw at its latest observation (``MAVNavEnv.latest``), so each is
a few lines and any subset composes; :func:`make_env` stacks them in the order above.
"""

from __future__ import annotations

from collections import deque
from typing import Any, Sequence

import gymnasium as gym
import numpy as np
from spikerl.agents import CRITIC_OBSERVATION_KEY
from spikerl.validation import check_int

from mav_nav.sim.camera import CameraConfig
from mav_nav.task.env import DEFAULT_MAX_STEPS, MAVNavEnv
from mav_nav.task.observation import observation_size
from mav_nav.task.obstacle_memory import ObstacleMemory
from mav_nav.task.surroundings import SECTORS, surroundings, surroundings_space


def check_history(history: Sequence[int], max_steps: int | None = None) -> tuple[int, ...]:
    """``history`` as a tuple, or a ValueError unless it is a sequence of strictly increasing
    integers ≥ 1, where ``max_steps`` (the episode's step limit) is given none longer than it or
    than the task's :data:`~mav_nav.task.env.DEFAULT_MAX_STEPS`, whichever is longer."""
    if not (isinstance(history, Sequence) and not isinstance(history, (str, bytes))
            or isinstance(history, np.ndarray) and history.ndim == 1):
        raise ValueError(f"history must be a sequence of ints, strictly increasing step offsets >= 1 such as "
                         f"(10, 20, 40) or () for none, got {type(history).__name__} {history!r}")
    offsets = tuple(history)
    if any(isinstance(k, bool) or not isinstance(k, (int, np.integer)) or k < 1 for k in offsets) \
            or list(offsets) != sorted(set(offsets)):
        raise ValueError(f"history must be strictly increasing step offsets >= 1, e.g. (10, 20, 40), got {list(offsets)}")
    if max_steps is not None and offsets:
        # The observation k steps back exists only from step k on, and an episode observes steps
        # 0 … max_steps: a longer lag only ever repeats the episode's first observation. A policy
        # trained on the task's 1200-step episodes is still flown in shorter ones (a quick
        # evaluation, a test), so its lags up to 1200 stay allowed there.
        bound = max(check_int("max_steps", max_steps), DEFAULT_MAX_STEPS)
        if offsets[-1] > bound:
            raise ValueError(f"history offsets must be at most {bound} steps, the longer of the episode's step limit "
                             f"max_steps={max_steps} and the task's {DEFAULT_MAX_STEPS} (a longer lag only ever repeats "
                             f"the episode's first observation), got {list(offsets)}")
    return tuple(int(k) for k in offsets)


def _widened(space: gym.spaces.Box, channels: int) -> gym.spaces.Box:
    return gym.spaces.Box(0.0, 1.0, (channels,), dtype=space.dtype)


class ObservationHistory(gym.ObservationWrapper):
    """The observation followed by the observations of ``history`` steps before (the episode's
    first observation stands in for the steps before it began).

    Not in the paper, whose state is memoryless: the forward camera sees 58°, and a pillar beside
    the MAV is out of view while still within collision distance.
    """

    def __init__(self, env: gym.Env, history: Sequence[int]):
        super().__init__(env)
        self.history = check_history(history, getattr(env.unwrapped, "max_steps", None))
        if not self.history:
            raise ValueError("history must hold at least one step offset; leave the wrapper out for none")
        self._past: deque[np.ndarray] = deque(maxlen=max(self.history))
        self.observation_space = _widened(env.observation_space, env.observation_space.shape[0] * (1 + len(self.history)))

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        """Forget the last episode's observations, then reset."""
        self._past.clear()
        return super().reset(**kwargs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """``[current, k₁ steps before, k₂ steps before, …]``."""
        if not self._past:
            self._past.extend([observation] * self._past.maxlen)
        stacked = np.concatenate([observation, *(self._past[-k] for k in self.history)])
        self._past.append(observation)
        return stacked


class RememberedObstacles(gym.ObservationWrapper):
    """The observation followed by :class:`~mav_nav.task.obstacle_memory.ObstacleMemory`'s 8 sectors:
    how near the nearest obstacle point any of the episode's depth images showed is, per 45°
    body-frame sector (eq. 2's d_min/d, 0 where none is within 3 m). Not in the paper."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        core = env.unwrapped
        self.memory = ObstacleMemory(core.world, core.camera)
        self.observation_space = _widened(env.observation_space, env.observation_space.shape[0] + SECTORS)

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        """Forget the last episode's obstacles, then reset."""
        self.memory.clear()
        return super().reset(**kwargs)

    def observation(self, observation: np.ndarray) -> np.ndarray:
        """Remember what the latest depth image shows, then append the sectors."""
        seen = self.env.unwrapped.latest
        self.memory.see(seen.depth, seen.position, seen.rotation)
        return np.concatenate([observation, self.memory.sectors_seen(seen.position, seen.yaw)])


class CriticSurroundings(gym.Wrapper):
    """Puts :func:`~mav_nav.task.surroundings.surroundings` (the obstacles all round the MAV) in
    ``info["critic_observation"]`` at every reset and step, for an agent with an asymmetric critic
    (its space: :attr:`critic_observation_space`); the actor's observation is unchanged."""

    def __init__(self, env: gym.Env):
        super().__init__(env)
        self.critic_observation_space = surroundings_space()

    def _with_surroundings(self, info: dict) -> dict:
        seen = self.env.unwrapped.latest
        info[CRITIC_OBSERVATION_KEY] = surroundings(self.env.unwrapped.world, seen.position, seen.yaw)
        return info

    def reset(self, **kwargs: Any) -> tuple[np.ndarray, dict]:
        """Reset, with the surroundings in the info."""
        observation, info = self.env.reset(**kwargs)
        return observation, self._with_surroundings(info)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict]:
        """Step, with the surroundings in the info."""
        observation, reward, terminated, truncated, info = self.env.step(action)
        return observation, reward, terminated, truncated, self._with_surroundings(info)


def make_env(world: Any = "train-1", history: Sequence[int] = (), obstacle_memory: bool = False,
             critic_observation: bool = False, **core: Any) -> gym.Env:
    """A :class:`~mav_nav.task.env.MAVNavEnv` on ``world`` (``core``: its arguments) with the pieces
    asked for: ``history`` (:class:`ObservationHistory`, none for ``()``), ``obstacle_memory``
    (:class:`RememberedObstacles`) and ``critic_observation`` (:class:`CriticSurroundings`).
    Bad arguments are refused by name before any simulator connects."""
    history = check_history(history, core.get("max_steps", DEFAULT_MAX_STEPS))
    for name, value in (("obstacle_memory", obstacle_memory), ("critic_observation", critic_observation)):
        if not isinstance(value, bool):  # a truthy "no" would switch it on
            raise ValueError(f"{name} must be a bool, got {value!r}")
    env: gym.Env = MAVNavEnv(world, **core)
    if history:
        env = ObservationHistory(env, history)
    if obstacle_memory:
        env = RememberedObstacles(env)
    if critic_observation:
        env = CriticSurroundings(env)
    return env


def critic_observation_space(env: gym.Env) -> gym.spaces.Box | None:
    """The space of what ``env`` puts in ``info["critic_observation"]`` (``None`` without a
    :class:`CriticSurroundings` among its wrappers)."""
    while isinstance(env, gym.Wrapper):
        if isinstance(env, CriticSurroundings):
            return env.critic_observation_space
        env = env.env
    return None


def observation_channels(history: Sequence[int] = (), camera: CameraConfig | None = None,
                         obstacle_memory: bool = False) -> int:
    """Length of :func:`make_env`'s observation with ``history``, ``camera`` and ``obstacle_memory``
    (21 for the defaults)."""
    frames = (1 + len(check_history(history))) * observation_size((camera or CameraConfig()).patches)
    return frames + (SECTORS if obstacle_memory else 0)
