"""Reward (eq. 13) and episode end: goal, the Fig. 6 collision judgment, the height band.

All pure functions of the world and the MAV's position. They are evaluated once per agent step
(10 Hz): at the top speed of 0.5 m/s the MAV moves 5 cm between checks, a tenth of the 0.5 m
collision threshold, so no obstacle can be skipped through.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from mav_nav.worlds import COLLISION_DISTANCE, World, xy_distance_to_boundary, xy_distance_to_footprint

GOAL_REWARD = 30.0  # r_goal, Table I
COLLISION_REWARD = -30.0  # r_obs, Table I
PROGRESS_GAIN = 15.0  # σ, Table I
GOAL_DISTANCE = 0.54  # ε_goal,th, Table I (3D distance)


def collides(world: World, position: tuple[float, float, float], threshold: float = COLLISION_DISTANCE) -> bool:
    """Fig. 6: a pillar lower than the MAV's height is passable; a taller one (or one of equal
    height) collides when the xy distance to its footprint is under ``threshold``. Walls count
    as infinitely tall: flying over them would leave the arena.
    """
    x, y, z = position
    if world.walls and xy_distance_to_boundary(x, y, world) < threshold:
        return True
    return any(p.height >= z and xy_distance_to_footprint(x, y, p) < threshold for p in world.pillars)


def out_of_bounds(world: World, position: tuple[float, float, float]) -> bool:
    """Whether the MAV left the height band, or the arena's floor plan (only reachable without walls)."""
    x, y, z = position
    low, high = world.height_band
    return not (low <= z <= high) or xy_distance_to_boundary(x, y, world) < 0


class StepResult(NamedTuple):
    """What one agent step earned and whether it ended the episode."""

    reward: float
    success: bool
    collision: bool
    out_of_bounds: bool

    @property
    def terminated(self) -> bool:
        """Whether the step ended the episode (success or failure)."""
        return self.success or self.collision or self.out_of_bounds


def judge_step(world: World, position: tuple[float, float, float], goal: tuple[float, float, float],
               previous_distance: float, threshold: float = COLLISION_DISTANCE) -> StepResult:
    """Eq. 13 with the progress sign as intended (approaching the goal earns a positive reward).

    Checked in eq. 13's order: the goal first (+30), then a collision (−30). Leaving the height
    band also ends the episode as a failure and costs r_obs (the paper gives it no reward of
    its own). Otherwise σ times the decrease of the 3D distance to the goal since the last step.
    """
    distance = math.dist(position, goal)
    if distance < GOAL_DISTANCE:
        return StepResult(GOAL_REWARD, True, False, False)
    if collides(world, position, threshold):
        return StepResult(COLLISION_REWARD, False, True, False)
    if out_of_bounds(world, position):
        return StepResult(COLLISION_REWARD, False, False, True)
    # eq. 13 (r_other, sign flipped from the printed equation)
    return StepResult(PROGRESS_GAIN * (previous_distance - distance), False, False, False)
