"""Surrogate derivatives for the non-differentiable fire gate H(U − u_th).

A surrogate is a small immutable object with ``derivative(v)``, where ``v = U − u_th``. Every
shipped surrogate peaks at 1 for ``v = 0``; those with finite area integrate to 1, like the
derivative of a step.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Union

import torch

from spikerl.validation import check_positive


class Surrogate:
    """Base class: a pseudo-derivative of the Heaviside step, evaluated at ``v = U − u_th``."""

    name: str = ""

    def derivative(self, v: torch.Tensor) -> torch.Tensor:  # pragma: no cover - interface
        """Return ḣ at ``v`` (same shape and dtype as ``v``)."""
        raise NotImplementedError


@dataclass(frozen=True)
class Rectangular(Surrogate):
    """The paper's surrogate, eq. 28: ḣ = (1/m)·1[|v| < m/2] (strict inequality)."""

    width: float = 1.0
    name: str = "rectangular"

    def __post_init__(self) -> None:
        check_positive("Rectangular.width", self.width)

    def derivative(self, v: torch.Tensor) -> torch.Tensor:
        """(1/m)·1[|v| < m/2]."""
        # eq. 28
        return (v.abs() < self.width / 2).to(v.dtype) / self.width


@dataclass(frozen=True)
class ExponentialPDF(Surrogate):
    """SLAYER's spike-escape density: ḣ = exp(−|v|/τ)/(2τ), a Laplace PDF of unit area.

    The default τ = 0.5 gives a peak of 1, the same as the rectangular default.
    """

    tau: float = 0.5
    name: str = "exponential"

    def __post_init__(self) -> None:
        check_positive("ExponentialPDF.tau", self.tau)

    def derivative(self, v: torch.Tensor) -> torch.Tensor:
        """exp(−|v|/τ)/(2τ)."""
        return torch.exp(-v.abs() / self.tau) / (2 * self.tau)


@dataclass(frozen=True)
class FastSigmoid(Surrogate):
    """SuperSpike's fast sigmoid: ḣ = 1/(1 + k|v|)², area 2/k, peak 1."""

    slope: float = 5.0
    name: str = "fast_sigmoid"

    def __post_init__(self) -> None:
        check_positive("FastSigmoid.slope", self.slope)

    def derivative(self, v: torch.Tensor) -> torch.Tensor:
        """1/(1 + k|v|)²."""
        return (1 + self.slope * v.abs()).pow(-2)


SURROGATES: dict[str, Callable[[], Surrogate]] = {
    "rectangular": Rectangular,
    "exponential": ExponentialPDF,
    "fast_sigmoid": FastSigmoid,
}

SurrogateLike = Union[str, Surrogate]


def as_surrogate(spec: SurrogateLike, argument: str = "surrogate") -> Surrogate:
    """Return the surrogate that ``spec`` names (see ``SURROGATES``) or ``spec`` itself."""
    if isinstance(spec, Surrogate):
        return spec
    if isinstance(spec, str):
        if spec not in SURROGATES:
            raise ValueError(f"{argument} must be one of {sorted(SURROGATES)} or a Surrogate, got {spec!r}")
        return SURROGATES[spec]()
    raise TypeError(f"{argument} must be a surrogate name or a Surrogate object, got {type(spec).__name__}")


class _HeavisideWithSurrogate(torch.autograd.Function):
    @staticmethod
    def forward(ctx, voltage: torch.Tensor, threshold: float, surrogate: Surrogate) -> torch.Tensor:  # type: ignore[override]
        ctx.save_for_backward(voltage)
        ctx.threshold, ctx.surrogate = threshold, surrogate
        # U > u_th is exactly U − u_th > 0 in IEEE arithmetic, one pass cheaper
        return (voltage > threshold).to(voltage.dtype)

    @staticmethod
    def backward(ctx, grad: torch.Tensor):  # type: ignore[override]
        (voltage,) = ctx.saved_tensors
        return grad * ctx.surrogate.derivative(voltage - ctx.threshold), None, None


def fire(voltage: torch.Tensor, threshold: float, surrogate: Surrogate) -> torch.Tensor:
    """The fire gate H(U − u_th) with H(0) = 0 forward, ``surrogate.derivative(U − u_th)`` backward."""
    return _HeavisideWithSurrogate.apply(voltage, threshold, surrogate)
