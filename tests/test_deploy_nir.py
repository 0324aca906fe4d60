"""NIR export/import of a SpikingMLP: exact round trip, an independent simulation, every refusal."""

from __future__ import annotations

import os
import tempfile

import nir
import numpy as np
import pytest
import torch
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from spikerl import BoxActionMap, BoxNormalizer, PopulationNormalizer, RunningNormalizer, SpikingMLP, TSLIF
from spikerl.deploy import (
    UnsupportedGraphError,
    check_metadata,
    deployment_metadata,
    from_nir,
    load_nir,
    nir_metadata,
    save_nir,
    to_nir,
)

BACKENDS = ("bptt", "slayer", "stbp")  # the eager backends; compiled ones are tested in test_compiled.py
SETTINGS = settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow])

decays = st.one_of(st.just(0.0), st.floats(0.0, 0.999, allow_subnormal=False))
neurons = st.builds(TSLIF, decays, decays, st.floats(0.05, 2.0))


def random_net(sizes, neuron, seed: int, dtype=torch.float32, backend: str = "stbp") -> SpikingMLP:
    """A network whose layers spike at moderate rates for inputs of rate ~0.5."""
    generator = torch.Generator().manual_seed(seed)
    net = SpikingMLP(sizes, neuron=neuron, backend=backend).to(dtype)
    with torch.no_grad():
        for layer in net.layers:
            layer.weight.copy_(torch.randn(layer.weight.shape, generator=generator, dtype=dtype) * 1.5 / layer.in_features**0.5)
            layer.bias.copy_(torch.randn(layer.bias.shape, generator=generator, dtype=dtype) * 0.2)
    return net


def random_spikes(time_steps: int, batch: int, width: int, seed: int, dtype=torch.float32) -> torch.Tensor:
    generator = torch.Generator().manual_seed(seed + 1)
    return (torch.rand(time_steps, batch, width, generator=generator) < 0.5).to(dtype)


def write_and_read(graph: nir.NIRGraph) -> nir.NIRGraph:
    with tempfile.TemporaryDirectory() as folder:
        path = os.path.join(folder, "actor.nir")
        nir.write(path, graph)
        return nir.read(path)


@st.composite
def networks(draw):
    layers = draw(st.integers(1, 3))
    sizes = draw(st.lists(st.integers(1, 6), min_size=layers + 1, max_size=layers + 1))
    neuron = draw(st.one_of(neurons, st.lists(neurons, min_size=layers, max_size=layers)))
    return sizes, neuron


# ---------------------------------------------------------------------------------------------
# round trip


@SETTINGS
@given(
    networks(),
    st.sampled_from([1e-3, 2.5e-4, 0.37, 1.0]),
    st.integers(1, 6),
    st.integers(1, 3),
    st.integers(0, 2**31 - 1),
)
def test_round_trip_reproduces_parameters_and_spikes_for_every_backend(net_spec, dt, time_steps, batch, seed):
    sizes, neuron = net_spec
    original = random_net(sizes, neuron, seed)
    restored = from_nir(write_and_read(to_nir(original, dt=dt)))

    assert restored.sizes == original.sizes
    for a, b in zip(original.neurons, restored.neurons):
        # exact, not approximately: the decays come back bit for bit
        assert (a.decay_current, a.decay_voltage, a.threshold) == (b.decay_current, b.decay_voltage, b.threshold)
    for (name, p), (name_r, q) in zip(original.named_parameters(), restored.named_parameters()):
        assert name == name_r and p.dtype == q.dtype and torch.equal(p, q)

    spikes = random_spikes(time_steps, batch, sizes[0], seed)
    for backend in BACKENDS:
        original.backend = restored.backend = backend
        assert torch.equal(original(spikes), restored(spikes))


