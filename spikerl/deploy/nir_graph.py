"""A :class:`~spikerl.SpikingMLP` as a NIR graph, and back.

The Neuromorphic Intermediate Representation (NIR, package ``nir``) is the format that
Lava/Loihi, SpiNNaker2, Rockpool/Xylo, Norse and snnTorch read. A SpikingMLP becomes the chain::

    Input → Affine(W₁, b₁) → CubaLIF₁ → Affine(W₂, b₂) → CubaLIF₂ → … → Output

with a layer whose δc = 0 written as ``LIF``. :func:`to_nir` states and derives the mapping of
TS-LIF (eq. 5) onto NIR's continuous-time neurons; :func:`from_nir` inverts it and refuses, with
:class:`UnsupportedGraphError` naming the node and the reason, every graph a SpikingMLP cannot
represent. The backend plays no part: every backend emits the same forward spikes.
"""

from __future__ import annotations

import os
from typing import Any, Mapping, Optional, Union

import nir
import numpy as np
import torch

from spikerl.deploy.metadata import check_metadata, is_finite_number, plain_metadata
from spikerl.networks import BackendSpec, SpikingMLP
from spikerl.neurons import TSLIF, Rectangular, SurrogateLike
from spikerl.validation import check_positive

PathLike = Union[str, "os.PathLike[str]"]

FORMAT = "spikerl.SpikingMLP"
FORMAT_VERSION = 1
RESERVED_KEY = "spikerl"
UPDATE_ORDER = (
    "per step t: I[t] = I[t-1] + dt/tau_syn*(-I[t-1] + w_in*S[t]) (current first); "
    "v[t] = v'[t-1] + dt/tau_mem*(v_leak - v'[t-1] + r*I[t]) with v'[t-1] the previous voltage after "
    "its reset (v_reset where z[t-1] = 1); z[t] = 1 iff v[t] > v_threshold (H(0) = 0); "
    "state starts at I = v = 0, z = 0"
)

_NEURONS = (nir.CubaLIF, nir.LIF)
_SYNAPSES = (nir.Affine, nir.Linear)
_SUPPORTED = "Input, Affine, Linear, CubaLIF, LIF, Output"


class UnsupportedGraphError(ValueError):
    """A NIR graph that a SpikingMLP cannot represent; the message names the node and the reason."""


def _time_constant(decay: float, dt: float) -> float:
    # the one expression for τ = dt/(1 − δ); from_nir repeats it to test its exactness hint
    return dt / (1.0 - decay)


def _check_dt(dt: object, argument: str = "dt") -> float:
    return check_positive(argument, dt)


def tslif_to_nir(neuron: TSLIF, size: int, dt: float) -> Union[nir.CubaLIF, nir.LIF]:
    """The NIR neuron node for a layer of ``size`` TS-LIF neurons at step ``dt`` (see :func:`to_nir`).

    Each node's metadata also holds the exact decays under ``"spikerl"``: τ = dt/(1 − δ) is not
    injective in floating point (about one δ in ten would come back one ulp off), and
    :func:`from_nir` uses the recorded δ only where it reproduces the stored τ bit for bit.
    """
    dt = _check_dt(dt)
    tau_mem = _time_constant(neuron.decay_voltage, dt)

    def full(value: float) -> np.ndarray:
        return np.full(size, value, dtype=np.float64)

    if neuron.decay_current == 0.0:
        return nir.LIF(
            tau=full(tau_mem),
            r=full(tau_mem / dt),
            v_leak=full(0.0),
            v_threshold=full(neuron.threshold),
            v_reset=full(0.0),
            metadata={RESERVED_KEY: {"decay_voltage": neuron.decay_voltage}},
        )
    tau_syn = _time_constant(neuron.decay_current, dt)
    return nir.CubaLIF(
        tau_syn=full(tau_syn),
        tau_mem=full(tau_mem),
        r=full(tau_mem / dt),
        v_leak=full(0.0),
        v_threshold=full(neuron.threshold),
        v_reset=full(0.0),
        w_in=full(tau_syn / dt),
        metadata={RESERVED_KEY: {"decay_current": neuron.decay_current, "decay_voltage": neuron.decay_voltage}},
    )


