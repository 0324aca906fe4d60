"""The backend registry: a name → layer implementation table that users can extend.

A backend is any callable ``(spikes_in, weight, bias, neuron) -> spikes_out`` taking a
time-major ``[T, B, in]`` spike tensor, an ``[out, in]`` weight, an ``[out]`` bias (or ``None``)
and a :class:`~spikerl.neurons.TSLIF`, and returning ``[T, B, out]`` spikes. All backends must
emit the spikes of eq. 5; they may differ in how they obtain the gradient.

A backend may also have a *fused* form (``register(..., fused=...)``): the same spikes and
gradient, with its loops fused by ``torch.compile``. ``get(name, compile=True)`` returns it, and
the eager form where a backend has none. The names fused forms had before this option existed
(``"stbp-compiled"``) stay as aliases, so that checkpoints that store them still load.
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
        self._fused: dict[str, LayerBackend] = {}
        self._aliases: dict[str, str] = {}  # an old name of a fused form -> its backend's name

    def register(self, name: str, implementation: LayerBackend, overwrite: bool = False,
                 fused: Optional[LayerBackend] = None) -> None:
        """Add ``implementation`` under ``name`` (with its ``fused`` form, if it has one);
        replacing an existing name needs ``overwrite``."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"name must be a non-empty string, got {name!r}")
        for what, candidate in (("implementation", implementation), ("fused form", fused)):
            if candidate is not None and not callable(candidate):
                raise TypeError(f"{what} for backend {name!r} must be callable, got {type(candidate).__name__}")
        if implementation is None:
            raise TypeError(f"implementation for backend {name!r} must be callable, got NoneType")
        if (name in self._backends or name in self._aliases) and not overwrite:
            raise ValueError(f"backend {name!r} is already registered; pass overwrite=True to replace it")
        self._backends[name] = implementation
        self._fused.pop(name, None)
        if fused is not None:
            self._fused[name] = fused

    def alias(self, old_name: str, name: str) -> None:
        """Let ``old_name`` stand for ``name``'s fused form (a name stored in older checkpoints)."""
        if name not in self._fused:
            raise ValueError(f"backend {name!r} has no fused form to alias")
        self._aliases[old_name] = name

    def unregister(self, name: str) -> None:
        """Remove the backend registered under ``name`` (with its fused form and its aliases)."""
        self.get(name)
        del self._backends[name]
        self._fused.pop(name, None)
        self._aliases = {old: new for old, new in self._aliases.items() if new != name}

    def canonical(self, name: str, compile: bool = False) -> tuple[str, bool]:
        """``(name, compile)`` with an alias resolved: ``("stbp-compiled", False)`` is ``("stbp", True)``.
        An unknown name is refused with the available ones."""
        if name in self._aliases:
            return self._aliases[name], True
        if name not in self._backends:
            raise ValueError(f"unknown backend {name!r}; available backends: {self.available()}")
        return name, compile

    def get(self, name: str, compile: bool = False) -> LayerBackend:
        """The backend registered under ``name``; with ``compile``, its fused form where it has one."""
        name, compile = self.canonical(name, compile)
        return self._fused[name] if compile and name in self._fused else self._backends[name]

    def has_fused(self, name: str) -> bool:
        """Whether the backend ``name`` has a fused (``torch.compile``) form."""
        return self.canonical(name)[0] in self._fused

    def available(self) -> list[str]:
        """The registered names, sorted (aliases of fused forms left out)."""
        return sorted(self._backends)

    def own_surrogate(self, name: str) -> Optional[Surrogate]:
        """The surrogate the gradient of the backend ``name`` uses in place of the neuron's (SLAYER's
        ρ), or ``None`` where it uses the neuron's own (and for a name not registered here)."""
        surrogate = getattr(self._backends.get(self._aliases.get(name, name)), "surrogate", None)
        return surrogate if isinstance(surrogate, Surrogate) else None
