"""The three training backends and their registry.

Properties (hypothesis, float64): (a) identical forward spikes, (b) stbp gradients == bptt's,
(c) slayer gradients == autograd through a reference written here from DESIGN §5, (d) switching
the backend of a live network changes nothing but the gradient method.

Weights are scaled to the threshold (W ~ N(0, (2·u_th)²/fan_in), b ~ N(u_th/4, (u_th/2)²)) so
that layers fire at moderate rates and the compared gradients are rarely all zero; examples whose
gradients are all zero anyway are discarded (``assume``), and ``test_draws_are_generic`` checks
that this is rare.
"""

from __future__ import annotations

import math
import random
from dataclasses import dataclass

import pytest
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

import spikerl
from spikerl import SpikingMLP, TSLIF, backends
from spikerl.backends import (
    BackendRegistry,
    SlayerBackend,
    StbpBackend,
    bptt_layer,
    causal_kernel_matrix,
    stbp_layer,
    tslif_kernel,
)
from spikerl.neurons import ExponentialPDF, FastSigmoid, Surrogate, fire

F64 = torch.float64
BACKENDS = ("bptt", "slayer", "stbp")
SURROGATE_NAMES = ("rectangular", "exponential", "fast_sigmoid")
RTOL = 1e-9

PROPERTY = settings(max_examples=200, deadline=None, suppress_health_check=[HealthCheck.too_slow])


# --------------------------------------------------------------------------------------------
# Drawing generic cases
# --------------------------------------------------------------------------------------------


@dataclass
class Case:
    sizes: list[int]
    time_steps: int
    batch: int
    neuron: TSLIF
    seed: int

    def build(self, backend: str = "bptt"):
        """A float64 SpikingMLP with threshold-scaled weights, input spikes and an upstream grad."""
        g = torch.Generator().manual_seed(self.seed)
        net = SpikingMLP(self.sizes, self.neuron, backend=backend).double()
        th = self.neuron.threshold
        with torch.no_grad():
            for layer in net.layers:
                scale = 2.0 * th / math.sqrt(layer.in_features)
                layer.weight.copy_(torch.randn(layer.weight.shape, generator=g, dtype=F64) * scale)
                layer.bias.copy_(torch.randn(layer.bias.shape, generator=g, dtype=F64) * (0.5 * th) + 0.25 * th)
        rate = 0.2 + 0.6 * torch.rand((), generator=g, dtype=F64).item()
        x = (torch.rand((self.time_steps, self.batch, self.sizes[0]), generator=g, dtype=F64) < rate).to(F64)
        upstream = torch.randn((self.time_steps, self.batch, self.sizes[-1]), generator=g, dtype=F64)
        return net, x, upstream


@st.composite
def cases(draw, surrogates=SURROGATE_NAMES) -> Case:
    hidden = draw(st.lists(st.integers(1, 64), min_size=1, max_size=3))
    sizes = [draw(st.integers(1, 64)), *hidden, draw(st.integers(1, 64))]
    neuron = TSLIF(
        decay_current=draw(st.floats(0.0, 0.95)),
        decay_voltage=draw(st.floats(0.0, 0.95)),
        threshold=draw(st.floats(0.1, 1.5)),
        surrogate=draw(st.sampled_from(surrogates)),
        detach_reset=draw(st.booleans()),
    )
    return Case(sizes, draw(st.integers(1, 12)), draw(st.integers(1, 8)), neuron, draw(st.integers(0, 2**32 - 1)))


def random_case(rng: random.Random) -> Case:
    """The same distribution as ``cases()``, from a plain RNG (for deterministic sweeps)."""
    sizes = [rng.randint(1, 64) for _ in range(rng.randint(1, 3) + 2)]
    neuron = TSLIF(rng.uniform(0, 0.95), rng.uniform(0, 0.95), rng.uniform(0.1, 1.5), rng.choice(SURROGATE_NAMES),
                   rng.random() < 0.5)
    return Case(sizes, rng.randint(1, 12), rng.randint(1, 8), neuron, rng.randrange(2**32))


def run(net, x, upstream, backend):
    """Forward every layer with ``backend``; backward (out · upstream).sum(); return spikes, grads."""
    net.backend = backend
    net.zero_grad(set_to_none=True)
    x = x.detach().clone().requires_grad_(True)
    layer_out = net.layer_spikes(x)
    (layer_out[-1] * upstream).sum().backward()
    grads = [p.grad.clone() for p in net.parameters()] + [x.grad.clone()]
    return [o.detach() for o in layer_out], grads


def grad_names(net):
    return [name for name, _ in net.named_parameters()] + ["input"]


