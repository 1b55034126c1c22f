"""EKF core (core/ekf.py): accuracy, consistency and robustness on simulator-core flights.

Truth comes from the simulator core (core/simulator.py, truth airframe with drag, gyroscopic
terms and motor lag). A small PD flight law on the TRUE state (test-local, so the estimator
is judged on its own) flies either a hover or a manoeuvre: moving setpoints on a circle with
a constant heading rate plus setpoint steps, as the paper's scenarios.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.stats import chi2

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.frames import euler_from_quat, wrap_angle
from quadftc_ros.core.rotors import thrusts_from_wrench
from quadftc_ros.core.sensors import SensorNoiseConfig
from quadftc_ros.core.simulator import SimConfig, Simulator
from quadftc_ros.core.types import EstimatedState, SensorSample

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')
NOISE = SensorNoiseConfig()
CONFIG = EkfConfig(gyro_std=NOISE.gyro_std, attitude_std=NOISE.attitude_std,
                   yaw_std=NOISE.attitude_std, altimeter_std=NOISE.altitude_std,
                   position_std=NOISE.position_std, velocity_std=NOISE.velocity_std,
                   vertical_velocity_std=NOISE.velocity_std)


def _setpoint(t: float, manoeuvre: bool) -> tuple[np.ndarray, float]:
    """Position [m, map] and yaw [rad] to fly at time t [s]."""
    if not manoeuvre:
        return np.array([0.0, 0.0, 2.0]), 0.0
    # Circle of 1.5 m radius at 1 rad/s (1.5 m/s^2, about 9 deg of tilt), 1 m altitude
    # steps every 10 s, heading rate 0.3 rad/s.
    w = 1.0
    z = 2.0 + (1.0 if int(t // 10.0) % 2 else 0.0)
    return np.array([1.5 * math.sin(w * t), 1.5 * (1 - math.cos(w * t)), z]), 0.3 * t


def _flight_command(sim: Simulator, t: float, manoeuvre: bool) -> np.ndarray:
    """Test-local cascaded PD on the true state -> motor speed commands [rad/s]."""
    state = sim.state
    roll, pitch, yaw = euler_from_quat(state.quaternion)
    target, yaw_sp = _setpoint(t, manoeuvre)
    accel = 1.2 * (target - state.position) - 1.8 * state.velocity
    accel[2] += TRUTH.gravity
    thrust = TRUTH.mass * float(np.linalg.norm(accel))
    ax, ay = accel[0] / accel[2], accel[1] / accel[2]
    cy, sy = math.cos(yaw_sp), math.sin(yaw_sp)
    pitch_sp = math.atan(cy * ax + sy * ay)
    roll_sp = math.atan((sy * ax - cy * ay) * math.cos(pitch_sp))
    roll_sp, pitch_sp = (float(np.clip(a, -0.4, 0.4)) for a in (roll_sp, pitch_sp))
    error = np.array([roll_sp - roll, pitch_sp - pitch, wrap_angle(yaw_sp - yaw)])
    rate_sp = np.array([6.0, 6.0, 3.0]) * error + np.array([0.0, 0.0, 0.3 if manoeuvre else 0])
    torque = np.array(TRUTH.inertia) * 25.0 * (rate_sp - state.angular_velocity)
    thrusts = np.clip(thrusts_from_wrench(NOMINAL, [thrust, *torque]), 0.0, None)
    return np.sqrt(thrusts / NOMINAL.thrust_coefficient)


def fly(duration: float, manoeuvre: bool, seed: int, *, estimator: Estimator | None = None,
        initial: EstimatedState | None = None, fault: tuple[float, int, float] | None = None):
    """Fly the simulator core and the estimator side by side.

    Returns:
        dict of arrays: t, truth euler/rates/position/velocity, estimates, NEES of the
        attitude/altitude filter on (phi, theta, psi, p, q, r, z, z_dot), gyro samples.

    """
    sim = Simulator(SimConfig(initial_position=(0.0, 0.0, 2.0), seed=seed), TRUTH)
    ekf = estimator or Estimator(CONFIG, NOMINAL)
    ekf.reset(initial)
    out = {key: [] for key in ('t', 'euler', 'rates', 'pos', 'vel', 'est_euler', 'est_rates',
                               'est_pos', 'est_vel', 'nees', 'gyro')}
    steps = int(round(duration / sim.output_period))
    for _ in range(steps + 1):
        sample = sim.sensors()
        est = ekf.update(sample, sample.rotor_speeds)
        truth = sim.state
        euler = np.array(euler_from_quat(truth.quaternion))
        out['t'].append(sample.t)
        out['euler'].append(euler)
        out['rates'].append(truth.angular_velocity)
        out['pos'].append(truth.position)
        out['vel'].append(truth.velocity)
        out['est_euler'].append(est.euler)
        out['est_rates'].append(est.body_rates)
        out['est_pos'].append(est.position)
        out['est_vel'].append(est.velocity)
        out['gyro'].append(sample.gyro)
        out['nees'].append(_nees(ekf, euler, truth.angular_velocity, truth.position[2],
                                 truth.velocity[2]))
        if fault is not None and abs(sample.t - fault[0]) < 1e-9:
            loss = [0.0] * 4
            loss[fault[1]] = fault[2]
            sim.set_motor_loss(loss)
        sim.step(_flight_command(sim, sample.t, manoeuvre))
    return {key: np.array(value) for key, value in out.items()}


def _nees(ekf: Estimator, euler, rates, z, vz) -> float:
    """Normalised estimation error squared of (phi, theta, psi, euler rates, z, z_dot)."""
    x = ekf.attitude_state
    P = ekf.attitude_covariance
    from quadftc_ros.core.frames import euler_rates_from_body_rates
    truth = np.array([euler[0], euler_rates_from_body_rates(euler[0], euler[1], rates)[0],
                      euler[1], euler_rates_from_body_rates(euler[0], euler[1], rates)[1],
                      euler[2], euler_rates_from_body_rates(euler[0], euler[1], rates)[2],
                      z, vz])
    error = x[:8] - truth
    error[4] = wrap_angle(float(error[4]))
    return float(error @ np.linalg.solve(P[:8, :8], error))


def _rms(a: np.ndarray) -> float:
    return float(np.sqrt(np.mean(np.square(a))))


@pytest.fixture(scope='module', params=['hover', 'manoeuvre'])
def flight(request):
    """One 60 s noisy flight per case (shared by the accuracy tests)."""
    return request.param, fly(60.0, request.param == 'manoeuvre', seed=7)


def test_body_rate_rms_error_is_at_most_a_third_of_the_gyro_noise(flight):
    name, run = flight
    settled = run['t'] > 1.0
    rate_error = _rms((run['est_rates'] - run['rates'])[settled])
    gyro_error = _rms((run['gyro'] - run['rates'])[settled])
    print(f'{name}: rate RMS error {rate_error:.5f} rad/s, raw gyro {gyro_error:.5f} rad/s')
    assert rate_error <= NOISE.gyro_std / 3.0


def test_attitude_rms_error_below_half_a_degree(flight):
    name, run = flight
    settled = run['t'] > 1.0
    error = run['est_euler'] - run['euler']
    error[:, 2] = (error[:, 2] + math.pi) % (2 * math.pi) - math.pi
    rms = _rms(error[settled])
    print(f'{name}: attitude RMS error {math.degrees(rms):.4f} deg')
    assert math.degrees(rms) < 0.5


def test_altitude_rms_error_below_5_cm(flight):
    name, run = flight
    settled = run['t'] > 1.0
    rms = _rms((run['est_pos'][:, 2] - run['pos'][:, 2])[settled])
    horizontal = _rms((run['est_pos'][:, :2] - run['pos'][:, :2])[settled])
    print(f'{name}: altitude RMS error {rms:.4f} m, horizontal {horizontal:.4f} m')
    assert rms < 0.05
    assert horizontal < NOISE.position_std  # the GNSS is improved on, not just passed


def test_nees_inside_95_percent_band_for_90_percent_of_samples(flight):
    name, run = flight
    settled = run['t'] > 1.0
    nees = run['nees'][settled]
    low, high = chi2.ppf([0.025, 0.975], df=8)
    inside = float(np.mean((nees >= low) & (nees <= high)))
    print(f'{name}: NEES mean {np.mean(nees):.2f} (dof 8), inside band {inside:.3f}')
    assert inside >= 0.90


def test_converges_from_a_wrong_initial_state():
    wrong = EstimatedState(t=0.0, position=np.array([1.0, -1.0, 3.0]),
                           velocity=np.array([0.5, 0.5, -0.5]),
                           euler=np.radians([5.0, -5.0, 20.0]),
                           euler_rates=np.array([0.2, -0.2, 0.1]),
                           body_rates=np.zeros(3))
    run = fly(5.0, False, seed=3, initial=wrong)
    late = run['t'] > 3.0
    np.testing.assert_allclose(run['est_euler'][late], run['euler'][late], atol=math.radians(0.5))
    np.testing.assert_allclose(run['est_rates'][late], run['rates'][late], atol=0.005)
    np.testing.assert_allclose(run['est_pos'][late], run['pos'][late], atol=0.05)
    np.testing.assert_allclose(run['est_vel'][late], run['vel'][late], atol=0.05)


def test_rate_step_appears_within_one_sample():
    """A step in the measured rate is in the estimate at the sample that carries it.

    (The onset of a torque the model does not know.)
    """
    ekf = Estimator(CONFIG, NOMINAL)
    hover = np.full(4, NOMINAL.hover_speed)
    level = np.array([1.0, 0.0, 0.0, 0.0])
    rates = []
    for k in range(200):
        p = 0.05 if k >= 150 else 0.0  # 2.9 deg/s step at k = 150
        sample = SensorSample(t=0.01 * k, gyro=np.array([p, 0.0, 0.0]), accel=np.zeros(3),
                              attitude=level, position=np.array([0.0, 0.0, 2.0]),
                              velocity=np.zeros(3), rotor_speeds=hover)
        rates.append(ekf.update(sample, hover).body_rates[0])
    assert abs(rates[149]) < 1e-3
    np.testing.assert_allclose(rates[150], 0.05, rtol=0.1)


def test_fault_jump_passes_in_one_sample_and_5_percent_below_threshold():
    """A 40 % loss on motor 2 at hover: the first-sample estimated roll-rate jump is true.

    Project sign: dp < 0; within 5 % of the true one-sample jump.
    """
    run = fly(10.2, False, seed=11, fault=(10.0, 1, 0.4))
    k = int(np.argmin(np.abs(run['t'] - 10.01)))
    true_jump = run['rates'][k, 0] - run['rates'][k - 1, 0]
    est_jump = run['est_rates'][k, 0] - run['est_rates'][k - 1, 0]
    print(f'true jump {math.degrees(true_jump):.3f} deg/s, est {math.degrees(est_jump):.3f}')
    assert true_jump < 0
    np.testing.assert_allclose(est_jump, true_jump, rtol=0.05)


def test_nan_measurements_are_dropped_and_stale_samples_rejected():
    ekf = Estimator(CONFIG, NOMINAL)
    hover = np.full(4, NOMINAL.hover_speed)
    level = np.array([1.0, 0.0, 0.0, 0.0])

    def sample(t, gyro=(0.0, 0.0, 0.0)):
        return SensorSample(t=t, gyro=np.array(gyro, dtype=float), accel=np.zeros(3),
                            attitude=level, position=np.array([0.0, 0.0, 2.0]),
                            velocity=np.zeros(3), rotor_speeds=hover)

    for k in range(50):
        ekf.update(sample(0.01 * k), hover)
    before = ekf.attitude_state
    est = ekf.update(sample(0.50, gyro=(math.nan, 0.0, 0.0)), hover)
    assert est.valid and np.all(np.isfinite(est.body_rates))
    assert ekf.rejected_components == 1
    with pytest.raises(ValueError, match='stale'):
        ekf.update(sample(0.50), hover)
    with pytest.raises(ValueError):
        ekf.update(sample(math.nan), hover)
    np.testing.assert_allclose(ekf.attitude_state[:8], before[:8], atol=1e-4)
    for k in range(51, 51 + CONFIG.max_blind_steps + 1):
        est = ekf.update(sample(0.01 * k, gyro=(math.nan,) * 3), hover)
    assert not est.valid
