"""Position loop: Eq 40 velocity-form PID, anti-windup, Eq 41 attitude for any heading."""

import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.frames import rotation_matrix_from_euler
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.position_control import (
    PositionControlConfig,
    PositionController,
    WaypointReference,
)
from quadftc_ros.core.types import EstimatedState, Setpoint

NOMINAL = load_airframe(section='nominal')
G = NOMINAL.gravity


def _est(pos, vel=(0.0, 0.0, 0.0), yaw=0.0):
    return EstimatedState(t=0.0, position=np.asarray(pos, float),
                          velocity=np.asarray(vel, float),
                          euler=np.array([0.0, 0.0, yaw]), euler_rates=np.zeros(3),
                          body_rates=np.zeros(3))


def test_eq41_matches_the_paper_at_zero_heading():
    ctl = PositionController(None, NOMINAL)
    accel = np.array([1.0, -0.7, 0.4])
    euler, thrust, clipped = ctl.attitude_from_acceleration(accel, 0.0)
    u_z = NOMINAL.mass * math.sqrt(1.0 + 0.49 + (0.4 + G)**2)
    assert not clipped
    np.testing.assert_allclose(thrust, u_z, rtol=1e-12)
    np.testing.assert_allclose(euler[1], math.asin(NOMINAL.mass * 1.0
                                                   / (math.cos(euler[0]) * u_z)), rtol=1e-12)
    np.testing.assert_allclose(euler[0], -math.asin(NOMINAL.mass * -0.7 / u_z), rtol=1e-12)


def test_eq41_for_any_heading_points_the_thrust_along_the_demand():
    ctl = PositionController(None, NOMINAL)
    accel = np.array([1.0, 0.5, -0.3])
    for yaw in (0.3, 1.9, -2.5):
        euler, thrust, _ = ctl.attitude_from_acceleration(accel, yaw)
        axis = rotation_matrix_from_euler(*euler)[:, 2]
        np.testing.assert_allclose(thrust / NOMINAL.mass * axis, accel + [0, 0, G], atol=1e-12)


def test_tilt_limit_and_anti_windup_bound_the_accumulator():
    cfg = PositionControlConfig(tilt_max=math.radians(20.0))
    ctl = PositionController(cfg, NOMINAL)
    sp = Setpoint(t=0.0, position=np.array([50.0, 0.0, 2.0]))   # far away: saturates
    for k in range(500):
        att = ctl.update(k * 0.01, _est([0.0, 0.0, 2.0]), sp)
        assert abs(att.euler[1]) <= math.radians(20.0) + 1e-9
    # The accumulator holds what the tilt limit delivers (g tan 20 deg), not a wound-up value.
    np.testing.assert_allclose(ctl.accumulator[0], G * math.tan(math.radians(20.0)), rtol=1e-6)
    # Once the error reverses, the demand reverses on the next step (no windup delay).
    sp_back = Setpoint(t=0.0, position=np.array([-1.0, 0.0, 2.0]))
    att = ctl.update(5.0, _est([0.0, 0.0, 2.0]), sp_back)
    assert att.euler[1] < 0.0


def test_velocity_form_integrates_a_constant_error():
    cfg = PositionControlConfig(kp=np.zeros(3), kd=np.zeros(3), ki=np.array([1.0, 1.0, 1.0]),
                                delay_steps=0)
    ctl = PositionController(cfg, NOMINAL)
    sp = Setpoint(t=0.0, position=np.array([0.1, 0.0, 2.0]))
    for k in range(100):
        ctl.update(k * 0.01, _est([0.0, 0.0, 2.0]), sp)
    np.testing.assert_allclose(ctl.accumulator[0], 0.1 * 1.0 * 0.01 * 99, rtol=1e-9)


def test_disarmed_setpoint_commands_zero_thrust():
    ctl = PositionController(None, NOMINAL)
    sp = Setpoint(t=0.0, position=np.zeros(3), motors_armed=False)
    assert ctl.update(0.0, _est([0.0, 0.0, 0.0]), sp).thrust == 0.0


def test_waypoint_reference_is_smooth_and_rests_at_the_waypoints():
    ref = WaypointReference([[0, 0, 2], [2, 0, 3], [2, 2, 3]], segment_s=4.0, yaw_rate=0.1)
    for t, point in ((0.0, [0, 0, 2]), (4.0, [2, 0, 3]), (8.0, [2, 2, 3]), (20.0, [2, 2, 3])):
        sp = ref(t)
        np.testing.assert_allclose(sp.position, point, atol=1e-12)
        np.testing.assert_allclose(sp.velocity, 0.0, atol=1e-12)
        np.testing.assert_allclose(sp.acceleration, 0.0, atol=1e-12)
    mid = ref(2.0)                            # minimum jerk: peak speed 15/8 * d / T
    np.testing.assert_allclose(mid.velocity, [15.0 / 8.0 * 2.0 / 4.0, 0.0, 15.0 / 32.0])
    np.testing.assert_allclose(ref(3.0).yaw, 0.3)


def test_a_setpoint_jump_does_not_kick_the_feed_forward():
    cfg = PositionControlConfig()
    ctl = PositionController(cfg, NOMINAL)
    still = Setpoint(t=0.0, position=np.array([0.0, 0.0, 2.0]))
    ctl.update(0.0, _est([0.0, 0.0, 2.0]), still)
    jump = Setpoint(t=0.01, position=np.array([0.0, 0.0, 2.0]),
                    acceleration=np.array([3.0, 0.0, 0.0]))
    att = ctl.update(0.01, _est([0.0, 0.0, 2.0]), jump)
    assert np.all(np.abs(att.euler_rates_ff[:2]) <= cfg.tilt_rate_ff_limit + 1e-12)


def test_thrust_direction_is_the_demanded_one_while_the_heading_differs_from_psi_d():
    """The position loop sends the wanted direction itself.

    Roll/pitch are decomposed on the vehicle's heading (spinning, yaw given up), so
    R(euler) e_z with psi_d would point elsewhere.
    """
    ctl = PositionController(None, NOMINAL)
    sp = Setpoint(t=0.0, position=np.array([1.0, 0.0, 2.0]), yaw=0.0)
    out = ctl.update(0.0, _est((0.0, 0.0, 2.0), yaw=1.2), sp)
    assert math.isclose(float(np.linalg.norm(out.thrust_direction)), 1.0, abs_tol=1e-12)
    # The demand is towards +x only: the direction has no y component, whatever the heading.
    assert out.thrust_direction[0] > 0.01 and abs(out.thrust_direction[1]) < 1e-9
    naive = rotation_matrix_from_euler(*out.euler)[:, 2]
    assert abs(naive[1]) > 0.01          # what the attitude setpoint's Euler angles alone say


def test_a_nan_limit_is_rejected():
    for key in ('yaw_rate_limit', 'jerk_limit', 'tilt_rate_ff_limit'):
        with pytest.raises(ValueError, match=key):
            PositionControlConfig.from_dict({key: math.nan})


def test_the_core_defaults_are_the_shipped_gains():
    # A PositionController built without a config flies what the node flies.
    shipped = PositionControlConfig.from_dict(load_node_parameters('position_controller'))
    default = PositionControlConfig()
    for name in ('kp', 'ki', 'kd', 'accel_limit'):
        np.testing.assert_array_equal(getattr(default, name), getattr(shipped, name))
