"""The forward depth camera: pinhole model, pybullet render, z-buffer → metres, eq. 1 pooling.

Frames: the camera frame is the body frame moved to the mount point: x forward (optical axis),
y left, z up. Depth is *planar* (distance along the optical axis, as a Kinect or Gazebo depth
camera reports it), not the length of the ray.

pybullet's TinyRenderer samples each pixel at its corner (column j at NDC x = 2j/W − 1, row i
at NDC y = 1 − 2(i+1)/H), which would shift the image half a pixel off the optical axis. The
projection matrix built here adds that half pixel back (an off-axis term), so pixel (i, j) sees
along its *centre* ray, :func:`pixel_rays`, and a scene symmetric about the axis renders
symmetric.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from spikerl.validation import check_int

from mav_nav.sim.bullet import p


MISS_ZBUFFER = 1.0 - 1e-7


# The paper's sensor is Gazebo's Kinect (Sec. IV-A). Gazebo's ``kinect`` model (gazebo_models,
# kinect/model.sdf) renders 640 x 480 px over a 60° (1.047198 rad) horizontal field of view with
# clip planes at 0.05 and 3 m, so nothing beyond 3 m has a depth; its ROS plugin
# (gazebo_ros_pkgs, gazebo_ros_openni_kinect.cpp, FillDepthImageHelper) writes NaN into the depth
# image for every pixel outside (pointCloudCutoff, pointCloudCutoffMax), whose defaults are 0.4 m
# and 5 m. The effective pixels of eq. 1 are therefore those with a depth in (0.4 m, 3 m).
KINECT_CUTOFF: tuple[float, float] = (0.4, 3.0)


@dataclass(frozen=True)
class CameraConfig:
    """Depth camera. Defaults: Kinect-like 64 × 48 px, 45° vertical (≈ 57.8° horizontal) FOV,
    effective pixels within Gazebo's Kinect range (:data:`KINECT_CUTOFF`).

    ``cutoff`` = (near, far) is the sensor's valid depth range: a pixel outside it (or a ray that
    hits nothing) is invalid, as the Kinect plugin's NaN, and left out of eq. 1's patch mean; a
    patch with no valid pixel reads the far cutoff. ``cutoff=None`` is the old sensor, kept to
    reproduce earlier runs: every pixel is averaged, misses read ``d_max``.
    ``d_min``/``d_max`` bound the reported depths: they are clipped into [d_min, d_max] (``d_min``
    = 0.5 m matches eq. 2's d_min, so the normalized d̃ = d_min/d stays in (0, 1]); ``d_max`` is
    also the render's far plane. ``grid`` = (rows, columns) of the eq. 1 pooling; the default
    3 × 4 gives the paper's 12 patches (16 × 16 px each) with 4 bearings and 3 elevations. A grid
    that does not divide the image evenly gets patches a pixel apart in size (:func:`patch_edges`).
    """

    width: int = 64
    height: int = 48
    vertical_fov_deg: float = 45.0
    mount: tuple[float, float, float] = (0.0, 0.0, 0.14)
    d_min: float = 0.5
    d_max: float = 10.0
    near: float = 0.05
    grid: tuple[int, int] = (3, 4)
    cutoff: Optional[tuple[float, float]] = KINECT_CUTOFF

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            check_int(f"camera {name}", getattr(self, name), minimum=1)
        if not 0 < self.vertical_fov_deg < 180:
            raise ValueError(f"camera vertical_fov_deg must be in (0, 180), got {self.vertical_fov_deg}")
        if not 0 < self.near < self.d_min < self.d_max:
            raise ValueError(f"camera needs 0 < near < d_min < d_max, got near={self.near}, d_min={self.d_min}, d_max={self.d_max}")
        if isinstance(self.grid, (str, bytes)) or not isinstance(self.grid, (tuple, list)) or len(self.grid) != 2:
            raise ValueError(f"camera grid must be (rows, cols), two ints such as (3, 4), got {self.grid!r}")
        rows, cols = (check_int(f"camera grid[{i}]", n) for i, n in enumerate(self.grid))
        object.__setattr__(self, "grid", (rows, cols))  # a list from a JSON file, as the tuple it stands for
        if not (1 <= rows <= self.height and 1 <= cols <= self.width):
            raise ValueError(f"camera grid (rows, cols) needs 1 to {self.height} rows and 1 to {self.width} columns "
                             f"(a pixel per patch at least) for the image {self.height}x{self.width}, got {self.grid}")
        if self.cutoff is not None:
            low, high = self.cutoff
            if not self.near <= low < self.d_min < high <= self.d_max:
                raise ValueError(f"camera cutoff (near, far) needs near={self.near} <= near cutoff < d_min={self.d_min} "
                                 f"< far cutoff <= d_max={self.d_max}, got {self.cutoff}")
            object.__setattr__(self, "cutoff", (float(low), float(high)))

    @property
    def far_reading(self) -> float:
        """The farthest depth the sensor reports, and what a patch without a valid pixel reads."""
        return self.d_max if self.cutoff is None else self.cutoff[1]

    @property
    def aspect(self) -> float:
        """Width over height."""
        return self.width / self.height

    @property
    def horizontal_fov_deg(self) -> float:
        """Horizontal FOV for square pixels."""
        return math.degrees(2 * math.atan(self.aspect * math.tan(math.radians(self.vertical_fov_deg) / 2)))

    @property
    def patches(self) -> int:
        """Number of pooled depth features (rows × columns of the grid)."""
        return self.grid[0] * self.grid[1]


# Named sensors, as a run records them (``TaskSettings.sensor``). ``"kinect"`` is the task's: eq. 1
# over the effective pixels of Gazebo's Kinect. The far-cutoff variants serve the sensitivity study;
# ``"all-pixels"`` is the sensor every run made before the cutoff existed had. The paper gives eq. 1
# 12 patches but not their shape: ``"kinect-2x6"`` and ``"kinect-1x12"`` trade elevations for
# bearings (6 or 12 columns of the 64-pixel-wide image, 10-11 or 5-6 px each).
SENSORS: dict[str, CameraConfig] = {
    "kinect": CameraConfig(),
    "kinect-far-5": CameraConfig(cutoff=(KINECT_CUTOFF[0], 5.0)),
    "kinect-far-10": CameraConfig(cutoff=(KINECT_CUTOFF[0], 10.0)),
    "kinect-2x6": CameraConfig(grid=(2, 6)),
    "kinect-1x12": CameraConfig(grid=(1, 12)),
    "all-pixels": CameraConfig(cutoff=None),
}
DEFAULT_SENSOR = "kinect"
OLD_SENSOR = "all-pixels"


def sensor_camera(sensor: str) -> CameraConfig:
    """The :class:`CameraConfig` of a named sensor (:data:`SENSORS`), or a ValueError naming them."""
    if not isinstance(sensor, str) or sensor not in SENSORS:  # a list is not even hashable
        raise ValueError(f"sensor must be one of {sorted(SENSORS)}, got {sensor!r}")
    return SENSORS[sensor]


def projection_matrix(config: CameraConfig) -> tuple[float, ...]:
    """OpenGL projection (column-major, as pybullet takes it), far plane at ``d_max``, with the
    half-pixel shift that moves TinyRenderer's corner samples onto pixel centres."""
    m = list(p.computeProjectionMatrixFOV(config.vertical_fov_deg, config.aspect, config.near, config.d_max))
    # clip_x += (1/W)·w and clip_y += (1/H)·w (w = −z_eye): the content moves by half a pixel
    # towards the sampled corner. Entries 8 and 9 are rows 0 and 1 of column 2.
    m[8] += 1.0 / config.width
    m[9] += 1.0 / config.height
    return tuple(m)


def pixel_rays(config: CameraConfig) -> np.ndarray:
    """``[H, W, 3]`` directions (camera frame, x = 1) of the ray each pixel samples.

    Row 0 is the top of the image, column 0 its left; x forward, y left, z up. With x = 1 the
    planar depth of a point hit at ray parameter t is t itself.
    """
    tan_v = math.tan(math.radians(config.vertical_fov_deg) / 2)
    tan_h = tan_v * config.aspect
    cols = (2 * (np.arange(config.width) + 0.5) / config.width - 1) * tan_h
    rows = (1 - 2 * (np.arange(config.height) + 0.5) / config.height) * tan_v
    rays = np.empty((config.height, config.width, 3))
    rays[..., 0] = 1.0
    rays[..., 1] = -cols[None, :]
    rays[..., 2] = rows[:, None]
    return rays


def camera_pose(position: tuple[float, float, float], rotation: tuple[float, ...],
                config: CameraConfig) -> tuple[tuple[float, ...], tuple[float, ...], tuple[float, ...]]:
    """Eye, target and up vector of a camera mounted on a body (row-major body → world rotation)."""
    r, (mx, my, mz) = rotation, config.mount
    eye = (position[0] + r[0] * mx + r[1] * my + r[2] * mz,
           position[1] + r[3] * mx + r[4] * my + r[5] * mz,
           position[2] + r[6] * mx + r[7] * my + r[8] * mz)
    target = (eye[0] + r[0], eye[1] + r[3], eye[2] + r[6])  # one metre along body x
    up = (r[2], r[5], r[8])  # body z
    return eye, target, up


def zbuffer_to_metres(zbuffer: np.ndarray, config: CameraConfig) -> np.ndarray:
    """Planar depth in metres from pybullet's [0, 1] z-buffer, as the sensor reports it.

    The depth buffer is the OpenGL window depth, z_b = (1/n − 1/d)/(1/n − 1/f) for near n and
    far f, hence d = f·n / (f − (f − n)·z_b). A miss reads the cleared buffer, float32's largest
    value below 1 (d ≈ f − 0.2 mm); geometry reads below ``MISS_ZBUFFER`` unless it lies within
    0.2 mm of the far plane. With a ``cutoff``, misses and depths outside it are NaN (invalid, as
    the Kinect plugin writes them) and the rest is clipped below at d_min; without one (the old
    sensor), misses read exactly d_max and depths are clipped into [d_min, d_max].
    """
    near, far = config.near, config.d_max
    # in place, in the dtype of the z-buffer: the operations of far·n / (f − (f − n)·z_b), in order
    depth = np.multiply(zbuffer, far - near)
    np.subtract(far, depth, out=depth)
    np.divide(far * near, depth, out=depth)
    if config.cutoff is None:
        np.clip(depth, config.d_min, far, out=depth)
        depth[zbuffer > MISS_ZBUFFER] = far
        return depth
    low, high = config.cutoff
    invalid = zbuffer > MISS_ZBUFFER
    invalid |= depth <= low
    invalid |= depth >= high
    np.maximum(depth, config.d_min, out=depth)
    depth[invalid] = np.nan
    return depth


def render_depth(client: int, position: tuple[float, float, float], rotation: tuple[float, ...],
                 config: CameraConfig, projection: tuple[float, ...]) -> np.ndarray:
    """Render the ``[H, W]`` float32 metric depth image from a camera on a body at this pose."""
    eye, target, up = camera_pose(position, rotation, config)
    view = p.computeViewMatrix(eye, target, up, physicsClientId=client)
    _, _, _, zbuffer, _ = p.getCameraImage(
        config.width, config.height, view, projection, shadow=0,
        renderer=p.ER_TINY_RENDERER, flags=p.ER_NO_SEGMENTATION_MASK, physicsClientId=client)
    zbuffer = np.asarray(zbuffer, dtype=np.float32).reshape(config.height, config.width)
    return zbuffer_to_metres(zbuffer, config)


def patch_edges(pixels: int, patches: int) -> np.ndarray:
    """The first pixel of each of ``patches`` runs that split ``pixels`` pixels as evenly as whole
    pixels allow: patch k starts at round(k · pixels / patches), so sizes differ by a pixel at most,
    and an even split gives equal patches."""
    if not 1 <= patches <= pixels:
        raise ValueError(f"patches must be in [1, {pixels}] to split {pixels} pixels, got {patches}")
    return np.floor(np.arange(patches) * (pixels / patches) + 0.5).astype(np.intp)


@functools.lru_cache(maxsize=16)
def _patch_layout(height: int, width: int, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Row edges, column edges and [rows, cols] pixel counts of a grid, made once per shape: at
    ~1 000 frames a second their making would cost more than the pooling."""
    row_edges, col_edges = patch_edges(height, rows), patch_edges(width, cols)
    sizes = np.outer(np.diff(row_edges, append=height), np.diff(col_edges, append=width))
    for array in (row_edges, col_edges, sizes):
        array.flags.writeable = False  # shared by every call
    return row_edges, col_edges, sizes


def pool_depth(depth: np.ndarray, grid: tuple[int, int], empty_value: float) -> np.ndarray:
    """Eq. 1: split ``[H, W]`` depth into ``grid`` = (rows, cols) patches (:func:`patch_edges`),
    row-major, and return each patch's mean over its effective (finite) pixels; a patch with none
    reads ``empty_value`` (:attr:`CameraConfig.far_reading`). NaN marks an invalid pixel, as a
    Kinect's depth image does.

    The sums are in float64, which holds a patch's float32 depths (0.05–10 m, at most 3 072 of
    them) exactly, so any grid and any summation order give the same bits.
    """
    rows, cols = grid
    h, w = depth.shape
    if not (1 <= rows <= h and 1 <= cols <= w):
        raise ValueError(f"grid {grid} must have 1 to {h} rows and 1 to {w} columns for the depth image {depth.shape}")
    row_edges, col_edges, sizes = _patch_layout(h, w, rows, cols)

    def patch_sums(values: np.ndarray) -> np.ndarray:
        return np.add.reduceat(np.add.reduceat(values, row_edges, axis=0, dtype=np.float64), col_edges, axis=1)

    if np.isfinite(depth.sum()):  # the rendered case, all pixels valid: skip the masking
        sums, counts = patch_sums(depth), sizes
    else:
        valid = np.isfinite(depth)
        sums, counts = patch_sums(np.where(valid, depth, 0.0)), patch_sums(valid)
    # eq. 1
    means = np.where(counts > 0, sums / np.maximum(counts, 1), empty_value)
    return means.reshape(-1)
