"""Why do the policies collide? Each collision of an evaluation, explained from its trajectory.

    python -m mav_nav.studies failure_modes --eval runs/history-td3/hddpg-stbp-compiled-T5-s{1,2}/eval \
        --json examples/mav_nav/studies/results/failure-modes-hddpg-td3.json

For every ``episodes-<world>.jsonl`` in each ``--eval`` folder (``evaluate``'s output), with
:mod:`mav_nav.studies.failures`: the share of episodes that collided with an obstacle in the camera's view,
with one that had left the view within the observation history (4 s by default) or before it, or
with one never in view; the median bearing of the obstacle hit (0° ahead) and the goal's; of the
collisions with an obstacle that had left the view, how many were already on a collision course
when it left (flying straight on from there passes within the 0.5 m threshold); and the median
clearance (closest xy approach to an obstacle) of the successful episodes, and the median of
each episode's highest altitude (a policy that climbs over pillars escapes them). ``--scripted WORLD ...``
adds the scripted baseline (``ScriptedPolicy``, 4 s memory of an obstacle's side) flown over
those worlds' stored pairs.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.task.batched import evaluate_pairs
from mav_nav.studies.failures import CATEGORIES, clearance, collision_reports, summarize_collisions
from mav_nav.task.scripted import ScriptedPolicy
from mav_nav.experiment.training import SIMULATORS, checkpoint_spec, outcome_record
from mav_nav.sim.worlds import load_world


def failure_row(source: str, world_name: str, episodes: list[dict], history_steps: int) -> dict:
    """The row of ``episodes`` (rows of ``episodes-<world>.jsonl``) flown on ``world_name``."""
    world = load_world(world_name)
    successes = [clearance(world, e["trajectory"]) for e in episodes if e["outcome"] == "success"]
    summary = summarize_collisions(collision_reports(world, episodes), len(episodes), history_steps, successes)
    top = float(np.median([max(z for _, _, z, _ in e["trajectory"]) for e in episodes]))
    return {"eval": source, "world": world_name, "history_steps": history_steps, **summary, "median_top_height": top}


def failure_modes(eval_dir: Path) -> list[dict]:
    """One row per world evaluated in ``eval_dir``."""
    history = checkpoint_spec(eval_dir.parent / "checkpoint.pt").task.history
    rows = []
    for path in sorted(eval_dir.glob("episodes-*.jsonl")):
        with open(path) as f:
            episodes = [json.loads(line) for line in f]
        rows.append(failure_row(str(eval_dir), path.name[len("episodes-"):-len(".jsonl")], episodes, max(history, default=0)))
    return rows


def scripted_failure_modes(world_name: str) -> dict:
    """The scripted baseline's row on ``world_name``'s stored pairs (its memory as the history)."""
    policy = ScriptedPolicy()
    episodes = [outcome_record(o) for o in evaluate_pairs(policy, world_name, simulators=SIMULATORS)]
    return failure_row("scripted baseline", world_name, episodes, policy.hold_steps)


def _percent(value: float | None) -> str:
    return "–" if value is None else f"{100 * value:.0f}"


def _number(value: float | None, digits: int) -> str:
    return "–" if value is None else f"{value:.{digits}f}"


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies failure_modes --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--eval", type=Path, nargs="*", default=[],
                        help="evaluation folders (evaluate --out) inside run directories")
    parser.add_argument("--scripted", nargs="*", default=[], metavar="WORLD",
                        help="also fly the scripted baseline over these worlds' stored pairs")
    parser.add_argument("--json", type=Path, help="also write the rows here")
    args = parser.parse_args()
    if not args.eval and not args.scripted:
        parser.error("give --eval folders, --scripted worlds or both")
    missing = [str(d) for d in args.eval if not any(d.glob("episodes-*.jsonl"))]
    if missing:
        parser.error(f"--eval folders must hold evaluate's episodes-<world>.jsonl; none in {missing}")
    rows = [row for eval_dir in args.eval for row in failure_modes(eval_dir)]
    rows += [scripted_failure_modes(world) for world in args.scripted]
    heads = ["collision %", "in view %", "left ≤ history %", "left before %", "never seen %", "|bearing|°", "|goal|°",
             "on course when lost %", "course clearance m", "success clearance m", "top height m"]
    print(f"{'evaluation':>52} {'world':>7} " + " ".join(f"{h:>{max(len(h), 6)}}" for h in heads))
    for row in rows:
        by = row["by_category"]
        values = [_percent(row["collision_rate"]), *(_percent(by[c]) for c in CATEGORIES),
                  _number(row["median_abs_bearing_deg"], 0), _number(row["median_abs_goal_bearing_deg"], 0),
                  _percent(row["on_course_when_lost"]), _number(row["median_course_clearance"], 2),
                  _number(row["median_success_clearance"], 2), _number(row["median_top_height"], 2)]
        print(f"{row['eval']:>52} {row['world']:>7} " + " ".join(f"{v:>{max(len(h), 6)}}" for v, h in zip(values, heads)))
    if args.json:
        atomic_write_json(rows, args.json)


if __name__ == "__main__":
    main()
