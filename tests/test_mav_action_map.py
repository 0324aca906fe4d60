"""The paper's eq. 7 action map, which the MAV task registers as a checkpoint coding."""

import json

import numpy as np
import pytest
import torch
from spikerl.coding import coding_from_spec, coding_spec
from spikerl.deploy import deployment_metadata

from mav_nav.task.action_map import NeuroPlannerVelocityMap

F64 = torch.float64


def velocity(*a):
    return NeuroPlannerVelocityMap()(torch.tensor([a], dtype=F64))[0].tolist()


@pytest.mark.parametrize(
    "rates, expected",
    [
        ((0, 0, 0, 0), (0.05, 0.0, 0.0)),
        ((1, 1, 0, 0), (0.5, 0.0, 0.0)),
        ((0, 1, 0, 0), (0.275, 1.8, 0.0)),
        ((1, 0, 0, 0), (0.275, -1.8, 0.0)),
        ((0, 0, 0, 1), (0.05, 0.0, 0.18)),
        ((0, 0, 1, 0), (0.05, 0.0, -0.18)),
        ((0, 0, 1, 1), (0.05, 0.0, 0.0)),
        ((1, 1, 1, 1), (0.5, 0.0, 0.0)),
        ((0.5, 0.25, 0.75, 0.5), (0.225 * 0.75 + 0.05, 1.8 * -0.25, 0.18 * -0.25)),
    ],
)
def test_velocity_map_corners(rates, expected):
    assert velocity(*rates) == pytest.approx(expected, abs=1e-12)


def test_velocity_map_batch_and_bounds():
    vmap = NeuroPlannerVelocityMap()
    assert vmap.channels == 4
    np.testing.assert_allclose(vmap.low, [0.05, -1.8, -0.18], rtol=1e-6)
    np.testing.assert_allclose(vmap.high, [0.5, 1.8, 0.18], rtol=1e-6)
    rates = torch.rand(100, 4, generator=torch.Generator().manual_seed(0))
    v = vmap(rates)
    assert v.shape == (100, 3) and v.dtype == rates.dtype
    assert bool((v >= torch.as_tensor(vmap.low) - 1e-6).all() and (v <= torch.as_tensor(vmap.high) + 1e-6).all())


@pytest.mark.parametrize(
    "rates, error",
    [
        (torch.tensor([[1.5, 0.0, 0.0, 0.0]]), ValueError),
        (torch.tensor([[0.0, -0.1, 0.0, 0.0]]), ValueError),
        (torch.tensor([[0.0, float("nan"), 0.0, 0.0]]), ValueError),
        (torch.zeros(1, 3), ValueError),
        (torch.zeros(4), ValueError),
        (torch.zeros(1, 4, dtype=torch.int32), TypeError),
    ],
)
def test_velocity_map_refuses_bad_rates(rates, error):
    with pytest.raises(error, match="rates"):
        NeuroPlannerVelocityMap()(rates)




def test_velocity_map_round_trips_through_its_checkpoint_spec_and_describes_itself_for_deployment():
    vmap = NeuroPlannerVelocityMap((0.2, 1.5, 0.1), 0.1)
    spec = json.loads(json.dumps(coding_spec(vmap)))
    rebuilt = coding_from_spec(spec)
    assert type(rebuilt) is NeuroPlannerVelocityMap and coding_spec(rebuilt) == spec
    metadata = deployment_metadata(5, action_map=NeuroPlannerVelocityMap())["action_map"]
    assert metadata == {**metadata, "name": "neuro_planner_velocity", "alpha": [0.225, 1.8, 0.18], "v_min": 0.05}
