"""Pendulum-v1: Stable-Baselines3's TD3 with spikerl's spiking policy against spikerl's own HDDPG with TD3's update.

    python -m benchmarks.sb3_pendulum --json benchmarks/results/sb3-pendulum.json   # 3 seeds × 30 000 steps
    python -m benchmarks.sb3_pendulum --seeds 0 --steps 2000                         # a smoke run

Both learners train the same spiking actor, ``AgentConfig.preset("small-task", "hddpg")``
(10 Gaussian receptive fields per observation dimension, 256-256 TS-LIF hidden layers, 5 rate
channels per torque polarity, T = 5, stbp), against twin 256-256 critics with the same learning
rates, γ, τ, batch, buffer and random warm-up, and TD3's update: clipped double-Q, target policy
smoothing, actor and target updates on every 2nd critic update. HDDPG is
``AgentConfig(twin_critics=True, target_noise_std=…, target_noise_clip=…, policy_delay=2)``;
SB3 is ``TD3(SpikingTD3Policy, …, policy_delay=2)``. What differs is what each library owns:

- SB3's critic reads the raw observation and the [-1, 1] action; HDDPG's reads the actor's
  normalized state channels and its rates (eq. 9).
- HDDPG adds N(0, σ²) to every rate channel and clips to [0, 1] (eq. 8, and the same in rate
  units for target smoothing); SB3 adds its noise to the [-1, 1] action. With P channels per
  polarity, action = mean(r⁺) − mean(r⁻), so per-channel noise σ gives the action noise
  σ·sqrt(2/P) (before clipping); SB3 gets that σ, and the target-noise clip scaled alike.
- HDDPG's warm-up draws uniform rates (actions near the centre, a mean of P differences);
  SB3's draws uniform actions from the Box.

Each run is trained, then evaluated on 10 deterministic episodes (reset seeds 10 000 … 10 009,
the encoder generator seeded with 10 000, as ``spikerl.agents.evaluate_episodes`` does).
"ms/step" is training wall time (environment step, exploration and the gradient updates) per
environment step, both learners in this one process on ``--threads`` threads, taken in turns
(the order alternates with the seed) so that load drifts on a shared machine hit both alike.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents import HDDPG, AgentConfig, evaluate_episodes
from spikerl.agents.checkpoint import atomic_write_json

TARGET = -200.0
EVAL_EPISODES, EVAL_SEED = 10, 10_000


def hddpg_config(seed: int, target_noise_std: float, target_noise_clip: float) -> AgentConfig:
    """The Pendulum HDDPG of the "small-task" preset with TD3's update."""
    return AgentConfig.preset("small-task", "hddpg", twin_critics=True, target_noise_std=target_noise_std,
                              target_noise_clip=target_noise_clip, policy_delay=2, seed=seed)


def sb3_settings(config: AgentConfig) -> dict:
    """SB3 TD3 arguments for the learner ``config`` describes (noise converted to action units)."""
    if config.actor_lr != config.critic_lr:
        raise SystemExit(f"SB3's TD3 takes one learning rate; the config has actor_lr {config.actor_lr} and critic_lr {config.critic_lr}")
    if config.noise_std != config.noise_std_final:
        raise SystemExit("SB3's NormalActionNoise is constant; the config decays noise_std")
    # the std of mean(r+) - mean(r-) when each of the 2P channels gets independent N(0, σ²)
    to_action = math.sqrt(2.0 / config.action_population)
    return {
        "learning_rate": config.actor_lr, "buffer_size": config.buffer_size, "batch_size": config.batch_size,
        "learning_starts": max(config.random_steps, config.learning_starts), "tau": config.tau, "gamma": config.gamma,
        "train_freq": 1, "gradient_steps": config.gradient_steps, "policy_delay": config.policy_delay,
        "action_noise_std": config.noise_std * to_action, "target_policy_noise": config.target_noise_std * to_action,
        "target_noise_clip": config.target_noise_clip * to_action,
        "policy_kwargs": {
            "hidden": list(config.actor_hidden), "net_arch": list(config.critic_hidden), "n_critics": 2,
            "time_steps": config.time_steps, "backend": config.backend, "encoder": config.encoder,
            "observation_population": config.observation_population, "action_population": config.action_population,
            "decay_current": config.decay_current, "decay_voltage": config.decay_voltage,
            "threshold": config.threshold, "surrogate": config.surrogate, "detach_reset": config.detach_reset,
        },
    }


