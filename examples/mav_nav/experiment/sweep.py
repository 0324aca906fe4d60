"""The paper's grid, agent × backend × T × seed, as resumable training runs: one Ray Tune trial a cell.

Each cell is one run directory ``<root>/<cell name>`` trained by :func:`~mav_nav.experiment.training.train`
on the cell's :class:`~mav_nav.experiment.spec.RunSpec` (the code path of ``python -m mav_nav train``)
and then evaluated into ``<cell>/eval/``. The trials report their progress to Tune after every
checkpoint and hand it a small checkpoint that points at the run directory, which holds the whole
state. Running the same sweep command again restores the sweep from the run directories alone
(data, never code): a cell whose curriculum and evaluations are complete is skipped before Ray
starts, one that a scheduler stopped is skipped under that scheduler (``sweep-stopped.json``),
and every other one resumes from its checkpoint. Tune's own experiment state is pickled, and
unpickling a planted file runs its code, so it is kept in a temporary folder that is removed when
the sweep ends and never restored (``Tuner.restore`` is not used). A cell directory that holds a
run of another spec is refused, naming the fields, rather than taken for one of its cells.

Ray starts on this machine when no address is given; ``address`` (or ``RAY_ADDRESS``) runs the
same sweep on an existing Ray cluster (docs/integrations.md). Ray is an optional extra
(``pip install -e '.[sweep]'``), imported only here.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from spikerl import backends
from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.experiment.spec import DEFAULT_PRESET, SPIKING_AGENTS, RunSpec, resolve
from mav_nav.experiment.training import (curriculum_finished, episode_rows, evaluate, progress_report, resume_problems,
                                        run_progress, run_spec, stage_episodes, success_rate, train)
from mav_nav.sim.worlds import load_pairs, load_world

EVALUATION_WORLDS: tuple[str, ...] = ("eval-1", "eval-2", "eval-3")


@dataclass(frozen=True)
class Cell:
    """One training run of the grid: its spec, which names its agent, backend, T and seed."""

    spec: RunSpec

    @property
    def name(self) -> str:
        """The run directory's name, e.g. ``hddpg-stbp-T5-s0``, ``hddpg-stbp-compiled-T5-s0`` (the
        backend's fused form), ``ddpg-s1`` or ``sb3-td3-s1`` (an ANN actor has no backend and no T)."""
        config = self.spec.config
        if self.spec.agent not in SPIKING_AGENTS:
            return f"{self.spec.agent}-s{config.seed}"
        fused = "-compiled" if config.compile and backends.has_fused(config.backend) else ""
        return f"{self.spec.agent}-{config.backend}{fused}-T{config.time_steps}-s{config.seed}"


def grid(agents: Sequence[str], backends: Sequence[str], time_steps: Sequence[int], seeds: Sequence[int],
         preset: str | Path = DEFAULT_PRESET, overrides: Optional[Mapping[str, Any]] = None) -> list[Cell]:
    """Every cell of agents × backends × T × seeds, each once, as ``preset`` with ``overrides``
    (:func:`~mav_nav.experiment.spec.resolve`) and the cell's own agent, backend, T and seed;
    an ANN agent (DDPG, SB3's TD3) contributes one cell per seed."""
    for name, values in (("agents", agents), ("seeds", seeds)):
        if not values:
            raise ValueError(f"{name} must not be empty")
    overrides = dict(overrides or {})
    cells: list[Cell] = []
    for agent in agents:
        if agent not in SPIKING_AGENTS:
            cells += [Cell(resolve(preset, {**overrides, "agent": agent, "config.seed": seed})) for seed in seeds]
            continue
        if not backends or not time_steps:
            raise ValueError(f"agent {agent!r} needs at least one backend and one T, got {list(backends)} and {list(time_steps)}")
        cells += [Cell(resolve(preset, {**overrides, "agent": agent, "config.backend": backend, "config.time_steps": t,
                                        "config.seed": seed}))
                  for backend in backends for t in time_steps for seed in seeds]
    return list({cell.name: cell for cell in cells}.values())  # a value given twice must not start two runs in one directory


