"""Atomic checkpoint files and architecture checks."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path

import torch
from torch import nn


def atomic_save(data: dict, path: str | Path) -> Path:
    """Write ``data`` with ``torch.save`` to a temporary file beside ``path``, then rename it over.

    A crash mid-write leaves the previous file at ``path`` intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            torch.save(data, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def load_checkpoint(path: str | Path) -> dict:
    """Read a checkpoint written by :func:`atomic_save`.

    Checkpoints hold pickled normalizers and action maps, so only load files you trust.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    return torch.load(path, map_location="cpu", weights_only=False)


def check_architecture(name: str, module: nn.Module, state: dict) -> None:
    """Raise ``ValueError`` naming every parameter whose presence or shape differs from ``state``."""
    own = module.state_dict()
    problems = []
    for key in sorted(set(own) | set(state)):
        if key not in state:
            problems.append(f"{key} missing from the checkpoint")
        elif key not in own:
            problems.append(f"{key} in the checkpoint but not in this network")
        elif tuple(own[key].shape) != tuple(state[key].shape):
            problems.append(f"{key} has shape {list(state[key].shape)} in the checkpoint but {list(own[key].shape)} here")
    if problems:
        raise ValueError(f"checkpoint does not fit this {name}: " + "; ".join(problems))
