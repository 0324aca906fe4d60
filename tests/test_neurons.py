"""TS-LIF neuron (eq. 5), its surrogate gradients (eq. 28 and friends) and its parameter record.

The hand-computed cases use values that are exact in binary (multiples of 2⁻ᵏ), so the expected
C, U and spikes can be compared with ``==`` and a voltage that lands exactly on the threshold is
really on it.
"""

from __future__ import annotations

import dataclasses
import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spikerl import SpikingMLP
from spikerl.backends import bptt_layer, get
from spikerl.neurons import (
    SURROGATES,
    TSLIF,
    ExponentialPDF,
    FastSigmoid,
    Rectangular,
    Surrogate,
    TSLIFState,
    as_surrogate,
    fire,
    tslif_step,
)

F64 = torch.float64


def run_neuron(inputs, neuron):
    """Feed a 1-neuron input-current sequence through ``tslif_step``; return lists C, U, O."""
    state = None
    cs, us, os_ = [], [], []
    for value in inputs:
        spikes, state = tslif_step(torch.tensor([[value]], dtype=F64), state, neuron)
        assert torch.equal(spikes, state.spikes)
        cs.append(state.current.item())
        us.append(state.voltage.item())
        os_.append(spikes.item())
    return cs, us, os_


# --------------------------------------------------------------------------------------------
# Hand-computed tiny cases
# --------------------------------------------------------------------------------------------


def test_hand_computed_defaults_decay_crossing_reset():
    """Table I defaults δc = 0.5, δv = 0.75, u_th = 0.5; input 0.25, 0.25, 0, 0.25, 0."""
    neuron = TSLIF()
    assert (neuron.decay_current, neuron.decay_voltage, neuron.threshold) == (0.5, 0.75, 0.5)
    cs, us, os_ = run_neuron([0.25, 0.25, 0.0, 0.25, 0.0], neuron)
    # t=1: C = 0.25, U = 0.25                          → no spike
    # t=2: C = 0.125 + 0.25 = 0.375, U = 0.1875 + 0.375 = 0.5625 > 0.5 → spike
    # t=3: C = 0.1875, U = 0.75·0.5625·(1 − 1) + 0.1875 = 0.1875      → reset, no spike
    # t=4: C = 0.09375 + 0.25 = 0.34375, U = 0.140625 + 0.34375 = 0.484375 → no spike
    # t=5: C = 0.171875, U = 0.36328125 + 0.171875 = 0.53515625 → spike
    assert cs == [0.25, 0.375, 0.1875, 0.34375, 0.171875]
    assert us == [0.25, 0.5625, 0.1875, 0.484375, 0.53515625]
    assert os_ == [0.0, 1.0, 0.0, 0.0, 1.0]


def test_hand_computed_no_spike_at_exactly_threshold():
    """δc = δv = 0.5, u_th = 0.5; input 0.5, 0, 0.5, 0, 0: U hits 0.5 exactly twice, then crosses."""
    neuron = TSLIF(decay_current=0.5, decay_voltage=0.5, threshold=0.5)
    cs, us, os_ = run_neuron([0.5, 0.0, 0.5, 0.0, 0.0], neuron)
    # t=1: C = 0.5, U = 0.5 == u_th                    → H(0) = 0, no spike
    # t=2: C = 0.25, U = 0.25 + 0.25 = 0.5 == u_th      → no spike
    # t=3: C = 0.125 + 0.5 = 0.625, U = 0.25 + 0.625 = 0.875 → spike
    # t=4: C = 0.3125, U = 0.5·0.875·0 + 0.3125 = 0.3125 → reset, no spike
    # t=5: C = 0.15625, U = 0.15625 + 0.15625 = 0.3125  → decay, no spike
    assert cs == [0.5, 0.25, 0.625, 0.3125, 0.15625]
    assert us == [0.5, 0.5, 0.875, 0.3125, 0.3125]
    assert os_ == [0.0, 0.0, 1.0, 0.0, 0.0]


def test_reset_clears_voltage_memory_but_not_current():
    """A strong input fires on consecutive steps: the reset removes δv·U, not C."""
    neuron = TSLIF(decay_current=0.5, decay_voltage=0.75, threshold=0.5)
    cs, us, os_ = run_neuron([1.0, 1.0, 0.0], neuron)
    # t=1: C = 1, U = 1 → spike; t=2: C = 1.5, U = 0 + 1.5 → spike; t=3: C = 0.75, U = 0.75 → spike
    assert cs == [1.0, 1.5, 0.75]
    assert us == [1.0, 1.5, 0.75]
    assert os_ == [1.0, 1.0, 1.0]


