"""How much of a trained spiking actor can its surrogate gradient still reach?

    python -m mav_nav.studies surrogate_reach --checkpoints runs/history/hddpg-*/checkpoint.pt --json examples/mav_nav/studies/results/surrogate-reach.json

The rectangular surrogate (eq. 28, m = 1) is exactly zero wherever the membrane is 0.5 or more
away from threshold, so a neuron whose voltage stays outside that window for all T steps of a
state passes no gradient at all for it; SLAYER's exponential density (same peak) is small there
but never zero. For each HDDPG checkpoint this prints, on ``--states`` states of its own replay
buffer, or of ``--states-from``'s for every checkpoint (a stage snapshot, saved without its buffer,
needs it), with one encoding draw:

- per layer, the share of (state, neuron) pairs outside the rectangular window at every step;
- the share of (state, output neuron) pairs whose rate is pinned at 0 or 1 (fires never or always);
- the norm of the actor loss's gradient (eq. 11, through the run's own critic) on every actor
  weight, with ``stbp``'s gradient under the rectangular and under the exponential surrogate:
  the same forward spikes and the run's own reset path (kept, or detached), only the surrogate
  differs;
- from the run's ``metrics.jsonl`` beside the checkpoint, the longest stretch of training steps
  over which every logged row had a constant-action actor: all its output neurons pinned on the
  current states of the run's environments (their mean rate a multiple of 1 / outputs).

One thread; the same states and encoding per checkpoint.
"""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path
from typing import Optional

import torch

from spikerl import backends
from spikerl.agents.losses import actor_loss
from spikerl.backends.common import affine_current, tslif_forward
from spikerl.coding import rate_decode
from spikerl.neurons import ExponentialPDF, Rectangular

from mav_nav.experiment.training import load_for_inference
from mav_nav.studies.common import Observations, holds_critic, probe_checkpoints, probe_states

SURROGATES = {"rectangular": Rectangular(), "exponential": ExponentialPDF()}


def actor_gradient_norm(agent, encoded: torch.Tensor, critic_inputs: torch.Tensor, surrogate) -> float:
    """‖∂L_Q/∂θ_actor‖ with the actor's neurons given ``surrogate`` and the eager ``stbp`` backend."""
    net = agent.actor.net
    kept = (net.neurons, net.backend)
    net.neurons = tuple(dataclasses.replace(n, surrogate=surrogate) for n in net.neurons)
    net.backend = "stbp"
    try:
        net.zero_grad()
        actor_loss(agent.critic(critic_inputs, rate_decode(net(encoded)))).backward()
        return float(torch.sqrt(sum((p.grad ** 2).sum() for p in net.parameters())))
    finally:
        net.neurons, net.backend = kept
        net.zero_grad()


def longest_constant_stretch(metrics: Path, outputs: int) -> int:
    """Environment steps in the longest run of consecutive training rows of ``metrics`` whose
    output-layer rate is a multiple of 1/``outputs``: every output neuron fired always or never."""
    rows = [row for row in map(json.loads, metrics.open()) if row["kind"] == "train"]
    longest, start = 0, None
    for previous, row in zip([None, *rows], rows):
        rate = row["spike_rates"][-1] * outputs
        if abs(rate - round(rate)) > 1e-6:
            start = None
            continue
        start = start if start is not None else (previous["step"] if previous else 0)
        longest = max(longest, row["step"] - start)
    return longest


def reach(checkpoint: Path, count: int, seed: int, observations: Optional[Observations] = None) -> dict:
    """The row of one checkpoint (see the module docstring), on ``count`` states of its own buffer
    or on ``observations`` coded by its own normalizer."""
    if not holds_critic(checkpoint):
        raise SystemExit(f"{checkpoint} holds no critic (a policy file?): the actor loss needs the run's own")
    agent = load_for_inference(checkpoint)
    if not agent.spiking:
        raise SystemExit(f"{checkpoint} holds a {type(agent).__name__}: this measures spiking actors only")
    states, critic_inputs = probe_states(agent, checkpoint, count, seed, observations, needs_critic=True)
    encoded = agent.actor.encode(states, torch.Generator().manual_seed(seed))
    net = agent.actor.net
    outside, spikes = [], encoded
    with torch.no_grad():
        for layer, neuron in zip(net.layers, net.neurons):
            spikes, voltages = tslif_forward(affine_current(spikes, layer.weight, layer.bias), neuron)
            # outside the rectangular window at every step: eq. 28 passes nothing for this state
            outside.append(float(((voltages - neuron.threshold).abs() >= 0.5).all(0).float().mean()))
        rates = spikes.mean(0)
    grads = {name: actor_gradient_norm(agent, encoded, critic_inputs, s) for name, s in SURROGATES.items()}
    trained_with = backends.own_surrogate(agent.config.backend) or net.neurons[0].surrogate_fn
    return {"checkpoint": str(checkpoint), "backend": agent.config.backend, "surrogate": trained_with.name,
            "detach_reset": net.neurons[0].detach_reset, "outside_window": outside,
            "pinned_outputs": float(((rates == 0) | (rates == 1)).float().mean()),
            "gradient_norm": grads,
            "constant_action_steps": longest_constant_stretch(checkpoint.parent / "metrics.jsonl", net.sizes[-1])
            if (checkpoint.parent / "metrics.jsonl").is_file() else None}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies surrogate_reach --help`` lists its arguments."""
    def line(row: dict) -> str:
        layers = " ".join(f"{100 * x:4.0f}" for x in row["outside_window"])
        trained_with = f"{row['backend']}/{row['surrogate']}" + ("/reset detached" if row["detach_reset"] else "")
        return (f"{row['checkpoint']:>52} {trained_with:>42} {layers:>31} "
                f"{100 * row['pinned_outputs']:>9.0f}% {row['gradient_norm']['rectangular']:>11.3g} "
                f"{row['gradient_norm']['exponential']:>10.3g} {row['constant_action_steps'] or 0:>21}")

    probe_checkpoints(__doc__, reach,
                      f"{'checkpoint':>52} {'trained with':>42} {'outside window % (layers 1..4)':>31} "
                      f"{'pinned out':>10} {'|grad| rect':>11} {'|grad| exp':>10} {'constant-action steps':>21}",
                      line, default_states=2000)


if __name__ == "__main__":
    main()
