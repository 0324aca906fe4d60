"""World files: schema, loading, validation, start/goal sampling and stored evaluation pairs.

A world is data (JSON), not code. The arena is centred on the origin: x ∈ [−size_x/2, size_x/2],
y ∈ [−size_y/2, size_y/2], z up from the floor at 0. Pillars are axis-aligned cuboids standing on
the floor. The schema is documented in ``examples/mav_nav/README.md``; :func:`parse_world` is its
executable form and rejects unknown keys, so a typo fails loudly instead of being ignored.

Shipped worlds live in ``worlds/<name>.json`` next to this file; the evaluation worlds and train-4 also
carry ``worlds/<name>.pairs.json``, 100 start/goal pairs drawn once with a fixed seed.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from spikerl.agents.checkpoint import atomic_write

WORLDS_DIR = Path(__file__).resolve().parents[1] / "worlds"
PAIRS_SUFFIX = ".pairs.json"
SCHEMA_VERSION = 1
# The Fig. 6 collision threshold (Table I, ε_obs,th). Sampling clearances below it would spawn
# the MAV already in collision, so validation refuses them.
COLLISION_DISTANCE = 0.5
MAX_SAMPLING_TRIES = 100_000
# How far above the arena's walls and pillars (arena.height) the height band may reach. The paper
# raises evaluation world #2's ceiling to 3.6 m over its 3 m arena ("Performance Analysis in
# Evaluation"), so the band may rise above arena.height; a band several times that height lies
# outside the arena (a typo, or a unit slip), and twice it is the bound.
CEILING_FACTOR = 2.0


class WorldError(ValueError):
    """A world file or dict that does not follow the schema."""


@dataclass(frozen=True)
class Pillar:
    """An axis-aligned cuboid standing on the floor: centre (x, y), footprint (sx, sy), height."""

    center: tuple[float, float]
    size: tuple[float, float]
    height: float


@dataclass(frozen=True)
class Sampling:
    """Rules for drawing start and goal points (all distances in metres, measured in xy)."""

    pillar_clearance: float
    wall_clearance: float
    goal_height: tuple[float, float]
    min_distance: float


@dataclass(frozen=True)
class World:
    """A parsed, validated world. ``source`` is the file it came from (None for a dict)."""

    name: str
    description: str
    size: tuple[float, float]
    height: float
    walls: bool
    wall_thickness: float
    pillars: tuple[Pillar, ...]
    height_band: tuple[float, float]
    takeoff_altitude: float
    sampling: Sampling
    source: Path | None = None

    @property
    def half_size(self) -> tuple[float, float]:
        """Half the arena's size in x and y: the walls' inner faces are at ±half_size."""
        return self.size[0] / 2, self.size[1] / 2

    @property
    def diagonal(self) -> float:
        """Length of the arena's floor diagonal in metres."""
        return math.hypot(*self.size)


@dataclass(frozen=True)
class Pair:
    """A start (x, y, yaw) on the floor and a goal (x, y, z) in the air."""

    start: tuple[float, float, float]
    goal: tuple[float, float, float]


# ---------------------------------------------------------------------------------------------
# geometry shared with the collision judgment


def nearest_point_of_footprint(x: float, y: float, pillar: Pillar) -> tuple[float, float]:
    """The point of a pillar's footprint rectangle nearest to (x, y) ((x, y) itself inside it)."""
    (cx, cy), (sx, sy) = pillar.center, pillar.size
    return min(max(x, cx - sx / 2), cx + sx / 2), min(max(y, cy - sy / 2), cy + sy / 2)


def xy_distance_to_footprint(x: float, y: float, pillar: Pillar) -> float:
    """Horizontal distance from (x, y) to a pillar's footprint rectangle (0 inside it)."""
    px, py = nearest_point_of_footprint(x, y, pillar)
    return math.hypot(x - px, y - py)


def xy_distance_to_boundary(x: float, y: float, world: World) -> float:
    """Distance from (x, y) to the nearest arena boundary (the walls' inner faces); < 0 outside."""
    hx, hy = world.half_size
    return min(hx - abs(x), hy - abs(y))