def evaluation_summary(run_dir: Path, world: str, pairs: Optional[int] = None) -> Optional[dict]:
    """``run_dir/eval``'s summary of ``world`` if it covers as many pairs as asked for (the first
    ``pairs`` stored ones, or all), else ``None``: an evaluation on fewer is not finished."""
    path = run_dir / "eval" / f"summary-{load_world(world).name}.json"
    if not path.is_file():
        return None
    stored = len(load_pairs(world))
    summary = json.loads(path.read_text())
    return summary if summary["episodes"] >= (stored if pairs is None else min(pairs, stored)) else None


def evaluation_finished(run_dir: Path, worlds: Sequence[str] = EVALUATION_WORLDS, pairs: Optional[int] = None) -> bool:
    """Whether ``run_dir/eval`` holds a finished summary (:func:`evaluation_summary`) for every world in ``worlds``."""
    return all(evaluation_summary(run_dir, world, pairs) is not None for world in worlds)


SCHEDULERS = ("none", "asha", "median")
STOPPED_FILE = "sweep-stopped.json"  # in a run directory: the scheduler that stopped the cell, and after how many stages
INSTALL_HINT = "the sweep runs on Ray Tune, an optional extra: pip install -e '.[sweep]'"


def _tune():
    """``ray`` and ``ray.tune``, or a one-line SystemExit saying how to install them."""
    try:
        import ray
        from ray import tune
    except ImportError:
        raise SystemExit(INSTALL_HINT) from None
    return ray, tune


def check_cell_dirs(cells: Sequence[Cell], root: Path) -> None:
    """A ValueError if a cell's directory holds a run of another spec, naming each field that differs."""
    for cell in cells:
        run_dir = root / cell.name
        if (run_dir / "progress.json").is_file():
            problems = resume_problems(run_spec(run_dir), cell.spec)
            if problems:
                raise ValueError(f"{run_dir} holds a run of another spec than the sweep's cell ({'; '.join(problems)}): "
                                 "sweep with the run's settings or another --root")


def cell_finished(cell: Cell, root: Path, worlds: Sequence[str], pairs: Optional[int]) -> bool:
    """Whether ``cell``'s curriculum (the cell's, which may append stages to its run's) and the
    evaluations asked for are complete."""
    run_dir = root / cell.name
    return curriculum_finished(run_dir, cell.spec) and (not worlds or evaluation_finished(run_dir, worlds, pairs))


def cell_status(cell: Cell, root: str | Path, worlds: Sequence[str] = EVALUATION_WORLDS,
                pairs: Optional[int] = None) -> dict[str, Any]:
    """Where ``cell``'s run under ``root`` stands, read from its directory alone: nothing is trained,
    locked or started, and Ray is not needed.

    ``state`` is ``"not started"``; ``"another spec"`` (the directory holds a run the sweep would
    refuse, ``problems`` naming the fields); ``"training"`` (stages of the cell's curriculum left,
    whether a process is training it now or it stopped and waits to be resumed: ``idle_seconds``,
    the time since its metrics were last written, tells which); ``"evaluating"`` (trained, some of
    ``worlds`` not yet flown over the pairs asked for); or ``"done"``. With it: ``stages_done`` and
    ``stages``, ``episodes_done`` and ``episodes`` of the cell's curriculum, ``stage_success`` (the
    training success of each completed stage) and ``success`` (each evaluated world's rate, by
    world name).
    """
    run_dir = Path(root) / cell.name
    curriculum = cell.spec.curriculum
    status: dict[str, Any] = {"cell": cell.name, "state": "not started", "problems": [], "stages_done": 0,
                              "stages": len(curriculum), "episodes_done": 0,
                              "episodes": sum(stage.episodes for stage in curriculum), "stage_success": [],
                              "success": {}, "idle_seconds": None}
    if not (run_dir / "progress.json").is_file():
        return status
    problems = resume_problems(run_spec(run_dir), cell.spec)
    if problems:
        return {**status, "state": "another spec", "problems": problems}
    progress, rows = run_progress(run_dir), episode_rows(run_dir)
    completed = progress["completed"]
    status["stage_success"] = [success_rate(stage) or 0.0 for stage in stage_episodes(rows, progress)]
    metrics = run_dir / "metrics.jsonl"
    status.update(stages_done=len(completed), episodes_done=rows[-1]["episode"] if rows else 0,
                  idle_seconds=max(0.0, time.time() - metrics.stat().st_mtime) if metrics.is_file() else None)
    for world in worlds:
        summary = evaluation_summary(run_dir, world, pairs)
        if summary is not None:
            status["success"][load_world(world).name] = summary["success_rate"]
    if len(completed) < len(curriculum):
        status["state"] = "training"
    else:
        status["state"] = "done" if len(status["success"]) == len(worlds) else "evaluating"
    return status


