"""How much of a trained policy can a spiking actor represent under each input coding?

    python -m mav_nav.studies actor_fidelity --checkpoint runs/ddpg-s0/checkpoint.pt

Takes a trained DDPG checkpoint (with its replay buffer), and fits fresh paper-size actors to
its actor's outputs on 5 000 of the buffer's states by mean squared error (Adam, lr 1e-3,
batch 256, ``--steps`` updates), then reports the held-out error on 1 000 other states as the
fraction of the target's variance explained. Rows: the same-size ANN; spiking actors (stbp, T = 5
unless ``--time-steps``) fed eq. 3's Bernoulli spikes of the 21 eq. 2 channels, and of a
population code of them (Gaussian receptive fields), with the rectangular (eq. 28) and the
fast-sigmoid surrogate. A low fraction means the coding loses what the policy needs before
any reinforcement learning starts. One thread; every row sees the same states and batches.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from spikerl.agents import load_agent
from spikerl.agents.checkpoint import atomic_write_json

from mav_nav.experiment.spec import resolve
from mav_nav.experiment.training import make_agent

ROWS = (("ANN (DDPG actor)", "ddpg", {}),
        ("SNN, 21 channels, rectangular", "hddpg", {"observation_population": 0, "surrogate": "rectangular"}),
        ("SNN, 21 channels, fast sigmoid", "hddpg", {"observation_population": 0, "surrogate": "fast_sigmoid"}),
        ("SNN, population 10, rectangular", "hddpg", {"observation_population": 10, "surrogate": "rectangular"}),
        ("SNN, population 10, fast sigmoid", "hddpg", {"observation_population": 10, "surrogate": "fast_sigmoid"}))


def fit(agent, observations: np.ndarray, targets: torch.Tensor, steps: int, seed: int) -> tuple[float, float]:
    """(train MSE of the last batch, held-out MSE) after fitting ``agent``'s actor to ``targets``."""
    states = agent._states(observations)
    generator = torch.Generator().manual_seed(seed)
    batches = torch.Generator().manual_seed(seed + 1)

    def actor(x):
        return agent.actor(x, generator) if agent.spiking else agent.actor(x)

    optimizer = torch.optim.Adam(agent.actor.parameters(), lr=1e-3)
    train, held_out = slice(0, 5000), slice(5000, 6000)
    for _ in range(steps):
        batch = torch.randint(0, 5000, (256,), generator=batches)
        loss = ((actor(states[train][batch]) - targets[train][batch]) ** 2).mean()
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
    with torch.no_grad():
        return loss.item(), ((actor(states[held_out]) - targets[held_out]) ** 2).mean().item()


def main() -> None:
    """The study's command line: ``python -m mav_nav.studies actor_fidelity --help`` lists its arguments."""
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, required=True, help="a trained DDPG checkpoint saved with its buffer")
    parser.add_argument("--steps", type=int, default=400)
    parser.add_argument("--time-steps", type=int, default=5)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    args = parser.parse_args()
    torch.set_num_threads(1)

    teacher = load_agent(args.checkpoint)
    if teacher.spiking or len(teacher.replay) < 6000:
        raise SystemExit(f"{args.checkpoint} must be a DDPG checkpoint with >= 6000 stored transitions")
    index = np.random.default_rng(args.seed).choice(len(teacher.replay), 6000, replace=False)
    # the MAV observation Box is already eq. 2's [0, 1] channels, so stored states are observations
    observations = teacher.replay.states[index].cpu().numpy()
    with torch.no_grad():
        targets = teacher.actor(torch.as_tensor(observations))
    variance = targets[5000:].var(0).mean().item()
    print(f"{args.checkpoint}: fitting to its actor's 4 rates on 5000 replay states, {args.steps} updates; "
          f"held-out target variance {variance:.4f}\n")
    print(f"{'actor':>34} {'train MSE':>10} {'held-out MSE':>13} {'variance explained':>19} {'seconds':>8}")
    rows = []
    for label, name, fields in ROWS:
        torch.manual_seed(args.seed)
        config = {"seed": args.seed, **({**fields, "time_steps": args.time_steps} if name == "hddpg" else {})}
        start = time.perf_counter()
        spec = resolve(overrides={"agent": name, "config": config, "task.history": []})  # the paper's 21 channels
        train, held_out = fit(make_agent(spec), observations, targets, args.steps, args.seed)
        rows.append({"actor": label, **fields, "train_mse": train, "held_out_mse": held_out,
                     "variance_explained": 1 - held_out / variance, "seconds": time.perf_counter() - start})
        print(f"{label:>34} {train:>10.4f} {held_out:>13.4f} {100 * (1 - held_out / variance):>18.0f}% "
              f"{rows[-1]['seconds']:>8.0f}", flush=True)
    if args.json:
        atomic_write_json({"checkpoint": str(args.checkpoint), "steps": args.steps,
                           "time_steps": args.time_steps, "target_variance": variance, "rows": rows}, args.json)


if __name__ == "__main__":
    main()