def assert_grads_close(actual, expected, names, rtol=RTOL):
    """Elementwise relative tolerance, with an absolute floor at rtol·max|expected| per tensor."""
    for a, e, name in zip(actual, expected, names):
        assert a.shape == e.shape, name
        scale = e.abs().max().item()
        torch.testing.assert_close(a, e, rtol=rtol, atol=rtol * scale, msg=lambda m, n=name: f"{n}: {m}")


def all_zero(grads):
    return all(not bool(g.any()) for g in grads)


# --------------------------------------------------------------------------------------------
# (a) identical forward spikes
# --------------------------------------------------------------------------------------------


@PROPERTY
@given(cases())
def test_backends_emit_identical_spikes(case):
    net, x, _ = case.build()
    outputs = {}
    for name in BACKENDS:
        net.backend = name
        with torch.no_grad():
            outputs[name] = net.layer_spikes(x)
    for name in BACKENDS:
        assert len(outputs[name]) == len(case.sizes) - 1
        for layer, (out, ref) in enumerate(zip(outputs[name], outputs["bptt"])):
            assert out.dtype == F64 and out.shape == (case.time_steps, case.batch, case.sizes[layer + 1])
            assert torch.equal(out, ref), f"{name} layer {layer}"
            assert bool(((out == 0) | (out == 1)).all())


# --------------------------------------------------------------------------------------------
# (b) stbp == bptt
# --------------------------------------------------------------------------------------------


@PROPERTY
@given(cases())
def test_stbp_gradients_equal_bptt(case):
    net, x, upstream = case.build()
    spikes_b, grads_b = run(net, x, upstream, "bptt")
    assume(not all_zero(grads_b))
    spikes_s, grads_s = run(net, x, upstream, "stbp")
    for a, b in zip(spikes_s, spikes_b):
        assert torch.equal(a, b)
    assert_grads_close(grads_s, grads_b, grad_names(net))


@pytest.mark.parametrize("backend", ["bptt", "stbp"])
def test_detach_reset_drops_the_reset_path_and_changes_no_spike(backend):
    """Only the reset's credit goes: a one-step network has no reset, so nothing changes there."""
    def grads(time_steps, detach_reset):
        case = Case([7, 30, 20, 3], time_steps, 6, TSLIF(0.5, 0.75, 0.5, detach_reset=detach_reset), seed=23)
        net, x, upstream = case.build()
        return run(net, x, upstream, backend)

    spikes_kept, grads_kept = grads(10, False)
    spikes_detached, grads_detached = grads(10, True)
    assert all(torch.equal(a, b) for a, b in zip(spikes_kept, spikes_detached))
    assert not all_zero(grads_kept) and not all_zero(grads_detached)
    assert all(not torch.allclose(a, b) for a, b in zip(grads_kept, grads_detached))
    one_step = [grads(1, detach_reset)[1] for detach_reset in (False, True)]
    assert all(torch.equal(a, b) for a, b in zip(*one_step))


def test_slayer_has_no_reset_path_to_detach():
    grads = []
    for detach_reset in (False, True):
        case = Case([7, 30, 20, 3], 10, 6, TSLIF(0.5, 0.75, 0.5, detach_reset=detach_reset), seed=23)
        net, x, upstream = case.build()
        grads.append(run(net, x, upstream, "slayer")[1])
    assert not all_zero(grads[0]) and all(torch.equal(a, b) for a, b in zip(*grads))


def test_stbp_gradients_equal_bptt_per_layer_neurons_and_no_bias():
    g = torch.Generator().manual_seed(11)
    neurons = [TSLIF(0.9, 0.2, 0.3), TSLIF(0.0, 0.95, 1.2, "exponential"), TSLIF(0.5, 0.0, 0.7, "fast_sigmoid")]
    x = (torch.rand(9, 5, 6, generator=g, dtype=F64) < 0.5).to(F64)
    params = []
    for n_in, n_out, neuron in zip([6, 20, 15], [20, 15, 4], neurons):
        w = torch.randn(n_out, n_in, generator=g, dtype=F64) * (2 * neuron.threshold / math.sqrt(n_in))
        b = torch.randn(n_out, generator=g, dtype=F64) * 0.3 * neuron.threshold + 0.2 * neuron.threshold
        params.append((w, b))
    upstream = torch.randn(9, 5, 4, generator=g, dtype=F64)

    def grads(layer_fn, with_bias):
        leaves = [x.clone().requires_grad_(True)]
        h = leaves[0]
        for (w, b), neuron in zip(params, neurons):
            w = w.clone().requires_grad_(True)
            b = b.clone().requires_grad_(True) if with_bias else None
            leaves += [w] + ([b] if with_bias else [])
            h = layer_fn(h, w, b, neuron)
        (h * upstream).sum().backward()
        return h.detach(), [leaf.grad for leaf in leaves]

    for with_bias in (True, False):
        out_b, grads_b = grads(bptt_layer, with_bias)
        out_s, grads_s = grads(stbp_layer, with_bias)
        assert torch.equal(out_b, out_s)
        assert all(bool(gr.any()) for gr in grads_b)
        assert_grads_close(grads_s, grads_b, [str(i) for i in range(len(grads_b))])


