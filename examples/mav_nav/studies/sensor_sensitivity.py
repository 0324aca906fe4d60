"""How much do the scripted reflexes depend on the depth sensor? Eq. 1's pooling, far cutoff and FOV.

    python -m mav_nav.studies sensor_sensitivity --fov --json examples/mav_nav/studies/results/sensor-sensitivity.json
    python -m mav_nav.studies sensor_sensitivity --json examples/mav_nav/studies/results/sensor-sensitivity.json --table

The scripted baseline (with its 4 s side memory and without it) and the straight-line policy fly
every stored pair of eval-1 and eval-2 through each named sensor (``mav_nav.sim.camera.SENSORS``):
the Kinect's effective pixels within 0.4–3 m (the task's), the same with the far cutoff at 5 m and
at 10 m, and the old sensor that averages every pixel with misses at 10 m (the other grid shapes
are left out: the reflexes read a 3 × 4 grid). Each row is judged
with collisions at 0.5 m (Table I) and, as a diagnostic, at 0.35 and 0.25 m. With ``--fov`` the
Gazebo Kinect's 60° horizontal field of view (46.8° vertical at 4:3) replaces our 45° vertical
(57.8° horizontal) on the Kinect sensor. The straight-line policy never reads the camera, so it
is flown once per world and distance. Rows are written to ``--json`` as they finish, and a rerun
with the same file skips them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
from pathlib import Path

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.studies.collision_judgment import judged_at  # a row flown and judged as that study flies it
from mav_nav.sim.camera import SENSORS
from mav_nav.task.scripted import SCRIPTED_GRID, ScriptedPolicy, StraightLinePolicy

POLICIES = {
    "scripted": ScriptedPolicy,
    "scripted without memory": lambda: ScriptedPolicy(hold_steps=0),
    "straight line": StraightLinePolicy,
}
KINECT_60 = "kinect, 60° horizontal FOV"


def cameras(with_fov: bool) -> dict:
    """The sensors of the study by name: every named one on the 3 × 4 grid that the scripted
    reflexes read (:func:`mav_nav.task.scripted.decode`), and with ``with_fov`` the 60° Kinect."""
    chosen = {name: camera for name, camera in SENSORS.items() if camera.grid == SCRIPTED_GRID}
    if with_fov:
        vertical = math.degrees(2 * math.atan(math.tan(math.radians(30.0)) * 48 / 64))
        chosen[KINECT_60] = dataclasses.replace(SENSORS["kinect"], vertical_fov_deg=vertical)
    return chosen


def row_key(row: dict) -> tuple:
    """What identifies a row of the table: policy, sensor, world and the judged collision distance."""
    return row["policy"], row["sensor"], row["world"], row["collision_distance"]


def markdown_table(rows: list[dict]) -> str:
    """The rows as one markdown table: success % (collision %) per world and judged distance."""
    worlds = sorted({r["world"] for r in rows})
    distances = sorted({r["collision_distance"] for r in rows}, reverse=True)
    columns = [(w, d) for d in distances for w in worlds]
    lines = ["| policy | sensor | " + " | ".join(f"{w} at {d:g} m" for w, d in columns) + " |",
             "|---|---|" + "---|" * len(columns)]
    for policy, sensor in dict.fromkeys((r["policy"], r["sensor"]) for r in rows):
        cells = []
        for world, distance in columns:
            row = next((r for r in rows if row_key(r) == (policy, sensor, world, distance)), None)
            cells.append("–" if row is None else f"{100 * row['success_rate']:.0f} ({100 * row['collision_rate']:.0f})")
        lines.append(f"| {policy} | {sensor} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies sensor_sensitivity --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--worlds", nargs="+", default=["eval-1", "eval-2"])
    parser.add_argument("--distances", type=float, nargs="+", default=[0.5, 0.35, 0.25], help="collision distances, m")
    parser.add_argument("--sensors", nargs="+", default=None, help="sensor names (default: all of the study's)")
    parser.add_argument("--policies", nargs="+", choices=sorted(POLICIES), default=sorted(POLICIES))
    parser.add_argument("--fov", action="store_true", help="also fly the Kinect sensor with Gazebo's 60° horizontal FOV")
    parser.add_argument("--json", type=Path, help="rows so far, read back and extended")
    parser.add_argument("--table", action="store_true", help="print --json's rows as a markdown table and stop")
    args = parser.parse_args()
    if args.table:
        if not (args.json and args.json.is_file()):
            parser.error("--table reads the rows of an existing --json file")
        print(markdown_table(json.loads(args.json.read_text())))
        return
    bad = [d for d in args.distances if not d > 0]
    if bad:
        parser.error(f"--distances must be > 0 metres, got {bad}")
    available = cameras(args.fov)
    names = args.sensors or list(available)
    unknown = [n for n in names if n not in available]
    if unknown:
        parser.error(f"--sensors must be among {sorted(available)}, got {unknown}")
    rows = json.loads(args.json.read_text()) if args.json and args.json.is_file() else []
    done = {row_key(r) for r in rows}
    print(f"{'policy':>24} {'sensor':>28} {'world':>7} {'judged at m':>11} {'success %':>9} {'collision %':>11} "
          f"{'out of band %':>13}", flush=True)
    for distance in args.distances:  # Table I's judgment first: the diagnostic ones after
        for policy in args.policies:
            for sensor in (["any"] if policy == "straight line" else names):
                for world in args.worlds:
                    key = (policy, sensor, world, distance)
                    if key not in done:
                        camera = available[names[0] if sensor == "any" else sensor]
                        rows.append({**judged_at(policy, POLICIES[policy], {"camera": camera}, world, distance),
                                     "sensor": sensor})
                        if args.json:
                            atomic_write_json(rows, args.json)
                    row = next(r for r in rows if row_key(r) == key)
                    print(f"{policy:>24} {sensor:>28} {world:>7} {distance:>11.2f} {100 * row['success_rate']:>9.0f} "
                          f"{100 * row['collision_rate']:>11.0f} {100 * row['out_of_bounds_rate']:>13.0f}", flush=True)


if __name__ == "__main__":
    main()
