"""Fault-aware mixer: Eq 8 inverse of Eq 7, Eq 47, saturation priority, complete loss."""

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.mixer import Mixer, MixerConfig
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.rotors import wrench_from_thrusts
from quadftc_ros.core.types import Wrench

NOMINAL = load_airframe(section='nominal')
B = NOMINAL.thrust_coefficient
W = NOMINAL.weight


def _delivered(speeds, effectiveness):
    """Eq 7 of the thrusts the (faulty) rotors really produce, T_i = e_i b Omega_i^2."""
    return wrench_from_thrusts(NOMINAL, np.asarray(effectiveness) * B * np.asarray(speeds)**2)


def test_mixer_then_eq7_is_the_identity_inside_the_limits():
    mixer = Mixer(NOMINAL)
    rng = np.random.default_rng(3)
    for _ in range(50):
        demand = np.array([W * rng.uniform(0.8, 1.2), *rng.uniform(-0.3, 0.3, 2),
                           rng.uniform(-0.03, 0.03)])
        speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), np.ones(4))
        assert not mixer.last.saturated
        np.testing.assert_allclose(_delivered(speeds, np.ones(4)), demand, rtol=1e-10,
                                   atol=1e-12)


@pytest.mark.parametrize('motor, loss', [(0, 0.1), (1, 0.3), (2, 0.5), (3, 0.45)])
def test_fault_aware_mixing_restores_the_commanded_wrench_for_a_known_loss(motor, loss):
    mixer = Mixer(NOMINAL)
    eff = np.ones(4)
    eff[motor] = 1.0 - loss
    demand = np.array([W, 0.05, -0.04, 0.0])
    speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), eff)
    np.testing.assert_allclose(_delivered(speeds, eff), demand, rtol=1e-9, atol=1e-12)
    # Without fault awareness the same loss leaves a torque error.
    naive = mixer.mix(Wrench(0.0, demand[0], demand[1:]), np.ones(4))
    assert np.abs(_delivered(naive, eff) - demand)[1:3].max() > 0.05


def test_saturation_keeps_roll_pitch_then_thrust_and_gives_up_yaw_first():
    mixer = Mixer(NOMINAL)
    demand = np.array([W, 0.4, -0.3, 0.5])           # yaw far beyond what is available
    speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), np.ones(4))
    got = _delivered(speeds, np.ones(4))
    np.testing.assert_allclose(got[:3], demand[:3], rtol=1e-9)   # roll, pitch, thrust kept
    assert 0.0 < got[3] < demand[3]                                # yaw clipped, same sign
    assert np.all(speeds <= NOMINAL.motor_speed_max + 1e-9)


def test_roll_pitch_take_priority_over_thrust():
    mixer = Mixer(NOMINAL)
    t_max = NOMINAL.max_thrust_per_motor
    demand = np.array([4.0 * t_max, 0.5, 0.0, 0.0])  # full thrust leaves no room for roll
    speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), np.ones(4))
    got = _delivered(speeds, np.ones(4))
    np.testing.assert_allclose(got[1], demand[1], rtol=1e-9)
    assert got[0] < demand[0]


def test_complete_loss_never_divides_by_zero_and_keeps_roll_pitch_without_yaw():
    mixer = Mixer(NOMINAL)
    eff = np.array([1.0, 0.0, 1.0, 1.0])             # motor 2 lost
    demand = np.array([W, -0.05, 0.05, 0.0])
    speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), eff, yaw_enabled=True)
    assert np.all(np.isfinite(speeds)) and speeds[1] == 0.0
    assert not mixer.last.yaw_enabled
    got = _delivered(speeds, eff)
    np.testing.assert_allclose(got[:3], demand[:3], rtol=1e-9, atol=1e-12)


def test_large_loss_gives_up_yaw():
    mixer = Mixer(NOMINAL)
    eff = np.array([1.0, 0.3, 1.0, 1.0])             # 70 % loss
    mixer.mix(Wrench(0.0, W, np.zeros(3)), eff)
    assert not mixer.last.yaw_enabled
    mixer.mix(Wrench(0.0, W, np.zeros(3)), np.array([1.0, 0.6, 1.0, 1.0]))
    assert mixer.last.yaw_enabled


def test_motors_stop_on_non_positive_thrust_and_bad_input_is_rejected():
    mixer = Mixer(NOMINAL)
    np.testing.assert_array_equal(mixer.mix(Wrench(0.0, 0.0, np.zeros(3))), np.zeros(4))
    with pytest.raises(ValueError):
        mixer.mix(Wrench(0.0, np.nan, np.zeros(3)))
    with pytest.raises(ValueError):
        mixer.mix(Wrench(0.0, W, np.zeros(3)), np.array([1.0, 1.5, 1.0, 1.0]))


def test_an_infeasible_roll_demand_does_not_cost_pitch():
    mixer = Mixer(NOMINAL)
    eff = np.array([1.0, 0.0, 1.0, 1.0])             # motor 2 lost: roll torque only <= 0
    demand = np.array([W, 0.1, -0.05, 0.0])          # positive roll cannot be produced
    speeds = mixer.mix(Wrench(0.0, demand[0], demand[1:]), eff)
    got = _delivered(speeds, eff)
    np.testing.assert_allclose(got[2], demand[2], rtol=1e-9)     # pitch in full
    np.testing.assert_allclose(got[1], 0.0, atol=1e-12)         # roll: the closest feasible
    np.testing.assert_allclose(got[0], demand[0], rtol=1e-9)


def test_the_default_thresholds_are_the_shipped_ones():
    # Mixer(airframe) without a config (these tests) mixes with the thresholds that fly.
    shipped = MixerConfig.from_dict(load_node_parameters('rate_controller'))
    assert MixerConfig() == shipped
    with pytest.raises(ValueError):
        MixerConfig.from_dict({'complete_loss_effectiveness': 1.5})
