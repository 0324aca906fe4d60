"""The 18-value state of Sec. III-B-1 and its normalized 21-channel form (eq. 2), in numpy.

Raw state s = (r, θ, φ, v_xy, v_yaw, v_z, d₁ … d₁₂): the goal in the MAV's local spherical frame
(origin at the MAV, axes along its heading and world up; r the distance, θ ∈ [0, π] the polar
angle from up, φ ∈ (−π, π] the azimuth, positive to the left), the horizontal speed v_xy ≥ 0,
the yaw rate v_yaw and vertical speed v_z (world frame), and the pooled depths.

Normalized s̃ (21 channels): [r̃, θ̃, φ̃⁺, φ̃⁻, ṽ_xy, ṽ_yaw⁺, ṽ_yaw⁻, ṽ_z⁺, ṽ_z⁻, d̃₁ … d̃₁₂].
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np

R_MIN = 0.3
V_XY_MAX = 0.5
D_MIN = 0.5
V_YAW_MAX = 2.0
V_Z_MAX = 0.2
STATE_SIZE = 18
OBSERVATION_SIZE = 21

# Where each quantity sits in s̃, for whoever writes it (normalize_state) or reads it
# (denormalize, policies): an index for one channel, a slice for a (positive, negative) pair.
R_CHANNEL = 0
THETA_CHANNEL = 1
PHI_CHANNELS = slice(2, 4)
V_XY_CHANNEL = 4
V_YAW_CHANNELS = slice(5, 7)
V_Z_CHANNELS = slice(7, 9)
DEPTH_CHANNELS = slice(9, None)


def observation_size(patches: int) -> int:
    """Channels of s̃ for ``patches`` pooled depth values: 9 goal and velocity channels + P."""
    return DEPTH_CHANNELS.start + patches


def goal_spherical(position: tuple[float, float, float], yaw: float,
                   goal: tuple[float, float, float]) -> tuple[float, float, float]:
    """(r, θ, φ) of the goal seen from ``position`` with heading ``yaw``."""
    dx, dy, dz = goal[0] - position[0], goal[1] - position[1], goal[2] - position[2]
    c, s = math.cos(yaw), math.sin(yaw)
    forward, left = c * dx + s * dy, -s * dx + c * dy
    r = math.sqrt(dx * dx + dy * dy + dz * dz)
    theta = math.acos(min(max(dz / r, -1.0), 1.0)) if r > 0 else 0.0
    return r, theta, math.atan2(left, forward)


def raw_state(position: tuple[float, float, float], yaw: float, velocity: tuple[float, float, float],
              yaw_rate: float, goal: tuple[float, float, float], depth_features: np.ndarray) -> np.ndarray:
    """The state s as float64: 6 values and the P depth features (18 with the default 12)."""
    r, theta, phi = goal_spherical(position, yaw, goal)
    head = (r, theta, phi, math.hypot(velocity[0], velocity[1]), yaw_rate, velocity[2])
    return np.concatenate((np.asarray(head, dtype=np.float64), np.asarray(depth_features, dtype=np.float64)))


@functools.lru_cache(maxsize=None)
def _eq2_layout(patches: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 2 channel by channel for P = ``patches``: the column of s each channel of s̃ reads, its
    sign (−1: the negative half of a bipolar pair), whether it is half of a bipolar pair
    (max(±x, 0)), its scale, and whether the scale is a minimum divided by the value (r̃ = r_min/r,
    d̃ = d_min/d) rather than a maximum dividing it."""
    source = [0, 1, 2, 2, 3, 4, 4, 5, 5] + list(range(6, 6 + patches))
    sign = [1.0, 1.0, 1.0, -1.0, 1.0, 1.0, -1.0, 1.0, -1.0] + [1.0] * patches
    bipolar = [False, False, True, True, False, True, True, True, True] + [False] * patches
    scale = [R_MIN, math.pi, math.pi, math.pi, V_XY_MAX, V_YAW_MAX, V_YAW_MAX, V_Z_MAX, V_Z_MAX] + [D_MIN] * patches
    inverse = [True] + [False] * 8 + [True] * patches
    return np.array(source), np.array(sign), np.array(bipolar), np.array(scale), np.array(inverse)