def to_nir(net: SpikingMLP, dt: float = 1e-3, metadata: Optional[Mapping[str, Any]] = None) -> nir.NIRGraph:
    """Export ``net`` as the NIR chain Input → (Affine → CubaLIF or LIF) per layer → Output.

    Args:
        net: the spiking network; its backend does not matter to the graph.
        dt: the time step, in seconds, that one TS-LIF step stands for.
        metadata: what a deployment needs besides the graph, e.g.
            :func:`~spikerl.deploy.deployment_metadata` (T, encoding, decoding, action map). Stored
            in ``graph.metadata`` next to ``"dt"`` and spikerl's own record under ``"spikerl"``;
            values must be JSON-like (see :func:`~spikerl.deploy.check_metadata`).

    **The mapping.** NIR's CubaLIF is ``τ_syn İ = −I + w_in S``, ``τ_mem v̇ = (v_leak − v) + r I``,
    spike ``z = 1`` iff ``v > v_threshold``, then ``v ← v_reset``. Its forward Euler step of
    length dt, with S[t] = Wₙ Oₙ₋₁ᵗ + bₙ the Affine node's output, is::

        I[t] = (1 − dt/τ_syn) I[t−1] + (dt/τ_syn) w_in S[t]
        v[t] = (1 − dt/τ_mem) v'[t−1] + (dt/τ_mem)(v_leak + r I[t])

    where v'[t−1] is v[t−1] after its reset. Setting

        τ_syn = dt/(1 − δc),  τ_mem = dt/(1 − δv),  w_in = τ_syn/dt,  r = τ_mem/dt,
        v_leak = 0,  v_reset = 0,  v_threshold = u_th

    gives 1 − dt/τ_syn = δc, (dt/τ_syn) w_in = 1, 1 − dt/τ_mem = δv, (dt/τ_mem) r = 1 and
    v'[t−1] = (1 − Oᵗ⁻¹) Uᵗ⁻¹, so the step is exactly eq. 5::

        Cᵗ = δc Cᵗ⁻¹ + Wₙ Oₙ₋₁ᵗ + bₙ,  Uᵗ = δv Uᵗ⁻¹ (1 − Oᵗ⁻¹) + Cᵗ,  Oᵗ = H(Uᵗ − u_th).

    NIR's LIF (``τ v̇ = (v_leak − v) + r I``) with τ = dt/(1 − δv), r = τ/dt is the same step with
    I[t] = S[t], i.e. δc = 0; such layers are exported as LIF.

    **Update order** (a simulator must follow it to reproduce the spikes): within a step, the
    current is updated first; then the voltage, from the previous step's voltage with that step's
    reset applied and the *new* current; then the threshold, strictly (H(0) = 0: v equal to
    v_threshold does not spike). All state starts at zero. The Input node takes the spikes of
    ``spikerl.uniform_encode`` one step at a time; ``graph.metadata["spikerl"]["update_order"]``
    repeats this for the reader of the file.
    """
    if not isinstance(net, SpikingMLP):
        raise TypeError(f"net must be a spikerl SpikingMLP, got {type(net).__name__}")
    dt = _check_dt(dt)
    nodes: dict[str, nir.NIRNode] = {"input": nir.Input(input_type=np.array([net.sizes[0]]))}
    chain = ["input"]
    for n, (layer, neuron) in enumerate(zip(net.layers, net.neurons), start=1):
        weight = layer.weight.detach().cpu().numpy().copy()
        if layer.bias is None:
            nodes[f"fc{n}"] = nir.Linear(weight=weight)
        else:
            nodes[f"fc{n}"] = nir.Affine(weight=weight, bias=layer.bias.detach().cpu().numpy().copy())
        nodes[f"lif{n}"] = tslif_to_nir(neuron, layer.out_features, dt)
        chain += [f"fc{n}", f"lif{n}"]
    nodes["output"] = nir.Output(output_type=np.array([net.sizes[-1]]))
    chain.append("output")
    own = {
        "dt": dt,
        RESERVED_KEY: {
            "format": FORMAT,
            "format_version": FORMAT_VERSION,
            "sizes": list(net.sizes),
            "update_order": UPDATE_ORDER,
        },
    }
    record = check_metadata(metadata or {})
    for key, value in own.items():
        # a re-export may pass a read graph's metadata back in; anything else under these keys
        # would be overwritten, so it is refused instead
        if key in record and record[key] != check_metadata({key: value})[key]:
            raise ValueError(
                f"metadata[{key!r}] is written by to_nir ({value!r}); got a different {record[key]!r}"
                + (": pass the time step as dt=" if key == "dt" else "")
            )
    record.update(check_metadata(own))
    return nir.NIRGraph(nodes=nodes, edges=list(zip(chain[:-1], chain[1:])), metadata=record)


