"""What the camera has seen: a map of the obstacle points behind the depth images, for the actor.

Not in the paper, whose state is memoryless. The forward camera sees 58°, and many collisions
of the trained policies are with pillars that had left its view (with the Kinect sensor, 31 of the
68 collisions in 100 eval-1 episodes of the memoryless ``paper`` preset's DDPG with TD3's update:
docs/results.md §2.6); a probe of the old sensor's policies found that no history of observations
tells where such a pillar is (sides R² ≤ 0.12, an old-sensor figure: docs/archive/old-sensor.md
§3.6, ``examples/mav_nav/studies/memory_probe.py``). This module keeps that knowledge explicitly: every
depth image's hits go into a 2D grid over the arena (each cell keeps the highest point seen in
it), and the actor reads, per body-frame sector, how near the nearest remembered obstacle is.

Everything here comes from the sensor and the MAV's own pose, which the goal's direction in the
state already assumes the MAV knows; nothing is read from the world's geometry.

Speed: the env sees and reads the memory at every step (``benchmarks/env_speed.py``'s memory
column), so both are a few whole-array numpy passes, over the hit pixels and over a window of
cells round the MAV; at ~1 500 hits a frame their cost is numpy's per-call overhead more than
arithmetic. Each point, cell and distance is still computed by the same floating-point operations
in the same order as in the first, plainer version, so the features are the same bit for bit
(``tests/test_mav_obstacle_memory.py`` compares with it and with flights it recorded).
"""

from __future__ import annotations

import math

import numpy as np

from mav_nav.sim.camera import CameraConfig, pixel_rays
from mav_nav.task.observation import D_MIN
from mav_nav.task.surroundings import REACH, SECTORS, offset_clearance
from mav_nav.sim.worlds import World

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


def ray_columns(camera: CameraConfig) -> np.ndarray:
    """``[3, H·W]``: :func:`pixel_rays` of ``camera``, one column per pixel in row-major order, the
    layout :func:`depth_points` computes in."""
    return np.ascontiguousarray(pixel_rays(camera).reshape(-1, 3).T)


def depth_points(depth: np.ndarray, position: tuple[float, float, float], rotation: tuple[float, ...],
                 camera: CameraConfig, rays: np.ndarray | None = None) -> np.ndarray:
    """``[N, 3]`` world points of the pixels of a ``[H, W]`` planar depth image that hit
    something (a valid depth under ``camera.far_reading``), seen from a body at ``position`` with the
    row-major body → world ``rotation``; ``rays`` is :func:`ray_columns` of ``camera``, if cached.
    The array is column-major: ``points.T`` holds each coordinate in one contiguous row.

    A depth the sensor clipped at d_min puts its point behind the true surface, inside the
    obstacle: never nearer to the MAV than the obstacle is.
    """
    rays = ray_columns(camera) if rays is None else rays
    depth = np.asarray(depth).reshape(-1)
    hit = (depth < camera.far_reading).nonzero()[0]  # NaN, an invalid pixel, is no hit
    # [3, N]: numpy's passes along rows of N run several times faster than over N rows of 3
    in_camera = rays.take(hit, axis=1)
    # with the rays' x = 1, planar depth scales a ray to its point (pixel_rays)
    in_camera *= depth.take(hit)
    in_camera += np.asarray(camera.mount, dtype=np.float64)[:, None]
    # R·p per point: the products and sums of the first version's p·Rᵀ (BLAS either way)
    points = np.asarray(rotation, dtype=np.float64).reshape(3, 3) @ in_camera
    points += np.asarray(position, dtype=np.float64)[:, None]
    return points.T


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
        # The grid inside a frame one cell wide: :meth:`see` sends every point off the grid into
        # the frame, which nothing reads, rather than testing the bounds and masking the points.
        self._framed = np.full((shape[0] + 2, shape[1] + 2), -np.inf)
        self.top = self._framed[1:-1, 1:-1]  # the highest point seen per cell; -inf: none
        self._last_frame = np.array(shape, dtype=np.float64)[:, None]  # per axis, the frame's far side
        self._rays = ray_columns(camera)
        self._window = int(math.ceil(reach / cell))
        # per axis, the cells' centres, as the read-out computes each: origin + (index + ½)·cell
        self._centres = [o + (np.arange(n) + 0.5) * self.cell for o, n in zip(self.origin, shape)]

    def clear(self) -> None:
        """Forget every point seen."""
        self._framed.fill(-np.inf)

    def see(self, depth: np.ndarray, position: tuple[float, float, float], rotation: tuple[float, ...]) -> None:
        """Remember the obstacle points of a depth image taken at this body pose (the floor's and
        those off the grid are dropped)."""
        points = depth_points(depth, position, rotation, self.camera, self._rays).T
        cells = points[:2] - self.origin[:, None]
        cells /= self.cell
        np.floor(cells, out=cells)
        # a cell off the grid goes onto the frame: -1 or the grid's size along its axis
        np.clip(cells, -1.0, self._last_frame, out=cells)
        cells = cells.astype(np.intp)
        # the flat index of (cell + 1) in the framed grid
        index = cells[0] * self._framed.shape[1]
        index += cells[1]
        index += self._framed.shape[1] + 1
        heights = points[2]
        heights[heights <= FLOOR_HEIGHT] = -np.inf  # the floor raises no cell
        # a flat index is numpy's fast path of ufunc.at (a tuple of index arrays is ~10x slower)
        np.maximum.at(self._framed.reshape(-1), index, heights)

    def clearance(self, position: tuple[float, float, float], yaw: float) -> np.ndarray:
        """``[sectors]`` xy distances (m) from ``position`` to the nearest remembered obstacle cell's
        centre per body-frame sector (:func:`mav_nav.task.surroundings.offset_clearance`), ``reach``
        where none is nearer; a cell counts if a point no lower than :data:`HEIGHT_MARGIN` under
        the MAV was seen in it."""
        x, y, z = position
        cx, cy = (int((v - o) // self.cell) for v, o in zip((x, y), self.origin))
        # Only a window of cells within the reach along each axis: any cell beyond lies over the
        # reach, which offset_clearance drops anyway. A MAV off the floor plan (its last step, out
        # of bounds) would give a negative stop, which slices most of the grid: its cells lie
        # beyond the reach, so only time would be lost.
        lo_x, lo_y = max(cx - self._window, 0), max(cy - self._window, 0)
        window = self.top[lo_x:max(cx + self._window + 1, 0), lo_y:max(cy + self._window + 1, 0)]
        counted = window >= z - HEIGHT_MARGIN
        # the same cells as np.nonzero(counted), which is ~5x slower in 2D
        ix, iy = np.unravel_index(counted.reshape(-1).nonzero()[0], counted.shape)
        return offset_clearance(self._centres[0][lo_x:][ix] - x, self._centres[1][lo_y:][iy] - y, yaw,
                                self.sectors, self.reach)

    def sectors_seen(self, position: tuple[float, float, float], yaw: float) -> np.ndarray:
        """:meth:`clearance` as the actor reads it (:func:`nearness`): ``[sectors]`` float32 in [0, 1]."""
        return nearness(self.clearance(position, yaw), self.reach)
