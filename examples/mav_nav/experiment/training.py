"""Curriculum training and evaluation of HDDPG / DDPG on the MAV task (Sec. IV-A of the paper).

A run directory holds everything a run needs to continue: ``checkpoint.pt`` (the latest agent,
rewritten atomically every few minutes and at every stage end), ``stage-<k>-<world name>.pt`` (the
agent at the end of stage k, without its replay buffer), ``spec.json`` (the run's :class:`~mav_nav.experiment.spec.RunSpec`, which every checkpoint also
embeds), ``progress.json`` (stages done, episode counts and wall time per stage), ``metrics.jsonl`` (the agent's per-episode and training rows) and
``train.lock`` (held by the process training the run; see :func:`hold_run_dir`). ``progress.json``'s
``code`` lists the code each start and resume ran (:func:`~mav_nav.experiment.provenance.code_version`,
with the first episode it trained), as does every checkpoint's metadata. ``checkpoint.pt`` also
records the stages done and the episode the next began at, as in the ``progress.json`` written
after it (:data:`PROGRESS_METADATA_KEY`): a resume holds spec.json and progress.json to their
checkpoint and refuses a run directory edited since (:func:`train`).
"""

from __future__ import annotations

import fcntl
import json
import math
import numbers
import os
import sys
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from tqdm.auto import tqdm

from spikerl.agents import DDPG, HDDPG, ActorCriticAgent, AgentConfig, load_agent
from spikerl.agents.checkpoint import (atomic_write, atomic_write_json, checkpoint_metadata, checkpoint_record,
                                      remove_stale_temporaries)
from spikerl.agents.metrics import truncate_metrics
from spikerl.coding import BoxActionMap
from spikerl.validation import check_int

from mav_nav.experiment.provenance import code_version
from mav_nav.experiment.sb3_baseline import SB3_AGENT, SB3TD3
from mav_nav.experiment.spec import RunSpec, resolve, spec_from_progress
from mav_nav.sim.worlds import load_pairs, load_world
from mav_nav.task.action_map import NeuroPlannerVelocityMap
from mav_nav.task.batched import EpisodeOutcome, evaluate_pairs, summarize
from mav_nav.task.collision import check_collision_rule
from mav_nav.task.pieces import critic_observation_space, make_env
from mav_nav.task.task_settings import TaskSettings

AGENTS: dict[str, type[ActorCriticAgent]] = {"hddpg": HDDPG, "ddpg": DDPG}
Learner = ActorCriticAgent | SB3TD3  # what a run trains: spikerl's agents, or SB3's TD3 as a baseline
SPEC_KEY = "spec"  # the run spec's key in a checkpoint's metadata
SHIPPED_KEY = "shipped"  # a shipped policy's training record (command, wall time, size) in its metadata
CODE_KEY = "code"  # the code a run trained with, in progress.json and in a checkpoint's metadata
PROGRESS_KEYS = ("completed", "stage_start_episode", "stage_seconds", CODE_KEY)  # progress.json's (older ones hold more)


def make_agent(spec: RunSpec) -> Learner:
    """A fresh agent of ``spec`` for the MAV spaces its task settings make, with the paper's eq. 7
    action map (4 rates → 3 velocities); a privileged critic also sees the env's critic
    observation (:mod:`mav_nav.task.surroundings`). The ``sb3-td3`` baseline acts on the
    velocities directly (:mod:`mav_nav.experiment.sb3_baseline`)."""
    env = make_env(spec.curriculum[0].world, **spec.task.evaluation_kwargs(), critic_observation=spec.task.privileged_critic)
    try:
        if spec.agent == SB3_AGENT:
            return SB3TD3.create(env.observation_space, env.action_space, spec.config, spec.num_envs)
        return AGENTS[spec.agent](env.observation_space, env.action_space, spec.config,
                                  action_map=action_map(spec.task, env.action_space),
                                  critic_observation_space=critic_observation_space(env))
    finally:
        env.close()


def action_map(task: TaskSettings, action_space: gym.spaces.Box) -> NeuroPlannerVelocityMap | BoxActionMap:
    """The actor's action map of a run's task settings: eq. 7's 4 rates → (v_xy, v_yaw, v_z)
    (``action_map="eq7"``), or one rate per velocity onto its range in the env's action Box
    (``"box"``); either commands v_z within ±``vz_limit``."""
    if task.action_map == "eq7":
        alpha = NeuroPlannerVelocityMap().alpha
        return NeuroPlannerVelocityMap(alpha=(*alpha[:2], task.vz_limit))
    low, high = action_space.low.copy(), action_space.high.copy()
    low[2], high[2] = -task.vz_limit, task.vz_limit
    return BoxActionMap(low, high, pairs=False)


def _vector_env(world: str, spec: RunSpec) -> SyncVectorEnv:
    # DISABLED autoreset: the agent resets finished sub-envs itself, with seeds from its own RNG
    return SyncVectorEnv([lambda: make_env(world, max_steps=spec.max_steps, **spec.task.env_kwargs())
                          for _ in range(spec.num_envs)], autoreset_mode=AutoresetMode.DISABLED)