def _refuse(name: str, node: Any, reason: str) -> UnsupportedGraphError:
    return UnsupportedGraphError(f"node {name!r} ({type(node).__name__}): {reason}")


def _array(name: str, node: Any, parameter: str, size: Optional[int] = None) -> np.ndarray:
    value = getattr(node, parameter, None)
    if value is None:
        raise _refuse(name, node, f"{parameter} is missing")
    array = np.asarray(value)
    if not np.issubdtype(array.dtype, np.number) or np.issubdtype(array.dtype, np.complexfloating):
        raise _refuse(name, node, f"{parameter} must be real numbers, got dtype {array.dtype}")
    if size is not None and array.shape not in ((), (size,)):
        raise _refuse(name, node, f"{parameter} must be a scalar or have shape ({size},) like the layer, got shape {array.shape}")
    if not np.isfinite(array).all():
        raise _refuse(name, node, f"{parameter} must be finite, got {array.flatten()[~np.isfinite(array.flatten())][:3].tolist()}")
    return array


def _layer_value(name: str, node: Any, parameter: str, size: int) -> float:
    """The one value of ``parameter`` shared by the layer's neurons (SpikingMLP: one TSLIF per layer)."""
    array = _array(name, node, parameter, size)
    first = float(array.flat[0])
    if not (array == array.flat[0]).all():
        raise _refuse(
            name,
            node,
            f"{parameter} differs between neurons of the layer (from {float(array.min())!r} to {float(array.max())!r});"
            " a SpikingMLP has one TS-LIF parameter set per layer",
        )
    return first


def _decay(name: str, node: Any, parameter: str, size: int, dt: float, hint: Any) -> float:
    """δ = 1 − dt/τ, checked to lie in [0, 1); the node's exact δ hint if it reproduces τ."""
    tau = _layer_value(name, node, parameter, size)
    if is_finite_number(hint) and 0.0 <= float(hint) < 1.0 and _time_constant(float(hint), dt) == tau:
        return float(hint)
    if tau <= 0.0:
        raise _refuse(name, node, f"{parameter} = {tau!r} must be > 0")
    decay = 1.0 - dt / tau
    if not 0.0 <= decay < 1.0:
        raise _refuse(
            name,
            node,
            f"{parameter} = {tau!r} at dt = {dt!r} maps to decay 1 - dt/{parameter} = {decay!r}, outside [0, 1);"
            f" TS-LIF needs {parameter} >= dt",
        )
    return decay


def _check_gain(name: str, node: Any, parameter: str, size: int, expected: float, rtol: float, why: str) -> None:
    value = _layer_value(name, node, parameter, size)
    if not abs(value - expected) <= rtol * abs(expected):
        raise _refuse(
            name,
            node,
            f"{parameter} = {value!r} is inconsistent with the TS-LIF mapping, which needs {why} = {expected!r}"
            f" (relative tolerance {rtol:g})",
        )


def _check_zero(name: str, node: Any, parameter: str, size: int) -> None:
    array = _array(name, node, parameter, size)
    if (array != 0).any():
        raise _refuse(name, node, f"{parameter} must be 0 for TS-LIF, got {array.flatten()[array.flatten() != 0][:3].tolist()}")


