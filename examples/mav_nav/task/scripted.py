"""Non-learning baselines that act on the same normalized observation as the agents.

Both are batched callables ``policy(obs[B, 21]) -> actions[B, 3]`` for
:func:`mav_nav.task.batched.evaluate_pairs`; they only read the eq. 2 observation (no privileged
simulator state), so they show what the sensor makes possible:

- :class:`StraightLinePolicy`: turn toward the goal, fly to it, match its height; ignores the
  depth patches. Its success rate says how often a pair needs no avoidance at all.
- :class:`ScriptedPolicy`: the same, plus reflexes on the depth patches: slow down near an
  obstacle ahead, climb over it when the upper patches see past it (a low pillar), otherwise
  turn toward the more open side, and do not descend onto something close below.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from mav_nav.task.action_map import NeuroPlannerVelocityMap

from mav_nav.task.observation import denormalize, observation_size

# The env's action box (eq. 7's range), so the baselines command what an agent could.
_EQ7 = NeuroPlannerVelocityMap()
V_XY_RANGE = (float(_EQ7.low[0]), float(_EQ7.high[0]))
V_YAW_LIMIT = float(_EQ7.high[1])
V_Z_LIMIT = float(_EQ7.high[2])


# The grid the reflexes read: their rows are elevations, their columns bearings.
SCRIPTED_GRID: tuple[int, int] = (3, 4)


@dataclass(frozen=True)
class Decoded:
    """The physical quantities a policy can recover from a ``[B, 21]`` observation (3 × 4 grid)."""

    distance: np.ndarray  # r (m), saturated at r_min
    climb: np.ndarray  # goal height above the MAV, r·cos θ (m)
    bearing: np.ndarray  # φ (rad), positive to the left
    depth: np.ndarray  # [B, 3, 4] patch depths (m), row 0 the top of the image


def decode(obs: np.ndarray, grid: tuple[int, int] = SCRIPTED_GRID) -> Decoded:
    """Invert eq. 2 on a batch of observations (see :mod:`mav_nav.task.observation` for the layout)."""
    obs = np.asarray(obs)
    channels = observation_size(grid[0] * grid[1])
    if obs.ndim != 2 or obs.shape[1] != channels:
        raise ValueError(f"obs must have shape [B, {channels}] for a {grid[0]} x {grid[1]} depth grid, got {obs.shape}")
    state = denormalize(obs)
    return Decoded(state.r, state.r * np.cos(state.theta), state.phi, state.depth.reshape(-1, *grid))


@dataclass(frozen=True)
class StraightLinePolicy:
    """Aim at the goal and fly straight to it; the depth camera is ignored."""

    yaw_gain: float = 2.0  # rad/s per rad of bearing
    climb_gain: float = 0.6  # m/s per m of height error

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[B, 3]`` = (v_xy, v_yaw, v_z) for observations ``obs`` ``[B, 21]``."""
        goal = decode(obs)
        yaw = np.clip(self.yaw_gain * goal.bearing, -V_YAW_LIMIT, V_YAW_LIMIT)
        # Full speed only when facing the goal; creep while turning (v_xy cannot go below 0.05).
        forward = V_XY_RANGE[1] * np.clip(np.cos(goal.bearing), 0.0, 1.0) ** 4
        v_z = np.clip(self.climb_gain * goal.climb, -V_Z_LIMIT, V_Z_LIMIT)
        return np.stack((np.clip(forward, *V_XY_RANGE), yaw, v_z), axis=1)