def run_spec(run_dir: str | Path) -> RunSpec:
    """The spec of the run in ``run_dir``: its ``spec.json``, or for a run made before specs existed,
    the one its ``progress.json`` implies (:func:`~mav_nav.experiment.spec.spec_from_progress`)."""
    run_dir = Path(run_dir)
    if (run_dir / "spec.json").is_file():
        return RunSpec.read(run_dir / "spec.json")
    if (run_dir / "progress.json").is_file():
        progress = run_progress(run_dir)
        if "agent" not in progress:  # a run made since specs: its settings are in spec.json alone
            raise FileNotFoundError(f"{run_dir / 'spec.json'} is missing, and {run_dir} keeps the run's settings nowhere "
                                    f"else but in its checkpoints; restore it (python -m mav_nav upgrade {run_dir} "
                                    "writes it from the spec checkpoint.pt embeds)")
        try:
            return spec_from_progress(progress)
        except ValueError as error:
            raise ValueError(f"{run_dir / 'progress.json'}: {error}") from None
    raise FileNotFoundError(f"{run_dir} is not a training run directory: it has no spec.json")


def restored_spec(run_dir: str | Path) -> RunSpec:
    """The spec.json that a run directory lacks: for a run made before specs, its progress.json's
    (:func:`~mav_nav.experiment.spec.spec_from_progress`); for a later one, the spec its
    checkpoint.pt embeds (stages a resume appended and was stopped before saving are not in it)."""
    run_dir = Path(run_dir)
    if "agent" in run_progress(run_dir):
        return run_spec(run_dir)
    return checkpoint_spec(run_dir / "checkpoint.pt")


POLICY_RECORDS = "policies.json"  # the index of shipped policies, beside them: file name -> spec and training record


def policy_records(directory: str | Path) -> dict:
    """The :data:`POLICY_RECORDS` index in ``directory`` (``{}`` where it has none), or a ValueError
    naming the file when it is not a JSON object."""
    path = Path(directory) / POLICY_RECORDS
    if not path.is_file():
        return {}
    try:
        records = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON ({error}); repair or remove it") from None
    if not isinstance(records, dict):
        raise ValueError(f"{path} must hold a JSON object of policy file name -> record, got a {type(records).__name__}; "
                         "repair or remove it")
    return records


def run_progress(run_dir: str | Path) -> dict:
    """The run's ``progress.json``: the stages it completed (``completed``, with episode counts,
    steps, updates and wall time each), where the current stage began and its seconds so far.
    A file that is not JSON, or not an object with a list of ``completed`` stages, is refused
    naming it; a resume checks the rest (:func:`progress_problems`)."""
    path = Path(run_dir) / "progress.json"
    try:
        progress = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise ValueError(f"{path} is not valid JSON ({error})") from None
    if not isinstance(progress, dict) or not isinstance(progress.get("completed"), list):
        raise ValueError(f"{path} must hold a JSON object with a list of completed stages, got {_shown(progress)}")
    return progress


def curriculum_finished(run_dir: str | Path, spec: Optional[RunSpec] = None) -> bool:
    """Whether the run in ``run_dir`` has completed every stage of ``spec``'s curriculum (default:
    its own spec's). A run resumed with stages appended (:func:`resume_problems`) is finished only
    once it has trained those too, so a caller about to resume it passes the spec it resumes with."""
    run_dir = Path(run_dir)
    if not (run_dir / "progress.json").is_file():
        return False
    return len(run_progress(run_dir)["completed"]) >= len((spec or run_spec(run_dir)).curriculum)


# Where and how a run computes, not what it computes: a run may resume with others.
EXECUTION_FIELDS = ("config.device", "config.compile")


def resume_problems(stored: RunSpec, given: RunSpec) -> list[str]:
    """How ``given`` differs from the ``stored`` spec of a run it would resume, one entry per field;
    stages appended to the curriculum are allowed (a run may train on), and so are other
    :data:`EXECUTION_FIELDS` (the same maths elsewhere); any other change is not."""
    extends = list(given.curriculum[:len(stored.curriculum)]) == list(stored.curriculum)
    candidate = given.replace(curriculum=stored.curriculum) if extends else given
    execution = {name: candidate.flat()[name] for name in EXECUTION_FIELDS}
    return stored.override(execution).differences(candidate)


# ---------------------------------------------------------------------- what a resume reads back
PROGRESS_METADATA_KEY = "progress"  # a checkpoint's record of the progress.json written after it
# progress.json's record of a completed stage: each key and its JSON type
STAGE_RECORD = {"world": str, "episodes": int, "first_episode": int, "last_episode": int, "steps_at_end": int,
                "updates_at_end": int, "seconds": float}


def progress_problems(progress: dict) -> list[str]:
    """Where a run's ``progress`` (its progress.json, as :func:`run_progress` reads it) is not of the
    form training writes: keys missing, or values of another JSON type."""
    missing = [key for key in PROGRESS_KEYS if key != CODE_KEY and key not in progress]
    if missing:
        return [f"missing keys {missing}"]
    problems = [f"{key} must be {kind}, got {_shown(progress[key])}" for key, kind, ok in (
        ("stage_start_episode", "an int >= 0", _is_count(progress["stage_start_episode"])),
        ("stage_seconds", "a number of seconds >= 0", _is_seconds(progress["stage_seconds"])),
        (CODE_KEY, "a list", isinstance(progress.get(CODE_KEY, []), list))) if not ok]
    for index, stage in enumerate(progress["completed"]):
        if not isinstance(stage, dict) or set(stage) != set(STAGE_RECORD):
            problems.append(f"completed[{index}] must be an object of {list(STAGE_RECORD)}, got {_shown(stage)}")
            continue
        problems += [f"completed[{index}].{key} must be {_KINDS[kind]}, got {_shown(stage[key])}"
                     for key, kind in STAGE_RECORD.items()
                     if not {str: isinstance(stage[key], str), int: _is_count(stage[key]),
                             float: _is_seconds(stage[key])}[kind]]
    return problems


