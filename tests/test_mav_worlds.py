"""World files: the shipped worlds, schema validation errors, sampling rules, stored pairs."""

import copy
import json
import math
import re

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mav_nav.sim.worlds import (
    COLLISION_DISTANCE,
    EVAL_PAIR_COUNT,
    EVAL_PAIR_SEEDS,
    Pair,
    WorldError,
    load_pairs,
    load_world,
    make_pairs,
    pair_is_valid,
    pairs_path,
    parse_world,
    sample_pair,
    save_pairs,
    shipped_worlds,
    world_to_dict,
    xy_distance_to_footprint,
)


def test_shipped_worlds_match_the_paper():
    assert shipped_worlds() == ["eval-1", "eval-2", "eval-3", "train-1", "train-2", "train-3", "train-4"]
    for name, count in [("train-1", 0), ("train-2", 4), ("train-3", 6), ("train-4", 8)]:
        world = load_world(name)
        assert (world.size, world.height, world.walls, len(world.pillars)) == ((12.0, 12.0), 3.0, True, count)
        assert world.height_band == (0.3, 3.1)
    eval_1, train_4 = load_world("eval-1"), load_world("train-4")
    assert eval_1.height_band == (0.3, 3.1)
    # same layout as train-4, some pillars lowered below the ceiling
    assert [(p.center, p.size) for p in eval_1.pillars] == [(p.center, p.size) for p in train_4.pillars]
    lowered = [p for p in eval_1.pillars if p.height < eval_1.height_band[1] - 0.5]
    assert 1 <= len(lowered) < len(eval_1.pillars)
    eval_2 = load_world("eval-2")
    assert (eval_2.size, eval_2.height, len(eval_2.pillars), eval_2.height_band) == ((20.0, 20.0), 3.0, 21, (0.3, 3.6))


def test_curriculum_grows_harder():
    """More pillars cover more of the floor, train-1 → train-4."""
    covered = [sum(p.size[0] * p.size[1] for p in load_world(f"train-{i}").pillars) for i in range(1, 5)]
    assert covered == sorted(covered) and covered[0] == 0 and covered[-1] > covered[1]


def test_load_by_name_path_and_dict_agree(tmp_path):
    world = load_world("train-3")
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(world_to_dict(world)))
    from_path, from_dict = load_world(path), load_world(world_to_dict(world))
    for other in (from_path, from_dict, load_world(str(path))):
        assert world_to_dict(other) == world_to_dict(world)
    assert from_path.source == path.resolve() and from_dict.source is None


def _valid():
    return world_to_dict(load_world("train-2"))


@pytest.mark.parametrize("edit, message", [
    (lambda d: d.update(colour="red"), r"unknown keys \['colour'\]"),
    (lambda d: d.pop("height_band"), r"missing required keys \['height_band'\]"),
    (lambda d: d["arena"].update(size=[12, -1]), r"arena.size\[1\] must be > 0, got -1"),
    (lambda d: d["arena"].update(size=[12]), r"arena.size must be a list of two numbers"),
    (lambda d: d["pillars"][0].update(size=[1.0, 0.0]), r"pillars\[0\].size\[1\] must be > 0"),
    (lambda d: d["pillars"][1].update(center=[5.9, 0.0]), r"pillars\[1\] must be inside the arena"),
    (lambda d: d["pillars"][0].update(heigth=2.0), r"pillars\[0\] has unknown keys \['heigth'\]"),
    (lambda d: d["pillars"][0].update(height="tall"), r"pillars\[0\].height must be a finite number, got 'tall'"),
    (lambda d: d.update(height_band=[2.0, 1.0]), r"height_band must be \[low, high\] with 0 <= low < high"),
    (lambda d: d.update(takeoff_altitude=3.5), r"takeoff_altitude must be strictly inside height_band"),
    (lambda d: d["sampling"].update(goal_height=[0.1, 2.0]), r"sampling.goal_height must be"),
    (lambda d: d["sampling"].update(pillar_clearance=0.3), r"sampling.pillar_clearance must be >= 0.5"),
    (lambda d: d["sampling"].update(min_distance=20.0), r"min_distance must be shorter than the arena diagonal"),
    (lambda d: d.update(schema=2), r"schema must be 1, got 2"),
    (lambda d: d["arena"].update(walls="yes"), r"arena.walls must be true or false"),
])
def test_validation_names_the_field(edit, message):
    data = _valid()
    edit(data)
    with pytest.raises(WorldError, match=message):
        parse_world(data)


