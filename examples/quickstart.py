"""Quickstart: train a spiking actor (HDDPG, STBP backend, T = 5) on gymnasium's Pendulum-v1.

    python examples/quickstart.py                 # 10 000 steps: -126 in 4.7 CPU minutes (README)
    python examples/quickstart.py --steps 2000    # shorter

Prints the mean return of 5 deterministic evaluation episodes before and after training, a
summary every 1 000 steps, and saves the agent to ``runs/quickstart/hddpg.pt``. Hyperparameters:
``AgentConfig.preset("small-task", "hddpg")``. Small networks run fastest on one torch thread
(``--threads``): the work per matrix product is too small to share.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import torch

from spikerl.agents import HDDPG, AgentConfig, mean_return


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=10_000, help="environment steps to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--out", type=Path, default=Path("runs/quickstart"))
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    env = gym.make("Pendulum-v1")
    agent = HDDPG(env.observation_space, env.action_space, AgentConfig.preset("small-task", "hddpg", seed=args.seed))
    print(f"spiking actor {list(agent.actor.net.sizes)}, backend {agent.config.backend}, T = {agent.config.time_steps}")
    evaluation = gym.make("Pendulum-v1")
    print(f"mean return before training: {mean_return(agent, evaluation, episodes=5):8.1f}")
    started = time.perf_counter()
    agent.learn(env, args.steps, log_path=args.out / "metrics.jsonl", verbose=1)
    minutes = (time.perf_counter() - started) / 60
    print(f"mean return after {args.steps} steps ({minutes:.1f} min): {mean_return(agent, evaluation, episodes=5):8.1f}"
          "   (random policy: about -1200; solved: above -200)")
    print(f"saved {agent.save(args.out / 'hddpg.pt')}")


if __name__ == "__main__":
    main()
