"""Depth camera against analytic ray–box geometry, the Kinect's valid range, and the eq. 1 pooling."""

import json
import math
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from mav_nav.sim.bullet import p
from mav_nav.sim.camera import (KINECT_CUTOFF, OLD_SENSOR, SENSORS, CameraConfig, patch_edges, pixel_rays, pool_depth,
                                projection_matrix, render_depth, sensor_camera, zbuffer_to_metres)
from mav_nav.task.env import MAVNavEnv
from mav_nav.sim.simulator import MAVSimulator, build_scene
from mav_nav.sim.vehicle import rotation_matrix
from mav_nav.sim.worlds import load_world

# The renderer against ray casting: every pixel, before a sensor's cutoff leaves some out.
CONFIG = CameraConfig(cutoff=None)
KINECT = CameraConfig()
OLD_FEATURES = Path(__file__).parent / "data" / "old-sensor-features.json"
FLOOR_HALF = 20.0


def open_world(pillars, half=FLOOR_HALF, walls=False):
    """A floor (2·half square) holding ``pillars`` = [(cx, cy, sx, sy, h)], walls optional."""
    return load_world({
        "name": "scene", "arena": {"size": [2 * half, 2 * half], "height": 3.0, "walls": walls, "wall_thickness": 0.2},
        "pillars": [{"center": [cx, cy], "size": [sx, sy], "height": h} for cx, cy, sx, sy, h in pillars],
        "height_band": [0.1, 5.0], "takeoff_altitude": 1.0,
        "sampling": {"pillar_clearance": 1.0, "wall_clearance": 1.0, "goal_height": [0.5, 2.0], "min_distance": 1.0},
    })


def rays(config, du=0.0, dv=0.0):
    """Pixel-centre rays written out independently of the code under test (x = 1, y left, z up),
    optionally moved by (du, dv) pixels."""
    tan_v = math.tan(math.radians(config.vertical_fov_deg) / 2)
    tan_h = tan_v * config.width / config.height
    u = (2 * (np.arange(config.width) + 0.5 + du) / config.width - 1) * tan_h
    v = (1 - 2 * (np.arange(config.height) + 0.5 + dv) / config.height) * tan_v
    out = np.ones((config.height, config.width, 3))
    out[..., 1], out[..., 2] = -u[None, :], v[:, None]
    return out


def cast(eye, rotation, pillars, config=CONFIG, du=0.0, dv=0.0):
    """Ray casting against the floor square at z = 0 and the pillar boxes (slab method).

    Returns the planar depth (clipped as the camera clips) and the index of the surface hit
    (−1 nothing, 0 the floor, k the k-th pillar)."""
    r = np.asarray(rotation).reshape(3, 3)
    d = rays(config, du, dv) @ r.T  # world directions; camera x has length 1, so t = planar depth
    o = np.asarray(eye, dtype=float)
    t = np.full(d.shape[:2], np.inf)
    surface = np.full(d.shape[:2], -1)
    with np.errstate(divide="ignore", invalid="ignore"):
        t_floor = -o[2] / d[..., 2]
        hit = (t_floor > 0) & (np.abs(o[0] + t_floor * d[..., 0]) <= FLOOR_HALF) & (np.abs(o[1] + t_floor * d[..., 1]) <= FLOOR_HALF)
        t, surface = np.where(hit, t_floor, t), np.where(hit, 0, surface)
        for k, (cx, cy, sx, sy, h) in enumerate(pillars, start=1):
            lo, hi = np.array([cx - sx / 2, cy - sy / 2, 0.0]), np.array([cx + sx / 2, cy + sy / 2, h])
            t1, t2 = (lo - o) / d, (hi - o) / d
            near, far = np.nanmax(np.minimum(t1, t2), axis=-1), np.nanmin(np.maximum(t1, t2), axis=-1)
            box = (near <= far) & (near > 0) & (near < t)
            t, surface = np.where(box, near, t), np.where(box, k, surface)
    depth = np.clip(np.where(np.isfinite(t), t, config.d_max), config.d_min, config.d_max)
    return depth, surface


def analytic_depth(eye, rotation, pillars, config=CONFIG):
    return cast(eye, rotation, pillars, config)[0]


def edge_free(eye, rotation, pillars, config=CONFIG, margin=0.35):
    """Pixels whose ray, moved ``margin`` px either way, still hits the same surface: away from
    silhouette edges, where the rasterizer's edge rule (not modelled here) decides."""
    surfaces = [cast(eye, rotation, pillars, config, du, dv)[1]
                for du, dv in [(0, 0), (margin, 0), (-margin, 0), (0, margin), (0, -margin)]]
    return (np.stack(surfaces) == surfaces[0]).all(axis=0)


