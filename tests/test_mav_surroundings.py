"""The asymmetric critic's view of the MAV's surroundings: its sectors and the env's info."""

import math

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mav_nav.task.pieces import critic_observation_space, make_env
from mav_nav.task.reward import nearest_obstacle
from mav_nav.task.surroundings import REACH, SECTORS, surroundings, surroundings_space
from mav_nav.sim.worlds import load_world

# one low pillar west of the origin, one tall pillar east of it, walls 6 m away
WORLD = load_world({
    "name": "around", "arena": {"size": [12.0, 12.0], "height": 3.0, "walls": True},
    "pillars": [{"center": [-2.0, 0.0], "size": [1.0, 1.0], "height": 1.0},
                {"center": [2.0, 0.0], "size": [1.0, 1.0], "height": 3.0}],
    "height_band": [0.3, 3.1], "takeoff_altitude": 1.2,
    "sampling": {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [0.6, 2.4], "min_distance": 4.0},
})
EVAL_1 = load_world("eval-1")


@pytest.mark.parametrize("yaw, sector", [(0.0, 0), (math.pi / 2, 6), (math.pi, 4), (-math.pi / 2, 2), (0.3, 0), (0.5, 7)])
def test_an_obstacle_falls_in_the_sector_of_its_bearing_from_the_heading(yaw, sector):
    # the tall pillar's nearest point is 1.5 m due east; sectors count counter-clockwise from ahead
    values = surroundings(WORLD, (0.0, 0.0, 2.0), yaw)
    expected = np.ones(SECTORS)
    expected[sector] = 1.5 / REACH
    np.testing.assert_allclose(values, expected, rtol=1e-6)


def test_a_pillar_counts_only_where_fig6_counts_it():
    above, below = surroundings(WORLD, (0.0, 0.0, 1.2), 0.0), surroundings(WORLD, (0.0, 0.0, 0.9), 0.0)
    assert above[4] == 1.0  # the low pillar, 1.5 m behind, is passable at 1.2 m
    assert below[4] == pytest.approx(1.5 / REACH)
    assert surroundings(WORLD, (0.0, 0.0, 3.05), 0.0)[0] == 1.0  # over the tall one too


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-5.5, 5.5), y=st.floats(-5.5, 5.5), z=st.floats(0.3, 3.1), yaw=st.floats(-math.pi, math.pi))
def test_the_nearest_sector_is_the_collision_judgments_distance(x, y, z, yaw):
    values = surroundings(EVAL_1, (x, y, z), yaw)
    assert surroundings_space().contains(values)
    judged = nearest_obstacle(EVAL_1, (x, y, z))[0]
    assert values.min() * REACH == pytest.approx(min(judged, REACH), abs=1e-5)


def test_the_env_reports_it_only_when_asked():
    env = make_env("eval-1", critic_observation=True)
    _, info = env.reset(options={"pair": 0})
    _, _, _, _, step_info = env.step(env.action_space.sample())
    for values in (info["critic_observation"], step_info["critic_observation"]):
        assert critic_observation_space(env).contains(values)
    np.testing.assert_allclose(step_info["critic_observation"],
                               surroundings(env.unwrapped.world, tuple(step_info["position"]), step_info["yaw"]))
    env.close()
    plain = make_env("eval-1")
    assert critic_observation_space(plain) is None and "critic_observation" not in plain.reset(options={"pair": 0})[1]
    plain.close()
    with pytest.raises(ValueError, match="critic_observation must be a bool"):
        make_env("eval-1", critic_observation="yes")
