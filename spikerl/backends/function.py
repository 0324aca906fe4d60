"""One hand-written autograd Function for a TS-LIF layer, shared by ``stbp`` and ``slayer``.

The forward runs eq. 5 through :func:`~spikerl.backends.common.tslif_fire`; the backward is
written by hand and records no autograd graph. What differs between the two backends is only the
*temporal credit*: the map from ∂L/∂Oᵗ (all t) and the voltages Uᵗ to the gradient of the layer's
input current Iᵗ = W Oₙ₋₁ᵗ + b (all t). It is passed in as a function.

Saved for the backward: the input spikes packed a bit each (a graded input is kept as it came), the input current Iᵗ and a reference to the weight — nothing else. The backward recomputes
the voltages from the current by eq. 5 (fused, in the same pass as the credit; they are never
stored) and writes ∂L/∂I over the current; output spikes are recomputed as ``U > u_th``, which is
exactly how the forward produced them. A second backward through the same graph
(``retain_graph=True``) is refused by autograd's in-place check, since the current is gone.
"""

from __future__ import annotations

from typing import Callable, Optional

import torch
from torch.autograd.function import once_differentiable

from spikerl.backends.common import (TemporalCredit, affine_backward, affine_current, credit_in_place, maybe_fused,
                                     pack_spikes, unpack_spikes)
from spikerl.neurons import TSLIF

Recurrence = Callable[[torch.Tensor, TSLIF], torch.Tensor]
"""``(input_current [T,B,N], neuron) -> spikes``: eq. 5 over t, eager or fused, the current unchanged."""

__all__ = ["Recurrence", "TSLIFLayerFunction", "TemporalCredit", "tslif_layer"]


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
        temporal_credit: Callable[[torch.Tensor, torch.Tensor, TSLIF], None],
        compile: bool,
    ) -> torch.Tensor:
        current = affine_current(spikes, weight, bias)
        # A graded input (possible when the caller switched the 0/1 scan off) must not be
        # replayed as spikes in eq. 27: keep it as it came. The output of another layer of this
        # kind is 0/1 by construction, so only outside inputs pay for the scan.
        from_layer = isinstance(spikes.grad_fn, TSLIFLayerFunction._backward_cls)
        binary = from_layer or bool(((spikes == 0) | (spikes == 1)).all())
        ctx.save_for_backward(maybe_fused(pack_spikes, compile)(spikes) if binary else spikes, weight, current)
        ctx.packed = binary
        ctx.compile = compile
        out = recurrence(current, neuron)  # after packing: its temporaries are gone by then
        ctx.neuron = neuron
        ctx.temporal_credit = temporal_credit
        return out

    @staticmethod
    @once_differentiable
    def backward(ctx, grad_spikes: torch.Tensor):  # type: ignore[override]
        spikes_in, weight, current = ctx.saved_tensors
        ctx.temporal_credit(grad_spikes.contiguous(), current, ctx.neuron)  # current now holds ∂L/∂I
        unpack = maybe_fused(unpack_spikes, ctx.compile) if ctx.packed else None
        grad_in, grad_w, grad_b = affine_backward(current, spikes_in, weight, ctx.needs_input_grad[:3], unpack)
        return grad_in, grad_w, grad_b, None, None, None, None


def tslif_layer(
    spikes: torch.Tensor,
    weight: torch.Tensor,
    bias: Optional[torch.Tensor],
    neuron: TSLIF,
    recurrence: Recurrence,
    temporal_credit: TemporalCredit,
    compile: bool,
) -> torch.Tensor:
    """A hand-written-backward TS-LIF layer whose gradient takes ``temporal_credit`` (fused with
    the voltages' recomputation when ``compile``); without a graph to build (no_grad, target or
    acting networks) only the forward runs and nothing is saved."""
    wants_graph = torch.is_grad_enabled() and (
        spikes.requires_grad or weight.requires_grad or (bias is not None and bias.requires_grad)
    )
    if not wants_graph:
        return recurrence(affine_current(spikes, weight, bias), neuron)
    return TSLIFLayerFunction.apply(spikes, weight, bias, neuron, recurrence, credit_in_place(temporal_credit, compile),
                                    compile)
