"""Random draws for tensors that may live on another device than the generator that draws them."""

from __future__ import annotations

from typing import Callable, Optional, Sequence

import torch


def draw(kind: Callable[..., torch.Tensor], shape: Sequence[int], generator: Optional[torch.Generator],
         like: torch.Tensor) -> torch.Tensor:
    """``kind(shape)`` (``torch.rand`` or ``torch.randn``) from ``generator``, as ``like``'s dtype on
    ``like``'s device.

    The draw happens on the generator's own device (torch draws from a generator only there) and
    moves once, so a CPU generator feeds a CUDA tensor with the same numbers it would give a CPU
    one, and a CUDA generator draws in place. Without a generator, torch's default one of
    ``like``'s device draws.
    """
    device = like.device if generator is None else generator.device
    return kind(tuple(shape), generator=generator, dtype=like.dtype, device=device).to(like.device)
