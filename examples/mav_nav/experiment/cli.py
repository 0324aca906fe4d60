"""``python -m mav_nav``: train, evaluate, export and measure Neuro-Planner policies.

    python -m mav_nav train --agent hddpg --backend stbp --time-steps 5 --seed 0 --out runs/hddpg-stbp-T5-s0
    python -m mav_nav train --spec paper --agent ddpg --set config.seed=1 --out runs/paper/ddpg-s1
    python -m mav_nav train --out runs/hddpg-stbp-T5-s0 --resume
    python -m mav_nav evaluate --checkpoint runs/hddpg-stbp-T5-s0/checkpoint.pt --worlds eval-1 eval-2 --out results/
    python -m mav_nav export --checkpoint examples/mav_nav/policies/hddpg-stbp-T5.pt --out actor.nir
    python -m mav_nav energy --checkpoint examples/mav_nav/policies/hddpg-stbp-T5.pt examples/mav_nav/policies/ddpg.pt
    python -m mav_nav sweep --spec paper --agents ddpg hddpg --backends stbp bptt slayer --time-steps 5 --seeds 0 1 2
    python -m mav_nav plot --runs runs/* --out figures/
    python -m mav_nav ship --run runs/hddpg-stbp-T5-s0 --out examples/mav_nav/policies/hddpg-stbp-T5.pt --command-line "..."
    python -m mav_nav upgrade runs/old-run                  # embed a spec in runs made before specs
    python -m mav_nav demo
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import traceback
from pathlib import Path
from typing import TYPE_CHECKING, Sequence

import numpy as np

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.experiment.demo import WORKERS
from mav_nav.experiment.training import SIMULATORS
from mav_nav.task.collision import COLLISION_RULES
from mav_nav.experiment.spec import AGENTS, DEFAULT_PRESET, FLAGS, GRID_AXES, _positive_int, preset_names, resolve

if TYPE_CHECKING:
    from mav_nav.experiment.sweep import Cell


class DefaultsFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """argparse's formatter that shows each flag's default, except where its help already says it."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        return text if "(default:" in text else super()._get_help_string(action)


def _spec_overrides(args: argparse.Namespace, skip: Sequence[str] = ()) -> dict:
    """The spec overrides of a command's flags and ``--set`` assignments (:func:`flag_overrides`)."""
    from mav_nav.experiment.spec import flag_overrides

    return flag_overrides(vars(args), args.set, skip)


def _train(args: argparse.Namespace) -> None:
    from mav_nav.experiment.spec import DEFAULT_PRESET, Stage, resolve
    from mav_nav.experiment.training import RunInUseError, run_spec, train

    overrides = _spec_overrides(args)
    if args.resume:
        if not (args.out / "progress.json").exists():  # else it would start a fresh run where one was expected
            raise SystemExit(f"--resume: {args.out} holds no run to resume (no progress.json); "
                             "leave out --resume to start one there")
        stored = run_spec(args.out)
        spec = resolve(args.spec, overrides) if args.spec else stored.override(overrides)
        added = []
        for world, episodes in args.add_stage:
            try:
                added.append(Stage(world, _positive_int(episodes)))
            except argparse.ArgumentTypeError as error:
                raise SystemExit(f"--add-stage {world} {episodes}: EPISODES {error}") from None
        spec = spec.replace(curriculum=spec.curriculum + tuple(added))
    else:
        if args.add_stage:
            raise SystemExit("--add-stage extends a stored run: use it with --resume and the run's --out")
        spec = resolve(args.spec or DEFAULT_PRESET, overrides)
    try:
        agent = train(args.out, spec, resume=args.resume, checkpoint_seconds=args.checkpoint_seconds,
                      progress_bar=not args.no_progress)
    except RunInUseError as error:
        raise SystemExit(str(error)) from None
    print(f"trained {type(agent).__name__}: {agent.num_episodes} episodes, {agent.num_timesteps} steps, "
          f"{agent.num_updates} updates; checkpoint {args.out / 'checkpoint.pt'}")


def _evaluate(args: argparse.Namespace) -> None:
    from mav_nav.experiment.training import evaluate

    stems = [Path(c).stem for c in args.checkpoint]
    # one folder per checkpoint: by file name, or by run and file name when names repeat
    names = [Path(c).stem if stems.count(Path(c).stem) == 1 else f"{Path(c).resolve().parent.name}-{Path(c).stem}"
             for c in args.checkpoint]
    if len(set(names)) < len(names):
        raise SystemExit(f"--checkpoint {' '.join(map(str, args.checkpoint))}: two would write to one folder of "
                         f"--out ({sorted(n for n in names if names.count(n) > 1)}); evaluate them with separate --out")
    for checkpoint, name in zip(args.checkpoint, names):
        out = args.out / name if len(args.checkpoint) > 1 else args.out
        for world in args.worlds:
            s = evaluate(checkpoint, world, out, pairs=args.pairs, seed=args.seed, progress_bar=not args.no_progress,
                         collision_rule=args.collision)
            means = ("no mean path or speed (no success)" if s["mean_path_length"] is None else
                     f"mean path {s['mean_path_length']:.2f} m, mean speed {s['mean_speed']:.3f} m/s")
            judged = ("" if s["collision_rule"] == s["trained_collision_rule"] else
                      f" [re-judged under {s['collision_rule']!r}; trained under {s['trained_collision_rule']!r}]")
            print(f"{Path(checkpoint).name} on {world}{judged}: success {100 * s['success_rate']:.1f} % "
                  f"(collision {100 * s['collision_rate']:.1f} %, out of bounds {100 * s['out_of_bounds_rate']:.1f} %, "
                  f"timeout {100 * s['truncated_rate']:.1f} %), {means} over {s['episodes']} pairs")


def _export(args: argparse.Namespace) -> None:
    from spikerl.deploy import deployment_metadata, save_nir

    from spikerl.agents import load_agent

    agent = load_agent(args.checkpoint)
    if not agent.spiking:
        raise SystemExit(f"{args.checkpoint} holds an ANN actor; only spiking actors export to NIR")
    metadata = deployment_metadata(agent.config.time_steps, agent.normalizer, agent.action_map, agent.config.encoder)
    save_nir(agent.actor.net, args.out, dt=args.dt, metadata=metadata)
    print(f"wrote {args.out}: {list(agent.actor.net.sizes)} TS-LIF network, T = {agent.config.time_steps}, dt = {args.dt} s")


def collect_observations(checkpoint: str | Path, world: str, pairs: int, seed: int = 0) -> np.ndarray:
    """Observations met while flying ``checkpoint``'s policy over the first ``pairs`` stored pairs
    (one per control step of each episode while it runs)."""
    from mav_nav.task.batched import evaluate_pairs
    from mav_nav.experiment.training import EvaluationPolicy, load_for_inference, evaluation_settings
    from mav_nav.sim.worlds import load_pairs

    stored = load_pairs(world)
    if pairs > len(stored):  # a slice would fly fewer and the count reported would be wrong
        raise ValueError(f"pairs must be at most the {len(stored)} stored pairs of world {world!r}, got {pairs}")
    seen: list[np.ndarray] = []  # only the running episodes': an ended one repeats its last observation
    evaluate_pairs(EvaluationPolicy(load_for_inference(checkpoint), seed), world, stored[:pairs],
                   env_kwargs=evaluation_settings(checkpoint), observe=seen.append, simulators=SIMULATORS)
    return np.concatenate(seen)


def energy_rows(checkpoints: Sequence[str | Path], observations: np.ndarray, seed: int = 0) -> list[dict]:
    """One row per checkpoint: SOPs (spiking) or MACs (ANN) and energy per inference."""
    from spikerl.deploy import HOROWITZ_45NM_MAC_PJ, actor_energy, ann_macs

    from spikerl.agents import load_agent

    rows = []
    for checkpoint in checkpoints:
        agent = load_agent(checkpoint)
        if agent.spiking:
            report = actor_energy(agent, observations, seed)
            rows.append({"checkpoint": str(checkpoint), "actor": f"SNN T={agent.config.time_steps}", "sops": report.sops,
                         "macs": report.macs, "energy_uj": report.snn_energy_pj * 1e-6,
                         "ann_energy_uj": report.ann_energy_pj * 1e-6,
                         "firing_rates": [layer.firing_rate for layer in report.layers], "table": report.table()})
        else:
            macs = sum(ann_macs(agent.actor_sizes))
            rows.append({"checkpoint": str(checkpoint), "actor": "ANN", "sops": 0.0, "macs": macs,
                         "energy_uj": macs * HOROWITZ_45NM_MAC_PJ * 1e-6, "ann_energy_uj": macs * HOROWITZ_45NM_MAC_PJ * 1e-6})
    return rows


def _energy(args: argparse.Namespace) -> None:
    observations = collect_observations(args.checkpoint[0], args.world, args.pairs, args.seed)
    rows = energy_rows(args.checkpoint, observations, args.seed)
    print(f"{len(observations)} observations from {args.pairs} stored pairs of {args.world} (flown by {Path(args.checkpoint[0]).name})")
    for row in rows:
        if "table" in row:
            print(f"\n{row['checkpoint']}:\n{row['table']}")
    ann = next((r["energy_uj"] for r in rows if r["actor"] == "ANN"), None)
    print(f"\n{'checkpoint':>34} {'actor':>8} {'SOPs':>12} {'MACs':>10} {'uJ/inference':>13} {'ANN uJ / this':>14}")
    for row in rows:
        reference = ann if ann is not None else row["ann_energy_uj"]
        ratio = f"{reference / row['energy_uj']:>14.1f}" if row["energy_uj"] > 0 else f"{'inf (no spikes)':>14}"
        print(f"{Path(row['checkpoint']).name:>34} {row['actor']:>8} {row['sops']:>12.0f} {row['macs']:>10d} "
              f"{row['energy_uj']:>13.3f} {ratio}")
    if args.json:
        atomic_write_json([{k: v for k, v in r.items() if k != "table"} for r in rows], args.json)


def _sweep(args: argparse.Namespace) -> None:
    from mav_nav.experiment.spec import GRID_AXES
    from mav_nav.experiment.sweep import grid, run_sweep

    cells = grid(args.agents, args.backends, args.time_steps, args.seeds, args.spec or DEFAULT_PRESET,
                 _spec_overrides(args, skip=tuple(GRID_AXES)))
    if args.status:
        _print_grid_status(cells, args)
        return
    status = run_sweep(cells, args.root, workers=args.workers, worlds=args.worlds, threads=args.threads, pairs=args.pairs,
                       address=args.address, scheduler=args.scheduler, gpus=args.gpus)
    failed = sorted(name for name, state in status.items() if state.startswith("failed"))
    stopped = sorted(name for name, state in status.items() if state == "stopped by the scheduler")
    interrupted = sorted(name for name, state in status.items() if state == "interrupted")
    print(f"[sweep] {len(status) - len(failed) - len(stopped) - len(interrupted)} of {len(status)} cells complete"
          + (f"; stopped by the scheduler: {stopped}" if stopped else "")
          + (f"; interrupted (the same command resumes them): {interrupted}" if interrupted else "")
          + (f"; failed: {failed}" if failed else ""))
    if failed:
        raise SystemExit(1)


def _print_grid_status(cells: Sequence[Cell], args: argparse.Namespace) -> None:
    """``sweep --status``: one line per cell of where its run stands, then the count of each state."""
    from collections import Counter

    from mav_nav.experiment.sweep import cell_status
    from mav_nav.sim.worlds import load_world

    rows = [cell_status(cell, args.root, args.worlds, args.pairs) for cell in cells]
    worlds = [load_world(world).name for world in args.worlds]
    width = max(len(row["cell"]) for row in rows)
    print(f"{'cell':<{width}}  {'state':<12} {'stages':<8} {'episodes':<12}  {'training success per stage %':<28}"
          + "".join(f" {world:>7}" for world in worlds) + "  last written")
    for row in rows:
        stages = " / ".join(f"{100 * rate:.0f}" for rate in row["stage_success"]) or "–"
        idle = row["idle_seconds"]
        written = "–" if idle is None else f"{idle / 60:.0f} min ago" if idle < 7200 else f"{idle / 3600:.0f} h ago"
        print(f"{row['cell']:<{width}}  {row['state']:<12} {row['stages_done']} of {row['stages']:<3}"
              f" {row['episodes_done']:>4} of {row['episodes']:<4}  {stages:<28}"
              + "".join(f" {100 * row['success'][w]:>6.0f}%" if w in row["success"] else f" {'–':>7}" for w in worlds)
              + f"  {written}")
        if row["problems"]:
            print(f"{'':<{width}}  holds another spec: {'; '.join(row['problems'])}")
    counts = Counter(row["state"] for row in rows)
    print(f"[sweep] {len(rows)} cells under {args.root}: " + ", ".join(f"{counts[s]} {s}" for s in
          ("done", "evaluating", "training", "not started", "another spec") if counts[s]))


def _plot(args: argparse.Namespace) -> None:
    from mav_nav.experiment.plots import all_figures
    from mav_nav.experiment.results import add_to_digest, digest, markdown_table, run_identity, select_variants

    if args.add and not (args.runs and args.results):
        raise SystemExit("--add needs the run directories to add (--runs) and the digest to add them to (--results)")
    written = None  # the digest's path when this call made or grew it
    if args.results and not args.runs:
        result = json.loads(args.results.read_text())
    else:
        if not args.runs:
            raise SystemExit("give run directories (--runs) or a results digest (--results)")
        runs = [d for d in args.runs if (d / "progress.json").is_file()]
        if not runs:
            raise SystemExit(f"none of {[str(d) for d in args.runs]} is a training run directory (no progress.json)")
        if args.add:
            try:
                result, replaced = add_to_digest(runs, args.results)
            except (FileNotFoundError, ValueError) as error:
                raise SystemExit(f"--add: {error}") from None
        else:
            result, replaced = digest(runs), []
        written = args.results or args.out / "results.json"
    try:
        drawn = result if args.variants is None else select_variants(result, args.variants)
    except ValueError as error:
        raise SystemExit(f"--variants: {error}") from None
    if args.variants is not None and not drawn["runs"]:
        raise SystemExit(f"--variants: the digest has no task-config run and none of {args.variants}; nothing to draw")
    if written is not None:  # only now: a refused --variants leaves the digest as it was
        atomic_write_json(result, written)
        for run in replaced:
            print(f"replaced {run_identity(run)} in {written}")
    for path in all_figures(drawn, args.out):
        print(f"wrote {path}")
    print(markdown_table(result))


def _demo(args: argparse.Namespace) -> None:
    from mav_nav.experiment.demo import run_demo

    run_demo(args.out, pairs=args.pairs, workers=args.workers, simulators=args.simulators)


def _ship(args: argparse.Namespace) -> None:
    from spikerl.agents import load_agent

    from mav_nav.experiment.demo import POLICY_DIR
    from mav_nav.experiment.training import (POLICY_RECORDS, SHIPPED_KEY, SPEC_KEY, curriculum_finished, policy_records,
                                             run_progress, run_spec)

    spec, progress = run_spec(args.run_dir), run_progress(args.run_dir)
    if not curriculum_finished(args.run_dir):
        raise SystemExit(f"{args.run_dir} has finished {len(progress['completed'])} of {len(spec.curriculum)} stages; "
                         "ship a finished run")
    out = args.out or POLICY_DIR / f"{args.run_dir.name}.pt"
    # read before anything is written: a policy file without its record would be half a ship
    records = policy_records(out.parent)
    agent = load_agent(args.run_dir / "checkpoint.pt")
    shipped = {"command": args.command_line,
               "training_minutes": round(sum(s["seconds"] for s in progress["completed"]) / 60, 1),
               "episodes": agent.num_episodes, "steps": agent.num_timesteps, "updates": agent.num_updates,
               "stages": [{k: s[k] for k in ("world", "episodes", "seconds")} for s in progress["completed"]]}
    agent.save_policy(out, metadata={SPEC_KEY: spec.to_json(), SHIPPED_KEY: shipped})
    # an index for people reading the folder; code reads the record embedded in each file
    records_path = out.parent / POLICY_RECORDS
    records[out.name] = {"spec": spec.to_json(), **shipped}
    atomic_write_json(records, records_path)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) and its record in {records_path}")


