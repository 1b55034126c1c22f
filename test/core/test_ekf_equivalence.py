"""The lean EKF arithmetic (core/ekf.py) equals the forms it replaced, to the bit.

The update equations are filterpy's (ExtendedKalmanFilter / KalmanFilter ``update``), and
the prediction is the vector form of Eq 43 written with core/frames.py; the estimator
writes both out without the per-call overhead, and these tests hold it to exact equality.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from filterpy.kalman import ExtendedKalmanFilter, KalmanFilter

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.ekf import EkfConfig, Estimator, _wrap_residual, ekf_update
from quadftc_ros.core.frames import (
    body_rates_from_euler_rates,
    euler_from_quat,
    euler_rates_from_body_rates,
    quat_from_euler,
    quat_multiply,
    quat_normalize,
)

NOMINAL = load_airframe(section='nominal')
PITCH_LIMIT = math.radians(85.0)


def _problem(rng: np.random.Generator, n: int, m: int):
    a = rng.standard_normal((n, n))
    P = a @ a.T + 0.1 * np.eye(n)
    return (rng.standard_normal((n, 1)), P, rng.standard_normal((m, 1)),
            rng.standard_normal((m, n)), np.diag(rng.uniform(0.01, 0.1, m)))


def test_update_equals_filterpy_extended_kalman_filter_bit_for_bit():
    rng = np.random.default_rng(3)
    for _ in range(50):
        x, P, z, H, R = _problem(rng, 12, 8)
        hx = rng.standard_normal((8, 1))
        reference = ExtendedKalmanFilter(dim_x=12, dim_z=8)
        reference.x, reference.P = x.copy(), P.copy()
        reference.update(z, HJacobian=lambda _x, H=H: H, Hx=lambda _x, hx=hx: hx, R=R,
                         residual=lambda a, b: _wrap_residual(a, b, [0, 2]))
        x_new, P_new = ekf_update(x, P, _wrap_residual(z, hx, [0, 2]), H, R, np.eye(12),
                                  scipy.linalg.inv)
        assert np.array_equal(x_new, reference.x)
        assert np.array_equal(P_new, reference.P)


def test_update_equals_filterpy_kalman_filter_bit_for_bit():
    rng = np.random.default_rng(4)
    for _ in range(50):
        x, P, z, H, R = _problem(rng, 6, 4)
        reference = KalmanFilter(dim_x=6, dim_z=4)
        reference.x, reference.P, reference.H, reference.R = x.copy(), P.copy(), H, R
        reference.update(z)
        x_new, P_new = ekf_update(x, P, z - np.dot(H, x), H, R, np.eye(6), np.linalg.inv)
        assert np.array_equal(x_new, reference.x)
        assert np.array_equal(P_new, reference.P)


def _vector_form_prediction(estimator: Estimator, x: np.ndarray, dt: float,
                            wrench: np.ndarray) -> np.ndarray:
    """Eq 43 in the vector form of core/frames.py (the estimator's before issue 16)."""
    euler = x[[0, 2, 4]]
    omega = body_rates_from_euler_rates(euler[0], euler[1], x[[1, 3, 5]])
    inertia = np.array(NOMINAL.inertia, dtype=float)
    omega_dot = (wrench[1:] - np.cross(omega, inertia * omega)) / inertia + x[[8, 9, 10]]
    omega_next = omega + dt * omega_dot
    turn = 0.5 * dt * (omega + omega_next)
    angle = float(np.linalg.norm(turn))
    half = 0.5 * angle
    axis_part = turn * (math.sin(half) / angle if angle > 1e-12 else 0.5)
    delta = np.array([math.cos(half), *axis_part])
    attitude = quat_multiply(quat_from_euler(*(float(a) for a in euler)), delta)
    euler_next = np.array(euler_from_quat(quat_normalize(attitude)))
    euler_next[1] = float(np.clip(euler_next[1], -PITCH_LIMIT, PITCH_LIMIT))
    rates_next = euler_rates_from_body_rates(euler_next[0], euler_next[1], omega_next)
    m, g = NOMINAL.mass, NOMINAL.gravity
    az = -g + wrench[0] / m * math.cos(euler[0]) * math.cos(euler[1]) + x[11]
    x_next = x.copy()
    x_next[[0, 2, 4]] = euler_next
    x_next[[1, 3, 5]] = rates_next
    x_next[6] = x[6] + dt * x[7] + 0.5 * dt * dt * az
    x_next[7] = x[7] + dt * az
    return x_next


def test_scalar_prediction_equals_the_vector_form_bit_for_bit():
    rng = np.random.default_rng(5)
    estimator = Estimator(EkfConfig(), NOMINAL)
    for index in range(500):
        # Hover-like to tumbling states, including the zero-rotation branch.
        spread = (0.0, 0.01, 0.3, 1.5, 20.0)[index % 5]
        x = np.concatenate([rng.uniform(-1.2, 1.2, 6) * (1.0 if spread else 0.0),
                            rng.standard_normal(6)])
        x[[1, 3, 5]] *= spread
        wrench = np.array([NOMINAL.weight, *(0.1 * rng.standard_normal(3))])
        dt = 0.01 * (1.0 + 0.5 * rng.random())
        expected = _vector_form_prediction(estimator, x, dt, wrench)
        estimator._att.x = x.reshape(-1, 1).copy()
        estimator._predict_attitude(dt, wrench)
        assert np.array_equal(estimator._att.x[:, 0], expected), index
