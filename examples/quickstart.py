"""Quickstart: train a spiking actor (HDDPG, STBP backend, T = 5) on gymnasium's Pendulum-v1.

    python examples/quickstart.py                 # about 2 minutes on 2 CPU cores
    python examples/quickstart.py --steps 2000    # shorter

Prints the mean return of 5 deterministic evaluation episodes before and after training and
saves the agent to ``runs/quickstart/hddpg.pt``. Hyperparameters: benchmarks/configs/pendulum.json.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import gymnasium as gym
from spikerl.agents import HDDPG, AgentConfig, mean_return

ROOT = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--steps", type=int, default=5000, help="environment steps to train")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/quickstart"))
    args = parser.parse_args()
    env = gym.make("Pendulum-v1")
    config = AgentConfig.from_json(ROOT / "benchmarks" / "configs" / "pendulum.json", "hddpg").replace(seed=args.seed)
    agent = HDDPG(env.observation_space, env.action_space, config)
    print(f"spiking actor {list(agent.actor.net.sizes)}, backend {config.backend}, T = {config.time_steps}")
    evaluation = gym.make("Pendulum-v1")
    print(f"mean return before training: {mean_return(agent, evaluation, episodes=5):8.1f}")
    agent.learn(env, args.steps, log_path=args.out / "metrics.jsonl")
    print(f"mean return after {args.steps} steps: {mean_return(agent, evaluation, episodes=5):8.1f}"
          "   (random policy: about -1200; solved: above -200)")
    print(f"saved {agent.save(args.out / 'hddpg.pt')}")


if __name__ == "__main__":
    main()
