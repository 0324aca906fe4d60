"""``bptt``: plain autograd through the loop unrolled step by step — the reference gradient."""

from __future__ import annotations

from typing import Optional

import torch

from spikerl.neurons import TSLIF, tslif_step


def bptt_layer(
    spikes: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor], neuron: TSLIF
) -> torch.Tensor:
    """One TS-LIF layer, differentiated by autograd through every step (reset path included)."""
    outputs = []
    state = None
    for t in range(spikes.shape[0]):
        out, state = tslif_step(torch.nn.functional.linear(spikes[t], weight, bias), state, neuron)
        outputs.append(out)
    return torch.stack(outputs)
