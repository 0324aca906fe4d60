"""Stable-Baselines3 TD3 and DDPG models as data-only checkpoints: safetensors and a JSON record.

SB3's own ``model.save`` writes a zip whose data and policy are pickled, and loading a pickle can
run any code it holds. :func:`save_model` writes the same training state in spikerl's checkpoint
format (:func:`~spikerl.agents.checkpoint.save_checkpoint`: tensors, one JSON record, a SHA-256 of
both), so :func:`load_model` runs none:

>>> from spikerl.integrations.sb3_checkpoint import load_model, save_model  # doctest: +SKIP
>>> save_model(model, "td3.safetensors")                                     # doctest: +SKIP
>>> model = load_model("td3.safetensors", env)                               # doctest: +SKIP

What a checkpoint holds: the hyperparameters the algorithm was made with (as JSON), the spaces,
the policy's ``state_dict`` (actor, critics and their targets, and a :class:`SpikingTD3Policy`'s
encoder generator), both Adam states, the counters (steps, updates, episodes), the replay buffer
(optional) and the global torch and numpy random states that SB3's noise and minibatches draw
from. It does not hold the episodes in flight: a loaded model starts its envs afresh. What a checkpoint can hold is therefore limited to what JSON and tensors can say: a
constant learning rate, no action noise or Gaussian noise (:class:`NormalActionNoise`, or
:class:`VectorizedActionNoise` of one), SB3's ``ReplayBuffer`` without ``optimize_memory_usage``,
and ``policy_kwargs`` of JSON values. A model outside that is refused when it is saved, naming
what cannot be stored, never half-written.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, Optional

import numpy as np
import torch

# first: without the extra it raises the ImportError that says how to install it
from spikerl.integrations.sb3 import SpikingTD3Policy

from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import NormalActionNoise, VectorizedActionNoise
from stable_baselines3.common.vec_env import VecEnv
from stable_baselines3.td3.policies import TD3Policy

from spikerl.agents.checkpoint import CheckpointError, box_from_record, box_record, read_checkpoint, save_checkpoint
from spikerl.coding import coding_from_spec, coding_spec

FORMAT = "spikerl-sb3/1"
ALGORITHMS: dict[str, type] = {"TD3": TD3, "DDPG": DDPG}
POLICIES: dict[str, type] = {"TD3Policy": TD3Policy, "SpikingTD3Policy": SpikingTD3Policy}
# The constructor arguments a checkpoint stores, read back from the model's attributes of the same name.
HYPERPARAMETERS = ("learning_rate", "buffer_size", "learning_starts", "batch_size", "tau", "gamma", "gradient_steps",
                   "policy_delay", "target_policy_noise", "target_noise_clip", "seed")
REPLAY_ARRAYS = ("observations", "next_observations", "actions", "rewards", "dones", "timeouts")
COUNTERS = ("num_timesteps", "_n_updates", "_episode_num")


def _filled_rows(replay: dict, capacity: int) -> int:
    """How many rows of an SB3 ReplayBuffer hold transitions (all once it has wrapped)."""
    position, full = replay["pos"], replay["full"]
    if not isinstance(full, bool) or isinstance(position, bool) or not isinstance(position, int) or not 0 <= position < capacity:
        raise ValueError(f"replay pos must be an int in [0, {capacity}) and full a bool, got {position!r} and {full!r}")
    return capacity if full else position


def save_model(model: Any, path: str | Path, metadata: Optional[dict] = None, include_replay_buffer: bool = True) -> Path:
    """Write an SB3 ``TD3`` or ``DDPG`` model's training state to ``path``, atomically.

    ``metadata``: a JSON object of your own, read back by
    :func:`~spikerl.agents.checkpoint.checkpoint_metadata` without loading the model.
    ``include_replay_buffer=False`` writes a ~30× smaller file that acts and trains on from an
    empty buffer. A model whose state this format cannot hold is refused with a ValueError
    naming the part, before anything is written.
    """
    if metadata is not None and not isinstance(metadata, dict):
        raise ValueError(f"metadata must be a dict of JSON values or None, got {type(metadata).__name__}")
    record = {"format": FORMAT, **_description(model), "metadata": metadata or {},
              "counters": {name: int(getattr(model, name)) for name in COUNTERS}}
    tensors: dict[str, torch.Tensor] = {}
    for key, value in model.policy.state_dict().items():
        if isinstance(value, torch.Tensor):
            tensors[f"policy/{key}"] = value
        elif isinstance(value, dict) and all(isinstance(v, torch.Tensor) for v in value.values()):
            tensors |= {f"policy/{key}/{name}": v for name, v in value.items()}  # a module's extra state
        else:
            raise ValueError(f"the policy's state {key!r} is a {type(value).__name__}, which a checkpoint cannot hold")
    record["policy_extra_state"] = sorted(key for key, value in model.policy.state_dict().items() if isinstance(value, dict))
    record["optimizers"] = {}
    for name in ("actor", "critic"):
        state = getattr(model, name).optimizer.state_dict()
        record["optimizers"][name] = state["param_groups"]
        tensors |= {f"optimizers/{name}/{index}/{key}": value
                    for index, entries in state["state"].items() for key, value in entries.items()}
    numpy_state = np.random.get_state()
    tensors |= {"rng/torch": torch.get_rng_state(), "rng/numpy_keys": torch.from_numpy(numpy_state[1].astype(np.int64))}
    record["rng"] = {"numpy_position": int(numpy_state[2]), "numpy_has_gauss": int(numpy_state[3]),
                     "numpy_cached_gaussian": float(numpy_state[4])}
    record["replay"] = None
    if include_replay_buffer:
        buffer = model.replay_buffer
        if type(buffer) is not ReplayBuffer or buffer.optimize_memory_usage:
            raise ValueError(f"the replay buffer must be SB3's ReplayBuffer without optimize_memory_usage, got "
                             f"{type(buffer).__name__}")
        record["replay"] = {"pos": int(buffer.pos), "full": bool(buffer.full)}
        # the filled rows only: a fresh 10**6-row buffer would otherwise write ~70 MB of zeros
        filled = _filled_rows(record["replay"], buffer.buffer_size)
        tensors |= {f"replay/{name}": torch.from_numpy(np.ascontiguousarray(getattr(buffer, name)[:filled]))
                    for name in REPLAY_ARRAYS}
    for name, value in tensors.items():
        if value.is_floating_point() and not torch.isfinite(value).all():
            raise FloatingPointError(f"refusing to save: {name} is not finite")
    return save_checkpoint(path, record, tensors)


def _description(model: Any) -> dict:
    """What model a checkpoint holds, as JSON values: the parts :func:`load_model` rebuilds it from."""
    algorithm = type(model).__name__
    if algorithm not in ALGORITHMS or type(model) is not ALGORITHMS[algorithm]:
        raise ValueError(f"model must be an SB3 {' or '.join(ALGORITHMS)}, got {type(model).__name__}")
    policy = type(model.policy).__name__
    if policy not in POLICIES:
        raise ValueError(f"the policy must be one of {sorted(POLICIES)} (MlpPolicy is TD3Policy), got {policy}")
    if callable(model.learning_rate):
        raise ValueError("learning_rate must be a constant to be stored, got a schedule")
    policy_kwargs = dict(model.policy_kwargs)
    if policy_kwargs.get("normalizer") is not None:  # a coding is stored as its data (coding_spec)
        policy_kwargs["normalizer"] = coding_spec(policy_kwargs["normalizer"])
    try:
        policy_kwargs = json.loads(json.dumps(policy_kwargs, allow_nan=False))
    except (TypeError, ValueError) as error:
        raise ValueError(f"policy_kwargs must hold JSON values only to be stored (a class such as activation_fn "
                         f"cannot be): {error}") from None
    return {"algorithm": algorithm, "policy": policy, "policy_kwargs": policy_kwargs,
            "hyperparameters": {name: getattr(model, name) for name in HYPERPARAMETERS},
            "train_freq": [model.train_freq.frequency, model.train_freq.unit.value],
            "action_noise": _noise_record(model.action_noise), "n_envs": int(model.n_envs),
            "observation_space": box_record(model.observation_space), "action_space": box_record(model.action_space)}


def _noise_record(noise: Any) -> Optional[dict]:
    if noise is None:
        return None
    n_envs = None
    if isinstance(noise, VectorizedActionNoise):
        noise, n_envs = noise.base_noise, noise.n_envs
    if type(noise) is not NormalActionNoise:
        raise ValueError(f"action_noise must be None, NormalActionNoise or a VectorizedActionNoise of one to be stored, "
                         f"got {type(noise).__name__}")
    return {"mean": np.asarray(noise._mu).tolist(), "sigma": np.asarray(noise._sigma).tolist(), "n_envs": n_envs}


def _noise_from_record(record: Optional[dict]) -> Any:
    if record is None:
        return None
    noise = NormalActionNoise(np.array(record["mean"]), np.array(record["sigma"]))
    return noise if record["n_envs"] is None else VectorizedActionNoise(noise, record["n_envs"])


def load_model(path: str | Path, env: Optional[VecEnv] = None, device: str = "auto", restore_rng: bool = False) -> Any:
    """Rebuild the model :func:`save_model` wrote to ``path`` (running no code from the file).

    ``env``: a VecEnv of the saved number of envs and the saved spaces to train on (or ``None``,
    to act or to :meth:`set_env` later). ``device``: where the networks go. ``restore_rng`` also
    sets torch's and numpy's global random states to the saved ones, so that a run resumed in a
    fresh process draws SB3's noise and minibatches as the saved process would have; it changes
    this process's global state, hence off by default. A file that is not such a checkpoint, or
    whose state does not fit the model it describes, is refused with a
    :class:`~spikerl.agents.checkpoint.CheckpointError` naming it.
    """
    path = Path(path)
    if path.is_file():
        with open(path, "rb") as f:
            if f.read(4) == b"PK\x03\x04":
                raise CheckpointError(f"{path} is a zip, as SB3's own model.save writes, whose data is pickled and can run "
                                      "code when loaded; it was not read. If you trust its source, load it once with "
                                      "SB3's load and write it with save_model")
    record, tensors = read_checkpoint(path)
    if record.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an SB3 model checkpoint of format {FORMAT!r} (found format "
                              f"{record.get('format')!r})")
    try:
        model = _rebuilt(record, device)
        _restore(model, record, tensors)
    except (KeyError, TypeError, ValueError, RuntimeError, IndexError) as error:
        raise CheckpointError(f"{path} does not hold a loadable {record.get('algorithm', 'SB3')} model: "
                              f"{type(error).__name__}: {' '.join(str(error).split())}") from None
    if restore_rng:
        torch.set_rng_state(tensors["rng/torch"])
        rng = record["rng"]
        np.random.set_state(("MT19937", tensors["rng/numpy_keys"].numpy().astype(np.uint32), rng["numpy_position"],
                             rng["numpy_has_gauss"], rng["numpy_cached_gaussian"]))
    if env is not None:
        model.set_env(env)
    return model


def _rebuilt(record: dict, device: str) -> Any:
    """A fresh model of the algorithm, policy and hyperparameters a checkpoint's record names."""
    algorithm = ALGORITHMS[record["algorithm"]]
    hyper = dict(record["hyperparameters"])
    if record["algorithm"] == "DDPG":  # DDPG fixes these (TD3 with one critic, no delay, no smoothing)
        for name in ("policy_delay", "target_policy_noise", "target_noise_clip"):
            hyper.pop(name)
    policy_kwargs = dict(record["policy_kwargs"])
    if policy_kwargs.get("normalizer") is not None:
        policy_kwargs["normalizer"] = coding_from_spec(policy_kwargs["normalizer"])
    model = algorithm(POLICIES[record["policy"]], None, policy_kwargs=policy_kwargs, device=device,
                      train_freq=tuple(record["train_freq"]), action_noise=_noise_from_record(record["action_noise"]),
                      _init_setup_model=False, **hyper)
    model.observation_space = box_from_record(record["observation_space"])
    model.action_space = box_from_record(record["action_space"])
    model.n_envs = record["n_envs"]
    model._setup_model()
    return model


