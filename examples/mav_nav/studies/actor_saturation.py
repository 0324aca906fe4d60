"""Is a trained actor bang-bang? The share of its rate outputs pinned at the ends of [0, 1].

    python -m mav_nav.studies actor_saturation --checkpoints runs/*/checkpoint.pt --json examples/mav_nav/studies/results/actor-saturation.json
    python -m mav_nav.studies actor_saturation --checkpoints examples/mav_nav/policies/*.pt --states-from runs/shipped/ddpg-s1/checkpoint.pt

For each checkpoint saved with its replay buffer, runs the actor without exploration noise on
``--states`` states drawn from the buffer (the last 100 000 transitions the run met: the later
curriculum worlds) and prints, per rate channel, the share of outputs ≥ 0.99 and ≤ 0.01, and
the mean and spread of the vertical velocity command (eq. 7: v_z = α3 (a4 − a3)) and the share of
states where it is within 1 % of the fastest climb or sink the action map can command. A sigmoid
output pinned at an end has almost no gradient left; a spiking output neuron that fires at every
step or never has its membrane mostly far from threshold, where the rectangular surrogate
(eq. 28) is zero. A share near 1 is an output the actor loss can hardly move any more. One
thread; the same states per checkpoint. ``--states-from CHECKPOINT`` draws the states from that
checkpoint's buffer for every actor instead: actors of one observation space then meet the very
same observations, and checkpoints saved without a buffer (shipped policies, stage snapshots) can
be probed. A buffer keeps states as its agent's normalizer coded them, so that checkpoint's must
be eq. 2's (a ``BoxNormalizer``, as DDPG's): its states are read back as observations
(:meth:`~spikerl.coding.BoxNormalizer.observations`) and coded again by each actor's own
normalizer (a population code for HDDPG). An actor of another observation space is refused.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from mav_nav.experiment.training import load_for_inference
from mav_nav.studies.common import Observations, probe_checkpoints, probe_states

PINNED = 0.01  # an output within this of 0 or 1 counts as pinned


def saturation(checkpoint: Path, count: int, seed: int,
               observations: Optional[Observations] = None) -> dict:
    """The row of one checkpoint: pinned shares per rate channel and the v_z command's statistics,
    on ``count`` states of its own replay buffer, or on ``observations`` (raw observations and
    the space they are of), coded by its own normalizer."""
    agent = load_for_inference(checkpoint)
    states, _ = probe_states(agent, checkpoint, count, seed, observations)
    with torch.no_grad():
        rates = agent.actor(states, torch.Generator().manual_seed(seed)) if agent.spiking else agent.actor(states)
        v_z = agent.action_map(rates)[:, 2].numpy()
        # the map is affine in each rate, so the fastest climb or sink it can command is at a corner
        corners = torch.cartesian_prod(*[torch.tensor([0.0, 1.0])] * rates.shape[1]).reshape(-1, rates.shape[1])
        v_z_limit = float(agent.action_map(corners)[:, 2].abs().max())
    rates = rates.numpy()
    return {"checkpoint": str(checkpoint), "agent": type(agent).__name__,
            "pinned_high": (rates >= 1 - PINNED).mean(0).tolist(), "pinned_low": (rates <= PINNED).mean(0).tolist(),
            "pinned": float(((rates >= 1 - PINNED) | (rates <= PINNED)).mean()),
            "v_z_mean": float(v_z.mean()), "v_z_std": float(v_z.std()),
            "v_z_at_limit": float((np.abs(v_z) >= (1 - PINNED) * v_z_limit).mean()), "v_z_limit": v_z_limit}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies actor_saturation --help`` lists its arguments."""
    def line(row: dict) -> str:
        high, low = (" ".join(f"{x:.2f}" for x in row[k]) for k in ("pinned_high", "pinned_low"))
        return (f"{row['checkpoint']:>48} {row['agent']:>6} {high:>22} {low:>22} {100 * row['pinned']:>6.0f}% "
                f"{row['v_z_mean']:>9.3f} {row['v_z_std']:>8.3f} {100 * row['v_z_at_limit']:>9.0f}%")

    probe_checkpoints(__doc__, saturation,
                      f"{'checkpoint':>48} {'agent':>6} {'pinned at 1 (a1..a4)':>22} {'pinned at 0 (a1..a4)':>22} "
                      f"{'pinned':>7} {'v_z mean':>9} {'v_z std':>8} {'v_z at ±max':>10}", line, pinned_within=PINNED)


if __name__ == "__main__":
    main()
