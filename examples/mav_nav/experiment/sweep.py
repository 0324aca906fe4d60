"""The paper's grid, agent × backend × T × seed, as resumable training runs in parallel processes.

Each cell is one run directory ``<root>/<cell name>`` trained by ``python -m mav_nav train --spec``
on the cell's :class:`~mav_nav.experiment.spec.RunSpec` (so a sweep and a hand-started run are the same thing) and then evaluated into ``<cell>/eval/``. A cell
whose curriculum is complete is not trained again, a stopped one is resumed with ``--resume``, and
a cell whose evaluation summaries exist is not evaluated again, so rerunning the same sweep
command after an interruption only does what is left. A cell directory that holds a run of
another spec is refused, naming the fields, rather than taken for one of its cells.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Optional, Sequence

from spikerl import backends

from mav_nav.experiment.spec import DEFAULT_PRESET, RunSpec, resolve
from mav_nav.experiment.training import curriculum_finished, resume_problems, run_spec
from mav_nav.sim.worlds import load_pairs, load_world

EVALUATION_WORLDS: tuple[str, ...] = ("eval-1", "eval-2", "eval-3")


@dataclass(frozen=True)
class Cell:
    """One training run of the grid: its spec, which names its agent, backend, T and seed."""

    spec: RunSpec

    @property
    def name(self) -> str:
        """The run directory's name, e.g. ``hddpg-stbp-T5-s0``, ``hddpg-stbp-compiled-T5-s0`` (the
        backend's fused form) or ``ddpg-s1`` (DDPG has no backend and no T)."""
        config = self.spec.config
        if self.spec.agent == "ddpg":
            return f"ddpg-s{config.seed}"
        fused = "-compiled" if config.compile and backends.has_fused(config.backend) else ""
        return f"{self.spec.agent}-{config.backend}{fused}-T{config.time_steps}-s{config.seed}"


def grid(agents: Sequence[str], backends: Sequence[str], time_steps: Sequence[int], seeds: Sequence[int],
         preset: str | Path = DEFAULT_PRESET, overrides: Optional[Mapping[str, Any]] = None) -> list[Cell]:
    """Every cell of agents × backends × T × seeds, each once, as ``preset`` with ``overrides``
    (:func:`~mav_nav.experiment.spec.resolve`) and the cell's own agent, backend, T and seed;
    DDPG contributes one cell per seed."""
    for name, values in (("agents", agents), ("seeds", seeds)):
        if not values:
            raise ValueError(f"{name} must not be empty")
    overrides = dict(overrides or {})
    cells: list[Cell] = []
    for agent in agents:
        if agent == "ddpg":
            cells += [Cell(resolve(preset, {**overrides, "agent": agent, "config.seed": seed})) for seed in seeds]
            continue
        if not backends or not time_steps:
            raise ValueError(f"agent {agent!r} needs at least one backend and one T, got {list(backends)} and {list(time_steps)}")
        cells += [Cell(resolve(preset, {**overrides, "agent": agent, "config.backend": backend, "config.time_steps": t,
                                        "config.seed": seed}))
                  for backend in backends for t in time_steps for seed in seeds]
    return list({cell.name: cell for cell in cells}.values())  # a value given twice must not start two runs in one directory


def training_finished(run_dir: Path) -> bool:
    """Whether the run in ``run_dir`` has completed every stage of its curriculum."""
    return curriculum_finished(run_dir)


def evaluation_finished(run_dir: Path, worlds: Sequence[str] = EVALUATION_WORLDS, pairs: Optional[int] = None) -> bool:
    """Whether ``run_dir/eval`` holds a summary for every world in ``worlds`` over as many pairs as
    asked for (the first ``pairs`` stored ones, or all): an evaluation on fewer is not finished."""
    for world in worlds:
        path = run_dir / "eval" / f"summary-{load_world(world).name}.json"
        stored = len(load_pairs(world))
        wanted = stored if pairs is None else min(pairs, stored)
        if not path.is_file() or json.loads(path.read_text())["episodes"] < wanted:
            return False
    return True


