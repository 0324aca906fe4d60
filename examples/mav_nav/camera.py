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

import math
from dataclasses import dataclass

import numpy as np
from spikerl.validation import check_int

from mav_nav.bullet import p


MISS_ZBUFFER = 1.0 - 1e-7


@dataclass(frozen=True)
class CameraConfig:
    """Depth camera. Defaults: Kinect-like 64 × 48 px, 45° vertical (≈ 57.8° horizontal) FOV.

    ``d_min``/``d_max`` are the sensor's range: depths are clipped into it and misses read
    ``d_max`` (``d_min`` = 0.5 m matches eq. 2's d_min, so the normalized d̃ = d_min/d stays in
    (0, 1]). ``grid`` = (rows, columns) of the eq. 1 pooling; the default 3 × 4 gives the
    paper's 12 patches (16 × 16 px each) with 4 bearings and 3 elevations.
    """

    width: int = 64
    height: int = 48
    vertical_fov_deg: float = 45.0
    mount: tuple[float, float, float] = (0.0, 0.0, 0.14)
    d_min: float = 0.5
    d_max: float = 10.0
    near: float = 0.05
    grid: tuple[int, int] = (3, 4)

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            check_int(f"camera {name}", getattr(self, name), minimum=1)
        if not 0 < self.vertical_fov_deg < 180:
            raise ValueError(f"camera vertical_fov_deg must be in (0, 180), got {self.vertical_fov_deg}")
        if not 0 < self.near < self.d_min < self.d_max:
            raise ValueError(f"camera needs 0 < near < d_min < d_max, got near={self.near}, d_min={self.d_min}, d_max={self.d_max}")
        rows, cols = self.grid
        if rows < 1 or cols < 1 or self.height % rows or self.width % cols:
            raise ValueError(f"camera grid (rows, cols) must divide the image {self.height}x{self.width} into equal patches, got {self.grid}")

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
    """Planar depth in metres from pybullet's [0, 1] z-buffer, clipped to [d_min, d_max].

    The depth buffer is the OpenGL window depth, z_b = (1/n − 1/d)/(1/n − 1/f) for near n and
    far f, hence d = f·n / (f − (f − n)·z_b). A miss reads the cleared buffer, float32's largest
    value below 1 (d ≈ f − 0.2 mm), and is set to exactly d_max; geometry reads below
    ``MISS_ZBUFFER`` unless it lies within 0.2 mm of the far plane.
    """
    near, far = config.near, config.d_max
    depth = far * near / (far - (far - near) * zbuffer)
    return np.where(zbuffer > MISS_ZBUFFER, far, np.clip(depth, config.d_min, far))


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


def pool_depth(depth: np.ndarray, grid: tuple[int, int], empty_value: float) -> np.ndarray:
    """Eq. 1: split ``[H, W]`` depth into ``grid`` = (rows, cols) patches, row-major, and return each
    patch's mean over its valid (finite) pixels; a patch with none reads ``empty_value``.

    The rendered images are always valid (misses read d_max); NaN marks invalid pixels of
    images from elsewhere, e.g. a real sensor or a noise model.
    """
    rows, cols = grid
    h, w = depth.shape
    if h % rows or w % cols:
        raise ValueError(f"grid {grid} must divide the depth image {depth.shape} into equal patches")
    blocks = depth.reshape(rows, h // rows, cols, w // cols)
    if np.isfinite(depth.sum()):  # the rendered case, all pixels valid: skip the masking
        sums, counts = blocks.sum(axis=(1, 3), dtype=np.float64), (h // rows) * (w // cols)
    else:
        valid = np.isfinite(blocks)
        sums, counts = np.where(valid, blocks, 0.0).sum(axis=(1, 3), dtype=np.float64), valid.sum(axis=(1, 3))
    # eq. 1
    means = np.where(counts > 0, sums / np.maximum(counts, 1), empty_value)
    return means.reshape(-1)