def nir_to_tslif(
    name: str, node: Union[nir.CubaLIF, nir.LIF], size: int, dt: float, surrogate: SurrogateLike = Rectangular(), rtol: float = 1e-6
) -> TSLIF:
    """The TS-LIF parameters of a CubaLIF or LIF node of ``size`` neurons (the inverse of :func:`tslif_to_nir`).

    ``r`` and ``w_in`` must match τ/dt to ``rtol`` (relative); the network then uses the exact
    mapping, so a tolerated deviation (float32 storage by another tool) does not enter the spikes.
    """
    own = node.metadata.get(RESERVED_KEY, {}) if isinstance(node.metadata, Mapping) else {}
    hints = plain_metadata(own) if isinstance(own, Mapping) else {}
    _check_zero(name, node, "v_leak", size)
    _check_zero(name, node, "v_reset", size)
    if isinstance(node, nir.LIF):
        decay_current = 0.0
        decay_voltage = _decay(name, node, "tau", size, dt, hints.get("decay_voltage"))
        _check_gain(name, node, "r", size, _layer_value(name, node, "tau", size) / dt, rtol, "r = tau/dt")
    else:
        decay_current = _decay(name, node, "tau_syn", size, dt, hints.get("decay_current"))
        decay_voltage = _decay(name, node, "tau_mem", size, dt, hints.get("decay_voltage"))
        _check_gain(name, node, "r", size, _layer_value(name, node, "tau_mem", size) / dt, rtol, "r = tau_mem/dt")
        _check_gain(name, node, "w_in", size, _layer_value(name, node, "tau_syn", size) / dt, rtol, "w_in = tau_syn/dt")
    threshold = _layer_value(name, node, "v_threshold", size)
    if threshold <= 0.0:
        raise _refuse(name, node, f"v_threshold = {threshold!r} must be > 0 (TS-LIF threshold u_th > 0)")
    return TSLIF(decay_current, decay_voltage, threshold, surrogate)


def _chain(graph: nir.NIRGraph) -> list[str]:
    """The node names from Input to Output, after refusing every non-chain topology."""
    nodes, edges = graph.nodes, [(str(a), str(b)) for a, b in graph.edges]
    for name, node in nodes.items():
        if not isinstance(node, (nir.Input, nir.Output) + _SYNAPSES + _NEURONS):
            reason = "nested graphs are not supported" if isinstance(node, nir.NIRGraph) else "node type not supported"
            raise _refuse(name, node, f"{reason}; a SpikingMLP is built from {_SUPPORTED}")
    for a, b in edges:
        for end in (a, b):
            if end not in nodes:
                raise UnsupportedGraphError(f"edge ({a!r}, {b!r}) names node {end!r}, which is not in the graph")
    successors: dict[str, list[str]] = {name: [] for name in nodes}
    predecessors: dict[str, list[str]] = {name: [] for name in nodes}
    for a, b in edges:
        successors[a].append(b)
        predecessors[b].append(a)

    # depth-first from the Input: the edge that closes a loop is the one pointing back onto the
    # current path, which names the recurrent connection rather than a forward edge of the loop
    finished: set[str] = set()

    def visit(name: str, path: list[str]) -> None:
        path.append(name)
        for successor in successors[name]:
            if successor in path:
                raise _refuse(name, nodes[name], f"recurrent edge ({name!r} -> {successor!r}) closes a loop; a SpikingMLP is feed-forward")
            if successor not in finished:
                visit(successor, path)
        path.pop()
        finished.add(name)

    starts = [n for n, node in nodes.items() if isinstance(node, nir.Input)] + list(nodes)
    for start in starts:
        if start not in finished:
            visit(start, [])
    for name in nodes:
        if len(successors[name]) > 1:
            raise _refuse(name, nodes[name], f"branches to {successors[name]}; a SpikingMLP is a single chain")
        if len(predecessors[name]) > 1:
            raise _refuse(name, nodes[name], f"merges inputs from {predecessors[name]}; a SpikingMLP is a single chain")
    inputs = [n for n, node in nodes.items() if isinstance(node, nir.Input)]
    outputs = [n for n, node in nodes.items() if isinstance(node, nir.Output)]
    if len(inputs) != 1 or len(outputs) != 1:
        raise UnsupportedGraphError(f"graph must have exactly one Input and one Output node, got inputs {inputs} and outputs {outputs}")
    chain = [inputs[0]]
    while successors[chain[-1]]:
        chain.append(successors[chain[-1]][0])
    if chain[-1] != outputs[0]:
        raise _refuse(chain[-1], nodes[chain[-1]], f"the chain from {inputs[0]!r} ends here without reaching the Output {outputs[0]!r}")
    stray = [n for n in nodes if n not in chain]
    if stray:
        raise _refuse(stray[0], nodes[stray[0]], f"not on the chain from {inputs[0]!r} to {outputs[0]!r}; a SpikingMLP is a single chain")
    return chain


