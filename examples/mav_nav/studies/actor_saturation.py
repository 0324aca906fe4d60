"""Is a trained actor bang-bang? The share of its rate outputs pinned at the ends of [0, 1].

    python -m mav_nav.studies actor_saturation --checkpoints runs/*/checkpoint.pt --json examples/mav_nav/studies/results/actor-saturation.json
    python -m mav_nav.studies actor_saturation --checkpoints examples/mav_nav/policies/*.pt --states-from runs/shipped/ddpg-s1/checkpoint.pt

For each checkpoint saved with its replay buffer, runs the actor without exploration noise on
``--states`` states drawn from the buffer (the last 100 000 transitions the run met: the later
curriculum worlds) and prints, per rate channel, the share of outputs ≥ 0.99 and ≤ 0.01, and
the mean and spread of the vertical velocity command (eq. 7: v_z = α3 (a4 − a3)). A sigmoid
output pinned at an end has almost no gradient left; a spiking output neuron that fires at every
step or never has its membrane mostly far from threshold, where the rectangular surrogate
(eq. 28) is zero. A share near 1 is an output the actor loss can hardly move any more. One
thread; the same states per checkpoint. ``--states-from CHECKPOINT`` draws the states from that
checkpoint's buffer for every actor instead: actors of one observation then meet the very same
states, and checkpoints saved without a buffer (shipped policies, stage snapshots) can be probed.
A buffer holds states as its agent's normalizer coded them (eq. 2, or a population code), so an
actor whose normalizer differs (a population-coded HDDPG against DDPG's eq. 2) is refused.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import torch

from spikerl.coding import coding_spec

from mav_nav.studies.common import checkpoint_parser, measure_checkpoints, replay_states

from mav_nav.experiment.training import load_for_inference

PINNED = 0.01  # an output within this of 0 or 1 counts as pinned


def saturation(checkpoint: Path, count: int, seed: int, states_from: Optional[tuple[torch.Tensor, dict]] = None) -> dict:
    """The row of one checkpoint: pinned shares per rate channel and the v_z command's statistics,
    on ``count`` states of its own replay buffer, or on ``states_from``'s (states, the coding of
    the normalizer that made them)."""
    agent = load_for_inference(checkpoint)
    if states_from is None:
        states, _ = replay_states(agent, count, seed, checkpoint)
    else:
        states, coding = states_from
        if coding_spec(agent.normalizer) != coding:
            raise SystemExit(f"--states-from's states were coded by a {coding['kind']} of {states.shape[1]} channels; "
                             f"{checkpoint} codes its own by another ({coding_spec(agent.normalizer)['kind']} of "
                             f"{agent.normalizer.num_channels} channels), in which they would mean other states")
    with torch.no_grad():
        rates = agent.actor(states, torch.Generator().manual_seed(seed)) if agent.spiking else agent.actor(states)
        v_z = agent.action_map(rates)[:, 2].numpy()
    rates = rates.numpy()
    return {"checkpoint": str(checkpoint), "agent": type(agent).__name__,
            "pinned_high": (rates >= 1 - PINNED).mean(0).tolist(), "pinned_low": (rates <= PINNED).mean(0).tolist(),
            "pinned": float(((rates >= 1 - PINNED) | (rates <= PINNED)).mean()),
            "v_z_mean": float(v_z.mean()), "v_z_std": float(v_z.std())}


def main() -> None:
    parser = checkpoint_parser(__doc__, 3000, "checkpoints (saved with their buffer, unless --states-from)")
    parser.add_argument("--states-from", type=Path, help="a checkpoint whose buffer gives every actor its states")
    args = parser.parse_args()
    torch.set_num_threads(1)
    source, states_from = args.states_from, None
    if source:
        agent = load_for_inference(source)
        states_from = replay_states(agent, args.states, args.seed, source)[0], coding_spec(agent.normalizer)

    def line(row: dict) -> str:
        high, low = (" ".join(f"{x:.2f}" for x in row[k]) for k in ("pinned_high", "pinned_low"))
        return (f"{row['checkpoint']:>48} {row['agent']:>6} {high:>22} {low:>22} {100 * row['pinned']:>6.0f}% "
                f"{row['v_z_mean']:>9.3f} {row['v_z_std']:>8.3f}")

    measure_checkpoints(args.checkpoints, lambda c: saturation(c, args.states, args.seed, states_from),
                        f"{'checkpoint':>48} {'agent':>6} {'pinned at 1 (a1..a4)':>22} {'pinned at 0 (a1..a4)':>22} "
                        f"{'pinned':>7} {'v_z mean':>9} {'v_z std':>8}", line, args.json,
                        states=args.states, seed=args.seed, pinned_within=PINNED,
                        states_from=str(source) if source else None)


if __name__ == "__main__":
    main()