def normalize_state(state: np.ndarray) -> np.ndarray:
    """Eq. 2 for ``[..., 6 + P]`` states (P depth patches): ``[..., 9 + P]`` float32 in [0, 1].

    Layout: [r̃, θ̃, φ̃⁺, φ̃⁻, ṽ_xy, ṽ_yaw⁺, ṽ_yaw⁻, ṽ_z⁺, ṽ_z⁻, d̃₁ … d̃_P] (the ``*_CHANNEL(S)``
    constants of this module): r̃ = r_min/r, θ̃ = θ/π, φ̃± = max(±φ, 0)/π, ṽ_xy = v_xy/v_xy-max,
    ṽ_yaw± = max(±v_yaw, 0)/v_yaw-max, ṽ_z± = max(±v_z, 0)/v_z-max, d̃ = d_min/d.

    Clipped into [0, 1]: r̃ = r_min/r and d̃ = d_min/d exceed 1 when r < r_min (only at the very
    end of a successful episode, since the goal counts as reached at 0.54 m) or d < d_min (a
    camera configured with d_min below eq. 2's), and the velocity channels exceed 1 in an
    overshoot past the setpoint limits. The Box must hold, and a channel at 1 already spikes at
    every time step under the Bernoulli encoder (eq. 3), so clipping loses nothing the SNN sees.

    This is numpy, not :func:`spikerl.coding.bipolar`, and every channel in the same few array
    passes (:func:`_eq2_layout`): it runs on every env step, where each numpy call costs about
    a microsecond whatever its size.
    """
    state = np.asarray(state, dtype=np.float64)
    if state.shape[-1] < 7:
        raise ValueError(f"state must have 6 + P (P >= 1 depth patches) values in its last axis, got shape {state.shape}")
    if not np.isfinite(state).all():
        raise ValueError("state must be finite, got NaN or inf")
    source, sign, bipolar, scale, inverse = _eq2_layout(state.shape[-1] - 6)
    values = state[..., source] * sign  # a sign flip is exact: -1·x is −x
    np.maximum(values, 0.0, out=values, where=bipolar)
    normalized = np.empty_like(values)
    # eq. 2
    np.divide(values, scale, out=normalized, where=~inverse)
    with np.errstate(divide="ignore"):  # r = 0 or d = 0 gives inf, clipped to 1 below
        np.divide(scale, values, out=normalized, where=inverse)
    return np.clip(normalized, 0.0, 1.0, out=normalized).astype(np.float32)


@dataclass(frozen=True)
class State:
    """The state s recovered from s̃ by :func:`denormalize`; each field has the batch shape.

    ``r`` and ``depth`` saturate at r_min and d_min (where eq. 2's clipping lost the rest), and
    the velocities at their eq. 2 maxima.
    """

    r: np.ndarray  # goal distance (m)
    theta: np.ndarray  # goal polar angle from up (rad), in [0, π]
    phi: np.ndarray  # goal azimuth (rad), positive to the left
    v_xy: np.ndarray  # horizontal speed (m/s)
    v_yaw: np.ndarray  # yaw rate (rad/s)
    v_z: np.ndarray  # vertical speed (m/s)
    depth: np.ndarray  # [..., P] pooled depths (m)


def denormalize(obs: np.ndarray) -> State:
    """Invert eq. 2 on ``[..., 9 + P]`` observations (as far as the clipping allows)."""
    obs = np.asarray(obs, dtype=np.float64)
    if obs.ndim < 1 or obs.shape[-1] < observation_size(1):
        raise ValueError(f"obs must have 9 + P (P >= 1 depth patches) channels in its last axis, got shape {obs.shape}")
    if not np.isfinite(obs).all():
        raise ValueError("obs must be finite, got NaN or inf")
    # r̃ and d̃ are never 0 for a finite r or a depth within the camera's range; the floor only
    # keeps a hand-made observation from dividing by zero.
    tiny = 1e-6

    def unsplit(pair: np.ndarray, scale: float) -> np.ndarray:
        return scale * (pair[..., 0] - pair[..., 1])

    return State(
        r=R_MIN / np.maximum(obs[..., R_CHANNEL], tiny),
        theta=math.pi * obs[..., THETA_CHANNEL],
        phi=unsplit(obs[..., PHI_CHANNELS], math.pi),
        v_xy=V_XY_MAX * obs[..., V_XY_CHANNEL],
        v_yaw=unsplit(obs[..., V_YAW_CHANNELS], V_YAW_MAX),
        v_z=unsplit(obs[..., V_Z_CHANNELS], V_Z_MAX),
        depth=D_MIN / np.maximum(obs[..., DEPTH_CHANNELS], tiny),
    )
