"""Curriculum training and evaluation of HDDPG / DDPG on the MAV task (Sec. IV-A of the paper).

A run directory holds everything a run needs to continue: ``checkpoint.pt`` (the latest agent,
rewritten atomically every few minutes and at every stage end), ``stage-<k>-<world name>.pt`` (the
agent at the end of stage k, without its replay buffer), ``progress.json`` (stages done, episode counts and wall time per
stage, the run's settings), ``metrics.jsonl`` (the agent's per-episode and training rows) and
``train.lock`` (held by the process training the run; see :func:`hold_run_dir`).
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
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Iterator, Optional, Sequence

import numpy as np
import torch
from gymnasium.vector import AutoresetMode, SyncVectorEnv
from tqdm.auto import tqdm

from spikerl.agents import DDPG, HDDPG, ActorCriticAgent, AgentConfig, load_agent
from spikerl.agents.checkpoint import atomic_write, atomic_write_json, remove_stale_temporaries
from spikerl.agents.metrics import truncate_metrics
from mav_nav.task.action_map import NeuroPlannerVelocityMap
from spikerl.validation import check_int

from mav_nav.task.batched import EpisodeOutcome, evaluate_pairs, summarize
from mav_nav.task.env import DEFAULT_MAX_STEPS, MAVNavEnv, check_history
from mav_nav.task.task_settings import TaskSettings
from mav_nav.sim.worlds import load_world

AGENTS: dict[str, type[ActorCriticAgent]] = {"hddpg": HDDPG, "ddpg": DDPG}
CONFIG_FILE = Path(__file__).resolve().parents[1] / "configs" / "neuro_planner.json"
# with configs/'s one update per vector step, an update-to-data ratio of 1/8: the tuned default
DEFAULT_ENVS = 8
CURRICULUM: tuple[tuple[str, int], ...] = (("train-1", 100), ("train-2", 200), ("train-3", 300), ("train-4", 400))


@dataclass(frozen=True)
class Stage:
    """One curriculum stage: train on ``world`` for ``episodes`` episodes."""

    world: str
    episodes: int


def agent_config(agent: str, **overrides: Any) -> AgentConfig:
    """The task's config for ``agent`` (``configs/neuro_planner.json``) with ``overrides``."""
    if agent not in AGENTS:
        raise ValueError(f"agent must be one of {sorted(AGENTS)}, got {agent!r}")
    return AgentConfig.from_json(CONFIG_FILE, agent).replace(**{k: v for k, v in overrides.items() if v is not None})


def make_agent(agent: str, config: AgentConfig, world: str = "train-1", history: Sequence[int] = (),
               privileged_critic: bool = False, obstacle_memory: bool = False) -> ActorCriticAgent:
    """An agent for the MAV spaces (with ``history`` and ``obstacle_memory``, :class:`MAVNavEnv`'s)
    with the paper's eq. 7 action map (4 rates → 3 velocities); with ``privileged_critic``, a
    critic that also sees the env's critic observation (:mod:`mav_nav.task.surroundings`)."""
    env = MAVNavEnv(world, history=history, critic_observation=privileged_critic, obstacle_memory=obstacle_memory)
    try:
        return AGENTS[agent](env.observation_space, env.action_space, config, action_map=NeuroPlannerVelocityMap(),
                             critic_observation_space=env.critic_observation_space)
    finally:
        env.close()


def _vector_env(world: str, count: int, max_steps: int, settings: TaskSettings) -> SyncVectorEnv:
    # DISABLED autoreset: the agent resets finished sub-envs itself, with seeds from its own RNG
    return SyncVectorEnv([lambda: MAVNavEnv(world, max_steps=max_steps, **settings.env_kwargs()) for _ in range(count)],
                         autoreset_mode=AutoresetMode.DISABLED)


def _keep_setting(run_dir: Path, progress: dict, name: str, given: Any, before_the_setting: Any) -> None:
    """A resumed run keeps its settings: refuse a ``given`` one that differs from the stored.
    ``before_the_setting`` is the value runs made before the setting existed had anyway."""
    stored = progress.setdefault(name, before_the_setting)
    if given is not None and given != stored:
        raise ValueError(f"{run_dir} was started with {name}={stored}, not {given}")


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


