"""How did a run train? Success per curriculum stage and its critic's state at the end.

    python -m mav_nav.studies training_health --runs runs/history/ddpg-s{0,1,2} runs/history-td3/ddpg-s{0,1,2} \
        --json examples/mav_nav/studies/results/training-health-td3.json

For each training run directory, from its ``progress.json`` and ``metrics.jsonl``: the share of
successful training episodes in each completed stage (an episode logged twice, because a run
resumed from a checkpoint before it, counts once: the later row), and over the last ``--window``
environment steps the mean TD loss per critic (a run with twin critics logs the sum of two) and
the mean Q. A TD loss and mean Q that keep growing are the signs of overestimation that TD3's
clipped double-Q is made against; a stage near 0 % is a run that stalled there.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.experiment.training import episode_rows, run_progress, run_spec, stage_episodes, success_rate


def health(run_dir: Path, window: int) -> dict:
    """The row of one run directory."""
    progress = run_progress(run_dir)
    stage_success = [None if (rate := success_rate(rows)) is None else 100.0 * rate
                     for rows in stage_episodes(episode_rows(run_dir), progress)]
    with open(run_dir / "metrics.jsonl") as f:
        train = [row for row in map(json.loads, f) if row["kind"] == "train" and "critic_loss" in row]
    last_step = train[-1]["step"] if train else 0
    recent = [r for r in train if r["step"] > last_step - window]
    critics = 2 if run_spec(run_dir).config.twin_critics else 1
    return {"run": str(run_dir), "stage_success_percent": stage_success,
            "critic_loss_per_critic": statistics.mean(r["critic_loss"] for r in recent) / critics if recent else None,
            "mean_q": statistics.mean(r["mean_q"] for r in recent) if recent else None, "window_steps": window}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies training_health --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--runs", type=Path, nargs="+", required=True, help="training run directories")
    parser.add_argument("--window", type=int, default=10_000, help="environment steps at the end to average over")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if args.window < 1:
        parser.error(f"--window must be >= 1, got {args.window}")
    rows = [health(run, args.window) for run in args.runs]
    print(f"{'run':>45} {'training success % per stage':>30} {'TD loss per critic':>19} {'mean Q':>7}")
    for row in rows:
        stages = " / ".join("–" if s is None else f"{s:.0f}" for s in row["stage_success_percent"])
        loss, q = row["critic_loss_per_critic"], row["mean_q"]
        print(f"{row['run']:>45} {stages:>30} {'–' if loss is None else f'{loss:.1f}':>19} {'–' if q is None else f'{q:.0f}':>7}")
    if args.json:
        atomic_write_json(rows, args.json)


if __name__ == "__main__":
    main()
