"""Does the actor's observation tell where the pillars out of the camera's view are?

    python -m mav_nav.studies memory_probe --checkpoints runs/history-td3-privileged/hddpg-stbp-compiled-T5-s{0,1}/checkpoint.pt \
        --json examples/mav_nav/studies/results/memory-probe.json

A run trained with ``--privileged-critic`` stores, beside every actor state in its replay buffer,
the nearest obstacle in each of 8 sectors around the MAV (``mav_nav.task.surroundings``). A probe
(an MLP) fitted from the actor's state to those sectors measures how much of them the actor
could know: once from the current observation alone (the paper's state) and once from the
whole observation with its history. The probe is fitted on the buffer's first 80 % and scored
on the last 20 % (later episodes: no frame of a scored episode was fitted). Per group of
sectors: R² of the probe's distances, and its mean error in metres where an obstacle is within
1.5 m — the cases a collision comes from. One thread; the same split and probe seed for every input.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import torch
from torch import nn


from mav_nav.studies.common import measure_checkpoints

from spikerl.agents import load_agent

from mav_nav.task.pieces import observation_channels
from mav_nav.task.surroundings import REACH, SECTORS

# sector 0 is centred ahead, counter-clockwise: the camera's 58° lies within sector 0
GROUPS = {"ahead": [0], "front sides": [1, SECTORS - 1], "sides": [2, SECTORS - 2], "behind": [3, 4, 5]}
NEAR = 1.5  # m
STEPS, BATCH = 3000, 256


def fit_probe(inputs: torch.Tensor, targets: torch.Tensor, seed: int) -> nn.Module:
    """An MLP from ``inputs`` to the sector values in [0, 1], fitted by Adam on the squared error."""
    generator = torch.Generator().manual_seed(seed)
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        probe = nn.Sequential(nn.Linear(inputs.shape[1], 256), nn.ReLU(), nn.Linear(256, 256), nn.ReLU(),
                              nn.Linear(256, targets.shape[1]), nn.Sigmoid())
    optimizer = torch.optim.Adam(probe.parameters(), lr=1e-3)
    for _ in range(STEPS):
        index = torch.randint(len(inputs), (BATCH,), generator=generator)
        loss = ((probe(inputs[index]) - targets[index]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    return probe


def scores(predicted: np.ndarray, true: np.ndarray) -> dict[str, dict[str, float]]:
    """Per sector group: R² of the distances, and the mean error (m) where one is within NEAR."""
    rows = {}
    for name, sectors in GROUPS.items():
        p, t = predicted[:, sectors].ravel() * REACH, true[:, sectors].ravel() * REACH
        near = t < NEAR
        rows[name] = {"r2": float(1 - ((p - t) ** 2).sum() / ((t - t.mean()) ** 2).sum()),
                      "near_error_m": float(np.abs(p - t)[near].mean()) if near.any() else float("nan"),
                      "near_share": float(near.mean())}
    return rows


def probe_parser(description: str, seed_help: str) -> argparse.ArgumentParser:
    """The options every probe script shares: ``--seed`` and ``--json``."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seed", type=int, default=0, help=seed_help)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    return parser


def score_header() -> str:
    """The table header of :func:`score_cells`' columns."""
    return " ".join(f"{g + ' R²/err m':>22}" for g in GROUPS)


def score_cells(group_scores: dict[str, dict[str, float]]) -> str:
    """One input's :func:`scores` as table cells: R² and the near error per sector group."""
    return " ".join(f"{group_scores[g]['r2']:>12.2f} {group_scores[g]['near_error_m']:>9.2f}" for g in GROUPS)


def probe_checkpoint(checkpoint: Path, seed: int) -> dict:
    """The row of one checkpoint: scores from the current observation and from all of it."""
    agent = load_agent(checkpoint)
    replay = agent.replay
    if replay.critic_extras.shape[1] != SECTORS or len(replay) == 0:
        raise SystemExit(f"{checkpoint}: its buffer holds no surroundings (train with --privileged-critic, keep the buffer)")
    n = len(replay)
    # the buffer wraps once full: order its rows oldest first so that the split is in time
    order = np.roll(np.arange(n), -replay.position) if n == replay.capacity else np.arange(n)
    states = torch.as_tensor(replay.states[order])
    targets = torch.as_tensor(replay.critic_extras[order])
    split = int(0.8 * n)
    channels_per_dim = states.shape[1] // agent.observation_space.shape[0]
    current = observation_channels() * channels_per_dim  # the observation's first block is the current one
    row = {"checkpoint": str(checkpoint), "transitions": n}
    for name, inputs in (("current observation", states[:, :current]), ("with the history", states)):
        probe = fit_probe(inputs[:split], targets[:split], seed)
        with torch.no_grad():
            row[name] = scores(probe(inputs[split:]).numpy(), targets[split:].numpy())
    return row


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies memory_probe --help`` lists its arguments."""
    parser = probe_parser(__doc__, "the probes' initialisation and minibatches")
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True,
                        help="checkpoints of --privileged-critic runs, saved with their buffer")
    args = parser.parse_args()
    torch.set_num_threads(1)
    header = f"{'checkpoint':>62} {'input':>20} " + score_header()

    def line(row: dict) -> str:
        return "\n".join(f"{row['checkpoint']:>62} {name:>20} " + score_cells(row[name])
                         for name in ("current observation", "with the history"))

    measure_checkpoints(args.checkpoints, lambda c: probe_checkpoint(c, args.seed), header, line, args.json,
                        seed=args.seed, steps=STEPS, near_m=NEAR)


if __name__ == "__main__":
    main()