def evaluate_sb3(model) -> list[float]:
    """Returns of the 10 deterministic evaluation episodes, as ``evaluate_episodes`` plays them."""
    env = gym.make("Pendulum-v1")
    model.policy.seed_encoder(EVAL_SEED)
    returns = []
    for k in range(EVAL_EPISODES):
        obs, _ = env.reset(seed=EVAL_SEED + k)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def run_sb3(config: AgentConfig, steps: int) -> dict:
    """Train SB3's TD3 with the spiking policy for ``steps`` steps; time it and evaluate it."""
    import stable_baselines3 as sb3
    from stable_baselines3.common.noise import NormalActionNoise

    from spikerl.integrations.sb3 import SpikingTD3Policy

    settings = sb3_settings(config)
    noise_std = settings.pop("action_noise_std")
    env = gym.make("Pendulum-v1")
    dims = env.action_space.shape
    model = sb3.TD3(SpikingTD3Policy, env, action_noise=NormalActionNoise(np.zeros(dims), np.full(dims, noise_std)),
                    seed=config.seed, device="cpu", verbose=0, **settings)
    start = time.perf_counter()
    model.learn(steps)
    seconds = time.perf_counter() - start
    returns = evaluate_sb3(model)
    return {"agent": "sb3-td3-spiking", "train_seconds": seconds, "returns": returns,
            "settings": {**settings, "action_noise_std": noise_std}}


def run_hddpg(config: AgentConfig, steps: int) -> dict:
    """Train spikerl's HDDPG (TD3 update) for ``steps`` steps; time it and evaluate it."""
    env = gym.make("Pendulum-v1")
    agent = HDDPG(env.observation_space, env.action_space, config)
    start = time.perf_counter()
    agent.learn(env, steps, progress_bar=False)
    seconds = time.perf_counter() - start
    evaluation = gym.make("Pendulum-v1")
    returns = evaluate_episodes(agent, evaluation, EVAL_EPISODES, EVAL_SEED)
    return {"agent": "hddpg-td3", "train_seconds": seconds, "returns": returns, "settings": config.to_dict()}


def table(rows: list[dict]) -> None:
    """Print one line per run and the mean ± std per learner."""
    print(f"{'learner':>16} {'seed':>4} {'steps':>6} {'ms/step':>8} {'final return':>12}")
    for r in rows:
        print(f"{r['agent']:>16} {r['seed']:>4} {r['steps']:>6} {r['ms_per_step']:>8.2f} {r['final_mean_return']:>12.1f}")
    for agent in sorted({r["agent"] for r in rows}):
        mine = [r for r in rows if r["agent"] == agent]
        finals = [r["final_mean_return"] for r in mine]
        print(f"{agent}: final return {np.mean(finals):.1f} ± {np.std(finals, ddof=1):.1f} (sample std) over {len(finals)} seeds "
              f"(all >= {TARGET:.0f}: {all(f >= TARGET for f in finals)}), "
              f"{np.mean([r['ms_per_step'] for r in mine]):.2f} ms/step")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--target-noise-std", type=float, default=0.1,
                        help="HDDPG's target smoothing σ in rate units (SB3 gets it in action units)")
    parser.add_argument("--target-noise-clip", type=float, default=0.25, help="its clip, in rate units")
    parser.add_argument("--threads", type=int, default=1, help="torch threads, for both learners")
    parser.add_argument("--json", type=Path,
                        help="also write the settings and rows as JSON here, after every run; rerun to resume: "
                             "runs already there (same steps and threads) are kept, not run again")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    settings = {"steps": args.steps, "threads": args.threads, "eval_episodes": EVAL_EPISODES, "eval_seed": EVAL_SEED}
    rows = []
    if args.json and args.json.is_file():
        stored = json.loads(args.json.read_text())
        if {k: stored.get(k) for k in settings} == settings:
            rows = [r for r in stored["rows"] if r["seed"] in args.seeds]
    runners = {"sb3-td3-spiking": run_sb3, "hddpg-td3": run_hddpg}
    for index, seed in enumerate(args.seeds):
        config = hddpg_config(seed, args.target_noise_std, args.target_noise_clip)
        order = list(runners) if index % 2 == 0 else list(runners)[::-1]
        for agent in order:
            if any(r["agent"] == agent and r["seed"] == seed for r in rows):
                continue
            row = runners[agent](config, args.steps)
            row.update(seed=seed, steps=args.steps, ms_per_step=1e3 * row["train_seconds"] / args.steps,
                       final_mean_return=float(np.mean(row["returns"])))
            rows.append(row)
            print(f"{row['agent']} seed {seed}: {row['final_mean_return']:.1f} after {args.steps} steps, "
                  f"{row['ms_per_step']:.2f} ms/step", flush=True)
            if args.json:
                atomic_write_json({**settings, "seeds": args.seeds, "rows": rows}, args.json)
    print()
    table(rows)


if __name__ == "__main__":
    main()
