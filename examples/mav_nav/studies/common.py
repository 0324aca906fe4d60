"""What the studies that measure trained checkpoints share: their command line, the states they
measure on (from a checkpoint's replay buffer, or one buffer's states for every checkpoint), and
how their rows are printed and stored."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Callable, Optional, Sequence

import gymnasium as gym
import numpy as np
import torch

from spikerl.agents.checkpoint import atomic_write_json, checkpoint_record
from spikerl.coding import BoxNormalizer

from mav_nav.experiment.training import load_for_inference

Observations = tuple[np.ndarray, gym.spaces.Box]  # raw observations and their space (buffer_observations)


def checkpoint_parser(description: str, states: int, what: str) -> argparse.ArgumentParser:
    """The command line of a script that measures trained checkpoints on states from their replay
    buffers: ``--checkpoints`` (``what``), ``--states`` (default ``states``), ``--seed``, ``--json``."""
    parser = argparse.ArgumentParser(description=description, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoints", type=Path, nargs="+", required=True, help=what)
    parser.add_argument("--states", type=int, default=states, help="buffer states per checkpoint")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="also write the rows as JSON here")
    return parser


def replay_states(agent, count: int, seed: int, checkpoint: Path) -> tuple[torch.Tensor, torch.Tensor]:
    """``count`` (actor states, critic inputs) drawn without replacement from ``agent``'s replay
    buffer (the one saved in ``checkpoint``), the same ones for every checkpoint of one buffer
    size under one ``seed``; a critic input is the state and what only an asymmetric critic sees."""
    if len(agent.replay) < count:
        raise SystemExit(f"{checkpoint} holds {len(agent.replay)} stored transitions, fewer than --states {count}")
    index = np.random.default_rng(seed).choice(len(agent.replay), count, replace=False)
    states = torch.as_tensor(agent.replay.states[index])
    return states, torch.cat((states, torch.as_tensor(agent.replay.critic_extras[index])), dim=1)


def buffer_observations(source: Path, count: int, seed: int) -> Observations:
    """``count`` states of ``source``'s replay buffer (:func:`replay_states`) read back as raw
    observations, and the space they are of, so that actors of any coding meet the very same
    observations. A buffer keeps states as its agent's normalizer coded them, so ``source``'s
    must be eq. 2's (a ``BoxNormalizer``, as DDPG's: :meth:`~spikerl.coding.BoxNormalizer.observations`)."""
    agent = load_for_inference(source)
    if not isinstance(agent.normalizer, BoxNormalizer):
        raise SystemExit(f"--states-from {source}: its buffer's states are coded by a {type(agent.normalizer).__name__}, "
                         "which cannot be read back as observations; give a checkpoint with eq. 2's BoxNormalizer (DDPG)")
    states, _ = replay_states(agent, count, seed, source)
    space = agent.observation_space
    # float rounding may leave a read-back value a hair outside the box, which a normalizer refuses
    return np.clip(agent.normalizer.observations(states).numpy(), space.low, space.high), space


def holds_critic(checkpoint: Path) -> bool:
    """Whether ``checkpoint`` keeps its run's critic (a policy file does not, and loads with an
    untrained one), from its header alone."""
    return "critic" in checkpoint_record(checkpoint)["modules"]


def probe_states(agent, checkpoint: Path, count: int, seed: int, observations: Optional[Observations] = None,
                 needs_critic: bool = False) -> tuple[torch.Tensor, Optional[torch.Tensor]]:
    """The (actor states, critic inputs) ``agent``, loaded from ``checkpoint``, is probed on:
    ``count`` of its own buffer (:func:`replay_states`), or ``observations`` (from
    :func:`buffer_observations`) coded by its own normalizer. An actor of another observation
    space is refused. Read-back observations lack what only an asymmetric critic sees, so its
    critic inputs are None there, and refused when ``needs_critic``."""
    if observations is None:
        return replay_states(agent, count, seed, checkpoint)
    values, space = observations
    if agent.observation_space != space:
        raise SystemExit(f"--states-from's observations are of {space}; {checkpoint} observes {agent.observation_space}")
    if needs_critic and agent.critic_normalizer is not None:
        raise SystemExit(f"{checkpoint} has an asymmetric critic, whose extra inputs --states-from's observations lack")
    states = agent.normalizer(values).to(torch.float32)
    return states, None if agent.critic_normalizer is not None else states


def measure_checkpoints(checkpoints: Sequence[Path], measure: Callable[[Path], dict], header: str,
                        line: Callable[[dict], str], json_path: Path | None, **settings: object) -> list[dict]:
    """Print ``header``, then ``line(row)`` for each checkpoint's ``row = measure(checkpoint)`` as
    it is measured; write ``settings`` and the rows to ``json_path`` when given."""
    print(header)
    rows = []
    for checkpoint in checkpoints:
        rows.append(measure(checkpoint))
        print(line(rows[-1]), flush=True)
    if json_path:
        atomic_write_json({**settings, "rows": rows}, json_path)
    return rows


def probe_checkpoints(description: str, measure: Callable[[Path, int, int, Optional[Observations]], dict],
                      header: str, line: Callable[[dict], str], default_states: int = 3000,
                      **settings: object) -> list[dict]:
    """The whole command line of a study that probes actors on states (:func:`probe_states`):
    ``--checkpoints``, ``--states`` (``default_states``), ``--seed``, ``--json`` and
    ``--states-from``; one thread; ``measure(checkpoint, states, seed, observations)`` gives each
    row, and ``settings`` are stored beside the rows (:func:`measure_checkpoints`)."""
    parser = checkpoint_parser(description, default_states, "checkpoints (saved with their buffer, unless --states-from)")
    parser.add_argument("--states-from", type=Path, help="a checkpoint whose buffer gives every actor its states")
    args = parser.parse_args()
    torch.set_num_threads(1)
    source = args.states_from
    observations = buffer_observations(source, args.states, args.seed) if source else None
    return measure_checkpoints(args.checkpoints, lambda c: measure(c, args.states, args.seed, observations), header,
                               line, args.json, states=args.states, seed=args.seed,
                               states_from=str(source) if source else None, **settings)
