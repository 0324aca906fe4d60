"""Pieces shared by the hand-written backends: the forward loop and the affine backward."""

from __future__ import annotations

import functools
import logging
import os
from pathlib import Path
from typing import Callable, Optional, Sequence

import torch

from spikerl.neurons import TSLIF, TSLIFState, tslif_step

logger = logging.getLogger(__name__)


def affine_current(spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor]) -> torch.Tensor:
    """Wₙ Oₙ₋₁ᵗ + bₙ for all t at once: one matmul over the T·B rows."""
    return torch.nn.functional.linear(spikes, weight, bias)


def tslif_states(input_current: torch.Tensor, neuron: TSLIF) -> list[TSLIFState]:
    """Run eq. 5 over t for a ``[T, B, N]`` input current; return the T states (C, U, O).

    Uses :func:`spikerl.neurons.tslif_step`, the single definition of the update, so every backend
    emits the same spikes. No graph is recorded. Written as a pure loop (no writes into
    preallocated slices) so that ``torch.compile`` can fuse it, with whatever consumes the states,
    into one pass.
    """
    states, state = [], None
    with torch.no_grad():
        for t in range(input_current.shape[0]):
            _, state = tslif_step(input_current[t], state, neuron)
            states.append(state)
    return states


def tslif_forward(input_current: torch.Tensor, neuron: TSLIF) -> tuple[torch.Tensor, torch.Tensor]:
    """:func:`tslif_states` stacked: ``(spikes, voltages)``, each ``[T, B, N]``."""
    states = tslif_states(input_current, neuron)
    return torch.stack([s.spikes for s in states]), torch.stack([s.voltage for s in states])


def tslif_fire(input_current: torch.Tensor, neuron: TSLIF) -> torch.Tensor:
    """The spikes of :func:`tslif_forward` alone: fused, the voltages are never written out."""
    return tslif_forward(input_current, neuron)[0]


def tslif_fire_eagerly(input_current: torch.Tensor, neuron: TSLIF) -> torch.Tensor:
    """:func:`tslif_fire` for eager use: each step's spikes written into one buffer, and only the
    last step's state kept (``input_current`` is left as it was)."""
    spikes = torch.empty_like(input_current)
    state = None
    with torch.no_grad():
        for t in range(input_current.shape[0]):
            spikes[t], state = tslif_step(input_current[t], state, neuron)
    return spikes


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


def use_persistent_compile_cache() -> str:
    """Keep torch.compile's on-disk cache in the user's cache folder unless one was chosen.

    Inductor's default cache lives in the temp folder, which many machines empty at boot, and
    a cold compile of the fused loops takes about 20 s where a warm one takes about 4 s. The
    folder is ``$TORCHINDUCTOR_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/spikerl/torchinductor``
    (``~/.cache/...`` without it). Returns the folder in use.
    """
    default = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "spikerl" / "torchinductor"
    return os.environ.setdefault("TORCHINDUCTOR_CACHE_DIR", str(default))


RECOMPILE_LIMIT = 64
"""Graphs one fused function may compile (T × batch × width × neuron) before it runs eagerly."""


class FusedOrEager:
    """``fused`` through ``torch.compile``, or ``eager`` where compiling is unavailable.

    Both compute the same function (``eager`` may be a storage plan that torch.compile cannot
    fuse, such as one writing in place). The first call that fails inside the compiled form —
    no C++ compiler, a platform torch.compile does not support — is run by ``eager``; if that
    succeeds, compiling is taken to be unavailable and ``eager`` runs from then on, silently
    (logged at debug level), and if it fails too, its own error is raised. The fused forms are
    pure, so a failed compiled call has changed nothing.
    """

    def __init__(self, fused: Callable, eager: Callable) -> None:
        self.eager = eager
        self.available = True
        use_persistent_compile_cache()
        # Every T unrolls the loops into a graph of its own, and a batch, width or neuron of its
        # own may add one: dynamo's default of 8 graphs per function would send a process that
        # trains or times several T back to eager (with a warning). Each fused function keeps
        # its own graphs (isolated: the credits of all backends share one code object).
        self._compiled = torch.compile(fused, recompile_limit=RECOMPILE_LIMIT, isolate_recompiles=True)

    def __call__(self, *args):
        if self.available:
            try:
                return self._compiled(*args)
            except Exception as error:  # noqa: BLE001 - any failure of the compiler: eager decides below
                result = self.eager(*args)
                self.available = False
                logger.debug("torch.compile failed for %s (%s: %s); running it eagerly",
                             getattr(self.eager, "__name__", self.eager), type(error).__name__, error)
                return result
        return self.eager(*args)


@functools.cache
def fused(fn: Callable, eager: Optional[Callable] = None) -> FusedOrEager:
    """The fused form of ``fn`` (falling back to ``eager``, default ``fn``), built once per pair."""
    return FusedOrEager(fn, eager or fn)


def maybe_fused(fn: Callable, compile: bool) -> Callable:
    """``fn`` itself, or its fused form when ``compile``."""
    return fused(fn) if compile else fn


def fire_recurrence(compile: bool) -> Callable[[torch.Tensor, TSLIF], torch.Tensor]:
    """The eq. 5 loop of a hand-written backend's forward, spikes only: fused by torch.compile
    (eager where that is unavailable), or eager."""
    return fused(tslif_fire, tslif_fire_eagerly) if compile else tslif_fire_eagerly


