"""Atomic files, data-only checkpoints (safetensors with a JSON record) and architecture checks."""

from __future__ import annotations

import glob
import hashlib
import io
import json
import os
import tempfile
import zipfile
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


def _json_bounds(bounds: np.ndarray) -> list:
    """``bounds`` as nested JSON lists, ±inf (an unbounded dimension) as the strings "inf" and
    "-inf": strict JSON has no infinities, and a checkpoint's record is strict JSON."""
    values = bounds.astype(object)
    values[np.isposinf(bounds)], values[np.isneginf(bounds)] = "inf", "-inf"
    return values.tolist()


def box_record(space: gym.spaces.Box) -> dict:
    """A gymnasium ``Box`` as JSON values (bounds, shape, dtype), as checkpoints record spaces."""
    return {"low": _json_bounds(space.low), "high": _json_bounds(space.high), "shape": list(space.shape),
            "dtype": str(space.dtype)}


def box_from_record(record: dict) -> gym.spaces.Box:
    """The ``Box`` of a :func:`box_record`."""
    dtype = np.dtype(record["dtype"])
    low, high = (np.array(record[key], dtype=object).astype(dtype) for key in ("low", "high"))
    return gym.spaces.Box(low, high, tuple(record["shape"]), dtype)


class CheckpointError(ValueError):
    """A file that is not a checkpoint this version can load; the message names the file and why."""


# Checkpoints are safetensors files: tensors, and one JSON record in the header's metadata under
# this key. Nothing in them is code, so loading one can never run any.
RECORD_KEY = "spikerl"
DIGEST_KEY = "sha256"
_HEADER_BYTES = 8  # little-endian u64: the JSON header's length
CONVERT_COMMAND = "python -m spikerl.convert --trust OLD.pt NEW.pt"
ADD_CHECKSUM_COMMAND = "python -c 'import spikerl.agents.checkpoint as c; c.add_checksum(\"FILE\")'"
SB3_ZIP_MESSAGE = ("{path} is a Stable-Baselines3 model zip, not a spikerl checkpoint; it was not read. Load it with "
                   "Stable-Baselines3 itself if you trust its source (its data are pickled), then save it as data with "
                   "spikerl.integrations.sb3_checkpoint.save_model")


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


def read_checkpoint(path: str | Path, trust_unverified: bool = False) -> tuple[dict, dict[str, torch.Tensor]]:
    """The record and tensors of a checkpoint written by :func:`save_checkpoint`.

    Raises ``FileNotFoundError`` for a missing file and :class:`CheckpointError` for anything else
    that is not such a checkpoint: a truncated, corrupt, empty or foreign file, or a checkpoint
    of spikerl's old pickle format (refused unread, with the command that converts it). A file
    without the SHA-256 that :func:`save_checkpoint` writes cannot be verified (a flipped bit in
    a weight would load) and is refused unless ``trust_unverified``; :func:`add_checksum` gives
    such a file, if trusted, its checksum once.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {str(path)!r} does not exist")
    data = path.read_bytes()
    _refuse_pickles(path, data)
    try:
        header, digest = _header_metadata(data)
        record = json.loads(header)
        if not isinstance(record, dict):
            raise ValueError(f"its {RECORD_KEY!r} record is a {type(record).__name__}, not a JSON object")
        tensors = safetensors.torch.load(data)
    except (ValueError, UnicodeDecodeError, SafetensorError, OverflowError, RecursionError) as error:
        raise CheckpointError(f"{path} is not a spikerl checkpoint: {error}") from None
    # a flipped bit in a weight would still parse: only the checksum tells the file is not as saved
    if digest is None and not trust_unverified:
        raise CheckpointError(f"{path} has no {DIGEST_KEY!r} checksum, so it cannot be verified; if you trust its "
                              f"source, add one once with {ADD_CHECKSUM_COMMAND}")
    if digest is not None and digest != _digest(header, tensors):
        raise CheckpointError(f"{path} is corrupt: its content does not match the SHA-256 it was saved with")
    return record, tensors


def add_checksum(path: str | Path) -> Path:
    """Rewrite a trusted checkpoint that has no checksum with one, atomically (record and tensors
    unchanged); a file that has one is checked and left as it is."""
    record, tensors = read_checkpoint(path, trust_unverified=True)
    return save_checkpoint(path, record, tensors) if _header_metadata(Path(path).read_bytes())[1] is None else Path(path)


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
            _refuse_pickles(path, path.read_bytes())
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


def _refuse_pickles(path: Path, data: bytes) -> None:
    """A CheckpointError, unread, for a file of pickled data (``data``: its bytes): a Stable-Baselines3
    zip, pointed to the data-only SB3 checkpoints, or spikerl's old format, with the command that
    converts it."""
    if is_sb3_model_zip(data):
        raise CheckpointError(SB3_ZIP_MESSAGE.format(path=path))
    if _is_pickle(data):
        raise CheckpointError(f"{path} is a pickle checkpoint (spikerl's old format), which can run code when loaded; "
                              f"it was not read. If you trust its source, convert it once: {CONVERT_COMMAND}")


def is_sb3_model_zip(data: bytes) -> bool:
    """A zip that Stable-Baselines3's ``save`` wrote: it names its SB3 version in a member of its
    own (read from the zip's directory, which holds no code)."""
    if not data.startswith(b"PK\x03\x04"):
        return False
    try:
        with zipfile.ZipFile(io.BytesIO(data)) as archive:
            return "_stable_baselines3_version" in archive.namelist()
    except (zipfile.BadZipFile, OSError, ValueError):
        return False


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
    """Each parameter or buffer whose presence, shape or dtype differs between ``module`` and
    ``state`` (a dtype relabelled in a file reads the same bytes as other numbers)."""
    own = module.state_dict()
    problems = []
    for key in sorted(set(own) | set(state)):
        if key not in state:
            problems.append(f"{key} missing from the checkpoint")
        elif key not in own:
            problems.append(f"{key} in the checkpoint but not in this network")
        elif tuple(own[key].shape) != tuple(state[key].shape):
            problems.append(f"{key} has shape {list(state[key].shape)} in the checkpoint but {list(own[key].shape)} here")
        elif own[key].dtype != state[key].dtype:
            problems.append(f"{key} is {state[key].dtype} in the checkpoint but {own[key].dtype} here")
    return problems


def hidden_widths(state: dict[str, torch.Tensor]) -> list[int]:
    """The hidden widths of an MLP from its state dict alone: the output sizes of its 2-D weights
    in layer order, but the last (what a checkpoint's tensors say, before anything is built)."""
    def layer_order(key: str) -> list[tuple[int, int | str]]:
        return [(0, int(part)) if part.isdigit() else (1, part) for part in key.split(".")]
    weights = [state[key] for key in sorted(state, key=layer_order) if key.endswith("weight") and state[key].dim() == 2]
    return [int(w.shape[0]) for w in weights[:-1]]
