"""Run directories → one small JSON digest → the tables of the paper's Sec. IV.

The digest (``results.json``) is everything the figures and tables need and nothing more: per
run, its identity, the code it trained with, the wall time and size of each curriculum stage, the episode returns averaged
over windows (Fig. 8's "average reward"), the evaluation summaries, and a few success and failure
trajectories thinned out for plotting. It is small enough to commit, so figures can be redrawn
without the run directories or any retraining.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Iterable, Optional, Sequence

import numpy as np

from spikerl import backends

from mav_nav.experiment.provenance import training_code
from mav_nav.experiment.sb3_baseline import SB3_AGENT
from mav_nav.experiment.spec import CURRICULUM, DEFAULT_PRESET, SPIKING_AGENTS, RunSpec, resolve
from mav_nav.experiment.training import CODE_KEY, curriculum_finished, episode_rows, run_progress, run_spec, stage_episodes
from mav_nav.sim.camera import DEFAULT_SENSOR, OLD_SENSOR
from mav_nav.sim.worlds import COLLISION_DISTANCE
from mav_nav.task.task_settings import DEFAULT_HISTORY, VZ_MAX, TaskSettings

# The paper's success rates (Sec. IV-C, Fig. 10), in %: the text gives these and no distances or
# speeds (Fig. 11 is not reproduced in the source we have). "best" is the best T of that method.
PAPER_SUCCESS: dict[str, dict[str, float]] = {
    "eval-1": {"DDPG": 82.0, "HDDPG-STBP (best T)": 86.3},
    "eval-2": {"DDPG": 77.0, "HDDPG-STBP (best T)": 82.3, "HDDPG-SLAYER (best T)": 81.0},
}
REWARD_WINDOW = 10  # episodes per point of a reward curve
TRAJECTORIES_KEPT = 8  # per run, world and outcome (success / failure)
TRAJECTORY_STRIDE = 10  # keep every 10th sample (1 s apart at 10 Hz)


def method_label(agent: str, backend: Optional[str]) -> str:
    """``DDPG``, ``SB3-TD3`` or ``HDDPG-<BACKEND>``; a fused backend (an old ``-compiled`` name) is named after the gradient it computes."""
    if agent == SB3_AGENT:
        return "SB3-TD3"
    if agent.lower() == "ddpg" or backend is None:
        return "DDPG"
    return f"HDDPG-{backend.split('-')[0].upper()}"


def _read_jsonl(path: Path) -> list[dict]:
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def _windowed(values: Sequence[float], window: int) -> list[float]:
    return [float(np.mean(values[i:i + window])) for i in range(0, len(values), window)]


def _kept_trajectories(episodes: list[dict], success: bool) -> list[dict]:
    chosen = [e for e in episodes if (e["outcome"] == "success") == success][:TRAJECTORIES_KEPT]
    return [{"index": e["index"], "outcome": e["outcome"], "start": e["start"], "goal": e["goal"],
             "xyz": [[round(v, 2) for v in row[:3]] for row in e["trajectory"][::TRAJECTORY_STRIDE] + e["trajectory"][-1:]]} for e in chosen]


def run_label(method: str, setup: str) -> str:
    """A method's name in tables and legends, with its variant (departures) in parentheses."""
    return method + (f" ({setup})" if setup else "")


# How a run's sensor departs from the task's, in the digest's words.
SENSOR_LABELS = {OLD_SENSOR: "old sensor: all pixels, misses at 10 m", "kinect-far-5": "far cutoff 5 m",
                 "kinect-far-10": "far cutoff 10 m", "kinect-2x6": "2 × 6 depth patches",
                 "kinect-1x12": "1 × 12 depth patches"}

# Fields that name a run's cell rather than its setup: not a departure from the task's config.
CELL_FIELDS = {"seed", "backend", "time_steps", "log_interval", "check_inputs", "compile", "device"}  # same maths
# Fields added after runs were made that those runs had anyway, by construction (before the
# option existed every gradient went through the reset, and every update was DDPG's, unscaled).
IMPLIED_BEFORE_THE_FIELD = {"detach_reset": False, "twin_critics": False, "target_noise_std": 0.0,
                            "target_noise_clip": 0.25, "policy_delay": 1, "invert_gradients": False}


