"""Unit tests of core/dynamics.py and core/motors.py: Eqs 1-4, 7, 9-10, RK4, motor lag."""

import dataclasses
import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.dynamics import (
    derivative,
    normalize_state,
    params_from_airframe,
    rk4_step,
    rotor_inputs,
)
from quadftc_ros.core.motors import (
    lag_mean_square,
    lag_response,
    motor_targets,
    stage_decay_factors,
)

AIRFRAME = load_airframe()
PARAMS = params_from_airframe(AIRFRAME)
LEVEL = (1.0, 0.0, 0.0, 0.0)


def _state(position=(0.0, 0.0, 10.0), velocity=(0.0, 0.0, 0.0), quat=LEVEL,
           rates=(0.0, 0.0, 0.0)):
    return (*position, *velocity, *quat, *rates)


def _generic_rk4(params, x, h, w_a, w_m, w_b):
    """Textbook vector RK4 on derivative(): the reference for the scalar hot-loop version."""
    x = np.array(x)
    k1 = np.array(derivative(params, x, w_a))
    k2 = np.array(derivative(params, x + 0.5 * h * k1, w_m))
    k3 = np.array(derivative(params, x + 0.5 * h * k2, w_m))
    k4 = np.array(derivative(params, x + h * k3, w_b))
    return normalize_state(tuple(x + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)))


def test_hover_speed_is_about_3106_rpm_and_balances_weight():
    rpm = AIRFRAME.hover_speed * 60.0 / (2.0 * math.pi)
    assert rpm == pytest.approx(3106, abs=1.0)
    w = rotor_inputs(PARAMS, [AIRFRAME.hover_speed] * 4, [1.0] * 4)
    np.testing.assert_allclose(w[:4], [AIRFRAME.weight, 0.0, 0.0, 0.0], atol=1e-12)
    xdot = derivative(PARAMS, _state(), w)
    np.testing.assert_allclose(xdot, np.zeros(13), atol=1e-12)


def test_rotor_inputs_follow_eq7_and_the_fault_scales_thrust_and_torque():
    speeds = [300.0, 310.0, 320.0, 330.0]
    eff = [1.0, 0.6, 1.0, 0.9]
    b, arm, k = PARAMS.thrust_coefficient, PARAMS.arm_length, PARAMS.torque_ratio
    t = [e * b * s * s for e, s in zip(eff, speeds, strict=True)]
    expected = (sum(t), arm * (t[1] - t[3]), arm * (t[2] - t[0]),
                k * (t[0] + t[2] - t[1] - t[3]), 300.0 - 310.0 + 320.0 - 330.0)
    np.testing.assert_allclose(rotor_inputs(PARAMS, speeds, eff), expected, rtol=1e-14)


def test_pure_yaw_torque_gives_r_dot_equal_u_psi_over_izz():
    u_psi = 0.05
    xdot = derivative(PARAMS, _state(), (AIRFRAME.weight, 0.0, 0.0, u_psi, 0.0))
    assert xdot[12] == pytest.approx(u_psi / AIRFRAME.inertia[2], rel=1e-14)
    np.testing.assert_allclose(xdot[10:12], [0.0, 0.0], atol=1e-15)
    # Integrated without drag: r(t) = u_psi t / Izz exactly (linear in t), p = q = 0.
    params = params_from_airframe(dataclasses.replace(AIRFRAME, rotational_drag=(0, 0, 0)))
    x = _state()
    w = (AIRFRAME.weight, 0.0, 0.0, u_psi, 0.0)
    for _ in range(100):
        x = rk4_step(params, x, 1e-3, w, w, w)
    assert x[12] == pytest.approx(u_psi / AIRFRAME.inertia[2] * 0.1, rel=1e-12)
    np.testing.assert_allclose(x[10:12], [0.0, 0.0], atol=1e-15)
    yaw = 2.0 * math.atan2(x[9], x[6])
    assert yaw == pytest.approx(0.5 * u_psi / AIRFRAME.inertia[2] * 0.1**2, rel=1e-9)


def test_rotational_drag_opposes_motion_in_both_directions():
    # One axis at a time (no cross-coupling): the p|p| form decelerates either sign.
    for axis in range(3):
        for sign in (1.0, -1.0):
            rates = [0.0, 0.0, 0.0]
            rates[axis] = sign * 3.0
            xdot = derivative(PARAMS, _state(rates=tuple(rates)),
                              (AIRFRAME.weight, 0.0, 0.0, 0.0, 0.0))
            expected = -sign * AIRFRAME.rotational_drag[axis] / AIRFRAME.inertia[axis] * 9.0
            assert xdot[10 + axis] == pytest.approx(expected, rel=1e-12)


def test_gyroscopic_term_signs_follow_eq2():
    omega = 50.0  # Omega1 - Omega2 + Omega3 - Omega4 [rad/s]
    xdot = derivative(PARAMS, _state(rates=(0.0, 1.0, 0.0)), (AIRFRAME.weight, 0, 0, 0, omega))
    assert xdot[10] == pytest.approx(AIRFRAME.rotor_inertia / AIRFRAME.inertia[0] * omega
                                     - 0.0, rel=1e-12)
    xdot = derivative(PARAMS, _state(rates=(1.0, 0.0, 0.0)), (AIRFRAME.weight, 0, 0, 0, omega))
    assert xdot[11] == pytest.approx(-AIRFRAME.rotor_inertia / AIRFRAME.inertia[1] * omega,
                                     rel=1e-12)


