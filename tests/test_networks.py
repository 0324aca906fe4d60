"""SpikingMLP and the ANN ``mlp``: structure, shapes, parameter layout and input validation."""

from __future__ import annotations

import pytest
import torch
from torch import nn

from spikerl import SpikingMLP, TSLIF, mlp, rate_decode
from spikerl.backends import bptt_layer

BACKENDS = ("bptt", "slayer", "stbp")


def spikes(*shape, p=0.5, seed=0, dtype=torch.float32):
    g = torch.Generator().manual_seed(seed)
    return (torch.rand(shape, generator=g) < p).to(dtype)


# --------------------------------------------------------------------------------------------
# Structure and shapes
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("sizes", [[21, 512, 512, 512, 4], [3, 1], [1, 7, 2], [5, 4, 3, 2, 1]])
def test_output_shape_and_values(backend, sizes):
    net = SpikingMLP(sizes, backend=backend)
    x = spikes(3, 2, sizes[0])
    out = net(x)
    assert out.shape == (3, 2, sizes[-1])
    assert out.dtype == x.dtype
    assert bool(((out == 0) | (out == 1)).all())
    layers = net.layer_spikes(x)
    assert [tuple(o.shape) for o in layers] == [(3, 2, n) for n in sizes[1:]]
    assert torch.equal(layers[-1], out)


def test_parameters_order_and_shapes():
    sizes = [21, 512, 512, 512, 4]
    net = SpikingMLP(sizes)
    params = list(net.parameters())
    assert len(params) == 8
    for n, (fan_in, fan_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        weight, bias = params[2 * n], params[2 * n + 1]
        assert weight.shape == (fan_out, fan_in)
        assert bias.shape == (fan_out,)
        assert weight is net.layers[n].weight and bias is net.layers[n].bias
    assert all(isinstance(layer, nn.Linear) for layer in net.layers)
    assert [name for name, _ in net.named_parameters()] == [
        f"layers.{i}.{p}" for i in range(4) for p in ("weight", "bias")
    ]
    assert net.sizes == tuple(sizes)


def test_spiking_mlp_is_an_nn_module_that_trains():
    torch.manual_seed(0)
    net = SpikingMLP([4, 16, 2], TSLIF(threshold=0.3), backend="stbp")
    x = spikes(6, 8, 4, seed=1)
    opt = torch.optim.SGD(net.parameters(), lr=0.5)
    before = [p.detach().clone() for p in net.parameters()]
    loss = (rate_decode(net(x)) - 1.0).pow(2).mean()
    loss.backward()
    assert all(p.grad is not None and p.grad.shape == p.shape for p in net.parameters())
    opt.step()
    assert any(not torch.equal(a, b) for a, b in zip(before, net.parameters()))


def test_default_neuron_and_backend():
    net = SpikingMLP([3, 4, 2])
    assert net.neurons == (TSLIF(), TSLIF())
    assert net.backend == "stbp"
    assert net.check_inputs is True


def test_per_layer_neurons():
    quiet = TSLIF(threshold=1e6)
    loud = TSLIF(threshold=1e-6)
    net = SpikingMLP([3, 5, 4, 2], neuron=[loud, quiet, loud], backend="bptt")
    assert net.neurons == (loud, quiet, loud)
    with torch.no_grad():
        for layer in net.layers:
            layer.weight.fill_(0.1)
            layer.bias.fill_(0.1)
    first, second, third = net.layer_spikes(spikes(4, 2, 3))
    assert bool((first == 1).all())  # current ≥ 0.1 > 1e-6 everywhere
    assert not bool(second.any())  # never reaches 1e6
    assert bool((third == 1).all())  # bias 0.1 alone exceeds 1e-6
    assert "threshold=1000000.0" in repr(net)
    # a tuple works too
    assert SpikingMLP([3, 5, 2], neuron=(loud, quiet)).neurons == (loud, quiet)


@pytest.mark.parametrize("neurons", [[TSLIF()], [TSLIF()] * 3, [], [TSLIF(), "lif"], [TSLIF(), None]])
def test_wrong_neuron_sequence_refused(neurons):
    with pytest.raises(ValueError, match="neuron") as info:
        SpikingMLP([3, 5, 2], neuron=neurons)
    assert "2" in str(info.value)  # says how many were expected


@pytest.mark.parametrize("neuron", [0.5, None, 3])
def test_neuron_wrong_type_refused(neuron):
    with pytest.raises((TypeError, ValueError), match="neuron"):
        SpikingMLP([3, 5, 2], neuron=neuron)  # type: ignore[arg-type]


# --------------------------------------------------------------------------------------------
# Input validation
# --------------------------------------------------------------------------------------------


@pytest.fixture
def net():
    return SpikingMLP([3, 4, 2])


@pytest.mark.parametrize("shape", [(4, 3), (3,), (2, 4, 1, 3)])
def test_wrong_ndim(net, shape):
    with pytest.raises(ValueError, match=r"spikes must have 3 dims") as info:
        net(torch.zeros(shape))
    assert "[T, B, N]" in str(info.value) and str(tuple(shape)) in str(info.value)


def test_wrong_feature_count(net):
    with pytest.raises(ValueError, match=r"spikes must have 3 features") as info:
        net(torch.zeros(2, 1, 5))
    assert "(2, 1, 5)" in str(info.value)


@pytest.mark.parametrize("dtype", [torch.int64, torch.uint8, torch.bool, torch.int32])
def test_non_float_dtype(net, dtype):
    with pytest.raises(TypeError, match=r"spikes must be a floating tensor") as info:
        net(torch.zeros(2, 1, 3, dtype=dtype))
    assert str(dtype) in str(info.value)


@pytest.mark.parametrize("value", [0.5, -1.0, 2.0, float("nan"), float("inf")])
def test_values_not_spikes(net, value):
    x = torch.zeros(2, 1, 3)
    x[1, 0, 2] = value
    with pytest.raises(ValueError, match=r"spikes must hold spikes, only 0.0 and 1.0"):
        net(x)


def test_check_inputs_false_skips_the_scan():
    net = SpikingMLP([3, 4, 2], check_inputs=False, backend="bptt")
    x = torch.full((2, 1, 3), 0.5)
    out = net(x)  # no scan: accepted
    assert out.shape == (2, 1, 2)
    # the structural checks still run
    with pytest.raises(ValueError, match="spikes"):
        net(torch.zeros(2, 1, 5))
    with pytest.raises(TypeError, match="spikes"):
        net(torch.zeros(2, 1, 3, dtype=torch.int64))
    # and can be switched back on
    net.check_inputs = True
    with pytest.raises(ValueError, match="only 0.0 and 1.0"):
        net(x)


@pytest.mark.parametrize("backend", BACKENDS)
def test_dtype_mismatch_with_network_named(backend):
    """Issue item 5 ("shapes and dtypes ... naming the argument"): float64 spikes into a float32
    network must fail with an error that names ``spikes`` and both dtypes, not torch's matmul error."""
    net = SpikingMLP([3, 4, 2], backend=backend)
    with pytest.raises((TypeError, ValueError), match="spikes") as info:
        net(torch.zeros(2, 1, 3, dtype=torch.float64))
    assert "float64" in str(info.value) and "float32" in str(info.value)


def test_not_a_tensor(net):
    with pytest.raises(TypeError, match="spikes must be a torch.Tensor"):
        net([[[0.0, 1.0, 0.0]]])


@pytest.mark.parametrize("shape", [(0, 2, 3), (2, 0, 3)])
def test_empty_or_t_below_one(net, shape):
    with pytest.raises(ValueError, match="spikes must not be empty"):
        net(torch.zeros(shape))


def test_requires_grad_input_accepted(net):
    x = spikes(3, 2, 3).requires_grad_(True)
    net.backend = "bptt"
    net(x).sum().backward()
    assert x.grad is not None and x.grad.shape == x.shape


# --------------------------------------------------------------------------------------------
# Constructor validation
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "sizes, error, fragment",
    [
        ([3, 0, 2], ValueError, "sizes[1]"),
        ([3, 4, -1], ValueError, "sizes[2]"),
        ([0, 4], ValueError, "sizes[0]"),
        ([3], ValueError, "sizes"),
        ([], ValueError, "sizes"),
        ([3.0, 4], TypeError, "sizes[0]"),
        ([3, True], TypeError, "sizes[1]"),
        ([3, "4"], TypeError, "sizes[1]"),
        ("34", TypeError, "sizes"),
        (34, TypeError, "sizes"),
        (None, TypeError, "sizes"),
    ],
)
def test_bad_sizes(sizes, error, fragment):
    with pytest.raises(error) as info:
        SpikingMLP(sizes)
    assert fragment in str(info.value)
    with pytest.raises(error) as info:
        mlp(sizes)
    assert fragment in str(info.value)


