"""Deploying a spiking actor: NIR export/import and an energy estimate.

>>> from spikerl import SpikingMLP
>>> from spikerl.deploy import deployment_metadata, save_nir, load_nir
>>> net = SpikingMLP([21, 512, 512, 512, 4])
>>> save_nir(net, "actor.nir", dt=1e-3, metadata=deployment_metadata(time_steps=5))  # doctest: +SKIP
>>> same = load_nir("actor.nir")                                                    # doctest: +SKIP

:mod:`~spikerl.deploy.nir_graph` maps a :class:`~spikerl.SpikingMLP` onto NIR's Affine and
CubaLIF/LIF nodes exactly and back; :mod:`~spikerl.deploy.metadata` records the encoder,
decoder and action map that NIR has no node for; :mod:`~spikerl.deploy.energy` counts synaptic
operations against the multiply-accumulates of the same-size ANN.
"""

from spikerl.deploy.energy import (
    HOROWITZ_45NM_ACCUMULATE_PJ,
    HOROWITZ_45NM_MAC_PJ,
    EnergyReport,
    LayerEnergy,
    actor_energy,
    ann_macs,
    energy_report,
    episode_energy,
)
from spikerl.deploy.metadata import (
    action_map_metadata,
    check_metadata,
    deployment_metadata,
    normalizer_metadata,
    plain_metadata,
)
from spikerl.deploy.nir_graph import (
    UnsupportedGraphError,
    from_nir,
    load_nir,
    nir_metadata,
    nir_to_tslif,
    save_nir,
    to_nir,
    tslif_to_nir,
)

__all__ = [
    "HOROWITZ_45NM_ACCUMULATE_PJ",
    "HOROWITZ_45NM_MAC_PJ",
    "EnergyReport",
    "LayerEnergy",
    "UnsupportedGraphError",
    "action_map_metadata",
    "actor_energy",
    "ann_macs",
    "check_metadata",
    "deployment_metadata",
    "energy_report",
    "episode_energy",
    "from_nir",
    "load_nir",
    "nir_metadata",
    "nir_to_tslif",
    "normalizer_metadata",
    "plain_metadata",
    "save_nir",
    "to_nir",
    "tslif_to_nir",
]
