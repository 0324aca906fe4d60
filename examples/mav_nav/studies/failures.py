"""Why an episode collided: which obstacle it hit, and whether the camera could have seen it.

Geometry on the recorded trajectory, no rendering. An obstacle is *in view* at a step when part
of its footprint's outline lies inside the camera's horizontal field of view, in front of the
camera and within its range. Occlusion by nearer obstacles is ignored, so "in view" is an upper
bound on what the depth image showed; the collided obstacle is at most 0.5 m away at the end,
where nothing can stand between it and the MAV.

The question these answer: does a policy fly into what it sees (a control or learning problem),
or into what has left the view (a memory problem; the default observation history holds 4 s)?
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Iterable, Mapping, Sequence

import numpy as np

from mav_nav.sim.camera import CameraConfig
from mav_nav.task.collision import nearest_obstacle
from mav_nav.sim.vehicle import Rates
from mav_nav.sim.worlds import COLLISION_DISTANCE, World, xy_distance_to_boundary, xy_distance_to_footprint

OUTLINE_SPACING = 0.05  # metres between the sampled points of an obstacle's outline
# evaluate stores trajectories rounded to 0.1 mm: a collision judged at 0.49996 m may read 0.50003
STORED_ROUNDING = 1e-3
COURSE_LENGTH = 3.0  # metres of straight flight over which a course's clearance is measured
CATEGORIES = ("in view", "left the view within the history", "left the view before the history", "never in view")


@dataclass(frozen=True)
class CollisionReport:
    """One collision.

    ``obstacle``: ``"pillar <i>"`` (its index in the world file) or ``"wall"``.
    ``bearing_deg``: the direction of the obstacle's nearest point from the heading at the
    collision (0 ahead, positive to the left). ``steps_since_in_view``: 0 if the obstacle was in
    view at the collision, otherwise how many steps before it was last in view (``None``: never
    during the episode). ``turn_deg``: the heading change over the last second, signed like the
    bearing. ``goal_bearing_deg``: the direction of the goal from the heading at the collision.
    ``course_clearance``: where the obstacle left the view before the collision, how close
    flying straight on from that pose would have come to it (:func:`course_clearance`); under
    the collision distance, the MAV was already on a collision course when it lost sight of it.
    """

    obstacle: str
    bearing_deg: float
    steps_since_in_view: int | None
    turn_deg: float
    goal_bearing_deg: float
    course_clearance: float | None

    def category(self, history_steps: int) -> str:
        """One of :data:`CATEGORIES`; ``history_steps`` is the oldest observation the policy saw."""
        if self.steps_since_in_view is None:
            return CATEGORIES[3]
        if self.steps_since_in_view == 0:
            return CATEGORIES[0]
        return CATEGORIES[1] if self.steps_since_in_view <= history_steps else CATEGORIES[2]


def _wrap_deg(angle: float) -> float:
    return (math.degrees(angle) + 180.0) % 360.0 - 180.0


def _segment(a: tuple[float, float], b: tuple[float, float]) -> np.ndarray:
    n = max(int(math.ceil(math.dist(a, b) / OUTLINE_SPACING)), 1)
    t = np.linspace(0.0, 1.0, n + 1)[:, None]
    return (1 - t) * np.asarray(a) + t * np.asarray(b)


def _rectangle_outline(cx: float, cy: float, hx: float, hy: float) -> np.ndarray:
    corners = [(cx - hx, cy - hy), (cx + hx, cy - hy), (cx + hx, cy + hy), (cx - hx, cy + hy)]
    return np.concatenate([_segment(corners[i], corners[(i + 1) % 4]) for i in range(4)])


def obstacle_outline(world: World, obstacle: str) -> np.ndarray:
    """``[N, 2]`` points along an obstacle's outline in the plane (``"wall"``: the inner faces)."""
    if obstacle == "wall":
        hx, hy = world.half_size
        return _rectangle_outline(0.0, 0.0, hx, hy)
    pillar = world.pillars[int(obstacle.split()[1])]
    return _rectangle_outline(pillar.center[0], pillar.center[1], pillar.size[0] / 2, pillar.size[1] / 2)


def in_view(outline: np.ndarray, pose: Sequence[float], camera: CameraConfig) -> bool:
    """Whether any outline point is inside the camera's horizontal FOV and range at ``pose``
    (x, y, z, yaw)."""
    x, y, _, yaw = pose
    dx, dy = outline[:, 0] - x, outline[:, 1] - y
    ahead = dx * math.cos(yaw) + dy * math.sin(yaw)  # planar depth along the optical axis
    left = -dx * math.sin(yaw) + dy * math.cos(yaw)
    half_fov = math.radians(camera.horizontal_fov_deg) / 2
    visible = (ahead > camera.near) & (ahead <= camera.far_reading) & (np.abs(left) <= ahead * math.tan(half_fov))
    return bool(visible.any())


def obstacle_distance(world: World, obstacle: str, x: float, y: float) -> float:
    """The xy distance from (x, y) to an obstacle as the Fig. 6 judgment measures it."""
    if obstacle == "wall":
        return xy_distance_to_boundary(x, y, world)
    return xy_distance_to_footprint(x, y, world.pillars[int(obstacle.split()[1])])