@pytest.mark.parametrize("loss", ["sum", "rate_mse", "slice", "last_step"])
def test_stbp_equals_bptt_for_common_losses(loss):
    """Expanded (stride-0), sliced and sparse upstream gradients, as real losses produce."""
    case = Case([9, 33, 17, 4], 12, 6, TSLIF(0.5, 0.75, 0.5), seed=17)
    net, x, _ = case.build()

    def grads(backend):
        net.backend = backend
        net.zero_grad(set_to_none=True)
        xx = x.clone().requires_grad_(True)
        out = net(xx)
        if loss == "sum":
            value = out.sum()
        elif loss == "rate_mse":
            value = (spikerl.rate_decode(out) - 0.3).pow(2).mean()
        elif loss == "slice":
            value = out[::3, :, 1:].sum()
        else:
            value = out[-1].sum()
        value.backward()
        return [p.grad.clone() for p in net.parameters()] + [xx.grad.clone()]

    grads_b, grads_s = grads("bptt"), grads("stbp")
    assert not all_zero(grads_b)
    assert_grads_close(grads_s, grads_b, grad_names(net))


def test_stbp_float32_close_to_bptt():
    torch.manual_seed(5)
    net = SpikingMLP([12, 32, 32, 3], TSLIF(threshold=0.5), backend="bptt")
    with torch.no_grad():
        for layer in net.layers:
            layer.weight.mul_(3.0)
    x = (torch.rand(10, 4, 12) < 0.5).float()
    up = torch.randn(10, 4, 3)
    spikes_b, grads_b = run(net, x, up, "bptt")
    spikes_s, grads_s = run(net, x, up, "stbp")
    assert all(torch.equal(a, b) for a, b in zip(spikes_b, spikes_s))
    assert not all_zero(grads_b)
    assert all(g.dtype == torch.float32 for g in grads_s)
    assert_grads_close(grads_s, grads_b, grad_names(net), rtol=1e-4)


def test_draws_are_generic():
    """The case distribution makes spikes and nonzero gradients in almost every draw."""
    rng = random.Random(1234)
    total, every_grad_nonzero, some_grad_nonzero, fires = 40, 0, 0, 0
    for _ in range(total):
        case = random_case(rng)
        net, x, upstream = case.build()
        spikes, grads = run(net, x, upstream, "bptt")
        every_grad_nonzero += all(bool(g.any()) for g in grads)
        some_grad_nonzero += not all_zero(grads)
        fires += all(bool(s.any()) and not bool(s.all()) for s in spikes)
    assert some_grad_nonzero >= 0.95 * total
    assert every_grad_nonzero >= 0.8 * total
    assert fires >= 0.8 * total


def test_stbp_would_catch_a_missing_reset_term():
    """The comparison has teeth: dropping the δv·Uᵗ·ġ·ḣ term of eqs. 21/24 breaks equality."""
    from spikerl.backends.common import tslif_fire_eagerly
    from spikerl.backends.function import tslif_layer

    def no_reset_term(grad_spikes, voltages, neuron):
        h = neuron.surrogate_fn.derivative(voltages - neuron.threshold)
        grad = grad_spikes * h
        carry = neuron.decay_voltage * (voltages <= neuron.threshold).to(grad.dtype)
        for t in range(grad.shape[0] - 2, -1, -1):
            grad[t] += carry[t] * grad[t + 1]
        for t in range(grad.shape[0] - 2, -1, -1):
            grad[t] += neuron.decay_current * grad[t + 1]
        return grad

    def broken(spikes, weight, bias, neuron):
        return tslif_layer(spikes, weight, bias, neuron, tslif_fire_eagerly, no_reset_term, compile=False)

    case = Case([8, 16, 16, 3], 10, 4, TSLIF(0.5, 0.75, 0.5), seed=7)
    net, x, upstream = case.build()
    _, grads_b = run(net, x, upstream, "bptt")
    _, grads_x = run(net, x, upstream, broken)
    with pytest.raises(AssertionError):
        assert_grads_close(grads_x, grads_b, grad_names(net))


