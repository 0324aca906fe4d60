"""Argument checks shared by every public entry point.

Each check raises with a message that names the argument, what was expected and what came, so a
researcher sees the mistake at the call that made it instead of as a NaN ten thousand steps later.
"""

from __future__ import annotations

import functools
import math
import numbers
import os
from pathlib import Path
from typing import Sequence

import numpy as np
import torch


def check_int(name: str, value: object, minimum: int = 1) -> int:
    """Return ``value`` if it is an int ≥ ``minimum`` (bools refused), else raise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int >= {minimum}, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value}")
    return int(value)


def check_unit_interval(name: str, value: object, closed_right: bool = False, closed_left: bool = True) -> float:
    """Return ``value`` as float if it lies in [0, 1) (or [0, 1] with ``closed_right``; (0, … without
    ``closed_left``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    value = float(value)
    upper_ok = value <= 1.0 if closed_right else value < 1.0
    lower_ok = value >= 0.0 if closed_left else value > 0.0
    if not (math.isfinite(value) and lower_ok and upper_ok):
        left, right = "[" if closed_left else "(", "]" if closed_right else ")"
        raise ValueError(f"{name} must lie in {left}0, 1{right}, got {value}")
    return value


def check_positive(name: str, value: object) -> float:
    """Return ``value`` as float if it is finite and > 0."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a positive real number, got {type(value).__name__} {value!r}")
    value = float(value)
    if not (math.isfinite(value) and value > 0.0):
        raise ValueError(f"{name} must be finite and > 0, got {value}")
    return value


def check_sizes(name: str, sizes: Sequence[int], minimum_length: int = 2) -> tuple[int, ...]:
    """Return layer sizes as a tuple if there are at least ``minimum_length`` ints ≥ 1."""
    if isinstance(sizes, (str, bytes)) or not isinstance(sizes, Sequence):
        raise TypeError(f"{name} must be a sequence of ints such as [21, 512, 4], got {sizes!r}")
    if len(sizes) < minimum_length:
        raise ValueError(f"{name} must hold at least {minimum_length} sizes (input and output), got {list(sizes)}")
    return tuple(check_int(f"{name}[{i}]", s) for i, s in enumerate(sizes))


def check_tensor(
    name: str,
    value: object,
    ndim: int,
    last_dim: int | None = None,
    layout: str = "",
) -> torch.Tensor:
    """Return ``value`` if it is a floating tensor of ``ndim`` dims (and ``last_dim`` features)."""
    if not isinstance(value, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor {layout}, got {type(value).__name__}")
    if value.dim() != ndim:
        raise ValueError(f"{name} must have {ndim} dims {layout}, got shape {tuple(value.shape)}")
    if last_dim is not None and value.shape[-1] != last_dim:
        raise ValueError(
            f"{name} must have {last_dim} features in its last dim {layout}, got shape {tuple(value.shape)}"
        )
    if not value.is_floating_point():
        raise TypeError(f"{name} must be a floating tensor {layout}, got dtype {value.dtype}")
    if 0 in value.shape:
        raise ValueError(f"{name} must not be empty {layout}, got shape {tuple(value.shape)}")
    return value


def check_spikes(name: str, spikes: object, features: int | None = None, check_values: bool = True) -> torch.Tensor:
    """Return ``spikes`` if it is a time-major ``[T, B, N]`` float tensor of 0.0/1.0.

    ``check_values`` scans every element; it is on by default and may be turned off in a hot
    training loop whose inputs come from the library's own encoder.
    """
    spikes = check_tensor(name, spikes, 3, features, layout="[T, B, N]")
    if check_values:
        detached = spikes.detach()
        if not bool(((detached == 0) | (detached == 1)).all()):
            bad = detached[(detached != 0) & (detached != 1)].flatten()[:3].tolist()
            raise ValueError(f"{name} must hold spikes, only 0.0 and 1.0; found values such as {bad}")
    return spikes


def check_finite(name: str, value: torch.Tensor) -> torch.Tensor:
    """Return ``value`` if it holds no NaN or infinity."""
    if not bool(torch.isfinite(value).all()):
        where = torch.nonzero(~torch.isfinite(value))[0].tolist()
        raise ValueError(f"{name} must be finite, found {value[tuple(where)].item()} at index {where}")
    return value


def check_rates(name: str, rates: object, features: int | None = None) -> torch.Tensor:
    """Return ``rates`` if it is a finite ``[B, N]`` float tensor with values in [0, 1]."""
    rates = check_tensor(name, rates, 2, features, layout="[B, N]")
    check_finite(name, rates)
    if bool(((rates < 0) | (rates > 1)).any()):
        raise ValueError(
            f"{name} must lie in [0, 1], got values in [{rates.min().item():.4g}, {rates.max().item():.4g}]"
        )
    return rates


def check_real_array(name: str, value: object, expected: str) -> np.ndarray:
    """Return ``value`` as a float64 array if it holds real numbers in a regular shape, else raise.

    ``np.asarray(value, dtype=float)`` alone would read the string "1.5" as a number, drop a
    complex value's imaginary part with only a warning, and fail on a ragged list with a message
    that names no argument. ``expected`` says more of what ``name`` should be, e.g. "(a Box's
    lower bounds)".
    """
    try:
        array = np.asarray(value)
    except (TypeError, ValueError) as error:  # ragged nested lists; a tensor numpy cannot read
        raise ValueError(f"{name} must be real numbers {expected}, as an array or lists of equal length; got a "
                         f"{type(value).__name__} that numpy cannot read as an array ({error})") from None
    if array.dtype.kind not in "biuf":
        raise ValueError(f"{name} must be real numbers {expected}, got a {type(value).__name__} of dtype {array.dtype}: "
                         f"{np.array2string(array.reshape(-1)[:4], threshold=4)}")
    return array.astype(np.float64, copy=False)


def check_generator(name: str, generator: object, rows: int) -> object:
    """Return ``generator`` if it is None, a ``torch.Generator`` or a sequence of ``rows`` of them
    (one per row of a batch), else raise."""
    if generator is None or isinstance(generator, torch.Generator):
        return generator
    expected = f"None, one torch.Generator or {rows} of them (one per row)"
    if isinstance(generator, (str, bytes)) or not isinstance(generator, Sequence):
        raise TypeError(f"{name} must be {expected}, got {type(generator).__name__} {generator!r}")
    if len(generator) != rows:
        raise ValueError(f"{name} must be {expected}, got a sequence of {len(generator)}")
    for i, g in enumerate(generator):
        if not isinstance(g, torch.Generator):
            raise TypeError(f"{name}[{i}] must be a torch.Generator, got {type(g).__name__} {g!r}")
    return generator


@functools.lru_cache(maxsize=None)
def device_memory(device: torch.device) -> int | None:
    """Bytes of memory ``device`` has in all (the host's physical memory for the CPU), None where unknown."""
    if device.type == "cpu":
        try:
            return os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
        except (ValueError, OSError, AttributeError):  # no sysconf (Windows) or no such name
            return None
    if device.type == "cuda":
        return torch.cuda.get_device_properties(device).total_memory
    return None


def _bytes(count: float) -> str:
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if count < 1000:
            break
        count /= 1000
    return f"{count:.1f} {unit}" if unit != "B" else f"{int(count)} B"


def check_fits(name: str, value: object, shape: Sequence[int], dtype: torch.dtype, device: torch.device | str,
               what: str) -> None:
    """Raise unless a tensor of ``shape`` and ``dtype`` (``what``, sized by ``name=value``) fits in
    ``device``'s memory, so that a size typed wrong is refused by name before torch tries to allocate it."""
    device = torch.device(device)
    size = math.prod(shape) * dtype.itemsize
    memory = device_memory(device)
    if memory is not None and size > memory:
        raise ValueError(f"{name}={value} would make {what} of shape {list(shape)} ({dtype}) take {_bytes(size)}, more "
                         f"than the {_bytes(memory)} of memory of {device}; {name} must be smaller")


def check_file_path(name: str, path: object) -> Path:
    """Return ``path`` as a Path if it can name a file to write (not None, not an existing directory)."""
    if path is None:
        raise ValueError(f"{name} must be a file path, got None")
    if not isinstance(path, (str, os.PathLike)):
        raise TypeError(f"{name} must be a file path (str or Path), got {type(path).__name__} {path!r}")
    if Path(path).is_dir():
        raise IsADirectoryError(f"{name} must be a file path, got {str(path)!r}, which is a directory; "
                                f"name a file in it, e.g. {str(Path(path) / 'agent.pt')!r}")
    return Path(path)