def test_just_above_threshold_spikes():
    neuron = TSLIF(threshold=0.5)
    above = math.nextafter(0.5, 1.0)
    _, _, os_ = run_neuron([above], neuron)
    assert os_ == [1.0]
    _, _, os_ = run_neuron([0.5], neuron)
    assert os_ == [0.0]


@pytest.mark.parametrize("backend", ["bptt", "stbp", "slayer"])
def test_hand_computed_case_through_every_backend(backend):
    """Same exact-threshold sequence as above, through a 1→1 layer with w = 0.5, b = 0."""
    neuron = TSLIF(decay_current=0.5, decay_voltage=0.5, threshold=0.5)
    spikes_in = torch.tensor([1.0, 0.0, 1.0, 0.0, 0.0], dtype=F64).view(5, 1, 1)
    weight = torch.tensor([[0.5]], dtype=F64)
    bias = torch.zeros(1, dtype=F64)
    out = get(backend)(spikes_in, weight, bias, neuron)
    assert out.view(-1).tolist() == [0.0, 0.0, 1.0, 0.0, 0.0]


def test_first_step_state_none_equals_zero_state():
    neuron = TSLIF(decay_current=0.3, decay_voltage=0.6, threshold=0.2)
    current = torch.tensor([[0.1, 0.7, -0.4]], dtype=F64)
    zero = TSLIFState(torch.zeros_like(current), torch.zeros_like(current), torch.zeros_like(current))
    spikes_a, state_a = tslif_step(current, None, neuron)
    spikes_b, state_b = tslif_step(current, zero, neuron)
    assert torch.equal(spikes_a, spikes_b)
    assert torch.equal(state_a.current, state_b.current)
    assert torch.equal(state_a.voltage, state_b.voltage)
    assert spikes_a.tolist() == [[0.0, 1.0, 0.0]]
    assert spikes_a.dtype == F64


def test_zero_current_decay_gives_one_state_lif():
    """δc = 0: C = I every step and U follows the ordinary LIF U = δv·U·(1 − O) + I."""
    g = torch.Generator().manual_seed(3)
    dv, th = 0.8, 0.6
    neuron = TSLIF(decay_current=0.0, decay_voltage=dv, threshold=th)
    inputs = torch.rand((40, 4, 7), generator=g, dtype=F64) * 0.5 - 0.05
    state = None
    u = torch.zeros(4, 7, dtype=F64)
    o = torch.zeros(4, 7, dtype=F64)
    fired = 0
    for t in range(inputs.shape[0]):
        spikes, state = tslif_step(inputs[t], state, neuron)
        u = dv * u * (1 - o) + inputs[t]
        o = (u > th).to(F64)
        assert torch.equal(state.current, inputs[t])
        torch.testing.assert_close(state.voltage, u, rtol=1e-15, atol=1e-15)
        assert torch.equal(spikes, o)
        fired += int(o.sum())
    assert fired > 0  # the comparison covered the reset


# --------------------------------------------------------------------------------------------
# The reset gate (1 − Oᵗ⁻¹) is not detached
# --------------------------------------------------------------------------------------------


def detached_reset_step(input_current, state, neuron):
    """eq. 5 with the reset gate detached: the variant the library must NOT be."""
    if state is None:
        current = input_current
        voltage = current
    else:
        current = neuron.decay_current * state.current + input_current
        voltage = neuron.decay_voltage * state.voltage * (1 - state.spikes.detach()) + current
    spikes = fire(voltage, neuron.threshold, neuron.surrogate_fn)
    return spikes, TSLIFState(current, voltage, spikes)


def grad_of_u2(step):
    """d U² / d I¹ for δc = 0, δv = 0.5, u_th = 0.5, rectangular m = 1; I = (0.75, 0)."""
    neuron = TSLIF(decay_current=0.0, decay_voltage=0.5, threshold=0.5)
    i1 = torch.tensor([[0.75]], dtype=F64, requires_grad=True)
    s1, state = step(i1, None, neuron)
    assert s1.item() == 1.0  # U¹ = 0.75 fires, and |U¹ − u_th| = 0.25 < m/2: ḣ = 1
    _, state = step(torch.zeros(1, 1, dtype=F64), state, neuron)
    (grad,) = torch.autograd.grad(state.voltage.sum(), i1)
    return grad.item()