# What a run that has not trained yet holds: its lock, and the progress.json written at its start.
UNSTARTED_FILES = frozenset({"train.lock", "progress.json"})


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


def train(
    run_dir: str | Path,
    agent: str = "hddpg",
    config: Optional[AgentConfig] = None,
    stages: Sequence[Stage] = tuple(Stage(w, e) for w, e in CURRICULUM),
    num_envs: int = DEFAULT_ENVS,
    max_steps: int = DEFAULT_MAX_STEPS,
    resume: bool = False,
    checkpoint_seconds: float = 300.0,
    progress_bar: bool = True,
    restart_noise: Optional[bool] = None,
    settings: Optional[TaskSettings] = None,
) -> ActorCriticAgent:
    """Train through ``stages`` in order; with ``resume``, continue a stopped run where it was
    (``stages`` may extend a run's own with more, which a finished run then goes on to train).

    ``restart_noise`` starts the exploration noise's schedule over at every stage
    (:meth:`~spikerl.agents.ActorCriticAgent.restart_exploration`; default off); ``settings`` are
    the task's (the observation history, the training collision distance and reward, the critic's
    and the actor's extra inputs; default :class:`TaskSettings`'s). A resumed run keeps the
    settings it was started with: ``None`` keeps them, other ones are refused (a ValueError
    naming each that differs). Returns the trained agent; a :class:`RunInUseError` if another
    process is training in ``run_dir``. ``checkpoint_seconds`` (finite, >= 0; 0: after every
    step) is the wall time between periodic checkpoints. A run that fails to start leaves no
    folder it made behind (:func:`hold_run_dir`).
    The run directory's files are described in the module docstring.
    """
    if not stages:
        raise ValueError("stages must hold at least one Stage(world, episodes)")
    check_int("num_envs", num_envs)
    check_int("max_steps", max_steps)
    if isinstance(checkpoint_seconds, bool) or not isinstance(checkpoint_seconds, numbers.Real) \
            or not (math.isfinite(checkpoint_seconds) and checkpoint_seconds >= 0):
        # NaN would never checkpoint (every comparison is false) and a negative one is meaningless
        raise ValueError(f"checkpoint_seconds must be a finite number >= 0 (0: after every step), got {checkpoint_seconds!r}")
    run_dir = Path(run_dir)
    with hold_run_dir(run_dir):
        checkpoint, progress_path = run_dir / "checkpoint.pt", run_dir / "progress.json"
        if checkpoint.exists() and not resume:
            raise FileExistsError(f"{run_dir} already holds a run; pass resume=True (--resume) to continue it")
        if resume and checkpoint.exists():
            learner = load_agent(checkpoint)
            _forget_after_checkpoint(run_dir, learner)
            progress = json.loads(progress_path.read_text())
            started = [Stage(**s) for s in progress["stages"]]
            if list(stages[:len(started)]) != started:  # stages may be appended to a run, never changed
                raise ValueError(f"{run_dir} was started with stages {progress['stages']}, not {[vars(s) for s in stages]}")
            for stage in stages[len(started):]:
                load_world(stage.world)  # an added stage's world fails now, not when its stage begins
            progress["stages"] = [vars(s) for s in stages]
            _keep_setting(run_dir, progress, "restart_noise", restart_noise, False)
            kept = TaskSettings.of_record(progress)
            if settings is not None and settings != kept:
                stored, given = kept.record(), settings.record()  # shown as progress.json holds them
                raise ValueError(f"{run_dir} was started with " + ", ".join(
                    f"{name}={stored[name]}, not {given[name]}" for name in kept.differences(settings)))
            settings = kept
            progress.update(settings.record())  # a run older than a setting stores the value it had
        else:
            settings = TaskSettings() if settings is None else settings
            for stage in stages:
                load_world(stage.world)  # fail now on a bad world, not after hours
            learner = make_agent(agent, config or agent_config(agent), stages[0].world, settings.history,
                                 settings.privileged_critic, settings.obstacle_memory)
            progress = {"agent": agent, "config": learner.config.to_dict(), "stages": [vars(s) for s in stages],
                        "completed": [], "stage_start_episode": 0, "stage_seconds": 0.0, "num_envs": num_envs,
                        "max_steps": max_steps, "restart_noise": bool(restart_noise), **settings.record()}
            # before the first checkpoint: a kill between a checkpoint and its progress.json then
            # leaves an older progress.json, which resume brings up to date, never none
            atomic_write_json(progress, progress_path)

        def save() -> None:
            learner.save(checkpoint)
            atomic_write_json(progress, progress_path)

        for index in range(len(progress["completed"]), len(stages)):
            stage = stages[index]
            target = progress["stage_start_episode"] + stage.episodes
            if progress["restart_noise"] and learner.num_episodes == progress["stage_start_episode"]:
                learner.restart_exploration()  # idempotent when a run resumes at a stage's start
            envs = _vector_env(stage.world, progress["num_envs"], progress["max_steps"], settings)
            bar = tqdm(total=stage.episodes, initial=learner.num_episodes - progress["stage_start_episode"],
                       desc=f"{type(learner).__name__} stage {index + 1}/{len(stages)} {stage.world}", unit="episode",
                       disable=not progress_bar)
            earlier_seconds = progress["stage_seconds"]  # spent on this stage before a resume
            started = last_save = time.monotonic()

            def stop_at_target(agent: ActorCriticAgent, info: dict) -> bool:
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
            learner.save(run_dir / f"stage-{index + 1}-{load_world(stage.world).name}.pt", include_replay_buffer=False)
            save()
        return learner


