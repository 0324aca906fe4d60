"""Deployment metadata: how to feed a spiking actor and how to read it, as plain data.

Encoders, decoders and action maps are not NIR primitives, so a NIR graph of a spiking actor
carries them in its metadata (DESIGN §4): the number of time steps T, the input coding (eq. 3,
with the state normalization of eq. 2), the output decoding (eq. 6) and the action map (eq. 7 or
the generic Box map). This module builds that record from spikerl objects and keeps it in a form
that survives ``nir.write``/``nir.read`` unchanged.

NIR 1.0.8 writes metadata to HDF5 as nested groups and datasets and reads it back as numpy
scalars and arrays, and it cannot store ``None`` or integers beyond 64 bits. So metadata is held
to a small JSON-like vocabulary — ``str``, ``bool``, ``int``, ``float``, lists of one of those
kinds and nested ``dict`` with ``str`` keys — checked before writing (:func:`check_metadata`) and
turned back into plain Python after reading (:func:`plain_metadata`); the two agree exactly.
"""

from __future__ import annotations

import math
from typing import Any, Mapping, Optional, Union

import numpy as np
import torch

from spikerl.coding import ActionMap, BoxActionMap, BoxNormalizer, PopulationNormalizer, RunningNormalizer
from spikerl.validation import check_int

MetadataValue = Union[str, bool, int, float, list, dict]

_INT64 = (-(2**63), 2**63 - 1)

UNIFORM_ENCODING = {
    "name": "uniform",
    "equation": "O_in[t, i] = 1 if s[i] > M[t, i] else 0, M[t, i] ~ U(0, 1) i.i.d. (eq. 3)",
    "input": "normalized state s in [0, 1], one value per input channel",
}
REGULAR_ENCODING = {
    "name": "regular",
    "equation": "O_in[t, i] = floor(0.5 + t*s[i]) - floor(0.5 + (t-1)*s[i]) for t = 1..T (deterministic)",
    "input": "normalized state s in [0, 1], one value per input channel",
}
ENCODINGS = {"bernoulli": UNIFORM_ENCODING, "regular": REGULAR_ENCODING}
RATE_DECODING = {
    "name": "rate",
    "equation": "a[i] = (1/T) * sum_t O_out[t, i] (eq. 6), a in [0, 1]",
}


def _check_value(path: str, value: Any) -> MetadataValue:
    # bool before int: bool is a subclass of int, and it must come back as a bool
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        value = int(value)
        if not _INT64[0] <= value <= _INT64[1]:
            raise ValueError(f"{path} must fit in 64 bits to be stored in HDF5, got {value}")
        return value
    if isinstance(value, (float, np.floating)):
        return float(value)
    if isinstance(value, str):
        return value
    if isinstance(value, Mapping):
        return check_metadata(value, path)
    if isinstance(value, (list, tuple, np.ndarray)):
        items = [_check_value(f"{path}[{i}]", v) for i, v in enumerate(np.asarray(value).tolist() if isinstance(value, np.ndarray) else value)]
        kinds = {type(v) for v in items}
        if any(k in (list, dict) for k in kinds):
            raise TypeError(f"{path} must be a flat list (HDF5 stores it as one array), got nested {value!r}")
        if kinds <= {int, float}:
            # HDF5 stores one array dtype: a mixed list comes back as floats, so make it floats now
            return [float(v) for v in items] if float in kinds else items
        if len(kinds) > 1:
            raise TypeError(f"{path} must hold values of one kind (numbers, bools or strings), got {sorted(k.__name__ for k in kinds)}")
        return items
    raise TypeError(
        f"{path} must be a str, bool, int, float, list of those or dict, got {type(value).__name__} {value!r}"
        " (NIR's HDF5 format cannot store it)"
    )


def check_metadata(metadata: Mapping[str, Any], argument: str = "metadata") -> dict[str, MetadataValue]:
    """Return a plain copy of ``metadata`` that ``nir.write``/``nir.read`` give back unchanged.

    Raises with the path of the first key or value that HDF5 cannot hold (``None``, nested lists,
    keys with ``/``, …). Mixed int/float lists become float lists, as HDF5 would make them.
    """
    if not isinstance(metadata, Mapping):
        raise TypeError(f"{argument} must be a dict, got {type(metadata).__name__} {metadata!r}")
    checked: dict[str, MetadataValue] = {}
    for key, value in metadata.items():
        if not isinstance(key, str) or not key or "/" in key or key == ".":
            raise ValueError(f"{argument} keys must be non-empty strings without '/', got {key!r}")
        checked[key] = _check_value(f"{argument}[{key!r}]", value)
    return checked