def test_reset_gate_gradient_flows():
    # U² = δv·U¹·(1 − O¹) + I²;  dU²/dI¹ = δv·(1 − O¹) + δv·U¹·(−ḣ) = 0.5·0 − 0.5·0.75·1 = −0.375
    assert grad_of_u2(tslif_step) == -0.375
    # the detached variant has only δv·(1 − O¹) = 0 on this path
    assert grad_of_u2(detached_reset_step) == 0.0


def test_reset_gate_gradient_differs_from_detached_on_random_sequence():
    g = torch.Generator().manual_seed(0)
    neuron = TSLIF(decay_current=0.4, decay_voltage=0.7, threshold=0.4)
    base = torch.rand((12, 3, 5), generator=g, dtype=F64) * 0.6
    upstream = torch.randn((12, 3, 5), generator=g, dtype=F64)

    def grad(step):
        x = base.clone().requires_grad_(True)
        state, outs = None, []
        for t in range(x.shape[0]):
            out, state = step(x[t], state, neuron)
            outs.append(state.voltage)
        (torch.stack(outs) * upstream).sum().backward()
        return x.grad

    attached, detached = grad(tslif_step), grad(detached_reset_step)
    assert attached.abs().sum() > 0
    assert (attached - detached).abs().max() > 1e-3


def test_bptt_layer_keeps_reset_gradient():
    """The bptt backend (plain autograd through tslif_step) has the reset term too."""
    neuron = TSLIF(decay_current=0.0, decay_voltage=0.5, threshold=0.5)
    spikes_in = torch.tensor([[[1.0]], [[0.0]], [[0.0]]], dtype=F64)
    # w = 0.5, b = 0.25: U¹ = 0.75 fires (ḣ = 1); U² = 0.5·0.75·(1 − 1) + 0.25 = 0.25 (ḣ = 1)
    weight = torch.tensor([[0.5]], dtype=F64, requires_grad=True)
    bias = torch.tensor([0.25], dtype=F64, requires_grad=True)
    out = bptt_layer(spikes_in, weight, bias, neuron)
    assert out.view(-1).tolist() == [1.0, 0.0, 0.0]
    out[1].sum().backward()
    # O² = H(U² − u_th), U² = δv·U¹·(1 − O¹) + w·0 + b; dO²/dw = ḣ(U²)·(−δv·U¹·ḣ(U¹))·x¹ = −0.375
    assert weight.grad.item() == -0.375


# --------------------------------------------------------------------------------------------
# Surrogates
# --------------------------------------------------------------------------------------------


def test_rectangular_is_eq28_strict():
    m = 1.0
    r = Rectangular(width=m)
    v = torch.tensor([-0.5, 0.5, -0.49999, 0.49999, 0.0, 2.0, -0.75], dtype=F64)
    assert r.derivative(v).tolist() == [0.0, 0.0, 1.0, 1.0, 1.0, 0.0, 0.0]
    r2 = Rectangular(width=0.5)
    v2 = torch.tensor([-0.25, 0.25, -0.125, 0.0, math.nextafter(0.25, 0.0)], dtype=F64)
    assert r2.derivative(v2).tolist() == [0.0, 0.0, 2.0, 2.0, 2.0]


def test_rectangular_is_the_default():
    assert TSLIF().surrogate_fn == Rectangular(width=1.0)
    assert as_surrogate("rectangular") == Rectangular(width=1.0)


def test_surrogate_dtype_and_shape_preserved():
    for surrogate in (Rectangular(), ExponentialPDF(), FastSigmoid()):
        for dtype in (torch.float32, F64):
            v = torch.linspace(-2, 2, 12, dtype=dtype).view(3, 4)
            d = surrogate.derivative(v)
            assert d.dtype == dtype and d.shape == v.shape
            assert bool((d >= 0).all())


def test_surrogate_formulas():
    v = torch.tensor([-1.0, -0.3, 0.0, 0.2, 1.5], dtype=F64)
    torch.testing.assert_close(ExponentialPDF(tau=0.25).derivative(v), torch.exp(-v.abs() / 0.25) / 0.5)
    torch.testing.assert_close(FastSigmoid(slope=3.0).derivative(v), 1 / (1 + 3.0 * v.abs()) ** 2)


@pytest.mark.parametrize(
    "surrogate, peak",
    [(Rectangular(), 1.0), (Rectangular(width=0.25), 4.0), (ExponentialPDF(), 1.0),
     (ExponentialPDF(tau=2.0), 0.25), (FastSigmoid(), 1.0), (FastSigmoid(slope=10.0), 1.0)],
)
def test_surrogate_peaks_at_zero(surrogate, peak):
    v = torch.cat((torch.linspace(-3, 3, 6000, dtype=F64), torch.zeros(1, dtype=F64)))
    d = surrogate.derivative(v)
    assert d[-1].item() == pytest.approx(peak, rel=1e-12)
    assert d.max().item() == d[-1].item()
    # strictly smaller away from the centre (outside the rectangle's plateau)
    assert bool((d[v.abs() > 0.6] < peak).all())