@pytest.mark.parametrize("backend", BACKENDS)
def test_save_and_load_through_a_file_with_each_backend(tmp_path, backend):
    original = random_net([5, 7, 3], TSLIF(0.3, 0.8, 0.4), seed=3, backend=backend)
    path = tmp_path / "actor.nir"
    save_nir(original, path, dt=1e-3)
    restored = load_nir(path, backend=backend)
    assert restored.backend == backend
    spikes = random_spikes(8, 4, 5, seed=3)
    assert torch.equal(original(spikes), restored(spikes))


def test_graph_does_not_depend_on_the_backend():
    graphs = [to_nir(random_net([4, 3, 2], TSLIF(), seed=0, backend=b)) for b in BACKENDS]
    for graph in graphs[1:]:
        assert list(graph.nodes) == list(graphs[0].nodes) and graph.edges == graphs[0].edges
        for name, node in graph.nodes.items():
            for key, value in node.to_dict().items():
                if isinstance(value, np.ndarray):
                    assert np.array_equal(value, graphs[0].nodes[name].to_dict()[key])


def test_float64_network_keeps_its_dtype():
    original = random_net([3, 4, 2], TSLIF(0.2, 0.6, 0.3), seed=5, dtype=torch.float64)
    restored = from_nir(write_and_read(to_nir(original)))
    assert all(p.dtype == torch.float64 for p in restored.parameters())
    spikes = random_spikes(5, 2, 3, seed=5, dtype=torch.float64)
    assert torch.equal(original(spikes), restored(spikes))


# ---------------------------------------------------------------------------------------------
# the exported graph and its mapping


def test_exported_graph_is_the_documented_chain_with_the_exact_mapping():
    dt = 1e-3
    net = random_net([4, 6, 2], [TSLIF(0.5, 0.75, 0.5), TSLIF(0.0, 0.25, 0.8)], seed=1)
    graph = to_nir(net, dt=dt)
    assert list(graph.nodes) == ["input", "fc1", "lif1", "fc2", "lif2", "output"]
    assert graph.edges == [("input", "fc1"), ("fc1", "lif1"), ("lif1", "fc2"), ("fc2", "lif2"), ("lif2", "output")]
    assert isinstance(graph.nodes["fc1"], nir.Affine) and isinstance(graph.nodes["fc2"], nir.Affine)
    assert np.array_equal(graph.nodes["fc1"].weight, net.layers[0].weight.detach().numpy())
    assert np.array_equal(graph.nodes["fc1"].bias, net.layers[0].bias.detach().numpy())

    cuba = graph.nodes["lif1"]
    assert isinstance(cuba, nir.CubaLIF)
    np.testing.assert_allclose(cuba.tau_syn, dt / 0.5, rtol=1e-15)
    np.testing.assert_allclose(cuba.tau_mem, dt / 0.25, rtol=1e-15)
    np.testing.assert_allclose(cuba.r, 4.0, rtol=1e-15)
    np.testing.assert_allclose(cuba.w_in, 2.0, rtol=1e-15)
    assert (cuba.v_leak == 0).all() and (cuba.v_reset == 0).all() and (cuba.v_threshold == 0.5).all()
    assert cuba.tau_syn.shape == (6,)

    # δc = 0 exports as a plain LIF
    lif = graph.nodes["lif2"]
    assert isinstance(lif, nir.LIF)
    np.testing.assert_allclose(lif.tau, dt / 0.75, rtol=1e-15)
    np.testing.assert_allclose(lif.r, 1 / 0.75, rtol=1e-15)
    assert (lif.v_threshold == 0.8).all() and (lif.v_leak == 0).all() and (lif.v_reset == 0).all()

    assert graph.metadata["dt"] == dt
    assert graph.metadata["spikerl"]["sizes"] == [4, 6, 2]
    assert "current" in graph.metadata["spikerl"]["update_order"]