def cell_commands(cell: Cell, root: Path, worlds: Sequence[str] = EVALUATION_WORLDS,
                  pairs: Optional[int] = None) -> list[list[str]]:
    """The commands still needed for ``cell``: train (fresh or ``--resume``) on the cell's spec,
    written to ``<root>/specs/<cell>.json``, then evaluate. A ValueError if the cell's directory
    holds a run of another spec, naming each field that differs."""
    run_dir = root / cell.name
    if (run_dir / "progress.json").is_file():
        problems = resume_problems(run_spec(run_dir), cell.spec)
        if problems:
            raise ValueError(f"{run_dir} holds a run of another spec than the sweep's cell ({'; '.join(problems)}): "
                             "sweep with the run's settings or another --root")
    python = [sys.executable, "-m", "mav_nav"]
    commands = []
    if not training_finished(run_dir):
        spec_file = cell.spec.write(root / "specs" / f"{cell.name}.json")
        train = python + ["train", "--spec", str(spec_file), "--out", str(run_dir), "--no-progress"]
        if (run_dir / "checkpoint.pt").is_file():
            train.append("--resume")
        commands.append(train)
    if worlds and not evaluation_finished(run_dir, worlds, pairs):
        commands.append(python + ["evaluate", "--checkpoint", str(run_dir / "checkpoint.pt"), "--worlds", *worlds,
                                  "--out", str(run_dir / "eval"), *(["--pairs", str(pairs)] if pairs is not None else [])])
    return commands


def run_sweep(
    cells: Sequence[Cell],
    root: str | Path,
    workers: int = 2,
    worlds: Sequence[str] = EVALUATION_WORLDS,
    threads: Optional[int] = None,
    pairs: Optional[int] = None,
    poll_seconds: float = 2.0,
) -> dict[str, int]:
    """Run the cells' remaining commands, at most ``workers`` cells at a time.

    Each cell's commands run in order in one child process chain with its output in
    ``<cell>/sweep.log``; ``threads`` (default: CPU cores // workers) is each child's torch thread
    count, so that workers do not oversubscribe the cores. Returns each cell's exit status
    (0 for a cell that had nothing left to do). ``pairs`` evaluates on the first N stored pairs
    only (see :func:`cell_commands`). A cell
    that another process is training (a second sweep over the same root) fails at once with
    that process named in its log, and leaves the other's run untouched.
    """
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    root = Path(root)
    threads = threads or max(1, (os.cpu_count() or 1) // workers)
    env = {**os.environ, "OMP_NUM_THREADS": str(threads), "MKL_NUM_THREADS": str(threads)}
    pending = [(cell, cell_commands(cell, root, worlds, pairs)) for cell in cells]
    status = {cell.name: 0 for cell, commands in pending if not commands}
    for name in status:
        print(f"[sweep] {name}: finished, skipped", flush=True)
    queue = [(cell, commands) for cell, commands in pending if commands]
    running: dict[Cell, tuple[subprocess.Popen, list[list[str]]]] = {}

    def start(cell: Cell, commands: list[list[str]]) -> None:
        log_dir = root / cell.name
        log_dir.mkdir(parents=True, exist_ok=True)
        print(f"[sweep] {cell.name}: {' '.join(commands[0][2:])}", flush=True)
        with (log_dir / "sweep.log").open("a") as log:  # the child keeps its own handle
            running[cell] = (subprocess.Popen(commands[0], stdout=log, stderr=subprocess.STDOUT, env=env), commands[1:])

    while queue or running:
        while queue and len(running) < workers:
            start(*queue.pop(0))
        time.sleep(poll_seconds)
        for cell, (process, rest) in list(running.items()):
            code = process.poll()
            if code is None:
                continue
            del running[cell]
            if code == 0 and rest:
                start(cell, rest)
                continue
            status[cell.name] = code
            print(f"[sweep] {cell.name}: {'done' if code == 0 else f'failed with exit status {code}, see its sweep.log'}",
                  flush=True)
    return status
