"""``stbp``: the paper's spatio-temporal backpropagation, eqs. 14–28, written by hand.

Gives the same gradient as ``bptt`` (to float rounding) — reset path included — at the cost of
one batched matmul per layer and direction plus an elementwise recurrence over t.
"""

from __future__ import annotations

from typing import Optional

import torch

from spikerl.backends.function import TSLIFLayerFunction
from spikerl.neurons import TSLIF


def stbp_current_grad(grad_spikes: torch.Tensor, voltages: torch.Tensor, neuron: TSLIF) -> torch.Tensor:
    """∂L/∂Cᵗ for all t from the spatial ∂L/∂Oᵗ (``grad_spikes``) by eqs. 15–26.

    ``grad_spikes[t]`` is the spatial term of ∂L/∂Oᵗ: (1/T)·∂L/∂a at the output layer (eqs. 15,
    21) or ∂L/∂Cₙ₊₁ᵗ·Wₙ₊₁ from the layer above (eqs. 18, 24). Substituting the temporal term of
    ∂L/∂Oᵗ into ∂L/∂Uᵗ turns the recurrences into two first-order scans backwards in t::

        ∂L/∂Uᵗ = p·ḣ + ∂L/∂Uᵗ⁺¹ · δv·(g(Oᵗ) + ġ·Uᵗ·ḣ)      with p = spatial ∂L/∂Oᵗ, ġ = −1
        ∂L/∂Cᵗ = ∂L/∂Uᵗ + δc · ∂L/∂Cᵗ⁺¹
    """
    surrogate_grad = neuron.surrogate_fn.derivative(voltages - neuron.threshold)  # eq. 28
    spikes = voltages > neuron.threshold
    # eq. 16/19 (t = T) and the spatial half of eqs. 22/25
    grad = grad_spikes * surrogate_grad
    # eqs. 21/24 temporal term ∂Uᵗ⁺¹/∂Oᵗ = δv·Uᵗ·ġ(Oᵗ) folded with eqs. 22/25's δv·g(Oᵗ)
    carry = neuron.decay_voltage * ((~spikes).to(grad.dtype) - voltages * surrogate_grad)
    for t in range(grad.shape[0] - 2, -1, -1):
        grad[t].addcmul_(carry[t], grad[t + 1])  # eqs. 22, 25
    for t in range(grad.shape[0] - 2, -1, -1):
        grad[t].add_(grad[t + 1], alpha=neuron.decay_current)  # eqs. 17, 20, 23, 26
    return grad


def stbp_layer(
    spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], neuron: TSLIF
) -> torch.Tensor:
    """One TS-LIF layer whose gradient is computed by STBP (eqs. 14–28)."""
    return TSLIFLayerFunction.apply(spikes, weight, bias, neuron, stbp_current_grad)