def test_sizes_too_short_message():
    with pytest.raises(ValueError, match=r"sizes must hold at least 2 sizes.*\[3\]"):
        SpikingMLP([3])


@pytest.mark.parametrize("backend", [42, None, 1.5, b"stbp"])
def test_bad_backend_type(backend):
    with pytest.raises(TypeError, match="backend") as info:
        SpikingMLP([3, 2], backend=backend)
    for name in BACKENDS:
        assert name in str(info.value)


def test_unknown_backend_name():
    with pytest.raises(ValueError, match="unknown backend 'stpb'") as info:
        SpikingMLP([3, 2], backend="stpb")
    for name in BACKENDS:
        assert name in str(info.value)


def test_backend_property_reports_what_was_given():
    net = SpikingMLP([3, 2], backend="slayer")
    assert net.backend == "slayer"
    net.backend = bptt_layer
    assert net.backend is bptt_layer
    assert "bptt_layer" in repr(net) or "function" in repr(net)


# --------------------------------------------------------------------------------------------
# The ANN mlp
# --------------------------------------------------------------------------------------------


def test_mlp_structure():
    net = mlp([21, 512, 512, 512, 4])
    kinds = [type(m) for m in net]
    assert kinds == [nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear, nn.ReLU, nn.Linear]
    linears = [m for m in net if isinstance(m, nn.Linear)]
    assert [(m.in_features, m.out_features) for m in linears] == [(21, 512), (512, 512), (512, 512), (512, 4)]
    params = list(net.parameters())
    assert [tuple(p.shape) for p in params] == [
        (512, 21), (512,), (512, 512), (512,), (512, 512), (512,), (4, 512), (4,)
    ]
    assert net(torch.zeros(5, 21)).shape == (5, 4)


def test_mlp_output_activation():
    net = mlp([3, 8, 2], output_activation=nn.Sigmoid())
    assert [type(m) for m in net] == [nn.Linear, nn.ReLU, nn.Linear, nn.Sigmoid]
    out = net(torch.randn(10, 3) * 100)
    assert bool(((out >= 0) & (out <= 1)).all())
    single = mlp([3, 2])
    assert [type(m) for m in single] == [nn.Linear]


def test_mlp_same_parameter_layout_as_spiking_mlp():
    sizes = [6, 9, 9, 3]
    ann, snn = mlp(sizes), SpikingMLP(sizes)
    assert [p.shape for p in ann.parameters()] == [p.shape for p in snn.parameters()]
