"""The two actors (spiking and ANN) and the deep critic. All actors map normalized states to rates."""

from __future__ import annotations

from typing import Optional, Sequence

import torch
from torch import nn

from spikerl.coding import ENCODERS, rate_decode
from spikerl.networks import SpikingMLP, mlp
from spikerl.neurons import TSLIF


class SpikingActor(nn.Module):
    """HDDPG's actor: spike encoding (eq. 3's Bernoulli draws, or the regular encoder) → SpikingMLP
    (eq. 4–5) → rate decoding (eq. 6)."""

    def __init__(self, sizes: Sequence[int], neuron: TSLIF, backend: str, time_steps: int, check_inputs: bool = False,
                 compile: bool = True, encoder: str = "bernoulli"):
        super().__init__()
        if encoder not in ENCODERS:
            raise ValueError(f"encoder must be one of {sorted(ENCODERS)}, got {encoder!r}")
        self.net = SpikingMLP(sizes, neuron, backend, check_inputs=check_inputs, compile=compile)
        self.time_steps = time_steps
        self.encoder = encoder

    def encode(self, states: torch.Tensor, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """``[B, in]`` normalized states → the ``[T, B, in]`` input spikes this actor reads."""
        return ENCODERS[self.encoder](states, self.time_steps, generator)

    def forward(self, states: torch.Tensor, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """``[B, in]`` normalized states → ``[B, out]`` rates in [0, 1]."""
        return rate_decode(self.net(self.encode(states, generator)))

    @torch.no_grad()
    def layer_rates(self, states: torch.Tensor, generator: Optional[torch.Generator] = None) -> list[float]:
        """Mean firing rate of every layer on ``states`` (for logging)."""
        spikes = self.net.layer_spikes(self.encode(states, generator))
        return [float(s.mean()) for s in spikes]


class AnnActor(nn.Module):
    """DDPG's actor: an MLP of the same sizes ending in a sigmoid, so it also emits rates."""

    def __init__(self, sizes: Sequence[int]):
        super().__init__()
        self.net = mlp(sizes, nn.Sigmoid())

    def forward(self, states: torch.Tensor, generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """``[B, in]`` normalized states → ``[B, out]`` rates in (0, 1); ``generator`` is unused."""
        return self.net(states)

    def layer_rates(self, states: torch.Tensor, generator: Optional[torch.Generator] = None) -> list[float]:
        """No spikes: an empty list."""
        return []


class Critic(nn.Module):
    """The deep critic network f_DCN(s, a | ψ) of eq. 9: an ANN MLP over (state, action rates)."""

    def __init__(self, state_dim: int, rate_dim: int, hidden: Sequence[int]):
        super().__init__()
        self.net = mlp([state_dim + rate_dim, *hidden, 1])

    def forward(self, states: torch.Tensor, rates: torch.Tensor) -> torch.Tensor:
        """Q(s, a) as a ``[B]`` tensor (eq. 9)."""
        return self.net(torch.cat((states, rates), dim=1)).squeeze(1)
