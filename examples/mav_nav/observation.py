"""The 18-value state of Sec. III-B-1 and its normalized 21-channel form (eq. 2), in numpy.

Raw state s = (r, θ, φ, v_xy, v_yaw, v_z, d₁ … d₁₂): the goal in the MAV's local spherical frame
(origin at the MAV, axes along its heading and world up; r the distance, θ ∈ [0, π] the polar
angle from up, φ ∈ (−π, π] the azimuth, positive to the left), the horizontal speed v_xy ≥ 0,
the yaw rate v_yaw and vertical speed v_z (world frame), and the pooled depths.

Normalized s̃ (21 channels): [r̃, θ̃, φ̃⁺, φ̃⁻, ṽ_xy, ṽ_yaw⁺, ṽ_yaw⁻, ṽ_z⁺, ṽ_z⁻, d̃₁ … d̃₁₂].
"""

from __future__ import annotations

import math

import numpy as np

R_MIN = 0.3
V_XY_MAX = 0.5
D_MIN = 0.5
V_YAW_MAX = 2.0
V_Z_MAX = 0.2
STATE_SIZE = 18
OBSERVATION_SIZE = 21
STATE_NAMES = ("r", "theta", "phi", "v_xy", "v_yaw", "v_z") + tuple(f"d{i}" for i in range(1, 13))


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


# eq. 2's linear channels as (state index, scale): θ/π, φ split into ±, v_xy, and v_yaw, v_z split
# into ± (a bipolar pair is [x, −x]/x_max with the negative side clipped away below).
_LINEAR_INDEX = np.array([1, 2, 2, 3, 4, 4, 5, 5])
_LINEAR_SCALE = np.array([1 / math.pi, 1 / math.pi, -1 / math.pi, 1 / V_XY_MAX,
                          1 / V_YAW_MAX, -1 / V_YAW_MAX, 1 / V_Z_MAX, -1 / V_Z_MAX])


def normalize_state(state: np.ndarray) -> np.ndarray:
    """Eq. 2 for ``[..., 6 + P]`` states (P depth patches): ``[..., 9 + P]`` float32 in [0, 1].

    Layout: [r̃, θ̃, φ̃⁺, φ̃⁻, ṽ_xy, ṽ_yaw⁺, ṽ_yaw⁻, ṽ_z⁺, ṽ_z⁻, d̃₁ … d̃_P].

    Clipped into [0, 1]: r̃ = r_min/r and d̃ = d_min/d exceed 1 when r < r_min (only at the very
    end of a successful episode, since the goal counts as reached at 0.54 m) or d < d_min (a
    camera configured with d_min below eq. 2's), and the velocity channels exceed 1 in an
    overshoot past the setpoint limits. The Box must hold, and a channel at 1 already spikes at
    every time step under the Bernoulli encoder (eq. 3), so clipping loses nothing the SNN sees.
    """
    state = np.asarray(state, dtype=np.float64)
    if state.shape[-1] < 7:
        raise ValueError(f"state must have 6 + P (P >= 1 depth patches) values in its last axis, got shape {state.shape}")
    if not np.isfinite(state).all():
        raise ValueError("state must be finite, got NaN or inf")
    with np.errstate(divide="ignore"):
        # eq. 2
        normalized = np.concatenate((R_MIN / state[..., :1], state[..., _LINEAR_INDEX] * _LINEAR_SCALE,
                                     D_MIN / state[..., 6:]), axis=-1)
    return np.clip(normalized, 0.0, 1.0).astype(np.float32)
