"""The one live-change policy in the cores: ``set_config`` takes new gains and keeps the state.

docs/architecture.md, "Live parameters": a retuned gain acts from the next update, and
what a loop has learnt (the adaptive Delta estimate, integrators, the rotor-speed model,
the filter's state and covariance) carries over; an invalid config or a new sample time
raises and changes nothing.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.attitude_control import AttitudeControlConfig, AttitudeController
from quadftc_ros.core.complete_loss import CompleteLossConfig, ThreeRotorController
from quadftc_ros.core.ekf import EkfConfig, Estimator
from quadftc_ros.core.mixer import Mixer, MixerConfig
from quadftc_ros.core.pid_rate_control import PidRateConfig, PidRateController
from quadftc_ros.core.position_control import PositionControlConfig, PositionController
from quadftc_ros.core.rate_control import AdaptiveNdiConfig, AdaptiveNdiRateController
from quadftc_ros.core.types import EstimatedState, RateSetpoint, SensorSample, Setpoint

NOMINAL = load_airframe(section='nominal')
TS = 0.01


def _hover_estimate(t: float, z: float = 5.0) -> EstimatedState:
    zero = np.zeros(3)
    return EstimatedState(t=t, position=np.array([0.0, 0.0, z]), velocity=zero.copy(),
                          euler=zero.copy(), euler_rates=zero.copy(), body_rates=zero.copy())


def _learnt_ndi() -> AdaptiveNdiRateController:
    """An adaptive loop that has estimated a constant disturbance (Delta_hat != 0)."""
    ctl = AdaptiveNdiRateController(AdaptiveNdiConfig(), NOMINAL)
    x = np.zeros(3)
    sp = RateSetpoint(t=0.0, body_rates=np.zeros(3), thrust=15.0)
    inertia = np.array(NOMINAL.inertia)
    for k in range(30):
        ctl.update(k * TS, x, sp)
        x = x + TS * ctl._last_torque / inertia + np.array([0.02, -0.03, 0.01])
    assert np.all(np.abs(ctl.delta_hat) > 1e-3)
    return ctl


def test_a_new_ndi_gain_keeps_delta_hat_and_the_reference_and_acts_from_the_next_update():
    ctl = _learnt_ndi()
    delta, reference = ctl.delta_hat, ctl.reference
    ctl.set_config(AdaptiveNdiConfig(c2_poles=(0.8, 0.2), delta_filter=0.5))
    np.testing.assert_array_equal(ctl.delta_hat, delta)
    np.testing.assert_array_equal(ctl.reference, reference)
    assert ctl.config.c2_poles == (0.8, 0.2)
    # The next update uses the new C2 (c1 = -1.0, c2 = 0.16): same state, other torque than
    # an untouched copy of the loop gives.
    twin = _learnt_ndi()
    sp = RateSetpoint(t=0.3, body_rates=np.array([0.2, 0.0, 0.0]), thrust=15.0)
    assert not np.allclose(ctl.update(0.3, np.zeros(3), sp).torque,
                           twin.update(0.3, np.zeros(3), sp).torque)


@pytest.mark.parametrize('bad', [AdaptiveNdiConfig(c2_poles=(0.85, 0.85)),
                                 AdaptiveNdiConfig(ts=0.02)])
def test_an_invalid_ndi_config_or_another_ts_is_refused_and_changes_nothing(bad):
    ctl = _learnt_ndi()
    before, config = ctl.delta_hat, ctl.config
    with pytest.raises(ValueError):
        ctl.set_config(bad)
    assert ctl.config is config
    np.testing.assert_array_equal(ctl.delta_hat, before)


def test_a_new_pid_gain_keeps_the_integrator():
    ctl = PidRateController(PidRateConfig(), NOMINAL)
    sp = RateSetpoint(t=0.0, body_rates=np.array([0.3, -0.2, 0.1]), thrust=15.0)
    for k in range(10):
        ctl.update(k * TS, np.zeros(3), sp)
    integral = ctl.integral
    assert np.all(np.abs(integral) > 0.0)
    ctl.set_config(PidRateConfig(kp=np.array([8.0, 8.0, 4.0]), derivative_cutoff_hz=10.0))
    np.testing.assert_array_equal(ctl.integral, integral)
    with pytest.raises(ValueError, match='ts is fixed'):
        ctl.set_config(PidRateConfig(ts=0.005))
    assert ctl.config.kp[0] == 8.0


def test_a_new_position_gain_keeps_the_velocity_form_accumulator():
    loop = PositionController(PositionControlConfig(), NOMINAL)
    sp = Setpoint(t=0.0, position=np.array([1.0, 0.0, 5.5]))
    for k in range(20):
        loop.update(k * TS, _hover_estimate(k * TS), sp)
    accumulator = loop.accumulator
    assert np.linalg.norm(accumulator) > 0.1
    loop.set_config(dataclasses.replace(PositionControlConfig(), kp=np.array([2.0, 2.0, 5.0])))
    np.testing.assert_array_equal(loop.accumulator, accumulator)
    with pytest.raises(ValueError):
        loop.set_config(dataclasses.replace(PositionControlConfig(), tilt_max=2.0))
    assert loop.config.kp[0] == 2.0


def test_the_three_rotor_law_keeps_its_rotor_model_and_drops_gains_solved_for_old_weights():
    law = ThreeRotorController(CompleteLossConfig(), NOMINAL)
    law.notify_commanded(np.array([700.0, 0.0, 650.0, 600.0]), np.array([1.0, 0.0, 1, 1]))
    torque = law.delivered_torque()
    law._gains[('probe',)] = np.zeros(1)
    law.set_config(dataclasses.replace(CompleteLossConfig(), direction_weight=200.0))
    np.testing.assert_array_equal(law.delivered_torque(), torque)
    assert law._gains == {}
    with pytest.raises(ValueError):
        law.set_config(dataclasses.replace(CompleteLossConfig(), steer_spin=(19.0, 14.0)))
    assert law.config.direction_weight == 200.0


def test_mixer_and_attitude_loop_take_new_settings():
    mixer = Mixer(NOMINAL, MixerConfig())
    mixer.set_config(dataclasses.replace(MixerConfig(), yaw_giveup_effectiveness=0.3))
    assert mixer.config.yaw_giveup_effectiveness == 0.3
    loop = AttitudeController(AttitudeControlConfig(), NOMINAL)
    loop.set_config(dataclasses.replace(AttitudeControlConfig(), gain=np.array([4.0, 4.0, 2.0])))
    assert loop._gain == [4.0, 4.0, 2.0]
    with pytest.raises(ValueError):
        loop.set_config(dataclasses.replace(AttitudeControlConfig(), gain=np.array([-1.0, 4, 2])))
    assert loop._gain == [4.0, 4.0, 2.0]


def test_a_new_ekf_noise_model_keeps_the_state_and_covariance():
    ekf = Estimator(EkfConfig(), NOMINAL)
    hover = np.full(4, NOMINAL.hover_speed)
    for k in range(20):
        sample = SensorSample(t=k * TS, gyro=np.zeros(3), accel=np.array([0.0, 0.0, 9.81]),
                              attitude=np.array([1.0, 0.0, 0.0, 0.0]),
                              position=np.array([0.0, 0.0, 5.0]), velocity=np.zeros(3),
                              rotor_speeds=hover)
        ekf.update(sample, hover)
    state, covariance = ekf.attitude_state, ekf.attitude_covariance
    ekf.set_config(dataclasses.replace(EkfConfig(), gyro_std=2 * EkfConfig().gyro_std))
    np.testing.assert_array_equal(ekf.attitude_state, state)
    np.testing.assert_array_equal(ekf.attitude_covariance, covariance)