def _width(name: str, node: Any, types: Any, key: str) -> Optional[int]:
    shape = None if types is None else types.get(key)
    if shape is None:
        return None
    shape = np.asarray(shape).reshape(-1)
    if shape.size != 1:
        raise _refuse(name, node, f"{key} shape must be one-dimensional, (N,), got {tuple(shape.tolist())}")
    return int(shape[0])


def _graph_dt(graph: nir.NIRGraph, dt: Optional[float]) -> float:
    stored = plain_metadata(graph.metadata).get("dt") if isinstance(graph.metadata, Mapping) else None
    if dt is None:
        if stored is None:
            raise UnsupportedGraphError("graph metadata holds no 'dt'; pass the time step as from_nir(graph, dt=...)")
        if not is_finite_number(stored) or float(stored) <= 0.0:
            raise UnsupportedGraphError(f"graph metadata 'dt' must be a finite number > 0, got {stored!r}")
        return float(stored)
    dt = _check_dt(dt)
    if stored is not None and stored != dt:
        raise ValueError(f"dt = {dt!r} disagrees with the graph's metadata dt = {stored!r}; pass dt=None to use the graph's")
    return dt


def from_nir(
    graph: nir.NIRGraph,
    dt: Optional[float] = None,
    backend: BackendSpec = "stbp",
    surrogate: SurrogateLike = Rectangular(),
    dtype: Optional[torch.dtype] = None,
    rtol: float = 1e-6,
    check_inputs: bool = True,
) -> SpikingMLP:
    """Build the SpikingMLP that a NIR graph of :func:`to_nir`'s shape describes.

    Args:
        graph: a chain Input → (Affine or Linear → CubaLIF or LIF) per layer → Output.
        dt: the time step the graph's time constants refer to; None takes ``graph.metadata["dt"]``
            (a given dt must agree with it).
        backend: the new network's training backend; it does not change the spikes.
        surrogate: the surrogate gradient of every layer, a training-time choice that NIR does
            not record (the paper's rectangular one by default).
        dtype: the parameters' dtype; None keeps the stored one, which must then be the same
            floating dtype for every weight and bias.
        rtol: relative tolerance for ``r = τ_mem/dt`` and ``w_in = τ_syn/dt``.
        check_inputs: passed to :class:`~spikerl.SpikingMLP`.

    Raises :class:`UnsupportedGraphError` naming the node and the reason for any graph a
    SpikingMLP cannot represent: other node types (nested graphs included), recurrent, branching
    or merging edges, stray nodes, a neuron not preceded by an Affine (or the reverse), shapes that
    do not chain, time constants that do not map to 0 ≤ δ < 1 at dt, nonzero ``v_leak`` or
    ``v_reset``, ``r`` or ``w_in`` off the mapping, parameters that differ between the neurons of
    a layer, a threshold ≤ 0 and non-finite values.
    """
    if not isinstance(graph, nir.NIRGraph):
        raise TypeError(f"graph must be a nir.NIRGraph, got {type(graph).__name__}")
    dt = _graph_dt(graph, dt)
    check_positive("rtol", rtol)
    chain = _chain(graph)
    nodes = graph.nodes
    body = chain[1:-1]
    if not body:
        raise UnsupportedGraphError("graph has no layers between its Input and Output; a SpikingMLP needs at least one")
    input_name, output_name = chain[0], chain[-1]
    width = _width(input_name, nodes[input_name], nodes[input_name].input_type, "input")
    sizes = [width]
    weights: list[tuple[np.ndarray, np.ndarray]] = []
    neurons: list[TSLIF] = []
    for position, name in enumerate(body):
        node = nodes[name]
        previous = chain[position]
        if position % 2 == 0:
            if not isinstance(node, _SYNAPSES):
                raise _refuse(name, node, f"expected an Affine or Linear node after {previous!r}; each SpikingMLP layer is Affine then CubaLIF/LIF")
            weight = _array(name, node, "weight")
            if weight.ndim != 2:
                raise _refuse(name, node, f"weight must be a matrix [out, in], got shape {weight.shape}")
            if sizes[-1] is not None and weight.shape[1] != sizes[-1]:
                raise _refuse(name, node, f"weight takes {weight.shape[1]} inputs but {previous!r} gives {sizes[-1]}")
            if isinstance(node, nir.Affine):
                bias = _array(name, node, "bias")
                if bias.shape != (weight.shape[0],):
                    raise _refuse(name, node, f"bias must have shape ({weight.shape[0]},), got {bias.shape}")
            else:
                bias = np.zeros(weight.shape[0], dtype=weight.dtype)
            sizes[-1] = weight.shape[1]
            sizes.append(weight.shape[0])
            weights.append((weight, bias))
        else:
            if not isinstance(node, _NEURONS):
                raise _refuse(name, node, f"expected a CubaLIF or LIF node after {previous!r}; each SpikingMLP layer is Affine then CubaLIF/LIF")
            neurons.append(nir_to_tslif(name, node, sizes[-1], dt, surrogate, rtol))
    if len(body) % 2:
        last = body[-1]
        raise _refuse(last, nodes[last], f"is followed by the Output {output_name!r}; the last layer must end in a CubaLIF or LIF (a SpikingMLP outputs spikes)")
    output_width = _width(output_name, nodes[output_name], nodes[output_name].output_type, "output")
    if output_width is not None and output_width != sizes[-1]:
        raise _refuse(output_name, nodes[output_name], f"output shape ({output_width},) does not match the last layer's {sizes[-1]} neurons")
    dtype = _parameter_dtype(weights, dtype, [n for n in body[::2]])
    net = SpikingMLP(sizes, neuron=neurons, backend=backend, check_inputs=check_inputs).to(dtype)
    with torch.no_grad():
        for layer, (weight, bias) in zip(net.layers, weights):
            # torch.tensor copies: the arrays may be read-only views of the file's datasets
            layer.weight.copy_(torch.tensor(weight, dtype=dtype))
            layer.bias.copy_(torch.tensor(bias, dtype=dtype))
    return net


