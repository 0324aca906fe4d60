"""Synaptic operations, MACs and energy: counts checked by hand, laws checked by hypothesis."""

from __future__ import annotations

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from spikerl import SpikingMLP, TSLIF, uniform_encode
from spikerl.deploy import HOROWITZ_45NM_ACCUMULATE_PJ, HOROWITZ_45NM_MAC_PJ, EnergyReport, ann_macs, energy_report

# Input spikes [T=3, B=2, 3], chosen by hand.
INPUT = torch.tensor(
    [
        [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],  # t = 0: observation 0, observation 1
        [[1.0, 1.0, 0.0], [1.0, 0.0, 1.0]],  # t = 1
        [[0.0, 0.0, 0.0], [1.0, 1.0, 1.0]],  # t = 2
    ]
)


def tiny_net() -> SpikingMLP:
    """[3, 2, 1] without memory (δc = δv = 0), so each step's spikes follow from that step's input.

    Layer 1: neuron 0 copies input 0; neuron 1 fires iff input 1 or input 2 fires (1 − 0.5 > 0).
    Layer 2: fires iff both layer-1 neurons fire (2 − 1 = 1 > 0.5; one alone gives 0, not > 0.5).
    """
    net = SpikingMLP([3, 2, 1], neuron=TSLIF(0.0, 0.0, 0.5))
    with torch.no_grad():
        net.layers[0].weight.copy_(torch.tensor([[1.0, 0.0, 0.0], [0.0, 1.0, 1.0]]))
        net.layers[0].bias.zero_()
        net.layers[1].weight.copy_(torch.tensor([[1.0, 1.0]]))
        net.layers[1].bias.fill_(-1.0)
    return net


def test_the_hand_derived_spikes_are_the_network_spikes():
    hidden, out = tiny_net().layer_spikes(INPUT)
    expected_hidden = torch.tensor([[[1.0, 0.0], [0.0, 1.0]], [[1.0, 1.0], [1.0, 1.0]], [[0.0, 0.0], [1.0, 1.0]]])
    expected_out = torch.tensor([[[0.0], [0.0]], [[1.0], [1.0]], [[0.0], [1.0]]])
    assert torch.equal(hidden, expected_hidden) and torch.equal(out, expected_out)


def test_sop_and_mac_counts_by_hand():
    report = energy_report(tiny_net(), INPUT)
    first, second = report.layers
    # layer 1 receives the 9 encoder spikes (3 + 6), i.e. 4.5 per observation, each to 2 neurons
    assert (first.fan_in, first.fan_out) == (3, 2)
    assert first.input_spikes == 4.5 and first.sops == 9.0 and first.macs == 6
    # layer 2 receives the 8 hidden spikes (3 + 5), 4 per observation, each to 1 neuron
    assert second.input_spikes == 4.0 and second.sops == 4.0 and second.macs == 2
    assert report.sops == 13.0 and report.macs == 8
    # rates: spikes / (T · width · B)
    assert first.input_rate == 9 / 18 and first.firing_rate == 8 / 12
    assert second.input_rate == 8 / 12 and second.firing_rate == 3 / 6
    assert report.time_steps == 3 and report.observations == 2
    # energy with Horowitz's 45 nm figures
    assert report.snn_energy_pj == pytest.approx(13 * 0.9)
    assert report.ann_energy_pj == pytest.approx(8 * 4.6)
    assert report.energy_ratio == pytest.approx(8 * 4.6 / (13 * 0.9))


def test_energy_figures_can_be_overridden():
    report = energy_report(tiny_net(), INPUT, pj_per_sop=0.03, pj_per_mac=1.0)
    assert (report.pj_per_sop, report.pj_per_mac) == (0.03, 1.0)
    assert report.snn_energy_pj == pytest.approx(13 * 0.03) and report.ann_energy_pj == 8.0
    assert (HOROWITZ_45NM_ACCUMULATE_PJ, HOROWITZ_45NM_MAC_PJ) == (0.9, 4.6)