TemporalCredit = Callable[[torch.Tensor, Sequence[torch.Tensor], TSLIF], torch.Tensor]
"""``(grad_spikes [T,B,N], voltages, neuron) -> grad_input_current [T,B,N]``, the voltages a
``[T,B,N]`` tensor or T ``[B,N]`` slices (read ``voltages[t]``)."""


def _credit_of_current(credit: TemporalCredit) -> Callable[[torch.Tensor, torch.Tensor, TSLIF], torch.Tensor]:
    """``credit`` with the voltages it needs recomputed from the input current by eq. 5 (pure,
    so that torch.compile fuses both loops into one pass and never writes the voltages out)."""

    def credit_of_current(grad_spikes: torch.Tensor, input_current: torch.Tensor, neuron: TSLIF) -> torch.Tensor:
        # per-step voltages, not a stack: a stack between the two loops makes inductor write it out
        return credit(grad_spikes, [s.voltage for s in tslif_states(input_current, neuron)], neuron)

    return credit_of_current


@functools.cache
def credit_in_place(credit: TemporalCredit, compile: bool) -> Callable[[torch.Tensor, torch.Tensor, TSLIF], None]:
    """``credit`` as the backward uses it: ``(grad_spikes, input_current, neuron)`` overwrites the
    layer's saved input current with ∂L/∂I, recomputing the voltages from it on the way.

    Saving the current rather than the voltages lets the forward write the spikes alone, and
    reusing its buffer for ∂L/∂I keeps one ``[T, B, N]`` tensor fewer alive in the backward.
    Fused (``compile``): one compiled pass from the current to ∂L/∂I, then a copy into the
    buffer. Eager: the voltages are computed in the buffer itself, then ∂L/∂I copied over them.
    """
    if compile:
        fused_credit = fused(_credit_of_current(credit))

        def fused_in_place(grad_spikes: torch.Tensor, input_current: torch.Tensor, neuron: TSLIF) -> None:
            input_current.copy_(fused_credit(grad_spikes, input_current, neuron))

        return fused_in_place

    def eager_in_place(grad_spikes: torch.Tensor, input_current: torch.Tensor, neuron: TSLIF) -> None:
        _, voltages = tslif_forward_in_place(input_current, neuron)
        input_current.copy_(credit(grad_spikes, voltages, neuron))

    return eager_in_place


def affine_backward(
    grad_current: torch.Tensor,
    spikes_in: torch.Tensor,
    weight: torch.Tensor,
    needs_input_grad: tuple[bool, ...],
    unpack: Optional[Callable[[torch.Tensor, torch.dtype], torch.Tensor]] = None,
) -> tuple[Optional[torch.Tensor], Optional[torch.Tensor], Optional[torch.Tensor]]:
    """Gradients of the input spikes, weight and bias from ∂L/∂Cₙᵗ for all t (eq. 27).

    ``spikes_in`` is the input as saved, bit-packed when ``unpack`` (:func:`unpack_spikes` or
    its fused form) is given. One matmul for the input gradient, one for the weight gradient, a
    sum for the bias.
    """
    rows = grad_current.reshape(-1, grad_current.shape[-1])
    grad_in = grad_w = grad_b = None
    if needs_input_grad[1]:
        # eq. 27; first, and in one expression, so that the float copy of the input is gone
        # before grad_in exists
        spikes = unpack(spikes_in, rows.dtype)[..., :weight.shape[1]] if unpack else spikes_in.to(rows.dtype)
        grad_w = rows.t() @ spikes.reshape(-1, weight.shape[1])
        del spikes
    if needs_input_grad[0]:
        # eq. 18/24 spatial term: ∂L/∂Oₙ₋₁ᵗ = ∂L/∂Cₙᵗ · Wₙ
        grad_in = (rows @ weight).view(*grad_current.shape[:-1], weight.shape[1])
    if needs_input_grad[2]:
        # eq. 27
        grad_b = rows.sum(0)
    return grad_in, grad_w, grad_b


def pack_spikes(spikes: torch.Tensor) -> torch.Tensor:
    """0/1 spikes ``[..., n]`` packed eight to a byte along the last axis: ``uint8 [..., ⌈n/8⌉]``.

    What a layer keeps of its input for eq. 27: a bit per spike, where a bool would take eight.
    Written as eight pointwise terms (no reduction), which inductor fuses into one pass.
    """
    bits = spikes.to(torch.uint8)
    if spikes.shape[-1] % 8:
        bits = torch.nn.functional.pad(bits, (0, -spikes.shape[-1] % 8))
    groups = bits.view(*bits.shape[:-1], -1, 8)
    packed = groups[..., 0]
    for k in range(1, 8):
        packed = packed | (groups[..., k] << k)
    return packed


def unpack_spikes(packed: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
    """The inverse of :func:`pack_spikes`, padding included: ``[..., 8·⌈n/8⌉]`` spikes of
    ``dtype`` (one fused pass; the caller slices off the padding, so that the fused form never
    depends on a width that changes from layer to layer).

    One broadcast shift over a new last axis of 8, so that the fused pass writes its output in
    order (fused at [5, 256, 512] and 2 threads: 0.15 ms a call, where stacking eight strided
    planes took 0.36 ms)."""
    shifts = torch.arange(8, dtype=torch.uint8, device=packed.device)
    return ((packed.unsqueeze(-1) >> shifts) & 1).to(dtype).view(*packed.shape[:-1], -1)