@pytest.mark.parametrize("band", [[0.3, 10.0], [0.3, 6.01], [3.0, 5.0], [4.0, 5.0]])
def test_a_height_band_outside_the_arena_is_refused(band):
    data = _valid()  # a 3 m arena
    data.update(height_band=band)
    with pytest.raises(WorldError, match=rf"world 'train-2': height_band must be inside the 3 m arena: low below "
                                         rf"arena.height 3 m and high at most 2 × arena.height = 6 m, got \[{band[0]}, {band[1]}\]"):
        parse_world(data)
    # the paper raises evaluation world #2's ceiling above its 3 m pillars; up to twice the arena's height is inside
    for ceiling in (3.6, 6.0):
        assert parse_world({**data, "height_band": [0.3, ceiling]}).height_band == (0.3, ceiling)


@pytest.mark.parametrize("content, message", [
    ("{not json", " is not valid JSON"),
    (json.dumps([{"start": [0, 0, 0], "goal": [1, 1, 1]}]), r" must hold a JSON object \{\"world\", \"seed\", \"pairs\"\}, got a list"),
    (json.dumps({"world": "eval-1", "seed": 0, "pairs": 5}), r": \"pairs\" must be a list of \{\"start\", \"goal\"\} objects, got 5"),
    (json.dumps({"world": "eval-1", "seed": 0}), r": \"pairs\" must be a list of .* got None"),
    (json.dumps({"world": "eval-1", "seed": 0, "pairs": [{"start": [0, 0], "goal": [1, 1, 1]}]}),
     r": pairs\[0\] must have start \[x, y, yaw\] and goal \[x, y, z\]"),
])
def test_a_broken_pairs_file_is_refused_naming_the_file(tmp_path, content, message):
    path = tmp_path / "broken.pairs.json"
    path.write_text(content)
    with pytest.raises(WorldError, match=re.escape(f"pairs file '{path}'") + message):
        load_pairs("eval-1", path)


def test_bad_names_and_files(tmp_path):
    with pytest.raises(WorldError, match=r"shipped name \['eval-1', .*\] or a path"):
        load_world("train-9")
    broken = tmp_path / "broken.json"
    broken.write_text("{not json")
    with pytest.raises(WorldError, match="is not valid JSON"):
        load_world(broken)
    with pytest.raises(TypeError, match="world must be a name, a path, a dict or a World"):
        load_world(42)
    with pytest.raises(WorldError, match="came from a dict, so it has no stored pairs"):
        load_pairs(_valid())


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), name=st.sampled_from(["train-1", "train-4", "eval-1", "eval-2"]))
def test_sampled_pairs_follow_the_rules(seed, name):
    world = load_world(name)
    pair = sample_pair(world, np.random.default_rng(seed))
    assert pair_is_valid(world, pair)
    (sx, sy, yaw), (gx, gy, _gz) = pair.start, pair.goal
    assert -math.pi <= yaw < math.pi
    assert math.hypot(gx - sx, gy - sy) >= world.sampling.min_distance
    for p in world.pillars:
        assert xy_distance_to_footprint(sx, sy, p) >= world.sampling.pillar_clearance > COLLISION_DISTANCE


def test_sampling_is_seeded():
    world = load_world("train-4")
    assert make_pairs(world, 5, seed=3) == make_pairs(world, 5, seed=3) != make_pairs(world, 5, seed=4)