@dataclass
class ScriptedPolicy:
    """Go to the goal with reflexes on the depth patches and a short memory. Metres, rad/s.

    - Straight ahead (centre columns of the middle row) closer than ``avoid_distance`` and
      nearer than the goal: if the top row sees much farther (the obstacle is low), climb and
      creep; otherwise turn toward the more open half.
    - An outer column closer than ``side_distance``: veer away (or climb if it is low).
    - After a climb reflex it keeps climbing for ``climb_steps``, since the camera sees over a
      pillar top before the body clears it, then does not descend for ``level_steps`` (it
      cannot see the pillar under it).
    - Memory: after a turn or veer reflex the obstacle's side is remembered for ``hold_steps``; in that
      time the policy does not turn toward that side and flies on regardless of the goal's
      bearing. This is what gets it past a pillar that has left the 58° view while still
      within the 0.5 m collision distance beside it, the commonest failure without it.
    - The bottom row's centre closer than ``below_distance`` (with the middle row clear): an
      obstacle whose top is about level with the camera, so above the body: climb and creep.

    Per-row memory: call :meth:`reset` with the batch size at the start of a batch
    (:func:`mav_nav.task.batched.evaluate_pairs` does); a new batch size also resets it.
    """

    yaw_gain: float = 2.0
    climb_gain: float = 0.6
    slow_distance: float = 2.5  # start slowing for an obstacle ahead closer than this
    stop_distance: float = 1.0  # creep speed at or below this
    avoid_distance: float = 2.0  # centre columns: react below this
    side_distance: float = 1.5  # outer columns: react below this
    see_over_margin: float = 1.5  # top row this much deeper than the middle row: a low obstacle
    turn_rate: float = 1.5  # rad/s while turning away from an obstacle ahead
    veer_rate: float = 1.0  # rad/s while veering away from one at the side
    hold_steps: int = 40  # 4 s at 10 Hz
    climb_steps: int = 10  # keep climbing 1 s (0.18 m) after the obstacle leaves the view
    level_steps: int = 40  # then do not descend for 4 s (up to 2 m flown over the obstacle)
    below_distance: float = 1.5  # bottom centre patches closer than this: something is under us

    def __post_init__(self) -> None:
        self.reset(0)

    def reset(self, batch_size: int) -> None:
        """Forget every row's remembered obstacle."""
        self._side = np.zeros(batch_size)  # +1: obstacle on the left, −1: on the right
        self._hold = np.zeros(batch_size, dtype=int)
        self._climb = np.zeros(batch_size, dtype=int)
        self._level = np.zeros(batch_size, dtype=int)
        self._flying = np.ones(batch_size, dtype=bool)

    def in_flight(self, rows: Sequence[int]) -> None:
        """The rows whose episodes fly at the next call (:func:`~mav_nav.task.batched.evaluate_pairs`
        on fewer simulators than pairs): only their memory advances, so a waiting row's episode
        starts from a fresh memory whatever the others did meanwhile."""
        self._flying = np.zeros(len(self._side), dtype=bool)
        self._flying[list(rows)] = True

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        """Actions ``[B, 3]`` = (v_xy, v_yaw, v_z) for observations ``obs`` ``[B, 21]``.

        Advances each row's memory by one step, so call it once per control step.
        """
        goal = decode(obs)
        rows = len(obs)
        if len(self._side) != rows:
            self.reset(rows)
        flying = self._flying
        mid, top, bottom = goal.depth[:, 1], goal.depth[:, 0], goal.depth[:, 2]
        ahead_col = 1 + mid[:, 1:3].argmin(axis=1)
        ahead = mid[np.arange(rows), ahead_col]
        horizontal = np.sqrt(np.maximum(goal.distance ** 2 - goal.climb ** 2, 0.0))
        low = top > mid + self.see_over_margin  # per column: the view above passes over it

        blocked = (ahead < self.avoid_distance) & (ahead < horizontal)
        low_ahead = blocked & low[np.arange(rows), ahead_col]
        side_left = (mid[:, 0] < self.side_distance) & (mid[:, 0] < horizontal)
        side_right = (mid[:, 3] < self.side_distance) & (mid[:, 3] < horizontal)
        low_side = ~blocked & ((side_left & low[:, 0]) | (side_right & low[:, 3]))
        # Something close in the bottom row while the middle row is clear: a pillar whose top
        # is just below the camera (mounted 0.14 m above the body), i.e. above the body.
        under = bottom[:, 1:3].min(axis=1) < self.below_distance
        seen_low = low_ahead | low_side | (under & ~blocked)
        # Climb on for a while after losing sight of it: the camera sees over a pillar top
        # 0.14 m before the body clears it.
        self._climb = np.where(flying, np.where(seen_low, self.climb_steps, np.maximum(self._climb - 1, 0)), self._climb)
        climbing = seen_low | (self._climb > 0)
        self._level = np.where(flying, np.where(climbing, self.level_steps, np.maximum(self._level - 1, 0)), self._level)
        turning = blocked & ~low_ahead
        veering = ~blocked & ~climbing & (side_left ^ side_right)
        open_left = mid[:, :2].mean(axis=1) >= mid[:, 2:].mean(axis=1)

        # remember which side the obstacle is on
        seen = np.where(turning, np.where(open_left, -1.0, 1.0), np.where(veering, np.where(side_left, 1.0, -1.0), 0.0))
        self._side = np.where(flying & (seen != 0), seen, self._side)
        self._hold = np.where(flying, np.where(seen != 0, self.hold_steps, np.maximum(self._hold - 1, 0)), self._hold)
        holding = self._hold > 0

        yaw = np.clip(self.yaw_gain * goal.bearing, -V_YAW_LIMIT, V_YAW_LIMIT)
        yaw = np.where(holding & (self._side > 0), np.minimum(yaw, 0.0), yaw)  # not toward the left
        yaw = np.where(holding & (self._side < 0), np.maximum(yaw, 0.0), yaw)
        yaw = np.where(turning, np.where(open_left, self.turn_rate, -self.turn_rate), yaw)
        yaw = np.where(veering, -self.veer_rate * self._side, yaw)

        slow = np.clip((ahead - self.stop_distance) / (self.slow_distance - self.stop_distance), 0.0, 1.0)
        facing = np.where(holding, 1.0, np.clip(np.cos(goal.bearing), 0.0, 1.0) ** 4)
        forward = np.where(climbing, 0.0, V_XY_RANGE[1] * facing * slow)
        v_z = np.clip(self.climb_gain * goal.climb, -V_Z_LIMIT, V_Z_LIMIT)
        v_z = np.where(climbing, V_Z_LIMIT, np.where(self._level > 0, np.maximum(v_z, 0.0), v_z))
        return np.stack((np.clip(forward, *V_XY_RANGE), yaw, v_z), axis=1)