# --------------------------------------------------------------------------------------------
# (c) slayer == autograd through a reference written here
# --------------------------------------------------------------------------------------------


def epsilon(decay_current: float, decay_voltage: float, time_steps: int) -> torch.Tensor:
    """εₖ = Σⱼ₌₀ᵏ δcʲ δvᵏ⁻ʲ for k = 0..T−1, straight from the formula (0⁰ = 1)."""
    return torch.tensor(
        [math.fsum(decay_current**j * decay_voltage ** (k - j) for j in range(k + 1)) for k in range(time_steps)],
        dtype=F64,
    )


def kernel_matrix(decay_current: float, decay_voltage: float, time_steps: int) -> torch.Tensor:
    """E[t, s] = ε_{t−s} for t ≥ s, else 0, so that Ū = E @ I along time."""
    eps = epsilon(decay_current, decay_voltage, time_steps)
    e = torch.zeros(time_steps, time_steps, dtype=F64)
    for t in range(time_steps):
        for s in range(t + 1):
            e[t, s] = eps[t - s]
    return e


def eq5_voltages(current: torch.Tensor, neuron: TSLIF) -> torch.Tensor:
    """U with reset from eq. 5, written out here (same operation order as the library)."""
    c = torch.zeros_like(current[0])
    u = torch.zeros_like(current[0])
    o = torch.zeros_like(current[0])
    voltages = []
    for t in range(current.shape[0]):
        c = neuron.decay_current * c + current[t]
        u = neuron.decay_voltage * u * (1 - o) + c
        o = (u > neuron.threshold).to(current.dtype)
        voltages.append(u)
    return torch.stack(voltages)


def slayer_reference(x, layers, neurons, surrogate: Surrogate = ExponentialPDF()):
    """SLAYER per DESIGN §5: gradient path through Ū = E @ I, the reset detached."""
    h = x
    outputs = []
    for layer, neuron in zip(layers, neurons):
        current = torch.nn.functional.linear(h, layer.weight, layer.bias)  # [T, B, N]
        e = kernel_matrix(neuron.decay_current, neuron.decay_voltage, current.shape[0]).to(current.dtype)
        u_linear = torch.einsum("ts,sbn->tbn", e, current)
        with torch.no_grad():
            u_reset = eq5_voltages(current, neuron)
        # value: exactly U_reset (Ū − Ū.detach() is exactly 0); gradient: that of Ū.
        # Same gradient as Ū − (Ū − U_reset).detach(), without the rounding of that subtraction.
        u = u_reset + (u_linear - u_linear.detach())
        h = fire(u, neuron.threshold, surrogate)
        outputs.append(h)
    return outputs


def reference_grads(net, x, upstream, surrogate=ExponentialPDF()):
    net.zero_grad(set_to_none=True)
    x = x.detach().clone().requires_grad_(True)
    outs = slayer_reference(x, net.layers, net.neurons, surrogate)
    (outs[-1] * upstream).sum().backward()
    return [o.detach() for o in outs], [p.grad.clone() for p in net.parameters()] + [x.grad.clone()]


@PROPERTY
@given(cases())
def test_slayer_gradients_equal_reference(case):
    net, x, upstream = case.build()
    spikes_r, grads_r = reference_grads(net, x, upstream)
    assume(not all_zero(grads_r))
    spikes_s, grads_s = run(net, x, upstream, "slayer")
    for a, b in zip(spikes_s, spikes_r):
        assert torch.equal(a, b)
    assert_grads_close(grads_s, grads_r, grad_names(net))


def test_slayer_with_its_own_surrogate():
    case = Case([7, 24, 5], 11, 3, TSLIF(0.6, 0.8, 0.9), seed=21)
    net, x, upstream = case.build()
    surrogate = FastSigmoid(slope=3.0)
    _, grads_r = reference_grads(net, x, upstream, surrogate)
    _, grads_s = run(net, x, upstream, SlayerBackend(surrogate=surrogate))
    _, grads_named = run(net, x, upstream, SlayerBackend(surrogate="fast_sigmoid"))
    assert not all_zero(grads_r)
    assert_grads_close(grads_s, grads_r, grad_names(net))
    # a different surrogate gives a different gradient
    assert any(not torch.allclose(a, b) for a, b in zip(grads_named, grads_s))


