"""A fixed-size circular replay buffer of normalized transitions."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch

from spikerl.validation import check_int


class Batch(NamedTuple):
    """A sampled minibatch (float32 tensors): s, a (rates), r, s′ and the termination flag ε."""

    states: torch.Tensor
    rates: torch.Tensor
    rewards: torch.Tensor
    next_states: torch.Tensor
    terminated: torch.Tensor


class ReplayBuffer:
    """Stores (s, a, r, s′, terminated) with s already normalized and a as action rates.

    Only *termination* is stored: a truncated episode's last transition bootstraps from s′ like
    any other (eq. 10's ε is 1 only when the environment says the episode truly ended).
    """

    def __init__(self, capacity: int, state_dim: int, rate_dim: int):
        self.capacity = check_int("capacity", capacity)
        self.states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.rates = np.zeros((capacity, rate_dim), dtype=np.float32)
        self.rewards = np.zeros(capacity, dtype=np.float32)
        self.next_states = np.zeros((capacity, state_dim), dtype=np.float32)
        self.terminated = np.zeros(capacity, dtype=np.float32)
        self.position = 0
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, states, rates, rewards, next_states, terminated) -> None:
        """Append a batch of transitions (arrays with a leading batch dim)."""
        n = len(rewards)
        index = (self.position + np.arange(n)) % self.capacity
        self.states[index] = states
        self.rates[index] = rates
        self.rewards[index] = rewards
        self.next_states[index] = next_states
        self.terminated[index] = terminated
        self.position = int((self.position + n) % self.capacity)
        self.size = int(min(self.size + n, self.capacity))

    def sample(self, batch_size: int, rng: np.random.Generator) -> Batch:
        """``batch_size`` transitions drawn uniformly with replacement using ``rng``."""
        if self.size == 0:
            raise ValueError("cannot sample from an empty replay buffer")
        index = rng.integers(0, self.size, size=batch_size)
        return Batch(*(torch.from_numpy(a[index]) for a in (self.states, self.rates, self.rewards, self.next_states, self.terminated)))

    def state_dict(self) -> dict:
        """The filled part of the buffer and its cursor, for a checkpoint."""
        filled = slice(0, self.size)
        return {
            "capacity": self.capacity,
            "position": self.position,
            "size": self.size,
            **{k: getattr(self, k)[filled].copy() for k in ("states", "rates", "rewards", "next_states", "terminated")},
        }

    def load_state_dict(self, data: dict) -> None:
        """Restore what :meth:`state_dict` returned (same capacity and widths required)."""
        if data["capacity"] != self.capacity or data["states"].shape[1:] != self.states.shape[1:] or data["rates"].shape[1:] != self.rates.shape[1:]:
            raise ValueError(
                f"replay buffer mismatch: checkpoint has capacity {data['capacity']}, state width "
                f"{data['states'].shape[1:]}, rate width {data['rates'].shape[1:]}; this buffer has "
                f"{self.capacity}, {self.states.shape[1:]}, {self.rates.shape[1:]}"
            )
        n = data["size"]
        for k in ("states", "rates", "rewards", "next_states", "terminated"):
            getattr(self, k)[:n] = data[k]
        self.position, self.size = data["position"], n
