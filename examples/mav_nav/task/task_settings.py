"""What a training run's task is beyond its curriculum: the actor's observation, the critic's, and
how the training episodes end and are rewarded.

A run stores its :class:`TaskSettings` in ``progress.json`` (``ship`` copies the observation's
into a shipped policy's record) and keeps them when it resumes; a sweep refuses a cell directory
made with others; evaluation reads the observation's and the collision rule back, so that a
checkpoint is flown on the observation it was trained on and judged under its rule at Table I's
0.5 m whatever distance it trained to.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields
from typing import Any, Optional

from mav_nav.sim.camera import DEFAULT_SENSOR, OLD_SENSOR, sensor_camera
from mav_nav.task.action_map import NeuroPlannerVelocityMap
from mav_nav.task.collision import check_collision_rule
from mav_nav.task.pieces import check_history
from mav_nav.task.reward import ProximityPenalty
from mav_nav.sim.worlds import COLLISION_DISTANCE

# Not in the paper, whose state is memoryless: the observations of 1, 2 and 4 s before (at 10 Hz)
# let a policy remember a pillar its 58° camera has lost sight of while still within collision
# distance. With the task's Kinect sensor the scripted reflexes fly 90 % / 99 % of eval-1 / eval-2
# with a 4 s memory of an obstacle's side and 33 % / 33 % without, and no memoryless RL run flies
# more than 38 % of any evaluation world (docs/results.md §1.1, §2.5, §2.6). The runs that set this
# default used the old sensor (docs/archive/old-sensor.md §3.3).
DEFAULT_HISTORY: tuple[int, ...] = (10, 20, 40)
# The actor's action maps by name: eq. 7 (the paper's), or one rate per velocity onto its range.
ACTION_MAPS: tuple[str, ...] = ("eq7", "box")
VZ_MAX = NeuroPlannerVelocityMap().alpha[2]  # eq. 7's α₃, the env's vertical speed limit (m/s)


def check_collision_distance(collision_distance: float) -> float:
    """``collision_distance`` as a float, or a ValueError naming it: the training episodes'
    threshold must be at least Table I's, or evaluation would end episodes training never did."""
    number = isinstance(collision_distance, (int, float)) and not isinstance(collision_distance, bool)
    if not (number and collision_distance >= COLLISION_DISTANCE):
        raise ValueError(f"collision_distance must be a number of metres >= {COLLISION_DISTANCE} (Table I's "
                         f"threshold, which evaluation keeps), got {collision_distance!r}")
    return float(collision_distance)


