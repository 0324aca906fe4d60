"""Pendulum-v1 benchmark: DDPG and HDDPG (stbp, T = 5) for 3 seeds, within 30 000 steps each.

    python -m benchmarks.pendulum                       # all 6 runs, 2 at a time
    python -m benchmarks.pendulum --agents hddpg --seeds 0 --steps 5000
    python -m benchmarks.pendulum --table               # print the table from finished results

Every run evaluates 10 deterministic episodes (fixed evaluation seeds, a fixed encoder
generator) every ``--eval-every`` steps, checkpoints at the same points, and resumes from its
checkpoint if it was stopped; finished runs are skipped. Hyperparameters: the library's
``AgentConfig.preset("small-task", agent)``. Results: ``benchmarks/results/pendulum/<agent>-seed<k>.json``.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import time
from pathlib import Path

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents import DDPG, HDDPG, AgentConfig, mean_return
from spikerl.agents.checkpoint import atomic_write_json

HERE = Path(__file__).resolve().parent
AGENTS = {"ddpg": DDPG, "hddpg": HDDPG}
TARGET = -200.0


def evaluate(agent) -> float:
    """Mean return of 10 deterministic episodes on fixed seeds (10 000 … 10 009)."""
    env = gym.make("Pendulum-v1")
    try:
        return mean_return(agent, env, episodes=10, seed=10_000)
    finally:
        env.close()


def run(agent_name: str, seed: int, steps: int, eval_every: int, out_dir: Path, threads: int) -> dict:
    """Train one agent/seed to ``steps`` (resuming if a checkpoint exists); return its summary."""
    torch.set_num_threads(threads)
    result_path = out_dir / f"{agent_name}-seed{seed}.json"
    checkpoint = out_dir / "checkpoints" / f"{agent_name}-seed{seed}.pt"
    progress_path = out_dir / "checkpoints" / f"{agent_name}-seed{seed}.progress.json"
    if result_path.exists():
        return json.loads(result_path.read_text())
    cls = AGENTS[agent_name]
    env = gym.make("Pendulum-v1")
    if checkpoint.exists():
        agent = cls.load(checkpoint)
        progress = json.loads(progress_path.read_text()) if progress_path.exists() else {"evaluations": [], "train_seconds": 0.0}
        if not progress["evaluations"] or progress["evaluations"][-1]["step"] != agent.num_timesteps:
            # stopped between the checkpoint and its progress file: evaluate the checkpoint now
            progress["evaluations"].append({"step": agent.num_timesteps, "mean_return": evaluate(agent)})
    else:
        config = AgentConfig.preset("small-task", agent_name, seed=seed)
        agent = cls(env.observation_space, env.action_space, config)
        progress = {"evaluations": [], "train_seconds": 0.0}
    while agent.num_timesteps < steps:
        chunk = min(eval_every, steps - agent.num_timesteps)
        start = time.perf_counter()
        agent.learn(env, chunk, progress_bar=False, log_path=out_dir / "logs" / f"{agent_name}-seed{seed}.jsonl")
        progress["train_seconds"] += time.perf_counter() - start
        progress["evaluations"].append({"step": agent.num_timesteps, "mean_return": evaluate(agent)})
        agent.save(checkpoint)
        atomic_write_json(progress, progress_path)
        print(f"{agent_name} seed {seed}: step {agent.num_timesteps}, eval {progress['evaluations'][-1]['mean_return']:.1f}, "
              f"{progress['train_seconds']:.0f}s", flush=True)
    evaluations = progress["evaluations"]
    reached = next((e["step"] for e in evaluations if e["mean_return"] >= TARGET), None)
    summary = {
        "agent": agent_name, "seed": seed, "steps": agent.num_timesteps, "train_seconds": progress["train_seconds"],
        "final_mean_return": evaluations[-1]["mean_return"], "first_step_reaching_target": reached,
        "evaluations": evaluations, "config": agent.config.to_dict(), "threads": threads,
    }
    atomic_write_json(summary, result_path)
    return summary


def table(out_dir: Path) -> None:
    """Print the summary table of every finished run."""
    rows = [json.loads(p.read_text()) for p in sorted(out_dir.glob("*-seed*.json"))]
    print(f"{'agent':>6} {'seed':>4} {'steps':>6} {'wall s':>7} {'final return':>12} {'best return':>11} {'first >= -200':>13}")
    for r in rows:
        best = max(e["mean_return"] for e in r["evaluations"])
        reached = r["first_step_reaching_target"] if r["first_step_reaching_target"] is not None else "never"
        print(f"{r['agent']:>6} {r['seed']:>4} {r['steps']:>6} {r['train_seconds']:>7.0f} {r['final_mean_return']:>12.1f} {best:>11.1f} {reached:>13}")
    for agent in sorted({r["agent"] for r in rows}):
        finals = [r["final_mean_return"] for r in rows if r["agent"] == agent]
        print(f"{agent}: final return {np.mean(finals):.1f} ± {np.std(finals, ddof=1):.1f} (sample std) over {len(finals)} seeds; "
              f"all >= {TARGET:.0f}: {all(f >= TARGET for f in finals)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--agents", nargs="+", default=["ddpg", "hddpg"], choices=sorted(AGENTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--workers", type=int, default=2, help="runs in parallel, one thread each")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "pendulum")
    parser.add_argument("--table", action="store_true", help="only print the table of finished runs")
    args = parser.parse_args()
    if not args.table:
        args.out.mkdir(parents=True, exist_ok=True)
        jobs = [(a, s, args.steps, args.eval_every, args.out, 1) for a in args.agents for s in args.seeds]
        with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
            pool.starmap(run, jobs)
    table(args.out)


if __name__ == "__main__":
    main()
