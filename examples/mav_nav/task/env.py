"""``MAVNavEnv``: the gymnasium environment of the paper's point-to-point 3D navigation task.

Observation: ``Box(0, 1, (21,), float32)``, the normalized state of eq. 2 (:mod:`mav_nav.task.observation`),
the paper's memoryless state. The departures a run may add to it (an observation history, the
obstacle memory, a critic's view of the surroundings) are wrappers, composed by
:func:`mav_nav.task.pieces.make_env`.
Action: ``Box`` (v_xy ∈ [0.05, 0.5] m/s forward, v_yaw ∈ [−1.8, 1.8] rad/s, v_z ∈ [−0.18, 0.18]
m/s), the range of the paper's eq. 7 map (:class:`mav_nav.task.action_map.NeuroPlannerVelocityMap`).
Each step holds the setpoint for 1/control_hz seconds (0.1 s by default).

Reset options (``env.reset(seed=..., options=...)``):

- ``{"pair": i}``: the i-th stored evaluation pair of the world (``worlds/<name>.pairs.json``),
- ``{"pair": {"start": [x, y, yaw], "goal": [x, y, z]}}`` or a :class:`mav_nav.sim.worlds.Pair`,
- ``{"start": [x, y, yaw], "goal": [x, y, z]}``: the same, given separately,
- nothing: a start and goal drawn from the world's sampling rules with ``self.np_random``.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import gymnasium as gym
import numpy as np
from mav_nav.task.action_map import NeuroPlannerVelocityMap
from spikerl.validation import check_int, check_positive, check_real_array

from mav_nav.sim.camera import CameraConfig, pool_depth
from mav_nav.task.observation import normalize_state, observation_size, raw_state
from mav_nav.task.collision import check_collision_rule, collides
from mav_nav.task.reward import ProximityPenalty, judge_step
from mav_nav.sim.simulator import MAVSimulator
from mav_nav.sim.vehicle import ControllerGains, Rates, VehicleParams, rotation_matrix, yaw_of
from mav_nav.sim.worlds import (COLLISION_DISTANCE, Pair, World, load_pairs, load_world, pair_from, sample_pair,
                                 xy_distance_to_boundary)

# The largest shipped world (eval-2, 20 × 20 m) has a 28.3 m floor diagonal; at half the top
# speed (0.25 m/s) and 10 Hz that is 1132 steps. 1200 steps = 120 s of flight.
DEFAULT_MAX_STEPS = 1200
ACTION_TOLERANCE = 1e-5  # float32 rounding of eq. 7's output may overshoot the bounds slightly


class Sighting(NamedTuple):
    """What the env saw at its latest observation: the ``[H, W]`` metric depth image and the MAV's
    pose (position, row-major body → world rotation, yaw), for the wrappers that add to it."""

    depth: np.ndarray
    position: tuple[float, float, float]
    rotation: tuple[float, ...]
    yaw: float


class MAVNavEnv(gym.Env):
    """A quadrotor with a forward depth camera flying from a start to a goal among pillars.

    Args:
        world: a shipped world name (``"train-1"`` … ``"train-4"``, ``"eval-1"``, ``"eval-2"``), a
            path to a world JSON file, a dict in the world schema, or a :class:`World`.
        render_mode: ``None``, ``"rgb_array"`` (a chase-camera image from :meth:`render`) or
            ``"human"`` (the pybullet GUI, where a display exists).
        max_steps: agent steps before the episode is truncated.
        camera: depth camera and pooling grid (:class:`CameraConfig`).
        rates: physics, controller and agent rates (:class:`Rates`).
        vehicle, gains: quadrotor parameters and controller gains.
        include_depth_image: put the ``[H, W]`` metric depth image in ``info["depth_image"]``.
        collision_distance: the Fig. 6 threshold ε_obs,th in metres.
        collision_rule: what ``collision_distance`` is measured to (:data:`mav_nav.task.collision.COLLISION_RULES`):
            ``"face"``, a pillar's or wall's face, or ``"eq13"``, a pillar's centre, with the
            vehicle's body touching a pillar or wall ending the episode too.
        proximity_penalty: a cost per step flown near an obstacle (:class:`ProximityPenalty`; not in
            the paper's eq. 13, so ``None`` by default).
        profile: accumulate physics/control/camera seconds in ``self.sim.timings``.
    """

    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 10}

    def __init__(self, world: str | dict | World = "train-1", render_mode: str | None = None,
                 max_steps: int = DEFAULT_MAX_STEPS, camera: CameraConfig | None = None, rates: Rates | None = None,
                 vehicle: VehicleParams | None = None, gains: ControllerGains | None = None,
                 include_depth_image: bool = False, collision_distance: float = COLLISION_DISTANCE,
                 profile: bool = False, proximity_penalty: ProximityPenalty | None = None, collision_rule: str = "face"):
        # every argument is checked before the simulator connects, so a refused one leaks no pybullet client
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or one of {self.metadata['render_modes']}, got {render_mode!r}")
        max_steps = check_int("max_steps", max_steps, minimum=1)
        for name, value, kind in (("camera", camera, CameraConfig), ("rates", rates, Rates),
                                  ("vehicle", vehicle, VehicleParams), ("gains", gains, ControllerGains)):
            if value is not None and not isinstance(value, kind):
                raise TypeError(f"{name} must be None or a {kind.__name__}, got {type(value).__name__} {value!r}")
        for name, value in (("include_depth_image", include_depth_image), ("profile", profile)):
            if not isinstance(value, bool):  # a truthy "no" would switch it on
                raise ValueError(f"{name} must be a bool, got {value!r}")
        collision_distance = check_positive("collision_distance", collision_distance)
        self.collision_rule = check_collision_rule(collision_rule)
        if proximity_penalty is not None and not isinstance(proximity_penalty, ProximityPenalty):
            raise ValueError(f"proximity_penalty must be None or a ProximityPenalty, got {proximity_penalty!r}")
        self.proximity_penalty = None if proximity_penalty is None else proximity_penalty.check(collision_distance)
        self.world = load_world(world)
        self.render_mode = render_mode
        self.max_steps = max_steps
        self.include_depth_image = include_depth_image
        self.collision_distance = collision_distance
        self.sim = MAVSimulator(self.world, camera, rates, vehicle, gains, gui=render_mode == "human", profile=profile)
        self.camera = self.sim.camera
        self.control_hz = self.sim.rates.control_hz
        velocity_map = NeuroPlannerVelocityMap()
        self.action_space = gym.spaces.Box(velocity_map.low, velocity_map.high, dtype=np.float32)
        self._low, self._high = self.action_space.low.tolist(), self.action_space.high.tolist()
        self.observation_space = gym.spaces.Box(0.0, 1.0, (observation_size(self.camera.patches),), dtype=np.float32)
        self.latest: Sighting | None = None  # set by every observation
        self._pairs: list[Pair] | None = None
        self._goal: tuple[float, float, float] | None = None
        self.pair: Pair | None = None
        self._episode_over = False  # the last step terminated or truncated the episode
        self._closed = False

    # -- episode ----------------------------------------------------------------------------------

    @property
    def stored_pairs(self) -> list[Pair]:
        """The world's stored evaluation pairs (loaded on first use)."""
        if self._pairs is None:
            self._pairs = load_pairs(self.world)
        return self._pairs

    def _pair_from_options(self, options: dict[str, Any] | None) -> Pair:
        options = dict(options or {})
        unknown = sorted(set(options) - {"pair", "start", "goal"})
        if unknown:
            raise ValueError(f"reset options may hold 'pair' or 'start' and 'goal', got unknown keys {unknown}")
        if "pair" in options:
            if "start" in options or "goal" in options:
                raise ValueError("reset options take either 'pair' or 'start' and 'goal', not both")
            chosen = options["pair"]
            if isinstance(chosen, (int, np.integer)) and not isinstance(chosen, bool):
                pairs = self.stored_pairs
                if not 0 <= chosen < len(pairs):
                    raise ValueError(f"options['pair'] must be an index in [0, {len(pairs)}) of world {self.world.name!r}'s stored pairs, got {chosen}")
                return pairs[int(chosen)]
            return pair_from(chosen, "options['pair']")
        if "start" in options or "goal" in options:
            if not ("start" in options and "goal" in options):
                raise ValueError("reset options need both 'start' [x, y, yaw] and 'goal' [x, y, z]")
            return pair_from({"start": options["start"], "goal": options["goal"]}, "options start/goal")
        return sample_pair(self.world, self.np_random)

    def _check_pair(self, pair: Pair) -> None:
        (sx, sy, yaw), goal = pair.start, pair.goal
        low, high = self.world.height_band
        rule = f"(collision rule {self.collision_rule!r})"
        hx, hy = self.world.half_size
        for name, (x, y) in (("start", (sx, sy)), ("goal", goal[:2])):
            # a wall-less arena has no wall to refuse it: the first step would end the episode out of bounds
            if xy_distance_to_boundary(x, y, self.world) < 0:
                raise ValueError(f"{name} must lie inside the arena x∈[{-hx}, {hx}], y∈[{-hy}, {hy}] of world "
                                 f"{self.world.name!r}, got {list(getattr(pair, name))}")
        if collides(self.world, (sx, sy, self.world.takeoff_altitude), self.collision_distance, self.collision_rule, yaw):
            raise ValueError(f"start {list(pair.start)} is within {self.collision_distance} m of an obstacle at "
                             f"take-off altitude {rule}")
        if not low < goal[2] < high:
            raise ValueError(f"goal height must lie inside the height band {list(self.world.height_band)}, got {goal[2]}")
        # the heading on arrival is the policy's: a goal must be clear at any
        if any(collides(self.world, goal, self.collision_distance, self.collision_rule, k * math.pi / 8) for k in range(8)):
            raise ValueError(f"goal {list(goal)} is within {self.collision_distance} m of an obstacle {rule}")

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        """Spawn on the floor at the start, take off to the world's altitude, observe."""
        if self._closed:
            raise RuntimeError("reset() after close(): the env's pybullet client is released; make a new MAVNavEnv")
        if seed is not None:  # gymnasium's own refusal names neither the argument nor the value
            seed = check_int("seed", seed, minimum=0)
        super().reset(seed=seed)
        pair = self._pair_from_options(options)
        self._check_pair(pair)
        self.pair, self._goal = pair, pair.goal
        self.sim.spawn(*pair.start)
        self.takeoff_time = self.sim.take_off(self.world.takeoff_altitude)
        meas = self.sim.measure()
        self._position = meas.position
        self._distance = math.dist(meas.position, self._goal)
        self._steps, self._path_length = 0, 0.0
        self._episode_over = False
        obs, info = self._observe(meas)
        info.update(is_success=False, collision=False, out_of_bounds=False, takeoff_time=self.takeoff_time)
        return obs, info

    def _check_action(self, action: Any) -> tuple[float, float, float]:
        # refused, not cast: a complex action's imaginary part would be dropped with only a warning
        values = check_real_array("action", action, "(v_xy, v_yaw, v_z)")
        if values.shape != (3,):
            raise ValueError(f"action must have shape (3,) = (v_xy, v_yaw, v_z), got shape {values.shape}")
        checked = []
        for value, low, high in zip(values.tolist(), self._low, self._high):
            if not math.isfinite(value):
                raise ValueError(f"action must be finite, got {values.tolist()}")
            if not low - ACTION_TOLERANCE <= value <= high + ACTION_TOLERANCE:
                raise ValueError(f"action must lie in the action space [{list(self._low)}, {list(self._high)}], got {values.tolist()}")
            checked.append(min(max(value, low), high))  # only float rounding within ACTION_TOLERANCE
        return tuple(checked)

    def step(self, action: Any) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        """Hold the velocity setpoint for one control period; reward and end as eq. 13 and Fig. 6.

        A RuntimeError before the first :meth:`reset`, once the episode has ended (until the next
        :meth:`reset`) and after :meth:`close`.
        """
        if self._closed:
            raise RuntimeError("step() after close(): the env's pybullet client is released; make a new MAVNavEnv")
        if self._goal is None:
            raise RuntimeError("call reset() before step()")
        if self._episode_over:
            # gymnasium leaves this undefined (its checker only warns): the MAV would fly on from a
            # collision or past the goal and earn rewards no episode can have
            raise RuntimeError(f"step() after the episode ended (terminated or truncated at step {self._steps}); "
                               "call reset() to start the next one")
        v_xy, v_yaw, v_z = self._check_action(action)
        self.sim.advance(v_xy, v_yaw, v_z)
        meas = self.sim.measure()
        self._path_length += math.dist(self._position, meas.position)
        self._position = meas.position
        yaw = yaw_of(rotation_matrix(meas.quaternion))
        result = judge_step(self.world, meas.position, self._goal, self._distance, self.collision_distance,
                            self.proximity_penalty, self.collision_rule, yaw)
        self._distance = math.dist(meas.position, self._goal)
        self._steps += 1
        truncated = not result.terminated and self._steps >= self.max_steps
        self._episode_over = result.terminated or truncated
        obs, info = self._observe(meas)
        info.update(is_success=result.success, collision=result.collision, out_of_bounds=result.out_of_bounds)
        return obs, float(result.reward), result.terminated, truncated, info

    # -- observation ------------------------------------------------------------------------------

    def _observe(self, meas) -> tuple[np.ndarray, dict[str, Any]]:
        depth = self.sim.depth(meas)
        features = pool_depth(depth, self.camera.grid, self.camera.far_reading)
        rotation = rotation_matrix(meas.quaternion)
        yaw = yaw_of(rotation)
        yaw_rate = meas.angular_velocity[2]
        state = raw_state(meas.position, yaw, meas.velocity, yaw_rate, self._goal, features)
        elapsed = self._steps / self.control_hz
        info = {
            "state": state,
            "position": np.array(meas.position),
            "yaw": yaw,
            "velocity": np.array(meas.velocity),
            "yaw_rate": yaw_rate,
            "goal": np.array(self._goal),
            "distance_to_goal": self._distance,
            "path_length": self._path_length,
            "mean_speed": self._path_length / elapsed if elapsed > 0 else 0.0,
            "steps": self._steps,
        }
        if self.include_depth_image:
            info["depth_image"] = depth
        self.latest = Sighting(depth, meas.position, rotation, yaw)
        return normalize_state(state), info

    # -- gymnasium plumbing -----------------------------------------------------------------------

    def render(self) -> np.ndarray | None:
        """``rgb_array``: a ``[240, 320, 3]`` uint8 chase-camera image; ``human``: the GUI is live."""
        if self.render_mode == "rgb_array":
            return self.sim.chase_image()
        return None

    def close(self) -> None:
        """Release the pybullet client."""
        if getattr(self, "sim", None) is not None:
            self.sim.close()
            self._closed = True