def progress_order_problems(progress: dict, spec: RunSpec) -> list[str]:
    """Where a run's ``progress`` (free of :func:`progress_problems`) does not follow ``spec``'s
    curriculum: completed stages that are not its stages, in order, or episode counts that do not
    follow on from each other."""
    end = 0  # the last episode of the stages before
    for index, stage in enumerate(progress["completed"]):
        name = f"completed[{index}]"
        if index >= len(spec.curriculum) or [stage["world"], stage["episodes"]] != [spec.curriculum[index].world,
                                                                                    spec.curriculum[index].episodes]:
            return [f"{name} is {stage['world']}:{stage['episodes']}, not stage {index + 1} of the spec's curriculum "
                    f"{[f'{s.world}:{s.episodes}' for s in spec.curriculum]}"]
        if stage["first_episode"] != end + 1 or stage["last_episode"] < end + stage["episodes"]:
            return [f"{name} holds episodes {stage['first_episode']} to {stage['last_episode']}, which are not "
                    f"{stage['episodes']} episodes after episode {end}"]
        end = stage["last_episode"]
    if progress["stage_start_episode"] != end:
        return [f"stage_start_episode is {progress['stage_start_episode']}, but the completed stages end at episode {end}"]
    return []


def progress_disagreement(progress: dict, recorded: Optional[dict], episodes: int, spec: RunSpec) -> Optional[str]:
    """How a run's ``progress`` (its progress.json, free of :func:`progress_problems`) disagrees with
    the checkpoint it resumes from, or ``None``: with the checkpoint's ``recorded`` progress (what it
    wrote into progress.json after itself), progress.json must be that one or, where a kill came
    between the two writes, the one before it, a stage behind; without (an older checkpoint), the
    checkpoint's ``episodes`` must lie within the stage progress.json says is in progress."""
    done, start = len(progress["completed"]), progress["stage_start_episode"]
    if recorded is not None:
        saved_done, saved_start = recorded["stages_done"], recorded["stage_start_episode"]
        if (done, start) == (saved_done, saved_start) or (done == saved_done - 1 and start < saved_start):
            return None
        return (f"progress.json has {done} stages done and the next from episode {start}, but the checkpoint was "
                f"saved with {saved_done} done and the next from episode {saved_start}")
    if done > len(spec.curriculum):
        return None  # more stages than the curriculum's: progress_order_problems names them
    if done < len(spec.curriculum):  # a stage's last vector step may end one episode in each other env too
        last = start + spec.curriculum[done].episodes + spec.num_envs - 1
        if start <= episodes <= last:
            return None
        return (f"progress.json has {done} stages done and stage {done + 1} from episode {start}, but the checkpoint "
                f"holds {episodes} episodes, outside that stage's {start} to {last}")
    if episodes == start:
        return None
    return f"progress.json has the curriculum finished at episode {start}, but the checkpoint holds {episodes} episodes"


def check_metrics(path: Path) -> None:
    """Refuse a ``metrics.jsonl`` that :func:`~spikerl.agents.metrics.truncate_metrics` could not
    cut back, naming the file and line: a row that is not a JSON object, or whose ``step`` or
    ``episode`` is not a count. Lines that are not JSON (a row torn by a kill) are let through:
    truncating drops them."""
    if not path.is_file():
        return
    with open(path) as f:
        for number, line in enumerate(f, 1):
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue
            if not isinstance(row, dict) or not all(_is_count(row[key]) for key in ("step", "episode") if key in row):
                raise ValueError(f"{path}: line {number} must be a JSON object with a count as its step (and "
                                 f"episode), got {_shown(row)}; repair or remove that line")


_KINDS = {str: "a string", int: "an int >= 0", float: "a number of seconds >= 0"}


def _is_count(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool) and value >= 0


def _is_seconds(value: Any) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value) and value >= 0


def _shown(value: Any) -> str:
    text = json.dumps(value)
    return text if len(text) <= 80 else text[:77] + "..."


class RunInUseError(RuntimeError):
    """A run directory is held by another live training process."""


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's live process
        return True
    return True


@contextmanager
def hold_run_dir(run_dir: str | Path) -> Iterator[None]:
    """Hold ``run_dir`` for this process while it trains there, or raise :class:`RunInUseError`.

    Two processes training one directory (two sweeps over one root, say) would overwrite each
    other's checkpoints. The hold is an OS file lock on ``train.lock``, so a killed process
    releases it and its run can be resumed at once; the file names the holder's pid. A body that
    fails while a ``run_dir`` this call made holds only :data:`UNSTARTED_FILES` (nothing trained)
    removes it again, and the parents made with it: a train that fails to start leaves no run.
    """
    run_dir = Path(run_dir)
    made = [folder for folder in (run_dir, *run_dir.parents) if not folder.exists()]  # deepest first
    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "train.lock", "a+") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            lock.seek(0)
            raise RunInUseError(f"{run_dir} is being trained by another process (pid {lock.read().strip() or '?'}); "
                                "wait for it or stop it before training there") from None
        lock.seek(0)
        holder = lock.read().strip()
        if holder.isdigit() and not _alive(int(holder)):  # flock was freed when it died
            print(f"{run_dir}: train.lock names pid {holder}, which is not running: that training was interrupted",
                  file=sys.stderr)
        lock.seek(0)
        lock.truncate()
        lock.write(str(os.getpid()))
        lock.flush()
        try:
            yield
        except BaseException:
            if made:
                _remove_unstarted(run_dir, made)
            raise
        finally:
            lock.seek(0)
            lock.truncate()  # a pid left in the file means its training was interrupted
            lock.flush()
            fcntl.flock(lock, fcntl.LOCK_UN)


