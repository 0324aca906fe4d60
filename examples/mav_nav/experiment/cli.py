"""``python -m mav_nav``: train, evaluate, export and measure Neuro-Planner policies.

    python -m mav_nav train --agent hddpg --backend stbp --time-steps 5 --seed 0 --out runs/hddpg-stbp-T5-s0
    python -m mav_nav train --out runs/hddpg-stbp-T5-s0 --resume
    python -m mav_nav evaluate --checkpoint runs/hddpg-stbp-T5-s0/checkpoint.pt --worlds eval-1 eval-2 --out results/
    python -m mav_nav export --checkpoint policies/hddpg-stbp-T5.pt --out actor.nir
    python -m mav_nav energy --checkpoint policies/hddpg-stbp-T5.pt policies/ddpg.pt --world eval-1
    python -m mav_nav sweep --agents ddpg hddpg --backends stbp-compiled bptt slayer-compiled --time-steps 5 --seeds 0 1 2
    python -m mav_nav plot --runs runs/* --out figures/
    python -m mav_nav ship --run runs/hddpg-stbp-T5-s0 --out policies/hddpg-stbp-T5.pt --command-line "..."
    python -m mav_nav demo
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import traceback
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.sim.camera import DEFAULT_SENSOR, OLD_SENSOR, SENSORS
from mav_nav.task.env import check_history
from mav_nav.task.reward import ProximityPenalty
from mav_nav.task.task_settings import DEFAULT_HISTORY, TaskSettings
from mav_nav.experiment.training import DEFAULT_ENVS
from mav_nav.sim.worlds import COLLISION_DISTANCE


def resume_conflicts(args: argparse.Namespace, stored: dict) -> list[str]:
    """The ``train`` flags given with ``--resume`` that disagree with the stored run's
    ``progress.json`` (``stored``): a resumed run keeps the settings it was started with."""
    config, kept = stored["config"], TaskSettings.of_record(stored)
    given = {
        "--agent": (args.agent, stored["agent"]), "--seed": (args.seed, config["seed"]),
        "--backend": (args.backend, config["backend"]), "--time-steps": (args.time_steps, config["time_steps"]),
        "--gradient-steps": (args.gradient_steps, config["gradient_steps"]), "--envs": (args.envs, stored["num_envs"]),
        "--max-steps": (args.max_steps, stored["max_steps"]),
        "--history": (None if args.history is None else tuple(args.history), kept.history),
        "--collision-distance": (args.collision_distance, kept.collision_distance),
        "--proximity-penalty": (proximity_penalty(args), kept.proximity_penalty),
        "--privileged-critic": (args.privileged_critic or None, kept.privileged_critic),
        "--obstacle-memory": (args.obstacle_memory or None, kept.obstacle_memory),
        "--sensor": (args.sensor, kept.sensor),
        "--worlds": (args.worlds, [s["world"] for s in stored["stages"]]),
        "--episodes": (args.episodes, [s["episodes"] for s in stored["stages"]]),
    }
    conflicts = [f"{flag} {value} (the run has {kept})" for flag, (value, kept) in given.items()
                 if value is not None and value != kept]
    if args.config:
        for key, value in config_fields(args.config).items():
            if json.loads(json.dumps(config.get(key))) != value:  # compare as JSON: tuples are lists there
                conflicts.append(f"--config's {key}={value!r} (the run has {config.get(key)!r})")
    return conflicts


def config_fields(path: Path) -> dict:
    """The AgentConfig fields of a ``--config`` file; one that is missing or not a JSON object
    exits naming it."""
    try:
        fields = json.loads(path.read_text())
    except FileNotFoundError:
        raise SystemExit(f"--config {path}: no such file") from None
    except json.JSONDecodeError as error:
        raise SystemExit(f"--config {path}: not valid JSON ({error})") from error
    if not isinstance(fields, dict):
        raise SystemExit(f"--config {path} must hold a JSON object of AgentConfig fields, got a {type(fields).__name__}")
    return fields


def proximity_penalty(args: argparse.Namespace) -> ProximityPenalty | None:
    """``--proximity-penalty WEIGHT BAND`` (and ``--proximity-in-plane``) as a :class:`ProximityPenalty`
    (``None`` when not given),
    checked against the command's ``--collision-distance`` (default Table I's); a bad one exits
    naming the flag."""
    if args.proximity_penalty is None:
        if args.proximity_in_plane:
            raise SystemExit("--proximity-in-plane measures a --proximity-penalty WEIGHT BAND: give one")
        return None
    weight, band = args.proximity_penalty
    distance = COLLISION_DISTANCE if args.collision_distance is None else args.collision_distance
    try:
        return ProximityPenalty(weight, band, over_pillars=not args.proximity_in_plane).check(distance)
    except ValueError as error:
        raise SystemExit(f"--proximity-penalty {weight:g} {band:g}: {error}") from None


def task_settings(args: argparse.Namespace) -> TaskSettings:
    """The :class:`TaskSettings` of ``train``'s or ``sweep``'s flags (the task's where a flag is
    not given); a bad one exits naming its flag."""
    try:
        history = check_history(DEFAULT_HISTORY if args.history is None else args.history)
    except ValueError as error:
        raise SystemExit(f"--history: {error}") from None
    return TaskSettings(history=history,
                        collision_distance=COLLISION_DISTANCE if args.collision_distance is None else args.collision_distance,
                        proximity_penalty=proximity_penalty(args), privileged_critic=args.privileged_critic,
                        obstacle_memory=args.obstacle_memory, sensor=args.sensor or DEFAULT_SENSOR)


def _train(args: argparse.Namespace) -> None:
    from mav_nav.task.env import DEFAULT_MAX_STEPS
    from mav_nav.experiment.training import CURRICULUM, RunInUseError, Stage, agent_config, train

    progress = args.out / "progress.json"
    if args.resume and not progress.exists():  # else it would start a fresh run where one was expected
        raise SystemExit(f"--resume: {args.out} holds no run to resume (no progress.json); "
                         "leave out --resume to start one there")
    if args.resume:
        stored = json.loads(progress.read_text())
        conflicts = resume_conflicts(args, stored)
        if conflicts:
            raise SystemExit(f"{args.out} resumes with the settings it was started with; drop or correct "
                             + "; ".join(conflicts))
        added = []
        for world, episodes in args.add_stage:
            try:
                added.append(Stage(world, _positive_int(episodes)))
            except argparse.ArgumentTypeError as error:
                raise SystemExit(f"--add-stage {world} {episodes}: EPISODES {error}") from None
        stages = [Stage(**s) for s in stored["stages"]] + added
        agent_name, config = stored["agent"], None
    else:
        if args.add_stage:
            raise SystemExit("--add-stage extends a stored run: use it with --resume and the run's --out")
        worlds = args.worlds or [w for w, _ in CURRICULUM]
        episodes = args.episodes or ([e for _, e in CURRICULUM] if not args.worlds else [100] * len(worlds))
        if len(episodes) != len(worlds):
            raise SystemExit(f"--episodes needs one count per world: {len(worlds)} worlds, {len(episodes)} counts")
        stages = [Stage(w, e) for w, e in zip(worlds, episodes)]
        extra = config_fields(args.config) if args.config else {}
        agent_name = args.agent or "hddpg"
        try:
            config = agent_config(agent_name, **extra).replace(
                **{k: v for k, v in (("backend", args.backend), ("time_steps", args.time_steps), ("seed", args.seed),
                                     ("gradient_steps", args.gradient_steps)) if v is not None})
        except (TypeError, ValueError) as error:  # AgentConfig's checks name the field; a TypeError is a JSON value's type
            raise SystemExit(f"agent config: {error}") from error
    try:
        agent = train(args.out, agent_name, config, stages,
                      num_envs=args.envs or DEFAULT_ENVS, max_steps=args.max_steps or DEFAULT_MAX_STEPS,
                      resume=args.resume, checkpoint_seconds=args.checkpoint_seconds, progress_bar=not args.no_progress,
                      restart_noise=args.restart_noise or None,
                      # a resumed run keeps its own: resume_conflicts refused any other
                      settings=None if args.resume else task_settings(args))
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
            s = evaluate(checkpoint, world, out, pairs=args.pairs, seed=args.seed, history=args.history)
            means = ("no mean path or speed (no success)" if s["mean_path_length"] is None else
                     f"mean path {s['mean_path_length']:.2f} m, mean speed {s['mean_speed']:.3f} m/s")
            print(f"{Path(checkpoint).name} on {world}: success {100 * s['success_rate']:.1f} % "
                  f"(collision {100 * s['collision_rate']:.1f} %, out of bounds {100 * s['out_of_bounds_rate']:.1f} %, "
                  f"timeout {100 * s['truncated_rate']:.1f} %), {means} over {s['episodes']} pairs")


def _export(args: argparse.Namespace) -> None:
    from spikerl.deploy import deployment_metadata, save_nir

    from spikerl.agents import load_agent

    agent = load_agent(args.checkpoint)
    if not agent.spiking:
        raise SystemExit(f"{args.checkpoint} holds an ANN actor; only spiking actors export to NIR")
    metadata = deployment_metadata(agent.config.time_steps, agent.normalizer, agent.action_map)
    save_nir(agent.actor.net, args.out, dt=args.dt, metadata=metadata)
    print(f"wrote {args.out}: {list(agent.actor.net.sizes)} TS-LIF network, T = {agent.config.time_steps}, dt = {args.dt} s")


def collect_observations(checkpoint: str | Path, world: str, pairs: int, seed: int = 0) -> np.ndarray:
    """Observations met while flying ``checkpoint``'s policy over the first ``pairs`` stored pairs
    (one per control step of each episode while it runs)."""
    from mav_nav.task.batched import evaluate_pairs
    from mav_nav.experiment.training import EvaluationPolicy, load_for_inference, observation_settings
    from mav_nav.sim.worlds import load_pairs

    stored = load_pairs(world)
    if pairs > len(stored):  # a slice would fly fewer and the count reported would be wrong
        raise ValueError(f"pairs must be at most the {len(stored)} stored pairs of world {world!r}, got {pairs}")
    seen: list[np.ndarray] = []  # only the running episodes': an ended one repeats its last observation
    evaluate_pairs(EvaluationPolicy(load_for_inference(checkpoint), seed), world, stored[:pairs],
                   env_kwargs=observation_settings(checkpoint), observe=seen.append)
    return np.concatenate(seen)


def energy_rows(checkpoints: Sequence[str | Path], observations: np.ndarray, seed: int = 0) -> list[dict]:
    """One row per checkpoint: SOPs (spiking) or MACs (ANN) and energy per inference."""
    from spikerl.coding import uniform_encode
    from spikerl.deploy import HOROWITZ_45NM_MAC_PJ, ann_macs, energy_report

    from spikerl.agents import load_agent

    rows = []
    for checkpoint in checkpoints:
        agent = load_agent(checkpoint)
        states = agent._states(observations)
        if agent.spiking:
            spikes = uniform_encode(states, agent.config.time_steps, torch.Generator().manual_seed(seed))
            report = energy_report(agent.actor.net, spikes)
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
    from mav_nav.experiment.sweep import grid, run_sweep

    cells = grid(args.agents, args.backends, args.time_steps, args.seeds)
    extra = (["--envs", str(args.envs)] + (["--config", str(args.config)] if args.config else [])
             + (["--restart-noise"] if args.restart_noise else []))
    status = run_sweep(cells, args.root, workers=args.workers, train_extra=extra, worlds=args.worlds, threads=args.threads,
                       pairs=args.pairs, settings=task_settings(args))
    failed = sorted(name for name, code in status.items() if code != 0)
    print(f"[sweep] {len(status) - len(failed)} of {len(status)} cells complete" + (f"; failed: {failed}" if failed else ""))
    if failed:
        raise SystemExit(1)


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

    run_demo(args.out, pairs=args.pairs)


def _ship(args: argparse.Namespace) -> None:
    from mav_nav.experiment.demo import POLICY_DIR
    from mav_nav.experiment.training import curriculum_finished
    from spikerl.agents import load_agent

    progress = json.loads((args.run_dir / "progress.json").read_text())
    if not curriculum_finished(progress):
        raise SystemExit(f"{args.run_dir} has finished {len(progress['completed'])} of {len(progress['stages'])} stages; "
                         "ship a finished run")
    agent = load_agent(args.run_dir / "checkpoint.pt")
    out = args.out or POLICY_DIR / f"{args.run_dir.name}.pt"
    agent.save_policy(out)
    records_path = out.parent / "policies.json"
    records = json.loads(records_path.read_text()) if records_path.is_file() else {}
    config, settings = progress["config"], TaskSettings.of_record(progress)
    records[out.name] = {
        "agent": progress["agent"], "backend": config["backend"] if agent.spiking else None,
        "time_steps": config["time_steps"] if agent.spiking else None, "seed": config["seed"],
        "command": args.command_line, "num_envs": progress["num_envs"], **settings.record(),
        "training_minutes": round(sum(s["seconds"] for s in progress["completed"]) / 60, 1),
        "episodes": agent.num_episodes, "steps": agent.num_timesteps, "updates": agent.num_updates,
        "stages": [{k: s[k] for k in ("world", "episodes", "seconds")} for s in progress["completed"]],
    }
    atomic_write_json(records, records_path)
    print(f"wrote {out} ({out.stat().st_size / 1e6:.1f} MB) and its record in {records_path}")


def _training_collision_distance(text: str) -> float:
    """argparse type of ``--collision-distance``: :func:`check_collision_distance`'s rule."""
    from mav_nav.task.task_settings import check_collision_distance

    try:
        return check_collision_distance(float(text))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of metres >= {COLLISION_DISTANCE}, got {text!r}") from None


