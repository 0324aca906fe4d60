"""The collision rule (Fig. 6 and eq. 13's ε_obs,th) under its two readings, on hand-placed positions."""

import math

import numpy as np
import pytest
from hypothesis import given, strategies as st

from mav_nav.sim.worlds import load_world
from mav_nav.task.collision import (COLLISION_RULES, IRIS_ROTOR_RADIUS, body_gap_to_pillar, check_collision_rule, collides,
                                    nearest_obstacle)
from mav_nav.task.env import MAVNavEnv

SAMPLING = {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [0.6, 2.4], "min_distance": 4.0}
WORLD = load_world({
    "name": "rules", "arena": {"size": [12.0, 12.0], "height": 3.0, "walls": True},
    "pillars": [{"center": [0.0, 0.0], "size": [1.0, 1.0], "height": 3.0},  # a 1 m pillar as in the task's worlds
                {"center": [0.0, 4.0], "size": [0.2, 0.2], "height": 3.0},  # a thin one: its centre is 0.1 m from its face
                {"center": [-4.0, 0.0], "size": [1.0, 1.0], "height": 1.0}],  # a low one
    "height_band": [0.3, 3.1], "takeoff_altitude": 1.2, "sampling": SAMPLING,
})


def test_a_centre_distance_under_the_threshold_ends_an_eq13_episode_before_the_body_touches():
    at = (0.49, 4.0, 1.2)  # 0.49 m from the thin pillar's centre, 0.39 m from its face
    assert body_gap_to_pillar(at, 0.0, WORLD.pillars[1]) > 0.1  # the body is well clear of it
    assert collides(WORLD, at, rule="eq13")
    assert not collides(WORLD, (0.51, 4.0, 1.2), rule="eq13")


def test_a_face_distance_of_045_m_collides_under_face_and_not_under_eq13_with_the_centre_095_m_away():
    at = (0.95, 0.0, 1.2)
    assert collides(WORLD, at, rule="face")
    assert not collides(WORLD, at, rule="eq13")


@pytest.mark.parametrize("x, yaw, touches", [
    (5.80, 0.0, True),  # the front rotors reach 0.13 + 0.128 = 0.258 m ahead: through the wall at x = 6
    (5.70, 0.0, False),  # 0.042 m short of it (and 0.3 m from the wall: `face` would end it)
    (5.70, math.pi / 2, True),  # side-on the rotors reach 0.22 + 0.128 = 0.348 m
    (5.60, math.pi / 2, False),
])
def test_body_contact_with_a_wall_ends_an_eq13_episode(x, yaw, touches):
    assert collides(WORLD, (x, -3.0, 1.2), rule="eq13", yaw=yaw) is touches
    assert collides(WORLD, (x, -3.0, 1.2), rule="face", yaw=yaw)


def test_body_contact_with_a_pillar_depends_on_the_heading():
    side_on = (0.5 + 0.22 + IRIS_ROTOR_RADIUS - 0.02, 0.0, 1.2)  # a rotor's disc 0.02 m into the pillar's face
    assert collides(WORLD, side_on, rule="eq13", yaw=math.pi / 2)
    assert not collides(WORLD, side_on, rule="eq13", yaw=0.0)  # nose-on the body reaches 0.258 m only


@given(x=st.floats(-5.5, -2.5), y=st.floats(-1.5, 1.5), z=st.floats(1.0, 3.05, exclude_min=True), yaw=st.floats(-math.pi, math.pi))
def test_a_pillar_lower_than_the_mav_never_collides_under_either_rule(x, y, z, yaw):
    low_only = load_world({"name": "low", "arena": {"size": [12.0, 12.0], "height": 3.0, "walls": False},
                           "pillars": [{"center": [-4.0, 0.0], "size": [1.0, 1.0], "height": 1.0}],
                           "height_band": [0.3, 3.1], "takeoff_altitude": 1.2, "sampling": SAMPLING})
    for rule in COLLISION_RULES:
        assert not collides(low_only, (x, y, z), rule=rule, yaw=yaw)
        assert nearest_obstacle(low_only, (x, y, z), rule=rule, yaw=yaw) == (math.inf, "")


@given(x=st.floats(-5.9, 5.9), y=st.floats(-5.9, 5.9), z=st.floats(0.3, 3.1), yaw=st.floats(-math.pi, math.pi))
def test_eq13_never_ends_an_episode_that_face_lets_go_on(x, y, z, yaw):
    """Every point of the Iris lies within 0.39 m of its centre and a counted pillar is at least 0.2 m
    wide here, so a body contact or a centre within 0.5 m puts the centre within 0.5 m of a face."""
    if collides(WORLD, (x, y, z), rule="eq13", yaw=yaw):
        assert collides(WORLD, (x, y, z), rule="face", yaw=yaw)


@given(x=st.floats(-5.9, 5.9), y=st.floats(-5.9, 5.9), z=st.floats(0.3, 3.1), yaw=st.floats(-math.pi, math.pi),
       rule=st.sampled_from(COLLISION_RULES))
def test_collides_agrees_with_the_nearest_obstacles_clearance(x, y, z, yaw, rule):
    clearance, _ = nearest_obstacle(WORLD, (x, y, z), rule=rule, yaw=yaw)
    assert collides(WORLD, (x, y, z), rule=rule, yaw=yaw) is (clearance < 0.5)


def test_an_unknown_rule_is_refused_by_name():
    with pytest.raises(ValueError, match=r"collision_rule must be one of \['face', 'eq13'\], got 'centre'"):
        check_collision_rule("centre")
    with pytest.raises(ValueError, match="collision_rule"):
        MAVNavEnv(WORLD, collision_rule="centre")


@pytest.mark.parametrize("rule, stop_y", [("face", -1.0), ("eq13", -0.5 - 0.258)])
def test_flying_nose_first_into_a_pillar_stops_where_the_rule_says(rule, stop_y):
    env = MAVNavEnv(WORLD, collision_rule=rule)
    env.reset(options={"start": [0.0, -4.0, math.pi / 2], "goal": [1.5, 2.0, 1.2]})
    for _ in range(400):
        _, reward, terminated, truncated, info = env.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))
        if terminated or truncated:
            break
    env.close()
    assert info["collision"] and reward == -30.0
    assert info["position"][1] == pytest.approx(stop_y, abs=0.06)
