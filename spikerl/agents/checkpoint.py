"""Atomic files, data-only checkpoints (safetensors with a JSON record) and architecture checks."""

from __future__ import annotations

import glob
import hashlib
import json
import os
import tempfile
from pathlib import Path
from typing import BinaryIO, Callable

import gymnasium as gym
import numpy as np
import safetensors.torch
import torch
from safetensors import SafetensorError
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


def atomic_write_json(data: object, path: str | Path) -> Path:
    """Write ``data`` as indented JSON to ``path`` atomically (see :func:`atomic_write`)."""
    return atomic_write(path, lambda f: f.write(json.dumps(data, indent=1).encode()))


def stale_temporaries(path: str | Path) -> list[Path]:
    """The temporary files that interrupted :func:`atomic_write` calls for ``path`` left beside it."""
    path = Path(path)
    return sorted(path.parent.glob(f".{glob.escape(path.name)}.*.tmp")) if path.parent.is_dir() else []


def remove_stale_temporaries(path: str | Path) -> list[Path]:
    """Delete :func:`stale_temporaries` of ``path`` and return them. Only call it while no other
    process can be writing ``path`` (a training run holds its directory's lock)."""
    removed = stale_temporaries(path)
    for tmp in removed:
        tmp.unlink(missing_ok=True)
    return removed


def box_record(space: gym.spaces.Box) -> dict:
    """A gymnasium ``Box`` as JSON values (bounds, shape, dtype), as checkpoints record spaces."""
    return {"low": space.low.tolist(), "high": space.high.tolist(), "shape": list(space.shape), "dtype": str(space.dtype)}


def box_from_record(record: dict) -> gym.spaces.Box:
    """The ``Box`` of a :func:`box_record`."""
    dtype = np.dtype(record["dtype"])
    return gym.spaces.Box(np.array(record["low"], dtype=dtype), np.array(record["high"], dtype=dtype),
                          tuple(record["shape"]), dtype)


class CheckpointError(ValueError):
    """A file that is not a checkpoint this version can load; the message names the file and why."""


# Checkpoints are safetensors files: tensors, and one JSON record in the header's metadata under
# this key. Nothing in them is code, so loading one can never run any.
RECORD_KEY = "spikerl"
DIGEST_KEY = "sha256"
_HEADER_BYTES = 8  # little-endian u64: the JSON header's length
CONVERT_COMMAND = "python -m spikerl.convert --trust OLD.pt NEW.pt"


def save_checkpoint(path: str | Path, record: dict, tensors: dict[str, torch.Tensor]) -> Path:
    """Write ``record`` (JSON values only) and ``tensors`` (name → tensor) to ``path`` atomically,
    with a SHA-256 of both that :func:`read_checkpoint` checks."""
    header = json.dumps(record, allow_nan=False)  # strict JSON: a NaN here would not read back
    tensors = {name: t.detach().cpu().contiguous() for name, t in tensors.items()}
    payload = safetensors.torch.save(tensors, metadata={RECORD_KEY: header, DIGEST_KEY: _digest(header, tensors)})
    return atomic_write(path, lambda f: f.write(payload))


def _digest(header: str, tensors: dict[str, torch.Tensor]) -> str:
    """SHA-256 of a record and its tensors (names, dtypes, shapes and bytes, in name order)."""
    digest = hashlib.sha256(header.encode())
    for name in sorted(tensors):
        tensor = tensors[name]
        digest.update(f"\0{name}\0{tensor.dtype}\0{list(tensor.shape)}\0".encode())
        digest.update(tensor.contiguous().numpy().tobytes())  # empty tensors too (a byte view is not)
    return digest.hexdigest()