def _parameter_dtype(weights: list[tuple[np.ndarray, np.ndarray]], dtype: Optional[torch.dtype], names: list[str]) -> torch.dtype:
    if dtype is not None:
        if not isinstance(dtype, torch.dtype) or not dtype.is_floating_point:
            raise TypeError(f"dtype must be a floating torch.dtype or None, got {dtype!r}")
        return dtype
    stored = {(name, part): array.dtype for name, pair in zip(names, weights) for part, array in zip(("weight", "bias"), pair)}
    kinds = set(stored.values())
    if len(kinds) != 1 or not np.issubdtype(next(iter(kinds)), np.floating):
        listing = ", ".join(f"{name}.{part}: {kind}" for (name, part), kind in stored.items())
        raise UnsupportedGraphError(f"weights and biases must share one floating dtype to keep it, got {listing}; pass dtype= to convert")
    return torch.from_numpy(np.zeros(0, dtype=next(iter(kinds)))).dtype


def save_nir(net: SpikingMLP, path: PathLike, dt: float = 1e-3, metadata: Optional[Mapping[str, Any]] = None) -> nir.NIRGraph:
    """Export ``net`` with :func:`to_nir` and write it to ``path`` (HDF5, ``nir.write``); returns the graph."""
    graph = to_nir(net, dt, metadata)
    nir.write(path, graph)
    return graph


def load_nir(path: PathLike, **kwargs: Any) -> SpikingMLP:
    """Read a NIR file (``nir.read``) and build its SpikingMLP with :func:`from_nir` (``kwargs`` go there)."""
    return from_nir(nir.read(path), **kwargs)


def nir_metadata(graph_or_path: Union[nir.NIRGraph, PathLike]) -> dict[str, Any]:
    """A graph's metadata (or a NIR file's) in plain Python: ``dt``, ``time_steps``, ``encoding``, …"""
    graph = graph_or_path if isinstance(graph_or_path, nir.NIRGraph) else nir.read(graph_or_path)
    return plain_metadata(graph.metadata)


__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "UPDATE_ORDER",
    "UnsupportedGraphError",
    "from_nir",
    "load_nir",
    "nir_metadata",
    "nir_to_tslif",
    "save_nir",
    "to_nir",
    "tslif_to_nir",
]