def code_note(records: Sequence[dict]) -> str:
    """How the code a run trained on reads in its row: ``"code of <revision>"``
    (:func:`~mav_nav.experiment.provenance.training_code`), or ``""`` for a run trained before runs
    recorded their code."""
    revision = training_code(records)
    return f"code of {revision}" if revision else ""


def run_setup(run: dict) -> str:
    """A digest entry's setup as its row names it: its variant and the revision of its code.
    Every table, figure and study groups runs by it, so runs of different code are never averaged."""
    return ", ".join(filter(None, (run["variant"], code_note(run.get(CODE_KEY, [])))))  # digests older than the key have none


def spec_variant(spec: RunSpec) -> str:
    """:func:`variant` of a run spec."""
    return variant(spec.agent, spec.config.to_dict(), spec.num_envs, spec.restart_noise,
                   [{"world": s.world, "episodes": s.episodes} for s in spec.curriculum], spec.task)


def variant(agent: str, config: dict, num_envs: int, restart_noise: bool = False,
            stages: Optional[Sequence[dict]] = None, settings: TaskSettings = TaskSettings()) -> str:
    """How a run's setup departs from the task preset's (``""`` when it does not), e.g.
    ``"surrogate=rectangular"``: runs of different variants are never averaged together.
    ``stages`` (default: the task's curriculum) names another curriculum; ``settings`` are the
    run's task settings (:class:`~mav_nav.task.task_settings.TaskSettings`)."""
    task_preset = resolve(DEFAULT_PRESET, {"agent": agent})
    reference = task_preset.config.to_dict()
    config = IMPLIED_BEFORE_THE_FIELD | config
    if agent not in SPIKING_AGENTS:  # an ANN actor: the spiking fields do not shape it
        reference |= {k: config[k] for k in ("surrogate", "detach_reset", "decay_current", "decay_voltage",
                                             "threshold", "observation_population", "action_population") if k in config}
    elif backends.own_surrogate(config["backend"]) is not None:
        reference["surrogate"] = config.get("surrogate")  # SLAYER's gradient brings its own; the neuron's is unused
    # a run older than a config field has no value for it (shown as None), which is a departure too
    changed = [f"{k}={config.get(k)}" for k in sorted(reference) if k not in CELL_FIELDS and config.get(k) != reference[k]]
    if num_envs != task_preset.num_envs:
        changed.append(f"envs={num_envs}")
    if restart_noise:
        changed.append("noise restarted each stage")
    history, penalty = settings.history, settings.proximity_penalty
    if history != DEFAULT_HISTORY:
        changed.append(f"history {'/'.join(map(str, history))} steps" if history else "the paper's memoryless state")
    if settings.collision_distance != COLLISION_DISTANCE:
        changed.append(f"trained to a {settings.collision_distance:g} m collision distance")
    if settings.collision_rule != "face":
        changed.append(f"collision rule {settings.collision_rule}")
    if penalty is not None:
        changed.append(("" if penalty.over_pillars else "in-plane ") + f"proximity penalty {penalty.weight:g} within {penalty.band:g} m")
    if settings.obstacle_memory:
        changed.append("obstacle memory")
    if settings.privileged_critic:
        changed.append("privileged critic")
    if settings.action_map != "eq7":
        changed.append("one rate per velocity (box action map)")
    if settings.vz_limit != VZ_MAX:
        changed.append(f"v_z within ±{settings.vz_limit:g} m/s")
    if settings.sensor != DEFAULT_SENSOR:
        changed.append(SENSOR_LABELS.get(settings.sensor, f"sensor {settings.sensor}"))
    if stages is not None and [(s["world"], s["episodes"]) for s in stages] != [(s.world, s.episodes) for s in CURRICULUM]:
        changed.append("curriculum " + " + ".join(f"{Path(s['world']).stem} x{s['episodes']}" for s in stages))
    return ", ".join(changed)


def digest_evaluation(eval_dir: str | Path) -> tuple[dict, dict]:
    """Per world evaluated in ``eval_dir`` (``evaluate``'s output): its summary, and kept trajectories."""
    eval_dir = Path(eval_dir)
    evaluation, trajectories = {}, {}
    for summary_path in sorted(eval_dir.glob("summary-*.json")):
        summary = json.loads(summary_path.read_text())
        if summary.get("collision_rule", "face") != summary.get("trained_collision_rule", "face"):
            continue  # a study's re-judgment under another rule is not the run's evaluation
        world = summary["world"]
        evaluation[world] = {key: summary[key] for key in ("episodes", "success_rate", "collision_rate",
                                                           "out_of_bounds_rate", "truncated_rate", "mean_path_length",
                                                           "mean_speed")}
        episodes = _read_jsonl(eval_dir / f"episodes-{world}.jsonl")
        trajectories[world] = {"success": _kept_trajectories(episodes, True), "failure": _kept_trajectories(episodes, False)}
    return evaluation, trajectories


