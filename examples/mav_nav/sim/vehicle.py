"""The quadrotor: Iris-class body parameters and a cascaded PX4-style velocity controller.

The cascade follows PX4's offboard velocity mode (``mc_pos_control`` → ``mc_att_control`` →
``mc_rate_control``), one level per function:

1. velocity PID (world frame) → acceleration setpoint, limited in tilt and thrust,
2. acceleration → desired thrust direction (body z axis) and collective thrust,
3. attitude error (on SO(3), as Lee et al.'s geometric controller) → body-rate setpoint,
4. body-rate P loop scaled by the inertia, plus the gyroscopic term → body torques,
5. mixer (quad X) with PX4's priority (roll/pitch before yaw) and motor limits,
6. first-order motor lag.

Everything here is plain Python floats on purpose: the loop runs 12 times per agent step and
small numpy arrays cost about a microsecond per operation, several times the float arithmetic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

from spikerl.validation import check_int

GRAVITY = 9.81


@dataclass(frozen=True)
class VehicleParams:
    """Iris-class quadrotor (PX4 SITL's ``iris.sdf``: 1.5 kg, 0.25 m arms, motor constants).

    ``max_motor_thrust`` is the SDF's motorConstant·maxRotVelocity² = 5.84e-6·1100² ≈ 7.07 N, a
    thrust-to-weight ratio of about 1.9; ``moment_constant`` is the rotor drag torque per newton
    of thrust; the motor time constants are the SDF's spin-up/spin-down values.
    """

    mass: float = 1.5
    arm_length: float = 0.25
    inertia: tuple[float, float, float] = (0.029125, 0.029125, 0.055225)
    max_motor_thrust: float = 7.07
    moment_constant: float = 0.06
    motor_time_constant_up: float = 0.0125
    motor_time_constant_down: float = 0.025
    # Collision box for resting on the floor before take-off (the only contact the body has).
    body_half_extents: tuple[float, float, float] = (0.12, 0.12, 0.04)


@dataclass(frozen=True)
class ControllerGains:
    """Gains and limits of the cascade, named after the PX4 parameters they stand for.

    Velocity loop: PX4 defaults MPC_XY_VEL_{P,I,D}_ACC = 1.8, 0.4, 0.2 and
    MPC_Z_VEL_{P,I,D}_ACC = 4.0, 2.0, 0.0 (accelerations per m/s of error). Attitude P:
    MC_{ROLL,PITCH,YAW}_P = 6.5, 6.5, 2.8. The rate loop is a P term in 1/s multiplied by the
    inertia (PX4's PID on rates; no I term because nothing here disturbs the torques), giving a
    roll/pitch attitude response with ωn ≈ 11 rad/s, ζ ≈ 0.9. Take-off: altitude P = MPC_Z_P
    (1.0) with the climb limited to MPC_TKO_SPEED (1.5 m/s); xy held by MPC_XY_P (0.95).
    """

    vel_p_xy: float = 1.8
    vel_i_xy: float = 0.4
    vel_d_xy: float = 0.2
    vel_p_z: float = 4.0
    vel_i_z: float = 2.0
    vel_d_z: float = 0.0
    integral_limit: float = 2.0  # m/s² of acceleration the integrators may hold (anti-windup)
    max_tilt: float = math.radians(45.0)  # MPC_TILTMAX_AIR
    max_horizontal_accel: float = 5.0  # MPC_ACC_HOR_MAX
    min_thrust_fraction: float = 0.12  # MPC_THR_MIN: keeps attitude authority in descents
    att_p: tuple[float, float, float] = (6.5, 6.5, 2.8)
    max_rate: tuple[float, float, float] = (math.radians(220.0), math.radians(220.0), math.radians(200.0))
    rate_p: tuple[float, float, float] = (20.0, 20.0, 8.0)
    takeoff_alt_p: float = 1.0
    takeoff_speed: float = 1.5
    hold_xy_p: float = 0.95


class ControllerState(NamedTuple):
    """What the cascade remembers between updates."""

    integral: tuple[float, float, float]  # ∫ velocity error (world frame), as acceleration
    last_velocity: tuple[float, float, float]  # for the D term on the measurement
    yaw_setpoint: float  # integrated from the yaw-rate setpoint, as PX4 does for yawspeed
    motor_thrust: tuple[float, float, float, float]  # actual rotor thrusts after the lag (N)


class Measurement(NamedTuple):
    """Vehicle state as pybullet reports it (world frame; quaternion x, y, z, w)."""

    position: tuple[float, float, float]
    quaternion: tuple[float, float, float, float]
    velocity: tuple[float, float, float]
    angular_velocity: tuple[float, float, float]


def initial_state(yaw: float, hover_thrust: float = 0.0) -> ControllerState:
    """A controller at rest with heading ``yaw`` and every rotor at ``hover_thrust`` newtons."""
    return ControllerState((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), yaw, (hover_thrust,) * 4)


def rotation_matrix(q: tuple[float, float, float, float]) -> tuple[float, ...]:
    """Row-major 3×3 rotation (body → world) of a unit quaternion (x, y, z, w)."""
    x, y, z, w = q
    xx, yy, zz, xy, xz, yz, wx, wy, wz = x * x, y * y, z * z, x * y, x * z, y * z, w * x, w * y, w * z
    return (1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),
            2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),
            2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy))


def yaw_of(r: tuple[float, ...]) -> float:
    """Heading of the body x axis projected on the floor, from a row-major rotation."""
    return math.atan2(r[3], r[0])


def body_velocity_setpoint(v_xy: float, v_z: float, yaw: float) -> tuple[float, float, float]:
    """World-frame velocity setpoint for ``v_xy`` forward along heading ``yaw`` and ``v_z`` up.

    Re-evaluated at every controller update with the current heading, so forward speed and yaw
    rate together fly an arc (as the offboard body-frame setpoint of the paper's planner).
    """
    return (v_xy * math.cos(yaw), v_xy * math.sin(yaw), v_z)


class Command(NamedTuple):
    """What the rotors produce for the next physics step(s), and the controller's new state."""

    thrust: float  # N along body z
    torque: tuple[float, float, float]  # N·m, body frame
    state: ControllerState


# Quad X in the body frame (x forward, y left, z up): rotor i at (sx_i·a, sy_i·a), a = L/√2,
# sx = (+, −, +, −), sy = (−, +, +, −); its drag torque about +z is spin_i·k·f_i with
# spin = (+, +, −, −). Rotor thrust f at (x, y) gives roll τx = y·f and pitch τy = −x·f.


def mix(thrust: float, tx: float, ty: float, tz: float, params: VehicleParams) -> tuple[float, float, float, float]:
    """Rotor thrusts for a collective thrust and body torques, each in [0, max_motor_thrust].

    Like PX4's mixer without airmode: roll and pitch come first (the collective gives way to
    keep them, and they are scaled down only if they alone exceed the motor range), yaw gets
    the headroom that is left.
    """
    a = params.arm_length / _SQRT2
    fmax = params.max_motor_thrust
    u, v = (tx + ty) / (4 * a), (tx - ty) / (4 * a)  # roll/pitch share: f = b − u, b + u, b + v, b − v
    m = abs(u) if abs(u) > abs(v) else abs(v)
    if 2 * m > fmax:
        u, v, m = u * fmax / (2 * m), v * fmax / (2 * m), fmax / 2
    b = thrust / 4
    b = m if b < m else (fmax - m if b > fmax - m else b)
    f0, f1, f2, f3 = b - u, b + u, b + v, b - v
    q = tz / (4 * params.moment_constant)  # yaw share: +q on rotors 0, 1 and −q on 2, 3
    if q != 0.0:
        # largest k in [0, 1] with every f_i ± k·q inside [0, fmax]
        room = (fmax - (f0 if f0 > f1 else f1), (f2 if f2 < f3 else f3)) if q > 0 else \
               ((f0 if f0 < f1 else f1), fmax - (f2 if f2 > f3 else f3))
        aq = abs(q)
        k = min(1.0, room[0] / aq, room[1] / aq)
        k = 0.0 if k < 0.0 else k
        f0, f1, f2, f3 = f0 + k * q, f1 + k * q, f2 - k * q, f3 - k * q
    return (0.0 if f0 < 0.0 else (fmax if f0 > fmax else f0), 0.0 if f1 < 0.0 else (fmax if f1 > fmax else f1),
            0.0 if f2 < 0.0 else (fmax if f2 > fmax else f2), 0.0 if f3 < 0.0 else (fmax if f3 > fmax else f3))


def unmix(f: tuple[float, float, float, float], params: VehicleParams) -> tuple[float, tuple[float, float, float]]:
    """Collective thrust and body torques produced by four rotor thrusts."""
    a = params.arm_length / _SQRT2
    f0, f1, f2, f3 = f
    return (f0 + f1 + f2 + f3,
            (a * (-f0 + f1 + f2 - f3), -a * (f0 - f1 + f2 - f3), params.moment_constant * (f0 + f1 - f2 - f3)))


def motor_gains(dt: float, params: VehicleParams) -> tuple[float, float]:
    """Per-update blend factors (spin-up, spin-down) of the exact first-order motor response."""
    return (1.0 - math.exp(-dt / params.motor_time_constant_up), 1.0 - math.exp(-dt / params.motor_time_constant_down))


def motor_lag(current: tuple[float, ...], commanded: tuple[float, ...],
              gains: tuple[float, float]) -> tuple[float, float, float, float]:
    """First-order rotor response over one update; spin-up faster than spin-down (as the SDF)."""
    up, down = gains
    c0, c1, c2, c3 = current
    t0, t1, t2, t3 = commanded
    return (c0 + (t0 - c0) * (up if t0 > c0 else down), c1 + (t1 - c1) * (up if t1 > c1 else down),
            c2 + (t2 - c2) * (up if t2 > c2 else down), c3 + (t3 - c3) * (up if t3 > c3 else down))


_SQRT2 = math.sqrt(2.0)


def controller_update(
    r: tuple[float, ...],
    velocity: tuple[float, float, float],
    angular_velocity: tuple[float, float, float],
    velocity_setpoint: tuple[float, float, float],
    yaw_rate_setpoint: float,
    state: ControllerState,
    dt: float,
    params: VehicleParams,
    gains: ControllerGains,
    lag: tuple[float, float] | None = None,
) -> Command:
    """One update of the whole cascade: velocity setpoint (world) → rotor thrust and body torque.

    ``r`` is the row-major body → world rotation (:func:`rotation_matrix`), ``velocity`` and
    ``angular_velocity`` the world-frame measurements. Returns the thrust and torque that the
    rotors produce after the mixer limits and the motor lag (``lag``: :func:`motor_gains` for
    this ``dt``, computed if not given), and the new state.
    """
    g = gains
    vx, vy, vz = velocity
    # The clips are written out (low if x < low else (high if x > high else x)), not calls: the
    # cascade runs 12 times per agent step, and a call costs more than the comparison.
    # -- 1. velocity PID → acceleration setpoint (world) ---------------------------------------
    ex, ey, ez = velocity_setpoint[0] - vx, velocity_setpoint[1] - vy, velocity_setpoint[2] - vz
    lim = g.integral_limit
    integral_x, integral_y, integral_z = state.integral
    vel_i_xy = g.vel_i_xy
    ix = integral_x + vel_i_xy * ex * dt
    ix = -lim if ix < -lim else (lim if ix > lim else ix)
    iy = integral_y + vel_i_xy * ey * dt
    iy = -lim if iy < -lim else (lim if iy > lim else iy)
    iz = integral_z + g.vel_i_z * ez * dt
    iz = -lim if iz < -lim else (lim if iz > lim else iz)
    lvx, lvy, lvz = state.last_velocity
    # D on the measurement, not the error, so setpoint steps give no derivative kick (as PX4).
    vel_p_xy, vel_d_xy = g.vel_p_xy, g.vel_d_xy
    ax = vel_p_xy * ex + ix - vel_d_xy * (vx - lvx) / dt
    ay = vel_p_xy * ey + iy - vel_d_xy * (vy - lvy) / dt
    az = g.vel_p_z * ez + iz - g.vel_d_z * (vz - lvz) / dt
    a_h = math.sqrt(ax * ax + ay * ay)
    max_accel = g.max_horizontal_accel
    if a_h > max_accel:
        ax, ay = ax * max_accel / a_h, ay * max_accel / a_h
    # -- 2. acceleration → thrust direction b3 and collective thrust ---------------------------
    fz = az + GRAVITY
    fz = 0.1 * GRAVITY if fz < 0.1 * GRAVITY else fz  # never ask for a downward-pointing thrust
    f_h = math.sqrt(ax * ax + ay * ay)
    max_h = fz * math.tan(g.max_tilt)
    if f_h > max_h:  # tilt limit: keep the vertical part, shorten the horizontal one
        ax, ay = ax * max_h / f_h, ay * max_h / f_h
    norm = math.sqrt(ax * ax + ay * ay + fz * fz)
    b3x, b3y, b3z = ax / norm, ay / norm, fz / norm
    r0, r1, r2, r3, r4, r5, r6, r7, r8 = r
    # Project on the current body z axis: thrust that is not yet aligned is not wasted sideways.
    max_total = 4 * params.max_motor_thrust
    min_total = g.min_thrust_fraction * max_total
    thrust = params.mass * (ax * r2 + ay * r5 + fz * r8)
    thrust = min_total if thrust < min_total else (max_total if thrust > max_total else thrust)
    # -- 3. desired attitude R_d = [b1 b2 b3] from b3 and the yaw setpoint ---------------------
    yaw_sp = (state.yaw_setpoint + yaw_rate_setpoint * dt + math.pi) % (2 * math.pi) - math.pi
    cx, cy = math.cos(yaw_sp), math.sin(yaw_sp)
    b2x, b2y, b2z = -b3z * cy, b3z * cx, b3x * cy - b3y * cx  # b3 × (cos ψ, sin ψ, 0)
    n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    # -- 4. attitude error e_R = ½ vee(R_dᵀR − RᵀR_d) → body-rate setpoint ---------------------
    # m_ij = b_i · (column j of R); R's columns are r[0::3], r[1::3], r[2::3]
    m01 = b1x * r1 + b1y * r4 + b1z * r7
    m02 = b1x * r2 + b1y * r5 + b1z * r8
    m10 = b2x * r0 + b2y * r3 + b2z * r6
    m12 = b2x * r2 + b2y * r5 + b2z * r8
    m20 = b3x * r0 + b3y * r3 + b3z * r6
    m21 = b3x * r1 + b3y * r4 + b3z * r7
    # yaw-rate feedforward in the body frame: Rᵀ (0, 0, ψ̇_sp) = ψ̇_sp · (row 2 of R)
    (kp0, kp1, kp2), (wmax0, wmax1, wmax2) = g.att_p, g.max_rate
    wx_sp = -kp0 * 0.5 * (m21 - m12) + r6 * yaw_rate_setpoint
    wx_sp = -wmax0 if wx_sp < -wmax0 else (wmax0 if wx_sp > wmax0 else wx_sp)
    wy_sp = -kp1 * 0.5 * (m02 - m20) + r7 * yaw_rate_setpoint
    wy_sp = -wmax1 if wy_sp < -wmax1 else (wmax1 if wy_sp > wmax1 else wy_sp)
    wz_sp = -kp2 * 0.5 * (m10 - m01) + r8 * yaw_rate_setpoint
    wz_sp = -wmax2 if wz_sp < -wmax2 else (wmax2 if wz_sp > wmax2 else wz_sp)
    # -- 5. rate loop → body torque τ = J K (ω_sp − ω) + ω × Jω ---------------------------------
    owx, owy, owz = angular_velocity
    wx = r0 * owx + r3 * owy + r6 * owz  # body rates ω_b = Rᵀ ω_world
    wy = r1 * owx + r4 * owy + r7 * owz
    wz = r2 * owx + r5 * owy + r8 * owz
    jx, jy, jz = params.inertia
    kr0, kr1, kr2 = g.rate_p
    tx = jx * kr0 * (wx_sp - wx) + (jz - jy) * wy * wz
    ty = jy * kr1 * (wy_sp - wy) + (jx - jz) * wz * wx
    tz = jz * kr2 * (wz_sp - wz) + (jy - jx) * wx * wy
    # -- 6. mixer and motors ---------------------------------------------------------------------
    motors = motor_lag(state.motor_thrust, mix(thrust, tx, ty, tz, params), lag or motor_gains(dt, params))
    total, torque = unmix(motors, params)
    return Command(total, torque, ControllerState((ix, iy, iz), (vx, vy, vz), yaw_sp, motors))


@dataclass(frozen=True)
class Rates:
    """Simulation rates: physics integration, controller updates, and agent control (Hz).

    Defaults: physics at 240 Hz (pybullet's default step), the cascade at 120 Hz holding its
    torques over 2 physics sub-steps (pybullet's ``numSubSteps``), agent actions at 10 Hz (the
    paper's planner): 12 controller updates per agent step. Why 120 and not 240 Hz: the
    cascade's Python costs ~15 µs per update, and halving the updates takes ~0.15 ms off every
    agent step (``benchmarks/env_speed.py``) while the closed loop is unchanged: its fastest
    mode (attitude, ωn ≈ 11 rad/s) is 70× slower than 120 Hz, and the step responses at 120 and
    240 Hz differ by under 2 % of the step, at its steepest (``tests/test_mav_vehicle.py``). ``controller_hz``
    must divide ``physics_hz``; pass ``Rates(controller_hz=240)`` for one update per step.
    """

    physics_hz: int = 240
    controller_hz: int = 120
    control_hz: int = 10

    def __post_init__(self) -> None:
        for name in ("physics_hz", "controller_hz", "control_hz"):
            check_int(name, getattr(self, name), minimum=1)
        if self.physics_hz % self.controller_hz:
            raise ValueError(f"controller_hz must divide physics_hz={self.physics_hz}, got {self.controller_hz}")
        if self.controller_hz % self.control_hz:
            raise ValueError(f"control_hz must divide controller_hz={self.controller_hz}, got {self.control_hz}")

    @property
    def substeps(self) -> int:
        """Physics steps per controller update."""
        return self.physics_hz // self.controller_hz

    @property
    def updates_per_action(self) -> int:
        """Controller updates per agent step."""
        return self.controller_hz // self.control_hz