@pytest.fixture(scope="module")
def client():
    c = p.connect(p.DIRECT)
    yield c
    p.disconnect(c)


def render(client, pillars, body_position, rpy, config=CONFIG, world=None):
    p.resetSimulation(physicsClientId=client)
    build_scene(client, world or open_world(pillars))
    rotation = rotation_matrix(p.getQuaternionFromEuler(rpy))
    depth = render_depth(client, body_position, rotation, config, projection_matrix(config))
    r = np.asarray(rotation).reshape(3, 3)
    eye = np.asarray(body_position) + r @ np.asarray(config.mount)
    return depth, eye, rotation


def test_wall_at_known_distance(client):
    wall = [(3.1, 0.0, 0.2, 20.0, 3.0)]  # front face at x = 3.0
    depth, eye, _ = render(client, wall, (0.0, 0.0, 1.36), (0, 0, 0))
    assert eye == pytest.approx([0, 0, 1.5])
    assert depth.shape == (48, 64) and depth.dtype == np.float32
    assert np.abs(depth - 3.0).max() < 0.01  # planar depth: the whole image reads 3.0 m


def test_pillar_at_known_bearing(client):
    bearing, distance = math.radians(20.0), 4.0
    pillars = [(distance * math.cos(bearing), distance * math.sin(bearing), 0.6, 0.6, 3.0)]
    depth, eye, rotation = render(client, pillars, (0.0, 0.0, 1.36), (0, 0, 0))
    expected = analytic_depth(eye, rotation, pillars)
    checked = edge_free(eye, rotation, pillars)
    assert checked.mean() > 0.9
    assert np.abs(depth - expected)[checked].max() < 0.01
    # the pillar's pixels are centred on its bearing (positive = left of the optical axis)
    _, cols = np.nonzero(depth[:36] < 5.0)  # rows above the floor's 5 m line
    lateral = rays(CONFIG)[0, :, 1]  # y of each column's ray at x = 1
    pixel_angle = math.degrees(math.atan(lateral[0]) - math.atan(lateral[1]))
    assert abs(math.degrees(math.atan(lateral[cols].mean())) - 20.0) < pixel_angle


@pytest.mark.parametrize("rpy", [(0.0, 0.0, math.radians(30)), (math.radians(5), math.radians(10), math.radians(-60)),
                                 (-0.1, 0.15, 1.8)])
def test_tilted_camera_in_a_pillar_field(client, rpy):
    pillars = [(3.0, 1.0, 1.0, 1.0, 3.0), (-2.5, 2.0, 0.8, 1.4, 1.2), (1.0, -3.0, 1.2, 0.8, 2.0),
               (-3.0, -2.0, 1.0, 1.0, 0.6), (4.0, -2.0, 0.5, 3.0, 3.0), (-1.0, 4.0, 2.0, 0.5, 2.5)]
    depth, eye, rotation = render(client, pillars, (0.2, -0.3, 1.6), rpy)
    expected = analytic_depth(eye, rotation, pillars)
    checked = edge_free(eye, rotation, pillars)
    assert checked.mean() > 0.85
    assert np.abs(depth - expected)[checked].max() < 0.01
    # the comparison is not vacuous: pillars fill a good part of the checked pixels
    surface = cast(eye, rotation, pillars)[1]
    assert (surface[checked] >= 1).mean() > 0.2


@pytest.mark.parametrize("body, rpy", [((1.0, 0.5, 1.4), (0.0, 0.0, 0.6)),  # inside, towards a corner
                                       ((-2.0, 1.0, 3.3), (0.0, math.radians(30), -0.4))])  # above the walls
def test_walled_arena(client, body, rpy):
    """Walls (inner faces and tops) and pillar tops render where ray casting puts them: the
    renderer culls back faces, so a face wound the wrong way would vanish."""
    pillars = [(2.5, 2.0, 1.0, 1.0, 3.0), (-0.5, 0.0, 1.0, 1.0, 1.5)]
    half, h, t = 4.0, 3.0, 0.2
    walls = [(half + t / 2, 0.0, t, 2 * half + 2 * t, h), (-half - t / 2, 0.0, t, 2 * half + 2 * t, h),
             (0.0, half + t / 2, 2 * half, t, h), (0.0, -half - t / 2, 2 * half, t, h)]
    depth, eye, rotation = render(client, pillars, body, rpy, world=open_world(pillars, half, walls=True))
    boxes = pillars + walls
    expected, surface = cast(eye, rotation, boxes)
    checked = edge_free(eye, rotation, boxes)
    assert checked.mean() > 0.85
    assert np.abs(depth - expected)[checked].max() < 0.01
    assert (surface[checked] > len(pillars)).mean() > 0.2  # the walls are a good part of the view


