"""Convert a checkpoint of spikerl's old pickle format to the data-only one.

    python -m spikerl.convert --trust old.pt new.pt

The old format was a ``torch.save`` pickle, and unpickling a file can run any code it carries:
convert only files whose source you trust. This command is the one place in spikerl that
unpickles, and it does so only with ``--trust``. The converted file is checked as every load
checks it, and holds the same networks, optimizer state, random states, counters and replay
buffer, so a run resumes from it exactly as from the original.
"""

from __future__ import annotations

import argparse
import pickle
import sys
from pathlib import Path
from typing import Sequence

import numpy as np
import torch

from spikerl.agents.agent import AGENT_CLASSES, CHECKPOINT_FORMAT, ActorCriticAgent
from spikerl.agents.checkpoint import SB3_ZIP_MESSAGE, CheckpointError, is_sb3_model_zip
from spikerl.agents.replay import FIELDS as REPLAY_FIELDS
from spikerl.coding import coding_spec

WARNING = ("spikerl.convert: {path} is a pickle; unpickling it runs whatever code it carries. "
           "Convert only a file whose source you trust.")


def legacy_record(data: dict) -> tuple[dict, dict[str, torch.Tensor]]:
    """The record and tensors of the data-only format for a format-1 checkpoint's unpickled dict.

    Fields that format-1 files made before them lack get the value those files had: no critic
    observation, exploration counted from step 0, no critic extras in the buffer.
    """
    if not isinstance(data, dict) or data.get("format") != 1:
        raise CheckpointError(f"not a format-1 spikerl checkpoint (found {type(data).__name__} with format "
                              f"{data.get('format') if isinstance(data, dict) else None!r})")
    tensors = {f"modules/{name}/{key}": value for name, state in data["modules"].items() for key, value in state.items()}
    tensors |= {"generator": data["generator"], "predict_generator": data["predict_generator"]}
    optimizers = None
    if data["optimizers"] is not None:
        optimizers = {name: state["param_groups"] for name, state in data["optimizers"].items()}
        tensors |= {f"optimizers/{name}/{index}/{key}": value for name, state in data["optimizers"].items()
                    for index, entries in state["state"].items() for key, value in entries.items()}
    replay = data["replay"]
    if replay is not None:
        n = replay["size"]
        replay = {"critic_extras": np.zeros((n, 0), np.float32), "next_critic_extras": np.zeros((n, 0), np.float32),
                  **replay}
        tensors |= {f"replay/{k}": torch.from_numpy(np.ascontiguousarray(replay[k])) for k in REPLAY_FIELDS}
        replay = {k: replay[k] for k in ("capacity", "position", "size")}
    record = {
        "format": CHECKPOINT_FORMAT, "agent_class": data["agent_class"], "config": data["config"],
        "observation_space": data["observation_space"], "action_space": data["action_space"],
        "critic_observation_space": data.get("critic_observation_space"),
        "normalizer": coding_spec(data["normalizer"]), "action_map": coding_spec(data["action_map"]),
        "modules": sorted(data["modules"]), "optimizers": optimizers, "rng": data["rng"],
        "counters": {"exploration_start": 0, **data["counters"]}, "replay": replay,
    }
    return record, tensors


def convert(old: str | Path, new: str | Path) -> ActorCriticAgent:
    """Load the trusted format-1 checkpoint ``old`` and write it to ``new`` in the data-only format.

    Returns the agent as loaded from ``new``, checked like any load.
    """
    old, new = Path(old), Path(new)
    if not old.is_file():
        raise FileNotFoundError(f"checkpoint {str(old)!r} does not exist")
    if is_sb3_model_zip(old.read_bytes()):
        raise CheckpointError(SB3_ZIP_MESSAGE.format(path=old))
    try:
        data = torch.load(old, map_location="cpu", weights_only=False)  # the one guarded unpickling: see WARNING
    except (RuntimeError, EOFError, pickle.UnpicklingError) as error:
        raise CheckpointError(f"{old} is not a checkpoint of spikerl's old format: {error}") from None
    record, tensors = legacy_record(data)
    kind = record["agent_class"]
    if kind not in AGENT_CLASSES:
        raise CheckpointError(f"{old} holds a {kind!r} agent; expected one of {sorted(AGENT_CLASSES)}")
    agent = AGENT_CLASSES[kind]._from_checkpoint(record, tensors, old)
    if record["optimizers"] is None:
        agent.save_policy(new)
    else:
        agent.save(new, include_replay_buffer=record["replay"] is not None)
    return type(agent).load(new)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of ``python -m spikerl.convert``; returns the exit status."""
    parser = argparse.ArgumentParser(prog="python -m spikerl.convert", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("old", type=Path, help="a checkpoint of the old pickle format")
    parser.add_argument("new", type=Path, help="where to write the data-only checkpoint")
    parser.add_argument("--trust", action="store_true", help="you trust OLD's source: unpickle it")
    args = parser.parse_args(argv)
    print(WARNING.format(path=args.old), file=sys.stderr)
    if not args.trust:
        print("spikerl.convert: refusing without --trust; nothing was read", file=sys.stderr)
        return 2
    try:
        agent = convert(args.old, args.new)
    except (OSError, ValueError) as error:
        print(f"spikerl.convert: error: {error}", file=sys.stderr)
        return 2
    print(f"wrote {args.new}: {type(agent).__name__}, {agent.num_timesteps} steps")
    return 0


if __name__ == "__main__":
    sys.exit(main())