def nearest_points_of_walls(x: float, y: float, world: World) -> list[tuple[float, float]]:
    """The point of each of the four walls' inner faces nearest to (x, y) inside the arena."""
    hx, hy = world.half_size
    return [(hx, y), (-hx, y), (x, hy), (x, -hy)]


# ---------------------------------------------------------------------------------------------
# parsing and validation


_TOP_KEYS = {"schema", "name", "description", "arena", "pillars", "height_band", "takeoff_altitude", "sampling"}
_ARENA_KEYS = {"size", "height", "walls", "wall_thickness"}
_PILLAR_KEYS = {"center", "size", "height"}
_SAMPLING_KEYS = {"pillar_clearance", "wall_clearance", "goal_height", "min_distance"}


def _fail(world_name: str, field: str, expected: str, got: Any) -> WorldError:
    return WorldError(f"world {world_name!r}: {field} must be {expected}, got {got!r}")


def _number(name: str, field: str, value: Any, positive: bool = False, minimum: float | None = None) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
        raise _fail(name, field, "a finite number", value)
    value = float(value)
    if positive and value <= 0:
        raise _fail(name, field, "> 0", value)
    if minimum is not None and value < minimum:
        raise _fail(name, field, f">= {minimum}", value)
    return value


def _pair(name: str, field: str, value: Any, positive: bool = False) -> tuple[float, float]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != 2:
        raise _fail(name, field, "a list of two numbers", value)
    return (_number(name, f"{field}[0]", value[0], positive), _number(name, f"{field}[1]", value[1], positive))


def _check_keys(name: str, field: str, data: Any, allowed: set[str], required: set[str]) -> None:
    if not isinstance(data, Mapping):
        raise _fail(name, field, "an object (dict)", data)
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise WorldError(f"world {name!r}: {field} has unknown keys {unknown}; allowed: {sorted(allowed)}")
    missing = sorted(required - set(data))
    if missing:
        raise WorldError(f"world {name!r}: {field} is missing required keys {missing}")


