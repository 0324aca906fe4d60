"""The two-state leaky integrate-and-fire neuron (TS-LIF), paper eq. 5.

This module holds the one definition of the TS-LIF update. Every backend computes its forward
pass by calling :func:`tslif_step`, so their spikes agree bit for bit; they differ only in how the
gradient is obtained.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple, Optional

import torch

from spikerl.neurons.surrogates import Rectangular, Surrogate, SurrogateLike, as_surrogate, fire
from spikerl.validation import check_positive, check_unit_interval


@dataclass(frozen=True)
class TSLIF:
    """Immutable, validated TS-LIF parameters (defaults from the paper's Table I).

    Args:
        decay_current: δc in [0, 1). δc = 0 gives the ordinary one-state LIF.
        decay_voltage: δv in [0, 1).
        threshold: u_th > 0; a neuron spikes iff U > u_th (H(0) = 0).
        surrogate: the pseudo-derivative of the fire gate, a name from
            ``spikerl.neurons.SURROGATES`` or a :class:`Surrogate`; the paper's rectangular
            function with m = 1 (eq. 28) by default.
        detach_reset: a training-time choice that changes no spike: when True, the gradient
            treats the reset gate (1 − Oᵗ⁻¹) as a constant, dropping the reset-path terms of
            eqs. 21 and 24 (what SLAYER does by construction, and SpikingJelly's
            ``detach_reset``). False (the paper) by default.
    """

    decay_current: float = 0.5
    decay_voltage: float = 0.75
    threshold: float = 0.5
    surrogate: SurrogateLike = Rectangular()
    detach_reset: bool = False

    def __post_init__(self) -> None:
        # frozen: normalise through object.__setattr__ so the record stays hashable and exact
        object.__setattr__(self, "decay_current", check_unit_interval("decay_current", self.decay_current))
        object.__setattr__(self, "decay_voltage", check_unit_interval("decay_voltage", self.decay_voltage))
        object.__setattr__(self, "threshold", check_positive("threshold", self.threshold))
        object.__setattr__(self, "surrogate", as_surrogate(self.surrogate))
        if not isinstance(self.detach_reset, bool):
            raise TypeError(f"detach_reset must be a bool, got {self.detach_reset!r}")

    @property
    def surrogate_fn(self) -> Surrogate:
        """The surrogate as an object (``surrogate`` is normalised to one at construction)."""
        return self.surrogate  # type: ignore[return-value]


class TSLIFState(NamedTuple):
    """Per-neuron state after a step: membrane current C, voltage U and spikes O."""

    current: torch.Tensor
    voltage: torch.Tensor
    spikes: torch.Tensor


def tslif_step(
    input_current: torch.Tensor, state: Optional[TSLIFState], neuron: TSLIF
) -> tuple[torch.Tensor, TSLIFState]:
    """Advance a layer of TS-LIF neurons by one time step (eq. 5).

    ``input_current`` is Wₙ Oₙ₋₁ᵗ + bₙ. ``state`` is the previous step's (C, U, O), or ``None``
    for t = 1 (C⁰ = U⁰ = O⁰ = 0)::

        Cᵗ = δc · Cᵗ⁻¹ + input_current
        Uᵗ = δv · Uᵗ⁻¹ · (1 − Oᵗ⁻¹) + Cᵗ
        Oᵗ = H(Uᵗ − u_th)

    The reset gate (1 − Oᵗ⁻¹) is detached only under ``neuron.detach_reset``; otherwise autograd
    through this function carries the reset-path gradient of eqs. 21 and 24. Returns
    ``(spikes, new_state)``.
    """
    if state is None:
        current = input_current
        voltage = current
    else:
        # eq. 5
        current = torch.add(input_current, state.current, alpha=neuron.decay_current)
        previous_spikes = state.spikes.detach() if neuron.detach_reset else state.spikes
        voltage = torch.addcmul(current, state.voltage, 1 - previous_spikes, value=neuron.decay_voltage)
    spikes = fire(voltage, neuron.threshold, neuron.surrogate_fn)
    return spikes, TSLIFState(current, voltage, spikes)