def _forget_after_checkpoint(run_dir: Path, learner: ActorCriticAgent) -> None:
    """What a killed run left past its last checkpoint: the metric rows of the steps the resumed run
    takes again, and the temporary files of saves it was killed in (the caller holds the lock)."""
    dropped = truncate_metrics(run_dir / "metrics.jsonl", learner.num_timesteps)
    removed = [tmp.name for name in ("checkpoint.pt", "progress.json") for tmp in remove_stale_temporaries(run_dir / name)]
    if dropped or removed:
        print(f"{run_dir}: resuming at step {learner.num_timesteps}; dropped {dropped} metric rows logged after it"
              + (f", removed unfinished saves {removed}" if removed else ""), file=sys.stderr)


def curriculum_finished(progress: dict) -> bool:
    """Whether a run's ``progress.json`` (as a dict) records every stage of its curriculum as done."""
    return len(progress["completed"]) == len(progress["stages"])


def load_for_inference(checkpoint: str | Path) -> ActorCriticAgent:
    """Load a checkpoint to fly it: a compiled backend runs as its eager twin, which emits the
    same spikes (tests/test_compiled.py) without the first call's compile (~20 s) and a
    recompile whenever the batch of episodes still flying changes size."""
    agent = load_agent(checkpoint)
    if agent.spiking and agent.config.backend.endswith("-compiled"):
        agent.actor.net.backend = agent.config.backend.removesuffix("-compiled")
    return agent


class EvaluationPolicy:
    """A batched deterministic policy ``obs [B, 21] -> actions [B, 3]`` for :func:`evaluate_pairs`.

    Every episode gets its own encoder generator, seeded from ``seed`` and the episode's index
    in the order :func:`evaluate_pairs` runs the pairs, so a pair's outcome does not depend on the
    batch size or on which other pairs share its batch.
    """

    def __init__(self, agent: ActorCriticAgent, seed: int = 0):
        self.agent, self.seed = agent, seed
        self.generators: list[torch.Generator] = []
        self.episodes_started = 0

    def reset(self, batch_size: int) -> None:
        """Called by :func:`evaluate_pairs` before each batch of ``batch_size`` episodes."""
        first = self.episodes_started
        self.generators = [torch.Generator().manual_seed(self.seed * 1_000_003 + first + k) for k in range(batch_size)]
        self.episodes_started += batch_size

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        """One batched actor call for all rows of the current batch."""
        if len(self.generators) != len(observations):
            raise RuntimeError(f"reset({len(observations)}) must be called before a batch of {len(observations)} episodes")
        return self.agent.predict(observations, deterministic=True, generator=self.generators)[0]