def parse_world(data: Mapping[str, Any], source: Path | None = None) -> World:
    """Validate a world dict (the parsed JSON) and return a :class:`World`.

    Raises :class:`WorldError` naming the field, what was expected and what came.
    """
    if not isinstance(data, Mapping):
        raise WorldError(f"a world must be a JSON object (dict), got {type(data).__name__}")
    name = data.get("name", "<unnamed>")
    if not isinstance(name, str) or not name:
        raise WorldError(f"world name must be a non-empty string, got {name!r}")
    required = _TOP_KEYS - {"schema", "description"}
    _check_keys(name, "the world", data, _TOP_KEYS, required)
    if data.get("schema", SCHEMA_VERSION) != SCHEMA_VERSION:
        raise _fail(name, "schema", str(SCHEMA_VERSION), data["schema"])
    description = data.get("description", "")
    if not isinstance(description, str):
        raise _fail(name, "description", "a string", description)

    arena = data["arena"]
    _check_keys(name, "arena", arena, _ARENA_KEYS, {"size", "height"})
    size = _pair(name, "arena.size", arena["size"], positive=True)
    height = _number(name, "arena.height", arena["height"], positive=True)
    walls = arena.get("walls", True)
    if not isinstance(walls, bool):
        raise _fail(name, "arena.walls", "true or false", walls)
    wall_thickness = _number(name, "arena.wall_thickness", arena.get("wall_thickness", 0.2), positive=True)

    if not isinstance(data["pillars"], Sequence) or isinstance(data["pillars"], (str, bytes)):
        raise _fail(name, "pillars", "a list of pillar objects", data["pillars"])
    pillars = []
    hx, hy = size[0] / 2, size[1] / 2
    for i, raw in enumerate(data["pillars"]):
        field = f"pillars[{i}]"
        _check_keys(name, field, raw, _PILLAR_KEYS, _PILLAR_KEYS)
        pillar = Pillar(
            center=_pair(name, f"{field}.center", raw["center"]),
            size=_pair(name, f"{field}.size", raw["size"], positive=True),
            height=_number(name, f"{field}.height", raw["height"], positive=True),
        )
        (cx, cy), (sx, sy) = pillar.center, pillar.size
        if abs(cx) + sx / 2 > hx + 1e-9 or abs(cy) + sy / 2 > hy + 1e-9:
            raise _fail(name, field, f"inside the arena x∈[{-hx}, {hx}], y∈[{-hy}, {hy}]",
                        {"center": list(pillar.center), "size": list(pillar.size)})
        pillars.append(pillar)

    band = _pair(name, "height_band", data["height_band"])
    if not 0 <= band[0] < band[1]:
        raise _fail(name, "height_band", "[low, high] with 0 <= low < high", list(band))
    ceiling = CEILING_FACTOR * height
    if not (band[0] < height and band[1] <= ceiling):
        raise _fail(name, "height_band", f"inside the {height:g} m arena: low below arena.height {height:g} m and high "
                    f"at most {CEILING_FACTOR:g} × arena.height = {ceiling:g} m", list(band))
    takeoff = _number(name, "takeoff_altitude", data["takeoff_altitude"], positive=True)
    if not band[0] < takeoff < band[1]:
        raise _fail(name, "takeoff_altitude", f"strictly inside height_band {list(band)}", takeoff)

    raw_sampling = data["sampling"]
    _check_keys(name, "sampling", raw_sampling, _SAMPLING_KEYS, _SAMPLING_KEYS)
    sampling = Sampling(
        pillar_clearance=_number(name, "sampling.pillar_clearance", raw_sampling["pillar_clearance"], minimum=COLLISION_DISTANCE),
        wall_clearance=_number(name, "sampling.wall_clearance", raw_sampling["wall_clearance"], minimum=COLLISION_DISTANCE),
        goal_height=_pair(name, "sampling.goal_height", raw_sampling["goal_height"]),
        min_distance=_number(name, "sampling.min_distance", raw_sampling["min_distance"], minimum=0.0),
    )
    low, high = sampling.goal_height
    if not band[0] < low <= high < band[1]:
        raise _fail(name, "sampling.goal_height", f"[low, high] with low <= high strictly inside height_band {list(band)}", [low, high])
    if sampling.min_distance >= math.hypot(*size):
        raise _fail(name, "sampling.min_distance", f"shorter than the arena diagonal {math.hypot(*size):.2f}", sampling.min_distance)
    if min(hx, hy) <= sampling.wall_clearance:
        raise _fail(name, "sampling.wall_clearance", f"smaller than half the arena's shorter side {min(hx, hy)}", sampling.wall_clearance)

    return World(
        name=name, description=description, size=size, height=height, walls=walls,
        wall_thickness=wall_thickness, pillars=tuple(pillars), height_band=band,
        takeoff_altitude=takeoff, sampling=sampling, source=source,
    )


def world_to_dict(world: World) -> dict[str, Any]:
    """The JSON form of a world (inverse of :func:`parse_world`, ``source`` dropped)."""
    return {
        "schema": SCHEMA_VERSION,
        "name": world.name,
        "description": world.description,
        "arena": {"size": list(world.size), "height": world.height, "walls": world.walls,
                  "wall_thickness": world.wall_thickness},
        "pillars": [{"center": list(p.center), "size": list(p.size), "height": p.height} for p in world.pillars],
        "height_band": list(world.height_band),
        "takeoff_altitude": world.takeoff_altitude,
        "sampling": {"pillar_clearance": world.sampling.pillar_clearance,
                     "wall_clearance": world.sampling.wall_clearance,
                     "goal_height": list(world.sampling.goal_height),
                     "min_distance": world.sampling.min_distance},
    }


def shipped_worlds() -> list[str]:
    """Names of the worlds that ship with the example, sorted."""
    return sorted(p.name[: -len(".json")] for p in WORLDS_DIR.glob("*.json") if not p.name.endswith(PAIRS_SUFFIX))


