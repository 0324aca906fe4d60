"""Deterministic evaluation of an agent on a gymnasium env."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents.agent import ActorCriticAgent
from spikerl.validation import check_int


@dataclass(frozen=True)
class EpisodeResults:
    """What :func:`run_episodes` measured, one entry per episode.

    ``successes`` holds the last step's ``info["is_success"]`` (gymnasium's convention for
    goal-reaching tasks, which Stable-Baselines3 reads too), or ``None`` where the env reports none.
    """

    returns: list[float]
    lengths: list[int]
    successes: list[Optional[bool]]

    @property
    def mean_return(self) -> float:
        """The mean episode return."""
        return float(np.mean(self.returns))

    @property
    def std_return(self) -> float:
        """The population standard deviation of the episode returns."""
        return float(np.std(self.returns))

    @property
    def success_rate(self) -> Optional[float]:
        """The fraction of episodes that reported success, over those that reported at all;
        ``None`` if none did."""
        reported = [ok for ok in self.successes if ok is not None]
        return float(np.mean(reported)) if reported else None


def run_episodes(agent: ActorCriticAgent, env: gym.Env, episodes: int = 10, seed: int = 10_000,
                 observe: Optional[Callable[[np.ndarray], None]] = None) -> EpisodeResults:
    """Fly ``episodes`` deterministic episodes (no exploration noise) and report each.

    Episode k resets ``env`` with seed ``seed + k``; a spiking actor's encoder draws from one
    generator seeded with ``seed``, so the same agent gets the same results on every call, and
    the agent's own random streams are left untouched (evaluating during training changes nothing).
    ``observe(observation)`` is called with every observation the agent acts on.
    """
    check_int("episodes", episodes)
    check_int("seed", seed, minimum=0)
    if not isinstance(env, gym.Env):
        raise TypeError(f"env must be a gymnasium Env (for example gymnasium.make({env!r}) for a registered id), "
                        f"got {type(env).__name__} {env!r}")
    generator = torch.Generator().manual_seed(seed)
    returns, lengths, successes = [], [], []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, length, done, info = 0.0, 0, False, {}
        while not done:
            if observe is not None:
                observe(obs)
            action, _ = agent.predict(obs, deterministic=True, generator=generator)
            obs, reward, terminated, truncated, info = env.step(action)
            total += float(reward)
            length += 1
            done = terminated or truncated
        returns.append(total)
        lengths.append(length)
        successes.append(bool(info["is_success"]) if "is_success" in info else None)
    return EpisodeResults(returns, lengths, successes)


def evaluate_episodes(agent: ActorCriticAgent, env: gym.Env, episodes: int = 10, seed: int = 10_000) -> list[float]:
    """Returns of ``episodes`` deterministic episodes: :func:`run_episodes`' ``returns``."""
    return run_episodes(agent, env, episodes, seed).returns


def mean_return(agent: ActorCriticAgent, env: gym.Env, episodes: int = 10, seed: int = 10_000) -> float:
    """The mean of :func:`evaluate_episodes`."""
    return run_episodes(agent, env, episodes, seed).mean_return