def test_pair_validity_detects_violations():
    world = load_world("train-2")
    pillar = world.pillars[0]
    inside = Pair((pillar.center[0], pillar.center[1], 0.0), (4.0, -4.0, 1.0))
    assert not pair_is_valid(world, inside)
    assert not pair_is_valid(world, Pair((-4.0, 0.0, 0.0), (-4.0, 1.0, 1.0)))  # too close together
    assert not pair_is_valid(world, Pair((-4.0, 0.0, 0.0), (4.0, 0.0, 2.9)))  # goal too high
    assert pair_is_valid(world, Pair((-4.0, 0.0, 0.0), (4.0, 0.0, 1.0)))


@pytest.mark.parametrize("name", sorted(EVAL_PAIR_SEEDS))
def test_stored_pairs_are_valid_and_reproducible(name):
    world = load_world(name)
    pairs = load_pairs(name)
    assert len(pairs) == EVAL_PAIR_COUNT == len(set(pairs))
    assert all(pair_is_valid(world, p) for p in pairs)
    assert make_pairs(world, EVAL_PAIR_COUNT, EVAL_PAIR_SEEDS[name]) == pairs


@pytest.mark.parametrize("name", sorted(EVAL_PAIR_SEEDS))
def test_regenerating_the_pairs_file_gives_the_same_bytes(name, tmp_path):
    world = load_world(name)
    path = tmp_path / f"{name}.pairs.json"
    path.write_text("stale")  # replaced, not appended to
    written = save_pairs(world, make_pairs(world, EVAL_PAIR_COUNT, EVAL_PAIR_SEEDS[name]), EVAL_PAIR_SEEDS[name], path)
    assert written == path and path.read_bytes() == pairs_path(world).read_bytes()
    assert [p.name for p in tmp_path.iterdir()] == [path.name]  # no temporary file left behind


def _reachable(world, pair, clearance, cell=0.1):
    """Is the goal reachable from the start in the plane, keeping ``clearance`` from every pillar
    and the walls? (A flood fill over a grid; ignores flying over low pillars, so conservative.)"""
    hx, hy = world.half_size
    xs, ys = np.arange(-hx, hx + 1e-9, cell), np.arange(-hy, hy + 1e-9, cell)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    free = np.minimum(hx - np.abs(gx), hy - np.abs(gy)) >= clearance
    for p in world.pillars:
        dx = np.maximum(np.abs(gx - p.center[0]) - p.size[0] / 2, 0)
        dy = np.maximum(np.abs(gy - p.center[1]) - p.size[1] / 2, 0)
        free &= np.hypot(dx, dy) >= clearance
    reached = np.zeros_like(free)
    i0, j0 = int(round((pair.start[0] + hx) / cell)), int(round((pair.start[1] + hy) / cell))
    i1, j1 = int(round((pair.goal[0] + hx) / cell)), int(round((pair.goal[1] + hy) / cell))
    reached[i0, j0] = free[i0, j0]
    for _ in range(10 * len(xs)):
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= free
        if (grown == reached).all():
            break
        reached = grown
    return bool(reached[i1, j1])


@pytest.mark.parametrize("name", sorted(EVAL_PAIR_SEEDS))
def test_every_stored_pair_is_solvable_in_the_plane(name):
    """A path exists keeping 0.6 m (the 0.5 m collision distance plus a margin) from every
    pillar and wall, without even using the lowered pillars."""
    world = load_world(name)
    assert all(_reachable(world, p, 0.6) for p in load_pairs(name))


def test_pairs_file_must_match_its_world(tmp_path):
    path = tmp_path / "pairs.json"
    path.write_text((load_world("eval-1").source.with_name("eval-1.pairs.json")).read_text())
    with pytest.raises(WorldError, match="is for world 'eval-1', not 'eval-2'"):
        load_pairs("eval-2", path)


def test_world_dict_is_not_mutated():
    data = _valid()
    snapshot = copy.deepcopy(data)
    parse_world(data)
    assert data == snapshot
