"""Pieces shared by the hand-written backends: the forward loop and the affine backward."""

from __future__ import annotations

import functools
from typing import Callable, Optional

import torch

from spikerl.neurons import TSLIF, tslif_step


def affine_current(spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor]) -> torch.Tensor:
    """Wₙ Oₙ₋₁ᵗ + bₙ for all t at once: one matmul over the T·B rows."""
    return torch.nn.functional.linear(spikes, weight, bias)


def tslif_forward(input_current: torch.Tensor, neuron: TSLIF) -> tuple[torch.Tensor, torch.Tensor]:
    """Run eq. 5 over t for a ``[T, B, N]`` input current; return ``(spikes, voltages)``.

    Uses :func:`spikerl.neurons.tslif_step`, the single definition of the update, so every backend
    emits the same spikes. No graph is recorded. Written as a pure loop (no writes into
    preallocated slices) so that ``torch.compile`` can fuse it into one pass.
    """
    spikes, voltages, state = [], [], None
    with torch.no_grad():
        for t in range(input_current.shape[0]):
            out, state = tslif_step(input_current[t], state, neuron)
            spikes.append(out)
            voltages.append(state.voltage)
    return torch.stack(spikes), torch.stack(voltages)


def tslif_forward_in_place(input_current: torch.Tensor, neuron: TSLIF) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`tslif_forward` for eager use: the same steps, with each voltage written over the
    input current it was made from (no longer needed), so a layer holds one ``[T, B, N]`` buffer
    fewer. ``input_current`` is consumed; returns ``(spikes, voltages)`` with ``voltages`` that
    buffer. (Slice writes stop ``torch.compile`` from fusing the loop, hence two storage plans
    around the one update.)
    """
    spikes = torch.empty_like(input_current)
    state = None
    with torch.no_grad():
        for t in range(input_current.shape[0]):
            spikes[t], state = tslif_step(input_current[t], state, neuron)
            input_current[t] = state.voltage
    return spikes, input_current


@functools.cache
def compiled(fn: Callable) -> Callable:
    """``torch.compile(fn)``, built once per function on first use (compiling takes seconds)."""
    return torch.compile(fn)


def maybe_compiled(fn: Callable, compile: bool) -> Callable:
    """``fn`` itself, or its compiled form when ``compile`` (the opt-in fused backends)."""
    return compiled(fn) if compile else fn


def forward_recurrence(compile: bool) -> Callable[[torch.Tensor, TSLIF], tuple[torch.Tensor, torch.Tensor]]:
    """The eq. 5 loop for a hand-written backend: fused by torch.compile, or eager and in place."""
    return compiled(tslif_forward) if compile else tslif_forward_in_place


def affine_backward(
    grad_current: torch.Tensor,
    spikes_in: torch.Tensor,
    weight: torch.Tensor,
    needs_input_grad: tuple[bool, ...],
) -> tuple[Optional[torch.Tensor], Optional[torch.Tensor], Optional[torch.Tensor]]:
    """Gradients of the input spikes, weight and bias from ∂L/∂Cₙᵗ for all t (eq. 27).

    One matmul for the input gradient, one for the weight gradient, a sum for the bias.
    """
    rows = grad_current.reshape(-1, grad_current.shape[-1])
    grad_in = grad_w = grad_b = None
    if needs_input_grad[1]:
        # eq. 27; first, so that the float copy of the input is gone before grad_in exists
        grad_w = rows.t() @ spikes_in.reshape(-1, spikes_in.shape[-1]).to(rows.dtype)
    if needs_input_grad[0]:
        # eq. 18/24 spatial term: ∂L/∂Oₙ₋₁ᵗ = ∂L/∂Cₙᵗ · Wₙ
        grad_in = (rows @ weight).view(*grad_current.shape[:-1], weight.shape[1])
    if needs_input_grad[2]:
        # eq. 27
        grad_b = rows.sum(0)
    return grad_in, grad_w, grad_b


def compact_spikes(spikes: torch.Tensor) -> torch.Tensor:
    """Spikes kept for the backward as one byte each instead of four or eight."""
    return spikes.to(torch.bool)