def train_cell(config: dict) -> None:
    """The Tune trial of one cell: train (or resume) its run, then evaluate it. ``config`` holds
    the cell's ``spec`` (JSON), ``run_dir``, ``worlds``, ``pairs`` and torch ``threads``; its
    output goes to ``<run_dir>/sweep.log``."""
    import torch
    from ray import tune

    spec, run_dir = RunSpec.from_json(config["cell"]["spec"]), Path(config["cell"]["run_dir"])
    torch.set_num_threads(config["threads"])

    def report(row: dict) -> None:
        with tempfile.TemporaryDirectory() as pointer:  # the state is the run directory's; Tune keeps where
            (Path(pointer) / "run_dir.txt").write_text(str(run_dir))
            tune.report(row, checkpoint=tune.Checkpoint.from_directory(pointer))

    run_dir.mkdir(parents=True, exist_ok=True)
    with open(run_dir / "sweep.log", "a") as log, contextlib.redirect_stdout(log), contextlib.redirect_stderr(log):
        if not curriculum_finished(run_dir, spec):
            train(run_dir, spec, resume=(run_dir / "checkpoint.pt").is_file(), progress_bar=False, report=report)
        summaries = {}
        for world in config["worlds"]:
            if not evaluation_finished(run_dir, [world], config["pairs"]):
                evaluate(run_dir / "checkpoint.pt", world, run_dir / "eval", pairs=config["pairs"])
            name = load_world(world).name
            summaries[f"success_{name}"] = json.loads((run_dir / "eval" / f"summary-{name}.json").read_text())["success_rate"]
        # every report carries the scheduler's metric: Tune checks it
        final = progress_report(run_dir, spec, run_progress(run_dir))
        tune.report({**final, "evaluated": True, **summaries})


def _scheduler(tune: Any, name: str, stages: int) -> Any:
    """Tune's ASHA or median-stopping scheduler on the success of each completed stage, or ``None``:
    a trial whose actor learned nothing by the end of a stage is stopped there."""
    if name == "none":
        return None
    if name == "asha":
        from ray.tune.schedulers import ASHAScheduler

        # keeps the better half at each rung; a trial that ends its curriculum goes on to its evaluation
        return ASHAScheduler(time_attr="stages_done", metric="stage_success", mode="max", max_t=stages, grace_period=1,
                             reduction_factor=2, stop_last_trials=False)
    from ray.tune.schedulers import MedianStoppingRule

    return MedianStoppingRule(time_attr="stages_done", metric="stage_success", mode="max", grace_period=1)


def run_sweep(cells: Sequence[Cell], root: str | Path, workers: Optional[int] = None,
              worlds: Sequence[str] = EVALUATION_WORLDS, threads: Optional[int] = None, pairs: Optional[int] = None,
              address: Optional[str] = None, scheduler: str = "none", gpus: float = 0.0) -> dict[str, str]:
    """Train and evaluate ``cells`` under ``root`` as Ray Tune trials; each cell's status
    (``"done"``, ``"stopped by the scheduler"``, ``"interrupted"`` or ``"failed: ..."``).

    ``threads`` (default 1) torch threads and as many CPUs per trial, and ``gpus`` GPUs; at most
    ``workers`` trials at a time (default: as many as the CPUs hold). ``address`` (default
    ``RAY_ADDRESS``) joins an existing Ray cluster; without one Ray starts on this machine.
    ``scheduler`` (:data:`SCHEDULERS`) may stop a trial whose training success lags. ``pairs``
    evaluates on the first N stored pairs only.
    """
    if scheduler not in SCHEDULERS:
        raise ValueError(f"scheduler must be one of {list(SCHEDULERS)}, got {scheduler!r}")
    for name, value in (("workers", workers), ("threads", threads)):
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < 1):
            raise ValueError(f"{name} must be an int >= 1 or None, got {value!r}")
    root = Path(root).resolve()
    check_cell_dirs(cells, root)
    status = {cell.name: "done" for cell in cells if cell_finished(cell, root, worlds, pairs)}
    for name in status:
        print(f"[sweep] {name}: finished, skipped", flush=True)
    for cell in cells:
        if cell.name not in status and stopped_by(root / cell.name) == scheduler:
            status[cell.name] = "stopped by the scheduler"
            print(f"[sweep] {cell.name}: stopped by the {scheduler} scheduler before, skipped", flush=True)
    pending = [cell for cell in cells if cell.name not in status]
    if not pending:
        return status
    ray, tune = _tune()
    threads = threads or 1
    address = address or os.environ.get("RAY_ADDRESS")
    started_here = not ray.is_initialized()
    if started_here:
        # "local": a Ray of its own here, never one found running (a `ray start` cluster is joined by --address only)
        ray.init(address=address or "local", include_dashboard=False, log_to_driver=False, configure_logging=False,
                 **({} if address else {"num_cpus": os.cpu_count() or 1}))
    # Tune's pickled experiment state lives and dies with this call (see the module's docstring)
    with contextlib.ExitStack() as cleanup:
        storage = Path(cleanup.enter_context(tempfile.TemporaryDirectory(prefix="mav-sweep-tune-")))
        if started_here:
            cleanup.callback(ray.shutdown)
        _fit(tune, pending, root, storage, worlds, pairs, threads, workers, gpus, scheduler, status)
    return status


