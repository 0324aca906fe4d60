"""The backend registry: a name → layer implementation table that users can extend.

A backend is any callable ``(spikes_in, weight, bias, neuron) -> spikes_out`` taking a
time-major ``[T, B, in]`` spike tensor, an ``[out, in]`` weight, an ``[out]`` bias (or ``None``)
and a :class:`~spikerl.neurons.TSLIF`, and returning ``[T, B, out]`` spikes. All backends must
emit the spikes of eq. 5; they may differ in how they obtain the gradient.
"""

from __future__ import annotations

from typing import Optional, Protocol

import torch

from spikerl.neurons import TSLIF, Surrogate


class LayerBackend(Protocol):
    """The call signature every backend implements (see the module docstring)."""

    def __call__(
        self, spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], neuron: TSLIF
    ) -> torch.Tensor: ...


class BackendRegistry:
    """A name → backend table; the library's instance is :data:`spikerl.backends.REGISTRY`."""

    def __init__(self) -> None:
        self._backends: dict[str, LayerBackend] = {}

    def register(self, name: str, implementation: LayerBackend, overwrite: bool = False) -> None:
        """Add ``implementation`` under ``name``; replacing an existing name needs ``overwrite``."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        if not callable(implementation):
            raise TypeError(f"implementation for backend {name!r} must be callable, got {type(implementation).__name__}")
        if name in self._backends and not overwrite:
            raise ValueError(f"backend {name!r} is already registered; pass overwrite=True to replace it")
        self._backends[name] = implementation

    def unregister(self, name: str) -> None:
        """Remove the backend registered under ``name``."""
        self.get(name)
        del self._backends[name]

    def get(self, name: str) -> LayerBackend:
        """Return the backend registered under ``name``."""
        if name not in self._backends:
            raise ValueError(f"unknown backend {name!r}; available backends: {self.available()}")
        return self._backends[name]

    def available(self) -> list[str]:
        """The registered names, sorted."""
        return sorted(self._backends)

    def own_surrogate(self, name: str) -> Optional[Surrogate]:
        """The surrogate the gradient of the backend ``name`` uses in place of the neuron's (SLAYER's
        ρ), or ``None`` where it uses the neuron's own (and for a name not registered here)."""
        surrogate = getattr(self._backends.get(name), "surrogate", None)
        return surrogate if isinstance(surrogate, Surrogate) else None