def read_checkpoint(path: str | Path) -> tuple[dict, dict[str, torch.Tensor]]:
    """The record and tensors of a checkpoint written by :func:`save_checkpoint`.

    Raises ``FileNotFoundError`` for a missing file and :class:`CheckpointError` for anything else
    that is not such a checkpoint: a truncated, corrupt, empty or foreign file, or a checkpoint
    of spikerl's old pickle format (refused unread, with the command that converts it).
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    data = path.read_bytes()
    if _is_pickle(data):
        raise CheckpointError(f"{path} is a pickle checkpoint (spikerl's old format), which can run code when loaded; "
                              f"it was not read. If you trust its source, convert it once: {CONVERT_COMMAND}")
    try:
        header, digest = _header_metadata(data)
        record = json.loads(header)
        if not isinstance(record, dict):
            raise ValueError(f"its {RECORD_KEY!r} record is a {type(record).__name__}, not a JSON object")
        tensors = safetensors.torch.load(data)
    except (ValueError, UnicodeDecodeError, SafetensorError, OverflowError, RecursionError) as error:
        raise CheckpointError(f"{path} is not a spikerl checkpoint: {error}") from None
    # a flipped bit in a weight would still parse: only the checksum tells the file is not as saved
    if digest is not None and digest != _digest(header, tensors):
        raise CheckpointError(f"{path} is corrupt: its content does not match the SHA-256 it was saved with")
    return record, tensors


def checkpoint_record(path: str | Path) -> dict:
    """The JSON record an agent checkpoint was saved with (its description, codings, counters,
    module names and metadata), read from its header alone: the tensors are neither read nor
    checked, so this is cheap on a large file. Loading the agent checks the whole file."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    with open(path, "rb") as f:
        head = f.read(_HEADER_BYTES)
        if _is_pickle(head + f.read(1)):
            raise CheckpointError(f"{path} is a pickle checkpoint (spikerl's old format); convert it once: {CONVERT_COMMAND}")
        length = int.from_bytes(head, "little") if len(head) == _HEADER_BYTES else 0
        f.seek(0)
        data = f.read(_HEADER_BYTES + min(length, path.stat().st_size))
    try:
        record = json.loads(_header_metadata(data)[0])
    except (ValueError, UnicodeDecodeError, RecursionError) as error:
        raise CheckpointError(f"{path} is not a spikerl checkpoint: {error}") from None
    if not isinstance(record, dict):
        raise CheckpointError(f"{path} has a record that is not a JSON object")
    return record


def checkpoint_metadata(path: str | Path) -> dict:
    """The ``metadata`` an agent checkpoint was saved with (``{}`` where none was), read from its
    header alone (:func:`checkpoint_record`)."""
    metadata = checkpoint_record(path).get("metadata", {})
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{path} has a metadata record that is not a JSON object")
    return metadata


def replace_metadata(path: str | Path, metadata: dict) -> Path:
    """Rewrite the agent checkpoint at ``path`` with ``metadata`` in place of its own, atomically;
    its tensors and the rest of its record are unchanged (and checked on the way)."""
    if not isinstance(metadata, dict):
        raise ValueError(f"metadata must be a dict of JSON values, got {type(metadata).__name__}")
    record, tensors = read_checkpoint(path)
    return save_checkpoint(path, {**record, "metadata": metadata}, tensors)


def _is_pickle(data: bytes) -> bool:
    """A torch.save zip archive, or a bare pickle stream (PROTO 2-5), spikerl's first format; a
    safetensors file whose header length happens to start with byte 0x80 has its header's
    ``{`` at byte 8."""
    return data.startswith(b"PK\x03\x04") or (len(data) > 1 and data[0] == 0x80 and 2 <= data[1] <= 5
                                                and data[_HEADER_BYTES:_HEADER_BYTES + 1] != b"{")


def _header_metadata(data: bytes) -> tuple[str, str | None]:
    """The record (JSON text) and checksum in a safetensors header's metadata; checkpoints written
    before the checksum existed have none."""
    if len(data) < _HEADER_BYTES:
        raise ValueError(f"{len(data)} bytes is too short for a safetensors header")
    length = int.from_bytes(data[:_HEADER_BYTES], "little")
    if length > len(data) - _HEADER_BYTES:
        raise ValueError(f"its header claims {length} bytes, the file holds {len(data) - _HEADER_BYTES} after it")
    header = json.loads(data[_HEADER_BYTES:_HEADER_BYTES + length].decode("utf-8"))
    metadata = header.get("__metadata__") if isinstance(header, dict) else None
    if not isinstance(metadata, dict) or not isinstance(metadata.get(RECORD_KEY), str):
        raise ValueError(f"it has no {RECORD_KEY!r} record in its metadata")
    digest = metadata.get(DIGEST_KEY)
    if digest is not None and not isinstance(digest, str):
        raise ValueError(f"its {DIGEST_KEY!r} is not a string")
    return metadata[RECORD_KEY], digest


def architecture_problems(module: nn.Module, state: dict) -> list[str]:
    """Each parameter or buffer whose presence or shape differs between ``module`` and ``state``."""
    own = module.state_dict()
    problems = []
    for key in sorted(set(own) | set(state)):
        if key not in state:
            problems.append(f"{key} missing from the checkpoint")
        elif key not in own:
            problems.append(f"{key} in the checkpoint but not in this network")
        elif tuple(own[key].shape) != tuple(state[key].shape):
            problems.append(f"{key} has shape {list(state[key].shape)} in the checkpoint but {list(own[key].shape)} here")
    return problems
