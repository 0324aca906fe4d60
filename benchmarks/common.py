"""Timing and memory helpers shared by the benchmark scripts (not part of the library)."""

from __future__ import annotations

import argparse
import json
import statistics
import time
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch


def median_time(fn: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    """Median wall time of ``fn()`` in seconds over ``repeats`` calls after ``warmup`` calls."""
    for _ in range(warmup):
        fn()
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        samples.append(time.perf_counter() - start)
    return statistics.median(samples)


def interleaved_median_times(fns: dict[str, Callable[[], object]], repeats: int, warmup: int = 3) -> dict[str, float]:
    """Median wall time (s) of each ``fns[k]()``, timed in turns (round-robin) so that every
    function sees the same machine: drifts in load hit all of them alike."""
    for fn in fns.values():
        for _ in range(warmup):
            fn()
    samples: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeats):
        for key, fn in fns.items():
            start = time.perf_counter()
            fn()
            samples[key].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in samples.items()}


def saved_for_backward_bytes(fn: Callable[[], torch.Tensor]) -> int:
    """Bytes of distinct tensor storage that autograd keeps between ``fn()``'s forward and backward."""
    storages: dict[int, int] = {}

    def pack(t: torch.Tensor) -> torch.Tensor:
        storage = t.untyped_storage()
        storages[storage.data_ptr()] = storage.nbytes()
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        loss = fn()
    loss.backward()
    return sum(storages.values())


def reset_peak_rss() -> None:
    """Reset the kernel's high-water mark of this process's resident memory (Linux)."""
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")


def rss_bytes(field: str) -> int:
    """``VmRSS`` or ``VmHWM`` of this process in bytes (Linux)."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) * 1024
    raise RuntimeError(f"{field} not in /proc/self/status")


def checkpoint_parser(description: str, states: int, what: str) -> argparse.ArgumentParser:
    """The command line of a script that measures trained checkpoints on states from their replay
    buffers: ``--checkpoints`` (``what``), ``--states`` (default ``states``), ``--seed``, ``--json``."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True, help=what)
    parser.add_argument("--states", type=int, default=states, help="buffer states per checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    return parser


def replay_states(agent, count: int, seed: int, checkpoint: Path) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` (actor states, critic inputs) drawn without replacement from ``agent``'s replay
    buffer (the one saved in ``checkpoint``), the same ones for every checkpoint of one buffer
    size under one ``seed``; a critic input is the state and what only an asymmetric critic sees."""
    if len(agent.replay) < count:
        raise SystemExit(f"{checkpoint} holds {len(agent.replay)} stored transitions, fewer than --states {count}")
    index = np.random.default_rng(seed).choice(len(agent.replay), count, replace=False)
    states = torch.as_tensor(agent.replay.states[index])
    return states, torch.cat((states, torch.as_tensor(agent.replay.critic_extras[index])), dim=1)


def measure_checkpoints(checkpoints: Sequence[Path], measure: Callable[[Path], dict], header: str,
                        line: Callable[[dict], str], json_path: Path | None, **settings: object) -> list[dict]:
    """Print ``header``, then ``line(row)`` for each checkpoint's ``row = measure(checkpoint)`` as
    it is measured; write ``settings`` and the rows to ``json_path`` when given."""
    print(header)
    rows = []
    for checkpoint in checkpoints:
        rows.append(measure(checkpoint))
        print(line(rows[-1]), flush=True)
    if json_path:
        json_path.write_text(json.dumps({**settings, "rows": rows}, indent=1))
    return rows