def simulate_nir_graph(graph: nir.NIRGraph, spikes: np.ndarray, dt: float) -> tuple[np.ndarray, float]:
    """Forward-Euler simulation of a NIR chain from NIR's own equations, in numpy.

    CubaLIF: τ_syn İ = −I + w_in S; τ_mem v̇ = (v_leak − v) + r I; z = [v > v_threshold]; v ← v_reset.
    LIF:     τ v̇ = (v_leak − v) + r S; the same spike and reset. Affine: y = W x + b.
    Per step: current first, then voltage (from the reset voltage of the step before), then spike.
    Returns the output spikes and the smallest |v − v_threshold| seen (how close a tie came).
    """
    successors = dict(graph.edges)
    name = next(n for n, node in graph.nodes.items() if isinstance(node, nir.Input))
    x = spikes.astype(np.float64)
    closest = np.inf
    while name in successors:
        name = successors[name]
        node = graph.nodes[name]
        if isinstance(node, nir.Affine):
            x = x @ node.weight.astype(np.float64).T + node.bias.astype(np.float64)
        elif isinstance(node, (nir.CubaLIF, nir.LIF)):
            cuba = isinstance(node, nir.CubaLIF)
            current = np.zeros(x.shape[1:])
            voltage = np.zeros(x.shape[1:])
            out = np.zeros_like(x)
            tau_mem = node.tau_mem if cuba else node.tau
            for t in range(x.shape[0]):
                if cuba:
                    current = current + dt / node.tau_syn * (-current + node.w_in * x[t])
                else:
                    current = x[t]
                voltage = voltage + dt / tau_mem * (node.v_leak - voltage + node.r * current)
                closest = min(closest, float(np.abs(voltage - node.v_threshold).min()))
                fired = voltage > node.v_threshold
                out[t] = fired
                voltage = np.where(fired, node.v_reset, voltage)
            x = out
        elif isinstance(node, nir.Output):
            break
        else:  # pragma: no cover - to_nir writes nothing else
            raise AssertionError(f"unexpected node {name}")
    return x, closest


@SETTINGS
@given(networks(), st.sampled_from([1e-3, 0.05, 1.0]), st.integers(1, 8), st.integers(1, 3), st.integers(0, 2**31 - 1))
def test_independent_euler_simulation_of_the_exported_graph_reproduces_the_spikes(net_spec, dt, time_steps, batch, seed):
    sizes, neuron = net_spec
    # float64 on both sides: the two computations round differently, and only a voltage within
    # rounding distance of the threshold could then spike in one and not the other
    net = random_net(sizes, neuron, seed, dtype=torch.float64)
    spikes = random_spikes(time_steps, batch, sizes[0], seed, dtype=torch.float64)
    graph = write_and_read(to_nir(net, dt=dt))
    simulated, closest = simulate_nir_graph(graph, spikes.numpy(), dt)
    assume(closest > 1e-9)
    assert np.array_equal(simulated, net(spikes).detach().numpy())


def test_independent_simulation_agrees_with_a_float32_network_on_a_policy_sized_net():
    net = random_net([21, 64, 64, 4], TSLIF(), seed=11)
    spikes = random_spikes(10, 16, 21, seed=11)
    simulated, closest = simulate_nir_graph(to_nir(net), spikes.numpy(), 1e-3)
    assert closest > 1e-5  # far from float32 rounding, so the comparison is meaningful
    assert np.array_equal(simulated, net(spikes).detach().numpy())
    assert simulated.sum() > 0


# ---------------------------------------------------------------------------------------------
# metadata


class ScaledMap:
    """An action map of a user's own: it describes itself through ``metadata()``."""

    channels = 2

    def metadata(self) -> dict:
        return {"name": "scaled", "gain": 2.0, "channels": self.channels}


