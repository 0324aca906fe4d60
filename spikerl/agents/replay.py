"""A fixed-size circular replay buffer of normalized transitions."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from spikerl.validation import check_int


class Batch(NamedTuple):
    """A sampled minibatch (float32 tensors): s, a (rates), r, s′, the termination flag ε, and
    what only the critic sees of s and s′ (``[B, 0]`` for a critic that sees the actor's state)."""

    states: torch.Tensor
    rates: torch.Tensor
    rewards: torch.Tensor
    next_states: torch.Tensor
    terminated: torch.Tensor
    critic_extras: torch.Tensor
    next_critic_extras: torch.Tensor


FIELDS = ("states", "rates", "rewards", "next_states", "terminated", "critic_extras", "next_critic_extras")


class ReplayBuffer:
    """Stores (s, a, r, s′, terminated) with s already normalized and a as action rates, and the
    ``critic_extra_dim`` normalized channels of s and s′ that only an asymmetric critic reads.
    (An agent whose normalizer adapts stores raw observations as s and s′ and codes them when it
    samples them: the buffer holds whatever rows it is given.)

    The transitions live on ``device``, where the updates run: each vector step's transitions
    move there once, and a minibatch is gathered there. The indices are drawn on the host by
    the caller's numpy generator, so a run samples the same transitions on every device.

    Only *termination* is stored: a truncated episode's last transition bootstraps from s′ like
    any other (eq. 10's ε is 1 only when the environment says the episode truly ended).
    """

    def __init__(self, capacity: int, state_dim: int, rate_dim: int, critic_extra_dim: int = 0,
                 device: torch.device | str = "cpu"):
        self.capacity = check_int("capacity", capacity)
        critic_extra_dim = check_int("critic_extra_dim", critic_extra_dim, minimum=0)
        self.device = torch.device(device)
        widths = {"states": state_dim, "rates": rate_dim, "rewards": None, "next_states": state_dim,
                  "terminated": None, "critic_extras": critic_extra_dim, "next_critic_extras": critic_extra_dim}
        for name, width in widths.items():
            shape = (capacity,) if width is None else (capacity, width)
            # empty, not zeros: only the filled rows are ever read, and on the CPU the pages of an
            # empty tensor are not touched, so an agent loaded only to fly holds no buffer in memory
            setattr(self, name, torch.empty(shape, dtype=torch.float32, device=self.device))
        self.position = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, rates, rewards, next_states, terminated, critic_extras=None, next_critic_extras=None) -> None:
        """Append a batch of transitions (arrays or tensors with a leading batch dim); the critic's
        extras are required exactly when the buffer was made with ``critic_extra_dim`` > 0. A
        field of the wrong shape is refused, naming it, before anything is written."""
        extras = {"critic_extras": critic_extras, "next_critic_extras": next_critic_extras}
        for name, value in extras.items():
            if (value is None) != (self.critic_extras.shape[1] == 0):
                raise ValueError(f"{name} must be given exactly when the buffer holds critic extras "
                                 f"(critic_extra_dim={self.critic_extras.shape[1]}), got {'None' if value is None else 'an array'}")
        given = {"states": states, "rates": rates, "rewards": rewards, "next_states": next_states, "terminated": terminated,
                 **{k: v for k, v in extras.items() if v is not None}}
        values = {name: torch.as_tensor(value).to(self.device, torch.float32) for name, value in given.items()}
        n = len(values["rewards"])
        for name, value in values.items():
            expected = (n, *getattr(self, name).shape[1:])
            if value.shape != expected:
                raise ValueError(f"{name} must have shape {list(expected)} (a row per transition, as rewards has), "
                                 f"got {list(value.shape)}")
        # a batch longer than the buffer leaves only its last `capacity` transitions, each in its slot
        kept = min(n, self.capacity)
        index = torch.from_numpy((self.position + np.arange(n - kept, n)) % self.capacity).to(self.device)
        for name, value in values.items():
            getattr(self, name)[index] = value[n - kept:]
        self.position = int((self.position + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement using ``rng``, as tensors on
        the buffer's device."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = torch.from_numpy(rng.integers(0, self.size, size=batch_size)).to(self.device)
        return Batch(*(getattr(self, name).index_select(0, index) for name in FIELDS))

    def state_dict(self) -> dict:
        """The filled part of the buffer (numpy arrays in host memory) and its cursor, for a checkpoint."""
        filled = slice(0, self.size)
        return {
            "capacity": self.capacity,
            "position": self.position,
            "size": self.size,
            **{k: getattr(self, k)[filled].cpu().numpy().copy() for k in FIELDS},
        }

    def state_problems(self, data: dict) -> list[str]:
        """What keeps :meth:`load_state_dict` from taking ``data``: a capacity, cursor, width or
        length that does not fit this buffer, or a value that is not finite (empty if none)."""
        problems = []
        if data.get("capacity") != self.capacity:
            problems.append(f"replay capacity is {data.get('capacity')!r} in the checkpoint but {self.capacity} here")
        size, position = data.get("size"), data.get("position")
        if not (isinstance(size, int) and 0 <= size <= self.capacity and isinstance(position, int)
                and 0 <= position < max(self.capacity, 1) and (size == self.capacity or position == size)):
            problems.append(f"replay size {size!r} and position {position!r} are not a fill state of a buffer of "
                            f"capacity {self.capacity}")
            return problems
        for name in FIELDS:
            value, own = data.get(name), getattr(self, name)
            expected = (size, *own.shape[1:])
            if not isinstance(value, np.ndarray) or value.shape != expected or value.dtype != np.float32:
                problems.append(f"replay {name} must be a float32 array of shape {list(expected)}, got "
                                f"{(value.dtype, list(value.shape)) if isinstance(value, np.ndarray) else type(value).__name__}")
            elif not np.isfinite(value).all():
                problems.append(f"replay {name} is not finite")
        return problems

    def load_state_dict(self, data: dict) -> None:
        """Restore what :meth:`state_dict` returned; a ValueError naming every
        :meth:`state_problems` leaves the buffer as it was."""
        problems = self.state_problems(data)
        if problems:
            raise ValueError("; ".join(problems))
        n = data["size"]
        for k in FIELDS:
            getattr(self, k)[:n] = torch.from_numpy(data[k]).to(self.device)
        self.position, self.size = data["position"], n