# What a run that has not trained yet holds: its lock, and the spec.json and progress.json written at its start.
UNSTARTED_FILES = frozenset({"train.lock", "progress.json", "spec.json"})


def _remove_unstarted(run_dir: Path, made: Sequence[Path]) -> None:
    """Remove the folders ``made`` (deepest first) if ``run_dir`` holds nothing but :data:`UNSTARTED_FILES`."""
    entries = list(run_dir.iterdir())
    if any(entry.name not in UNSTARTED_FILES for entry in entries):
        return  # a checkpoint or metrics were written: it is a run's, keep it
    for entry in entries:
        entry.unlink()
    for folder in made:
        try:
            folder.rmdir()
        except OSError:  # not empty: another process has put something there meanwhile
            return


def train(run_dir: str | Path, spec: Optional[RunSpec] = None, resume: bool = False,
          checkpoint_seconds: float = 300.0, progress_bar: bool = True,
          report: Optional[Callable[[dict], None]] = None) -> Learner:
    """Train the run ``spec`` describes (default: the task preset's, :func:`~mav_nav.experiment.spec.resolve`)
    through its curriculum in ``run_dir``; with ``resume``, continue a stopped run where it was.

    A resumed run keeps the spec it was started with: ``spec=None`` keeps it, and a given spec
    must equal it (a ValueError names each field that differs), except that it may append stages
    to the curriculum, which a finished run then goes on to train. A run directory edited since
    is refused before anything in it is written (a ValueError naming the file): a spec.json that
    is not the spec its checkpoint embeds (:func:`_check_trained_spec`), a progress.json of
    another form (:func:`progress_problems`), one the checkpoint disagrees with on where the run
    is (:func:`progress_disagreement`) or one out of step with the curriculum, a metrics.jsonl row
    that is not an object (:func:`check_metrics`). A resume with no checkpoint yet (a start stopped
    before its first) starts over and drops the metric rows that start logged. Returns the trained agent; a
    :class:`RunInUseError` if another process is training in ``run_dir``. ``checkpoint_seconds``
    (finite, >= 0; 0: after every step) is the wall time between periodic checkpoints. A run that
    fails to start leaves no folder it made behind (:func:`hold_run_dir`). The run directory's
    files are described in the module docstring. ``report`` is called after every checkpoint
    with :func:`progress_report`'s row (a sweep passes it on to its scheduler).
    """
    if spec is not None and not isinstance(spec, RunSpec):
        raise ValueError(f"spec must be a RunSpec or None, got {type(spec).__name__}")
    if isinstance(checkpoint_seconds, bool) or not isinstance(checkpoint_seconds, numbers.Real) \
            or not (math.isfinite(checkpoint_seconds) and checkpoint_seconds >= 0):
        # NaN would never checkpoint (every comparison is false) and a negative one is meaningless
        raise ValueError(f"checkpoint_seconds must be a finite number >= 0 (0: after every step), got {checkpoint_seconds!r}")
    run_dir = Path(run_dir)
    with hold_run_dir(run_dir):
        checkpoint, progress_path, spec_path = run_dir / "checkpoint.pt", run_dir / "progress.json", run_dir / "spec.json"
        if checkpoint.exists() and not resume:
            raise FileExistsError(f"{run_dir} already holds a run; pass resume=True (--resume) to continue it")
        if resume and checkpoint.exists():
            stored = run_spec(run_dir)
            _check_trained_spec(spec_path, checkpoint, stored)
            if spec is not None:
                problems = resume_problems(stored, spec)
                if problems:
                    raise ValueError(f"{run_dir} resumes with the spec it was started with; these differ: "
                                     + "; ".join(problems))
                stored = stored.replace(curriculum=spec.curriculum).override(
                    {name: spec.flat()[name] for name in EXECUTION_FIELDS})
            spec = stored
            for stage in spec.curriculum:
                load_world(stage.world)  # an added stage's world fails now, not when its stage begins
            stored_progress = run_progress(run_dir)
            problems = progress_problems(stored_progress)
            if problems:
                raise ValueError(f"{progress_path}: " + "; ".join(problems) + "; it is not as training wrote it: put it back")
            learner = load_learner(checkpoint, spec)
            _check_resumed_agent(run_dir, spec, stored_progress, learner)
            problems = progress_order_problems(stored_progress, spec)
            if problems:
                raise ValueError(f"{progress_path} does not follow the curriculum of {spec_path}: " + "; ".join(problems)
                                 + "; put it back as training wrote it")
            check_metrics(run_dir / "metrics.jsonl")  # before anything is cut from it
            _forget_after_checkpoint(run_dir, learner)
            # runs made before code was recorded have no "code": their code is unknown, not this one
            progress = {key: stored_progress.get(key, []) if key == CODE_KEY else stored_progress[key]
                        for key in PROGRESS_KEYS}
            spec.write(spec_path)  # a run older than specs gets the one its progress.json implied
        else:
            spec = resolve() if spec is None else spec
            for stage in spec.curriculum:
                load_world(stage.world)  # fail now on a bad world, not after hours
            learner = make_agent(spec)
            _forget_unsaved_start(run_dir)
            progress = {"completed": [], "stage_start_episode": 0, "stage_seconds": 0.0, CODE_KEY: []}
            spec.write(spec_path)
            # before the first checkpoint: a kill between a checkpoint and its progress.json then
            # leaves an older progress.json, which resume brings up to date, never none
            atomic_write_json(progress, progress_path)
        code = code_version()
        progress[CODE_KEY].append({"first_episode": learner.num_episodes + 1, **code})
        metadata = {SPEC_KEY: spec.to_json(), CODE_KEY: code}

        def save() -> None:
            # the checkpoint records the progress.json written next, which a resume holds that file to
            recorded = {"stages_done": len(progress["completed"]), "stage_start_episode": progress["stage_start_episode"]}
            learner.save(checkpoint, metadata={**metadata, PROGRESS_METADATA_KEY: recorded})
            atomic_write_json(progress, progress_path)
            if report is not None:
                report(progress_report(run_dir, spec, progress, learner))

        stages = spec.curriculum
        for index in range(len(progress["completed"]), len(stages)):
            stage = stages[index]
            target = progress["stage_start_episode"] + stage.episodes
            if spec.restart_noise and learner.num_episodes == progress["stage_start_episode"]:
                learner.restart_exploration()  # idempotent when a run resumes at a stage's start
            envs = _vector_env(stage.world, spec)
            bar = tqdm(total=stage.episodes, initial=learner.num_episodes - progress["stage_start_episode"],
                       desc=f"{type(learner).__name__} stage {index + 1}/{len(stages)} {stage.world}", unit="episode",
                       disable=not progress_bar)
            earlier_seconds = progress["stage_seconds"]  # spent on this stage before a resume
            started = last_save = time.monotonic()

            def stop_at_target(agent: Learner, info: dict) -> bool:
                nonlocal last_save
                bar.n = min(agent.num_episodes - progress["stage_start_episode"], stage.episodes)
                bar.refresh()
                if time.monotonic() - last_save > checkpoint_seconds:
                    progress["stage_seconds"] = earlier_seconds + time.monotonic() - started
                    save()
                    last_save = time.monotonic()
                return agent.num_episodes < target

            try:
                if learner.num_episodes < target:
                    learner.learn(envs, 10**12, callback=stop_at_target, log_path=run_dir / "metrics.jsonl", progress_bar=False)
            finally:
                bar.close()
                envs.close()
            progress["completed"].append({
                "world": stage.world, "episodes": stage.episodes, "first_episode": progress["stage_start_episode"] + 1,
                "last_episode": learner.num_episodes, "steps_at_end": learner.num_timesteps,
                "updates_at_end": learner.num_updates, "seconds": earlier_seconds + time.monotonic() - started,
            })
            progress["stage_start_episode"], progress["stage_seconds"] = learner.num_episodes, 0.0
            # a snapshot to evaluate, not to resume from: without the replay buffer it is ~30x smaller
            learner.save(run_dir / f"stage-{index + 1}-{load_world(stage.world).name}.pt", include_replay_buffer=False,
                         metadata=metadata)
            save()
        return learner


