"""Spiking neuron models: the TS-LIF parameters, its single-step update and surrogate gradients."""

from spikerl.neurons.surrogates import (
    SURROGATES,
    ExponentialPDF,
    FastSigmoid,
    Rectangular,
    Surrogate,
    SurrogateLike,
    as_surrogate,
    fire,
)
from spikerl.neurons.tslif import TSLIF, TSLIFState, tslif_step

__all__ = [
    "SURROGATES",
    "ExponentialPDF",
    "FastSigmoid",
    "Rectangular",
    "Surrogate",
    "SurrogateLike",
    "TSLIF",
    "TSLIFState",
    "as_surrogate",
    "fire",
    "tslif_step",
]
