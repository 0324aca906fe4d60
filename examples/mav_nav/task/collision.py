"""The collision judgment (Fig. 6, eq. 13's ε_obs,th) under its two readings, as a named rule.

The paper ends an episode when "the distance in the xy-plane between the MAV and the obstacle"
is under 0.5 m (Fig. 6), for the obstacles as tall as the MAV or taller, and does not say what
the distance is measured to. Two readings are defensible, and a run names the one it trains and
is judged under (:data:`COLLISION_RULES`):

- ``"face"``: 0.5 m from a pillar's footprint or a wall's inner face, the strictest reading, and
  the rule of every run made before the rule was a setting.
- ``"eq13"``: eq. 13 as written, d_euclid(P_k, P_obs), a distance between two points: the MAV's
  position and the obstacle's, which Gazebo gives as its model pose, a pillar's centre. The
  episode also ends when the vehicle's body touches a pillar or a wall, as it would crash in
  Gazebo. Walls have no centre to measure to and count by contact alone.

Both are measured as a *clearance*: a number that the rule compares with the threshold, so that
the collision, the start and goal checks and the proximity penalty read one definition. Under
``face`` it is the xy distance to the face; under ``eq13`` it is ``threshold + min(centre
distance − threshold, body gap)``, below the threshold exactly when either condition holds.
"""

from __future__ import annotations

import math
from mav_nav.sim.worlds import Pillar, World, xy_distance_to_boundary, xy_distance_to_footprint

COLLISION_RULES: tuple[str, ...] = ("face", "eq13")

# The Iris's collision geometry, from PX4 SITL's model (PX4-Autopilot
# Tools/simulation/gazebo-classic/sitl_gazebo-classic/models/iris/iris.sdf.jinja): base_link's
# collision box is 0.47 × 0.47 × 0.11 m, and the rotor links sit at (0.13, −0.22), (−0.13, 0.20),
# (0.13, 0.22) and (−0.13, −0.20) m in the body frame (x forward), 0.023 m up, each a cylinder of
# radius 0.128 m. Taken level (the tilt of a velocity-controlled flight shrinks the planform by
# under 1 %) and in the xy-plane, as Fig. 6 judges.
IRIS_BOX_HALF_SIDE = 0.47 / 2
IRIS_ROTOR_CENTRES: tuple[tuple[float, float], ...] = ((0.13, -0.22), (-0.13, 0.20), (0.13, 0.22), (-0.13, -0.20))
IRIS_ROTOR_RADIUS = 0.128


def check_collision_rule(rule: str) -> str:
    """``rule`` itself, or a ValueError naming it and the known rules."""
    if rule not in COLLISION_RULES:
        raise ValueError(f"collision_rule must be one of {list(COLLISION_RULES)}, got {rule!r}")
    return rule


def _body_frame(yaw: float) -> tuple[float, float]:
    return math.cos(yaw), math.sin(yaw)


def body_box_corners(x: float, y: float, yaw: float) -> list[tuple[float, float]]:
    """The world xy of the collision box's four corners of a MAV at (x, y) heading ``yaw``."""
    c, s = _body_frame(yaw)
    h = IRIS_BOX_HALF_SIDE
    return [(x + c * bx - s * by, y + s * bx + c * by) for bx, by in ((h, h), (-h, h), (-h, -h), (h, -h))]


def rotor_centres(x: float, y: float, yaw: float) -> list[tuple[float, float]]:
    """The world xy of the four rotor discs' centres of a MAV at (x, y) heading ``yaw``."""
    c, s = _body_frame(yaw)
    return [(x + c * bx - s * by, y + s * bx + c * by) for bx, by in IRIS_ROTOR_CENTRES]