def test_translational_acceleration_matches_eq1_for_a_tilted_body():
    roll, pitch, yaw = 0.2, -0.3, 0.7
    from quadftc_ros.core.frames import quat_from_euler

    q = tuple(quat_from_euler(roll, pitch, yaw))
    v = (1.0, -2.0, 0.5)
    u_z = 20.0
    xdot = derivative(PARAMS, _state(velocity=v, quat=q), (u_z, 0.0, 0.0, 0.0, 0.0))
    m = AIRFRAME.mass
    kx, ky, kz = AIRFRAME.translational_drag
    sf, cf, st, ct, sp, cp = (math.sin(roll), math.cos(roll), math.sin(pitch),
                              math.cos(pitch), math.sin(yaw), math.cos(yaw))
    expected = [
        u_z / m * (sp * sf + cp * st * cf) - kx / m * v[0],
        u_z / m * (-cp * sf + sp * st * cf) - ky / m * v[1],
        -AIRFRAME.gravity + u_z / m * ct * cf - kz / m * v[2],
    ]
    np.testing.assert_allclose(xdot[3:6], expected, rtol=1e-13, atol=1e-13)


def test_scalar_rk4_equals_the_generic_vector_rk4():
    x = _state(velocity=(0.3, -0.2, 0.1), quat=tuple(normalize_state(
        (0, 0, 0, 0, 0, 0, 0.9, 0.1, -0.2, 0.3, 0, 0, 0))[6:10]), rates=(0.5, -0.4, 0.3))
    w_a = rotor_inputs(PARAMS, [320.0, 330.0, 300.0, 340.0], [1.0, 0.6, 1.0, 1.0])
    w_m = rotor_inputs(PARAMS, [321.0, 331.0, 301.0, 339.0], [1.0, 0.6, 1.0, 1.0])
    w_b = rotor_inputs(PARAMS, [322.0, 332.0, 302.0, 338.0], [1.0, 0.6, 1.0, 1.0])
    np.testing.assert_allclose(rk4_step(PARAMS, x, 1e-3, w_a, w_m, w_b),
                               _generic_rk4(PARAMS, x, 1e-3, w_a, w_m, w_b),
                               rtol=1e-14, atol=1e-15)


def _integrate_with_lag(h: float, duration: float) -> np.ndarray:
    """A tumbling, accelerating flight with the exact motor lag as a time-varying input."""
    x = _state(rates=(0.8, -0.6, 0.5), velocity=(1.0, 0.5, -0.5))
    start = [300.0, 320.0, 310.0, 330.0]
    target = [420.0, 250.0, 400.0, 280.0]
    eff = [1.0, 0.7, 1.0, 1.0]
    w0 = AIRFRAME.motor_bandwidth

    def inputs(t):
        speeds = [lag_response(s, c, t, w0) for s, c in zip(start, target, strict=True)]
        return rotor_inputs(PARAMS, speeds, eff)

    steps = round(duration / h)
    for i in range(steps):
        t = i * h
        x = rk4_step(PARAMS, x, h, inputs(t), inputs(t + 0.5 * h), inputs(t + h))
    return np.array(x)


def test_rk4_converges_at_fourth_order_under_step_halving():
    duration = 0.4
    reference = _integrate_with_lag(0.4 / 6400, duration)
    errors = [np.max(np.abs(_integrate_with_lag(h, duration) - reference))
              for h in (0.4 / 50, 0.4 / 100, 0.4 / 200)]
    orders = [math.log2(errors[i] / errors[i + 1]) for i in range(2)]
    # Observed order within 0.3 of 4 (the ratio of errors ~ 16 per halving).
    np.testing.assert_allclose(orders, [4.0, 4.0], atol=0.3)


def test_motor_lag_reaches_63_percent_of_a_step_at_one_over_w0():
    w0 = AIRFRAME.motor_bandwidth
    value = lag_response(0.0, 400.0, 1.0 / w0, w0)
    assert value / 400.0 == pytest.approx(1.0 - math.exp(-1.0), rel=1e-14)
    assert value / 400.0 == pytest.approx(0.632, abs=5e-4)
    with pytest.raises(ValueError):
        lag_response(0.0, 1.0, -1.0, w0)


def test_motor_targets_saturate_the_command():
    top = AIRFRAME.motor_speed_max
    assert motor_targets([-5.0, 100.0, 1e6, top], 1.0, 0.0, top) == [0.0, 100.0, top, top]
    assert motor_targets([100.0], 0.5, 0.0, top) == [50.0]


def test_stage_decay_factors_are_exponentials_at_half_substeps():
    factors = stage_decay_factors(30.0, 1e-3, 10)
    assert len(factors) == 21
    np.testing.assert_allclose(factors, np.exp(-30.0 * 0.5e-3 * np.arange(21)), rtol=1e-14)


def test_lag_mean_square_is_the_mean_of_the_squared_lag_response():
    # The EKF and the FDI take a step's mean rotor thrust from it: b * mean(Omega^2).
    initial, target = np.array([300.0, 420.0]), np.array([410.0, 250.0])
    dt, bandwidth = 0.01, 30.0
    s = np.linspace(0.0, dt, 20001)
    omega = target[:, None] + (initial - target)[:, None] * np.exp(-bandwidth * s)
    numeric = np.trapezoid(omega**2, s, axis=1) / dt
    exact = lag_mean_square(target, initial - target, dt, bandwidth)
    np.testing.assert_allclose(exact, numeric, rtol=1e-9)
    with pytest.raises(ValueError):
        lag_mean_square(target, initial - target, 0.0, bandwidth)
