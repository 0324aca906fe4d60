"""spikerl: neuromorphic reinforcement learning with spiking actors.

The core: the TS-LIF neuron (:mod:`spikerl.neurons`), spike coding (:mod:`spikerl.coding`), the
:class:`SpikingMLP` and its interchangeable training backends (:mod:`spikerl.backends`).
"""

from spikerl import backends, coding, neurons
from spikerl.coding import (
    BoxActionMap,
    BoxNormalizer,
    PopulationNormalizer,
    RunningNormalizer,
    bipolar,
    rate_decode,
    uniform_encode,
)
from spikerl.networks import SpikingMLP, mlp
from spikerl.neurons import TSLIF, tslif_step

__version__ = "0.1.0"

__all__ = [
    "BoxActionMap",
    "BoxNormalizer",
    "PopulationNormalizer",
    "RunningNormalizer",
    "SpikingMLP",
    "TSLIF",
    "backends",
    "bipolar",
    "coding",
    "mlp",
    "neurons",
    "rate_decode",
    "tslif_step",
    "uniform_encode",
]