def progress_report(run_dir: Path, spec: RunSpec, progress: dict, learner: Optional[Learner] = None) -> dict:
    """Where a run stands: episodes, steps and stages done; the success rate of the training
    episodes of the stage in progress so far (``stage_success_so_far``); and that of the last
    completed stage (``stage_success``, 0 before one has ended), which with ``stages_done`` is what
    a sweep's scheduler compares trials on. Counts come from ``learner`` while one trains, else
    from ``progress``."""
    start, completed = progress["stage_start_episode"], progress["completed"]
    rows = episode_rows(run_dir)
    current = [row for row in rows if row["episode"] > start]
    ended = stage_episodes(rows, progress)[-1] if completed else []
    return {"episodes": learner.num_episodes if learner else start,
            "steps": learner.num_timesteps if learner else (completed[-1]["steps_at_end"] if completed else 0),
            "stages_done": len(completed), "stages": len(spec.curriculum),
            "stage_success_so_far": success_rate(current) or 0.0, "stage_success": success_rate(ended) or 0.0}


def success_rate(rows: Sequence[dict]) -> Optional[float]:
    """The fraction of the episode ``rows`` that carry an outcome and succeeded; ``None`` if none
    carries one (no episodes, or a run logged before episode rows carried it)."""
    outcomes = [row["success"] for row in rows if "success" in row]
    return sum(outcomes) / len(outcomes) if outcomes else None


def episode_rows(run_dir: str | Path) -> list[dict]:
    """The episode rows of a run's ``metrics.jsonl`` in episode order, each episode once: its last
    row (a run resumed from a checkpoint taken before an episode logs it again)."""
    path = Path(run_dir) / "metrics.jsonl"
    if not path.is_file():
        return []
    check_metrics(path)  # a row that is not a JSON object is refused naming the file
    rows: dict[int, dict] = {}
    with open(path) as f:
        for line in f:
            try:
                row = json.loads(line)
            except json.JSONDecodeError:
                continue  # blank, or a row torn by a kill (or being written)
            if row.get("kind") == "episode" and "episode" in row:
                rows[row["episode"]] = row
    return [rows[k] for k in sorted(rows)]


