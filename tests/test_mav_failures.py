"""Collision reports: which obstacle a trajectory hit, and whether the camera could have seen it."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mav_nav.sim.camera import CameraConfig
from mav_nav.studies.failures import (CATEGORIES, clearance, collided_obstacle, collision_report, collision_reports,
                              course_clearance, in_view, obstacle_outline, summarize_collisions)
from mav_nav.sim.worlds import load_world, world_to_dict

CAMERA = CameraConfig()
HALF_FOV = math.radians(CAMERA.horizontal_fov_deg) / 2


@pytest.fixture(scope="module")
def world():
    """A 12 m arena with a 1 m × 1 m pillar of 3 m at the origin and one of 1 m at (3, 3)."""
    data = world_to_dict(load_world("train-2"))
    data["pillars"] = [{"center": [0.0, 0.0], "size": [1.0, 1.0], "height": 3.0},
                       {"center": [3.0, 3.0], "size": [1.0, 1.0], "height": 1.0}]
    return load_world(data)


def _line(start, yaw, steps, z=1.2, step=0.05):
    """Straight flight from ``start`` (x, y) at heading ``yaw``: ``steps`` + 1 poses."""
    t = np.arange(steps + 1) * step
    return np.stack([start[0] + t * math.cos(yaw), start[1] + t * math.sin(yaw), np.full_like(t, z),
                     np.full_like(t, yaw)], axis=1)


def test_flying_head_on_into_a_pillar_is_a_collision_in_view(world):
    trajectory = _line((-3.0, 0.0), 0.0, 41)  # ends at x = -0.95: 0.45 m from the pillar's face
    report = collision_report(world, trajectory, goal=(3.0, 0.0, 1.2))
    assert report.obstacle == "pillar 0" and report.steps_since_in_view == 0
    assert report.category(40) == "in view"
    assert abs(report.bearing_deg) < 1e-9 and abs(report.goal_bearing_deg) < 1e-9 and report.course_clearance is None


def test_a_pillar_passed_too_close_after_it_left_the_view_is_a_memory_failure_on_course(world):
    # 0.3 m beside the pillar's side: it leaves the 58° view ~0.5 m before, still on a collision course
    trajectory = _line((-3.0, 0.8), 0.0, 60)
    report = collision_report(world, trajectory, goal=(5.0, 0.8, 1.2))
    assert report.obstacle == "pillar 0"
    assert 0 < report.steps_since_in_view <= 40 and report.category(40) == CATEGORIES[1]
    assert report.category(report.steps_since_in_view - 1) == CATEGORIES[2]  # older than a shorter history
    assert report.bearing_deg < -math.degrees(HALF_FOV)  # to the right, outside the view
    assert report.course_clearance == pytest.approx(0.3, abs=1e-9)


def test_a_course_that_passes_with_room_clears_the_threshold_and_the_last_seconds_turn_is_signed(world):
    assert course_clearance(world, "pillar 0", (-3.0, 1.2, 1.2, 0.0)) == pytest.approx(0.7, abs=1e-9)
    assert course_clearance(world, "pillar 0", (-3.0, 0.0, 1.2, math.pi)) == pytest.approx(2.5)  # flying away
    # heading 0.3 rad left, then straight at the pillar for the last second: a turn to the right
    approach = _line((-3.0, 0.0), 0.3, 10)
    approach[:, 0] -= approach[-1, 0] + 1.4
    approach[:, 1] -= approach[-1, 1]
    trajectory = np.concatenate([approach, _line((-1.4, 0.0), 0.0, 9)[1:]])  # ends 0.45 m from the pillar
    report = collision_report(world, trajectory, goal=(3.0, 0.0, 1.2))
    assert report.turn_deg == pytest.approx(-math.degrees(0.3)) and report.category(40) == "in view"


def test_walls_are_obstacles_and_low_pillars_are_not(world):
    assert collided_obstacle(world, (5.7, 0.0, 1.2)) == "wall"
    assert collided_obstacle(world, (3.0, 3.7, 0.9)) == "pillar 1"  # below its top
    with pytest.raises(ValueError, match=r"is no collision in world 'train-2': the nearest obstacle is 2\.\d+ m away"):
        collided_obstacle(world, (3.0, 3.7, 1.5))  # above it: passable
    over, beside = _line((1.5, 3.7), 0.0, 20, z=1.5), _line((1.5, 3.7), 0.0, 20, z=0.9)
    assert clearance(world, over) == pytest.approx(2.3, abs=1e-9)  # the wall's 2.3 m: the low pillar is flown over
    assert clearance(world, beside) == pytest.approx(0.2, abs=1e-9)  # 0.2 m from the low pillar's side


def test_reports_cover_the_collisions_only_and_their_shares_add_up(world):
    episodes = [{"outcome": "collision", "trajectory": _line((-3.0, 0.0), 0.0, 41).tolist(), "goal": [3.0, 0.0, 1.2]},
                {"outcome": "collision", "trajectory": _line((-3.0, 0.8), 0.0, 60).tolist(), "goal": [5.0, 0.8, 1.2]},
                {"outcome": "success", "trajectory": _line((-3.0, 1.2), 0.0, 60).tolist(), "goal": [0.0, 1.2, 1.2]},
                {"outcome": "out_of_bounds", "trajectory": [[0.0, 2.0, 3.2, 0.0]], "goal": [0.0, 3.0, 1.2]}]
    reports = collision_reports(world, episodes)
    assert len(reports) == 2
    summary = summarize_collisions(reports, len(episodes), 40, [clearance(world, episodes[2]["trajectory"])])
    assert summary["collision_rate"] == 0.5 == sum(summary["by_category"].values())
    assert summary["by_category"]["in view"] == 0.25 == summary["by_category"][CATEGORIES[1]]
    assert summary["on_course_when_lost"] == 1.0 and summary["median_success_clearance"] == pytest.approx(0.7)
    with pytest.raises(ValueError, match="episodes must be at least the collisions and successes given, 3, got 2"):
        summarize_collisions(reports, 2, 40, [0.7])
    with pytest.raises(ValueError, match=r"trajectory must be \[steps \+ 1, 4\]"):
        collision_report(world, np.zeros((5, 3)), goal=(0.0, 0.0, 1.0))


@settings(max_examples=200, deadline=None)
@given(x=st.floats(-5, 5), y=st.floats(-5, 5), yaw=st.floats(-math.pi, math.pi),
       # short of the far cutoff: a point at the range's very end is in or out by the rounding of cos and sin
       distance=st.floats(CAMERA.near + 0.01, CAMERA.far_reading - 1e-6), off_axis=st.floats(-0.99, 0.99))
def test_a_point_inside_the_view_wedge_is_in_view_and_its_mirror_behind_is_not(x, y, yaw, distance, off_axis):
    angle = yaw + off_axis * HALF_FOV
    ahead = np.array([[x + distance * math.cos(angle), y + distance * math.sin(angle)]])
    behind = np.array([[x - distance * math.cos(angle), y - distance * math.sin(angle)]])
    assert in_view(ahead, (x, y, 1.0, yaw), CAMERA)
    assert not in_view(behind, (x, y, 1.0, yaw), CAMERA)


def test_an_outline_samples_the_obstacles_edges(world):
    outline = obstacle_outline(world, "pillar 0")
    assert np.abs(outline).max() == pytest.approx(0.5) and np.isclose(np.abs(outline).max(axis=1), 0.5).all()
    assert np.diff(outline, axis=0).__abs__().max() <= 0.05 + 1e-12  # no gap the view could slip through
