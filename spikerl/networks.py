"""Networks: the spiking MLP (TS-LIF after every layer) and the same-size ANN MLP."""

from __future__ import annotations

from typing import Sequence, Union

import torch
from torch import nn

from spikerl import backends
from spikerl.backends.registry import LayerBackend
from spikerl.neurons import TSLIF
from spikerl.validation import check_sizes, check_spikes

NeuronSpec = Union[TSLIF, Sequence[TSLIF]]
BackendSpec = Union[str, LayerBackend]


class SpikingMLP(nn.Module):
    """A fully connected spiking network: ``nn.Linear`` then TS-LIF, for every layer.

    Args:
        sizes: layer widths, input first, e.g. ``[21, 512, 512, 512, 4]``.
        neuron: one :class:`TSLIF` for all layers, or one per layer (``len(sizes) − 1``).
        backend: a registered backend name (see :func:`spikerl.backends.available`) or a backend
            callable. It can be changed on a live network; parameters and ``state_dict`` do not
            depend on it.
        compile: run a named backend's fused form (``torch.compile``: the same spikes and
            gradient, compiled on first use and cached on disk), where it has one, else its
            eager form; on by default, and eager wherever compiling is unavailable (see
            :class:`spikerl.backends.common.FusedOrEager`). Can be changed on a live network too.
        check_inputs: scan every input for values other than 0/1. On by default; a training
            loop that feeds the library's own encoder may turn it off.

    ``net(spikes)`` maps ``[T, B, sizes[0]]`` spikes to ``[T, B, sizes[-1]]`` output spikes;
    ``list(net.parameters())`` is ``[W₁, b₁, W₂, b₂, …]`` with Wₙ of shape ``[out, in]``.
    """

    def __init__(
        self,
        sizes: Sequence[int],
        neuron: NeuronSpec = TSLIF(),
        backend: BackendSpec = "stbp",
        check_inputs: bool = True,
        compile: bool = True,
    ):
        super().__init__()
        self.sizes = check_sizes("sizes", sizes)
        self.neurons = self._per_layer_neurons(neuron, len(self.sizes) - 1)
        self.layers = nn.ModuleList(nn.Linear(i, o) for i, o in zip(self.sizes[:-1], self.sizes[1:]))
        self.check_inputs = check_inputs
        if not isinstance(compile, bool):
            raise TypeError(f"compile must be a bool, got {compile!r}")
        self._compile = compile
        self.backend = backend

    @staticmethod
    def _per_layer_neurons(neuron: NeuronSpec, layers: int) -> tuple[TSLIF, ...]:
        if isinstance(neuron, TSLIF):
            return (neuron,) * layers
        if isinstance(neuron, (str, bytes)) or not isinstance(neuron, Sequence):
            raise TypeError(f"neuron must be a TSLIF or a sequence of {layers} TSLIF (one per layer), got {neuron!r}")
        neurons = tuple(neuron)
        if len(neurons) != layers or not all(isinstance(n, TSLIF) for n in neurons):
            raise ValueError(f"neuron must be a TSLIF or a sequence of {layers} TSLIF (one per layer), got {neuron!r}")
        return neurons

    @property
    def backend(self) -> BackendSpec:
        """The backend as given: a registered name or a callable."""
        return self._backend_spec

    @backend.setter
    def backend(self, spec: BackendSpec) -> None:
        if isinstance(spec, str):
            spec, self._compile = backends.canonical(spec, self._compile)  # an old fused name compiles
            self._backend = backends.get(spec, self._compile)
        elif callable(spec):
            self._backend = spec
        else:
            raise TypeError(f"backend must be a registered name {backends.available()} or a callable, got {spec!r}")
        self._backend_spec = spec

    @property
    def compile(self) -> bool:
        """Whether a named backend runs its fused form (where it has one)."""
        return self._compile

    @compile.setter
    def compile(self, compile: bool) -> None:
        if not isinstance(compile, bool):
            raise TypeError(f"compile must be a bool, got {compile!r}")
        self._compile = compile
        self.backend = self._backend_spec

    def _run(self, spikes: torch.Tensor, keep_all: bool) -> list[torch.Tensor]:
        check_spikes("spikes", spikes, self.sizes[0], check_values=self.check_inputs)
        dtype = self.layers[0].weight.dtype
        if spikes.dtype != dtype:
            raise TypeError(f"spikes must have the network's dtype {dtype}, got {spikes.dtype}")
        outputs = []
        for layer, neuron in zip(self.layers, self.neurons):
            spikes = self._backend(spikes, layer.weight, layer.bias, neuron)
            # forward() lets each layer's output go as soon as the next layer has read it
            outputs = [*outputs, spikes] if keep_all else [spikes]
        return outputs

    def layer_spikes(self, spikes: torch.Tensor) -> list[torch.Tensor]:
        """The ``[T, B, Nₙ]`` output spikes of every layer, first to last."""
        return self._run(spikes, keep_all=True)

    def forward(self, spikes: torch.Tensor) -> torch.Tensor:
        """Map ``[T, B, in]`` spikes to ``[T, B, out]`` output spikes."""
        return self._run(spikes, keep_all=False)[-1]

    def extra_repr(self) -> str:
        return f"sizes={list(self.sizes)}, backend={self._backend_spec!r}, compile={self._compile}, neurons={self.neurons[0] if len(set(self.neurons)) == 1 else self.neurons}"


def mlp(sizes: Sequence[int], output_activation: nn.Module | None = None) -> nn.Sequential:
    """An ANN MLP with ReLU between layers and ``output_activation`` (if any) at the end."""
    sizes = check_sizes("sizes", sizes)
    modules: list[nn.Module] = []
    for i, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        modules.append(nn.Linear(fan_in, fan_out))
        if i < len(sizes) - 2:
            modules.append(nn.ReLU())
    if output_activation is not None:
        modules.append(output_activation)
    return nn.Sequential(*modules)
