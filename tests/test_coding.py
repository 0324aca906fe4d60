"""Spike coding (DESIGN §4): uniform encoder (eq. 3), bipolar split (eq. 2), BoxNormalizer, rate
decoder (eq. 6) and the action maps (eq. 7 and the generic Box map)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
import torch
from gymnasium.spaces import Box
from hypothesis import given, settings
from hypothesis import strategies as st

from spikerl import BoxActionMap, BoxNormalizer, PopulationNormalizer, bipolar, rate_decode, uniform_encode

F64 = torch.float64


# --------------------------------------------------------------------------------------------
# uniform_encode (eq. 3)
# --------------------------------------------------------------------------------------------


def test_encoder_mean_rate_matches_input():
    values = torch.tensor([[0.0, 0.01, 0.1, 0.25, 0.5, 0.75, 0.9, 0.99, 1.0]], dtype=F64)
    state = values.repeat(4, 1)  # 4 samples
    time_steps = 5000
    spikes = uniform_encode(state, time_steps, generator=torch.Generator().manual_seed(0))
    rate = spikes.mean(0)
    n = time_steps
    sigma = torch.sqrt(state * (1 - state) / n)
    assert bool(((rate - state).abs() <= 5 * sigma + 1e-12).all()), (rate - state)
    # the extremes are exact: 0 never fires, 1 always fires (M ∈ [0, 1))
    assert not bool(spikes[..., 0].any())
    assert bool(spikes[..., -1].all())


def test_encoder_pooled_rate_tight():
    """Pooled over many channels the rate is close even at short T."""
    state = torch.full((64, 50), 0.3)
    spikes = uniform_encode(state, 10, generator=torch.Generator().manual_seed(1))
    n = spikes.numel()
    assert abs(spikes.mean().item() - 0.3) <= 5 * math.sqrt(0.3 * 0.7 / n)


def test_encoder_draws_are_independent_over_time_and_channels():
    state = torch.full((1, 2), 0.5, dtype=F64)
    spikes = uniform_encode(state, 20000, generator=torch.Generator().manual_seed(2))[:, 0, :]
    a, b = spikes[:, 0], spikes[:, 1]
    # channels are not copies of each other, nor is step t+1 a copy of step t
    n = a.numel()
    assert abs((a * b).mean().item() - 0.25) <= 5 * math.sqrt(0.25 * 0.75 / n)
    assert abs((a[1:] * a[:-1]).mean().item() - 0.25) <= 5 * math.sqrt(0.25 * 0.75 / n)


def test_encoder_reproducible_under_fixed_generator():
    state = torch.rand(8, 13)
    a = uniform_encode(state, 7, generator=torch.Generator().manual_seed(42))
    b = uniform_encode(state, 7, generator=torch.Generator().manual_seed(42))
    c = uniform_encode(state, 7, generator=torch.Generator().manual_seed(43))
    assert torch.equal(a, b)
    assert not torch.equal(a, c)
    # a generator advances: two calls on one generator differ
    g = torch.Generator().manual_seed(42)
    first, second = uniform_encode(state, 7, generator=g), uniform_encode(state, 7, generator=g)
    assert torch.equal(first, a) and not torch.equal(first, second)


def test_encoder_batch_equals_samples_one_after_another():
    """As documented: draws are taken sample by sample from the generator."""
    state = torch.rand(5, 7, generator=torch.Generator().manual_seed(9))
    batch = uniform_encode(state, 6, generator=torch.Generator().manual_seed(4))
    g = torch.Generator().manual_seed(4)
    one_by_one = torch.cat([uniform_encode(state[i : i + 1], 6, generator=g) for i in range(5)], dim=1)
    assert torch.equal(batch, one_by_one)


def test_encoder_without_generator_uses_global_rng():
    state = torch.full((2, 30), 0.5)
    torch.manual_seed(5)
    a = uniform_encode(state, 6)
    torch.manual_seed(5)
    b = uniform_encode(state, 6)
    assert torch.equal(a, b)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
@pytest.mark.parametrize("time_steps, batch, channels", [(1, 1, 1), (5, 3, 21), (12, 8, 2)])
def test_encoder_dtype_shape_values(dtype, time_steps, batch, channels):
    state = torch.rand(batch, channels, dtype=dtype)
    spikes = uniform_encode(state, time_steps, generator=torch.Generator().manual_seed(0))
    assert spikes.shape == (time_steps, batch, channels)
    assert spikes.dtype == dtype
    assert bool(((spikes == 0) | (spikes == 1)).all())


@pytest.mark.parametrize("time_steps, error", [(0, ValueError), (-3, ValueError), (2.0, TypeError), (True, TypeError)])
def test_encoder_time_steps_validated(time_steps, error):
    with pytest.raises(error, match="time_steps"):
        uniform_encode(torch.rand(2, 3), time_steps)


@pytest.mark.parametrize(
    "state, error",
    [
        (torch.tensor([[0.5, 1.01]]), ValueError),
        (torch.tensor([[-0.01, 0.5]]), ValueError),
        (torch.tensor([[float("nan"), 0.5]]), ValueError),
        (torch.tensor([[float("inf"), 0.5]]), ValueError),
        (torch.rand(3), ValueError),  # [N], not [B, N]
        (torch.rand(2, 3, 4), ValueError),
        (torch.zeros(0, 3), ValueError),
        (torch.ones(2, 3, dtype=torch.int64), TypeError),
        (np.full((2, 3), 0.5), TypeError),
    ],
)
def test_encoder_state_validated(state, error):
    with pytest.raises(error, match="normalized_state"):
        uniform_encode(state, 4)


@pytest.mark.parametrize("generator, message", [
    (42, r"generator must be None, one torch.Generator or 2 of them \(one per row\), got int 42"),
    ("abc", r"generator must be None, one torch.Generator or 2 of them \(one per row\), got str 'abc'"),
    ("ab", r"got str 'ab'"),  # as long as the batch: still not generators
    ([torch.Generator(), 7], r"generator\[1\] must be a torch.Generator, got int 7"),
])
def test_encoder_refuses_a_generator_that_is_not_one_naming_it(generator, message):
    with pytest.raises(TypeError, match=message):
        uniform_encode(torch.full((2, 3), 0.5), 5, generator)


def test_encoder_refuses_time_steps_whose_spikes_would_not_fit_before_drawing(monkeypatch):
    import spikerl.coding as coding

    monkeypatch.setattr(coding, "draw", lambda *a: pytest.fail("the draws were allocated first"))
    with pytest.raises(ValueError, match=r"time_steps=1000000000000 would make the \[T, B, N\] spike train of shape "
                                         r"\[1000000000000, 2, 3\] \(torch.float64\) take 48.0 TB, more than the .* "
                                         r"of memory of cpu; time_steps must be smaller"):
        uniform_encode(torch.full((2, 3), 0.5, dtype=F64), 10**12)


# --------------------------------------------------------------------------------------------
# bipolar (eq. 2)
# --------------------------------------------------------------------------------------------


def test_bipolar_zero_gives_two_zero_channels():
    out = bipolar(torch.zeros(3, 2), 1.0)
    assert out.shape == (3, 4)
    assert bool((out == 0).all())


def test_bipolar_sign_split_and_order():
    x = torch.tensor([[0.5, -0.25, 1.0, -1.0]])
    out = bipolar(x, 1.0)
    # per element (positive, negative) side by side
    assert out.tolist() == [[0.5, 0.0, 0.0, 0.25, 1.0, 0.0, 0.0, 1.0]]


def test_bipolar_scale():
    x = torch.tensor([[0.5, -0.25]])
    assert bipolar(x, 0.5).tolist() == [[1.0, 0.0, 0.0, 0.5]]
    per_element = torch.tensor([2.0, 0.25])
    assert bipolar(x, per_element).tolist() == [[0.25, 0.0, 0.0, 1.0]]


def test_bipolar_shapes():
    assert bipolar(torch.rand(5), 1.0).shape == (10,)
    assert bipolar(torch.rand(2, 3, 4), 1.0).shape == (2, 3, 8)


@given(st.lists(st.floats(-10, 10), min_size=1, max_size=8), st.floats(10, 100))
@settings(max_examples=50, deadline=None)
def test_bipolar_reconstructs_and_bounded(values, scale):
    x = torch.tensor(values, dtype=F64)
    out = bipolar(x, scale)
    assert bool(((out >= 0) & (out <= 1)).all())
    pos, neg = out[0::2], out[1::2]
    assert bool(((pos == 0) | (neg == 0)).all())  # one channel at most is active
    torch.testing.assert_close((pos - neg) * scale, x)


@pytest.mark.parametrize("scale", [0.0, -1.0, float("nan"), float("inf")])
def test_bipolar_refuses_bad_scale(scale):
    """DESIGN §2 / issue item 5: bad input fails early, naming the argument (never a silent NaN)."""
    with pytest.raises(ValueError, match="scale"):
        bipolar(torch.tensor([[0.5, -0.25]]), scale)


def test_bipolar_refuses_non_finite_input():
    with pytest.raises(ValueError, match=r"\bx\b"):
        bipolar(torch.tensor([[float("nan"), 0.5]]), 1.0)


def test_bipolar_refuses_an_array_naming_x():
    with pytest.raises(TypeError, match=r"x must be a torch.Tensor of signed values \[\.\.\., N\], got ndarray"):
        bipolar(np.ones(3), 1.0)


# --------------------------------------------------------------------------------------------
# BoxNormalizer
# --------------------------------------------------------------------------------------------


def test_normalizer_symmetric_gives_two_channels():
    norm = BoxNormalizer([-2.0, -0.5], [2.0, 0.5])
    assert norm.num_channels == 4
    out = norm(torch.tensor([[1.0, -0.5], [-2.0, 0.0], [0.0, 0.25]]))
    assert out.tolist() == [[0.5, 0.0, 0.0, 1.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.5, 0.0]]


def test_normalizer_asymmetric_gives_one_channel():
    norm = BoxNormalizer([0.0, -1.0], [4.0, 3.0])
    assert norm.num_channels == 2
    out = norm(torch.tensor([[0.0, -1.0], [4.0, 3.0], [1.0, 0.0]]))
    assert out.tolist() == [[0.0, 0.0], [1.0, 1.0], [0.25, 0.25]]


def test_normalizer_mixed():
    norm = BoxNormalizer([-2.0, 0.0, -1.0, -3.0], [2.0, 5.0, 3.0, 3.0])
    # symmetric, asymmetric, asymmetric, symmetric → 2 + 1 + 1 + 2
    assert norm.num_channels == 6
    out = norm(np.array([[1.0, 2.5, 1.0, -1.5]]))
    assert out.tolist() == [[0.5, 0.0, 0.5, 0.5, 0.0, 0.5]]
    assert out.shape == (1, 6)
    assert out.dtype == torch.get_default_dtype()


@pytest.mark.parametrize(
    "low, high, obs, expected",
    [
        # dim 1 is [2, 5]: one channel (3.5 − 2)/3 = 0.5, however wide dim 0 is
        ([-1e13, 2.0], [1e13, 5.0], [0.0, 3.5], [0.0, 0.0, 0.5]),
        # dim 1 is [0, 1e-7]: one channel, 0.5e-7/1e-7 = 0.5
        ([-1e6, 0.0], [1e6, 1e-7], [0.0, 0.5e-7], [0.0, 0.0, 0.5]),
    ],
)
def test_normalizer_symmetry_judged_per_dimension(low, high, obs, expected):
    """Whether a dim is symmetric must not depend on the scale of the other dims."""
    norm = BoxNormalizer(low, high)
    assert norm.num_channels == 3
    torch.testing.assert_close(norm(torch.tensor([obs], dtype=F64)), torch.tensor([expected]))


def test_normalizer_from_gymnasium_box_any_shape():
    space = Box(
        low=np.array([[-1.0, 0.0], [-2.0, -1.0]], dtype=np.float32),
        high=np.array([[1.0, 1.0], [2.0, 1.0]], dtype=np.float32),
    )
    space.seed(0)
    norm = BoxNormalizer.from_space(space)
    assert norm.num_channels == 2 + 1 + 2 + 2
    obs = np.stack([space.sample() for _ in range(5)])  # [B, 2, 2], flattened per sample
    out = norm(obs)
    assert out.shape == (5, 7)
    assert bool(((out >= 0) & (out <= 1)).all())
    torch.testing.assert_close(norm(obs[:1]), out[:1])
    # for a flat Box, a single unbatched observation is one sample
    flat = BoxNormalizer.from_space(Box(low=-np.ones(3, dtype=np.float32), high=np.ones(3, dtype=np.float32)))
    assert flat(np.array([0.5, -0.5, 0.0])).tolist() == [[0.5, 0.0, 0.0, 0.5, 0.0, 0.0]]


@settings(max_examples=60, deadline=None)
@given(dims=st.lists(st.tuples(st.booleans(), st.floats(0.01, 100.0), st.floats(-50.0, 50.0)), min_size=1, max_size=6),
       fractions=st.lists(st.floats(0.0, 1.0), min_size=6, max_size=6))
def test_normalizer_observations_invert_the_coding_of_any_box(dims, fractions):
    """Any mix of bipolar and one-channel dims: the coded states read back as the observations."""
    low = [-span if symmetric else offset for symmetric, span, offset in dims]
    high = [span if symmetric else offset + span for symmetric, span, offset in dims]
    norm = BoxNormalizer(low, high)
    obs = torch.tensor([[lo + f * (hi - lo) for lo, hi, f in zip(low, high, fractions)]], dtype=F64)
    back = norm.observations(norm(obs))
    assert back.dtype == F64 and back.shape == obs.shape
    # the coding's float32 channels carry ~7 digits of each dim's span
    torch.testing.assert_close(back, obs, rtol=0, atol=1e-6 * max(hi - lo for lo, hi in zip(low, high)))


@settings(max_examples=60, deadline=None)
@given(dims=st.lists(st.tuples(st.booleans(), st.floats(0.01, 100.0), st.floats(-50.0, 50.0)), min_size=1, max_size=8),
       fractions=st.lists(st.lists(st.floats(0.0, 1.0), min_size=8, max_size=8), min_size=1, max_size=5))
def test_normalizer_codes_each_dim_by_itself_bit_for_bit(dims, fractions):
    """Any mix of dims, any batch: the coding is, bit for bit, each dim coded alone in order (a
    bipolar pair by eq. 2, a one-channel dim by its span), as the batch's rows coded one by one."""
    low = [-span if symmetric else offset for symmetric, span, offset in dims]
    high = [span if symmetric else offset + span for symmetric, span, offset in dims]
    norm = BoxNormalizer(low, high)
    obs = torch.tensor([[lo + f * (hi - lo) for lo, hi, f in zip(low, high, row)] for row in fractions], dtype=F64)
    expected = torch.cat([bipolar(obs[:, i:i + 1], torch.tensor(hi, dtype=F64)) if symmetric
                          else (obs[:, i:i + 1] - lo) / torch.tensor(hi - lo, dtype=F64)
                          for i, ((symmetric, _, _), lo, hi) in enumerate(zip(dims, low, high))], dim=1).float()
    coded = norm(obs)
    assert coded.shape == (len(fractions), norm.num_channels)
    assert torch.equal(coded.view(torch.int32), expected.view(torch.int32))
    assert all(torch.equal(norm(obs[k:k + 1]), coded[k:k + 1]) for k in range(len(fractions)))


