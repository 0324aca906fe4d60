"""``stbp``: the paper's spatio-temporal backpropagation, eqs. 14–28, written by hand.

Gives the same gradient as ``bptt`` (to float rounding) — reset path included, or detached where
the neuron says so — at the cost of one batched matmul per layer and direction plus an
elementwise recurrence over t.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional, Sequence

import torch

from spikerl.backends.common import fire_recurrence
from spikerl.backends.function import tslif_layer
from spikerl.neurons import TSLIF


def stbp_current_grad(grad_spikes: torch.Tensor, voltages: Sequence[torch.Tensor], neuron: TSLIF) -> torch.Tensor:
    """∂L/∂Cᵗ for all t from the spatial ∂L/∂Oᵗ (``grad_spikes``) by eqs. 15–26.

    ``grad_spikes[t]`` is the spatial term of ∂L/∂Oᵗ: (1/T)·∂L/∂a at the output layer (eqs. 15,
    21) or ∂L/∂Cₙ₊₁ᵗ·Wₙ₊₁ from the layer above (eqs. 18, 24). Substituting the temporal term of
    ∂L/∂Oᵗ into ∂L/∂Uᵗ turns the recurrences into two first-order scans backwards in t::

        ∂L/∂Uᵗ = p·ḣ + ∂L/∂Uᵗ⁺¹ · δv·(g(Oᵗ) + ġ·Uᵗ·ḣ)      with p = spatial ∂L/∂Oᵗ, ġ = −1
        ∂L/∂Cᵗ = ∂L/∂Uᵗ + δc · ∂L/∂Cᵗ⁺¹

    (under ``neuron.detach_reset`` the reset-path term ġ·Uᵗ·ḣ is 0).

    Both run in one pass over t on ``[B, N]`` slices, so the only full-size temporaries are the
    per-step results and their stack. Written without in-place slice updates so that
    ``torch.compile`` can fuse the loop.
    """
    grad_voltage = grad_current = None
    steps = []
    for t in range(grad_spikes.shape[0] - 1, -1, -1):
        voltage = voltages[t]
        surrogate_grad = neuron.surrogate_fn.derivative(voltage - neuron.threshold)  # eq. 28
        spatial = grad_spikes[t] * surrogate_grad  # eqs. 16, 19 and the spatial half of 22, 25
        if grad_voltage is None:
            grad_voltage = spatial
        else:
            # eqs. 21/24 temporal term ∂Uᵗ⁺¹/∂Oᵗ = δv·Uᵗ·ġ(Oᵗ) folded with eqs. 22/25's δv·g(Oᵗ);
            # g(Oᵗ) = 1 − Oᵗ = 1[Uᵗ ≤ u_th], exactly how the forward fired. A detached reset
            # drops the first: the gate then passes the voltage's credit without reaching Oᵗ.
            carry = (voltage <= neuron.threshold).to(spatial.dtype)
            if not neuron.detach_reset:
                carry = carry - voltage * surrogate_grad
            grad_voltage = torch.addcmul(spatial, carry, grad_voltage, value=neuron.decay_voltage)  # eqs. 22, 25
        if grad_current is None:
            grad_current = grad_voltage  # eqs. 17, 20
        else:
            grad_current = torch.add(grad_voltage, grad_current, alpha=neuron.decay_current)  # eqs. 23, 26
        steps.append(grad_current)
    return torch.stack(steps[::-1])


@dataclass(frozen=True)
class StbpBackend:
    """The ``stbp`` backend. ``compiled=True`` (the registered fused form, which
    ``compile=True`` picks and which is the default) runs the same forward recurrence and
    backward scans through ``torch.compile``, fusing each into one pass, with the eager loops
    wherever compiling is unavailable. Fused float arithmetic is not guaranteed to round like the
    eager kernels: tests/test_compiled.py checks equal spikes and gradients to float rounding,
    and benchmarks/backends.py measures the spike agreement."""

    compiled: bool = False

    def __call__(
        self, spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], neuron: TSLIF
    ) -> torch.Tensor:
        """One TS-LIF layer: ``[T, B, in]`` spikes → ``[T, B, out]`` spikes, STBP gradient."""
        return tslif_layer(spikes, weight, bias, neuron, fire_recurrence(self.compiled), stbp_current_grad, self.compiled)


stbp_layer = StbpBackend()
"""One TS-LIF layer whose gradient is computed by STBP (eqs. 14–28), eager and exact."""