@pytest.mark.parametrize(
    "surrogate, half_width, area",
    [
        (Rectangular(), 2.0, 1.0),
        (Rectangular(width=0.3), 2.0, 1.0),
        (ExponentialPDF(), 40.0, 1.0),
        (ExponentialPDF(tau=1.5), 80.0, 1.0),
        # ∫₋L^L (1 + k|v|)⁻² dv = (2/k)·kL/(1 + kL); → 2/k as L → ∞
        (FastSigmoid(slope=5.0), 50.0, (2 / 5.0) * (5.0 * 50.0) / (1 + 5.0 * 50.0)),
        (FastSigmoid(slope=2.0), 50.0, (2 / 2.0) * (2.0 * 50.0) / (1 + 2.0 * 50.0)),
    ],
)
def test_surrogate_areas(surrogate, half_width, area):
    v = torch.linspace(-half_width, half_width, 2_000_001, dtype=F64)
    integral = torch.trapezoid(surrogate.derivative(v), v).item()
    assert integral == pytest.approx(area, rel=2e-3)


def test_fire_forward_heaviside_backward_surrogate():
    v = torch.tensor([-0.7, -0.25, 0.0, 0.25, 0.7], dtype=F64, requires_grad=True)
    out = fire(v, 0.0, Rectangular())
    assert out.tolist() == [0.0, 0.0, 0.0, 1.0, 1.0]  # H(0) = 0
    assert out.dtype == F64
    g = torch.tensor([1.0, 2.0, 3.0, 4.0, 5.0], dtype=F64)
    (out * g).sum().backward()
    assert v.grad.tolist() == [0.0, 2.0, 3.0, 4.0, 0.0]
    v.grad = None
    (fire(v, 0.0, ExponentialPDF()) * g).sum().backward()
    torch.testing.assert_close(v.grad, g * torch.exp(-v.detach().abs() / 0.5))
    shifted = fire(v.detach() + 0.5, 0.5, Rectangular())  # H(U − u_th) with the threshold passed apart
    assert shifted.tolist() == out.tolist()


def test_surrogate_by_name_and_by_object():
    assert sorted(SURROGATES) == ["exponential", "fast_sigmoid", "rectangular"]
    assert TSLIF(surrogate="exponential").surrogate_fn == ExponentialPDF()
    assert TSLIF(surrogate="fast_sigmoid").surrogate_fn == FastSigmoid()
    custom = FastSigmoid(slope=2.5)
    assert TSLIF(surrogate=custom).surrogate_fn is custom
    for name, cls in SURROGATES.items():
        assert as_surrogate(name).name == name
        assert isinstance(as_surrogate(name), cls)


def test_user_surrogate_is_used_by_the_neuron():
    class Triangle(Surrogate):
        name = "triangle"

        def derivative(self, v):
            return (1 - v.abs()).clamp(min=0)

    neuron = TSLIF(threshold=0.5, surrogate=Triangle())
    i = torch.tensor([[0.75]], dtype=F64, requires_grad=True)
    spikes, _ = tslif_step(i, None, neuron)
    spikes.sum().backward()
    assert i.grad.item() == 0.75  # 1 − |0.75 − 0.5|


def test_surrogate_in_network_changes_gradient_not_spikes():
    torch.manual_seed(0)
    x = (torch.rand(6, 3, 5) < 0.5).float()
    nets = [SpikingMLP([5, 8, 3], TSLIF(surrogate=s), backend="bptt") for s in ("rectangular", "exponential")]
    nets[1].load_state_dict(nets[0].state_dict())
    outs, grads = [], []
    for net in nets:
        with torch.no_grad():
            for layer in net.layers:
                layer.weight.mul_(4)
        out = net(x)
        (out * torch.arange(out.numel()).view_as(out)).sum().backward()
        outs.append(out)
        grads.append(net.layers[0].weight.grad)
    assert torch.equal(outs[0], outs[1])
    assert not torch.equal(grads[0], grads[1])


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31 - 1), st.integers(1, 12), st.sampled_from([-1.0, 1.0]), st.sampled_from(["stbp", "bptt"]))
def test_a_layer_pinned_outside_the_rectangular_window_gets_no_gradient(seed, time_steps, side, backend):
    # A trained actor whose output neurons fire at every step (or never) for a state has their
    # voltages outside eq. 28's window: under the rectangular surrogate nothing moves them again
    # for that state, under the exponential one something still does (examples/mav_nav/studies/surrogate_reach.py).
    generator = torch.Generator().manual_seed(seed)
    x = (torch.rand(time_steps, 4, 6, generator=generator, dtype=F64) < 0.5).to(F64)
    grads = {}
    for surrogate in ("rectangular", "exponential"):
        net = SpikingMLP([6, 3], TSLIF(surrogate=surrogate), backend=backend).to(F64)
        with torch.no_grad():
            net.layers[0].weight.copy_(0.1 * torch.rand(3, 6, generator=generator.manual_seed(seed), dtype=F64))
            net.layers[0].bias.fill_(side * 10.0)  # |U − u_th| ≥ 8 at every step
        out = net(x)
        assert bool((out == (side > 0)).all())
        out.sum().backward()
        grads[surrogate] = torch.cat([p.grad.flatten() for p in net.parameters()])
    assert bool((grads["rectangular"] == 0).all())
    assert bool((grads["exponential"] != 0).any())