def stage_episodes(rows: Sequence[dict], progress: dict) -> list[list[dict]]:
    """The episode ``rows`` of a run (:func:`episode_rows`: each episode once, its later row where a
    resumed run logged it twice) in each of ``progress``'s completed stages."""
    episodes = {row["episode"]: row for row in rows}
    return [[episodes[k] for k in range(stage["first_episode"], stage["last_episode"] + 1) if k in episodes]
            for stage in progress["completed"]]


def _forget_after_checkpoint(run_dir: Path, learner: Learner) -> None:
    """What a killed run left past its last checkpoint: the metric rows of the steps the resumed run
    takes again, and the temporary files of saves it was killed in (the caller holds the lock)."""
    dropped = truncate_metrics(run_dir / "metrics.jsonl", learner.num_timesteps)
    removed = [tmp.name for name in ("checkpoint.pt", "progress.json") for tmp in remove_stale_temporaries(run_dir / name)]
    if dropped or removed:
        print(f"{run_dir}: resuming at step {learner.num_timesteps}; dropped {dropped} metric rows logged after it"
              + (f", removed unfinished saves {removed}" if removed else ""), file=sys.stderr)


def _forget_unsaved_start(run_dir: Path) -> None:
    """A run that starts where an earlier start was killed before its first checkpoint (a resume
    of it has nothing to resume from, so it starts over): drop the metric rows that start logged,
    which the new one logs again from step 1 (the caller holds the lock)."""
    check_metrics(run_dir / "metrics.jsonl")
    dropped = truncate_metrics(run_dir / "metrics.jsonl", 0)
    if dropped:
        print(f"{run_dir}: no checkpoint to resume from (the earlier start was stopped before its first); starting "
              f"over, and dropped the {dropped} metric rows it logged", file=sys.stderr)


def _check_trained_spec(spec_path: Path, checkpoint: Path, stored: RunSpec) -> None:
    """Refuse to resume a run whose spec.json (``stored``) is not the spec its ``checkpoint`` embeds:
    the agent would train on as the checkpoint's, while spec.json and every new checkpoint claimed
    spec.json's. Stages appended and :data:`EXECUTION_FIELDS` may differ (a resume may change them
    and be stopped before its first checkpoint). A checkpoint older than specs is checked by
    :func:`_check_resumed_agent`."""
    if SPEC_KEY not in checkpoint_metadata(checkpoint):
        return
    problems = resume_problems(checkpoint_spec(checkpoint), stored)
    if problems:
        raise ValueError(f"{spec_path} is not the spec {checkpoint} embeds, which its agent was trained with "
                         f"(checkpoint → spec.json: {'; '.join(problems)}); resuming would train the checkpoint's "
                         "agent under spec.json's settings: put spec.json back as it was, or start a new run")


def _check_resumed_agent(run_dir: Path, spec: RunSpec, progress: dict, learner: Learner) -> None:
    """Refuse a loaded checkpoint that is not where the run's spec.json and progress.json say the
    run is: a config or env spaces other than the spec's (a checkpoint older than specs embeds
    none to compare), or a stage count or episode count other than progress.json's."""
    checkpoint, spec_path = run_dir / "checkpoint.pt", run_dir / "spec.json"
    if isinstance(learner, ActorCriticAgent):
        mine, theirs = spec.config.to_dict(), learner.config.to_dict()
        differ = [f"config.{name}: {json.dumps(theirs[name])} → {json.dumps(mine[name])}" for name in mine
                  if f"config.{name}" not in EXECUTION_FIELDS and mine[name] != theirs.get(name)]
        if differ:
            raise ValueError(f"{spec_path} is not the spec of the agent {checkpoint} holds (checkpoint → spec.json: "
                             f"{'; '.join(differ)}): put spec.json back as it was, or start a new run")
        env = make_env(spec.curriculum[0].world, **spec.task.evaluation_kwargs(),
                       critic_observation=spec.task.privileged_critic)  # as make_agent makes the agent's spaces
        spaces = env.observation_space.shape, env.action_space.shape
        env.close()
        if spaces != (learner.observation_space.shape, learner.action_space.shape):
            raise ValueError(f"{checkpoint} holds an agent of observation and action shapes "
                             f"{learner.observation_space.shape} and {learner.action_space.shape}, but the env "
                             f"{spec_path} describes has {spaces[0]} and {spaces[1]}: the two are not one run's")
    recorded = checkpoint_metadata(checkpoint).get(PROGRESS_METADATA_KEY)
    if not (isinstance(recorded, dict) and all(_is_count(recorded.get(k)) for k in ("stages_done", "stage_start_episode"))):
        recorded = None  # a checkpoint written before checkpoints recorded it
    disagreement = progress_disagreement(progress, recorded, learner.num_episodes, spec)
    if disagreement:
        raise ValueError(f"{run_dir / 'progress.json'} disagrees with {checkpoint} on where the run is ({disagreement}): "
                         "progress.json was edited or is another run's; put it back as training wrote it")


def load_learner(checkpoint: str | Path, spec: RunSpec) -> Learner:
    """The agent of a run's ``checkpoint`` to train on, on the device and compile setting of
    ``spec`` (the run's spec, with a resume's execution fields)."""
    if spec.agent == SB3_AGENT:
        return SB3TD3.load(checkpoint, spec.config, device=spec.config.device, resume=True)
    return load_agent(checkpoint, device=spec.config.device, compile=spec.config.compile)