def _box_to_rectangle_gap(corners: list[tuple[float, float]], yaw: float, x: float, y: float, pillar: Pillar) -> float:
    """Signed gap between the MAV's box and a pillar's footprint: the distance between them where
    apart, minus the shallowest overlap along a separating axis where they overlap."""
    (cx, cy), (sx, sy) = pillar.center, pillar.size
    rectangle = [(cx + dx * sx / 2, cy + dy * sy / 2) for dx, dy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    c, s = _body_frame(yaw)
    # separating axis theorem over the four edge normals of the two rectangles
    separations = []
    for ax, ay in ((1.0, 0.0), (0.0, 1.0), (c, s), (-s, c)):
        box = [px * ax + py * ay for px, py in corners]
        footprint = [px * ax + py * ay for px, py in rectangle]
        separations.append(max(min(footprint) - max(box), min(box) - max(footprint)))
    if max(separations) < 0:
        return max(separations)
    # apart: the nearest points of two disjoint convex polygons include a vertex of one of them
    h = IRIS_BOX_HALF_SIDE
    to_box = []
    for px, py in rectangle:
        bx, by = c * (px - x) + s * (py - y), -s * (px - x) + c * (py - y)  # into the body frame
        to_box.append(math.hypot(max(abs(bx) - h, 0.0), max(abs(by) - h, 0.0)))
    return min(min(xy_distance_to_footprint(px, py, pillar) for px, py in corners), min(to_box))


def body_gap_to_pillar(position: tuple[float, float, float], yaw: float, pillar: Pillar) -> float:
    """Signed xy gap between the Iris's planform (box and rotor discs) and a pillar's footprint:
    > 0 apart, ≤ 0 touching."""
    x, y, _ = position
    box = _box_to_rectangle_gap(body_box_corners(x, y, yaw), yaw, x, y, pillar)
    rotors = min(xy_distance_to_footprint(rx, ry, pillar) for rx, ry in rotor_centres(x, y, yaw)) - IRIS_ROTOR_RADIUS
    return min(box, rotors)


def body_gap_to_walls(position: tuple[float, float, float], yaw: float, world: World) -> float:
    """Signed xy gap between the Iris's planform and the nearest wall's inner face (< 0 through it)."""
    x, y, _ = position
    box = min(xy_distance_to_boundary(px, py, world) for px, py in body_box_corners(x, y, yaw))
    rotors = min(xy_distance_to_boundary(rx, ry, world) for rx, ry in rotor_centres(x, y, yaw)) - IRIS_ROTOR_RADIUS
    return min(box, rotors)


def pillar_clearance(position: tuple[float, float, float], yaw: float, pillar: Pillar, rule: str, threshold: float) -> float:
    """How far the MAV is from a pillar as ``rule`` measures it: the rule ends the episode where this
    is below ``threshold`` (the pillar's height aside, which :func:`counted_pillars` decides)."""
    x, y, _ = position
    if rule == "face":
        return xy_distance_to_footprint(x, y, pillar)
    centre = math.hypot(x - pillar.center[0], y - pillar.center[1])  # eq. 13: d_euclid(P_k, P_obs) in xy
    return threshold + min(centre - threshold, body_gap_to_pillar(position, yaw, pillar))


def wall_clearance(position: tuple[float, float, float], yaw: float, world: World, rule: str, threshold: float) -> float:
    """How far the MAV is from the nearest wall as ``rule`` measures it (``inf`` without walls)."""
    if not world.walls:
        return math.inf
    if rule == "face":
        return xy_distance_to_boundary(position[0], position[1], world)
    return threshold + body_gap_to_walls(position, yaw, world)


def counted_pillars(world: World, height: float) -> list[tuple[int, Pillar]]:
    """(index in the world file, pillar) of the pillars Fig. 6's judgment counts at ``height``:
    those as tall as the MAV or taller; a lower one is passable."""
    return [(i, p) for i, p in enumerate(world.pillars) if p.height >= height]


def nearest_obstacle(world: World, position: tuple[float, float, float], rule: str = "face", yaw: float = 0.0,
                     threshold: float = 0.5) -> tuple[float, str]:
    """(clearance, name) of the nearest obstacle the judgment counts at ``position``'s height under
    ``rule``: the :func:`counted_pillars` (``"pillar <i>"``) and the walls (``"wall"``, infinitely
    tall: flying over them would leave the arena). ``(inf, "")`` where none counts. Under
    ``face`` the clearance is the xy distance to the obstacle's face."""
    found = [(pillar_clearance(position, yaw, p, rule, threshold), f"pillar {i}") for i, p in counted_pillars(world, position[2])]
    if world.walls:
        found.append((wall_clearance(position, yaw, world, rule, threshold), "wall"))
    return min(found, default=(math.inf, ""))


def collides(world: World, position: tuple[float, float, float], threshold: float = 0.5, rule: str = "face",
             yaw: float = 0.0) -> bool:
    """Fig. 6 under ``rule``: a pillar lower than the MAV's height is passable; a taller one (or one
    of equal height), or a wall, collides when its clearance is under ``threshold``. ``yaw``, the
    MAV's heading, matters only to ``eq13``'s body contact.

    The same answer as ``nearest_obstacle(...)[0] < threshold``, stopping at the first obstacle
    that collides: it is asked at every step."""
    if wall_clearance(position, yaw, world, rule, threshold) < threshold:
        return True
    return any(pillar_clearance(position, yaw, p, rule, threshold) < threshold for _, p in counted_pillars(world, position[2]))
