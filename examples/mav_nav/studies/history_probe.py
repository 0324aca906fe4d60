"""Would a longer or denser observation history tell where the passed pillars are?

    python -m mav_nav.studies history_probe --checkpoint runs/history-td3-privileged/hddpg-stbp-compiled-T5-s0/checkpoint.pt \
        --json examples/mav_nav/studies/results/history-probe.json

Flies a trained policy (with its own history, deterministic) over ``--episodes`` random
start/goal pairs of ``--world``, recording each step's normalized observation with every
earlier one of the last ``--longest`` steps and the obstacles around the MAV
(``mav_nav.task.surroundings``). Then fits :mod:`memory_probe`'s probe from several histories to those
sectors: none (the paper's state), the task's 1 / 2 / 4 s, and denser or longer ones; then from
the obstacle memory's 8 channels (``mav_nav.task.obstacle_memory``, which the env computes whatever
the policy flown), alone and beside the task's history. Episodes are split 80 / 20 into fitted
and scored ones. If no history tells the sides, a memory that integrates the MAV's motion is
needed; frame stacking is not enough.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch


from mav_nav.studies.common import measure_checkpoints
from mav_nav.studies.memory_probe import fit_probe, probe_parser, score_cells, score_header, scores
from tqdm.auto import tqdm

from mav_nav.task.pieces import make_env, observation_channels
from mav_nav.task.surroundings import SECTORS
from mav_nav.experiment.training import load_for_inference, evaluation_settings

HISTORIES = {"none (the paper's state)": (), "1 / 2 / 4 s (the task's)": (10, 20, 40),
             "every 0.5 s to 4 s": tuple(range(5, 41, 5)), "every 0.2 s to 2 s": tuple(range(2, 21, 2)),
             "every 0.5 s to 8 s": tuple(range(5, 81, 5))}
# inputs with the obstacle memory: (name, the history's offsets beside it)
WITH_MEMORY = {"the obstacle memory alone": None, "1 / 2 / 4 s and the obstacle memory": (10, 20, 40)}


def fly(checkpoint: Path, world: str, episodes: int, longest: int,
        seed: int) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Per episode: ``[steps, longest + 1, 21]`` observations (now, 1 step before, …), ``[steps, 8]``
    obstacle memory channels and ``[steps, 8]`` sectors."""
    agent = load_for_inference(checkpoint)
    own = evaluation_settings(checkpoint)
    env = make_env(world, history=tuple(range(1, longest + 1)), critic_observation=True, obstacle_memory=True,
                   collision_rule=own["collision_rule"])
    width = observation_channels()
    generator = torch.Generator().manual_seed(seed)
    frames, memories, sectors = [], [], []
    for episode in tqdm(range(episodes), desc="flying", unit="episode"):
        obs, info = env.reset(seed=seed * 100_003 + episode)
        rows, remembered, seen, done = [], [], [], False
        while not done:
            stack, memory = obs[:-SECTORS].reshape(longest + 1, width), obs[-SECTORS:]
            rows.append(stack)
            remembered.append(memory)
            seen.append(info["critic_observation"])
            own_obs = [stack[[0, *own["history"]]].reshape(-1)] + ([memory] if own["obstacle_memory"] else [])
            action, _ = agent.predict(np.concatenate(own_obs), generator=generator)
            obs, _, terminated, truncated, info = env.step(action)
            done = terminated or truncated
        frames.append(np.stack(rows))
        memories.append(np.stack(remembered))
        sectors.append(np.stack(seen))
    env.close()
    return frames, memories, sectors


def probe_histories(checkpoint: Path, world: str, episodes: int, seed: int) -> dict:
    """The row of one checkpoint: the probe's scores from each of :data:`HISTORIES`."""
    longest = max(max(h, default=0) for h in HISTORIES.values())
    frames, memories, sectors = fly(checkpoint, world, episodes, longest, seed)
    split = int(0.8 * episodes)
    row = {"checkpoint": str(checkpoint), "world": world, "episodes": episodes,
           "steps": int(sum(len(f) for f in frames))}
    targets = [torch.as_tensor(np.concatenate(part)) for part in (sectors[:split], sectors[split:])]

    def flown(history: tuple[int, ...] | None, memory: bool) -> list[np.ndarray]:
        """Per episode, the probe's input rows: the frames ``history`` picks (none for ``None``) and the memory."""
        return [np.concatenate(([f[:, [0, *history]].reshape(len(f), -1)] if history is not None else [])
                               + ([m] if memory else []), axis=1) for f, m in zip(frames, memories)]

    inputs_by_name = {**{name: flown(history, False) for name, history in HISTORIES.items()},
                      **{name: flown(history, True) for name, history in WITH_MEMORY.items()}}
    for name, rows in inputs_by_name.items():
        inputs = [torch.as_tensor(np.concatenate(part)) for part in (rows[:split], rows[split:])]
        probe = fit_probe(inputs[0], targets[0], seed)
        with torch.no_grad():
            row[name] = scores(probe(inputs[1]).numpy(), targets[1].numpy())
    return row


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies history_probe --help`` lists its arguments."""
    parser = probe_parser(__doc__, "the pairs, the encoder and the probes")
    parser.add_argument("--checkpoint", type=Path, required=True, help="a trained policy (its run's history is used)")
    parser.add_argument("--world", default="train-4")
    parser.add_argument("--episodes", type=int, default=150)
    args = parser.parse_args()
    torch.set_num_threads(1)
    header = f"{'input':>36} " + score_header()

    def line(row: dict) -> str:
        return "\n".join(f"{name:>36} {score_cells(row[name])}" for name in [*HISTORIES, *WITH_MEMORY])

    measure_checkpoints([args.checkpoint], lambda c: probe_histories(c, args.world, args.episodes, args.seed), header,
                        line, args.json, world=args.world, episodes=args.episodes, seed=args.seed)


if __name__ == "__main__":
    main()
