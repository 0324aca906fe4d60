"""How the policies leave the height band: each band exit of an evaluation, from its trajectory.

    python -m mav_nav.studies band_exit_anatomy --eval runs/shipped/ddpg-s{0,1,2}/eval \
        --json examples/mav_nav/studies/results/band-exit-anatomy.json

An episode that ends out of bounds without a collision left the world's height band (or its
arena). For every ``episodes-<world>.jsonl`` in each ``--eval`` folder (``evaluate``'s output):
how many of its episodes did, split by where the MAV was when the episode ended: through the
band's top, through its bottom, or out of the arena's side. For those through the top or bottom:
the median vertical speed over their last ``--window`` seconds (positive: climbing), and the share
whose goal lay on the side they left by (a goal above the MAV for a top exit, below it for a
bottom one, at the start of that window): a policy that overshoots the goal's height, against one
that drifts away from it. Beside them, the median flight time of the exits and of the world's
successful episodes: a slow drift shows in exits that come late, after flights longer than a
success takes. The episodes' trajectories are sampled once per agent step (10 Hz).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Sequence

import numpy as np

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.sim.vehicle import Rates
from mav_nav.sim.worlds import World, load_world

EDGE = 0.05  # an episode that ended within this of the band's top or bottom left through it, m
SIDES = ("top", "bottom", "side")


def exit_side(world: World, position: Sequence[float]) -> str:
    """Where the MAV at ``position`` (x, y, z), out of bounds, left: ``"top"``, ``"bottom"`` or ``"side"``."""
    low, high = world.height_band
    z = position[2]
    return "top" if z >= high - EDGE else "bottom" if z <= low + EDGE else "side"


def anatomy(world: World, episodes: Sequence[dict], window_seconds: float) -> dict:
    """The band exits of ``episodes`` flown in ``world`` (the module docstring names the fields)."""
    hz = Rates().control_hz
    steps = max(1, round(window_seconds * hz))
    counts = dict.fromkeys(SIDES, 0)
    speeds, toward_goal, exit_seconds = [], [], []
    success_seconds = [e["steps"] / hz for e in episodes if e["outcome"] == "success"]
    for episode in episodes:
        if episode["outcome"] != "out_of_bounds":
            continue
        trajectory = np.asarray(episode["trajectory"], dtype=float)
        exit_seconds.append(episode["steps"] / hz)
        side = exit_side(world, trajectory[-1, :3])
        counts[side] += 1
        if side == "side":
            continue
        before = trajectory[max(0, len(trajectory) - 1 - steps)]
        speeds.append((trajectory[-1, 2] - before[2]) * hz / min(steps, len(trajectory) - 1))
        toward_goal.append((episode["goal"][2] > before[2]) == (side == "top"))
    exits = sum(counts.values())
    return {"episodes": len(episodes), "band_exits": exits, **counts,
            "median_vertical_speed": _median(speeds),
            "toward_goal_height": float(np.mean(toward_goal)) if toward_goal else None,
            "median_exit_seconds": _median(exit_seconds), "median_success_seconds": _median(success_seconds)}


def _median(values: Sequence[float]) -> float | None:
    return float(np.median(values)) if len(values) else None


def main(argv: Sequence[str] | None = None) -> None:
    """The study's command line: ``python -m mav_nav.studies band_exit_anatomy --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--eval", type=Path, nargs="+", required=True, help="evaluate's output folders")
    parser.add_argument("--window", type=float, default=3.0, help="seconds before the exit the speed is taken over")
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args(argv)
    if not args.window > 0:
        parser.error(f"argument --window: must be > 0 seconds, got {args.window}")
    print(f"{'evaluation':>56} {'world':>7} {'exits':>6} {'top':>4} {'bottom':>7} {'side':>5} {'v_z m/s':>8} "
          f"{'toward goal':>12} {'exit s':>7} {'success s':>10}")
    rows = []
    for folder in args.eval:
        files = sorted(folder.glob("episodes-*.jsonl"))
        if not files:
            raise SystemExit(f"--eval {folder} holds no episodes-<world>.jsonl (evaluate's output)")
        for path in files:
            name = path.stem.removeprefix("episodes-")
            episodes = [json.loads(line) for line in path.read_text().splitlines() if line]
            row = {"eval": str(folder), "world": name, **anatomy(load_world(name), episodes, args.window)}
            rows.append(row)
            speed = "–" if row["median_vertical_speed"] is None else f"{row['median_vertical_speed']:+.2f}"
            toward = "–" if row["toward_goal_height"] is None else f"{100 * row['toward_goal_height']:.0f}%"
            seconds = ["–" if row[k] is None else f"{row[k]:.0f}" for k in ("median_exit_seconds", "median_success_seconds")]
            print(f"{str(folder):>56} {name:>7} {row['band_exits']:>6} {row['top']:>4} {row['bottom']:>7} {row['side']:>5} "
                  f"{speed:>8} {toward:>12} {seconds[0]:>7} {seconds[1]:>10}", flush=True)
    if args.json:
        atomic_write_json({"window_seconds": args.window, "edge": EDGE, "rows": rows}, args.json)


if __name__ == "__main__":
    main()
