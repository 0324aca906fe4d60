"""The pure pieces of the DDPG update: TD target, losses and the soft target update."""

from __future__ import annotations

from contextlib import contextmanager
from typing import Iterator

import torch
from torch import nn

from spikerl.randomness import draw


def td_target(rewards: torch.Tensor, terminated: torch.Tensor, next_q: torch.Tensor, gamma: float) -> torch.Tensor:
    """y = r + γ·Q′(s′, μ′(s′))·(1 − ε), eq. 10; ε is termination only (truncation bootstraps)."""
    # eq. 10
    return rewards + gamma * next_q * (1 - terminated)


def clipped_double_q(next_q: torch.Tensor, twin_next_q: torch.Tensor) -> torch.Tensor:
    """TD3's clipped double-Q: the smaller of two target critics' values, taken per sample."""
    return torch.minimum(next_q, twin_next_q)


def smoothed_rates(rates: torch.Tensor, std: float, clip: float, generator: torch.Generator) -> torch.Tensor:
    """TD3's target policy smoothing in rate space: rates + clip(N(0, std²), ±clip), kept in [0, 1]."""
    noise = (draw(torch.randn, rates.shape, generator, rates) * std).clamp(-clip, clip)
    return (rates + noise).clamp(0.0, 1.0)


class _InvertedGradient(torch.autograd.Function):
    @staticmethod
    def forward(ctx, rates: torch.Tensor) -> torch.Tensor:
        ctx.save_for_backward(rates)
        return rates.clone()

    @staticmethod
    def backward(ctx, grad: torch.Tensor) -> torch.Tensor:
        (rates,) = ctx.saved_tensors
        # a descent step moves a rate up where the loss's gradient is negative: scale by the room left
        return torch.where(grad < 0, grad * (1 - rates), grad * rates)


def inverted_gradients(rates: torch.Tensor) -> torch.Tensor:
    """The identity on rates in [0, 1] whose backward pass scales each gradient by the room the
    descent step has left: by 1 − rate where it pushes the rate up, by rate where down.

    Hausknecht & Stone's (2016) inverting gradients for a bounded action: the actor is not driven
    past its bounds, where a sigmoid's gradient vanishes and the rectangular surrogate's is 0.
    """
    return _InvertedGradient.apply(rates)


def critic_loss(q: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Mean squared TD error, eq. 10."""
    return ((target - q) ** 2).mean()


def actor_loss(q: torch.Tensor) -> torch.Tensor:
    """L_Q = −Q(s, μ(s)), eq. 11, averaged over the batch."""
    # eq. 11
    return -q.mean()


@torch.no_grad()
def soft_update_(target: nn.Module, source: nn.Module, tau: float) -> None:
    """φ′ ← η·φ + (1 − η)·φ′ in place for every parameter, eq. 12 (all parameters in one
    multi-tensor call each, the same arithmetic as one parameter at a time)."""
    targets, sources = list(target.parameters()), list(source.parameters())
    with torch.no_grad():
        # eq. 12
        torch._foreach_mul_(targets, 1 - tau)
        torch._foreach_add_(targets, sources, alpha=tau)


@contextmanager
def frozen(module: nn.Module) -> Iterator[None]:
    """``module``'s parameters with ``requires_grad`` off inside the block (gradients still flow
    through it to its inputs), restored afterwards."""
    parameters = [p for p in module.parameters() if p.requires_grad]
    for p in parameters:
        p.requires_grad_(False)
    try:
        yield
    finally:
        for p in parameters:
            p.requires_grad_(True)
