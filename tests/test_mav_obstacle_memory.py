"""The actor's memory of what the camera saw: its points, its sectors, and the env's channels."""

import json
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mav_nav.sim.camera import CameraConfig, pixel_rays, sensor_camera
from mav_nav.task.pieces import RememberedObstacles, make_env, observation_channels
from mav_nav.task.observation import D_MIN, DEPTH_CHANNELS
from mav_nav.task.obstacle_memory import BORDER, CELL, FLOOR_HEIGHT, HEIGHT_MARGIN, ObstacleMemory, depth_points, nearness
from mav_nav.task.surroundings import REACH, SECTORS
from mav_nav.sim.vehicle import rotation_matrix
from mav_nav.sim.worlds import World, load_world, xy_distance_to_boundary, xy_distance_to_footprint

CAMERA = CameraConfig()
LEVEL = rotation_matrix((0.0, 0.0, 0.0, 1.0))
FACING_LEFT = rotation_matrix((0.0, 0.0, math.sin(math.pi / 4), math.cos(math.pi / 4)))  # yaw +90°
# one tall pillar ahead and to the left of a start at the origin facing +x
PASS_BY = load_world({
    "name": "pass-by", "arena": {"size": [16.0, 8.0], "height": 3.0, "walls": True},
    "pillars": [{"center": [2.0, 1.0], "size": [0.4, 0.4], "height": 3.0}],
    "height_band": [0.3, 3.1], "takeoff_altitude": 1.2,
    "sampling": {"pillar_clearance": 0.5, "wall_clearance": 0.5, "goal_height": [0.8, 2.0], "min_distance": 2.0},
})
# half a cell's diagonal: how far a remembered cell's centre may lie from the point seen in it
CELL_ERROR = CELL / math.sqrt(2) + 1e-3
# The memory's channels and clearances on fixed flights of the shipped configuration, recorded
# before the memory was vectorised: (sensor, world, stored pair) for both sensors and both
# evaluation worlds; eval-1's pair 1 ends in a collision at step 85. A change to the flight itself
# (physics, controller, camera) changes them too: then rewrite them with
# `python tests/test_mav_obstacle_memory.py`, once the plain-version test below passes.
RECORDED_FEATURES = Path(__file__).parent / "data" / "obstacle-memory-features.json"
RECORDED_FLIGHTS = [("kinect", "eval-1", 0), ("kinect", "eval-2", 1), ("all-pixels", "eval-1", 1), ("all-pixels", "eval-2", 0)]


