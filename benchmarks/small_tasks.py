"""Small-task benchmark: DDPG and HDDPG (stbp, T = 5) on Pendulum-v1 and the point-mass task, 3 seeds.

    python -m benchmarks.small_tasks                                   # Pendulum, the preset, all 6 runs, 2 at a time
    python -m benchmarks.small_tasks --task point-mass --steps 8000 --eval-every 2000
    python -m benchmarks.small_tasks --agents hddpg --variant regular-encoder
    python -m benchmarks.small_tasks --table                           # the table of finished results

Every run evaluates 10 deterministic episodes (fixed evaluation seeds, a fixed encoder
generator) every ``--eval-every`` steps, checkpoints at the same points, and resumes from its
checkpoint if it was stopped; finished runs are skipped. Hyperparameters: the library's
``AgentConfig.preset("small-task", agent)``, with a named ``--variant``'s changes (:data:`VARIANTS`)
where one is given. Results: ``benchmarks/results/small-tasks/<task>/<variant>/<agent>-seed<k>.json``
(``preset-2026-12-13``: the preset as it stood on that date, before the regular encoder).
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

from benchmarks import point_mass
from spikerl.agents import DDPG, HDDPG, AgentConfig, run_episodes
from spikerl.agents.checkpoint import atomic_write_json

HERE = Path(__file__).resolve().parent
AGENTS = {"ddpg": DDPG, "hddpg": HDDPG}
TASKS = {"pendulum": lambda: gym.make("Pendulum-v1"), "point-mass": point_mass.make}
TARGET = {"pendulum": -200.0, "point-mass": None}
FINAL_EPISODES, FINAL_SEED = 100, 20_000
VARIANTS: dict[str, dict] = {
    "preset": {},
    # the preset before the study of the gap (docs/benchmarks.md): eq. 3's Bernoulli draws
    "bernoulli-encoder": {"encoder": "bernoulli"},
}
"""Named changes to the preset, applied to the spiking agent only (DDPG has no encoder)."""


def variant_config(agent_name: str, variant: str, seed: int) -> AgentConfig:
    """The preset for ``agent_name`` with ``variant``'s changes (to a spiking agent) and ``seed``."""
    changes = VARIANTS[variant] if AGENTS[agent_name].spiking else {}
    return AgentConfig.preset("small-task", agent_name, seed=seed, **changes)


def evaluate(agent, task: str, episodes: int = 10, seed: int = 10_000) -> dict:
    """Mean return (and success rate, where the task reports one) of ``episodes`` deterministic
    episodes on fixed seeds (``seed`` …)."""
    env = TASKS[task]()
    try:
        results = run_episodes(agent, env, episodes=episodes, seed=seed)
    finally:
        env.close()
    return {"mean_return": results.mean_return, **({} if results.success_rate is None else {"success_rate": results.success_rate})}


def run(task: str, variant: str, agent_name: str, seed: int, steps: int, eval_every: int, out_dir: Path,
        threads: int) -> dict:
    """Train one agent/seed to ``steps`` (resuming if a checkpoint exists); return its summary."""
    torch.set_num_threads(threads)
    result_path = out_dir / f"{agent_name}-seed{seed}.json"
    checkpoint = out_dir / "checkpoints" / f"{agent_name}-seed{seed}.pt"
    progress_path = out_dir / "checkpoints" / f"{agent_name}-seed{seed}.progress.json"
    if result_path.exists():
        return json.loads(result_path.read_text())
    cls = AGENTS[agent_name]
    env = TASKS[task]()
    if checkpoint.exists():
        agent = cls.load(checkpoint)
        progress = json.loads(progress_path.read_text()) if progress_path.exists() else {"evaluations": [], "train_seconds": 0.0}
        if not progress["evaluations"] or progress["evaluations"][-1]["step"] != agent.num_timesteps:
            # stopped between the checkpoint and its progress file: evaluate the checkpoint now
            progress["evaluations"].append({"step": agent.num_timesteps, **evaluate(agent, task)})
    else:
        agent = cls(env.observation_space, env.action_space, variant_config(agent_name, variant, seed))
        progress = {"evaluations": [], "train_seconds": 0.0}
    while agent.num_timesteps < steps:
        chunk = min(eval_every, steps - agent.num_timesteps)
        start = time.perf_counter()
        agent.learn(env, chunk, progress_bar=False, log_path=out_dir / "logs" / f"{agent_name}-seed{seed}.jsonl")
        progress["train_seconds"] += time.perf_counter() - start
        progress["evaluations"].append({"step": agent.num_timesteps, **evaluate(agent, task)})
        agent.save(checkpoint)
        atomic_write_json(progress, progress_path)
        print(f"{task} {variant} {agent_name} seed {seed}: step {agent.num_timesteps}, {progress['evaluations'][-1]}, "
              f"{progress['train_seconds']:.0f}s", flush=True)
    evaluations = progress["evaluations"]
    # the 10-episode evaluations are the protocol's; 100 other episodes measure the final policy
    # more tightly (on Pendulum one start that needs a second swing moves a 10-episode mean by ~13)
    final = evaluate(agent, task, episodes=FINAL_EPISODES, seed=FINAL_SEED)
    target = TARGET[task]
    reached = None if target is None else next((e["step"] for e in evaluations if e["mean_return"] >= target), None)
    summary = {
        "task": task, "variant": variant, "agent": agent_name, "seed": seed, "steps": agent.num_timesteps,
        "train_seconds": progress["train_seconds"], "final_mean_return": evaluations[-1]["mean_return"],
        "final_success_rate": evaluations[-1].get("success_rate"), "first_step_reaching_target": reached,
        "final_100": final,
        "evaluations": evaluations, "config": agent.config.to_dict(), "threads": threads,
    }
    atomic_write_json(summary, result_path)
    return summary


