"""What the camera has seen: a map of the obstacle points behind the depth images, for the actor.

Not in the paper, whose state is memoryless. The forward camera sees 58°, and most collisions
of the trained policies are near misses of pillars that had left its view (the README's failure
modes); a probe found that no history of observations tells where such a pillar is (sides
R² ≤ 0.12, ``benchmarks/memory_probe.py``). This module keeps that knowledge explicitly: every
depth image's hits go into a 2D grid over the arena (each cell keeps the highest point seen in
it), and the actor reads, per body-frame sector, how near the nearest remembered obstacle is.

Everything here comes from the sensor and the MAV's own pose, which the goal's direction in the
state already assumes the MAV knows; nothing is read from the world's geometry.
"""

from __future__ import annotations

import math

import numpy as np

from mav_nav.camera import CameraConfig, pixel_rays
from mav_nav.observation import D_MIN
from mav_nav.surroundings import REACH, SECTORS, sector_clearance
from mav_nav.worlds import World

CELL = 0.1  # m: a remembered point is known to within half a cell's diagonal (0.07 m)
# Points below this height are the floor, not an obstacle.
FLOOR_HEIGHT = 0.05
# A cell counts as an obstacle at the MAV's height when the camera saw a point in it no lower than
# this under the MAV. Fig. 6 counts a pillar as tall as the MAV, but the camera sees a tall pillar
# only up to its view's top edge (±22.5°: ±0.2 m at 0.5 m away), and the MAV climbs up to
# 0.18 m/s after it passed: a margin keeps a pillar it saw lower in memory, at the price of also
# remembering a pillar up to this much lower than the MAV, which it could fly over.
HEIGHT_MARGIN = 0.5
# Cells of the grid beyond the arena's floor plan on each side: the walls' faces and tops.
BORDER = 1.0


def depth_points(depth: np.ndarray, position: tuple[float, float, float], rotation: tuple[float, ...],
                 camera: CameraConfig, rays: np.ndarray | None = None) -> np.ndarray:
    """``[N, 3]`` world points of the pixels of a ``[H, W]`` planar depth image that hit
    something (a valid depth under ``camera.far_reading``), seen from a body at ``position`` with the
    row-major body → world ``rotation``; ``rays`` is :func:`pixel_rays` of ``camera``, if cached.

    A depth the sensor clipped at d_min puts its point behind the true surface, inside the
    obstacle: never nearer to the MAV than the obstacle is.
    """
    rays = pixel_rays(camera) if rays is None else rays
    hit = np.asarray(depth) < camera.far_reading  # NaN, an invalid pixel, is no hit
    # with the rays' x = 1, planar depth scales a ray to its point (pixel_rays)
    in_camera = rays[hit] * np.asarray(depth, dtype=np.float64)[hit][:, None] + np.asarray(camera.mount)
    body_to_world = np.asarray(rotation, dtype=np.float64).reshape(3, 3)
    return in_camera @ body_to_world.T + np.asarray(position, dtype=np.float64)


def nearness(clearance: np.ndarray, reach: float = REACH) -> np.ndarray:
    """Clearances (m) as the actor reads them: eq. 2's d̃ = d_min/d of the pooled depths, in
    [0, 1], so a nearer obstacle spikes more (eq. 3); 0 where none is within ``reach``."""
    clearance = np.asarray(clearance, dtype=np.float64)
    return np.where(clearance < reach, D_MIN / np.maximum(clearance, D_MIN), 0.0).astype(np.float32)


class ObstacleMemory:
    """A 2D grid over ``world``'s floor plan of the highest obstacle point seen in each cell.

    :meth:`see` adds a depth image; :meth:`clearance` reads the nearest remembered obstacle per
    body-frame sector; :meth:`clear` forgets everything (at an episode's start). Only the
    floor plan's size is read from ``world``.
    """

    def __init__(self, world: World, camera: CameraConfig, cell: float = CELL, reach: float = REACH,
                 sectors: int = SECTORS):
        if not cell > 0:
            raise ValueError(f"cell must be > 0 metres, got {cell!r}")
        if not reach > cell:
            raise ValueError(f"reach must be more than one cell ({cell} m), got {reach!r}")
        self.camera, self.cell, self.reach, self.sectors = camera, float(cell), float(reach), int(sectors)
        hx, hy = world.half_size
        self.origin = np.array([-hx - BORDER, -hy - BORDER])
        shape = tuple(int(math.ceil(2 * (h + BORDER) / cell)) for h in (hx, hy))
        self.top = np.full(shape, -np.inf)  # the highest point seen per cell; -inf: none
        self._rays = pixel_rays(camera)
        self._window = int(math.ceil(reach / cell))

    def clear(self) -> None:
        """Forget every point seen."""
        self.top.fill(-np.inf)

    def see(self, depth: np.ndarray, position: tuple[float, float, float], rotation: tuple[float, ...]) -> None:
        """Remember the obstacle points of a depth image taken at this body pose (the floor's and
        those off the grid are dropped)."""
        points = depth_points(depth, position, rotation, self.camera, self._rays)
        points = points[points[:, 2] > FLOOR_HEIGHT]
        cells = np.floor((points[:, :2] - self.origin) / self.cell).astype(np.int64)
        inside = ((cells >= 0) & (cells < self.top.shape)).all(axis=1)
        np.maximum.at(self.top, (cells[inside, 0], cells[inside, 1]), points[inside, 2])

    def clearance(self, position: tuple[float, float, float], yaw: float) -> np.ndarray:
        """``[sectors]`` xy distances (m) from ``position`` to the nearest remembered obstacle cell's
        centre per body-frame sector (:func:`mav_nav.surroundings.sector_clearance`), ``reach``
        where none is nearer; a cell counts if a point no lower than :data:`HEIGHT_MARGIN` under
        the MAV was seen in it."""
        x, y, z = position
        cx, cy = (int((v - o) // self.cell) for v, o in zip((x, y), self.origin))
        # a MAV off the floor plan (its last step, out of bounds) would give a negative stop, which
        # slices most of the grid: its cells lie beyond the reach, so only time would be lost
        lo_x, lo_y = max(cx - self._window, 0), max(cy - self._window, 0)
        window = self.top[lo_x:max(cx + self._window + 1, 0), lo_y:max(cy + self._window + 1, 0)]
        ix, iy = np.nonzero(window >= z - HEIGHT_MARGIN)
        centres = self.origin + (np.stack([ix + lo_x, iy + lo_y], axis=1) + 0.5) * self.cell
        return sector_clearance(centres, (x, y), yaw, self.sectors, self.reach)

    def sectors_seen(self, position: tuple[float, float, float], yaw: float) -> np.ndarray:
        """:meth:`clearance` as the actor reads it (:func:`nearness`): ``[sectors]`` float32 in [0, 1]."""
        return nearness(self.clearance(position, yaw), self.reach)
