"""Depth camera against analytic ray–box geometry, and the eq. 1 pooling."""

import math

import numpy as np
import pytest

from mav_nav.bullet import p
from mav_nav.camera import CameraConfig, pixel_rays, pool_depth, projection_matrix, render_depth, zbuffer_to_metres
from mav_nav.simulator import MAVSimulator, build_scene
from mav_nav.vehicle import rotation_matrix
from mav_nav.worlds import load_world

CONFIG = CameraConfig()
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
    with pytest.raises(ValueError, match=r"grid \(5, 4\) must divide the depth image"):
        pool_depth(image, (5, 4), 10.0)


def test_camera_config_validation():
    with pytest.raises(ValueError, match="must divide the image 48x64"):
        CameraConfig(grid=(5, 4))
    with pytest.raises(ValueError, match="0 < near < d_min < d_max"):
        CameraConfig(d_min=20.0)
    with pytest.raises(ValueError, match="camera width must be an int >= 1, got 0"):
        CameraConfig(width=0)
    with pytest.raises(TypeError, match="camera height must be an int >= 1, got float 48.0"):
        CameraConfig(height=48.0)
    assert CameraConfig(width=96, height=48, grid=(2, 6)).patches == 12


def test_vehicle_does_not_see_itself():
    """A tilted vehicle over an empty floor: the image is the floor (or sky) only."""
    sim = MAVSimulator(open_world([]))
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