def load_for_inference(checkpoint: str | Path) -> Learner:
    """Load a checkpoint to fly it, on the CPU beside the simulators: a compiled backend runs its
    eager form, which emits the same spikes (tests/test_compiled.py) without the first call's
    compile (~20 s) and a recompile whenever the batch of episodes still flying changes size.
    A checkpoint of the ``sb3-td3`` baseline (known by its embedded spec) loads as :class:`SB3TD3`."""
    embedded = checkpoint_metadata(checkpoint).get(SPEC_KEY)  # read once: the header holds the spec
    if embedded is not None and embedded.get("agent") == SB3_AGENT:
        return SB3TD3.load(checkpoint, RunSpec.from_json(embedded).config, device="cpu")
    agent = load_agent(checkpoint, device="cpu")
    if agent.spiking and agent.config.compile:
        agent.actor.net.compile = False
    return agent


POLICY_BLOCK_ROWS = 4
"""An :class:`EvaluationPolicy` computes its rows in calls of exactly this many. A matrix product's
rounding depends on its shape, not on the values of the other rows: the BLAS multiplies 1 to 3
rows by another kernel than a taller matrix, and on some CPUs (AVX-512) a 4-row product rounds a
few rows otherwise than an 8- or 64-row one, while the vectorized sigmoid rounds the tail of a
buffer that is not a whole number of vectors otherwise than the rest. With every call the same
shape, a row's actions are the same bits on a given machine whichever rows share its call; across
machines they may differ in the last bits (see the README's reproducibility paragraph)."""


class EvaluationPolicy:
    """A batched deterministic policy ``obs [B, 21] -> actions [B, 3]`` for :func:`evaluate_pairs`.

    Every episode gets its own encoder generator, seeded from ``seed`` and the episode's index
    in the order :func:`evaluate_pairs` runs the pairs, and only rows in flight (:meth:`in_flight`)
    are computed, so a pair's outcome does not depend on the batch size, on which other pairs
    share its batch, or on how many simulators fly them.
    """

    def __init__(self, agent: Learner, seed: int = 0):
        self.agent, self.seed = agent, seed
        self.generators: list[torch.Generator] = []
        self.episodes_started = 0
        self._spare = torch.Generator().manual_seed(seed)
        self._rows: Optional[Sequence[int]] = None  # None: every row is in flight

    def reset(self, batch_size: int) -> None:
        """Called by :func:`evaluate_pairs` before each batch of ``batch_size`` episodes."""
        first = self.episodes_started
        self.generators = [torch.Generator().manual_seed(self.seed * 1_000_003 + first + k) for k in range(batch_size)]
        self.episodes_started += batch_size
        self._rows = None

    def in_flight(self, rows: Sequence[int]) -> None:
        """Called by :func:`evaluate_pairs` before each call: the rows whose episodes are flying."""
        self._rows = rows

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """The actions of the rows in flight (all rows until :meth:`in_flight` says otherwise);
        the other rows' actions are zeros, which :func:`evaluate_pairs` ignores.

        Only the rows in flight are computed, in blocks of :data:`POLICY_BLOCK_ROWS` (the last
        padded with copies of its first row, which draw from the spare generator): each row's
        actions are then independent of the other rows, so an outcome does not depend on the batch
        or on how many simulators fly it, and a demo flying 100 pairs on 12 simulators computes the
        12 or fewer rows that count rather than 100 a call.
        """
        if len(self.generators) != len(observations):
            raise RuntimeError(f"reset({len(observations)}) must be called before a batch of {len(observations)} episodes")
        rows = list(range(len(observations)) if self._rows is None else self._rows)
        space = self.agent.action_space
        actions = np.zeros((len(observations), *space.shape), dtype=space.dtype)
        if not rows:
            return actions
        for start in range(0, len(rows), POLICY_BLOCK_ROWS):
            block = rows[start:start + POLICY_BLOCK_ROWS]
            spares = POLICY_BLOCK_ROWS - len(block)
            generators = [self.generators[row] for row in block] + [self._spare] * spares
            computed = self.agent.predict(observations[block + block[:1] * spares], deterministic=True,
                                          generator=generators)[0]
            actions[block] = computed[:len(block)]
        return actions


def outcome_record(outcome: EpisodeOutcome) -> dict:
    """A JSON-ready row for one evaluated episode (the trajectory as [x, y, z, yaw] rows)."""
    return {
        "index": outcome.index, "start": list(outcome.pair.start), "goal": list(outcome.pair.goal),
        "outcome": outcome.outcome, "steps": outcome.steps, "total_reward": outcome.total_reward,
        "path_length": outcome.path_length, "mean_speed": outcome.mean_speed,
        "final_distance": outcome.final_distance, "trajectory": np.round(outcome.trajectory, 4).tolist(),
    }


def checkpoint_spec(checkpoint: str | Path) -> RunSpec:
    """The spec of the run that made ``checkpoint``, from the checkpoint alone (every checkpoint a
    run or ``ship`` writes embeds it); one made before specs existed is refused with the command
    that adds it (``python -m mav_nav upgrade``)."""
    metadata = checkpoint_metadata(checkpoint)
    if SPEC_KEY not in metadata:
        raise ValueError(f"{checkpoint} holds no run spec (it was written before checkpoints embedded one); "
                         f"add it once with: python -m mav_nav upgrade {Path(checkpoint).parent}")
    try:
        spec = RunSpec.from_json(metadata[SPEC_KEY])
    except (ValueError, TypeError) as error:
        raise ValueError(f"{checkpoint}: its embedded run spec is not valid: {error}") from None
    problems = spec_record_problems(spec, checkpoint_record(checkpoint))
    if problems:  # the digest and the demo label a policy by its spec: it must be the file's own
        raise ValueError(f"{checkpoint}: its embedded run spec does not describe the agent it holds: " + "; ".join(problems))
    return spec


