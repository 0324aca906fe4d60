"""What a Tune scheduler saves on a sweep: the same small grid with and without it.

    python -m benchmarks.sweep_scheduler --json benchmarks/results/sweep-scheduler.json

Both sweeps train the same cells (DDPG, the task preset, seeds 0–3, a short two-stage curriculum
on train-1 and train-2) through ``python -m mav_nav sweep``, two trials at a time, and evaluate
the finished ones on the first ``--pairs`` stored pairs of eval-1. With ``--scheduler`` (ASHA by
default: time in completed stages, metric the training success of the last one, grace one
stage) a cell whose train-1 success lags is stopped there. The table: per sweep, the environment
steps trained (the compute), the cells stopped, and the final success of those that finished.
Each sweep resumes where it stopped, so rerunning the command only does what is left.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from spikerl.agents.checkpoint import atomic_write_json


def sweep(root: Path, scheduler: str, seeds: list[int], episodes: int, pairs: int) -> dict:
    """Run (or finish) one sweep under ``root``; what it trained and how its cells ended."""
    curriculum = json.dumps([{"world": "train-1", "episodes": episodes}, {"world": "train-2", "episodes": episodes}])
    command = [sys.executable, "-m", "mav_nav", "sweep", "--agents", "ddpg", "--seeds", *map(str, seeds),
               "--set", f"curriculum={curriculum}", "--worlds", "eval-1", "--pairs", str(pairs), "--threads", "1",
               "--scheduler", scheduler, "--root", str(root)]
    start = time.perf_counter()
    finished = subprocess.run(command, capture_output=True, text=True)
    if finished.returncode != 0:
        raise SystemExit(f"{' '.join(command)} failed:\n{finished.stdout}\n{finished.stderr}")
    cells = []
    for seed in seeds:
        run_dir = root / f"ddpg-s{seed}"
        progress = json.loads((run_dir / "progress.json").read_text())
        summary = run_dir / "eval" / "summary-eval-1.json"
        cells.append({"cell": run_dir.name, "stages_done": len(progress["completed"]),
                      "steps": progress["completed"][-1]["steps_at_end"] if progress["completed"] else 0,
                      "training_seconds": sum(s["seconds"] for s in progress["completed"]),
                      "eval_1_success": json.loads(summary.read_text())["success_rate"] if summary.is_file() else None})
    return {"scheduler": scheduler, "command": " ".join(command[1:]), "wall_seconds_this_call": time.perf_counter() - start,
            "cells": cells, "steps": sum(c["steps"] for c in cells),
            "stopped": [c["cell"] for c in cells if c["stages_done"] < 2]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scheduler", choices=["asha", "median"], default="asha")
    parser.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3])
    parser.add_argument("--episodes", type=int, default=40, help="episodes per curriculum stage")
    parser.add_argument("--pairs", type=int, default=20, help="eval-1 pairs each finished cell flies")
    parser.add_argument("--root", type=Path, default=Path("runs/sweep-scheduler"))
    parser.add_argument("--json", type=Path, help="also write the table as JSON here")
    args = parser.parse_args()
    rows = [sweep(args.root / name, name, args.seeds, args.episodes, args.pairs) for name in ("none", args.scheduler)]
    print(f"{'scheduler':>10} {'env steps':>10} {'stopped':>8} {'eval-1 success of finished cells':>34}")
    for row in rows:
        finished = [c["eval_1_success"] for c in row["cells"] if c["eval_1_success"] is not None]
        print(f"{row['scheduler']:>10} {row['steps']:>10} {len(row['stopped']):>8} "
              f"{' '.join(f'{100 * s:.0f}%' for s in finished):>34}")
    saved = 1 - rows[1]["steps"] / rows[0]["steps"]
    print(f"\n{args.scheduler} trained {100 * saved:.0f} % fewer environment steps than the full sweep")
    if args.json:
        atomic_write_json({"seeds": args.seeds, "episodes_per_stage": args.episodes, "pairs": args.pairs,
                           "steps_saved_fraction": saved, "sweeps": rows}, args.json)


if __name__ == "__main__":
    main()