def _seconds(text: str) -> float:
    """argparse type of a wall time: a finite number of seconds >= 0."""
    try:
        value = float(text)
    except ValueError:
        value = math.nan
    if not (math.isfinite(value) and value >= 0):
        raise argparse.ArgumentTypeError(f"must be a finite number of seconds >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    """argparse type of a count: argparse names the flag in front of the message."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be an int >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be an int >= 1, got {value}")
    return value


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of ``python -m mav_nav``."""
    parser = argparse.ArgumentParser(prog="python -m mav_nav", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true",
                        help="show the full traceback of a refused command instead of its one-line error")
    sub = parser.add_subparsers(dest="command", required=True)

    p = sub.add_parser("train", help="train HDDPG or DDPG through the curriculum (resumable)")
    p.add_argument("--agent", choices=["hddpg", "ddpg"], default=None, help="default hddpg")
    p.add_argument("--backend", default=None, help="spiking backend (stbp, bptt, slayer, ...); default from the config")
    p.add_argument("--time-steps", type=_positive_int, default=None, help="T of the spiking actor; default from the config (5)")
    p.add_argument("--seed", type=int, default=None, help="default: the config's (0)")
    p.add_argument("--config", type=Path, help="JSON file of AgentConfig fields laid over configs/neuro_planner.json")
    p.add_argument("--worlds", nargs="+", help="worlds (names or JSON paths) to train on in order "
                                                "(default: the curriculum train-1..4)")
    p.add_argument("--episodes", type=_positive_int, nargs="+", help="episodes per world (default 100 200 300 400)")
    p.add_argument("--envs", type=_positive_int, default=None,
                   help=f"simulators stepped together (vector env; default {DEFAULT_ENVS})")
    p.add_argument("--max-steps", type=_positive_int, default=None,
                   help="agent steps before an episode is truncated (default 1200)")
    p.add_argument("--gradient-steps", type=_positive_int, default=None, help="gradient updates per vector step")
    p.add_argument("--checkpoint-seconds", type=_seconds, default=300.0,
                   help="seconds between periodic checkpoints (0: after every step)")
    p.add_argument("--restart-noise", action="store_true",
                   help="start the exploration noise's schedule over at every stage (a resumed run keeps its setting)")
    p.add_argument("--history", type=int, nargs="*", default=None, metavar="K",
                   help="append the observations of K steps before (default 10 20 40, not in the paper; "
                        "--history alone: the paper's memoryless state; a resumed run keeps its setting)")
    p.add_argument("--collision-distance", type=_training_collision_distance, default=None, metavar="M",
                   help=f"end training episodes at M metres from an obstacle (default Table I's {COLLISION_DISTANCE}; "
                        "larger trains a safety margin; evaluation always uses Table I's)")
    p.add_argument("--proximity-penalty", type=float, nargs=2, default=None, metavar=("WEIGHT", "BAND"),
                   help="add a cost to the training reward for every step within BAND metres of an obstacle: WEIGHT "
                        "at the collision distance, falling linearly to 0 at BAND (not in the paper; default none; "
                        "a resumed run keeps its setting)")
    p.add_argument("--proximity-in-plane", action="store_true",
                   help="measure the proximity penalty's distance as the Fig. 6 judgment does, in the xy plane to "
                        "the obstacles at the MAV's height (default: in 3D to every pillar, so flying just over one "
                        "costs too)")
    p.add_argument("--privileged-critic", action="store_true",
                   help="let the critic see the obstacles all round the MAV (an "
                        "asymmetric critic, not in the paper; the actor still sees the observation alone; a resumed "
                        "run keeps its setting)")
    p.add_argument("--obstacle-memory", action="store_true",
                   help="append to the actor's observation the nearest obstacle per 45° sector among those the "
                        "episode's depth images showed (not in the paper; a resumed run keeps its setting)")
    p.add_argument("--sensor", choices=sorted(SENSORS), default=None,
                   help=f"the depth camera (default {DEFAULT_SENSOR!r}: eq. 1 over the effective pixels of Gazebo's "
                        f"Kinect, 0.4-3 m; {OLD_SENSOR!r}: every pixel, misses at 10 m, the sensor of earlier runs; "
                        "a resumed run keeps its setting)")
    p.add_argument("--out", type=Path, required=True, help="run directory")
    p.add_argument("--resume", action="store_true",
                   help="continue the run in --out where it stopped, with its own settings (other flags must agree)")
    p.add_argument("--add-stage", nargs=2, action="append", default=[], metavar=("WORLD", "EPISODES"),
                   help="with --resume: append a stage of EPISODES episodes on WORLD to the run's curriculum "
                        "(repeatable); a finished run trains on")
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.set_defaults(run=_train)

    p = sub.add_parser("sweep", help="train and evaluate the grid agent x backend x T x seed, in parallel, resumably")
    p.add_argument("--agents", nargs="+", choices=["hddpg", "ddpg"], default=["ddpg", "hddpg"])
    p.add_argument("--backends", nargs="+", default=["stbp-compiled", "bptt", "slayer-compiled"],
                   help="spiking backends (a compiled one computes its eager twin's gradient, faster)")
    p.add_argument("--time-steps", type=_positive_int, nargs="+", default=[5, 10, 15, 20, 25])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    p.add_argument("--workers", type=_positive_int, default=2, help="cells trained at the same time")
    p.add_argument("--threads", type=_positive_int, default=None, help="torch threads per cell (default: cores // workers)")
    p.add_argument("--envs", type=_positive_int, default=DEFAULT_ENVS, help="vector envs per cell")
    p.add_argument("--config", type=Path, help="JSON file of AgentConfig fields for every cell")
    p.add_argument("--restart-noise", action="store_true", help="every cell restarts its exploration noise at each stage")
    p.add_argument("--history", type=int, nargs="*", default=None, metavar="K", help="every cell's observation history (see train)")
    p.add_argument("--collision-distance", type=_training_collision_distance, default=None, metavar="M",
                   help="every cell's training collision distance (see train)")
    p.add_argument("--proximity-penalty", type=float, nargs=2, default=None, metavar=("WEIGHT", "BAND"),
                   help="every cell's proximity penalty in the training reward (see train)")
    p.add_argument("--proximity-in-plane", action="store_true", help="every cell's proximity penalty in the plane (see train)")
    p.add_argument("--privileged-critic", action="store_true", help="every cell's critic sees the MAV's surroundings (see train)")
    p.add_argument("--obstacle-memory", action="store_true", help="every cell's actor sees the obstacles its camera has seen (see train)")
    p.add_argument("--sensor", choices=sorted(SENSORS), default=None, help="every cell's depth camera (see train)")
    p.add_argument("--worlds", nargs="*", default=["eval-1", "eval-2", "eval-3"], help="evaluate finished cells here (none: skip)")
    p.add_argument("--pairs", type=_positive_int, default=None, help="evaluate on the first N stored pairs (default: all 100)")
    p.add_argument("--root", type=Path, default=Path("runs"), help="directory of the cells' run directories")
    p.set_defaults(run=_sweep)

    p = sub.add_parser("plot", help="Figs. 8-13 and the results table from run directories or a results digest")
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

    p = sub.add_parser("demo", help="evaluate the shipped HDDPG-STBP T=5 and DDPG policies (the main job)")
    p.add_argument("--pairs", type=_positive_int, default=None, help="use only the first N stored pairs (default: all 100)")
    p.add_argument("--out", type=Path, default=Path("demo-output"), help="directory for evaluations and figures")
    p.set_defaults(run=_demo)

    p = sub.add_parser("ship", help="write a finished run's policy as a small file and record how it was made")
    p.add_argument("--run", dest="run_dir", type=Path, required=True, help="a finished run directory")
    p.add_argument("--out", type=Path, help="policy file (default: the package's policies/<run name>.pt)")
    p.add_argument("--command-line", required=True, help="the train command that made the run, for the record")
    p.set_defaults(run=_ship)

    p = sub.add_parser("evaluate", help="evaluate checkpoints on the stored start/goal pairs")
    p.add_argument("--checkpoint", nargs="+", required=True)
    p.add_argument("--worlds", nargs="+", default=["eval-1", "eval-2", "eval-3"], help="evaluation worlds (default: all three)")
    p.add_argument("--pairs", type=_positive_int, default=None, help="use only the first N stored pairs (default: all 100)")
    p.add_argument("--seed", type=int, default=0, help="seed of the spiking encoder")
    p.add_argument("--history", type=int, nargs="*", default=None, metavar="K",
                   help="the observation history the checkpoints were trained with (default: their run's progress.json)")
    p.add_argument("--out", type=Path, required=True, help="directory for episodes-<world>.jsonl and summary-<world>.json")
    p.set_defaults(run=_evaluate)

    p = sub.add_parser("export", help="export a spiking actor to a NIR graph (HDF5)")
    p.add_argument("--checkpoint", required=True)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--dt", type=float, default=1e-3, help="seconds per network time step in the NIR graph")
    p.set_defaults(run=_export)

    p = sub.add_parser("energy", help="SOP/MAC energy estimate on real observations from an evaluation world")
    p.add_argument("--checkpoint", nargs="+", required=True, help="spiking and/or ANN checkpoints; the first flies")
    p.add_argument("--world", default="eval-1")
    p.add_argument("--pairs", type=_positive_int, default=10, help="stored pairs to fly for observations")
    p.add_argument("--seed", type=int, default=0)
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
