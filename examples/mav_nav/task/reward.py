"""Reward (eq. 13) and episode end: goal, the Fig. 6 collision judgment (under the run's rule,
:mod:`mav_nav.task.collision`), the height band.

All pure functions of the world and the MAV's position. They are evaluated once per agent step
(10 Hz): at the top speed of 0.5 m/s the MAV moves 5 cm between checks, a tenth of the 0.5 m
collision threshold, so no obstacle can be skipped through.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple, Optional

from mav_nav.sim.worlds import COLLISION_DISTANCE, World, xy_distance_to_boundary
from mav_nav.task.collision import collides, nearest_obstacle, pillar_clearance, wall_clearance

GOAL_REWARD = 30.0  # r_goal, Table I
COLLISION_REWARD = -30.0  # r_obs, Table I
PROGRESS_GAIN = 15.0  # σ, Table I
GOAL_DISTANCE = 0.54  # ε_goal,th, Table I (3D distance)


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


def distance_to_solids(world: World, position: tuple[float, float, float], rule: str = "face", yaw: float = 0.0,
                       threshold: float = COLLISION_DISTANCE) -> float:
    """3D clearance from ``position`` to the nearest pillar's solid (its footprint from the floor to
    its top) or wall, each pillar's xy clearance as ``rule`` measures it
    (:func:`~mav_nav.task.collision.pillar_clearance`; under ``face`` the distance to its face): a
    pillar the MAV flies over counts by how far above its top it is."""
    distances = [math.hypot(pillar_clearance(position, yaw, p, rule, threshold), max(position[2] - p.height, 0.0))
                 for p in world.pillars]
    distances.append(wall_clearance(position, yaw, world, rule, threshold))
    return min(distances, default=math.inf)


@dataclass(frozen=True)
class ProximityPenalty:
    """Not in the paper, whose outlook is to add geometric information to the reward: a cost
    for every step flown near an obstacle, so that a policy is taught a margin while the
    obstacle is still in view instead of only at the collision.

    ``weight`` is the reward lost per step at the collision distance; the cost falls linearly to
    0 at ``band`` metres. With ``over_pillars`` the distance is :func:`distance_to_solids`', so
    flying just over a pillar costs as much as passing just beside it; without, it is the Fig. 6
    judgment's (:func:`nearest_obstacle`), which a policy escapes by climbing over the pillars
    (the first two runs with it did). Eq. 13's progress term sums to σ times the distance gained
    whatever the path, so a detour round an obstacle costs no progress, only time.
    """

    weight: float
    band: float = 1.0
    over_pillars: bool = True

    def __post_init__(self) -> None:
        for name in ("weight", "band"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not (math.isfinite(value) and value > 0):
                raise ValueError(f"ProximityPenalty {name} must be a finite number > 0, got {value!r}")
        if not isinstance(self.over_pillars, bool):
            raise ValueError(f"ProximityPenalty over_pillars must be a bool, got {self.over_pillars!r}")

    def check(self, collision_distance: float) -> "ProximityPenalty":
        """Itself, or a ValueError naming ``band`` if it does not reach beyond ``collision_distance``."""
        if not self.band > collision_distance:
            raise ValueError(f"ProximityPenalty band must exceed the collision distance {collision_distance} m, "
                             f"got {self.band!r}")
        return self

    def cost(self, clearance: float, collision_distance: float) -> float:
        """The (non-positive) reward of a step that ends ``clearance`` metres from the nearest obstacle."""
        closeness = (self.band - clearance) / (self.band - collision_distance)
        return -self.weight * min(max(closeness, 0.0), 1.0)

    def __call__(self, world: World, position: tuple[float, float, float], collision_distance: float,
                 rule: str = "face", yaw: float = 0.0) -> float:
        """:meth:`cost` at ``position``, measured as ``over_pillars`` says, each obstacle's clearance
        as the collision ``rule`` measures it (so that the cost reaches its ``weight`` exactly where
        the rule ends the episode)."""
        clearance = (distance_to_solids(world, position, rule, yaw, collision_distance) if self.over_pillars
                     else nearest_obstacle(world, position, rule, yaw, collision_distance)[0])
        return self.cost(clearance, collision_distance)


def judge_step(world: World, position: tuple[float, float, float], goal: tuple[float, float, float],
               previous_distance: float, threshold: float = COLLISION_DISTANCE,
               proximity: Optional[ProximityPenalty] = None, rule: str = "face", yaw: float = 0.0) -> StepResult:
    """Eq. 13 with the progress sign as intended (approaching the goal earns a positive reward).

    Checked in eq. 13's order: the goal first (+30), then a collision (−30) under the collision
    ``rule`` at ``threshold`` (``yaw``, the MAV's heading, places its body for ``eq13``). Leaving the height
    band also ends the episode as a failure and costs r_obs (the paper gives it no reward of
    its own). Otherwise σ times the decrease of the 3D distance to the goal since the last step,
    plus ``proximity``'s cost when one is given (a departure from eq. 13).
    """
    distance = math.dist(position, goal)
    if distance < GOAL_DISTANCE:
        return StepResult(GOAL_REWARD, True, False, False)
    if collides(world, position, threshold, rule, yaw):
        return StepResult(COLLISION_REWARD, False, True, False)
    if out_of_bounds(world, position):
        return StepResult(COLLISION_REWARD, False, False, True)
    # eq. 13 (r_other, sign flipped from the printed equation)
    reward = PROGRESS_GAIN * (previous_distance - distance)
    if proximity is not None:
        reward += proximity(world, position, threshold, rule, yaw)
    return StepResult(reward, False, False, False)