def spec_record_problems(spec: RunSpec, record: dict) -> list[str]:
    """Where a run spec contradicts the checkpoint record it is embedded in: the agent's class, or a
    config field that shapes the policy (``AgentConfig.POLICY_FIELDS``)."""
    if spec.agent == SB3_AGENT:
        from spikerl.integrations.sb3_checkpoint import FORMAT  # the optional extra such a file needs anyway

        return [] if record.get("format") == FORMAT else [
            f"agent is {spec.agent!r}, but the file is not an SB3 model checkpoint (format {FORMAT!r})"]
    expected_class = AGENTS[spec.agent].__name__
    if record.get("agent_class") != expected_class:
        return [f"agent is {spec.agent!r} ({expected_class}), but the file holds a {record.get('agent_class')!r}"]
    config = AgentConfig.recorded(record["config"]) if isinstance(record.get("config"), dict) else {}
    mine = spec.config.to_dict()
    return [f"config.{name} is {mine[name]!r} in the spec but {config.get(name)!r} in the file"
            for name in AgentConfig.POLICY_FIELDS if mine[name] != config.get(name)]


def evaluation_settings(checkpoint: str | Path) -> dict[str, Any]:
    """The :func:`~mav_nav.task.pieces.make_env` arguments that make the observation ``checkpoint``'s actor was
    trained on (``history``, ``obstacle_memory``, ``camera``) and judge its flights under its
    ``collision_rule``, from its embedded spec."""
    return checkpoint_spec(checkpoint).task.evaluation_kwargs()


# Simulators an evaluation keeps alive: a pybullet client holds about 28 MB and a process about
# 350 MB besides (torch, the agent), so one client per stored pair held 3.3 GB for one world. 12
# clients keep a process under 1 GB, and the demo's two workers and its parent at a peak of
# 1.5 GB (1.49 GB proportional set size, 1.77 GB summed resident). A batch on 12 clients takes
# about (the sum of its episodes' steps) / 12 policy calls rather than as many as its longest
# episode has steps, each computing only the rows in flight (:class:`EvaluationPolicy`); the
# outcomes are the same for any number.
SIMULATORS = 12


def evaluate(checkpoint: str | Path, world: str, out_dir: str | Path, pairs: Optional[int] = None, seed: int = 0,
             progress_bar: bool = False, simulators: Optional[int] = SIMULATORS,
             on_episode: Optional[Callable[[EpisodeOutcome], None]] = None,
             collision_rule: Optional[str] = None) -> dict:
    """Evaluate a checkpoint on a world's stored pairs (the first ``pairs`` of them, or all), on
    the observation its embedded spec names (:func:`checkpoint_spec`) and judged under its
    collision rule, or re-judged under ``collision_rule`` for a study, all pairs as one batch;
    ``progress_bar`` shows the episodes as they end and ``on_episode`` is called with each.
    ``simulators`` caps the pybullet clients alive at once (:func:`evaluate_pairs`; default
    :data:`SIMULATORS`, about 28 MB each; ``None``: one per pair); the outcomes are the same for any number.

    Writes ``episodes-<world name>.jsonl`` (one row per episode, with its trajectory) and
    ``summary-<world name>.json`` into ``out_dir``, each atomically and the summary last (named
    ``…-<world name>-judged-<rule>…`` when re-judged under a rule other than the spec's), and
    returns the summary (:func:`~mav_nav.task.batched.summarize`'s, with ``None``, JSON's null, for
    the means over the successful episodes when none succeeded).
    """
    if pairs is not None:
        check_int("pairs", pairs)
    name = load_world(world).name  # a world given as a file path is stored under its name
    task = checkpoint_spec(checkpoint).task
    rule = task.collision_rule if collision_rule is None else check_collision_rule(collision_rule)
    agent = load_for_inference(checkpoint)
    chosen = load_pairs(world)[:pairs] if pairs is not None else None
    outcomes = evaluate_pairs(EvaluationPolicy(agent, seed), world, chosen,
                              env_kwargs={**task.evaluation_kwargs(), "collision_rule": rule},
                              simulators=simulators, progress_bar=progress_bar, on_episode=on_episode)
    out_dir = Path(out_dir)
    label = name if rule == task.collision_rule else f"{name}-judged-{rule}"
    rows = "".join(json.dumps(outcome_record(outcome)) + "\n" for outcome in outcomes).encode()
    atomic_write(out_dir / f"episodes-{label}.jsonl", lambda f: f.write(rows))
    summary = {"checkpoint": str(checkpoint), "agent": type(agent).__name__, "world": name,
               "backend": agent.config.backend if agent.spiking else None,
               "time_steps": agent.config.time_steps if agent.spiking else None, "history": list(task.history),
               "obstacle_memory": task.obstacle_memory, "sensor": task.sensor,
               "collision_rule": rule, "trained_collision_rule": task.collision_rule,
               # JSON has no NaN: a mean over no successful episode is null
               **{key: None if isinstance(value, float) and not math.isfinite(value) else value
                  for key, value in summarize(outcomes).items()}}
    text = json.dumps(summary, indent=1, allow_nan=False).encode()  # strict JSON, readable by any parser
    atomic_write(out_dir / f"summary-{label}.json", lambda f: f.write(text))
    return summary