def digest_run(run_dir: str | Path) -> dict:
    """The digest entry of one run directory (see the module docstring)."""
    run_dir = Path(run_dir)
    spec, progress = run_spec(run_dir), run_progress(run_dir)
    config = spec.config.to_dict()
    spiking = spec.agent in SPIKING_AGENTS
    stages = []
    for stage, rows in zip(progress["completed"], stage_episodes(episode_rows(run_dir), progress)):
        entry = {key: stage[key] for key in ("world", "episodes", "seconds", "steps_at_end", "updates_at_end")}
        entry["reward_curve"] = _windowed([r["return"] for r in rows], REWARD_WINDOW)
        if rows and all("success" in r for r in rows):  # runs logged before episode rows carried it have none
            entry["success_curve"] = _windowed([float(r["success"]) for r in rows], REWARD_WINDOW)
        stages.append(entry)
    evaluation, trajectories = digest_evaluation(run_dir / "eval")
    return {
        "run": run_dir.name, "agent": spec.agent, "method": method_label(spec.agent, config["backend"] if spiking else None),
        "variant": spec_variant(spec), "sensor": spec.task.sensor, "collision_rule": spec.task.collision_rule,
        "backend": config["backend"] if spiking else None, "time_steps": config["time_steps"] if spiking else None,
        "seed": config["seed"], "num_envs": spec.num_envs, "gradient_steps": config["gradient_steps"],
        "finished": curriculum_finished(run_dir), "stages": stages,
        "training_seconds": float(sum(s["seconds"] for s in progress["completed"])),
        "code": progress.get(CODE_KEY, []),  # empty: trained before runs recorded their code
        "evaluation": evaluation, "trajectories": trajectories,
    }


def run_identity(run: dict) -> tuple:
    """What one digest entry stands for: its method, variant, T, seed and the code it started on
    (run directories of different roots share names, e.g. ``hddpg-stbp-compiled-T5-s0``, so the
    name is not it; a run retrained on new code is another run, one trained further is not)."""
    return run["method"], run["variant"], run["time_steps"] or 0, run["seed"], code_note(run.get(CODE_KEY, [])[:1])


def _digest_of(runs: list[dict]) -> dict:
    return {"runs": sorted(runs, key=run_identity), "paper_success": PAPER_SUCCESS}


def digest(run_dirs: Iterable[str | Path]) -> dict:
    """The digest of several run directories, with the paper's numbers alongside."""
    runs = [digest_run(d) for d in run_dirs]
    if not runs:
        raise ValueError("run_dirs must name at least one training run directory")
    return _digest_of(runs)


def merge_digests(result: dict, added: dict) -> tuple[dict, list[dict]]:
    """``result`` with ``added``'s runs in it, and the runs of ``result`` they replaced.

    A run of ``added`` replaces the one of ``result`` with the same :func:`run_identity` (a run
    trained further, or trained again on the same code); every other run of ``result`` is kept. This is how a
    digest grows across sessions whose run directories did not survive.
    """
    new = {run_identity(run) for run in added["runs"]}
    if len(new) != len(added["runs"]):
        raise ValueError("added must hold each method, variant, T, seed and code once")
    replaced = [run for run in result["runs"] if run_identity(run) in new]
    kept = [run for run in result["runs"] if run_identity(run) not in new]
    return _digest_of(kept + added["runs"]), replaced


