"""Where the MAV curriculum's training time goes: simulation, acting, updates, logging.

    python -m benchmarks.mav_training                      # 1 and 2 torch threads
    python -m benchmarks.mav_training --run runs/hddpg-stbp-T5-s0 --threads 1
    python -m benchmarks.mav_training --run runs/hddpg-stbp-compiled-T5-s0   # that run's setup (its history, config)
    python -m benchmarks.mav_training --spec shipped --threads 2 --split   # the shipped recipe, one update split

Times the parts of one vector step of ``python -m mav_nav train`` with the task's config
(paper sizes, batch 256) for DDPG and HDDPG on stbp (fused, the default) and stbp eager: stepping
``--envs`` simulators (take-off resets amortized at their measured rate), choosing the
exploring actions for all of them, one gradient update (``gradient_steps`` per vector step),
and the logging row every ``log_interval`` steps (amortized). All rows of a thread count are
timed in turns so machine load hits them alike; medians after warm-up. With ``--run``, the
curriculum's actual step count is read from that run directory and the projected wall time
(steps / envs × per-vector-step time) is printed beside the time the run really took; the rows
then time that run's setup: its task settings (history, obstacle memory, reward, critic) and its
config's departures from the task's (TD3's update, say) on every agent. Without ``--run``,
``--history`` sets the env's observation history (default: training's).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path
from typing import Any

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.task.pieces import check_history, make_env
from mav_nav.experiment.results import CELL_FIELDS
from mav_nav.task.task_settings import DEFAULT_HISTORY, TaskSettings
from mav_nav.experiment.spec import RunSpec, resolve
from mav_nav.experiment.training import make_agent, run_progress, run_spec

from benchmarks.common import median_time

ROWS = (("DDPG", "ddpg", {}), ("HDDPG stbp", "hddpg", {"backend": "stbp", "compile": True}),
        ("HDDPG stbp eager", "hddpg", {"backend": "stbp", "compile": False}))
"""(label, agent, config fields): stbp as the agents run it by default (fused), and its eager form."""
SPLIT = ("sample", "target", "critic", "critic_step", "actor", "actor_step", "soft_update")
"""The parts of ``train_step``, by their ``torch.profiler`` labels ``update/<part>``."""


def simulation_ms(envs: int, steps: int, settings: TaskSettings, world: str = "train-2") -> float:
    """Mean wall ms of one vector step of ``envs`` training simulators under random actions, resets included."""
    vector = SyncVectorEnv([lambda: make_env(world, **settings.env_kwargs()) for _ in range(envs)],
                           autoreset_mode=AutoresetMode.NEXT_STEP)
    vector.reset(seed=0)
    vector.action_space.seed(0)
    samples = []
    for _ in range(steps):
        action = vector.action_space.sample()
        start = time.perf_counter()
        vector.step(action)
        samples.append(time.perf_counter() - start)
    vector.close()
    return 1e3 * float(np.mean(samples[steps // 10:]))  # mean: resets are rare but part of the cost


def agent_parts_ms(agent_name: str, fields: dict[str, Any], envs: int, repeats: int, settings: TaskSettings,
                   departures: dict[str, Any], split: bool = False) -> dict[str, float]:
    """Median ms of acting for ``envs`` observations, one update (the mean over a cycle of
    ``policy_delay`` critic updates and its one actor update), and one logging row; with
    ``split``, also the mean ms per update of each part of it (:data:`SPLIT`), from the profiler."""
    agent = make_agent(resolve(overrides={"agent": agent_name, "config": {**departures, **fields},
                                          "task": settings.record()}))
    cfg = agent.config
    space = agent.observation_space
    space.seed(0)
    observations = np.stack([space.sample() for _ in range(cfg.buffer_size // 100)])
    states = agent._states(observations)
    n = len(states)
    extras = None
    if agent.critic_observation_space is not None:
        agent.critic_observation_space.seed(0)
        extras = torch.as_tensor(np.stack([agent.critic_observation_space.sample() for _ in range(n)]))
    agent.replay.add(states, torch.rand(n, 4), torch.randn(n), states.roll(1, 0), torch.zeros(n, dtype=torch.bool),
                     extras, None if extras is None else extras.roll(1, 0))
    batch = observations[:envs]

    def act():
        agent.predict(batch)

    def update():
        for _ in range(cfg.policy_delay):
            agent.train_step()

    def log_row():
        agent._train_row([], states[:cfg.batch_size], time.perf_counter())

    parts = {name: 1e3 * median_time(fn, repeats) for name, fn in (("act", act), ("update", update), ("log", log_row))}
    parts["log"] *= envs / cfg.log_interval  # one row per log_interval env steps
    parts["update"] *= cfg.gradient_steps / cfg.policy_delay
    if split:
        with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as profile:
            for _ in range(repeats):
                update()
        totals = {e.key: e.cpu_time_total for e in profile.key_averages()}
        updates = repeats * cfg.policy_delay
        parts |= {f"update/{name}": totals.get(f"update/{name}", 0.0) / 1e3 / updates for name in SPLIT}
    return parts


def actual_run(run_dir: Path) -> tuple[int, float]:
    """(env steps, wall seconds) of a finished or stopped run directory."""
    progress = run_progress(run_dir)
    steps = progress["completed"][-1]["steps_at_end"] if progress["completed"] else 0
    return steps, sum(s["seconds"] for s in progress["completed"])


def run_setup(spec: RunSpec) -> tuple[TaskSettings, dict[str, Any]]:
    """A run spec's task settings and its config's departures from the task's (the grid's cell
    keys aside), which every timed agent then takes."""
    reference = resolve(overrides={"agent": spec.agent}).config.to_dict()
    departures = {k: v for k, v in spec.config.to_dict().items() if k not in CELL_FIELDS and v != reference[k]}
    return spec.task, departures


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--envs", type=int, default=resolve().num_envs)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--sim-steps", type=int, default=300)
    parser.add_argument("--history", type=int, nargs="*", default=None,
                        help="the env's history offsets (default: training's; none: the paper's state); not with --run")
    parser.add_argument("--run", type=Path,
                        help="a run directory whose setup to time and whose step count to project the curriculum from")
    parser.add_argument("--spec", help="a preset (e.g. shipped) or spec file whose setup to time; not with --run")
    parser.add_argument("--split", action="store_true",
                        help="also split one update into its parts (profiler labels; the profiler adds a little to each)")
    parser.add_argument("--json", type=Path, help="also write the table as JSON here")
    args = parser.parse_args()

    if sum(x is not None and x is not False for x in (args.run, args.history, args.spec)) > 1:
        parser.error("--run, --spec and --history each name the setup; give one of them")
    if args.run or args.spec:
        settings, departures = run_setup(run_spec(args.run) if args.run else resolve(args.spec))
    else:
        settings, departures = TaskSettings(history=check_history(DEFAULT_HISTORY if args.history is None else args.history)), {}
    sim = simulation_ms(args.envs, args.sim_steps, settings)
    steps, seconds = actual_run(args.run) if args.run else (None, None)
    history = settings.history
    print(f"history: {list(history) or 'none'}; settings: {settings.record()}; config departures: {departures or 'none'}")
    print(f"simulation: {sim:.1f} ms per vector step of {args.envs} envs ({sim / args.envs:.2f} ms per env step)")
    if steps:
        print(f"{args.run}: {steps} env steps in {seconds / 60:.1f} min of training")
    print(f"\n{'threads':>7} {'agent':>20} {'sim ms':>7} {'act ms':>7} {'update ms':>9} {'log ms':>7} "
          f"{'total ms':>8} {'update %':>8} {'env steps/s':>11}" + (f" {'projected min':>13}" if steps else ""))
    table = []
    for threads in args.threads:
        torch.set_num_threads(threads)
        for label, name, fields in ROWS:
            parts = agent_parts_ms(name, fields, args.envs, args.repeats, settings, departures, args.split)
            total = sim + sum(v for k, v in parts.items() if not k.startswith("update/"))
            row = {"threads": threads, "agent": label, "sim_ms": sim, **{f"{k}_ms": v for k, v in parts.items()},
                   "total_ms": total, "env_steps_per_s": 1e3 * args.envs / total}
            if steps:
                row["projected_minutes"] = steps / args.envs * total / 6e4
            table.append(row)
            print(f"{threads:>7} {label:>20} {sim:>7.1f} {parts['act']:>7.1f} {parts['update']:>9.1f} {parts['log']:>7.2f} "
                  f"{total:>8.1f} {100 * parts['update'] / total:>7.0f}% {row['env_steps_per_s']:>11.0f}"
                  + (f" {row['projected_minutes']:>13.1f}" if steps else ""), flush=True)
    if args.split:
        print(f"\none update split into its parts (mean ms per update; policy_delay averaged in):\n"
              f"{'threads':>7} {'agent':>20} " + " ".join(f"{name:>11}" for name in SPLIT))
        for row in table:
            print(f"{row['threads']:>7} {row['agent']:>20} " + " ".join(f"{row[f'update/{name}_ms']:>11.2f}" for name in SPLIT))
    if args.json:
        atomic_write_json({"envs": args.envs, "history": list(history), "settings": settings.record(),
                           "config_departures": departures, "run": str(args.run) if args.run else None,
                           "run_steps": steps, "run_seconds": seconds, "rows": table}, args.json)


if __name__ == "__main__":
    main()
