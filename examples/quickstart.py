"""Quickstart: train a spiking actor (HDDPG, STBP backend, T = 5) on gymnasium's Pendulum-v1.

    python examples/quickstart.py                 # about 5 minutes on 2 CPU cores
    python examples/quickstart.py --steps 2000    # shorter

Prints the mean return of 5 deterministic evaluation episodes before and after training and
saves the agent to ``runs/quickstart/hddpg.pt``. Hyperparameters: benchmarks/configs/pendulum.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents import HDDPG, AgentConfig

ROOT = Path(__file__).resolve().parents[1]


def evaluate(agent: HDDPG, episodes: int = 5, seed: int = 10_000) -> float:
    """Mean return of deterministic episodes on fixed seeds with a fixed encoder generator."""
    env = gym.make("Pendulum-v1")
    generator = torch.Generator().manual_seed(seed)
    returns = []
    for k in range(episodes):
        obs, _ = env.reset(seed=seed + k)
        total, done = 0.0, False
        while not done:
            action, _ = agent.predict(obs, deterministic=True, generator=generator)
            obs, reward, terminated, truncated, _ = env.step(action)
            total, done = total + float(reward), terminated or truncated
        returns.append(total)
    return float(np.mean(returns))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=6000, help="environment steps to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/quickstart"))
    args = parser.parse_args()
    env = gym.make("Pendulum-v1")
    config = AgentConfig.from_json(ROOT / "benchmarks" / "configs" / "pendulum.json", "hddpg").replace(seed=args.seed)
    agent = HDDPG(env.observation_space, env.action_space, config)
    print(f"spiking actor {list(agent.actor.net.sizes)}, backend {config.backend}, T = {config.time_steps}")
    print(f"mean return before training: {evaluate(agent):8.1f}")
    agent.learn(env, args.steps, log_path=args.out / "metrics.jsonl")
    print(f"mean return after {args.steps} steps: {evaluate(agent):8.1f}   (random policy: about -1200; solved: above -200)")
    print(f"saved {agent.save(args.out / 'hddpg.pt')}")


if __name__ == "__main__":
    main()
