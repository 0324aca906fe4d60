"""Eq. 13 and the Fig. 6 collision judgment, as pure functions and in the running env."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from mav_nav.task.env import MAVNavEnv
from mav_nav.task.reward import (COLLISION_REWARD, GOAL_DISTANCE, GOAL_REWARD, PROGRESS_GAIN, ProximityPenalty, collides,
                            distance_to_solids, judge_step, nearest_obstacle, out_of_bounds)
from mav_nav.sim.worlds import load_world

WORLD = load_world({
    "name": "judge", "arena": {"size": [12.0, 12.0], "height": 3.0, "walls": True},
    "pillars": [{"center": [0.0, 0.0], "size": [1.0, 1.0], "height": 1.0},  # low
                {"center": [3.0, 0.0], "size": [1.0, 2.0], "height": 3.0}],  # tall
    "height_band": [0.3, 3.1], "takeoff_altitude": 1.2,
    "sampling": {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [0.6, 2.4], "min_distance": 4.0},
})


@pytest.mark.parametrize("position, expected", [
    ((0.0, 0.0, 1.2), False),  # right over the low pillar, above its top: passable
    ((0.2, 0.0, 1.01), False),  # just above its top
    ((0.2, 0.0, 0.95), True),  # below its top, inside the footprint
    ((0.0, 0.9, 0.8), True),  # beside it and lower than it, 0.4 m away
    ((0.0, 1.1, 0.8), False),  # 0.6 m away
    ((0.99, 0.0, 1.0), True),  # at exactly its height (not lower): judged, 0.49 m away
    ((1.01, 0.0, 1.0), False),  # 0.51 m away
    ((2.1, 0.0, 2.9), True),  # beside the tall pillar, 0.4 m from its face
    ((2.1, 0.0, 3.05), False),  # above the tall pillar's top (the band allows 3.05 m)
    ((3.0, 1.4, 2.0), True),  # 0.4 m beyond its end in y
    ((3.0, 1.6, 2.0), False),  # 0.6 m beyond it
    ((5.6, -3.0, 1.0), True),  # 0.4 m from the east wall
    ((5.4, -3.0, 1.0), False),  # 0.6 m from it
    ((-3.0, -5.55, 3.05), True),  # walls count at any height
])
def test_fig6_collision_judgment(position, expected):
    assert collides(WORLD, position) is expected


def test_nearest_obstacle_counts_what_fig6_counts():
    assert nearest_obstacle(WORLD, (0.0, 1.1, 0.8)) == (pytest.approx(0.6), "pillar 0")  # lower than the low pillar
    assert nearest_obstacle(WORLD, (0.0, 1.1, 1.2))[1] == "pillar 1"  # above it: only the tall one counts
    assert nearest_obstacle(WORLD, (5.4, -3.0, 1.0)) == (pytest.approx(0.6), "wall")
    open_world = load_world({"name": "open", "arena": {"size": [12.0, 12.0], "height": 3.0, "walls": False},
                             "pillars": [], "height_band": [0.3, 3.1], "takeoff_altitude": 1.2,
                             "sampling": {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [0.6, 2.4],
                                          "min_distance": 4.0}})
    assert nearest_obstacle(open_world, (0.0, 0.0, 1.0)) == (math.inf, "")


def test_height_band_and_arena():
    assert not out_of_bounds(WORLD, (-3.0, -3.0, 1.0))
    assert out_of_bounds(WORLD, (-3.0, -3.0, 0.29)) and out_of_bounds(WORLD, (-3.0, -3.0, 3.11))
    assert out_of_bounds(WORLD, (6.5, 0.0, 1.0))


def test_eq13_reward_sign_and_magnitudes():
    goal = (-4.0, -4.0, 1.5)
    toward = judge_step(WORLD, (-4.0, -1.9, 1.5), goal, previous_distance=2.2)
    assert toward.reward == pytest.approx(PROGRESS_GAIN * 0.1) and toward.reward > 0 and not toward.terminated
    away = judge_step(WORLD, (-4.0, -1.9, 1.5), goal, previous_distance=2.0)
    assert away.reward == pytest.approx(-PROGRESS_GAIN * 0.1)
    reached = judge_step(WORLD, (-4.0, -4.0 + GOAL_DISTANCE - 0.01, 1.5), goal, previous_distance=1.0)
    assert (reached.reward, reached.success, reached.terminated) == (GOAL_REWARD, True, True) == (30.0, True, True)
    not_3d = judge_step(WORLD, (-4.0, -4.0, 1.5 + GOAL_DISTANCE + 0.01), goal, previous_distance=1.0)
    assert not not_3d.success  # the goal distance is 3D
    crash = judge_step(WORLD, (2.2, 0.0, 1.5), goal, previous_distance=7.0)
    assert (crash.reward, crash.collision, crash.terminated) == (COLLISION_REWARD, True, True) == (-30.0, True, True)
    high = judge_step(WORLD, (-3.0, -3.0, 3.2), goal, previous_distance=2.0)
    assert (high.reward, high.out_of_bounds, high.collision, high.terminated) == (-30.0, True, False, True)
    # the goal is checked first (eq. 13's order)
    both = judge_step(WORLD, (2.2, 0.0, 1.5), (2.2, 0.1, 1.5), previous_distance=1.0)
    assert both.success and not both.collision


@given(weight=st.floats(0.01, 10.0), band=st.floats(0.55, 3.0), clearance=st.floats(0.0, 5.0),
       farther=st.floats(0.0, 1.0))
def test_the_proximity_penalty_grows_linearly_from_the_band_to_the_collision_distance(weight, band, clearance, farther):
    penalty = ProximityPenalty(weight, band)
    cost = penalty.cost(clearance, 0.5)
    assert -weight <= cost <= 0.0
    assert penalty.cost(clearance + farther, 0.5) >= cost  # never costs more farther away
    if clearance >= band:
        assert cost == 0.0
    elif clearance <= 0.5:
        assert cost == -weight
    else:
        assert cost == pytest.approx(-weight * (band - clearance) / (band - 0.5))


def test_a_proximity_penalty_adds_to_the_progress_and_leaves_the_ends_alone():
    goal, penalty = (-4.0, 4.0, 1.5), ProximityPenalty(weight=2.0, band=1.0)
    beside = (2.5 - 0.75, 0.0, 1.5)  # 0.75 m west of the tall pillar's face at x = 2.5
    plain = judge_step(WORLD, beside, goal, previous_distance=7.0)
    shaped = judge_step(WORLD, beside, goal, previous_distance=7.0, proximity=penalty)
    assert shaped.reward == pytest.approx(plain.reward - 2.0 * 0.5) and not shaped.terminated
    assert judge_step(WORLD, beside, goal, 7.0, threshold=0.6, proximity=ProximityPenalty(2.0, 0.9)).reward == (
        pytest.approx(plain.reward - 2.0 * 0.5))  # measured from the threshold it is given
    far = (-4.0, -1.9, 1.5)
    assert judge_step(WORLD, far, goal, 2.2, proximity=penalty) == judge_step(WORLD, far, goal, 2.2)
    for position, end in (((2.2, 0.0, 1.5), COLLISION_REWARD), ((-3.0, -3.0, 3.2), COLLISION_REWARD),
                          ((2.2, 0.6, 1.5), GOAL_REWARD)):
        assert judge_step(WORLD, position, (2.2, 0.65, 1.5) if end > 0 else goal, 7.0, proximity=penalty).reward == end


@pytest.mark.parametrize("weight, band, message", [
    (0.0, 1.0, "weight must be a finite number > 0, got 0.0"), (math.nan, 1.0, "weight .* got nan"),
    (True, 1.0, "weight .* got True"), (1.0, -1.0, "band must be a finite number > 0, got -1.0"),
])
def test_a_bad_proximity_penalty_is_refused_by_name(weight, band, message):
    with pytest.raises(ValueError, match=message):
        ProximityPenalty(weight, band)
    with pytest.raises(ValueError, match="over_pillars must be a bool, got 1"):
        ProximityPenalty(1.0, 1.0, over_pillars=1)


def test_over_pillars_a_pillar_below_costs_by_the_height_above_its_top():
    """Flying 0.1 m over the low pillar escapes the in-plane penalty (Fig. 6 does not count a
    lower pillar) but not the 3D one, which is the in-plane one beside a pillar as tall as the MAV."""
    over = (0.0, 0.0, 1.1)  # the low pillar's top is at 1.0 m
    assert distance_to_solids(WORLD, over) == pytest.approx(0.1)
    assert ProximityPenalty(1.0, 1.0)(WORLD, over, 0.5) == -1.0
    assert ProximityPenalty(1.0, 1.0, over_pillars=False)(WORLD, over, 0.5) == 0.0  # the tall one is 2.5 m away
    assert distance_to_solids(WORLD, (0.0, 1.3, 1.4)) == pytest.approx(math.hypot(0.8, 0.4))
    beside_tall = (1.75, 0.0, 1.5)
    assert ProximityPenalty(1.0, 1.0)(WORLD, beside_tall, 0.5) == ProximityPenalty(1.0, 1.0, False)(WORLD, beside_tall, 0.5)
    assert distance_to_solids(WORLD, (5.4, 5.0, 2.0)) == pytest.approx(0.6)  # the walls


def test_the_env_takes_a_proximity_penalty_that_reaches_beyond_its_collision_distance():
    with pytest.raises(ValueError, match="band must exceed the collision distance 0.75 m, got 0.7"):
        MAVNavEnv(WORLD, collision_distance=0.75, proximity_penalty=ProximityPenalty(1.0, 0.7))
    with pytest.raises(ValueError, match="proximity_penalty must be None or a ProximityPenalty, got 0.5"):
        MAVNavEnv(WORLD, proximity_penalty=0.5)


def test_flying_past_a_pillar_costs_the_proximity_penalty_in_the_env():
    """The same flight beside the tall pillar, with and without the penalty: only the steps
    within the band lose reward."""
    rewards = {}
    for name, penalty in (("plain", None), ("shaped", ProximityPenalty(1.0, 1.5))):
        e = MAVNavEnv(WORLD, proximity_penalty=penalty)
        e.reset(options={"start": [2.5 - 0.7, -3.0, np.pi / 2], "goal": [1.8, 4.0, 1.2]})  # 0.7 m west of its face
        rewards[name] = [e.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))[1] for _ in range(60)]
        e.close()
    difference = np.array(rewards["shaped"]) - np.array(rewards["plain"])
    assert np.all(difference <= 1e-9) and difference.min() < -0.5  # within 0.7 m: -1 * (1.5 - 0.7) / 1.0
    assert np.all(difference[:10] == 0.0)  # still 1.5 m and more south of the pillar's end at y = -1


@pytest.fixture(scope="module")
def env():
    e = MAVNavEnv(WORLD)
    yield e
    e.close()


def fly(env, action, limit=400):
    for _ in range(limit):
        obs, reward, terminated, truncated, info = env.step(np.array(action, dtype=np.float32))
        if terminated or truncated:
            return reward, info
    raise AssertionError("episode did not end")


def test_flying_into_a_tall_pillar_collides(env):
    env.reset(options={"start": [3.0, -3.0, np.pi / 2], "goal": [3.0, 4.0, 1.2]})  # the tall pillar is in the way
    reward, info = fly(env, [0.5, 0.0, 0.0])
    assert info["collision"] and not info["is_success"] and reward == -30.0
    assert info["position"][1] == pytest.approx(-1.5, abs=0.06)  # stopped 0.5 m from its face at y = −1


def test_flying_over_the_low_pillar_passes(env):
    """Take off at 1.2 m, over the 1.0 m pillar's footprint, to a goal beyond it."""
    env.reset(options={"start": [-3.0, 0.0, 0.0], "goal": [2.0, 2.5, 1.2]})
    for _ in range(80):  # 4 m east at 0.5 m/s crosses the pillar's footprint x ∈ [−0.5, 0.5]
        obs, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))
        assert not terminated, info
    assert info["position"][0] > 0.7 and info["position"][2] > 1.0


def test_climbing_out_of_the_band_ends_the_episode(env):
    env.reset(options={"start": [-3.0, -3.0, 0.0], "goal": [3.0, -4.0, 1.2]})
    reward, info = fly(env, [0.05, 0.0, 0.18])
    assert info["out_of_bounds"] and not info["collision"] and reward == -30.0
    assert info["position"][2] > 3.1
