"""Atomic checkpoint files and architecture checks."""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Callable

import torch
from torch import nn


def atomic_write(path: str | Path, write: Callable[[BinaryIO], None]) -> Path:
    """Call ``write(file)`` on a temporary file beside ``path``, then rename it over ``path``.

    A crash or an exception mid-write leaves the previous file at ``path`` intact.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        os.fchmod(fd, 0o644)  # mkstemp makes 0600; a result file should read like any other
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
    return path


def atomic_save(data: dict, path: str | Path) -> Path:
    """``torch.save(data)`` to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda f: torch.save(data, f))


def atomic_write_json(data: object, path: str | Path) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda f: f.write(json.dumps(data, indent=1).encode()))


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
