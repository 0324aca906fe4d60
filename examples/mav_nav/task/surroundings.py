"""What the camera does not see: the obstacles all round the MAV, for an asymmetric critic.

Not in the paper. The forward camera sees 58°, and many collisions of the trained policies are
with pillars that had left its view (docs/results.md §2.6, §3.12). A critic trained in
simulation may know more than the sensor: given the obstacles beside and behind the MAV, it can
value a turn into one the actor no longer sees, and its gradient (eq. 11) teaches the actor,
which still acts on the observation alone, to avoid it.
"""

from __future__ import annotations

import math

import gymnasium as gym
import numpy as np

from mav_nav.task.collision import counted_pillars
from mav_nav.sim.worlds import World, nearest_point_of_footprint, nearest_points_of_walls

SECTORS = 8  # 45° each, the first centred straight ahead
REACH = 3.0  # m: beyond it an obstacle is reported as absent (a sector of 1)


def surroundings_space(sectors: int = SECTORS) -> gym.spaces.Box:
    """The ``Box(0, 1, (sectors,))`` that :func:`surroundings` returns values of."""
    return gym.spaces.Box(0.0, 1.0, (sectors,), dtype=np.float32)


def surroundings(world: World, position: tuple[float, float, float], yaw: float,
                 sectors: int = SECTORS, reach: float = REACH) -> np.ndarray:
    """``[sectors]`` values in [0, 1]: for each body-frame sector (counter-clockwise from the
    one centred ahead), the xy distance to the nearest obstacle point in it over ``reach`` (1
    where none is nearer).

    Obstacles are those Fig. 6's judgment counts at the MAV's height (:func:`counted_pillars`
    and the walls), each by its point nearest to the MAV: the one a collision would touch.
    The MAV's height is left out: with it, the first two runs' actors were pinned within 300
    training episodes, one climbing out of the band on every episode (old-sensor runs:
    docs/archive/old-sensor.md §3.6).
    """
    x, y, z = position
    points = [nearest_point_of_footprint(x, y, p) for _, p in counted_pillars(world, z)]
    if world.walls:
        points += nearest_points_of_walls(x, y, world)
    xy = np.array(points, dtype=np.float64).reshape(-1, 2)
    return (sector_clearance(xy, (x, y), yaw, sectors, reach) / reach).astype(np.float32)


def sector_clearance(points: np.ndarray, origin: tuple[float, float], yaw: float,
                     sectors: int = SECTORS, reach: float = REACH) -> np.ndarray:
    """``[sectors]`` float64: the xy distance from ``origin`` to the nearest of ``points``
    (``[N, 2]`` world xy) in each body-frame sector of a MAV heading ``yaw``, counter-clockwise
    from the one centred ahead; ``reach`` where none is nearer."""
    offsets = np.asarray(points, dtype=np.float64).reshape(-1, 2) - np.asarray(origin, dtype=np.float64)
    return offset_clearance(offsets[:, 0], offsets[:, 1], yaw, sectors, reach)


def offset_clearance(dx: np.ndarray, dy: np.ndarray, yaw: float, sectors: int = SECTORS,
                     reach: float = REACH) -> np.ndarray:
    """:func:`sector_clearance` of the points at world xy offsets (``dx``, ``dy``), in metres,
    from the MAV."""
    distance = np.hypot(dx, dy)
    width = 2 * math.pi / sectors
    # every point's bearing, the far ones' too: one array pass, where picking the near ones first
    # takes three (the obstacle memory reads ~60 points at every step)
    bearing = np.arctan2(dy, dx) - yaw
    sector = (((bearing + width / 2) % (2 * math.pi)) // width).astype(np.int64) % sectors
    clearance = np.full(sectors, float(reach))
    np.minimum.at(clearance, sector, np.where(distance < reach, distance, reach))  # one not nearer leaves the reach
    return clearance
