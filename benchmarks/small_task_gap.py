"""Why a spiking actor trails DDPG on a small task: the MAV studies' measurements on a trained HDDPG.

    python -m benchmarks.small_task_gap CHECKPOINT [CHECKPOINT ...] [--env Pendulum-v1] [--draws 32]

For each HDDPG checkpoint, over the states of 10 evaluation episodes (seeds 10 000 … 10 009):

- **return**: the evaluation as every benchmark flies it (one encoder draw per step);
- **return, mean of K draws**: the same episodes flown by the mean action over ``--draws``
  encoder draws per step, an estimate of the policy without the Bernoulli encoder's noise (eq. 3;
  a deterministic encoder's draws are all alike);
- **action std over draws**: how much one observation's action varies from draw to draw, in
  units of the action range's half-width;
- **dead / saturated outputs**: output neurons that never fire / fire at every step on every
  visited state;
- **action levels used**: distinct actions seen, out of the (population · T + 1)² that eq. 6 and
  the Box map can give per dimension (T = 5, one neuron per polarity: 6 per sign).

A DDPG checkpoint gets its return alone (its actor is deterministic). Results are printed as a
table and, with ``--out``, written as JSON.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Callable

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents import DDPG, HDDPG
from spikerl.agents.checkpoint import atomic_write_json, read_checkpoint
from spikerl.coding import rate_decode

EPISODES, SEED = 10, 10_000


def fly(env: gym.Env, act: Callable[[np.ndarray], np.ndarray]) -> tuple[float, np.ndarray]:
    """The mean return of the evaluation episodes flown by ``act``, and every observation acted on."""
    returns, seen = [], []
    for k in range(EPISODES):
        obs, _ = env.reset(seed=SEED + k)
        total, done = 0.0, False
        while not done:
            seen.append(obs)
            obs, reward, terminated, truncated, _ = env.step(act(obs))
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    return float(np.mean(returns)), np.asarray(seen)


def draws_of(agent: HDDPG, observations: np.ndarray, draws: int, generator: torch.Generator) -> torch.Tensor:
    """``[draws, B, channels]`` output rates of the actor for ``draws`` encoder draws of each observation."""
    states = agent._states(observations)
    with torch.no_grad():
        return torch.stack([rate_decode(agent.actor.net(agent.actor.encode(states, generator))) for _ in range(draws)])


def measure(path: Path, env_id: str, draws: int) -> dict:
    record, _ = read_checkpoint(path)
    cls = {"HDDPG": HDDPG, "DDPG": DDPG}[record["agent_class"]]
    agent = cls.load(path)
    env = gym.make(env_id)
    generator = torch.Generator().manual_seed(SEED)
    single, observations = fly(env, lambda obs: agent.predict(obs, generator=generator)[0])
    row = {"checkpoint": str(path), "agent": cls.__name__, "steps": agent.num_timesteps, "return": single}
    if not agent.spiking:
        return row
    half = torch.as_tensor((agent.action_space.high - agent.action_space.low) / 2, dtype=torch.float32)
    mean_policy = lambda obs: agent.action_map(draws_of(agent, obs[None], draws, generator).mean(0)).numpy()[0].astype(
        agent.action_space.dtype)
    row["return_mean_of_draws"], _ = fly(env, mean_policy)
    rates = draws_of(agent, observations, draws, generator)  # [K, B, C]
    actions = torch.stack([agent.action_map(r) for r in rates])  # [K, B, D]
    row["action_std_over_draws"] = float((actions.std(0) / half).mean())
    row["dead_outputs"] = int((rates.amax((0, 1)) == 0).sum())
    row["saturated_outputs"] = int((rates.amin((0, 1)) == 1).sum())
    row["outputs"] = int(rates.shape[-1])
    row["action_levels_used"] = int(torch.unique(actions[0].flatten()).numel())
    per_polarity = agent.action_map.population * agent.config.time_steps + 1
    row["action_levels_possible"] = per_polarity * per_polarity
    return row


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--draws", type=int, default=32)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    rows = [measure(path, args.env, args.draws) for path in args.checkpoints]
    columns = ["agent", "steps", "return", "return_mean_of_draws", "action_std_over_draws", "dead_outputs",
               "saturated_outputs", "outputs", "action_levels_used", "action_levels_possible"]
    print("| checkpoint | " + " | ".join(columns) + " |")
    print("|---" * (len(columns) + 1) + "|")
    for row in rows:
        cells = [f"{row[c]:.3f}" if isinstance(row.get(c), float) else str(row.get(c, "–")) for c in columns]
        print(f"| {Path(row['checkpoint']).name} | " + " | ".join(cells) + " |")
    if args.out:
        atomic_write_json({"env": args.env, "draws": args.draws, "episodes": EPISODES, "rows": rows}, args.out)


if __name__ == "__main__":
    main()