def _restore(model: Any, record: dict, tensors: dict[str, torch.Tensor]) -> None:
    """Load a checkpoint's tensors and counters into the ``model`` :func:`_rebuilt` made from it."""
    extra = set(record["policy_extra_state"])
    state: dict[str, Any] = {}
    for name, value in tensors.items():
        if not name.startswith("policy/"):
            continue
        key = name[len("policy/"):]
        owner = next((e for e in extra if key.startswith(e + "/")), None)
        if owner is None:
            state[key] = value
        else:
            state.setdefault(owner, {})[key[len(owner) + 1:]] = value
    model.policy.load_state_dict(state)  # strict: a missing, extra or misshapen tensor raises, naming it
    for name in ("actor", "critic"):
        prefix = f"optimizers/{name}/"
        entries: dict[int, dict[str, torch.Tensor]] = {}
        for key, value in tensors.items():
            if key.startswith(prefix):
                index, _, field = key[len(prefix):].partition("/")
                entries.setdefault(int(index), {})[field] = value
        groups = [{**group, "betas": tuple(group["betas"])} for group in record["optimizers"][name]]
        getattr(model, name).optimizer.load_state_dict({"state": dict(sorted(entries.items())), "param_groups": groups})
    for counter in COUNTERS:
        setattr(model, counter, record["counters"][counter])
    if record["replay"] is not None:
        buffer = model.replay_buffer
        filled = _filled_rows(record["replay"], buffer.buffer_size)
        for name in REPLAY_ARRAYS:
            stored, own = tensors[f"replay/{name}"].numpy(), getattr(buffer, name)
            # files written before only the filled rows were: every row of capacity
            if stored.shape[1:] != own.shape[1:] or stored.shape[0] not in (filled, own.shape[0]) or stored.dtype != own.dtype:
                raise ValueError(f"replay {name} is {stored.dtype} {list(stored.shape)}, the buffer's {filled} filled rows "
                                 f"are {own.dtype} {[filled, *own.shape[1:]]}")
            own[:len(stored)] = stored
        buffer.pos, buffer.full = record["replay"]["pos"], record["replay"]["full"]
