"""Band exits and seed spread: per method and setting, how often its policies leave the height band.

    python -m mav_nav.studies band_exits --digest examples/mav_nav/results/results.json \
        --runs examples/mav_nav/results/paper-state-kinect/* --json examples/mav_nav/studies/results/band-exits.json

A policy "exits the band" when its episode ends out of bounds: the MAV left the world's height
band (or its arena) without colliding. For every group of runs that share a method, a setting
(the digest's variant: each departure from the task preset, named, and the revision of the
training code where the run recorded it) and a sensor, this prints
the seeds, the success on each evaluation world (mean ± sample std over the seeds, and each
seed's), and the share of evaluation episodes that exited the band (mean over seeds, and the
largest one seed had). Groups are never merged across settings, code or sensors; a group with one
seed has no std. Rows come from the digest (``results.json``) and from run directories (their
``eval/summary-*.json``, or summaries beside the run's spec as the committed result folders
keep them); a run in both counts once, by its run directory.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path
from typing import Iterable, Sequence

from mav_nav.experiment.results import method_label, run_setup, spec_variant
from mav_nav.experiment.spec import SPIKING_AGENTS
from mav_nav.experiment.training import CODE_KEY, run_progress, run_spec

WORLDS = ("eval-1", "eval-2", "eval-3")


def run_row(run_dir: Path) -> dict:
    """One run directory's identity and per-world (success, band-exit) rates."""
    spec = run_spec(run_dir)
    folder = run_dir / "eval" if (run_dir / "eval").is_dir() else run_dir
    evaluation = {}
    for world in WORLDS:
        path = folder / f"summary-{world}.json"
        if path.is_file():
            summary = json.loads(path.read_text())
            evaluation[world] = {"success_rate": summary["success_rate"], "out_of_bounds_rate": summary["out_of_bounds_rate"]}
    backend = spec.config.backend if spec.agent in SPIKING_AGENTS else None
    setup = run_setup({"variant": spec_variant(spec), CODE_KEY: run_progress(run_dir).get(CODE_KEY, [])})
    return {"run": str(run_dir), "method": method_label(spec.agent, backend), "variant": setup,
            "sensor": spec.task.sensor, "time_steps": spec.config.time_steps if backend else None,
            "seed": spec.config.seed, "evaluation": evaluation}


def digest_rows(path: Path) -> list[dict]:
    """The finished runs of a digest, as :func:`run_row` rows."""
    return [{"run": run["run"], "method": run["method"], "variant": run_setup(run), "sensor": run["sensor"],
             "time_steps": run["time_steps"], "seed": run["seed"], "evaluation": run["evaluation"]}
            for run in json.loads(path.read_text())["runs"] if run["finished"] and run["evaluation"]]


def _identity(row: dict) -> tuple:
    return row["method"], row["time_steps"] or 0, row["variant"], row["sensor"]


def groups(rows: Iterable[dict]) -> list[dict]:
    """Rows grouped by method, T, setting and sensor, each seed once, with the statistics the module docstring names."""
    by_group: dict[tuple, dict[int, dict]] = {}
    for row in rows:
        by_group.setdefault(_identity(row), {})[row["seed"]] = row  # a later row of the same seed wins
    result = []
    for (method, time_steps, variant, sensor), seeds in sorted(by_group.items()):
        entry = {"method": method, "time_steps": time_steps or None, "variant": variant, "sensor": sensor,
                 "seeds": sorted(seeds), "worlds": {}}
        for world in WORLDS:
            evaluated = [seeds[s]["evaluation"][world] for s in sorted(seeds) if world in seeds[s]["evaluation"]]
            if len(evaluated) != len(seeds):
                continue  # a world not every seed was flown on is not compared
            success = [100 * e["success_rate"] for e in evaluated]
            exits = [100 * e["out_of_bounds_rate"] for e in evaluated]
            entry["worlds"][world] = {"success": success, "success_mean": statistics.mean(success),
                                      "success_std": statistics.stdev(success) if len(success) > 1 else None,
                                      "band_exits": exits, "band_exits_mean": statistics.mean(exits),
                                      "band_exits_max": max(exits)}
        result.append(entry)
    return result


def table(entries: Sequence[dict]) -> str:
    """The markdown table of :func:`groups`' entries."""
    lines = ["| method | setting | sensor | seeds | " + " | ".join(f"{w} success % (per seed)" for w in WORLDS)
             + " | band exits % (mean, worst seed) per world |", "|" + "---|" * (5 + len(WORLDS))]
    for entry in entries:
        cells, exits = [], []
        for world in WORLDS:
            stats = entry["worlds"].get(world)
            if stats is None:
                cells.append("–")
                exits.append("–")
                continue
            spread = "" if stats["success_std"] is None else f" ± {stats['success_std']:.1f}"
            cells.append(f"{stats['success_mean']:.1f}{spread} ({', '.join(f'{v:.0f}' for v in stats['success'])})")
            exits.append(f"{stats['band_exits_mean']:.0f}, {stats['band_exits_max']:.0f}")
        method = entry["method"] + (f" T={entry['time_steps']}" if entry["time_steps"] else "")
        lines.append(f"| {method} | {entry['variant'] or 'task preset'} | {entry['sensor']} | "
                     f"{', '.join(map(str, entry['seeds']))} | " + " | ".join(cells) + " | " + " / ".join(exits) + " |")
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> None:
    """The study's command line: ``python -m mav_nav.studies band_exits --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--digest", type=Path, help="a results.json digest")
    parser.add_argument("--runs", type=Path, nargs="*", default=[], help="run directories (or committed result folders)")
    parser.add_argument("--min-seeds", type=int, default=1, help="leave out groups with fewer seeds")
    parser.add_argument("--json", type=Path, help="write the groups here")
    args = parser.parse_args(argv)
    if args.digest is None and not args.runs:
        parser.error("give --digest, --runs or both")
    rows = (digest_rows(args.digest) if args.digest else []) + [run_row(path) for path in args.runs]
    entries = [entry for entry in groups(rows) if len(entry["seeds"]) >= args.min_seeds]
    print(table(entries))
    if args.json:
        from spikerl.agents.checkpoint import atomic_write_json

        atomic_write_json({"groups": entries}, args.json)


if __name__ == "__main__":
    main()
