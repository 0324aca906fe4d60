"""Energy estimate of a spiking actor against the ANN actor of the same sizes.

A spiking layer does work only where a spike arrives: each input spike is one synaptic operation
(SOP, an accumulate of one weight) at each of the layer's fan-out neurons. The ANN layer of the
same sizes does one multiply-accumulate (MAC) per weight per inference. With Horowitz's 45 nm
figures (ISSCC 2014: a 32-bit float add 0.9 pJ, a multiply 3.7 pJ, so a MAC 4.6 pJ) as defaults:

    SOPₙ = Σₜ Σᵢ Oₙ₋₁ᵗ[i] · fan_outₙ          Eₛₙₙ = 0.9 pJ · Σₙ SOPₙ
    MACₙ = fan_inₙ · fan_outₙ                Eₐₙₙ = 4.6 pJ · Σₙ MACₙ

The first layer is counted by the spikes it receives from the encoder. Counts are per inference
(one observation: T steps of the spiking network, one pass of the ANN), averaged over the batch.
Not counted, for either network: bias additions, neuron state updates, encoding and decoding,
memory traffic — so the ratio compares arithmetic only, as SDDPG and PopSAN do.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Sequence

import numpy as np
import torch

from spikerl.networks import SpikingMLP
from spikerl.validation import check_positive, check_sizes, check_spikes

if TYPE_CHECKING:  # hints only: the energy count itself needs neither gymnasium nor the agents
    import gymnasium as gym

    from spikerl.agents.agent import ActorCriticAgent

HOROWITZ_45NM_ACCUMULATE_PJ = 0.9
"""Energy of one 32-bit float add at 45 nm (Horowitz, ISSCC 2014), in pJ: one SOP."""
HOROWITZ_45NM_MAC_PJ = 4.6
"""Energy of one 32-bit float multiply (3.7 pJ) plus add (0.9 pJ) at 45 nm, in pJ: one MAC."""


@dataclass(frozen=True)
class LayerEnergy:
    """One layer's counts, per inference (averaged over the batch).

    Attributes:
        fan_in, fan_out: the layer's input and output widths.
        input_spikes: spikes arriving at the layer over the T steps.
        sops: synaptic operations, ``input_spikes · fan_out``.
        macs: multiply-accumulates of the ANN layer of the same sizes, ``fan_in · fan_out``.
        input_rate: mean spikes per input channel per step, in [0, 1].
        firing_rate: mean spikes per neuron of this layer per step, in [0, 1].
    """

    fan_in: int
    fan_out: int
    input_spikes: float
    sops: float
    macs: int
    input_rate: float
    firing_rate: float


@dataclass(frozen=True)
class EnergyReport:
    """SOPs, MACs and energy of a spiking actor and its same-size ANN, per inference.

    Attributes:
        layers: one :class:`LayerEnergy` per layer, first to last.
        time_steps: T.
        observations: how many observations (batch rows) the averages are over.
        pj_per_sop, pj_per_mac: the energy figures used, in pJ.
    """

    layers: tuple[LayerEnergy, ...]
    time_steps: int
    observations: int
    pj_per_sop: float = HOROWITZ_45NM_ACCUMULATE_PJ
    pj_per_mac: float = HOROWITZ_45NM_MAC_PJ

    @property
    def sops(self) -> float:
        """Total synaptic operations per inference."""
        return sum(layer.sops for layer in self.layers)

    @property
    def macs(self) -> int:
        """Total multiply-accumulates of the ANN per inference."""
        return sum(layer.macs for layer in self.layers)

    @property
    def snn_energy_pj(self) -> float:
        """Estimated energy of the spiking actor per inference, in pJ."""
        return self.sops * self.pj_per_sop

    @property
    def ann_energy_pj(self) -> float:
        """Estimated energy of the ANN actor per inference, in pJ."""
        return self.macs * self.pj_per_mac

    @property
    def energy_ratio(self) -> float:
        """ANN energy over spiking energy (how many times less the spiking actor needs); inf if no spike."""
        return self.ann_energy_pj / self.snn_energy_pj if self.snn_energy_pj > 0 else float("inf")

    def table(self) -> str:
        """A plain-text table: one row per layer, then the totals and the energy in µJ."""
        header = f"{'layer':>5}  {'in -> out':>13}  {'in rate':>8}  {'out rate':>8}  {'in spikes':>10}  {'SOPs':>12}  {'MACs':>12}"
        lines = [
            f"per inference (mean over {self.observations} observation{'s' if self.observations != 1 else ''}), T = {self.time_steps}",
            header,
            "-" * len(header),
        ]
        for n, layer in enumerate(self.layers, start=1):
            lines.append(
                f"{n:>5}  {f'{layer.fan_in} -> {layer.fan_out}':>13}  {layer.input_rate:>8.4f}  {layer.firing_rate:>8.4f}"
                f"  {layer.input_spikes:>10.1f}  {layer.sops:>12.1f}  {layer.macs:>12d}"
            )
        lines.append("-" * len(header))
        lines.append(f"{'total':>5}  {'':>13}  {'':>8}  {'':>8}  {'':>10}  {self.sops:>12.1f}  {self.macs:>12d}")
        lines.append(
            f"energy: SNN {self.snn_energy_pj / 1e6:.4g} µJ ({self.pj_per_sop:g} pJ/SOP), "
            f"ANN {self.ann_energy_pj / 1e6:.4g} µJ ({self.pj_per_mac:g} pJ/MAC), "
            f"ANN/SNN = {self.energy_ratio:.3g}"
        )
        return "\n".join(lines)


def ann_macs(sizes: Sequence[int]) -> list[int]:
    """Multiply-accumulates per inference of each layer of an MLP with these sizes."""
    sizes = check_sizes("sizes", sizes)
    return [fan_in * fan_out for fan_in, fan_out in zip(sizes[:-1], sizes[1:])]


def energy_report(
    net: SpikingMLP,
    spikes: torch.Tensor,
    pj_per_sop: float = HOROWITZ_45NM_ACCUMULATE_PJ,
    pj_per_mac: float = HOROWITZ_45NM_MAC_PJ,
) -> EnergyReport:
    """Count the SOPs of ``net`` on ``spikes`` and the MACs of its same-size ANN, per inference.

    Args:
        net: the spiking network.
        spikes: ``[T, B, sizes[0]]`` encoded observations (e.g. ``uniform_encode(state, T)``);
            one row of B is one inference.
        pj_per_sop: energy of one synaptic operation (an accumulate), in pJ.
        pj_per_mac: energy of one multiply-accumulate, in pJ.
    """
    if not isinstance(net, SpikingMLP):
        raise TypeError(f"net must be a spikerl SpikingMLP, got {type(net).__name__}")
    spikes = check_spikes("spikes", spikes, net.sizes[0])
    pj_per_sop = check_positive("pj_per_sop", pj_per_sop)
    pj_per_mac = check_positive("pj_per_mac", pj_per_mac)
    time_steps, observations = spikes.shape[0], spikes.shape[1]
    with torch.no_grad():
        outputs = net.layer_spikes(spikes)
    inputs = [spikes] + outputs[:-1]
    layers = []
    for received, produced, macs in zip(inputs, outputs, ann_macs(net.sizes)):
        fan_in, fan_out = received.shape[-1], produced.shape[-1]
        # summed in float64: a 512-wide layer over T·B rows can exceed float32's exact integers
        total = float(received.detach().to(torch.float64).sum())
        layers.append(
            LayerEnergy(
                fan_in=fan_in,
                fan_out=fan_out,
                input_spikes=total / observations,
                # integer products first, one rounding at the division
                sops=total * fan_out / observations,
                macs=macs,
                input_rate=total / (time_steps * fan_in * observations),
                firing_rate=float(produced.detach().to(torch.float64).mean()),
            )
        )
    return EnergyReport(tuple(layers), time_steps, observations, pj_per_sop, pj_per_mac)


def actor_energy(agent: "ActorCriticAgent", observations: np.ndarray, seed: int = 0, **energy: float) -> EnergyReport:
    """:func:`energy_report` of a spiking agent's actor on ``observations`` ``[N, *obs_shape]``,
    coded as the agent codes them (its normalizer, then its encoder, eq. 3's draws from a generator
    seeded ``seed`` by default). ``energy``: ``pj_per_sop`` / ``pj_per_mac`` as for :func:`energy_report`."""
    if not getattr(agent, "spiking", False):
        raise TypeError(f"agent must have a spiking actor (HDDPG), got {type(agent).__name__}: an ANN actor's cost is "
                        "its MACs, ann_macs(agent.actor_sizes)")
    states = agent._states(np.asarray(observations))
    spikes = agent.actor.encode(states, torch.Generator(device=states.device).manual_seed(seed))
    return energy_report(agent.actor.net, spikes, **energy)


def episode_energy(agent: "ActorCriticAgent", env: "gym.Env", episodes: int = 1, seed: int = 10_000,
                   **energy: float) -> EnergyReport:
    """One call: the energy per inference of a spiking agent's actor over every observation it
    acts on in ``episodes`` deterministic episodes of ``env``
    (:func:`~spikerl.agents.evaluation.run_episodes`, then :func:`actor_energy`)."""
    from spikerl.agents.evaluation import run_episodes

    seen: list[np.ndarray] = []
    run_episodes(agent, env, episodes, seed, observe=seen.append)
    return actor_energy(agent, np.stack(seen), seed, **energy)