def test_deployment_metadata_survives_write_and_read(tmp_path):
    metadata = deployment_metadata(10, normalizer=BoxNormalizer([-1.0, 0.0], [1.0, 2.0]), action_map=ScaledMap())
    metadata["world"] = {"name": "eval-1", "seeds": [1, 2, 3], "tags": ["a", "b"], "flying": True, "scale": [1, 2.5]}
    net = random_net([3, 4, 4], TSLIF(), seed=0)
    graph = save_nir(net, tmp_path / "actor.nir", dt=2e-3, metadata=metadata)
    stored = nir_metadata(tmp_path / "actor.nir")
    assert stored == graph.metadata
    assert stored["dt"] == 2e-3 and stored["time_steps"] == 10
    assert stored["encoding"]["name"] == "uniform" and stored["decoding"]["name"] == "rate"
    assert stored["encoding"]["normalizer"]["low"] == [-1.0, 0.0]
    assert stored["action_map"] == {"name": "scaled", "gain": 2.0, "channels": 2}
    assert stored["world"]["flying"] is True and stored["world"]["tags"] == ["a", "b"]
    assert stored["world"]["scale"] == [1.0, 2.5]  # a mixed list is stored as floats, as HDF5 would
    # dt is taken from the metadata
    assert load_nir(tmp_path / "actor.nir").neurons == net.neurons


def test_population_coding_metadata_survives_write_and_read_and_recomputes_the_code(tmp_path):
    normalizer = PopulationNormalizer([-1.0, 0.0, 2.0], [1.0, 4.0, 3.0], size=5)
    metadata = deployment_metadata(5, normalizer=normalizer, action_map=ScaledMap())
    save_nir(random_net([15, 4], TSLIF(), seed=0), tmp_path / "actor.nir", metadata=metadata)
    stored = nir_metadata(tmp_path / "actor.nir")["encoding"]["normalizer"]
    assert stored["name"] == "population" and stored["channels"] == 15 and stored["fields_per_dim"] == 5
    # a deployment recomputes the code from the record alone, as its equation says
    x = np.array([[0.3, 1.0, 2.9]])
    k = stored["fields_per_dim"]
    centres, sigma = np.asarray(stored["centres"]).reshape(-1, k), np.asarray(stored["sigma"])[:, None]
    np.testing.assert_allclose(np.exp(-0.5 * ((x[0][:, None] - centres) / sigma) ** 2).flatten(),
                               normalizer(x).numpy()[0], rtol=1e-6)


def test_running_normalizer_metadata_holds_its_statistics_and_recomputes_the_code(tmp_path):
    normalizer = RunningNormalizer(2, clip=3.0)
    normalizer.update(np.random.default_rng(0).normal([5.0, -40.0], [2.0, 9.0], (200, 2)))
    save_nir(random_net([4, 3], TSLIF(), seed=0), tmp_path / "actor.nir",
             metadata=deployment_metadata(5, normalizer=normalizer, action_map=ScaledMap()))
    stored = nir_metadata(tmp_path / "actor.nir")["encoding"]["normalizer"]
    assert stored["name"] == "running" and stored["code"]["name"] == "box" and stored["code"]["high"] == [3.0, 3.0]
    x = np.array([[9.0, -41.0], [-100.0, 0.0]])
    z = np.clip((x - np.asarray(stored["mean"])) / np.asarray(stored["std"]), -stored["clip"], stored["clip"])
    recomputed = np.stack([np.maximum(z, 0), np.maximum(-z, 0)], -1).reshape(2, -1) / stored["clip"]
    np.testing.assert_allclose(recomputed, normalizer(x).numpy(), rtol=1e-6)


def test_box_action_map_metadata():
    metadata = deployment_metadata(5, action_map=BoxActionMap([-2.0], [2.0]))
    assert metadata["action_map"]["name"] == "box" and metadata["action_map"]["low"] == [-2.0]
    assert metadata["action_map"]["channels"] == 2


