"""Deterministic evaluation of an agent on a gymnasium env."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents.agent import ActorCriticAgent
from spikerl.validation import check_int


def evaluate_episodes(agent: ActorCriticAgent, env: gym.Env, episodes: int = 10, seed: int = 10_000) -> list[float]:
    """Returns of ``episodes`` deterministic episodes (no exploration noise).

    Episode k resets ``env`` with seed ``seed + k``; a spiking actor's encoder draws from one
    generator seeded with ``seed``, so the same agent gets the same returns on every call.
    """
    check_int("episodes", episodes)
    generator = torch.Generator().manual_seed(seed)
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=True, generator=generator)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return returns


def mean_return(agent: ActorCriticAgent, env: gym.Env, episodes: int = 10, seed: int = 10_000) -> float:
    """The mean of :func:`evaluate_episodes`."""
    return float(np.mean(evaluate_episodes(agent, env, episodes, seed)))