def _fit(tune: Any, pending: Sequence[Cell], root: Path, storage: Path, worlds: Sequence[str], pairs: Optional[int],
         threads: int, workers: Optional[int], gpus: float, scheduler: str, status: dict[str, str]) -> None:
    """Run ``pending`` as one fresh Tune experiment in ``storage``, recording each cell's status."""
    trainable = tune.with_resources(train_cell, {"cpu": threads, "gpu": gpus})
    space = {"cell": tune.grid_search([{"name": c.name, "spec": c.spec.to_json(), "run_dir": str(root / c.name)}
                                       for c in pending]),
             "worlds": list(worlds), "pairs": pairs, "threads": threads}
    tuner = tune.Tuner(trainable, param_space=space,
                       tune_config=tune.TuneConfig(max_concurrent_trials=workers,
                                                   scheduler=_scheduler(tune, scheduler, len(pending[0].spec.curriculum))),
                       run_config=tune.RunConfig(name="sweep", storage_path=str(storage), verbose=0,
                                                 failure_config=tune.FailureConfig(max_failures=0)))
    before = signal.getsignal(signal.SIGINT)
    results = tuner.fit()
    # Tune (2.60, the pinned version) swaps in its own SIGINT handler for the run and puts the one it
    # replaced back only when a SIGINT (Ctrl-C) ended the run; its trials read TERMINATED either way
    interrupted = signal.getsignal(signal.SIGINT) is before
    if threading.current_thread() is threading.main_thread():  # where Tune could swap it at all
        signal.signal(signal.SIGINT, before)
    for result in results:
        cell = result.config["cell"]["name"]
        if result.error is not None:
            status[cell] = f"failed: {' '.join(str(result.error).split())[:300]} (see {root / cell / 'sweep.log'})"
        elif result.metrics.get("evaluated"):
            status[cell] = "done"
        elif scheduler != "none" and not interrupted:
            status[cell] = "stopped by the scheduler"
            atomic_write_json({"scheduler": scheduler, "stages_done": result.metrics.get("stages_done")},
                              root / cell / STOPPED_FILE)
        else:  # the sweep itself was stopped (Ctrl-C): the cell resumes on the next run
            status[cell] = "interrupted"
        print(f"[sweep] {cell}: {status[cell]}", flush=True)



def stopped_by(run_dir: Path) -> Optional[str]:
    """The scheduler that stopped the cell in ``run_dir`` in an earlier sweep, or ``None``."""
    path = run_dir / STOPPED_FILE
    if not path.is_file():
        return None
    try:
        scheduler = json.loads(path.read_text()).get("scheduler")
    except (json.JSONDecodeError, AttributeError):
        raise ValueError(f"{path} is not a JSON object naming the scheduler that stopped the cell") from None
    if scheduler not in SCHEDULERS:
        raise ValueError(f"{path} names scheduler {scheduler!r}, not one of {list(SCHEDULERS)}")
    return scheduler