@pytest.mark.parametrize(
    "metadata, message",
    [
        ({"x": None}, r"metadata\['x'\] must be a str"),
        ({"x": [[1, 2]]}, r"flat list"),
        ({"x": [1, "a"]}, r"one kind"),
        ({"a/b": 1}, r"without '/'"),
        ({"x": 2**70}, r"64 bits"),
        ({"dt": 0.5}, r"metadata\['dt'\] is written by to_nir"),
        ({"spikerl": {"format": "other"}}, r"metadata\['spikerl'\] is written by to_nir"),
        ("T=5", r"metadata must be a dict"),
    ],
)
def test_export_refuses_metadata_nir_cannot_store(metadata, message):
    with pytest.raises((TypeError, ValueError), match=message):
        to_nir(random_net([2, 2], TSLIF(), seed=0), dt=1e-3, metadata=metadata)


def test_reexport_with_the_read_metadata_is_accepted():
    graph = write_and_read(to_nir(random_net([2, 3], TSLIF(), seed=0), metadata=deployment_metadata(5)))
    again = to_nir(from_nir(graph), metadata=nir_metadata(graph))
    assert again.metadata == nir_metadata(graph)


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"time_steps": 0}, ValueError, "time_steps"),
        ({"time_steps": 5, "normalizer": [0, 1]}, TypeError, "normalizer"),
        ({"time_steps": 5, "action_map": object()}, TypeError, "action_map"),
    ],
)
def test_deployment_metadata_refuses_bad_arguments(kwargs, error, message):
    with pytest.raises(error, match=message):
        deployment_metadata(**kwargs)


def test_check_metadata_converts_numpy_values():
    checked = check_metadata({"a": np.float32(0.5), "b": np.arange(3), "c": np.bool_(True)})
    assert checked == {"a": 0.5, "b": [0, 1, 2], "c": True} and type(checked["c"]) is bool


@pytest.mark.parametrize("dt", [0.0, -1e-3, float("nan"), float("inf"), True, "1ms"])
def test_export_refuses_bad_dt(dt):
    with pytest.raises((TypeError, ValueError), match="dt"):
        to_nir(random_net([2, 2], TSLIF(), seed=0), dt=dt)


def test_export_refuses_what_is_not_a_spiking_mlp():
    with pytest.raises(TypeError, match="SpikingMLP"):
        to_nir(torch.nn.Linear(2, 2))


# ---------------------------------------------------------------------------------------------
# import: what is accepted beyond spikerl's own graphs


def exported(sizes=(3, 4, 2), neuron=TSLIF(0.5, 0.75, 0.5), dt=1e-3) -> nir.NIRGraph:
    return to_nir(random_net(list(sizes), neuron, seed=2), dt=dt)


def rebuilt(graph: nir.NIRGraph, nodes=None, edges=None, metadata=None) -> nir.NIRGraph:
    """A copy of ``graph`` with nodes replaced/added, edges replaced, no NIR type check."""
    all_nodes = dict(graph.nodes)
    all_nodes.update(nodes or {})
    return nir.NIRGraph(
        nodes={k: v for k, v in all_nodes.items() if v is not None},
        edges=list(graph.edges) if edges is None else edges,
        metadata=dict(graph.metadata) if metadata is None else metadata,
        type_check=False,
    )


def cuba(size=4, tau_syn=2e-3, tau_mem=4e-3, r=None, w_in=None, v_leak=0.0, v_reset=0.0, v_threshold=0.5, dt=1e-3, metadata=None):
    full = lambda v: np.broadcast_to(np.asarray(v, dtype=np.float64), (size,)).copy()  # noqa: E731
    return nir.CubaLIF(
        tau_syn=full(tau_syn),
        tau_mem=full(tau_mem),
        r=full(np.asarray(tau_mem) / dt if r is None else r),
        v_leak=full(v_leak),
        v_threshold=full(v_threshold),
        v_reset=full(v_reset),
        w_in=full(np.asarray(tau_syn) / dt if w_in is None else w_in),
        metadata=metadata or {},
    )