def test_misses_read_d_max_and_close_things_d_min(client):
    up, _, _ = render(client, [], (0.0, 0.0, 1.36), (0, -math.radians(70), 0))  # looking at the sky
    assert np.all(up == CONFIG.d_max)
    close, _, _ = render(client, [(0.3, 0.0, 0.1, 4.0, 3.0)], (0.0, 0.0, 1.36), (0, 0, 0))  # 0.25 m away
    assert np.all(close == CONFIG.d_min)


def test_zbuffer_conversion_round_trips():
    depth = np.array([0.6, 1.0, 3.0, 9.0])
    near, far = CONFIG.near, CONFIG.d_max
    zbuffer = (1 / near - 1 / depth) / (1 / near - 1 / far)
    assert zbuffer_to_metres(zbuffer, CONFIG) == pytest.approx(depth)
    assert zbuffer_to_metres(np.array([1.0, 0.0]), CONFIG).tolist() == [CONFIG.d_max, CONFIG.d_min]


def test_pixel_rays_are_symmetric_and_span_the_fov():
    r = pixel_rays(CONFIG)
    assert r.shape == (48, 64, 3)
    assert np.allclose(r[:, ::-1, 1], -r[:, :, 1]) and np.allclose(r[::-1, :, 2], -r[:, :, 2])
    assert np.allclose(r, rays(CONFIG))
    half_h = math.degrees(math.atan(abs(r[0, 0, 1]) * 64 / 63))  # edge of the outer pixel
    assert CONFIG.horizontal_fov_deg == pytest.approx(57.8, abs=0.1)
    assert 2 * half_h == pytest.approx(CONFIG.horizontal_fov_deg, abs=1.0)


def test_pooling_is_the_mean_of_valid_pixels():
    """Eq. 1 on a hand-made image: 3 × 4 patches of 16 × 16 pixels."""
    values = np.arange(12, dtype=np.float32).reshape(3, 4) + 1
    image = np.kron(values, np.ones((16, 16), dtype=np.float32))
    assert pool_depth(image, (3, 4), 10.0).tolist() == values.reshape(-1).tolist()
    image[0:8, 0:16] = np.nan  # half of patch 0 invalid, the rest reads 1 → still 1
    image[0:8, 16:32] = 5.0  # half of patch 1 at 5, half at 2 → 3.5
    image[16:32, 48:64] = np.nan  # patch 7 has no valid pixel → empty value
    pooled = pool_depth(image, (3, 4), 10.0)
    assert pooled[0] == 1.0 and pooled[1] == 3.5 and pooled[7] == 10.0
    assert pool_depth(image, (1, 1), 10.0).shape == (1,)
    with pytest.raises(ValueError, match=r"grid \(49, 4\) must have 1 to 48 rows and 1 to 64 columns"):
        pool_depth(image, (49, 4), 10.0)


def test_a_grid_that_does_not_divide_the_image_pools_patches_a_pixel_apart():
    """2 × 6 over 64 columns: patches 11, 10, 11, 11, 10, 11 px wide, each the mean of its own pixels."""
    assert np.diff(patch_edges(64, 6), append=64).tolist() == [11, 10, 11, 11, 10, 11]
    widths = [11, 10, 11, 11, 10, 11]
    image = np.repeat(np.arange(6, dtype=np.float32)[None, :] + 1, widths, axis=1).repeat(48, axis=0)
    image[24:] += 10  # the bottom row of patches
    assert pool_depth(image, (2, 6), 99.0).tolist() == [1, 2, 3, 4, 5, 6, 11, 12, 13, 14, 15, 16]
    image[:24, 11:21] = np.nan  # patch 1 has no valid pixel
    image[:12, 21:32] = 7.0  # half of patch 2 at 7, half at 3
    pooled = pool_depth(image, (2, 6), 99.0)
    assert pooled[1] == 99.0 and pooled[2] == 5.0 and pooled[3] == 4.0