def outcome_record(outcome: EpisodeOutcome) -> dict:
    """A JSON-ready row for one evaluated episode (the trajectory as [x, y, z, yaw] rows)."""
    return {
        "index": outcome.index, "start": list(outcome.pair.start), "goal": list(outcome.pair.goal),
        "outcome": outcome.outcome, "steps": outcome.steps, "total_reward": outcome.total_reward,
        "path_length": outcome.path_length, "mean_speed": outcome.mean_speed,
        "final_distance": outcome.final_distance, "trajectory": np.round(outcome.trajectory, 4).tolist(),
    }


def run_record(checkpoint: str | Path) -> dict:
    """The settings recorded beside a checkpoint: its run's ``progress.json``, or for a shipped
    policy its entry in the ``policies.json`` that ``ship`` writes; ``{}`` where neither is."""
    checkpoint = Path(checkpoint)
    progress, records = checkpoint.parent / "progress.json", checkpoint.parent / "policies.json"
    if progress.is_file():
        return json.loads(progress.read_text())
    if records.is_file():
        return json.loads(records.read_text()).get(checkpoint.name, {})
    return {}


def run_history(checkpoint: str | Path) -> tuple[int, ...]:
    """The observation history a checkpoint was trained with (:func:`observation_settings`; none
    where nothing records one)."""
    return observation_settings(checkpoint)["history"]


def observation_settings(checkpoint: str | Path) -> dict[str, Any]:
    """The :class:`MAVNavEnv` arguments that make the observation a checkpoint's actor was
    trained on (``history``, ``obstacle_memory``, ``camera``), from :func:`run_record`."""
    return TaskSettings.of_record(run_record(checkpoint)).observation_kwargs()


def evaluate(
    checkpoint: str | Path, world: str, out_dir: str | Path, pairs: Optional[int] = None, seed: int = 0,
    history: Optional[Sequence[int]] = None,
) -> dict:
    """Evaluate a checkpoint on a world's stored pairs (the first ``pairs`` of them, or all).

    ``history`` (default: :func:`run_history`) must be the one the agent was trained with; the
    obstacle memory is the run's (:func:`observation_settings`).
    Writes ``episodes-<world name>.jsonl`` (one row per episode, with its trajectory) and
    ``summary-<world name>.json`` into ``out_dir``, each atomically and the summary last, and
    returns the summary (:func:`~mav_nav.task.batched.summarize`'s, with ``None``, JSON's null, for
    the means over the successful episodes when none succeeded).
    """
    from mav_nav.sim.worlds import load_pairs

    if pairs is not None:
        check_int("pairs", pairs)
    name = load_world(world).name  # a world given as a file path is stored under its name
    agent = load_for_inference(checkpoint)
    task = TaskSettings.of_record(run_record(checkpoint))
    settings = task.observation_kwargs()
    history = check_history(settings["history"] if history is None else history)
    settings["history"] = history
    expected = agent.observation_space.shape[0]
    received = MAVNavEnv.observation_channels(**settings)
    if received != expected:
        raise ValueError(f"{checkpoint} takes {expected}-channel observations; history={list(history)} gives {received}"
                         + (" with the obstacle memory" if settings["obstacle_memory"] else ""))
    chosen = load_pairs(world)[:pairs] if pairs is not None else None
    outcomes = evaluate_pairs(EvaluationPolicy(agent, seed), world, chosen, env_kwargs=settings)
    out_dir = Path(out_dir)
    rows = "".join(json.dumps(outcome_record(outcome)) + "\n" for outcome in outcomes).encode()
    atomic_write(out_dir / f"episodes-{name}.jsonl", lambda f: f.write(rows))
    summary = {"checkpoint": str(checkpoint), "agent": type(agent).__name__, "world": name,
               "backend": agent.config.backend if agent.spiking else None,
               "time_steps": agent.config.time_steps if agent.spiking else None, "history": list(history),
               "obstacle_memory": settings["obstacle_memory"], "sensor": task.sensor,
               # JSON has no NaN: a mean over no successful episode is null
               **{key: None if isinstance(value, float) and not math.isfinite(value) else value
                  for key, value in summarize(outcomes).items()}}
    text = json.dumps(summary, indent=1, allow_nan=False).encode()  # strict JSON, readable by any parser
    atomic_write(out_dir / f"summary-{name}.json", lambda f: f.write(text))
    return summary