def test_graph_from_another_tool_without_hints_maps_back_to_the_decays():
    graph = exported()
    for name in ("lif1", "lif2"):
        graph.nodes[name].metadata = {}
    net = from_nir(graph)
    assert net.neurons[0].decay_current == pytest.approx(0.5, abs=1e-15)
    assert net.neurons[0].decay_voltage == pytest.approx(0.75, abs=1e-15)


def test_a_decay_that_its_time_constant_cannot_give_back_exactly_still_round_trips():
    dt = 1e-3
    assert 1 - dt / (dt / (1 - 0.1)) != 0.1  # why the node carries the exact δ
    graph = write_and_read(to_nir(random_net([2, 3], TSLIF(0.1, 0.2, 0.5), seed=0), dt=dt))
    assert from_nir(graph).neurons[0] == TSLIF(0.1, 0.2, 0.5)


def test_a_stale_decay_hint_is_ignored_in_favour_of_the_time_constant():
    graph = exported()
    # another tool changed τ_mem (and r with it) but left spikerl's hint behind
    graph = rebuilt(graph, nodes={"lif1": cuba(tau_mem=1e-3 / 0.5, metadata=graph.nodes["lif1"].metadata)})
    assert from_nir(graph).neurons[0].decay_voltage == pytest.approx(0.5, abs=1e-15)


def test_linear_node_scalar_parameters_and_tolerated_gain():
    dt = 1e-3
    graph = exported()
    weight = graph.nodes["fc1"].weight
    scalar_lif = nir.LIF(
        tau=np.array(dt / 0.25), r=np.array(0.25**-1 * (1 + 1e-9)), v_leak=np.array(0.0), v_threshold=np.array(0.5), v_reset=np.array(0.0)
    )
    graph = rebuilt(graph, nodes={"fc1": nir.Linear(weight=weight), "lif1": scalar_lif})
    net = from_nir(graph)
    assert torch.equal(net.layers[0].bias, torch.zeros(4))
    assert net.neurons[0] == TSLIF(0.0, 0.75, 0.5)


def test_dt_argument_is_used_when_the_graph_has_none():
    graph = exported(dt=0.5)
    graph = rebuilt(graph, metadata={})
    assert from_nir(graph, dt=0.5).neurons[0].decay_current == 0.5
    with pytest.raises(UnsupportedGraphError, match="no 'dt'"):
        from_nir(graph)


def test_dtype_argument_converts():
    net = from_nir(exported(), dtype=torch.float64)
    assert all(p.dtype == torch.float64 for p in net.parameters())


# ---------------------------------------------------------------------------------------------
# import: every refusal