def test_slayer_differs_from_stbp():
    """slayer is an approximation: on a generic case its gradient is not stbp's."""
    case = Case([10, 20, 4], 10, 4, TSLIF(0.5, 0.75, 0.5, "exponential"), seed=3)
    net, x, upstream = case.build()
    _, grads_stbp = run(net, x, upstream, "stbp")
    _, grads_slayer = run(net, x, upstream, "slayer")
    assert not all_zero(grads_stbp)
    assert any(not torch.allclose(a, b, rtol=1e-3) for a, b in zip(grads_slayer, grads_stbp))


@pytest.mark.parametrize(
    "dc, dv", [(0.5, 0.75), (0.0, 0.6), (0.6, 0.0), (0.0, 0.0), (0.9, 0.9), (0.95, 0.3), (0.123, 0.456)]
)
@pytest.mark.parametrize("time_steps", [1, 2, 7, 25])
def test_tslif_kernel_matches_formula(dc, dv, time_steps):
    neuron = TSLIF(decay_current=dc, decay_voltage=dv)
    kernel = tslif_kernel(neuron, time_steps)
    assert kernel.shape == (time_steps,) and kernel.dtype == F64
    assert kernel[0].item() == 1.0
    torch.testing.assert_close(kernel, epsilon(dc, dv, time_steps), rtol=1e-13, atol=0)
    matrix = causal_kernel_matrix(neuron, time_steps, F64)
    assert matrix.shape == (time_steps, time_steps)
    torch.testing.assert_close(matrix, kernel_matrix(dc, dv, time_steps), rtol=1e-13, atol=0)
    assert bool((torch.triu(matrix, diagonal=1) == 0).all())  # causal
    assert causal_kernel_matrix(neuron, time_steps, torch.float32).dtype == torch.float32


def test_tslif_kernel_closed_forms():
    # δc = δv = δ: εₖ = (k + 1)·δᵏ;  δc = 0: εₖ = δvᵏ;  δc ≠ δv: (δvᵏ⁺¹ − δcᵏ⁺¹)/(δv − δc)
    k = torch.arange(10, dtype=F64)
    torch.testing.assert_close(tslif_kernel(TSLIF(0.5, 0.5), 10), (k + 1) * 0.5**k)
    torch.testing.assert_close(tslif_kernel(TSLIF(0.0, 0.75), 10), 0.75**k)
    torch.testing.assert_close(tslif_kernel(TSLIF(0.3, 0.8), 10), (0.8 ** (k + 1) - 0.3 ** (k + 1)) / 0.5)


def test_tslif_kernel_is_the_reset_free_impulse_response():
    """ε is what eq. 5 gives for a unit impulse when the neuron never fires."""
    neuron = TSLIF(0.7, 0.4, threshold=1e9)
    impulse = torch.zeros(12, 1, 1, dtype=F64)
    impulse[0] = 1.0
    u = eq5_voltages(impulse, neuron).view(-1)
    torch.testing.assert_close(tslif_kernel(neuron, 12), u, rtol=1e-14, atol=0)


# --------------------------------------------------------------------------------------------
# (d) switching the backend of a live network
# --------------------------------------------------------------------------------------------


def user_backend(spikes, weight, bias, neuron):
    return bptt_layer(spikes, weight, bias, neuron)


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(cases(), st.permutations(list(BACKENDS) + ["user"]))
def test_switching_backend_changes_nothing_but_the_method(case, order):
    net, x, _ = case.build("stbp")
    before = {k: v.clone() for k, v in net.state_dict().items()}
    keys = list(before)
    params = list(net.parameters())
    with torch.no_grad():
        reference = net(x)
    for name in order:
        net.backend = user_backend if name == "user" else name
        assert net.backend == (user_backend if name == "user" else name)
        with torch.no_grad():
            out = net(x)
        assert torch.equal(out, reference), name
        state = net.state_dict()
        assert list(state) == keys
        assert all(torch.equal(state[k], before[k]) for k in keys)
        assert all(a is b for a, b in zip(net.parameters(), params))
    assert keys == [f"layers.{i}.{p}" for i in range(len(case.sizes) - 1) for p in ("weight", "bias")]


def test_switch_takes_effect_and_state_dict_portable():
    case = Case([6, 12, 3], 8, 4, TSLIF(), seed=99)
    net, x, upstream = case.build("stbp")
    _, grads_stbp = run(net, x, upstream, "stbp")
    _, grads_slayer = run(net, x, upstream, "slayer")
    _, grads_bptt = run(net, x, upstream, "bptt")
    assert net.backend == "bptt"
    # a fresh network built with another backend accepts the state_dict and matches
    fresh = SpikingMLP(case.sizes, case.neuron, backend="slayer").double()
    fresh.load_state_dict(net.state_dict())
    _, grads_fresh = run(fresh, x, upstream, "slayer")
    assert_grads_close(grads_fresh, grads_slayer, grad_names(net))
    assert_grads_close(grads_stbp, grads_bptt, grad_names(net))
    assert any(not torch.allclose(a, b) for a, b in zip(grads_slayer, grads_stbp))


