"""Does the critic overestimate? Its Q against the return its own actor then earns.

    python -m mav_nav.studies value_bias --checkpoints runs/paper/ddpg-s0/checkpoint.pt \
        runs/shipped-kinect/ddpg-s{0,1,2}/checkpoint.pt --json examples/mav_nav/studies/results/value-bias.json

A critic trained on its own bootstrapped targets and maximized by its actor drifts above the
values it estimates; TD3's clipped double-Q is made against that drift (Fujimoto et al., 2018,
measure it by setting a critic's estimate against the discounted return its policy earns). A
growing TD loss and mean Q (``training_health``) are the signs; this measures the drift itself.

For each checkpoint that keeps its critic, the actor flies ``--episodes`` episodes without
exploration noise on its run's training episodes (its reward, collision distance and step limit)
in ``--world`` (default: the run's last curriculum stage), from starts the world's sampler draws
under ``--seed``. At every step t of an episode that ended by termination (a collision, the goal,
leaving the band) the critic's Q(s_t, a_t) is set against the return that followed, G_t = Σ_k
γ^k r_{t+k} with the run's γ: eq. 10's target takes no value beyond a termination, so G_t is what
Q(s_t, a_t) estimates for this actor. An episode cut by the step limit has its return cut too;
it is left out and counted.

Columns: ``mean_q`` and ``mean_return`` over the measured steps, ``bias`` = mean(Q − G) over them
(> 0: the critic overestimates), ``bias_episode_se`` the standard error of the episodes' own
mean biases (how far episode-to-episode spread leaves ``bias`` uncertain; None below two
episodes), ``bias_at_start`` the same at each episode's first step, and for
twin critics (TD3's update) ``bias_of_min``, the bias of the smaller of the two, which its target
takes. One thread; a checkpoint without its critic, or with an asymmetric one (whose extra
inputs this does not make), is refused by name.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Optional

import numpy as np
import torch
from tqdm.auto import tqdm

from spikerl.agents import ActorCriticAgent

from mav_nav.experiment.training import checkpoint_spec, load_for_inference
from mav_nav.studies.common import holds_critic, measure_checkpoints
from mav_nav.task.pieces import make_env


def discounted_returns(rewards: np.ndarray, gamma: float) -> np.ndarray:
    """G_t = Σ_k γ^k r_{t+k} for every step t of an episode that ends after its last reward."""
    returns = np.empty(len(rewards), dtype=np.float64)
    following = 0.0
    for t in range(len(rewards) - 1, -1, -1):
        following = rewards[t] + gamma * following
        returns[t] = following
    return returns


def fly_episode(agent, env, seed: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor, np.ndarray, bool]:
    """One noise-free episode from the start ``env.reset(seed=seed)`` draws: its ``[steps, state]``
    normalized states, ``[steps, rates]`` actor rates, ``[steps]`` rewards and whether it terminated."""
    observation, _ = env.reset(seed=seed)
    states, rates, rewards = [], [], []
    while True:
        state = agent.normalizer(np.asarray(observation, dtype=np.float64)[None]).to(torch.float32)
        with torch.no_grad():
            rate = agent.actor(state, generator)
        action = agent.action_map(rate).numpy()[0].astype(env.action_space.dtype)
        observation, reward, terminated, truncated, _ = env.step(action)
        states.append(state)
        rates.append(rate)
        rewards.append(reward)
        if terminated or truncated:
            return torch.cat(states), torch.cat(rates), np.asarray(rewards, dtype=np.float64), bool(terminated)


def value_bias(checkpoint: Path, world: Optional[str], episodes: int, seed: int, progress: bool = True) -> dict:
    """The row of one checkpoint (the module docstring names its columns)."""
    if not holds_critic(checkpoint):
        raise SystemExit(f"{checkpoint} holds no critic (a policy file): there is no estimate to measure")
    spec = checkpoint_spec(checkpoint)
    agent = load_for_inference(checkpoint)
    if not isinstance(agent, ActorCriticAgent):
        raise SystemExit(f"{checkpoint} holds a {type(agent).__name__}: this measures spikerl's DDPG and HDDPG critics")
    if agent.critic_normalizer is not None:
        raise SystemExit(f"{checkpoint} has an asymmetric critic, whose extra inputs this study does not make")
    world = world or spec.curriculum[-1].world
    env = make_env(world, max_steps=spec.max_steps, **spec.task.env_kwargs())
    gamma = agent.config.gamma
    critics = [agent.critic] + ([agent.twin_critic] if agent.twin_critic is not None else [])
    q_rows, returns, cut = [], [], 0
    try:
        for episode in tqdm(range(episodes), desc=f"flying {checkpoint.parent.name}", unit="episode", disable=not progress):
            generator = torch.Generator().manual_seed(seed * 1_000_003 + episode)
            states, rates, rewards, terminated = fly_episode(agent, env, seed * 100_003 + episode, generator)
            if not terminated:
                cut += 1
                continue
            with torch.no_grad():
                q_rows.append(torch.stack([critic(states, rates) for critic in critics], dim=1).double().numpy())
            returns.append(discounted_returns(rewards, gamma))
    finally:
        env.close()
    row = {"checkpoint": str(checkpoint), "agent": type(agent).__name__, "world": world, "gamma": gamma,
           "twin_critics": len(critics) == 2, "episodes_measured": len(returns), "episodes_cut": cut}
    if not returns:
        return {**row, "steps": 0, "mean_q": None, "mean_return": None, "bias": None, "bias_episode_se": None,
                "bias_at_start": None, "bias_of_min": None}
    errors = [episode_q[:, 0] - episode_g for episode_q, episode_g in zip(q_rows, returns)]
    q, g, error = np.concatenate(q_rows), np.concatenate(returns), np.concatenate(errors)
    per_episode = np.array([e.mean() for e in errors])
    se = float(per_episode.std(ddof=1) / np.sqrt(len(per_episode))) if len(per_episode) > 1 else None
    return {**row, "steps": len(g), "mean_q": float(q[:, 0].mean()), "mean_return": float(g.mean()),
            "bias": float(error.mean()), "bias_episode_se": se,
            "bias_at_start": float(np.array([e[0] for e in errors]).mean()),
            "bias_of_min": float((q.min(1) - g).mean()) if len(critics) == 2 else None}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies value_bias --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True, help="checkpoints that keep their critic")
    parser.add_argument("--world", help="where to fly (default: each run's last curriculum stage)")
    parser.add_argument("--episodes", type=int, default=30, help="episodes per checkpoint")
    parser.add_argument("--seed", type=int, default=0, help="draws the starts and the spiking encoders")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args()
    if args.episodes < 1:
        parser.error(f"--episodes must be >= 1, got {args.episodes}")
    torch.set_num_threads(1)

    def number(value: Optional[float], width: int) -> str:
        return "–".rjust(width) if value is None else f"{value:>{width}.1f}"

    def line(row: dict) -> str:
        return (f"{row['checkpoint']:>52} {row['agent']:>6} {row['episodes_measured']:>4}/{row['episodes_cut']:<3}"
                f" {number(row['mean_q'], 7)} {number(row['mean_return'], 7)} {number(row['bias'], 7)}"
                f" {number(row['bias_episode_se'], 5)}"
                f" {number(row['bias_at_start'], 8)} {number(row['bias_of_min'], 8)}")

    measure_checkpoints(args.checkpoints, lambda c: value_bias(c, args.world, args.episodes, args.seed, not args.no_progress),
                        f"{'checkpoint':>52} {'agent':>6} {'kept/cut':>8} {'mean Q':>7} {'mean G':>7} {'bias':>7} {'± se':>5}"
                        f" {'at start':>8} {'min bias':>8}", line, args.json,
                        world=args.world, episodes=args.episodes, seed=args.seed)


if __name__ == "__main__":
    main()