def refusal_cases():
    g = exported()
    w1, b1 = g.nodes["fc1"].weight, g.nodes["fc1"].bias
    t = "lif1"
    yield "other node type", rebuilt(g, nodes={t: nir.LI(tau=np.full(4, 2e-3), r=np.ones(4), v_leak=np.zeros(4))}), r"node 'lif1' \(LI\): node type not supported"
    yield "nested graph", rebuilt(g, nodes={t: exported((4, 4))}), r"node 'lif1' \(NIRGraph\): nested graphs"
    yield "recurrent edge", rebuilt(g, edges=g.edges + [("lif1", "fc1")]), r"recurrent edge \('lif1' -> 'fc1'\)"
    yield "self loop", rebuilt(g, edges=g.edges + [("lif2", "lif2")]), r"recurrent edge \('lif2' -> 'lif2'\)"
    yield "branch", rebuilt(g, edges=g.edges + [("lif1", "output")]), r"node 'lif1' \(CubaLIF\): branches to \['fc2', 'output'\]"
    yield "merge", rebuilt(g, nodes={"extra": nir.Affine(weight=w1, bias=b1)}, edges=g.edges + [("extra", "lif1")]), r"node 'lif1' \(CubaLIF\): merges inputs from \['fc1', 'extra'\]"
    yield "stray node", rebuilt(g, nodes={"extra": nir.Affine(weight=w1, bias=b1)}), r"node 'extra' \(Affine\): not on the chain"
    yield "chain ends early", rebuilt(g, edges=g.edges[:-1]), r"node 'lif2' \(CubaLIF\): the chain from 'input' ends here"
    yield "unknown edge end", rebuilt(g, edges=g.edges + [("lif2", "ghost")]), r"edge \('lif2', 'ghost'\) names node 'ghost'"
    yield "no input", rebuilt(g, nodes={"input": None}, edges=g.edges[1:]), r"exactly one Input"
    yield "two affines in a row", rebuilt(g, nodes={t: nir.Affine(weight=np.eye(4, dtype=np.float32), bias=np.zeros(4, np.float32))}), r"node 'lif1' \(Affine\): expected a CubaLIF or LIF node after 'fc1'"
    yield "neuron after input", rebuilt(g, nodes={"fc1": cuba(size=3)}), r"node 'fc1' \(CubaLIF\): expected an Affine or Linear node after 'input'"
    yield "no neuron at the end", rebuilt(g, nodes={"lif2": None}, edges=g.edges[:-2] + [("fc2", "output")]), r"node 'fc2' \(Affine\): is followed by the Output"
    yield "empty graph", rebuilt(g, nodes={k: None for k in ("fc1", "lif1", "fc2", "lif2")}, edges=[("input", "output")]), r"no layers"
    yield "weight does not chain", rebuilt(g, nodes={"fc2": nir.Affine(weight=np.ones((2, 5), np.float32), bias=np.zeros(2, np.float32))}), r"node 'fc2' \(Affine\): weight takes 5 inputs but 'lif1' gives 4"
    yield "input width", rebuilt(g, nodes={"input": nir.Input(input_type=np.array([7]))}), r"node 'fc1' \(Affine\): weight takes 3 inputs but 'input' gives 7"
    yield "input not 1-D", rebuilt(g, nodes={"input": nir.Input(input_type=np.array([1, 3]))}), r"node 'input' \(Input\): input shape must be one-dimensional"
    yield "output width", rebuilt(g, nodes={"output": nir.Output(output_type=np.array([9]))}), r"node 'output' \(Output\): output shape \(9,\)"
    yield "bias shape", rebuilt(g, nodes={"fc1": nir.Affine(weight=w1, bias=np.zeros(3, np.float32))}), r"node 'fc1' \(Affine\): bias must have shape \(4,\)"
    yield "weight not a matrix", rebuilt(g, nodes={"fc1": nir.Affine(weight=np.ones((4, 3, 1), np.float32), bias=b1)}), r"node 'fc1' \(Affine\): weight must be a matrix"
    yield "non-finite weight", rebuilt(g, nodes={"fc1": nir.Affine(weight=np.full((4, 3), np.nan, np.float32), bias=b1)}), r"node 'fc1' \(Affine\): weight must be finite"
    yield "mixed dtypes", rebuilt(g, nodes={"fc1": nir.Affine(weight=w1.astype(np.float64), bias=b1)}), r"share one floating dtype.*fc1.weight: float64"
    yield "tau below dt", rebuilt(g, nodes={t: cuba(tau_syn=0.5e-3)}), r"node 'lif1' \(CubaLIF\): tau_syn = 0.0005 at dt = 0.001 maps to decay .* outside \[0, 1\)"
    yield "tau maps to decay 1", rebuilt(g, nodes={t: cuba(tau_mem=1e300, r=1e303)}), r"node 'lif1' \(CubaLIF\): tau_mem = 1e\+300 .* decay 1 - dt/tau_mem = 1.0, outside \[0, 1\)"
    yield "tau not positive", rebuilt(g, nodes={t: cuba(tau_mem=-2e-3)}), r"node 'lif1' \(CubaLIF\): tau_mem = -0.002 must be > 0"
    yield "tau infinite", rebuilt(g, nodes={t: cuba(tau_mem=np.inf, r=1.0)}), r"node 'lif1' \(CubaLIF\): tau_mem must be finite"
    yield "v_leak", rebuilt(g, nodes={t: cuba(v_leak=0.1)}), r"node 'lif1' \(CubaLIF\): v_leak must be 0"
    yield "v_reset", rebuilt(g, nodes={t: cuba(v_reset=-0.2)}), r"node 'lif1' \(CubaLIF\): v_reset must be 0"
    yield "r off the mapping", rebuilt(g, nodes={t: cuba(r=1.0)}), r"node 'lif1' \(CubaLIF\): r = 1.0 is inconsistent .* r = tau_mem/dt = 4.0"
    yield "w_in off the mapping", rebuilt(g, nodes={t: cuba(w_in=1.0)}), r"node 'lif1' \(CubaLIF\): w_in = 1.0 is inconsistent .* w_in = tau_syn/dt = 2.0"
    lif = nir.LIF(tau=np.full(4, 2e-3), r=np.ones(4), v_leak=np.zeros(4), v_threshold=np.full(4, 0.5), v_reset=np.zeros(4))
    yield "LIF r off the mapping", rebuilt(g, nodes={t: lif}), r"node 'lif1' \(LIF\): r = 1.0 is inconsistent .* r = tau/dt = 2.0"
    yield "per-neuron tau", rebuilt(g, nodes={t: cuba(tau_mem=[4e-3, 4e-3, 5e-3, 4e-3], r=[4.0, 4.0, 5.0, 4.0])}), r"node 'lif1' \(CubaLIF\): tau_mem differs between neurons of the layer"
    yield "per-neuron threshold", rebuilt(g, nodes={t: cuba(v_threshold=[0.5, 0.6, 0.5, 0.5])}), r"node 'lif1' \(CubaLIF\): v_threshold differs between neurons"
    yield "threshold not positive", rebuilt(g, nodes={t: cuba(v_threshold=0.0)}), r"node 'lif1' \(CubaLIF\): v_threshold = 0.0 must be > 0"
    yield "neuron width", rebuilt(g, nodes={t: cuba(size=5)}), r"node 'lif1' \(CubaLIF\): \w+ must be a scalar or have shape \(4,\)"