@dataclass(frozen=True)
class TaskSettings:
    """A training run's task settings; the defaults are the task's.

    Attributes:
        history: step offsets of the earlier observations the actor also sees
            (:class:`~mav_nav.task.env.MAVNavEnv`'s ``history``; ``()`` is the paper's memoryless state).
        collision_distance: the xy distance from an obstacle that ends a training episode (Table
            I's ε_obs,th, 0.5 m, or more to train a margin; evaluation keeps 0.5 m).
        proximity_penalty: a cost near obstacles added to eq. 13's training reward, or ``None``.
        privileged_critic: whether the critic also sees the obstacles all round the MAV
            (:mod:`mav_nav.task.surroundings`); the actor never does.
        obstacle_memory: whether the actor also sees the nearest obstacle per sector among those
            the episode's depth images showed (:mod:`mav_nav.task.obstacle_memory`).
        sensor: the depth camera, by name (:data:`mav_nav.sim.camera.SENSORS`): ``"kinect"``, eq. 1
            over the effective pixels on a 3 × 4 grid, ``"kinect-2x6"`` or ``"kinect-1x12"`` on
            other grids, or ``"all-pixels"``, the old sensor of earlier runs.
        action_map: how the actor's rates become velocity setpoints (:data:`ACTION_MAPS`):
            ``"eq7"``, the paper's 4 rates, or ``"box"``, one rate per velocity mapped onto its
            range (for an ANN actor, SB3's tanh-squashed action; not in the paper).
        vz_limit: the largest vertical speed the action map commands, m/s (eq. 7's α₃; at most
            the env's :data:`VZ_MAX`, the paper's 0.18); below it, a pinned v_z output leaves the
            height band more slowly (not in the paper).
        collision_rule: what ``collision_distance`` is measured to, in training and evaluation alike
            (:mod:`mav_nav.task.collision`): ``"face"``, a pillar's footprint (the strictest
            reading, and every run's before the rule was a setting), or ``"eq13"``, eq. 13's
            point distance to a pillar's centre, with the Iris's body touching a pillar or wall.

    A bad value is refused by name (a ValueError) when the settings are made.
    """

    history: tuple[int, ...] = DEFAULT_HISTORY
    collision_distance: float = COLLISION_DISTANCE
    proximity_penalty: Optional[ProximityPenalty] = None
    privileged_critic: bool = False
    obstacle_memory: bool = False
    sensor: str = DEFAULT_SENSOR
    action_map: str = "eq7"
    vz_limit: float = VZ_MAX
    collision_rule: str = "face"

    def __post_init__(self) -> None:
        object.__setattr__(self, "history", check_history(self.history))
        object.__setattr__(self, "collision_distance", check_collision_distance(self.collision_distance))
        check_collision_rule(self.collision_rule)
        if self.proximity_penalty is not None:
            if not isinstance(self.proximity_penalty, ProximityPenalty):
                raise ValueError(f"proximity_penalty must be a ProximityPenalty or None, got {self.proximity_penalty!r}")
            self.proximity_penalty.check(self.collision_distance)
        for name in ("privileged_critic", "obstacle_memory"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be a bool, got {getattr(self, name)!r}")
        sensor_camera(self.sensor)
        if self.action_map not in ACTION_MAPS:
            raise ValueError(f"action_map must be one of {list(ACTION_MAPS)}, got {self.action_map!r}")
        number = isinstance(self.vz_limit, (int, float)) and not isinstance(self.vz_limit, bool)
        if not (number and 0 < self.vz_limit <= VZ_MAX):
            raise ValueError(f"vz_limit must be a speed in (0, {VZ_MAX}] m/s (the env's limit), got {self.vz_limit!r}")
        object.__setattr__(self, "vz_limit", float(self.vz_limit))

    def record(self) -> dict[str, Any]:
        """The settings as ``progress.json`` stores them (JSON values)."""
        return {"history": list(self.history), "collision_distance": self.collision_distance,
                "collision_rule": self.collision_rule,
                "proximity_penalty": None if self.proximity_penalty is None else asdict(self.proximity_penalty),
                "privileged_critic": self.privileged_critic, "obstacle_memory": self.obstacle_memory,
                "sensor": self.sensor, "action_map": self.action_map, "vz_limit": self.vz_limit}

    @classmethod
    def of_record(cls, record: dict) -> "TaskSettings":
        """The settings in a run's ``progress.json`` or a shipped policy's record (as a dict). A
        setting the record lacks is what runs made before it existed had: the paper's memoryless
        state, Table I's collision distance measured to a pillar's face, eq. 13's reward, eq. 9's critic of the state, no
        obstacle memory, the old all-pixel sensor and eq. 7's action map with its v_z range; a penalty stored before ``over_pillars`` existed was measured in the plane."""
        penalty = record.get("proximity_penalty")
        return cls(history=tuple(record.get("history", ())),
                   collision_distance=record.get("collision_distance", COLLISION_DISTANCE),
                   collision_rule=record.get("collision_rule", "face"),
                   proximity_penalty=None if penalty is None else ProximityPenalty(**{"over_pillars": False, **penalty}),
                   privileged_critic=record.get("privileged_critic", False),
                   obstacle_memory=record.get("obstacle_memory", False),
                   sensor=record.get("sensor", OLD_SENSOR), action_map=record.get("action_map", "eq7"),
                   vz_limit=record.get("vz_limit", VZ_MAX))

    def observation_kwargs(self) -> dict[str, Any]:
        """The :func:`~mav_nav.task.pieces.make_env` arguments that make the actor's observation."""
        return {"history": self.history, "obstacle_memory": self.obstacle_memory, "camera": sensor_camera(self.sensor)}

    def evaluation_kwargs(self) -> dict[str, Any]:
        """The :func:`~mav_nav.task.pieces.make_env` arguments of an evaluation episode: the actor's
        observation, judged under the run's collision rule at Table I's distance."""
        return {**self.observation_kwargs(), "collision_rule": self.collision_rule}

    def env_kwargs(self) -> dict[str, Any]:
        """The :func:`~mav_nav.task.pieces.make_env` arguments of a training episode."""
        return {**self.evaluation_kwargs(), "collision_distance": self.collision_distance,
                "proximity_penalty": self.proximity_penalty, "critic_observation": self.privileged_critic}

    def differences(self, other: "TaskSettings") -> list[str]:
        """The names of the settings in which ``other`` differs, in field order."""
        return [f.name for f in fields(self) if getattr(self, f.name) != getattr(other, f.name)]