def _upgrade(args: argparse.Namespace) -> None:
    from mav_nav.experiment.upgrade import upgrade

    for path in args.paths:
        written = upgrade(path)
        print(f"{path}: " + (", ".join(p.name for p in written) if written else "nothing to upgrade"))


def _seconds(text: str) -> float:
    """argparse type of a wall time: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return value


def _add_spec_options(parser: argparse.ArgumentParser, skip: Sequence[str] = ()) -> None:
    """The run spec's options: ``--spec``, ``--set`` and every flag of :data:`~mav_nav.experiment.spec.FLAGS`
    (but those of the fields in ``skip``); unset ones leave the spec's value."""
    group = parser.add_argument_group("the run spec (a preset, then these flags, then --set, in that order)")
    group.add_argument("--spec", default=None, metavar="PRESET|PATH",
                       help=f"preset ({', '.join(preset_names())}) or spec JSON file (default {DEFAULT_PRESET!r}; "
                            "with --resume: the run's own)")
    group.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                       help="set any spec field by its dotted name, VALUE as JSON (repeatable), e.g. "
                            "config.actor_lr=1e-4 or task.history=[]")
    defaults = resolve(DEFAULT_PRESET).flat()
    for flag in FLAGS:
        if flag.field in skip:
            continue
        arguments = {**flag.arguments, "default": argparse.SUPPRESS}  # absent from the namespace: not given
        if "choices" not in arguments and arguments.get("action") != "store_true":
            arguments.setdefault("metavar", flag.flag.lstrip("-").replace("-", "_").upper())
        value = defaults.get(flag.field, "see the field")
        group.add_argument(flag.flag, dest=flag.dest, **arguments,
                           help=f"{flag.help} [spec field {flag.field}; the {DEFAULT_PRESET} preset's: {json.dumps(value)}]")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m mav_nav``."""
    parser = argparse.ArgumentParser(prog="python -m mav_nav", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of a refused command instead of its one-line error")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train HDDPG or DDPG through a curriculum (resumable)",
                       formatter_class=DefaultsFormatter)
    _add_spec_options(p)
    run = p.add_argument_group("the run")
    run.add_argument("--out", type=Path, required=True, help="run directory")
    run.add_argument("--resume", action="store_true",
                     help="continue the run in --out where it stopped, with its own spec (flags given must agree with it)")
    run.add_argument("--add-stage", nargs=2, action="append", default=[], metavar=("WORLD", "EPISODES"),
                     help="with --resume: append a stage of EPISODES episodes on WORLD to the run's curriculum "
                          "(repeatable); a finished run trains on")
    run.add_argument("--checkpoint-seconds", type=_seconds, default=300.0,
                     help="seconds between periodic checkpoints (0: after every step)")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_train)

    p = sub.add_parser("sweep", help="train and evaluate the grid agent x backend x T x seed as Ray Tune trials, resumably",
                       formatter_class=DefaultsFormatter)
    axes = p.add_argument_group("the grid (every combination is one run)")
    axes.add_argument(GRID_AXES["agent"], dest="agents", nargs="+", choices=list(AGENTS), default=["ddpg", "hddpg"],
                      help="agents")
    axes.add_argument(GRID_AXES["config.backend"], dest="backends", nargs="+", default=["stbp", "bptt", "slayer"],
                      help="spiking backends (each runs its fused form where it has one, unless --no-compile)")
    axes.add_argument(GRID_AXES["config.time_steps"], dest="time_steps", type=_positive_int, nargs="+", default=[5, 10, 15, 20, 25],
                      help="T of the spiking actor")
    axes.add_argument(GRID_AXES["config.seed"], dest="seeds", type=int, nargs="+", default=[0, 1, 2], help="seeds")
    _add_spec_options(p, skip=tuple(GRID_AXES))
    run = p.add_argument_group("the sweep (Ray Tune: pip install -e '.[sweep]')")
    run.add_argument("--workers", type=_positive_int, default=None,
                     help="cells trained at the same time (default: as many as the CPUs hold at --threads each)")
    run.add_argument("--threads", type=_positive_int, default=1, help="torch threads, and CPUs reserved, per cell")
    run.add_argument("--gpus", type=float, default=0.0, help="GPUs reserved per cell (a fraction shares one)")
    run.add_argument("--address", default=None,
                     help="an existing Ray cluster's address, e.g. 10.0.0.1:6379 (default: RAY_ADDRESS, else Ray starts here)")
    run.add_argument("--scheduler", choices=["none", "asha", "median"], default="none",
                     help="stop cells whose training success after a stage lags the others' (Tune's ASHA or median rule)")
    run.add_argument("--worlds", nargs="*", default=["eval-1", "eval-2", "eval-3"], help="evaluate finished cells here (none: skip)")
    run.add_argument("--pairs", type=_positive_int, default=None, help="evaluate on the first N stored pairs (default: all 100)")
    run.add_argument("--root", type=Path, default=Path("runs"), help="directory of the cells' run directories")
    run.add_argument("--status", action="store_true",
                     help="print where each cell's run stands (stages, episodes, training and evaluation success) and "
                          "exit: nothing is trained, Ray is not needed")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("plot", help="Figs. 8-13 and the results table from run directories or a results digest",
                       formatter_class=DefaultsFormatter)
    p.add_argument("--runs", type=Path, nargs="*", default=[], help="run directories (their eval/ folders included)")
    p.add_argument("--results", type=Path, help="digest JSON: written from --runs, or read when no --runs are given")
    p.add_argument("--add", action="store_true",
                   help="add the --runs to the existing --results digest (replacing its runs of the same method, "
                        "variant, T and seed) instead of writing a digest of the --runs alone")
    p.add_argument("--out", type=Path, required=True, help="directory for the PNG figures")
    p.add_argument("--variants", nargs="*", default=None, metavar="VARIANT",
                   help="draw the task config's runs and only these variants, named as the table prints them "
                        "inside the parentheses (no name: the task config's alone; default: every variant); "
                        "the table and the digest keep every run")
    p.set_defaults(run=_plot)

    p = sub.add_parser("demo", help="evaluate the shipped HDDPG-STBP T=5 and DDPG policies (the main job)",
                       formatter_class=DefaultsFormatter)
    p.add_argument("--pairs", type=_positive_int, default=None, help="use only the first N stored pairs (default: all 100)")
    p.add_argument("--out", type=Path, default=Path("demo-output"), help="directory for evaluations and figures")
    p.add_argument("--workers", type=_positive_int, default=WORKERS, help="processes flying the evaluations (the "
                   "numbers do not depend on it)")
    p.add_argument("--simulators", type=_positive_int, default=SIMULATORS, help="pybullet clients per worker, about "
                   "28 MB each (more: fewer policy calls, more memory; the numbers do not depend on it)")
    p.set_defaults(run=_demo)

    p = sub.add_parser("ship", help="write a finished run's policy as a small file that embeds its spec",
                       formatter_class=DefaultsFormatter)
    p.add_argument("--run", dest="run_dir", type=Path, required=True, help="a finished run directory")
    p.add_argument("--out", type=Path, help="policy file (default: examples/mav_nav/policies/<run name>.pt)")
    p.add_argument("--command-line", required=True, help="the train command that made the run, for the record")
    p.set_defaults(run=_ship)

    p = sub.add_parser("evaluate", help="evaluate checkpoints on the stored start/goal pairs, each on the observation "
                                        "its embedded spec names", formatter_class=DefaultsFormatter)
    p.add_argument("--checkpoint", nargs="+", required=True, help="checkpoints or shipped policy files")
    p.add_argument("--worlds", nargs="+", default=["eval-1", "eval-2", "eval-3"], help="evaluation worlds")
    p.add_argument("--pairs", type=_positive_int, default=None, help="use only the first N stored pairs (default: all 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the spiking encoder")
    p.add_argument("--out", type=Path, required=True, help="directory for episodes-<world>.jsonl and summary-<world>.json")
    p.add_argument("--collision", choices=COLLISION_RULES, default=None,
                   help="re-judge under this collision rule for a study (default: the rule the spec names); its "
                        "files are named <world>-judged-<rule>")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_evaluate)

    p = sub.add_parser("upgrade", help="embed a run spec in runs and policy files made before specs existed",
                       formatter_class=DefaultsFormatter)
    p.add_argument("paths", type=Path, nargs="+", help="run directories, policy folders or checkpoint files")
    p.set_defaults(run=_upgrade)

    p = sub.add_parser("export", help="export a spiking actor to a NIR graph (HDF5)",
                       formatter_class=DefaultsFormatter)
    p.add_argument("--checkpoint", required=True, help="a spiking agent's checkpoint or policy file")
    p.add_argument("--out", type=Path, required=True, help="the NIR graph (HDF5) to write")
    p.add_argument("--dt", type=float, default=1e-3, help="seconds per network time step in the NIR graph")
    p.set_defaults(run=_export)

    p = sub.add_parser("energy", help="SOP/MAC energy estimate on real observations from an evaluation world",
                       formatter_class=DefaultsFormatter)
    p.add_argument("--checkpoint", nargs="+", required=True, help="spiking and/or ANN checkpoints; the first flies")
    p.add_argument("--world", default="eval-1", help="the world whose stored pairs the first checkpoint flies")
    p.add_argument("--pairs", type=_positive_int, default=10, help="stored pairs to fly for observations")
    p.add_argument("--seed", type=int, default=0, help="seed of the spiking encoder")
    p.add_argument("--json", type=Path, help="also write the rows as JSON here")
    p.set_defaults(run=_energy)
    return parser


# What a mistake in a command's input raises (a ValueError names the argument, an OSError the
# path) as opposed to a bug: :func:`main` reports these in one line.
USER_ERRORS = (ValueError, FileNotFoundError, FileExistsError, IsADirectoryError, NotADirectoryError, PermissionError)


class CommandError(SystemExit):
    """A refused command, already reported on stderr: it exits with status 2 as argparse's
    usage errors do, and its ``str()`` is the message."""

    def __init__(self, message: str):
        super().__init__(message)
        self.code = 2


def main(argv: Sequence[str] | None = None) -> None:
    """Entry point of ``python -m mav_nav`` and the ``mav-nav`` script.

    A refused command (a bad flag value, world, checkpoint, config file, ...) prints one line,
    ``python -m mav_nav: error: ...``, to stderr and raises :class:`CommandError` (exit status
    2); ``--debug`` prints the full traceback in its place.
    """
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        args.run(args)
    except (SystemExit, *USER_ERRORS) as error:
        if isinstance(error, SystemExit) and not isinstance(error.code, str):
            raise  # an exit status alone (a failed sweep's): nothing to report
        message = " ".join(str(error.code if isinstance(error, SystemExit) else error).splitlines())
        if args.debug:
            traceback.print_exc()
        else:
            print(f"{parser.prog}: error: {message}", file=sys.stderr)
        raise CommandError(message) from error


if __name__ == "__main__":
    main(sys.argv[1:])