def test_failed_switch_keeps_previous_backend():
    net = SpikingMLP([3, 4, 2], backend="bptt")
    with pytest.raises(ValueError, match="nope"):
        net.backend = "nope"
    assert net.backend == "bptt"
    with pytest.raises(TypeError, match="backend"):
        net.backend = 3  # type: ignore[assignment]
    assert net.backend == "bptt"
    net(torch.zeros(2, 1, 3))


# --------------------------------------------------------------------------------------------
# Registry
# --------------------------------------------------------------------------------------------


@pytest.fixture
def global_registry(monkeypatch):
    """The library's registry with a private copy of its table, restored after the test."""
    monkeypatch.setattr(backends.REGISTRY, "_backends", dict(backends.REGISTRY._backends))
    return backends.REGISTRY


def test_available_lists_the_three_and_compile_picks_their_fused_forms():
    assert backends.available() == ["bptt", "slayer", "stbp"]
    assert isinstance(backends.get("stbp", compile=True), StbpBackend) and backends.get("stbp", compile=True).compiled
    assert backends.get("slayer", compile=True).compiled and not backends.get("slayer").compiled
    assert backends.get("bptt", compile=True) is bptt_layer  # no fused form: the eager one
    assert [backends.has_fused(n) for n in ("bptt", "slayer", "stbp")] == [False, True, True]
    # the names the fused forms had before the option: aliases, so that old checkpoints load
    assert backends.canonical("stbp-compiled") == ("stbp", True) and backends.canonical("stbp") == ("stbp", False)
    assert backends.get("slayer-compiled") is backends.get("slayer", compile=True)
    assert backends.get("bptt") is bptt_layer
    assert backends.get("stbp") is stbp_layer
    assert isinstance(backends.get("slayer"), SlayerBackend)
    assert spikerl.backends is backends


def test_own_surrogate_names_the_backends_that_ignore_the_neurons():
    # slayer's gradient uses its own ρ, so a neuron's surrogate does not shape it there
    assert backends.own_surrogate("slayer") == backends.own_surrogate("slayer-compiled") == ExponentialPDF()
    assert [backends.own_surrogate(n) for n in ("stbp", "stbp-compiled", "bptt", "not-registered")] == [None] * 4


@pytest.mark.parametrize("name", ["nope", "STBP", "", "bptt "])
def test_unknown_name_lists_available(name):
    with pytest.raises(ValueError) as info:
        backends.get(name)
    message = str(info.value)
    assert repr(name) in message
    for known in BACKENDS:
        assert known in message
    with pytest.raises(ValueError) as info:
        SpikingMLP([2, 2], backend=name)
    assert all(known in str(info.value) for known in BACKENDS)


def test_register_on_fresh_registry():
    registry = BackendRegistry()
    assert registry.available() == []
    with pytest.raises(ValueError, match="available backends: \\[\\]"):
        registry.get("bptt")
    registry.register("mine", user_backend)
    registry.register("alpha", bptt_layer)
    assert registry.available() == ["alpha", "mine"]
    assert registry.get("mine") is user_backend
    # a fresh registry does not leak into the global one, and its backends plug into a network
    assert "mine" not in backends.available()
    net = SpikingMLP([3, 4, 2], backend=registry.get("mine"))
    x = (torch.rand(3, 2, 3) < 0.5).float()
    out = net(x)
    net.backend = "bptt"
    assert torch.equal(out, net(x))
    # available() is a snapshot, not the table
    registry.available().append("ghost")
    assert registry.available() == ["alpha", "mine"]


def test_duplicate_registration_refused_without_overwrite():
    registry = BackendRegistry()
    registry.register("mine", user_backend)
    with pytest.raises(ValueError, match="mine.*overwrite"):
        registry.register("mine", bptt_layer)
    assert registry.get("mine") is user_backend
    registry.register("mine", bptt_layer, overwrite=True)
    assert registry.get("mine") is bptt_layer


def test_global_duplicate_refused():
    with pytest.raises(ValueError, match="stbp"):
        backends.register("stbp", user_backend)
    assert backends.get("stbp") is stbp_layer


@pytest.mark.parametrize("name", ["", None, 3])
def test_register_bad_name(name):
    with pytest.raises(ValueError, match="name"):
        BackendRegistry().register(name, user_backend)  # type: ignore[arg-type]


