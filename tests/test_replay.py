"""The replay buffer: a ring of the last ``capacity`` transitions, sampled by the caller's numpy
generator, on the agent's device, and saved as plain arrays."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hypothesis import given, settings, strategies as st

from spikerl.agents import ReplayBuffer
from spikerl.agents.replay import FIELDS


def transitions(n: int, start: int, extra: int) -> dict:
    """n transitions whose every value encodes its index (start, start + 1, ...), float64 rewards
    and bool terminations as the env hands them over."""
    k = np.arange(start, start + n, dtype=np.float64)
    return {"states": np.stack([k, -k, k / 7], 1).astype(np.float32), "rates": np.stack([k / 3], 1).astype(np.float32),
            "rewards": k / 11, "next_states": np.stack([k + 1, -k - 1, (k + 1) / 7], 1).astype(np.float32),
            "terminated": (k % 5 == 0), **({"critic_extras": np.stack([k] * extra, 1).astype(np.float32),
                                             "next_critic_extras": np.stack([k + 1] * extra, 1).astype(np.float32)} if extra else {})}


@settings(max_examples=40, deadline=None)
@given(capacity=st.integers(1, 12), chunks=st.lists(st.integers(1, 9), min_size=1, max_size=6),
       extra=st.sampled_from([0, 2]), seed=st.integers(0, 2**16))
def test_a_sample_is_the_rows_the_generator_draws_from_the_last_capacity_transitions(capacity, chunks, extra, seed):
    buffer = ReplayBuffer(capacity, 3, 1, extra)
    kept: dict[str, list] = {name: [] for name in FIELDS}
    start = 0
    for n in chunks:
        batch = transitions(n, start, extra)
        buffer.add(**batch)
        for name in FIELDS:
            kept[name] += list(batch.get(name, np.zeros((n, 0))))
        start += n
    # the ring: transition t sits in slot t mod capacity, the newest overwriting the oldest
    slots = {name: [None] * capacity for name in FIELDS}
    for t in range(start):
        for name in FIELDS:
            slots[name][t % capacity] = kept[name][t]
    size = min(start, capacity)
    assert len(buffer) == size and buffer.position == start % capacity
    sample = buffer.sample(16, np.random.default_rng(seed))
    index = np.random.default_rng(seed).integers(0, size, size=16)
    for name, value in zip(FIELDS, sample):
        expected = np.asarray([slots[name][i] for i in index], dtype=np.float32).reshape(value.shape)
        assert value.dtype == torch.float32
        np.testing.assert_array_equal(value.numpy(), expected, err_msg=name)


def test_a_saved_buffer_is_plain_arrays_and_loads_to_the_same_samples():
    buffer = ReplayBuffer(10, 3, 1, 2)
    buffer.add(**transitions(13, 0, 2))
    saved = buffer.state_dict()
    assert all(isinstance(saved[name], np.ndarray) and saved[name].dtype == np.float32 for name in FIELDS)
    restored = ReplayBuffer(10, 3, 1, 2)
    restored.load_state_dict(saved)
    for a, b in zip(buffer.sample(32, np.random.default_rng(1)), restored.sample(32, np.random.default_rng(1))):
        assert torch.equal(a, b)
    saved["states"][0, 0] = np.nan
    with pytest.raises(ValueError, match="replay states is not finite"):
        ReplayBuffer(10, 3, 1, 2).load_state_dict(saved)


def test_a_buffer_refuses_an_empty_sample_and_extras_it_does_not_hold():
    with pytest.raises(ValueError, match="cannot sample from an empty replay buffer"):
        ReplayBuffer(4, 3, 1).sample(2, np.random.default_rng(0))
    with pytest.raises(ValueError, match=r"critic_extras must be given exactly when .*critic_extra_dim=0"):
        ReplayBuffer(4, 3, 1).add(**transitions(2, 0, 2))
    with pytest.raises(ValueError, match=r"critic_extras must be given exactly when .*critic_extra_dim=2"):
        ReplayBuffer(4, 3, 1, 2).add(**transitions(2, 0, 0))


@pytest.mark.skipif(not Path("/proc/self/statm").exists(), reason="reads the resident set from /proc")
def test_an_unfilled_buffer_takes_no_resident_memory():
    # An agent loaded only to fly (evaluate, the demo) still builds its buffer: for the shipped
    # spiking policy's 920 channels that is 736 MB, which must stay untouched address space.
    code = ("import os, torch; from spikerl.agents import ReplayBuffer\n"
            "rss = lambda: int(open('/proc/self/statm').read().split()[1]) * os.sysconf('SC_PAGE_SIZE')\n"
            "before = rss(); buffer = ReplayBuffer(100_000, 920, 4, 8); print(rss() - before)")
    grown = int(subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True).stdout)
    assert grown < 0.05 * 100_000 * (2 * 920 + 4 + 2 + 2 * 8) * 4


def test_a_transition_field_of_the_wrong_shape_is_refused_by_name_and_nothing_is_written():
    buffer = ReplayBuffer(4, 3, 1)
    buffer.add(**transitions(2, 0, 0))
    bad = transitions(2, 2, 0)
    bad["next_states"] = bad["next_states"][:, :2]
    with pytest.raises(ValueError, match=r"next_states must have shape \[2, 3\] .*got \[2, 2\]"):
        buffer.add(**bad)
    short = transitions(2, 2, 0)
    short["terminated"] = short["terminated"][:1]
    with pytest.raises(ValueError, match=r"terminated must have shape \[2\] .*got \[1\]"):
        buffer.add(**short)
    assert len(buffer) == 2 and buffer.position == 2
    np.testing.assert_array_equal(buffer.state_dict()["states"], transitions(2, 0, 0)["states"])
