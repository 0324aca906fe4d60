"""What the studies that measure trained checkpoints share: their command line, the states they
measure on (from a checkpoint's replay buffer), and how their rows are printed and stored."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import Callable, Sequence

import numpy as np
import torch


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