def load_world(world: str | Path | Mapping[str, Any] | World) -> World:
    """A :class:`World` from a shipped name (``"train-4"``), a JSON file path, a dict, or a World."""
    if isinstance(world, World):
        return world
    if isinstance(world, Mapping):
        return parse_world(world)
    if isinstance(world, str) and (WORLDS_DIR / f"{world}.json").is_file() and "/" not in world:
        path = WORLDS_DIR / f"{world}.json"
    elif isinstance(world, (str, Path)) and Path(world).is_file():
        path = Path(world)
    elif isinstance(world, (str, Path)):
        raise WorldError(f"world must be a shipped name {shipped_worlds()} or a path to a JSON file; got {str(world)!r}, which is neither")
    else:
        raise TypeError(f"world must be a name, a path, a dict or a World, got {type(world).__name__}")
    try:
        data = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise WorldError(f"world file {str(path)!r} is not valid JSON: {error}") from error
    return parse_world(data, source=path.resolve())


# ---------------------------------------------------------------------------------------------
# start/goal sampling


def point_clearance_ok(world: World, x: float, y: float) -> bool:
    """Whether (x, y) keeps the sampling clearances from every pillar and the boundary."""
    s = world.sampling
    if xy_distance_to_boundary(x, y, world) < s.wall_clearance:
        return False
    return all(xy_distance_to_footprint(x, y, p) >= s.pillar_clearance for p in world.pillars)


def pair_is_valid(world: World, pair: Pair) -> bool:
    """Whether a pair follows the world's sampling rules (clearances, goal height, distance)."""
    (sx, sy, _), (gx, gy, gz) = pair.start, pair.goal
    low, high = world.sampling.goal_height
    return (point_clearance_ok(world, sx, sy) and point_clearance_ok(world, gx, gy)
            and low <= gz <= high and math.hypot(gx - sx, gy - sy) >= world.sampling.min_distance)


def sample_pair(world: World, rng: np.random.Generator) -> Pair:
    """Draw a start (x, y, yaw) and goal (x, y, z) by rejection from the world's sampling rules.

    The start keeps the clearances; its yaw is uniform in [−π, π). The goal keeps the same
    clearances, its height is uniform in ``goal_height``, and it lies at least ``min_distance``
    (in xy) from the start.
    """
    hx, hy = world.half_size
    low, high = world.sampling.goal_height
    for _ in range(MAX_SAMPLING_TRIES):
        sx, sy = rng.uniform(-hx, hx), rng.uniform(-hy, hy)
        if point_clearance_ok(world, sx, sy):
            break
    else:
        raise WorldError(f"world {world.name!r}: no start point satisfies the sampling clearances after {MAX_SAMPLING_TRIES} tries")
    yaw = rng.uniform(-math.pi, math.pi)
    for _ in range(MAX_SAMPLING_TRIES):
        gx, gy = rng.uniform(-hx, hx), rng.uniform(-hy, hy)
        if point_clearance_ok(world, gx, gy) and math.hypot(gx - sx, gy - sy) >= world.sampling.min_distance:
            break
    else:
        raise WorldError(f"world {world.name!r}: no goal point satisfies clearances and min_distance after {MAX_SAMPLING_TRIES} tries")
    gz = rng.uniform(low, high)
    return Pair(start=(float(sx), float(sy), float(yaw)), goal=(float(gx), float(gy), float(gz)))


def make_pairs(world: World, count: int, seed: int) -> list[Pair]:
    """``count`` pairs drawn in order from ``numpy.random.default_rng(seed)``, rounded to 0.1 mm."""
    rng = np.random.default_rng(seed)
    pairs = []
    for _ in range(count):
        pair = sample_pair(world, rng)
        # Rounded so the stored file and a regeneration agree exactly when compared.
        pairs.append(Pair(tuple(round(v, 4) for v in pair.start), tuple(round(v, 4) for v in pair.goal)))
    return pairs


def pairs_path(world: World) -> Path:
    """Where a world's stored evaluation pairs live: ``<world file stem>.pairs.json`` beside it."""
    if world.source is None:
        raise WorldError(f"world {world.name!r} came from a dict, so it has no stored pairs; pass pairs explicitly")
    return world.source.with_name(world.source.name[: -len(".json")] + PAIRS_SUFFIX)