def add_to_digest(run_dirs: Iterable[str | Path], path: str | Path) -> tuple[dict, list[dict]]:
    """Digest ``run_dirs`` into the digest at ``path`` (:func:`merge_digests`); returns the merged
    digest and the runs it replaced. Nothing is written: the caller writes the digest once it
    has checked what it draws from it."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"path must be an existing results digest to add runs to, got {str(path)!r}")
    return merge_digests(json.loads(path.read_text()), digest(run_dirs))


def select_variants(result: dict, variants: Sequence[str]) -> dict:
    """The digest with the task config's runs and those of the named ``variants`` only.

    A variant is named as the tables print it inside the parentheses, e.g. ``"the paper's
    memoryless state"``; no name keeps the task config's runs alone. Figures drawn from the
    selection stay legible when a digest holds many variants.
    """
    known = sorted({run["variant"] for run in result["runs"] if run["variant"]})
    unknown = [v for v in variants if v not in known]
    if unknown:
        raise ValueError(f"variants must be among the digest's {known}; got {unknown}")
    wanted = {"", *variants}
    return {**result, "runs": [run for run in result["runs"] if run["variant"] in wanted]}


def _mean_std(values: Sequence[float]) -> tuple[float, float, int]:
    values = [v for v in values if v is not None and np.isfinite(v)]
    if not values:
        return float("nan"), float("nan"), 0
    # the sample std (ddof 1): over 2-3 seeds the population std would understate the spread
    return float(np.mean(values)), float(np.std(values, ddof=1)) if len(values) > 1 else 0.0, len(values)


def evaluated_worlds(result: dict) -> list[str]:
    """The worlds that every finished and evaluated run of the digest was evaluated on, in name
    order: one run evaluated on one more world does not drop the others from the tables."""
    evaluated = [set(run["evaluation"]) for run in result["runs"] if run["finished"] and run["evaluation"]]
    return sorted(set.intersection(*evaluated)) if evaluated else []


def _pairs_note(run: dict, worlds: Sequence[str], full: dict[str, int]) -> str:
    """How a run's evaluation falls short of the most pairs any run flew per world (``""`` if not)."""
    return ", ".join(f"{w} on {run['evaluation'][w]['episodes']} pairs" for w in worlds
                     if run["evaluation"][w]["episodes"] < full[w])


def method_rows(result: dict, worlds: Optional[Sequence[str]] = None) -> list[dict]:
    """Mean and std over seeds per (method, T, setup: :func:`run_setup`) of the finished runs
    evaluated on all ``worlds`` (default: :func:`evaluated_worlds`). Runs evaluated on fewer pairs
    than the most any run of the digest flew on a world are grouped apart, the shortfall named in
    the row's variant."""
    worlds = evaluated_worlds(result) if worlds is None else worlds
    chosen = [run for run in result["runs"] if run["finished"] and all(w in run["evaluation"] for w in worlds)]
    full = {w: max(run["evaluation"][w]["episodes"] for run in chosen) for w in worlds} if chosen else {}
    groups: dict[tuple[str, Optional[int], str], list[dict]] = {}
    for run in chosen:
        setup = ", ".join(filter(None, (run_setup(run), _pairs_note(run, worlds, full))))
        groups.setdefault((run["method"], run["time_steps"], setup), []).append(run)
    rows = []
    for (method, t, setup), runs in sorted(groups.items(), key=lambda kv: (kv[0][0] != "DDPG", kv[0][0], kv[0][2], kv[0][1] or 0)):
        row = {"method": method, "time_steps": t, "variant": setup, "seeds": sorted(r["seed"] for r in runs),
               "training_minutes": _mean_std([r["training_seconds"] / 60 for r in runs])}
        for w in worlds:
            row[w] = {key: _mean_std([r["evaluation"][w][key] for r in runs])
                      for key in ("success_rate", "mean_path_length", "mean_speed")}
        rows.append(row)
    return rows


def _cell(stat: tuple[float, float, int], scale: float = 1.0, digits: int = 1) -> str:
    mean, std, n = stat
    if n == 0:
        return "–"
    return f"{scale * mean:.{digits}f} ± {scale * std:.{digits}f}" if n > 1 else f"{scale * mean:.{digits}f}"


def markdown_table(result: dict, worlds: Optional[Sequence[str]] = None) -> str:
    """The README's results table: success %, distance m and speed m/s per world, training minutes."""
    worlds = evaluated_worlds(result) if worlds is None else worlds
    header = ["method", "T", "seeds"]
    for w in worlds:
        header += [f"{w} success %", f"{w} distance m", f"{w} speed m/s"]
    header += ["training min"]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in method_rows(result, worlds):
        label = run_label(row["method"], row["variant"])
        cells = [label, str(row["time_steps"] or "–"), ",".join(map(str, row["seeds"]))]
        for w in worlds:
            cells += [_cell(row[w]["success_rate"], 100), _cell(row[w]["mean_path_length"], digits=2),
                      _cell(row[w]["mean_speed"], digits=2)]
        cells.append(_cell(row["training_minutes"], digits=0))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)