@settings(max_examples=200, deadline=None)
@given(pixels=st.integers(1, 2000), data=st.data())
def test_patch_edges_split_every_pixel_once_into_patches_at_most_a_pixel_apart(pixels, data):
    patches = data.draw(st.integers(1, pixels))
    sizes = np.diff(patch_edges(pixels, patches), append=pixels)
    assert sizes.sum() == pixels and sizes.min() >= 1 and sizes.max() - sizes.min() <= 1
    if pixels % patches == 0:
        assert (sizes == pixels // patches).all()
    with pytest.raises(ValueError, match=f"patches must be in \\[1, {pixels}\\]"):
        patch_edges(pixels, pixels + 1)


def test_camera_config_validation():
    with pytest.raises(ValueError, match=r"needs 1 to 48 rows and 1 to 64 columns .* got \(3, 65\)"):
        CameraConfig(grid=(3, 65))
    with pytest.raises(ValueError, match="0 < near < d_min < d_max"):
        CameraConfig(d_min=20.0)
    with pytest.raises(ValueError, match="camera width must be an int >= 1, got 0"):
        CameraConfig(width=0)
    with pytest.raises(TypeError, match="camera height must be an int >= 1, got float 48.0"):
        CameraConfig(height=48.0)
    assert CameraConfig(width=96, height=48, grid=(2, 6)).patches == 12


@pytest.mark.parametrize("grid, error, message", [
    ((3,), ValueError, r"camera grid must be \(rows, cols\), two ints such as \(3, 4\), got \(3,\)"),
    ((3, 4, 1), ValueError, r"camera grid must be \(rows, cols\), .*got \(3, 4, 1\)"),
    (12, ValueError, r"camera grid must be \(rows, cols\), .*got 12"),
    ("34", ValueError, r"camera grid must be \(rows, cols\), .*got '34'"),
    ((3, 4.0), TypeError, r"camera grid\[1\] must be an int >= 1, got float 4.0"),
])
def test_a_grid_that_is_not_two_ints_is_refused_by_name(grid, error, message):
    with pytest.raises(error, match=message):
        CameraConfig(grid=grid)
    assert CameraConfig(grid=[2, 6]) == CameraConfig(grid=(2, 6))  # a JSON list stands for the pair


@pytest.mark.parametrize("sensor", [["kinect"], None, 3])
def test_a_sensor_that_is_not_a_name_is_refused_naming_the_sensors(sensor):
    with pytest.raises(ValueError, match=rf"sensor must be one of \['all-pixels', 'kinect', .*\], got {re.escape(repr(sensor))}"):
        sensor_camera(sensor)


def test_vehicle_does_not_see_itself():
    """A tilted vehicle over an empty floor: the image is the floor (or sky) only."""
    sim = MAVSimulator(open_world([]), camera=CONFIG)
    try:
        for rpy in [(0, 0, 0), (0, math.radians(25), 0.5), (math.radians(25), 0, -1.0), (0, -math.radians(25), 2.0)]:
            position = (1.0, -2.0, 1.0)
            p.resetBasePositionAndOrientation(sim.body, position, p.getQuaternionFromEuler(rpy), physicsClientId=sim.client)
            depth = sim.depth()
            rotation = rotation_matrix(p.getQuaternionFromEuler(rpy))
            eye = np.asarray(position) + np.asarray(rotation).reshape(3, 3) @ np.asarray(CONFIG.mount)
            expected = analytic_depth(eye, rotation, [])
            checked = edge_free(eye, rotation, [])
            assert np.abs(depth - expected)[checked].max() < 0.01
    finally:
        sim.close()


def to_zbuffer(depth, config=KINECT):
    """The window depth a surface at planar ``depth`` writes (the inverse of the conversion)."""
    near, far = config.near, config.d_max
    return (1 / near - 1 / np.asarray(depth, dtype=np.float64)) / (1 / near - 1 / far)


def test_the_kinect_reports_only_depths_within_its_cutoff():
    """Gazebo's Kinect: nothing past its 3 m far clip, NaN nearer than the plugin's 0.4 m cutoff."""
    assert KINECT.cutoff == KINECT_CUTOFF == (0.4, 3.0) and KINECT.far_reading == 3.0
    depth = zbuffer_to_metres(np.append(to_zbuffer([0.3, 0.45, 0.6, 2.9, 3.5, 9.0]), 1.0), KINECT)  # 1.0: a miss
    assert np.isnan(depth[[0, 4, 5, 6]]).all()
    assert depth[1] == KINECT.d_min  # valid, and clipped into eq. 2's range so that d_min/d <= 1
    assert depth[2:4] == pytest.approx([0.6, 2.9])


def test_a_patch_is_the_mean_of_its_effective_pixels_and_an_empty_one_reads_the_far_cutoff():
    image = np.full((48, 64), 1.0)
    image[:8, :16] = 5.0  # patch 0: half at 1 m, half beyond the far cutoff
    image[:16, 16:32] = 20.0  # patch 1: nothing within range
    image[:4, 32:48], image[4:16, 32:48] = 0.2, 2.0  # patch 2: a quarter nearer than the near cutoff
    zbuffer = to_zbuffer(image)
    zbuffer[:16, 48:64] = 1.0  # patch 3: rays that hit nothing
    features = pool_depth(zbuffer_to_metres(zbuffer, KINECT), KINECT.grid, KINECT.far_reading)
    assert features[:4] == pytest.approx([1.0, 3.0, 2.0, 3.0])
    assert features[4:] == pytest.approx([1.0] * 8)
    # the old sensor averages misses in as 10 m and clips what is too near
    old = pool_depth(zbuffer_to_metres(zbuffer, CONFIG), CONFIG.grid, CONFIG.far_reading)
    assert old[:4] == pytest.approx([3.0, 10.0, 0.25 * 0.5 + 0.75 * 2.0, 10.0], abs=1e-4)


def test_a_pillar_beside_the_mav_reads_its_own_distance_not_the_walls(client):
    """A 1 m pillar 0.8 m to the left, its face 1 m ahead, in a 12 m arena: the left patches see the
    pillar, and the far wall behind it is out of the Kinect's range."""
    half, h, t = 6.0, 3.0, 0.2
    pillars = [(1.5, 1.3, 1.0, 1.0, 3.0)]
    walls = [(half + t / 2, 0.0, t, 2 * half + 2 * t, h), (-half - t / 2, 0.0, t, 2 * half + 2 * t, h),
             (0.0, half + t / 2, 2 * half, t, h), (0.0, -half - t / 2, 2 * half, t, h)]
    world = open_world(pillars, half, walls=True)
    kinect, _, _ = render(client, pillars, (0.0, 0.0, 1.36), (0, 0, 0), config=KINECT, world=world)
    raw, eye, rotation = render(client, pillars, (0.0, 0.0, 1.36), (0, 0, 0), config=CONFIG, world=world)
    features = pool_depth(kinect, KINECT.grid, KINECT.far_reading).reshape(3, 4)
    old = pool_depth(raw, CONFIG.grid, CONFIG.far_reading).reshape(3, 4)
    expected, surface = cast(eye, rotation, pillars + walls, CONFIG)
    on_pillar = (surface == 1)[16:32, :16]  # the middle row's left patch
    assert on_pillar.mean() > 0.3
    pillar_depth = expected[16:32, :16][on_pillar]
    assert 1.0 <= features[1, 0] <= 3.0
    assert features[1, 0] == pytest.approx(pillar_depth.mean(), abs=0.05)  # the patch reads the pillar
    assert old[1, 0] > 2 * features[1, 0]  # where averaging every pixel read the wall 6 m away into it
    assert (features[1, 1:] == KINECT.far_reading).all()  # nothing else within 3 m at this height
    # on 1 × 12 columns (5-6 px wide) the pillar is in the leftmost ones only, at its own distance
    columns = pool_depth(kinect, SENSORS["kinect-1x12"].grid, KINECT.far_reading)
    assert 1.0 <= columns[0] <= 3.0 and (columns[6:] == KINECT.far_reading).all()


def test_the_old_sensor_reproduces_the_old_features():
    """Depth features of a fixed flight, recorded by the code before the cutoff existed. Recorded on
    one CPU: another's vector kernels may round the last bits otherwise, so floats are compared to
    1e-6 (a feature that changed reads metres apart)."""
    recorded = json.loads(OLD_FEATURES.read_text())
    env = MAVNavEnv(recorded["world"], camera=sensor_camera(OLD_SENSOR))
    try:
        env.reset(options={"pair": recorded["pair"]})
        for step, row in enumerate(recorded["depth_features_hex"]):
            info = env.step(recorded["action"])[-1]
            np.testing.assert_allclose(info["state"][6:], [float.fromhex(x) for x in row], rtol=1e-6, atol=1e-9,
                                       err_msg=f"step {step}")
    finally:
        env.close()


def test_named_sensors_and_a_bad_cutoff_are_refused_by_name():
    assert SENSORS[OLD_SENSOR].cutoff is None and SENSORS["kinect"] == KINECT
    assert SENSORS["kinect-far-5"].far_reading == 5.0
    assert SENSORS["kinect-2x6"] == CameraConfig(grid=(2, 6)) and SENSORS["kinect-1x12"].patches == 12
    with pytest.raises(ValueError, match="sensor must be one of .*got 'sonar'"):
        sensor_camera("sonar")
    with pytest.raises(ValueError, match=r"camera cutoff \(near, far\) needs .* got \(0.4, 12.0\)"):
        CameraConfig(cutoff=(0.4, 12.0))