def test_register_not_callable():
    with pytest.raises(TypeError, match="callable"):
        BackendRegistry().register("mine", "bptt")  # type: ignore[arg-type]


def test_register_on_global_registry_usable_by_name(global_registry):
    calls = []

    def counting(spikes, weight, bias, neuron):
        calls.append(tuple(spikes.shape))
        return bptt_layer(spikes, weight, bias, neuron)

    backends.register("counting", counting)
    assert backends.available() == ["bptt", "counting", "slayer", "stbp"]
    net = SpikingMLP([3, 5, 2], backend="counting")
    x = (torch.rand(4, 2, 3) < 0.5).float()
    out = net(x)
    assert calls == [(4, 2, 3), (4, 2, 5)]
    net.backend = "bptt"
    assert torch.equal(out, net(x))


def test_global_registry_restored_after_test():
    # runs after the test above (file order): its registration did not leak
    assert backends.available() == ["bptt", "slayer", "stbp"]


def test_spiking_mlp_accepts_callable_backend():
    calls = []

    def wrapper(spikes, weight, bias, neuron):
        calls.append(neuron)
        return bptt_layer(spikes, weight, bias, neuron)

    neurons = (TSLIF(threshold=0.25), TSLIF(threshold=0.75))
    net = SpikingMLP([4, 6, 3], neuron=neurons, backend=wrapper)
    assert net.backend is wrapper
    x = (torch.rand(5, 2, 4) < 0.5).float()
    out = net(x)
    assert calls == list(neurons)
    net.backend = "bptt"
    assert torch.equal(out, net(x))
    net.backend = SlayerBackend()
    assert torch.equal(out, net(x))


# --------------------------------------------------------------------------------------------
# stbp saves only compact things and builds no graph
# --------------------------------------------------------------------------------------------


def saved_tensors(fn):
    saved = []

    def pack(t):
        saved.append(t)
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        out = fn()
    return out, saved


def saved_bytes(saved, params):
    """Bytes of the saved tensors other than the parameters (which exist anyway)."""
    param_ptrs = {p.data_ptr() for p in params}
    seen, total = set(), 0
    for t in saved:
        if t.data_ptr() in param_ptrs:
            continue
        key = (t.data_ptr(), tuple(t.shape), t.stride(), t.dtype)
        if key not in seen:
            seen.add(key)
            total += t.numel() * t.element_size()
    return total