def test_table_lists_layers_totals_and_energy():
    table = energy_report(tiny_net(), INPUT).table()
    lines = table.splitlines()
    assert "mean over 2 observations" in lines[0] and "T = 3" in lines[0]
    assert any(line.split()[:4] == ["1", "3", "->", "2"] for line in lines)
    total = next(line for line in lines if line.strip().startswith("total"))
    assert total.split()[1:] == ["13.0", "8"]
    assert "SNN 1.17e-05 µJ" in table and "ANN 3.68e-05 µJ" in table and "ANN/SNN = 3.15" in table


def test_a_silent_network_costs_nothing():
    report = energy_report(tiny_net(), torch.zeros(4, 1, 3))
    assert report.sops == 0.0 and report.energy_ratio == float("inf")
    assert "inf" in report.table()


def test_report_is_frozen():
    report = energy_report(tiny_net(), INPUT)
    assert isinstance(report, EnergyReport)
    with pytest.raises(AttributeError):
        report.time_steps = 5  # type: ignore[misc]


def test_ann_macs_of_the_paper_actor():
    assert ann_macs([21, 512, 512, 512, 4]) == [21 * 512, 512 * 512, 512 * 512, 512 * 4]
    assert sum(ann_macs([21, 512, 512, 512, 4])) == 537_088


@settings(max_examples=25, deadline=None)
@given(
    st.lists(st.integers(1, 8), min_size=2, max_size=4),
    st.integers(1, 6),
    st.integers(1, 4),
    st.floats(0.0, 1.0),
    st.integers(0, 2**31 - 1),
)
def test_counts_obey_their_definition_and_bounds(sizes, time_steps, batch, rate, seed):
    generator = torch.Generator().manual_seed(seed)
    net = SpikingMLP(sizes, neuron=TSLIF(0.5, 0.75, 0.3))
    with torch.no_grad():
        for layer in net.layers:
            layer.weight.normal_(0.0, 1.0, generator=generator)
    spikes = uniform_encode(torch.full((batch, sizes[0]), rate), time_steps, generator)
    report = energy_report(net, spikes)
    received = [spikes] + net.layer_spikes(spikes)[:-1]
    for layer, inputs, fan_in, fan_out in zip(report.layers, received, sizes[:-1], sizes[1:]):
        assert layer.sops == inputs.sum().item() * fan_out / batch
        # every input can spike at most once per step: at most T MACs' worth of SOPs
        assert 0.0 <= layer.sops <= time_steps * layer.macs
        assert layer.macs == fan_in * fan_out
        assert 0.0 <= layer.firing_rate <= 1.0 and 0.0 <= layer.input_rate <= 1.0
    # per inference: repeating the batch changes nothing
    doubled = energy_report(net, torch.cat([spikes, spikes], dim=1))
    assert [l.sops for l in doubled.layers] == [l.sops for l in report.layers]
    assert doubled.observations == 2 * batch


@pytest.mark.parametrize(
    "kwargs, error, message",
    [
        ({"spikes": torch.zeros(3, 2, 4)}, ValueError, "spikes must have 3 features"),
        ({"spikes": torch.full((3, 2, 3), 0.5)}, ValueError, "spikes must hold spikes"),
        ({"spikes": torch.zeros(2, 3)}, ValueError, r"spikes must have 3 dims"),
        ({"pj_per_sop": 0.0}, ValueError, "pj_per_sop"),
        ({"pj_per_mac": -1.0}, ValueError, "pj_per_mac"),
    ],
)
def test_bad_arguments_are_refused(kwargs, error, message):
    arguments = {"net": tiny_net(), "spikes": INPUT, **kwargs}
    with pytest.raises(error, match=message):
        energy_report(**arguments)


def test_only_a_spiking_mlp_is_accepted():
    with pytest.raises(TypeError, match="SpikingMLP"):
        energy_report(torch.nn.Linear(3, 1), INPUT)