def table(out_dir: Path) -> None:
    """Print the summary table of every finished run under ``out_dir`` (one task and variant)."""
    rows = [json.loads(p.read_text()) for p in sorted(out_dir.glob("*-seed*.json"))]
    print(f"{out_dir}:")
    print(f"{'agent':>6} {'seed':>4} {'steps':>6} {'wall s':>7} {'final return':>12} {'best return':>11} {'success':>7} "
          f"{'100-ep return':>13} {'100-ep success':>14}")
    for r in rows:
        best = max(e["mean_return"] for e in r["evaluations"])
        success, final = r.get("final_success_rate"), r.get("final_100", {})
        final_success = final.get("success_rate")
        print(f"{r['agent']:>6} {r['seed']:>4} {r['steps']:>6} {r['train_seconds']:>7.0f} {r['final_mean_return']:>12.1f} "
              f"{best:>11.1f} {'–' if success is None else f'{success:.0%}':>7} "
              f"{final.get('mean_return', float('nan')):>13.1f} {'–' if final_success is None else f'{final_success:.0%}':>14}")
    for agent in sorted({r["agent"] for r in rows}):
        mine = [r for r in rows if r["agent"] == agent]
        for label, values in (("final return", [r["final_mean_return"] for r in mine]),
                              ("100-episode return", [r["final_100"]["mean_return"] for r in mine if "final_100" in r]),
                              ("100-episode success", [r["final_100"]["success_rate"] for r in mine
                                                       if r.get("final_100", {}).get("success_rate") is not None])):
            if values:
                spread = f" ± {np.std(values, ddof=1):.2f} (sample std)" if len(values) > 1 else ""
                print(f"{agent}: {label} {np.mean(values):.2f}{spread} over {len(values)} seeds")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--task", default="pendulum", choices=sorted(TASKS))
    parser.add_argument("--variant", default="preset", choices=sorted(VARIANTS))
    parser.add_argument("--agents", nargs="+", default=["ddpg", "hddpg"], choices=sorted(AGENTS))
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    parser.add_argument("--steps", type=int, default=30_000)
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--workers", type=int, default=2, help="runs in parallel, one thread each")
    parser.add_argument("--out", type=Path, default=HERE / "results" / "small-tasks",
                        help="results go to OUT/<task>/<variant>/")
    parser.add_argument("--table", action="store_true", help="only print the tables of finished runs")
    args = parser.parse_args()
    out = args.out / args.task / args.variant
    if args.table:
        for directory in sorted(p for p in args.out.glob("*/*") if p.is_dir()):
            table(directory)
        return
    out.mkdir(parents=True, exist_ok=True)
    jobs = [(args.task, args.variant, a, s, args.steps, args.eval_every, out, 1) for a in args.agents for s in args.seeds]
    with multiprocessing.get_context("spawn").Pool(args.workers) as pool:
        pool.starmap(run, jobs)
    table(out)


if __name__ == "__main__":
    main()
