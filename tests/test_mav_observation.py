"""The 18-value state and its eq. 2 normalization."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from mav_nav.task import observation
from mav_nav.task.observation import (
    OBSERVATION_SIZE,
    STATE_SIZE,
    denormalize,
    goal_spherical,
    normalize_state,
    observation_size,
    raw_state,
)


@pytest.mark.parametrize("goal, yaw, expected", [
    ((3.0, 0.0, 1.0), 0.0, (2.0, math.pi / 2, 0.0)),  # straight ahead, level
    ((1.0, 2.0, 1.0), 0.0, (2.0, math.pi / 2, math.pi / 2)),  # to the left
    ((1.0, -2.0, 1.0), 0.0, (2.0, math.pi / 2, -math.pi / 2)),  # to the right
    ((1.0, 0.0, 3.0), 0.0, (2.0, 0.0, 0.0)),  # straight above
    ((1.0, 2.0, 1.0), math.pi / 2, (2.0, math.pi / 2, 0.0)),  # ahead once turned left
    ((-1.0, 0.0, 1.0), 0.0, (2.0, math.pi / 2, math.pi)),  # behind
])
def test_goal_in_the_local_spherical_frame(goal, yaw, expected):
    r, theta, phi = goal_spherical((1.0, 0.0, 1.0), yaw, goal)
    assert (r, theta) == pytest.approx(expected[:2])
    assert abs(math.remainder(phi - expected[2], 2 * math.pi)) < 1e-9


def test_raw_state_layout():
    s = raw_state((0.0, 0.0, 1.0), 0.0, (0.3, -0.4, 0.1), -0.7, (0.0, 2.0, 1.0), np.arange(12) + 1.0)
    assert s.shape == (STATE_SIZE,)
    assert s[:6] == pytest.approx([2.0, math.pi / 2, math.pi / 2, 0.5, -0.7, 0.1])
    assert s[6:].tolist() == list(np.arange(12) + 1.0)


def test_eq2_channels():
    state = np.array([0.6, math.pi / 4, -math.pi / 2, 0.25, 1.0, -0.1] + [1.0] * 11 + [0.25])
    obs = normalize_state(state)
    assert obs.shape == (OBSERVATION_SIZE,) and obs.dtype == np.float32
    expected = [0.5, 0.25, 0.0, 0.5, 0.5, 0.5, 0.0, 0.0, 0.5] + [0.5] * 11 + [1.0]  # d = 0.25 < d_min: clipped
    assert obs.tolist() == pytest.approx(expected)


def test_channel_constants_cover_the_layout_once():
    names = ["R_CHANNEL", "THETA_CHANNEL", "PHI_CHANNELS", "V_XY_CHANNEL", "V_YAW_CHANNELS", "V_Z_CHANNELS",
             "DEPTH_CHANNELS"]
    owners = np.zeros(OBSERVATION_SIZE, dtype=int)
    for name in names:
        owners[getattr(observation, name)] += 1
    assert (owners == 1).all()
    assert observation_size(12) == OBSERVATION_SIZE and observation_size(1) == 10


def test_denormalize_inverts_eq2_inside_its_range():
    state = np.array([[2.0, 0.4, -1.2, 0.3, 1.5, -0.15] + list(np.linspace(0.6, 9.0, 12)),
                      [0.5, 2.9, 3.0, 0.0, -0.4, 0.05] + [10.0] * 12])
    back = denormalize(normalize_state(state))
    recovered = np.stack([back.r, back.theta, back.phi, back.v_xy, back.v_yaw, back.v_z], axis=-1)
    assert recovered == pytest.approx(state[:, :6], rel=1e-6, abs=1e-6)  # float32 channels
    assert back.depth == pytest.approx(state[:, 6:], rel=1e-6)
    # what eq. 2 clipped saturates at the bound
    near = denormalize(normalize_state(np.array([0.1, 1.0, 0.0, 0.9, 0.0, 0.0] + [0.2] * 12)))
    assert near.r == pytest.approx(0.3) and near.v_xy == pytest.approx(0.5) and near.depth == pytest.approx([0.5] * 12)


def test_denormalize_rejects_bad_observations():
    with pytest.raises(ValueError, match=r"9 \+ P .* got shape \(9,\)"):
        denormalize(np.ones(9))
    with pytest.raises(ValueError, match="obs must be finite"):
        denormalize(np.full(21, np.nan))


def test_close_goal_and_overshoot_are_clipped():
    state = np.array([0.1, 0.0, 0.0, 0.7, -2.5, 0.3] + [0.5] * 12)
    obs = normalize_state(state)
    assert obs[0] == 1.0 and obs[4] == 1.0 and obs[6] == 1.0 and obs[7] == 1.0


@settings(max_examples=50, deadline=None)
@given(arrays(np.float64, (5, 18), elements=st.floats(-10, 10)))
def test_normalized_state_stays_in_the_box(raw):
    raw[:, 0] = np.abs(raw[:, 0]) + 1e-3  # r > 0
    raw[:, 6:] = np.clip(np.abs(raw[:, 6:]), 0.5, 10.0)  # depths as the camera clips them
    obs = normalize_state(raw)
    assert obs.shape == (5, 21) and (obs >= 0).all() and (obs <= 1).all()
    assert np.allclose(obs[2], normalize_state(raw[2]))  # a batch is its rows
    # each bipolar pair has at most one active side
    for a, b in [(2, 3), (5, 6), (7, 8)]:
        assert (np.minimum(obs[:, a], obs[:, b]) == 0).all()


def test_bad_states_fail():
    with pytest.raises(ValueError, match="state must be finite"):
        normalize_state(np.array([1.0, 0, 0, 0, 0, np.nan] + [1.0] * 12))
    with pytest.raises(ValueError, match=r"6 \+ P"):
        normalize_state(np.ones(5))


def plain_normalize_state(state: np.ndarray) -> np.ndarray:
    """Eq. 2 as its first version computed it, quantity by quantity."""
    state = np.asarray(state, dtype=np.float64)
    r, theta, phi, v_xy, v_yaw, v_z = (state[..., i] for i in range(6))
    out = np.empty(state.shape[:-1] + (state.shape[-1] + 3,))

    def bipolar(x, scale, pair):
        pair[..., 0] = np.maximum(x, 0.0) / scale
        pair[..., 1] = np.maximum(-x, 0.0) / scale

    with np.errstate(divide="ignore"):
        out[..., 0] = observation.R_MIN / r
        out[..., 1] = theta / math.pi
        bipolar(phi, math.pi, out[..., 2:4])
        out[..., 4] = v_xy / observation.V_XY_MAX
        bipolar(v_yaw, observation.V_YAW_MAX, out[..., 5:7])
        bipolar(v_z, observation.V_Z_MAX, out[..., 7:9])
        out[..., 9:] = observation.D_MIN / state[..., 6:]
    return np.clip(out, 0.0, 1.0).astype(np.float32)


@settings(max_examples=200, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), batch=st.sampled_from([(), (1,), (7,), (2, 3)]), patches=st.sampled_from([1, 3, 12]))
def test_normalize_state_matches_its_plain_version_bit_for_bit(seed, batch, patches):
    rng = np.random.default_rng(seed)
    state = rng.normal(0.0, 2.0, batch + (6 + patches,)) * rng.choice([0.0, -0.0, 1e-3, 1.0, 30.0], batch + (6 + patches,))
    state[..., 0] = np.abs(state[..., 0])  # r and the depths are never negative
    state[..., 6:] = np.abs(state[..., 6:])
    assert normalize_state(state).tobytes() == plain_normalize_state(state).tobytes()