@pytest.mark.parametrize("backend", ["stbp", "slayer"])
def test_hand_written_backends_save_compact_tensors(backend):
    torch.manual_seed(0)
    time_steps, batch, n_in, n_out = 10, 16, 32, 64
    weight = (torch.randn(n_out, n_in) * 0.5).requires_grad_(True)
    bias = torch.zeros(n_out, requires_grad=True)
    x = (torch.rand(time_steps, batch, n_in) < 0.5).float().requires_grad_(True)
    layer = backends.get(backend)
    out, saved = saved_tensors(lambda: layer(x, weight, bias, TSLIF()))
    assert all(t.grad_fn is None for t in saved), "an autograd graph was saved"
    from spikerl.backends.common import unpack_spikes

    packed = [t for t in saved if t.dtype == torch.uint8]
    assert len(packed) == 1 and packed[0].shape == (time_steps, batch, n_in // 8)  # a bit per input spike
    assert torch.equal(unpack_spikes(packed[0], torch.float32), x.detach())
    # nothing as large as the input spikes is kept in a wide dtype; of the output's size, only
    # the input current (the voltages are recomputed from it)
    assert not any(t.shape == x.shape and t.dtype != torch.uint8 for t in saved)
    assert [t.dtype for t in saved if t.shape == (time_steps, batch, n_out)] == [torch.float32]
    # the only graph node is the layer's own Function
    assert out.grad_fn is not None
    nexts = {type(fn).__name__ for fn, _ in out.grad_fn.next_functions if fn is not None}
    assert nexts == {"AccumulateGrad"}


def test_stbp_saves_far_less_than_bptt():
    torch.manual_seed(0)
    time_steps = 10
    x = (torch.rand(time_steps, 16, 32) < 0.5).float()
    net = SpikingMLP([32, 64, 64, 8])
    bytes_ = {}
    for backend in ("stbp", "bptt"):
        net.backend = backend
        out, saved = saved_tensors(lambda: net(x))
        bytes_[backend] = saved_bytes(saved, list(net.parameters()))
        if backend == "stbp":
            assert all(t.grad_fn is None for t in saved)
            assert sum(t.dtype == torch.uint8 for t in saved) == 3  # one packed input per layer
    assert bytes_["stbp"] <= 0.5 * bytes_["bptt"], bytes_


def test_stbp_graph_has_one_node_per_layer():
    net = SpikingMLP([5, 7, 7, 2], backend="stbp")
    x = (torch.rand(4, 3, 5) < 0.5).float().requires_grad_(True)
    out = net(x)
    names, stack, seen = [], [out.grad_fn], set()
    while stack:
        fn = stack.pop()
        if fn is None or id(fn) in seen:
            continue
        seen.add(id(fn))
        names.append(type(fn).__name__)
        stack.extend(f for f, _ in fn.next_functions)
    assert names.count("AccumulateGrad") == 7  # 3 weights, 3 biases, the input
    others = [n for n in names if n != "AccumulateGrad"]
    assert len(others) == 3 and len(set(others)) == 1, names


def test_graded_input_with_the_scan_off_keeps_exact_gradients():
    """With check_inputs=False a graded input must not be replayed as spikes in eq. 27."""
    torch.manual_seed(0)
    net = SpikingMLP([4, 6, 3], backend="bptt", check_inputs=False).double()
    with torch.no_grad():
        net.layers[0].weight.mul_(4.0)
    x = torch.rand(5, 2, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    upstream = torch.randn(5, 2, 3, dtype=torch.float64)
    grads = {}
    for backend in ("bptt", "stbp"):
        net.backend = backend
        net.zero_grad()
        (net(x) * upstream).sum().backward()
        grads[backend] = net.layers[0].weight.grad.clone()
    assert grads["bptt"].abs().sum() > 0
    torch.testing.assert_close(grads["stbp"], grads["bptt"], rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("binary", [True, False])
def test_saved_input_is_compact_only_for_spikes(binary):
    from spikerl.backends.function import TSLIFLayerFunction  # noqa: F401 - the layer under test

    saved = []
    x = torch.rand(3, 2, 4)
    x = (x > 0.5).float() if binary else x
    net = SpikingMLP([4, 5], backend="stbp", check_inputs=False)
    with torch.autograd.graph.saved_tensors_hooks(lambda t: saved.append(t.dtype) or t, lambda t: t):
        net(x)
    assert saved[0] == (torch.uint8 if binary else torch.float32)  # spikes packed a bit each


def test_in_place_forward_equals_the_pure_loop():
    """The eager (in-place) and compile-friendly storage plans run the same steps bit for bit."""
    from spikerl.backends.common import tslif_fire, tslif_fire_eagerly, tslif_forward, tslif_forward_in_place

    current = torch.randn(9, 4, 7, generator=torch.Generator().manual_seed(3), dtype=torch.float64)
    kept = current.clone()
    neuron = TSLIF(0.3, 0.8, 0.4)
    spikes, voltages = tslif_forward(current, neuron)
    spikes_ip, voltages_ip = tslif_forward_in_place(current.clone(), neuron)
    assert 0 < spikes.mean() < 1
    assert torch.equal(spikes, spikes_ip) and torch.equal(voltages, voltages_ip)
    # the forward's spikes-only plans: the same spikes, and the current (saved for the backward) untouched
    assert torch.equal(tslif_fire(current, neuron), spikes) and torch.equal(tslif_fire_eagerly(current, neuron), spikes)
    assert torch.equal(current, kept)


def test_a_second_backward_through_a_spiking_layer_is_refused_not_wrong():
    """The backward reuses the saved current's buffer for its gradient; autograd must notice."""
    net = SpikingMLP([4, 6, 2], TSLIF(), backend="stbp", compile=False)
    x = (torch.rand(3, 2, 4, generator=torch.Generator().manual_seed(0)) < 0.5).float()
    loss = net(x).sum()
    loss.backward(retain_graph=True)
    with pytest.raises(RuntimeError, match="modified by an inplace operation"):
        loss.backward()


@settings(max_examples=60, deadline=None)
@given(shape=st.lists(st.integers(1, 5), min_size=0, max_size=2), width=st.integers(1, 37), seed=st.integers(0, 2**16))
def test_packed_spikes_unpack_to_themselves_at_any_width(shape, width, seed):
    from spikerl.backends.common import pack_spikes, unpack_spikes

    spikes = (torch.rand(*shape, width, generator=torch.Generator().manual_seed(seed)) < 0.5).float()
    packed = pack_spikes(spikes)
    assert packed.dtype == torch.uint8 and packed.shape == (*shape, -(-width // 8))
    assert torch.equal(unpack_spikes(packed, torch.float32)[..., :width], spikes)
    assert not unpack_spikes(packed, torch.float32)[..., width:].any()  # the padding is zeros