def _plain(value: Any) -> Any:
    if isinstance(value, Mapping):
        return {str(k): _plain(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return [_plain(v) for v in value.tolist()] if value.ndim else _plain(value.item())
    if isinstance(value, (bytes, np.bytes_)):
        return bytes(value).decode("utf8")
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, list):
        return [_plain(v) for v in value]
    return value


def plain_metadata(metadata: Mapping[str, Any]) -> dict[str, Any]:
    """``metadata`` as read back by ``nir.read`` (numpy scalars, arrays, bytes) in plain Python."""
    return _plain(metadata) if isinstance(metadata, Mapping) else {}


def normalizer_metadata(normalizer: Union[BoxNormalizer, PopulationNormalizer, RunningNormalizer]) -> dict[str, MetadataValue]:
    """The record of a :class:`~spikerl.coding.BoxNormalizer` (eq. 2 generalised), a
    :class:`~spikerl.coding.PopulationNormalizer`, or a :class:`~spikerl.coding.RunningNormalizer`
    (its statistics as they stand, then the coding of the clipped z-scores)."""
    if isinstance(normalizer, RunningNormalizer):
        return {
            "name": "running",
            "mean": normalizer.mean.tolist(),
            "std": torch.sqrt(normalizer.var + normalizer.epsilon).tolist(),
            "clip": normalizer.clip,
            "channels": normalizer.num_channels,
            "equation": "z = clip((x - mean)/std, -clip, clip), then z coded as 'code' describes",
            "code": normalizer_metadata(normalizer.code),
        }
    if isinstance(normalizer, PopulationNormalizer):
        return {
            "name": "population",
            # flat, row-major: HDF5 metadata holds only flat lists
            "centres": normalizer.centres.flatten().tolist(),
            "fields_per_dim": normalizer.size,
            "sigma": normalizer.sigma[:, 0].tolist(),
            "channels": normalizer.num_channels,
            "equation": "channel d*K + k = exp(-0.5*((x[d] - centres[d*K + k])/sigma[d])**2) with K = fields_per_dim",
        }
    return {
        "name": "box",
        "low": normalizer.low.tolist(),
        "high": normalizer.high.tolist(),
        "out_of_bounds": normalizer.out_of_bounds,
        "channels": normalizer.num_channels,
        "equation": "dims with bounds (-h, h): two channels [max(x, 0)/h, max(-x, 0)/h] (eq. 2); "
        "other dims: one channel (x - low)/(high - low)",
    }


def action_map_metadata(action_map: ActionMap) -> dict[str, MetadataValue]:
    """The record of an action map: the generic Box map's, or what a map of your own returns from
    its ``metadata()`` method (a dict of JSON values with at least ``"name"``)."""
    if isinstance(action_map, BoxActionMap):
        return {
            "name": "box",
            "low": action_map.low.astype(np.float64).tolist(),
            "high": action_map.high.astype(np.float64).tolist(),
            "channels": action_map.channels,
            "population": action_map.population,
            "pairs": action_map.pairs,
            "equation": "action[k] = (high[k] + low[k])/2 + (high[k] - low[k])/2 * (mean(a[k, +]) - mean(a[k, -])), "
            "channels ordered [dim k][+ then -][population]" if action_map.pairs else
            "action[k] = low[k] + (high[k] - low[k]) * mean(a[k]), channels ordered [dim k][population]",
        }
    if callable(getattr(action_map, "metadata", None)):
        return dict(action_map.metadata())
    raise TypeError(
        "action_map must be a BoxActionMap, a map with a metadata() method or a dict describing your own map, "
        f"got {type(action_map).__name__}"
    )


def deployment_metadata(
    time_steps: int,
    normalizer: Optional[Union[BoxNormalizer, Mapping[str, Any]]] = None,
    action_map: Optional[Union[ActionMap, Mapping[str, Any]]] = None,
    encoder: str = "bernoulli",
) -> dict[str, MetadataValue]:
    """The metadata a deployment needs to feed a spiking actor and read its action.

    Args:
        time_steps: T, the number of simulation steps per observation.
        normalizer: how an observation becomes the [0, 1] state the encoder takes: a
            :class:`~spikerl.coding.BoxNormalizer`, :class:`~spikerl.coding.PopulationNormalizer` or
            :class:`~spikerl.coding.RunningNormalizer`, or a dict describing your own (omitted if None).
        action_map: how decoded rates become actions: a
            :class:`~spikerl.coding.BoxActionMap`, a map with a ``metadata()`` method (e.g. the MAV task's
            eq. 7 map) or a dict describing your own (omitted if None).
        encoder: the actor's spike encoder (``AgentConfig.encoder``): ``"bernoulli"`` (eq. 3,
            recorded as ``"uniform"``) or ``"regular"``.

    Returns ``{"time_steps", "encoding", "decoding"[, "action_map"]}``, ready for
    ``to_nir(net, dt, metadata=...)``; the normalizer sits inside ``"encoding"``.
    """
    check_int("time_steps", time_steps)
    if encoder not in ENCODINGS:
        raise ValueError(f"encoder must be one of {sorted(ENCODINGS)}, got {encoder!r}")
    encoding: dict[str, Any] = dict(ENCODINGS[encoder])
    if normalizer is not None:
        if isinstance(normalizer, (BoxNormalizer, PopulationNormalizer, RunningNormalizer)):
            encoding["normalizer"] = normalizer_metadata(normalizer)
        elif isinstance(normalizer, Mapping):
            encoding["normalizer"] = dict(normalizer)
        else:
            raise TypeError(f"normalizer must be a BoxNormalizer, a PopulationNormalizer, a RunningNormalizer or a dict, got {type(normalizer).__name__}")
    record: dict[str, Any] = {"time_steps": time_steps, "encoding": encoding, "decoding": dict(RATE_DECODING)}
    if action_map is not None:
        record["action_map"] = dict(action_map) if isinstance(action_map, Mapping) else action_map_metadata(action_map)
    return check_metadata(record)


def is_finite_number(value: Any) -> bool:
    """True for a real number (not a bool) that is finite."""
    return isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, (bool, np.bool_)) and math.isfinite(float(value))