def save_pairs(world: World, pairs: Sequence[Pair], seed: int, path: Path | None = None) -> Path:
    """Write pairs as JSON (``{"world", "seed", "pairs": [{"start", "goal"}]}``); returns the path.

    The file is replaced atomically (temporary file, then rename).
    """
    path = Path(path) if path is not None else pairs_path(world)
    head = json.dumps({"world": world.name, "seed": seed, "count": len(pairs)})[:-1]
    lines = [json.dumps({"start": list(p.start), "goal": list(p.goal)}) for p in pairs]
    text = head + ', "pairs": [\n ' + ",\n ".join(lines) + "\n]}\n"  # one pair per line, for diffs
    # Atomic: an interrupted regeneration must not leave a truncated file of evaluation pairs.
    return atomic_write(path, lambda f: f.write(text.encode()))


def load_pairs(world: str | Path | Mapping[str, Any] | World, path: Path | str | None = None) -> list[Pair]:
    """A world's stored evaluation pairs (from ``path``, or the file beside the world file)."""
    world = load_world(world)
    path = Path(path) if path is not None else pairs_path(world)
    if not path.is_file():
        raise WorldError(f"world {world.name!r} has no stored pairs: {str(path)!r} does not exist")
    try:
        record = json.loads(path.read_text())
    except json.JSONDecodeError as error:
        raise WorldError(f"pairs file {str(path)!r} is not valid JSON: {error}") from None
    if not isinstance(record, dict):
        raise WorldError(f"pairs file {str(path)!r} must hold a JSON object {{\"world\", \"seed\", \"pairs\"}}, "
                         f"got a {type(record).__name__}")
    if record.get("world") != world.name:
        raise WorldError(f"pairs file {str(path)!r} is for world {record.get('world')!r}, not {world.name!r}")
    pairs = record.get("pairs")
    if not isinstance(pairs, list):
        raise WorldError(f"pairs file {str(path)!r}: \"pairs\" must be a list of {{\"start\", \"goal\"}} objects, "
                         f"got {pairs!r}")
    try:
        return [pair_from(p, f"pairs[{i}]") for i, p in enumerate(pairs)]
    except ValueError as error:
        raise WorldError(f"pairs file {str(path)!r}: {error}") from None


def pair_from(value: Pair | Mapping[str, Any], name: str = "pair") -> Pair:
    """A :class:`Pair` from a Pair or a ``{"start": [x, y, yaw], "goal": [x, y, z]}`` mapping."""
    if isinstance(value, Pair):
        return value
    if not isinstance(value, Mapping) or set(value) != {"start", "goal"}:
        raise ValueError(f"{name} must be a Pair or a dict with keys 'start' and 'goal', got {value!r}")
    start, goal = np.asarray(value["start"], dtype=float), np.asarray(value["goal"], dtype=float)
    if start.shape != (3,) or goal.shape != (3,) or not (np.isfinite(start).all() and np.isfinite(goal).all()):
        raise ValueError(f"{name} must have start [x, y, yaw] and goal [x, y, z] of 3 finite numbers each, got {value!r}")
    return Pair(tuple(float(v) for v in start), tuple(float(v) for v in goal))


# ---------------------------------------------------------------------------------------------
# the stored evaluation pairs: the two evaluation worlds', and train-4's, on which the
# deterministic policy is measured in the world it finished training in (its training
# episodes fly with exploration noise, so their success rate is not the policy's)

EVAL_PAIR_COUNT = 100
EVAL_PAIR_SEEDS = {"eval-1": 20241, "eval-2": 20242, "train-4": 20244}


def write_eval_pairs(names: Sequence[str] = tuple(EVAL_PAIR_SEEDS)) -> list[Path]:
    """(Re)draw and store the evaluation pairs of shipped worlds with their fixed seeds."""
    return [save_pairs(load_world(n), make_pairs(load_world(n), EVAL_PAIR_COUNT, EVAL_PAIR_SEEDS[n]), EVAL_PAIR_SEEDS[n])
            for n in names]


if __name__ == "__main__":  # python -m mav_nav.sim.worlds  rewrites the stored worlds/*.pairs.json
    for written in write_eval_pairs():
        print(f"wrote {written}")
