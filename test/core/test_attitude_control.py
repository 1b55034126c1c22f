"""Attitude loop: desired dynamics (Fig. 6) and the Euler-rate -> body-rate conversion."""

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.attitude_control import AttitudeControlConfig, AttitudeController
from quadftc_ros.core.frames import euler_rates_from_body_rates
from quadftc_ros.core.types import AttitudeSetpoint, EstimatedState

NOMINAL = load_airframe(section='nominal')


def _est(euler, euler_rates=(0.0, 0.0, 0.0)):
    return EstimatedState(t=0.0, position=np.zeros(3), velocity=np.zeros(3),
                          euler=np.asarray(euler, float),
                          euler_rates=np.asarray(euler_rates, float), body_rates=np.zeros(3))


def test_body_rate_command_realises_the_desired_euler_dynamics():
    cfg = AttitudeControlConfig(delay_steps=0)
    ctl = AttitudeController(cfg, NOMINAL)
    euler = np.array([0.2, -0.3, 1.0])
    sp = AttitudeSetpoint(t=0.0, euler=np.array([0.1, 0.1, 1.2]), thrust=15.0,
                          euler_rates_ff=np.array([0.0, 0.0, 0.2]))
    rates = ctl.update(0.0, _est(euler), sp).body_rates
    wanted = cfg.gain * (sp.euler - euler) + sp.euler_rates_ff
    np.testing.assert_allclose(euler_rates_from_body_rates(0.2, -0.3, rates), wanted,
                               rtol=1e-12)


def test_yaw_error_is_wrapped():
    ctl = AttitudeController(AttitudeControlConfig(delay_steps=0), NOMINAL)
    sp = AttitudeSetpoint(t=0.0, euler=np.array([0.0, 0.0, 3.1]), thrust=15.0)
    rates = ctl.update(0.0, _est([0.0, 0.0, -3.1]), sp).body_rates
    assert rates[2] < 0.0                     # the short way round


def test_yaw_given_up_keeps_roll_pitch_in_a_spinning_vehicle():
    ctl = AttitudeController(AttitudeControlConfig(delay_steps=0), NOMINAL)
    sp = AttitudeSetpoint(t=0.0, euler=np.array([0.1, 0.0, 0.0]), thrust=15.0,
                          yaw_enabled=False)
    out = ctl.update(0.0, _est([0.0, 0.0, 0.5], [0.0, 0.0, 20.0]), sp)
    assert not out.yaw_enabled
    np.testing.assert_allclose(out.body_rates[2], 20.0)        # spin passed through
    np.testing.assert_allclose(out.body_rates[0], 6.0 * 0.1)   # roll still commanded


def test_non_finite_input_is_rejected():
    ctl = AttitudeController(None, NOMINAL)
    sp = AttitudeSetpoint(t=0.0, euler=np.array([np.nan, 0.0, 0.0]), thrust=15.0)
    with pytest.raises(ValueError):
        ctl.update(0.0, _est([0.0, 0.0, 0.0]), sp)