def test_normalizer_observations_refuse_states_of_another_width_or_not_finite():
    norm = BoxNormalizer([-1.0, 0.0], [1.0, 2.0])
    assert norm.observations(torch.tensor([[0.0, 0.5, 0.25]])).tolist() == [[-0.5, 0.5]]
    with pytest.raises(ValueError, match=r"states must be \[B, 3\] \(this normalizer's channels\), got \(1, 2\)"):
        norm.observations(torch.zeros(1, 2))
    with pytest.raises(ValueError, match="states"):
        norm.observations(torch.tensor([[0.0, float("nan"), 0.0]]))


@pytest.mark.parametrize("low, high", [([-np.inf, 0.0], [1.0, 1.0]), ([0.0, 0.0], [1.0, np.inf]), ([-np.inf], [np.inf])])
def test_normalizer_refuses_unbounded(low, high):
    with pytest.raises(ValueError, match="bounded"):
        BoxNormalizer(low, high)
    with pytest.raises(ValueError, match="bounded"):
        BoxNormalizer.from_space(Box(low=np.array(low), high=np.array(high), dtype=np.float64))


def test_normalizer_refuses_bad_bounds_and_option():
    with pytest.raises(ValueError, match="high must exceed low"):
        BoxNormalizer([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="same shape"):
        BoxNormalizer([0.0, 0.0], [1.0])
    with pytest.raises(ValueError, match="out_of_bounds"):
        BoxNormalizer([0.0], [1.0], out_of_bounds="wrap")


def test_normalizer_out_of_bounds_raises_by_default():
    norm = BoxNormalizer([-1.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="outside") as info:
        norm(torch.tensor([[0.0, 1.0], [1.5, 1.0]]))
    assert "[0]" in str(info.value) and "clip" in str(info.value)
    with pytest.raises(ValueError, match="outside"):
        norm(torch.tensor([[0.0, -1e-9]]))


def test_normalizer_clips_when_asked():
    norm = BoxNormalizer([-1.0, 0.0], [1.0, 2.0], out_of_bounds="clip")
    out = norm(torch.tensor([[1.5, -3.0], [-7.0, 9.0]]))
    assert out.tolist() == [[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]


@pytest.mark.parametrize("out_of_bounds", ["raise", "clip"])
@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_normalizer_refuses_non_finite(out_of_bounds, bad):
    norm = BoxNormalizer([-1.0, 0.0], [1.0, 2.0], out_of_bounds=out_of_bounds)
    with pytest.raises(ValueError, match="observation"):
        norm(torch.tensor([[0.0, bad]]))


def test_normalizer_refuses_wrong_size():
    norm = BoxNormalizer([-1.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match="observation must have 2 values"):
        norm(torch.zeros(4, 3))


@st.composite
def boxes_and_observations(draw):
    n = draw(st.integers(1, 6))
    low, high = [], []
    for _ in range(n):
        if draw(st.booleans()):
            h = draw(st.floats(1e-3, 1e3))
            low.append(-h)
            high.append(h)
        else:
            lo = draw(st.floats(-1e3, 1e3))
            low.append(lo)
            high.append(lo + draw(st.floats(1e-3, 1e3)))
    batch = draw(st.integers(1, 4))
    obs = draw(st.lists(st.lists(st.floats(-3e3, 3e3), min_size=n, max_size=n), min_size=batch, max_size=batch))
    return low, high, obs


@given(boxes_and_observations())
@settings(max_examples=100, deadline=None)
def test_normalizer_output_always_in_unit_interval(case):
    low, high, obs = case
    norm = BoxNormalizer(low, high, out_of_bounds="clip")
    out = norm(torch.tensor(obs, dtype=F64))
    assert out.shape == (len(obs), norm.num_channels)
    assert bool(torch.isfinite(out).all())
    assert bool(((out >= 0) & (out <= 1)).all())
    inside = [[min(max(v, lo), hi) for v, lo, hi in zip(row, low, high)] for row in obs]
    strict = BoxNormalizer(low, high)
    torch.testing.assert_close(strict(torch.tensor(inside, dtype=F64)), out)


# --------------------------------------------------------------------------------------------
# rate_decode (eq. 6)
# --------------------------------------------------------------------------------------------


def test_rate_decode_value_and_range():
    spikes = torch.zeros(4, 2, 3)
    spikes[:, 0, 0] = 1.0
    spikes[:2, 0, 1] = 1.0
    spikes[3, 1, 2] = 1.0
    rates = rate_decode(spikes)
    assert rates.shape == (2, 3)
    assert rates.tolist() == [[1.0, 0.5, 0.0], [0.0, 0.0, 0.25]]
    random = (torch.rand(7, 5, 9, generator=torch.Generator().manual_seed(0)) < 0.4).float()
    rates = rate_decode(random)
    assert bool(((rates >= 0) & (rates <= 1)).all())
    torch.testing.assert_close(rates * 7, random.sum(0))


def test_rate_decode_gradient_is_one_over_t():
    spikes = torch.zeros(5, 1, 2, requires_grad=True)
    rate_decode(spikes).sum().backward()
    assert bool((spikes.grad == 0.2).all())


@pytest.mark.parametrize(
    "spikes, error",
    [(torch.zeros(4, 3), ValueError), (torch.zeros(0, 2, 3), ValueError), (torch.zeros(2, 2, 3, dtype=torch.bool), TypeError)],
)
def test_rate_decode_validates(spikes, error):
    with pytest.raises(error, match="spikes"):
        rate_decode(spikes)


def test_rate_decode_refuses_non_spikes():
    """Issue item 5: spike values must be in {0, 1}; otherwise the 'rate' leaves [0, 1]."""
    with pytest.raises(ValueError, match="spikes"):
        rate_decode(torch.full((3, 1, 2), 2.0))


# --------------------------------------------------------------------------------------------
# BoxActionMap
# --------------------------------------------------------------------------------------------


LOW, HIGH = [-1.0, 0.0, 2.0], [1.0, 10.0, 4.0]


def test_box_action_map_corners_multi_dim():
    amap = BoxActionMap(LOW, HIGH)
    assert amap.channels == 6
    ones_zeros = torch.tensor([[1, 0, 1, 0, 1, 0]], dtype=F64)
    zeros_ones = torch.tensor([[0, 1, 0, 1, 0, 1]], dtype=F64)
    halves = torch.full((1, 6), 0.5, dtype=F64)
    np.testing.assert_allclose(amap(ones_zeros)[0].numpy(), HIGH, atol=1e-6)
    np.testing.assert_allclose(amap(zeros_ones)[0].numpy(), LOW, atol=1e-6)
    centre = [(lo + hi) / 2 for lo, hi in zip(LOW, HIGH)]
    np.testing.assert_allclose(amap(halves)[0].numpy(), centre, atol=1e-6)
    np.testing.assert_allclose(amap(torch.zeros(1, 6, dtype=F64))[0].numpy(), centre, atol=1e-6)
    np.testing.assert_allclose(amap(torch.ones(1, 6, dtype=F64))[0].numpy(), centre, atol=1e-6)
    mixed = torch.tensor([[1, 0, 0, 1, 0.25, 0.25]], dtype=F64)
    np.testing.assert_allclose(amap(mixed)[0].numpy(), [1.0, 0.0, 3.0], atol=1e-6)


def test_box_action_map_from_space_batch_dtype():
    space = Box(low=np.array(LOW, dtype=np.float32), high=np.array(HIGH, dtype=np.float32))
    amap = BoxActionMap.from_space(space)
    rates = torch.rand(50, 6, generator=torch.Generator().manual_seed(0))
    actions = amap(rates)
    assert actions.shape == (50, 3) and actions.dtype == torch.float32
    for a in actions.numpy():
        assert space.contains(np.clip(a, space.low, space.high)) and np.allclose(a, np.clip(a, space.low, space.high), atol=1e-6)


def test_box_action_map_validates():
    with pytest.raises(ValueError, match="bounded"):
        BoxActionMap([-np.inf], [1.0])
    with pytest.raises(ValueError, match="high must exceed low"):
        BoxActionMap([0.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match="same shape"):
        BoxActionMap([0.0, 0.0], [1.0])
    amap = BoxActionMap(LOW, HIGH)
    with pytest.raises(ValueError, match="rates"):
        amap(torch.zeros(1, 3))
    with pytest.raises(ValueError, match="rates"):
        amap(torch.full((1, 6), 1.5))


# --------------------------------------------------------------------------- population coding
def test_population_normalizer_peaks_at_the_nearest_centre():
    from spikerl.coding import PopulationNormalizer

    pop = PopulationNormalizer([-1.0, 0.0], [1.0, 4.0], size=5)
    assert pop.num_channels == 10
    rates = pop(np.array([[0.5, 4.0]]))
    assert rates.shape == (1, 10)
    assert int(rates[0, :5].argmax()) == 3 and rates[0, 3].item() == pytest.approx(1.0)  # centres -1, -.5, 0, .5, 1
    assert int(rates[0, 5:].argmax()) == 4 and rates[0, 9].item() == pytest.approx(1.0)
    # neighbours one spacing away read exp(-1/(2·0.5²)) = exp(-2)
    assert rates[0, 2].item() == pytest.approx(np.exp(-2.0)) and rates[0, 4].item() == pytest.approx(np.exp(-2.0))


@given(st.lists(st.floats(-3.0, 3.0), min_size=3, max_size=3))
@settings(max_examples=50, deadline=None)
def test_population_normalizer_output_in_unit_interval(values):
    from spikerl.coding import PopulationNormalizer

    pop = PopulationNormalizer([-3.0] * 3, [3.0] * 3, size=7)
    rates = pop(np.array([values]))
    assert bool(((rates >= 0) & (rates <= 1)).all())


@given(st.lists(st.floats(0.0, 1.0), min_size=4, max_size=4))
@settings(max_examples=50, deadline=None)
def test_population_rates_are_never_subnormal_and_otherwise_exact(values):
    # subnormal rates make every matmul that reads them (the critic's) run many times slower
    from spikerl.coding import PopulationNormalizer

    pop = PopulationNormalizer([0.0] * 4, [1.0] * 4, size=10)
    rates = pop(np.array([values]))
    tiny = torch.finfo(rates.dtype).tiny
    assert not bool(((rates > 0) & (rates < tiny)).any())
    z = (torch.tensor(values, dtype=torch.float64)[:, None] - pop.centres) / pop.sigma
    exact = torch.exp(-0.5 * z * z).flatten().to(rates.dtype)
    assert torch.allclose(rates[0], exact, rtol=0, atol=tiny)


def test_population_normalizer_flushes_the_far_fields_subnormal_rates_to_zero():
    from spikerl.coding import PopulationNormalizer

    pop = PopulationNormalizer([0.0], [1.0], size=10)  # spacing 1/9, sigma 1/18
    far = 13.5 / 18  # z = 13.5 from the first centre: exp(-91.1) is subnormal in float32
    assert 0 < np.float32(np.exp(-0.5 * 13.5 ** 2)) < np.finfo(np.float32).tiny
    assert pop(np.array([[far]]))[0, 0].item() == 0.0


def test_population_normalizer_refuses_bad_input():
    from spikerl.coding import PopulationNormalizer

    with pytest.raises(ValueError, match="size"):
        PopulationNormalizer([0.0], [1.0], size=1)
    with pytest.raises(ValueError, match="bounded"):
        PopulationNormalizer([-np.inf], [1.0])
    with pytest.raises(ValueError, match="outside its Box"):
        PopulationNormalizer([0.0], [1.0])(np.array([[2.0]]))
    with pytest.raises(ValueError, match="finite"):
        PopulationNormalizer([0.0], [1.0])(np.array([[np.nan]]))


def test_box_action_map_population_averages_each_group():
    m = BoxActionMap([-2.0, 0.0], [2.0, 1.0], population=2)
    assert m.channels == 8
    rates = torch.tensor([[1.0, 0.0, 0.0, 0.0, 0.5, 0.5, 0.5, 0.5],   # dim 0: r+ mean .5, r- 0 → +1; dim 1: centre
                          [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0]])  # dim 0: high; dim 1: low
    np.testing.assert_allclose(m(rates).numpy(), [[1.0, 0.5], [2.0, 0.0]], atol=1e-6)
    with pytest.raises(ValueError, match="population"):
        BoxActionMap([-1.0], [1.0], population=0)


@settings(max_examples=50, deadline=None)
@given(st.lists(st.floats(0, 1), min_size=3, max_size=3), st.integers(1, 3))
def test_box_action_map_without_pairs_reads_one_rate_as_the_pair_r_and_one_minus_r(rates, population):
    single = BoxActionMap(LOW, HIGH, population, pairs=False)
    paired = BoxActionMap(LOW, HIGH, population)
    assert single.channels == 3 * population
    one = torch.tensor(rates, dtype=F64).repeat_interleave(population)[None]
    both = torch.stack((one.view(3, population), 1 - one.view(3, population)), 1).reshape(1, -1)
    np.testing.assert_allclose(single(one).numpy(), paired(both).numpy(), atol=1e-9)
    np.testing.assert_allclose(single(torch.zeros(1, 3 * population, dtype=F64))[0].numpy(), LOW, atol=1e-9)
    np.testing.assert_allclose(single(torch.ones(1, 3 * population, dtype=F64))[0].numpy(), HIGH, atol=1e-9)


def test_box_action_map_without_pairs_round_trips_as_data_and_refuses_a_non_bool():
    from spikerl.coding import coding_from_spec, coding_spec

    rebuilt = coding_from_spec(coding_spec(BoxActionMap(LOW, HIGH, pairs=False)))
    assert (rebuilt.pairs, rebuilt.channels) == (False, 3)
    assert coding_from_spec({"kind": "box_action", "low": LOW, "high": HIGH, "population": 1}).pairs  # older records
    with pytest.raises(ValueError, match="pairs must be a bool, got 'no'"):
        BoxActionMap(LOW, HIGH, pairs="no")


def test_encoder_with_one_generator_per_row_makes_rows_independent():
    state = torch.full((3, 5), 0.5)
    rows = [torch.Generator().manual_seed(k) for k in range(3)]
    batched = uniform_encode(state, 4, rows)
    alone = uniform_encode(state[1:2], 4, [torch.Generator().manual_seed(1)])
    assert torch.equal(batched[:, 1:2], alone)
    with pytest.raises(ValueError, match="one per row"):
        uniform_encode(state, 4, rows[:2])


def test_a_normalizer_needs_a_dimension_and_a_span_that_does_not_overflow():
    with pytest.raises(ValueError, match="must bound at least one dimension, got empty bounds"):
        BoxNormalizer([], [])
    # (x - low) / inf would map every observation to 0, silently
    with pytest.raises(ValueError, match=r"span high - low must be a finite float64; in dims \[1\] it overflows"):
        BoxNormalizer([0.0, -1e308], [1.0, 1.5e308])
    wide = BoxNormalizer([-1e308], [1e308])  # symmetric: two bipolar channels, no span needed
    assert wide(np.array([[1e308]])).tolist() == [[1.0, 0.0]]


@pytest.mark.parametrize("cls", [BoxNormalizer, PopulationNormalizer])
@pytest.mark.parametrize("low, high, message", [
    (np.array(["a", "b"]), np.array([1.0, 1.0]), r"low must be real numbers \(a Box's lower bounds\), got a ndarray of dtype <U1"),
    (np.zeros(2), "ab", r"high must be real numbers \(a Box's upper bounds\), got a str of dtype <U2"),
    ([[0.0], [0.0, 1.0]], [1.0, 1.0], r"low must be real numbers .*as an array or lists of equal length"),
    (np.array([]), np.array([]), "low and high must bound at least one dimension, got empty bounds"),
])
def test_normalizers_refuse_string_ragged_or_empty_bounds_by_name(cls, low, high, message):
    with pytest.raises(ValueError, match=message):
        cls(low, high)


def test_codings_round_trip_through_their_json_spec():
    from spikerl.coding import coding_from_spec, coding_spec

    codings = [BoxNormalizer([-1.0, 0.0], [1.0, 2.0], "clip"), PopulationNormalizer([-2.0], [3.0], 4, 0.7),
               BoxActionMap([-2.0, 0.0], [2.0, 1.0], 3)]
    for coding in codings:
        spec = json.loads(json.dumps(coding_spec(coding)))
        rebuilt = coding_from_spec(spec)
        assert type(rebuilt) is type(coding) and coding_spec(rebuilt) == spec
    with pytest.raises(TypeError, match="cannot be saved as data: give it a spec"):
        coding_spec(lambda obs: obs)
    with pytest.raises(ValueError, match="coding kind must be one of .*got 'nope'"):
        coding_from_spec({"kind": "nope"})
    with pytest.raises(ValueError, match="coding 'box' does not take"):
        coding_from_spec({"kind": "box", "low": [0.0], "high": [1.0], "colour": "red"})


# --------------------------------------------------------------------------------------------
# RunningNormalizer (VecNormalize's running mean and std)
# --------------------------------------------------------------------------------------------

finite_rows = st.lists(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3), min_size=1, max_size=12)


@settings(max_examples=60, deadline=None)
@given(st.lists(finite_rows, min_size=1, max_size=5))
def test_running_statistics_equal_those_of_all_observations_at_once(batches):
    from spikerl import RunningNormalizer

    normalizer = RunningNormalizer(3)
    for batch in batches:
        normalizer.update(np.array(batch))
    everything = np.concatenate([np.array(b) for b in batches])
    assert normalizer.count == len(everything)
    np.testing.assert_allclose(normalizer.mean.numpy(), everything.mean(0), rtol=1e-9, atol=1e-6)
    np.testing.assert_allclose(normalizer.var.numpy(), everything.var(0), rtol=1e-7, atol=1e-3)


def test_running_normalizer_codes_z_scores_as_bipolar_channels_and_clips_them():
    from spikerl import RunningNormalizer

    normalizer = RunningNormalizer(2, clip=4.0, epsilon=1e-12)
    normalizer.update(np.array([[10.0, -3.0], [30.0, -3.0]]))  # mean (20, -3), std (10, 0)
    coded = normalizer(np.array([[40.0, -3.0], [-1e9, -3.0]]))
    # z = (2, 0) → (2/4, 0, 0, 0); z = -2e8 clips to -4 → (0, 1, 0, 0); a constant dim codes 0
    torch.testing.assert_close(coded, torch.tensor([[0.5, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]]))
    assert normalizer.num_channels == 4
    assert RunningNormalizer(2, population=5).num_channels == 10


def test_running_normalizer_round_trips_its_statistics_through_json():
    from spikerl.coding import RunningNormalizer, coding_from_spec, coding_spec

    normalizer = RunningNormalizer(3, clip=3.0, population=4)
    normalizer.update(np.random.default_rng(0).normal(5.0, 2.0, (50, 3)))
    copy = coding_from_spec(json.loads(json.dumps(coding_spec(normalizer))))
    assert copy.count == normalizer.count and torch.equal(copy.mean, normalizer.mean) and torch.equal(copy.var, normalizer.var)
    obs = np.random.default_rng(1).normal(5.0, 2.0, (7, 3))
    assert torch.equal(copy(obs), normalizer(obs))


@pytest.mark.parametrize("statistics, message", [
    ({"mean": [0.0], "var": [1.0]}, "dict of mean, var and count"),
    ({"mean": [0.0, 1.0], "var": [1.0], "count": 3}, "mean must be 1 finite numbers"),
    ({"mean": [0.0], "var": [-1.0], "count": 3}, "var must be >= 0"),
    ({"mean": [float("nan")], "var": [1.0], "count": 3}, "mean must be 1 finite"),
    ({"mean": [0.0], "var": [1.0], "count": -1}, "count must be a number >= 0"),
])
def test_running_normalizer_refuses_bad_statistics_by_name(statistics, message):
    from spikerl import RunningNormalizer

    with pytest.raises(ValueError, match=message):
        RunningNormalizer(1, statistics=statistics)


def test_running_normalizer_refuses_bad_arguments_and_observations():
    from spikerl import RunningNormalizer

    with pytest.raises(ValueError, match="clip must be finite and > 0"):
        RunningNormalizer(2, clip=0.0)
    with pytest.raises(ValueError, match="population must be 0"):
        RunningNormalizer(2, population=1)
    with pytest.raises(ValueError, match="2 values per sample, got 3"):
        RunningNormalizer(2).update(np.zeros((1, 3)))
    with pytest.raises(ValueError, match="observation must be finite"):
        RunningNormalizer(2)(np.array([[0.0, np.inf]]))


def test_an_observation_outside_the_box_is_reported_with_its_values_and_the_bounds():
    normalizer = BoxNormalizer([-1.0, 0.0], [1.0, 2.0])
    with pytest.raises(ValueError, match=r"sample 1 has \[3.5\] in dims \[1\], where the Box allows low \[0.0\] to high "
                                         r"\[2.0\] \(1 of 2 samples outside\); set out_of_bounds='clip'"):
        normalizer(np.array([[0.0, 1.0], [0.5, 3.5]]))


# --------------------------------------------------------------------------------------------
# regular_encode (deterministic integrate-and-fire spikes)
# --------------------------------------------------------------------------------------------


@settings(max_examples=80, deadline=None)
@given(st.lists(st.floats(0.0, 1.0), min_size=1, max_size=8), st.integers(1, 12))
def test_regular_encoder_fires_round_half_up_of_t_times_s_spikes_evenly(values, time_steps):
    from spikerl.coding import regular_encode

    state = torch.tensor([values], dtype=F64)
    spikes = regular_encode(state, time_steps)
    assert spikes.shape == (time_steps, 1, len(values)) and set(spikes.unique().tolist()) <= {0.0, 1.0}
    for t in range(1, time_steps + 1):  # by every step t it has fired floor(1/2 + t·s) times: evenly spaced
        np.testing.assert_array_equal(spikes[:t].sum(0)[0].numpy(), np.floor(0.5 + t * np.array(values)))
    # the same state gives the same spikes whatever generator is passed
    assert torch.equal(regular_encode(state, time_steps, torch.Generator().manual_seed(5)), spikes)


def test_regular_encoder_refuses_what_the_bernoulli_encoder_refuses():
    from spikerl.coding import regular_encode

    with pytest.raises(ValueError, match="normalized_state"):
        regular_encode(torch.tensor([[1.5]]), 5)
    with pytest.raises(ValueError, match="time_steps"):
        regular_encode(torch.tensor([[0.5]]), 0)