def course_clearance(world: World, obstacle: str, pose: Sequence[float], length: float = COURSE_LENGTH) -> float:
    """How close flying straight ahead from ``pose`` (x, y, z, yaw) for ``length`` metres
    comes to ``obstacle``, in the xy plane."""
    x, y, _, yaw = pose
    steps = np.linspace(0.0, length, int(math.ceil(length / OUTLINE_SPACING)) + 1)
    return min(obstacle_distance(world, obstacle, x + t * math.cos(yaw), y + t * math.sin(yaw)) for t in steps)


def clearance(world: World, trajectory: np.ndarray) -> float:
    """The closest an episode came, in the xy plane, to an obstacle the Fig. 6 judgment counts
    at its height then."""
    return min((nearest_obstacle(world, (x, y, z))[0] for x, y, z, _ in np.asarray(trajectory, dtype=float)),
               default=math.inf)


def collided_obstacle(world: World, position: Sequence[float], threshold: float = COLLISION_DISTANCE) -> str:
    """The nearest obstacle that the Fig. 6 judgment counts as hit at ``position`` (x, y, z)."""
    distance, name = nearest_obstacle(world, tuple(position))
    if distance >= threshold + STORED_ROUNDING:
        raise ValueError(f"position {tuple(position)} is no collision in world {world.name!r}: the nearest "
                         f"obstacle is {distance:.3f} m away, expected under {threshold} m")
    return name


def collision_report(world: World, trajectory: np.ndarray, goal: Sequence[float],
                     camera: CameraConfig | None = None, threshold: float = COLLISION_DISTANCE) -> CollisionReport:
    """Explain the collision that ended ``trajectory`` (``[steps + 1, 4]`` of x, y, z, yaw)."""
    camera = camera or CameraConfig()
    trajectory = np.asarray(trajectory, dtype=float)
    if trajectory.ndim != 2 or trajectory.shape[1] != 4 or len(trajectory) < 1:
        raise ValueError(f"trajectory must be [steps + 1, 4] (x, y, z, yaw), got shape {trajectory.shape}")
    last = trajectory[-1]
    obstacle = collided_obstacle(world, last[:3], threshold)
    outline = obstacle_outline(world, obstacle)
    since = next((k for k, pose in enumerate(trajectory[::-1]) if in_view(outline, pose, camera)), None)
    nearest = outline[np.argmin(np.hypot(outline[:, 0] - last[0], outline[:, 1] - last[1]))]
    bearing = _wrap_deg(math.atan2(nearest[1] - last[1], nearest[0] - last[0]) - last[3])
    earlier = trajectory[max(len(trajectory) - 1 - Rates().control_hz, 0)]  # a second of recorded steps before
    goal_bearing = _wrap_deg(math.atan2(goal[1] - last[1], goal[0] - last[0]) - last[3])
    course = course_clearance(world, obstacle, trajectory[-1 - since]) if since else None
    return CollisionReport(obstacle, bearing, since, _wrap_deg(last[3] - earlier[3]), goal_bearing, course)


def collision_reports(world: World, episodes: Iterable[Mapping], camera: CameraConfig | None = None) -> list[CollisionReport]:
    """A report for every collision among ``episodes`` (rows of ``episodes-<world>.jsonl``)."""
    return [collision_report(world, e["trajectory"], e["goal"], camera)
            for e in episodes if e["outcome"] == "collision"]


def summarize_collisions(reports: Sequence[CollisionReport], episodes: int, history_steps: int,
                         success_clearances: Sequence[float] = (), threshold: float = COLLISION_DISTANCE) -> dict:
    """Shares of ``episodes`` per category, and the medians that describe the collisions;
    ``success_clearances`` (:func:`clearance` of each successful episode) gives their median."""
    if episodes < len(reports) + len(success_clearances):
        raise ValueError(f"episodes must be at least the collisions and successes given, "
                         f"{len(reports) + len(success_clearances)}, got {episodes}")
    counts = Counter(r.category(history_steps) for r in reports)
    courses = [r.course_clearance for r in reports if r.course_clearance is not None]

    def median(values: list[float]) -> float | None:
        return float(np.median(values)) if values else None

    return {
        "episodes": episodes,
        "collision_rate": len(reports) / episodes if episodes else 0.0,
        "by_category": {c: counts.get(c, 0) / episodes if episodes else 0.0 for c in CATEGORIES},
        "wall_rate": sum(r.obstacle == "wall" for r in reports) / episodes if episodes else 0.0,
        "median_abs_bearing_deg": median([abs(r.bearing_deg) for r in reports]),
        "median_abs_turn_deg": median([abs(r.turn_deg) for r in reports]),
        # Turning toward the obstacle: the last second's turn has the obstacle's side.
        "turned_toward_obstacle": (sum(r.turn_deg * r.bearing_deg > 0 for r in reports) / len(reports)) if reports else None,
        "median_abs_goal_bearing_deg": median([abs(r.goal_bearing_deg) for r in reports]),
        # of the collisions with an obstacle that had left the view: already on a collision course then
        "on_course_when_lost": (sum(c < threshold for c in courses) / len(courses)) if courses else None,
        "median_course_clearance": median(courses),
        "median_success_clearance": median(list(success_clearances)),
    }
