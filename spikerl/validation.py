"""Argument checks shared by every public entry point.

Each check raises with a message that names the argument, what was expected and what came, so a
researcher sees the mistake at the call that made it instead of as a NaN ten thousand steps later.
"""

from __future__ import annotations

import math
import numbers
from typing import Sequence

import torch


def check_int(name: str, value: object, minimum: int = 1) -> int:
    """Return ``value`` if it is an int ≥ ``minimum`` (bools refused), else raise."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int >= {minimum}, got {type(value).__name__} {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be an int >= {minimum}, got {value}")
    return int(value)


def check_unit_interval(name: str, value: object, closed_right: bool = False) -> float:
    """Return ``value`` as float if it lies in [0, 1) (or [0, 1] with ``closed_right``)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a real number, got {type(value).__name__} {value!r}")
    value = float(value)
    upper_ok = value <= 1.0 if closed_right else value < 1.0
    if not (math.isfinite(value) and value >= 0.0 and upper_ok):
        bracket = "]" if closed_right else ")"
        raise ValueError(f"{name} must lie in [0, 1{bracket}, got {value}")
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