# --------------------------------------------------------------------------------------------
# TSLIF record: validation and immutability
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("argument", ["decay_current", "decay_voltage"])
@pytest.mark.parametrize("value", [1.0, 1, 1.5, -0.01, -1, float("nan"), float("inf"), -float("inf")])
def test_decay_outside_unit_interval_refused(argument, value):
    with pytest.raises(ValueError, match=argument) as info:
        TSLIF(**{argument: value})
    assert "[0, 1)" in str(info.value)


@pytest.mark.parametrize("argument", ["decay_current", "decay_voltage"])
def test_decay_edges_accepted(argument):
    assert getattr(TSLIF(**{argument: 0.0}), argument) == 0.0
    just_below = math.nextafter(1.0, 0.0)
    assert getattr(TSLIF(**{argument: just_below}), argument) == just_below
    # ints are accepted and stored as float
    value = getattr(TSLIF(**{argument: 0}), argument)
    assert value == 0.0 and isinstance(value, float)


@pytest.mark.parametrize("value", [0.0, 0, -0.5, float("nan"), float("inf"), -float("inf")])
def test_threshold_not_positive_finite_refused(value):
    with pytest.raises(ValueError, match="threshold"):
        TSLIF(threshold=value)


@pytest.mark.parametrize("argument", ["decay_current", "decay_voltage", "threshold"])
@pytest.mark.parametrize("value", ["0.5", None, True, [0.5], torch.tensor(0.5)])
def test_wrong_types_refused(argument, value):
    with pytest.raises(TypeError, match=argument):
        TSLIF(**{argument: value})


def test_unknown_surrogate_name_lists_known_ones():
    with pytest.raises(ValueError, match="surrogate") as info:
        TSLIF(surrogate="triangle")
    message = str(info.value)
    assert "triangle" in message
    for name in ("rectangular", "exponential", "fast_sigmoid"):
        assert name in message
    with pytest.raises(ValueError, match="rectangular"):
        as_surrogate("Rectangular")


@pytest.mark.parametrize("value", [1.0, None, Rectangular, lambda v: v])
def test_surrogate_wrong_type_refused(value):
    with pytest.raises(TypeError, match="surrogate"):
        TSLIF(surrogate=value)


@pytest.mark.parametrize(
    "factory, argument",
    [(lambda x: Rectangular(width=x), "width"), (lambda x: ExponentialPDF(tau=x), "tau"),
     (lambda x: FastSigmoid(slope=x), "slope")],
)
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), float("inf")])
def test_surrogate_parameters_validated(factory, argument, value):
    with pytest.raises(ValueError, match=argument):
        factory(value)


@pytest.mark.parametrize("value", [1, 0, "yes", None])
def test_detach_reset_must_be_a_bool(value):
    with pytest.raises(TypeError, match="detach_reset"):
        TSLIF(detach_reset=value)


def test_tslif_is_immutable_and_hashable():
    neuron = TSLIF(decay_current=0.25)
    with pytest.raises(dataclasses.FrozenInstanceError):
        neuron.threshold = 1.0  # type: ignore[misc]
    assert neuron == TSLIF(decay_current=0.25)
    assert hash(neuron) == hash(TSLIF(decay_current=0.25))
    assert neuron != TSLIF(decay_current=0.5)
    # replace() re-validates
    with pytest.raises(ValueError, match="threshold"):
        dataclasses.replace(neuron, threshold=-1.0)
    assert TSLIF(surrogate="rectangular") == TSLIF()