def one_pixel_image(depth: float) -> np.ndarray:
    """A depth image that hits something at ``depth`` in its centre pixel only."""
    image = np.full((CAMERA.height, CAMERA.width), CAMERA.d_max, dtype=np.float32)
    image[CAMERA.height // 2, CAMERA.width // 2] = depth
    return image


def test_planar_depth_puts_each_hit_on_its_ray_at_that_distance_ahead_and_drops_the_misses():
    image = np.full((CAMERA.height, CAMERA.width), 2.0, dtype=np.float32)
    image[0, :] = CAMERA.d_max  # the top row sees nothing
    points = depth_points(image, (1.0, -1.0, 1.5), LEVEL, CAMERA)
    assert points.shape == ((CAMERA.height - 1) * CAMERA.width, 3)
    np.testing.assert_allclose(points[:, 0], 1.0 + 2.0)  # planar: every point 2 m along the optical axis
    half_width = 2.0 * math.tan(math.radians(CAMERA.horizontal_fov_deg) / 2)
    assert points[:, 1].min() > -1.0 - half_width and points[:, 1].max() < -1.0 + half_width
    turned = depth_points(image, (1.0, -1.0, 1.5), FACING_LEFT, CAMERA)
    np.testing.assert_allclose(turned[:, 1], -1.0 + 2.0, atol=1e-9)  # facing +y, the points are 2 m along +y
    np.testing.assert_allclose(turned[:, 2], points[:, 2])


def test_a_point_seen_ahead_is_remembered_beside_once_passed_and_forgotten_on_clear():
    memory = ObstacleMemory(PASS_BY, CAMERA)
    assert (memory.clearance((0.0, 0.0, 1.2), 0.0) == REACH).all()  # nothing seen yet
    memory.see(one_pixel_image(2.0), (0.0, 0.0, 1.2), LEVEL)
    x, y, z = depth_points(one_pixel_image(2.0), (0.0, 0.0, 1.2), LEVEL, CAMERA)[0]
    beside = memory.clearance((x, y - 1.0, 1.2), 0.0)  # 1 m to its right: the point is on the left
    assert beside[2] == pytest.approx(1.0, abs=CELL_ERROR)
    assert (np.delete(beside, 2) == REACH).all()
    behind = memory.clearance((x + 1.0, y, 1.2), 0.0)
    assert behind[4] == pytest.approx(1.0, abs=CELL_ERROR)
    memory.clear()
    assert (memory.clearance((x, y - 1.0, 1.2), 0.0) == REACH).all()


def test_a_point_seen_well_below_the_mav_does_not_count():
    memory = ObstacleMemory(PASS_BY, CAMERA)
    memory.see(one_pixel_image(2.0), (0.0, 0.0, 1.2), LEVEL)
    seen_at = depth_points(one_pixel_image(2.0), (0.0, 0.0, 1.2), LEVEL, CAMERA)[0, 2]
    assert memory.clearance((2.0, -1.0, seen_at + HEIGHT_MARGIN - 0.01), 0.0)[2] < REACH
    assert memory.clearance((2.0, -1.0, seen_at + HEIGHT_MARGIN + 0.01), 0.0)[2] == REACH
    assert memory.clearance((2.0, -1.0, seen_at - 1.0), 0.0)[2] < REACH  # a pillar seen above still counts


def test_the_floor_and_points_off_the_grid_are_not_obstacles():
    memory = ObstacleMemory(PASS_BY, CAMERA)
    memory.see(np.full((CAMERA.height, CAMERA.width), 3.0, dtype=np.float32), (0.0, 0.0, 0.1),
               rotation_matrix((0.0, math.sin(math.pi / 4), 0.0, math.cos(math.pi / 4))))  # pitched to look down
    assert np.isneginf(memory.top).all()
    memory.see(one_pixel_image(9.0), (7.5, 0.0, 1.2), LEVEL)  # 9 m ahead of a MAV near the +x wall: off the grid
    assert np.isneginf(memory.top).all()


def test_bad_memory_arguments_are_refused_by_name():
    with pytest.raises(ValueError, match="cell must be > 0"):
        ObstacleMemory(PASS_BY, CAMERA, cell=0.0)
    with pytest.raises(ValueError, match="reach must be more than one cell"):
        ObstacleMemory(PASS_BY, CAMERA, reach=0.05)


@given(clearances=st.lists(st.floats(0.0, 2 * REACH), min_size=2, max_size=20))
def test_nearness_is_eq2s_inverse_distance_and_zero_beyond_the_reach(clearances):
    values = nearness(np.sort(clearances))
    assert ((0 <= values) & (values <= 1)).all()
    assert (np.diff(values) <= 0).all()  # never nearer farther away
    for clearance, value in zip(np.sort(clearances), values):
        if clearance >= REACH:
            assert value == 0
        elif clearance <= D_MIN:
            assert value == 1
        else:
            assert value == pytest.approx(D_MIN / clearance, rel=1e-6)


@settings(max_examples=6, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_the_memory_never_puts_an_obstacle_nearer_than_a_real_one(seed):
    # eval-2 has low pillars, which the memory may count (within its height margin) but which are
    # real surfaces: every remembered cell lies within half a cell's diagonal of one
    env = make_env("eval-2", obstacle_memory=True, max_steps=60)
    env.reset(seed=seed)
    env.action_space.seed(seed)
    for _ in range(60):
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        x, y, z = info["position"]
        world = env.unwrapped.world
        nearest = min([xy_distance_to_footprint(x, y, p) for p in world.pillars] + [xy_distance_to_boundary(x, y, world)])
        assert env.memory.clearance((x, y, z), info["yaw"]).min() >= min(nearest, REACH) - CELL_ERROR
        if terminated or truncated:
            break
    env.close()


def fly_past(env) -> tuple[np.ndarray, dict]:
    """Fly straight ahead from the origin until level with the pass-by pillar; the last step's obs and info."""
    obs, info = env.reset(options={"start": [0.0, 0.0, 0.0], "goal": [6.0, 0.0, 1.2]})
    while info["position"][0] < 2.0:
        obs, _, terminated, _, info = env.step(np.array([0.5, 0.0, 0.0], dtype=np.float32))
        assert not terminated
    return obs, info


def test_the_env_remembers_a_pillar_beside_the_mav_that_the_camera_no_longer_sees():
    env = make_env(PASS_BY, history=(), obstacle_memory=True)
    assert env.observation_space.shape == (21 + SECTORS,) == (observation_channels((), None, True),)
    obs, info = fly_past(env)
    assert env.observation_space.contains(obs)
    x, y, _ = info["position"]
    beside = xy_distance_to_footprint(x, y, PASS_BY.pillars[0])
    memory = obs[-SECTORS:]
    assert memory[2] == pytest.approx(D_MIN / beside, abs=0.05)  # the left sector, D_MIN / ~0.8 m
    assert obs[DEPTH_CHANNELS.start:DEPTH_CHANNELS.start + CAMERA.patches].max() < memory[2] / 2  # out of view
    # a new episode starts with nothing remembered: the same first observation as a fresh env's
    first, _ = env.reset(options={"start": [-5.0, -2.0, 0.0], "goal": [-1.0, -2.0, 1.2]})
    fresh = make_env(PASS_BY, history=(), obstacle_memory=True)
    np.testing.assert_allclose(first[-SECTORS:], fresh.reset(options={"start": [-5.0, -2.0, 0.0], "goal": [-1.0, -2.0, 1.2]})[0][-SECTORS:])
    for e in (env, fresh):
        e.close()
    with pytest.raises(ValueError, match="obstacle_memory must be a bool"):
        make_env(PASS_BY, obstacle_memory="yes")


def test_the_memory_follows_the_history_frames_and_is_off_by_default():
    env = make_env(PASS_BY, history=(10, 20, 40), obstacle_memory=True)
    plain = make_env(PASS_BY, history=(10, 20, 40))
    assert env.observation_space.shape[0] == plain.observation_space.shape[0] + SECTORS == 4 * 21 + SECTORS
    assert isinstance(env, RememberedObstacles) and not isinstance(plain, RememberedObstacles)
    start = {"start": [0.0, 0.0, 0.0], "goal": [6.0, 0.0, 1.2]}
    np.testing.assert_array_equal(env.reset(options=start)[0][:-SECTORS], plain.reset(options=start)[0])
    for e in (env, plain):
        e.close()


def weave(step: int) -> np.ndarray:
    """A fixed action that sweeps the camera left and right and the MAV up and down, so that the
    obstacles it saw leave the view and the memory is what still tells where they are."""
    return np.array([0.4, 1.5 * math.sin(step / 5), 0.1 * math.sin(step / 17)])


def memory_flight(sensor: str, world: str, pair: int, steps: int = 100) -> list[tuple[np.ndarray, np.ndarray]]:
    """(the observation's memory channels, :meth:`ObstacleMemory.clearance`) after each step of
    a :func:`weave` flight in the shipped configuration (history 10/20/40 and the memory) from a
    stored pair, until it ends or after ``steps``."""
    env = make_env(world, history=(10, 20, 40), obstacle_memory=True, camera=sensor_camera(sensor))
    try:
        env.reset(options={"pair": pair})
        rows = []
        for step in range(steps):
            obs, _, terminated, truncated, info = env.step(weave(step))
            rows.append((obs[-SECTORS:], env.memory.clearance(info["position"], info["yaw"])))
            if terminated or truncated:
                break
        return rows
    finally:
        env.close()


def bits(values: np.ndarray, dtype: str) -> str:
    """``values`` as the hex of their little-endian bytes: exact, and shorter than float.hex."""
    return np.asarray(values, dtype=dtype).tobytes().hex()


@pytest.mark.parametrize("sensor, world, pair", RECORDED_FLIGHTS)
def test_the_memory_gives_the_recorded_features(sensor, world, pair):
    # recorded on one CPU: another's vector kernels may round the last bits otherwise, so the
    # floats are compared to 1e-6 (a cell that changed moves a channel by a whole cell's worth)
    recorded = json.loads(RECORDED_FEATURES.read_text())[f"{sensor} {world} {pair}"]
    flown = memory_flight(sensor, world, pair)
    assert len(flown) == len(recorded)
    for step, ((channels, clearance), (channels_bits, clearance_bits)) in enumerate(zip(flown, recorded)):
        for value, hexed, dtype in ((channels, channels_bits, "<f4"), (clearance, clearance_bits, "<f8")):
            np.testing.assert_allclose(value, np.frombuffer(bytes.fromhex(hexed), dtype=dtype), rtol=1e-6, atol=1e-7,
                                       err_msg=f"step {step}")


def plain_memory(world: World, camera: CameraConfig, views: list, position: tuple[float, float, float],
                 yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """The memory's grid and clearances after ``views`` = [(depth, position, rotation)], as its
    first, plainer version computed them: every hit pixel through 2D index arrays, the read-out
    over the whole grid rather than a window round the MAV, and a bearing for the near cells only."""
    hx, hy = world.half_size
    origin = np.array([-hx - BORDER, -hy - BORDER])
    top = np.full([int(math.ceil(2 * (h + BORDER) / CELL)) for h in (hx, hy)], -np.inf)
    for depth, at, rotation in views:
        hit = depth < camera.far_reading
        in_camera = pixel_rays(camera)[hit] * np.asarray(depth, dtype=np.float64)[hit][:, None] + np.asarray(camera.mount)
        points = in_camera @ np.asarray(rotation, dtype=np.float64).reshape(3, 3).T + np.asarray(at, dtype=np.float64)
        points = points[points[:, 2] > FLOOR_HEIGHT]
        cells = np.floor((points[:, :2] - origin) / CELL).astype(np.int64)
        inside = ((cells >= 0) & (cells < top.shape)).all(axis=1)
        np.maximum.at(top, (cells[inside, 0], cells[inside, 1]), points[inside, 2])
    ix, iy = np.nonzero(top >= position[2] - HEIGHT_MARGIN)
    offsets = origin + (np.stack([ix, iy], axis=1) + 0.5) * CELL - np.asarray(position[:2], dtype=np.float64)
    distance = np.hypot(offsets[:, 0], offsets[:, 1])
    near = distance < REACH
    width = 2 * math.pi / SECTORS
    bearing = np.arctan2(offsets[near, 1], offsets[near, 0]) - yaw
    sector = (((bearing + width / 2) % (2 * math.pi)) // width).astype(np.int64) % SECTORS
    clearance = np.full(SECTORS, REACH)
    np.minimum.at(clearance, sector, distance[near])
    return top, clearance


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), sensor=st.sampled_from(["kinect", "all-pixels"]), hits=st.sampled_from([0, 1, 2, 40, None]))
def test_the_memory_matches_its_plain_version_bit_for_bit_for_any_pose_and_image(seed, sensor, hits):
    # tilted poses, a few hits or all of them (None), the MAV near or off the floor plan
    camera, world, rng = sensor_camera(sensor), load_world("eval-1"), np.random.default_rng(seed)
    hx, hy = world.half_size
    views = []
    for _ in range(2):
        depth = rng.uniform(camera.d_min, camera.far_reading + 1.0, (camera.height, camera.width)).astype(np.float32)
        if hits is not None:
            depth.reshape(-1)[rng.permutation(depth.size)[hits:]] = camera.far_reading + 1.0
        depth[depth >= camera.far_reading] = camera.d_max if camera.cutoff is None else np.nan
        tilt = rng.normal(size=4) * (0.2, 0.2, 1.0, 1.0)
        at = (rng.uniform(-hx - 1.5, hx + 1.5), rng.uniform(-hy - 1.5, hy + 1.5), rng.uniform(0.1, 2.5))
        views.append((depth, at, rotation_matrix(tuple(tilt / np.linalg.norm(tilt)))))
    memory = ObstacleMemory(world, camera)
    for view in views:
        memory.see(*view)
    position, yaw = tuple(np.asarray(views[-1][1]) + rng.normal(0.0, 1.0, 3) * (1.0, 1.0, 0.3)), rng.uniform(-4.0, 4.0)
    top, clearance = plain_memory(world, camera, views, position, yaw)
    assert memory.top.tobytes() == top.tobytes()
    assert memory.clearance(position, yaw).tobytes() == clearance.tobytes()


if __name__ == "__main__":
    RECORDED_FEATURES.write_text(json.dumps({
        f"{sensor} {world} {pair}": [[bits(c, "<f4"), bits(d, "<f8")] for c, d in memory_flight(sensor, world, pair)]
        for sensor, world, pair in RECORDED_FLIGHTS}, indent=0) + "\n")