CASES = list(refusal_cases())


@pytest.mark.parametrize("graph, message", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_import_refuses_graphs_a_spiking_mlp_cannot_represent(graph, message):
    with pytest.raises(UnsupportedGraphError, match=message):
        from_nir(graph)


def test_import_refusals_survive_a_file(tmp_path):
    graph = rebuilt(exported(), nodes={"lif1": cuba(v_leak=0.1)})
    nir.write(tmp_path / "bad.nir", graph)
    with pytest.raises(UnsupportedGraphError, match=r"node 'lif1' \(CubaLIF\): v_leak must be 0"):
        load_nir(tmp_path / "bad.nir")


def test_import_refuses_a_dt_that_disagrees_with_the_graph_and_bad_arguments():
    graph = exported(dt=1e-3)
    with pytest.raises(ValueError, match=r"dt = 0.002 disagrees with the graph's metadata dt = 0.001"):
        from_nir(graph, dt=2e-3)
    with pytest.raises(ValueError, match="dt"):
        from_nir(graph, dt=-1.0)
    with pytest.raises(UnsupportedGraphError, match="metadata 'dt' must be a finite number"):
        from_nir(rebuilt(graph, metadata={"dt": "fast"}))
    with pytest.raises(TypeError, match="nir.NIRGraph"):
        from_nir({"nodes": {}})
    with pytest.raises(TypeError, match="dtype"):
        from_nir(graph, dtype=torch.int32)
    with pytest.raises(ValueError, match="unknown backend"):
        from_nir(graph, backend="loihi")
