"""The quadrotor: take-off, velocity tracking (the README's tolerances), mixer limits."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mav_nav.sim.simulator import MAVSimulator
from mav_nav.studies.step_response import STEPS, empty_world, settling_time, step_response
from mav_nav.sim.vehicle import GRAVITY, Rates, VehicleParams, mix, rotation_matrix, unmix, yaw_of

PARAMS = VehicleParams()


@pytest.fixture(scope="module")
def sim():
    s = MAVSimulator(empty_world())
    yield s
    s.close()


def test_take_off_reaches_its_altitude(sim):
    sim.spawn(2.0, -1.0, 0.7)
    on_ground = sim.measure()
    assert on_ground.position[2] == pytest.approx(PARAMS.body_half_extents[2])
    seconds = sim.take_off(1.5)
    m = sim.measure()
    assert 1.0 < seconds < 10.0
    assert m.position[2] == pytest.approx(1.5, abs=0.03)
    assert m.position[:2] == pytest.approx((2.0, -1.0), abs=0.02)  # straight up
    assert math.sqrt(sum(v * v for v in m.velocity)) < 0.03
    assert yaw_of(rotation_matrix(m.quaternion)) == pytest.approx(0.7, abs=0.01)


def test_hover_holds(sim):
    sim.spawn(0.0, 0.0, 0.0)
    sim.take_off(1.5)
    for _ in range(20):  # 2 s with zero setpoints (v_xy at 0 here: a hover)
        sim.advance(0.0, 0.0, 0.0)
    m = sim.measure()
    assert m.position == pytest.approx((0.0, 0.0, 1.5), abs=0.04)
    thrust = sum(sim.state.motor_thrust)
    assert thrust == pytest.approx(PARAMS.mass * GRAVITY, rel=0.01)


@pytest.mark.parametrize("axis", list(STEPS))
def test_velocity_tracking_after_the_documented_settling_time(axis):
    setpoint, tolerance, settle = STEPS[axis]
    times, values = step_response(axis, setpoint, duration=settle + 2.0)
    after = values[times >= settle]
    assert np.abs(after - setpoint).max() <= tolerance, (axis, after)
    assert settling_time(times, values, setpoint, tolerance) <= settle
    # and it is a lag, not an instant jump: the first control period is well short of the setpoint
    assert abs(values[1]) < 0.8 * abs(setpoint)


def test_negative_climb_and_turn_direction():
    times, values = step_response("v_z", -0.18, duration=2.0)
    assert np.abs(values[times >= 1.0] + 0.18).max() < 0.02
    times, values = step_response("v_yaw", -1.0, duration=2.0)
    assert np.abs(values[times >= 1.0] + 1.0).max() < 0.1


def test_forward_means_along_the_heading(sim):
    sim.spawn(0.0, 0.0, 2.0)
    sim.take_off(1.5)
    for _ in range(40):
        sim.advance(0.4, 0.0, 0.0)
    m = sim.measure()
    heading = math.atan2(m.velocity[1], m.velocity[0])
    assert abs(math.remainder(heading - 2.0, 2 * math.pi)) < 0.05
    assert math.hypot(*m.velocity[:2]) == pytest.approx(0.4, abs=0.05)


def test_controller_rates_agree():
    """The default 120 Hz controller tracks like one updated at every 240 Hz physics step."""
    for axis, (setpoint, _, _) in STEPS.items():
        _, v1 = step_response(axis, setpoint, duration=3.0)
        _, v2 = step_response(axis, setpoint, duration=3.0, rates=Rates(controller_hz=240))
        assert np.abs(v1 - v2).max() < 0.02 * setpoint, axis  # 2 % of the step, at its steepest


def test_rates_validation():
    with pytest.raises(ValueError, match="controller_hz must divide physics_hz=240"):
        Rates(controller_hz=100)
    with pytest.raises(ValueError, match="control_hz must divide controller_hz=120"):
        Rates(control_hz=7)
    with pytest.raises(ValueError, match="controller_hz must be an int >= 1, got 0"):
        Rates(controller_hz=0)  # named before the divisibility check would divide by zero
    with pytest.raises(TypeError, match="physics_hz must be an int >= 1, got float 240.0"):
        Rates(physics_hz=240.0)
    assert Rates().substeps == 2 and Rates().updates_per_action == 12


@settings(max_examples=200, deadline=None)
@given(thrust=st.floats(0, 40), tx=st.floats(-2, 2), ty=st.floats(-2, 2), tz=st.floats(-2, 2))
def test_mixer_limits_and_priorities(thrust, tx, ty, tz):
    f = mix(thrust, tx, ty, tz, PARAMS)
    assert all(0.0 <= fi <= PARAMS.max_motor_thrust + 1e-12 for fi in f)
    total, (ax, ay, az) = unmix(f, PARAMS)
    a = PARAMS.arm_length / math.sqrt(2)
    roll_pitch_fit = (abs(tx + ty) + abs(tx - ty)) / (4 * a) * 2 <= PARAMS.max_motor_thrust
    if roll_pitch_fit:  # roll and pitch come first: always delivered when the motors can
        assert (ax, ay) == pytest.approx((tx, ty), abs=1e-9)
    if roll_pitch_fit and abs(az) < abs(tz) - 1e-9:  # yaw was cut: never reversed
        assert az * tz >= -1e-12


def test_mixer_is_exact_inside_the_limits():
    f = mix(PARAMS.mass * GRAVITY, 0.05, -0.03, 0.02, PARAMS)
    total, torque = unmix(f, PARAMS)
    assert total == pytest.approx(PARAMS.mass * GRAVITY) and torque == pytest.approx((0.05, -0.03, 0.02))
