"""One hand-written autograd Function for a TS-LIF layer, shared by ``stbp`` and ``slayer``.

The forward runs eq. 5 through :func:`~spikerl.backends.common.tslif_forward`; the backward is
written by hand and records no autograd graph. What differs between the two backends is only the
*temporal credit*: the map from ∂L/∂Oᵗ (all t) to the gradient of the layer's input current
Iᵗ = W Oₙ₋₁ᵗ + b (all t). It is passed in as a function.

Saved for the backward: the input spikes as bool (one byte each; a graded input is kept as it
came), the voltages Uᵗ and a reference to the weight — nothing else; output spikes are recomputed as ``U > u_th``, which is exactly how
the forward produced them.
"""

from __future__ import annotations

from typing import Callable, Optional

import torch
from torch.autograd.function import once_differentiable

from spikerl.backends.common import affine_backward, affine_current, compact_spikes
from spikerl.neurons import TSLIF

TemporalCredit = Callable[[torch.Tensor, torch.Tensor, TSLIF], torch.Tensor]
"""``(grad_spikes [T,B,N], voltages [T,B,N], neuron) -> grad_input_current [T,B,N]``."""
Recurrence = Callable[[torch.Tensor, TSLIF], tuple[torch.Tensor, torch.Tensor]]
"""``(input_current [T,B,N], neuron) -> (spikes, voltages)``: eq. 5 over t, eager or compiled."""


class TSLIFLayerFunction(torch.autograd.Function):
    """Forward: ``recurrence`` (eq. 5 over all t). Backward: ``temporal_credit``, then eq. 27."""

    @staticmethod
    def forward(  # type: ignore[override]
        ctx,
        spikes: torch.Tensor,
        weight: torch.Tensor,
        bias: Optional[torch.Tensor],
        neuron: TSLIF,
        recurrence: Recurrence,
        temporal_credit: TemporalCredit,
    ) -> torch.Tensor:
        current = affine_current(spikes, weight, bias)
        out, voltages = recurrence(current, neuron)
        compact = compact_spikes(spikes)
        # A graded input (possible when the caller switched the 0/1 scan off) must not be
        # replayed as spikes in eq. 27: keep it as it came. The output of another layer of this
        # kind is 0/1 by construction, so only outside inputs pay for the scan.
        from_layer = isinstance(spikes.grad_fn, TSLIFLayerFunction._backward_cls)
        saved = compact if from_layer or bool(torch.eq(spikes, compact).all()) else spikes
        ctx.save_for_backward(saved, weight, voltages)
        ctx.neuron = neuron
        ctx.temporal_credit = temporal_credit
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_spikes: torch.Tensor):  # type: ignore[override]
        spikes_in, weight, voltages = ctx.saved_tensors
        grad_current = ctx.temporal_credit(grad_spikes.contiguous(), voltages, ctx.neuron)
        grad_in, grad_w, grad_b = affine_backward(grad_current, spikes_in, weight, ctx.needs_input_grad[:3])
        return grad_in, grad_w, grad_b, None, None, None


def tslif_layer(
    spikes: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    neuron: TSLIF,
    recurrence: Recurrence,
    temporal_credit: TemporalCredit,
) -> torch.Tensor:
    """A hand-written-backward TS-LIF layer; without a graph to build (no_grad, target or acting
    networks) only the forward runs and nothing is saved."""
    wants_graph = torch.is_grad_enabled() and (
        spikes.requires_grad or weight.requires_grad or (bias is not None and bias.requires_grad)
    )
    if not wants_graph:
        return recurrence(affine_current(spikes, weight, bias), neuron)[0]
    return TSLIFLayerFunction.apply(spikes, weight, bias, neuron, recurrence, temporal_credit)
