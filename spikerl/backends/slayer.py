"""``slayer``: SLAYER's gradient approximation (Shrestha & Orchard, 2018) for TS-LIF.

The membrane's linear response to the weighted input Iᵗ = W Oₙ₋₁ᵗ + b is the causal convolution
Ūᵗ = Σₖ εₖ Iᵗ⁻ᵏ with the TS-LIF impulse response εₖ = Σⱼ₌₀ᵏ δcʲ δvᵏ⁻ʲ. The reset acts in the
forward only: the spikes are exactly those of eq. 5 (the forward loop is shared with every other
backend, so the spikes agree bit for bit). The backward treats the reset as a constant offset:
∂L/∂Ūᵗ = ∂L/∂Oᵗ · ρ(Uᵗ − u_th) with SLAYER's exponential spike-escape density ρ, and temporal
credit is the time-reversed correlation ∂L/∂Iᵗ = Σₖ εₖ ∂L/∂Ūᵗ⁺ᵏ — no recurrence through the reset,
so the neuron's ``detach_reset`` changes nothing here.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import torch

from spikerl.backends.common import fire_recurrence
from spikerl.backends.function import tslif_layer
from spikerl.neurons import TSLIF, ExponentialPDF, Surrogate, SurrogateLike, as_surrogate


def tslif_kernel(neuron: TSLIF, time_steps: int, dtype: torch.dtype = torch.float64) -> torch.Tensor:
    """The impulse response εₖ = Σⱼ₌₀ᵏ δcʲ δvᵏ⁻ʲ for k = 0..T−1 (ε₀ = 1)."""
    kernel = torch.empty(time_steps, dtype=torch.float64)
    current = 1.0
    voltage = 0.0
    for k in range(time_steps):
        # the recurrences of eq. 5 without reset, driven by a unit impulse at k = 0
        voltage = neuron.decay_voltage * voltage + current
        kernel[k] = voltage
        current *= neuron.decay_current
    return kernel.to(dtype)


def causal_kernel_matrix(neuron: TSLIF, time_steps: int, dtype: torch.dtype) -> torch.Tensor:
    """The ``[T, T]`` Toeplitz matrix E with Ū = E @ I along time: E[t, s] = ε_{t−s} for t ≥ s."""
    kernel = tslif_kernel(neuron, time_steps, dtype)
    lag = torch.arange(time_steps)[:, None] - torch.arange(time_steps)[None, :]
    return torch.where(lag >= 0, kernel[lag.clamp(min=0)], torch.zeros((), dtype=dtype))


@dataclass(frozen=True)
class SlayerBackend:
    """The ``slayer`` backend; ``surrogate`` is SLAYER's ρ (exponential PDF by default).

    ``compiled=True`` (the registered fused form, the default) fuses the forward recurrence and
    the backward's credit through ``torch.compile``, as :class:`~spikerl.backends.stbp.StbpBackend` does.
    """

    surrogate: SurrogateLike = ExponentialPDF()
    compiled: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "surrogate", as_surrogate(self.surrogate))

    def current_grad(self, grad_spikes: torch.Tensor, voltages: Sequence[torch.Tensor], neuron: TSLIF) -> torch.Tensor:
        """∂L/∂Iᵗ = Σₖ εₖ · ρ(Uᵗ⁺ᵏ − u_th) · ∂L/∂Oᵗ⁺ᵏ, one ``[T, T]`` matmul along time."""
        surrogate: Surrogate = self.surrogate  # type: ignore[assignment]
        grad_linear = torch.stack([grad_spikes[t] * surrogate.derivative(voltages[t] - neuron.threshold)
                                   for t in range(grad_spikes.shape[0])])
        kernel = causal_kernel_matrix(neuron, grad_spikes.shape[0], grad_spikes.dtype)
        return (kernel.t() @ grad_linear.view(grad_linear.shape[0], -1)).view_as(grad_linear)

    def __call__(
        self, spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], neuron: TSLIF
    ) -> torch.Tensor:
        """One TS-LIF layer: ``[T, B, in]`` spikes → ``[T, B, out]`` spikes, SLAYER gradient."""
        return tslif_layer(spikes, weight, bias, neuron, fire_recurrence(self.compiled), self.current_grad, self.compiled)
