"""The direction of the rates that the action map ignores: what the critic and the actor make of it.

    python -m mav_nav.studies ignored_action --checkpoints runs/shipped/ddpg-s{0,1,2}/checkpoint.pt \
        --states-from runs/shipped/ddpg-s0/checkpoint.pt --json examples/mav_nav/studies/results/ignored-action.json

Eq. 7 maps four rates onto three velocities and commands v_z by a difference, α3 (a4 − a3): the
sum a3 + a4 changes no velocity. It is the one direction of the rates the map ignores (a1 + a2
sets v_xy), so no return depends on it; a map with one rate per velocity (``--action-map box``)
has none. The hypothesis this measures: an actor trained through a critic drifts along the
ignored direction wherever the critic's slope along it is not zero, until both v_z rates are
pinned, where the sigmoid (or the spiking output's surrogate) passes almost no gradient to
either, and the v_z command can no longer be corrected.

For each checkpoint, on the same states as ``actor_saturation`` (its own buffer, or
``--states-from``'s read back as observations), with the actor's rates a = π(s) without
exploration noise:

- ``ignored``: the unit direction n of the rates that the map sends to no velocity (the null space
  of the affine map's matrix, one dimension for eq. 7: (0, 0, 1, 1)/√2); ``v_z_direction`` w the
  unit direction that moves v_z fastest;
- ``pair_level``: mean and std over the states of the mean of the rates n involves ((a3 + a4)/2);
- ``pair_pinned``: the share of states where every rate n involves is pinned (within 0.01 of 0 or
  1), and ``pair_pinned_apart`` where they are pinned at opposite ends (v_z at its fastest);
- ``slope_ratio``: the critic's slope along n over its slope along w, |∇ₐQ · n| / |∇ₐQ · w| at
  (s, π(s)), median and 90th percentile over the states (0 for a critic that learned that n does not
  matter; ~1 where it weighs n as much as v_z itself); None for a checkpoint saved without its
  critic (a shipped policy), whose actor is still measured.

One thread; a map that ignores no direction (one rate per velocity) is refused by name.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import torch

from mav_nav.experiment.training import load_for_inference
from mav_nav.studies.actor_saturation import PINNED
from mav_nav.studies.common import Observations, holds_critic, probe_checkpoints, probe_states


def map_directions(action_map, channels: int) -> tuple[np.ndarray, np.ndarray]:
    """The unit direction of the rates that the affine ``action_map`` ignores, and the unit
    direction that moves its v_z (third velocity) fastest. Raises ``ValueError`` unless exactly
    one direction is ignored."""
    with torch.no_grad():
        origin = action_map(torch.zeros(1, channels, dtype=torch.float64))[0].numpy()
        matrix = (action_map(torch.eye(channels, dtype=torch.float64)).numpy() - origin).T  # [velocities, rates]
    _, singular, rows = np.linalg.svd(matrix)
    rank = int((singular > 1e-9 * singular.max()).sum())
    if channels - rank != 1:
        raise ValueError(f"the action map must ignore exactly one direction of its {channels} rates, "
                         f"it ignores {channels - rank}")
    ignored = rows[-1] * np.sign(rows[-1][np.argmax(np.abs(rows[-1]))])  # the sign is arbitrary: make it positive
    return ignored, matrix[2] / np.linalg.norm(matrix[2])


def ignored_action(checkpoint: Path, count: int, seed: int,
                   observations: Optional[Observations] = None) -> dict:
    """The row of one checkpoint (the module docstring names its columns)."""
    has_critic = holds_critic(checkpoint)
    agent = load_for_inference(checkpoint)
    try:
        ignored, v_z = map_directions(agent.action_map, agent.action_map.channels)
    except ValueError as error:
        raise SystemExit(f"{checkpoint}: {error}") from None
    states, critic_inputs = probe_states(agent, checkpoint, count, seed, observations, needs_critic=has_critic)
    with torch.no_grad():
        rates = agent.actor(states, torch.Generator().manual_seed(seed)) if agent.spiking else agent.actor(states)
    slopes = {"slope_ratio_median": None, "slope_ratio_p90": None}
    if has_critic:
        rates.requires_grad_(True)
        agent.critic(critic_inputs, rates).sum().backward()  # each state's Q depends on its own rates only
        slope = rates.grad.double().numpy()
        ratio = np.abs(slope @ ignored) / np.maximum(np.abs(slope @ v_z), 1e-12)
        slopes = {"slope_ratio_median": float(np.median(ratio)), "slope_ratio_p90": float(np.quantile(ratio, 0.9))}
    pair = np.abs(ignored) > 1e-9
    values = rates.detach().numpy()[:, pair]
    high, low = values >= 1 - PINNED, values <= PINNED
    pinned = (high | low).all(1)
    return {"checkpoint": str(checkpoint), "agent": type(agent).__name__,
            "ignored": np.round(ignored, 4).tolist(), "v_z_direction": np.round(v_z, 4).tolist(),
            "pair_level_mean": float(values.mean()), "pair_level_std": float(values.mean(1).std()),
            "pair_pinned": float(pinned.mean()), "pair_pinned_apart": float((pinned & high.any(1) & low.any(1)).mean()),
            **slopes}


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies ignored_action --help`` lists its arguments."""
    def line(row: dict) -> str:
        slopes = " ".join("–".rjust(8) if row[k] is None else f"{row[k]:>8.2f}" for k in ("slope_ratio_median", "slope_ratio_p90"))
        return (f"{row['checkpoint']:>48} {row['agent']:>6} {row['pair_level_mean']:>6.2f} ± {row['pair_level_std']:<5.2f}"
                f" {100 * row['pair_pinned']:>7.0f}% {100 * row['pair_pinned_apart']:>7.0f}% {slopes}")

    probe_checkpoints(__doc__, ignored_action,
                      f"{'checkpoint':>48} {'agent':>6} {'pair level':>14} {'pinned':>8} {'apart':>8}"
                      f" {'slope n/w':>8} {'p90':>8}", line, pinned_within=PINNED)


if __name__ == "__main__":
    main()
