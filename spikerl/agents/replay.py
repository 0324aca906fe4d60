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

    Only *termination* is stored: a truncated episode's last transition bootstraps from s′ like
    any other (eq. 10's ε is 1 only when the environment says the episode truly ended).
    """

    def __init__(self, capacity: int, state_dim: int, rate_dim: int, critic_extra_dim: int = 0):
        self.capacity = check_int("capacity", capacity)
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.rates = np.zeros((capacity, rate_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        critic_extra_dim = check_int("critic_extra_dim", critic_extra_dim, minimum=0)
        self.critic_extras = np.zeros((capacity, critic_extra_dim), dtype=np.float32)
        self.next_critic_extras = np.zeros((capacity, critic_extra_dim), dtype=np.float32)
        self.position = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, rates, rewards, next_states, terminated, critic_extras=None, next_critic_extras=None) -> None:
        """Append a batch of transitions (arrays with a leading batch dim); the critic's extras
        are required exactly when the buffer was made with ``critic_extra_dim`` > 0."""
        n = len(rewards)
        extras = {"critic_extras": critic_extras, "next_critic_extras": next_critic_extras}
        for name, value in extras.items():
            if (value is None) != (self.critic_extras.shape[1] == 0):
                raise ValueError(f"{name} must be given exactly when the buffer holds critic extras "
                                 f"(critic_extra_dim={self.critic_extras.shape[1]}), got {'None' if value is None else 'an array'}")
        index = (self.position + np.arange(n)) % self.capacity
        given = {"states": states, "rates": rates, "rewards": rewards, "next_states": next_states, "terminated": terminated,
                 **{k: v for k, v in extras.items() if v is not None}}
        for name, value in given.items():
            getattr(self, name)[index] = value
        self.position = int((self.position + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator, device: torch.device | str = "cpu") -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement using ``rng``, as tensors on
        ``device`` (the buffer itself stays in host memory; each field moves once)."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = rng.integers(0, self.size, size=batch_size)
        return Batch(*(torch.from_numpy(getattr(self, name)[index]).to(device) for name in FIELDS))

    def state_dict(self) -> dict:
        """The filled part of the buffer and its cursor, for a checkpoint."""
        filled = slice(0, self.size)
        return {
            "capacity": self.capacity,
            "position": self.position,
            "size": self.size,
            **{k: getattr(self, k)[filled].copy() for k in FIELDS},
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
            if not isinstance(value, np.ndarray) or value.shape != expected or value.dtype != own.dtype:
                problems.append(f"replay {name} must be a {own.dtype} array of shape {list(expected)}, got "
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
            getattr(self, k)[:n] = data[k]
        self.position, self.size = data["position"], n
