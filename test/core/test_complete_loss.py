"""Three-rotor reduced-attitude law (core/complete_loss.py): geometry, equilibrium, flight."""

import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.complete_loss import (
    ARM_DIRECTIONS,
    CompleteLossConfig,
    ThreeRotorController,
    lost_motor,
    primary_axis,
)
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.core.types import Setpoint

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')


@pytest.mark.parametrize('motor', range(4))
def test_primary_axis_leans_towards_the_opposite_rotor_by_the_cone_angle(motor):
    n = primary_axis(motor, 10.0)
    assert math.isclose(np.linalg.norm(n), 1.0, abs_tol=1e-12)
    assert math.isclose(math.degrees(math.acos(n[2])), 10.0, abs_tol=1e-9)
    opposite = ARM_DIRECTIONS[(motor + 2) % 4]
    assert float(n[:2] @ opposite[:2]) == pytest.approx(math.sin(math.radians(10.0)))


def test_lost_motor_needs_exactly_one_rotor_below_the_threshold():
    assert lost_motor([1.0, 0.02, 1.0, 1.0], 0.15) == 1
    assert lost_motor([1.0, 0.5, 1.0, 1.0], 0.15) is None
    assert lost_motor([0.0, 0.0, 1.0, 1.0], 0.15) is None      # two lost: not flyable
    assert lost_motor(None, 0.15) is None


@pytest.mark.parametrize('motor', range(4))
def test_in_the_relaxed_hover_equilibrium_the_law_asks_for_the_balancing_torques(motor):
    """At h = n with the coning rates and the equilibrium torque delivered, z = 0."""
    law = ThreeRotorController(CompleteLossConfig(), NOMINAL)
    n = primary_axis(motor, 10.0)
    spin = 20.0 if motor in (1, 3) else -20.0          # the remaining rotors' reaction
    rates = np.array([spin * n[0] / n[2], spin * n[1] / n[2], spin])
    # Attitude whose body frame sees the vertical along n: roll/pitch from n (yaw 0).
    roll, pitch = math.atan2(n[1], n[2]), -math.asin(n[0])
    euler = np.array([roll, pitch, 0.0])
    # Torque the law models as delivered: make it the equilibrium value by construction.
    omega_sum = float(law._speeds @ np.array([1.0, -1.0, 1.0, -1.0]))
    alpha, beta = law._coefficients(spin, omega_sum)
    torque_eq = np.array([-alpha * rates[1] * NOMINAL.inertia[0],
                          -beta * rates[0] * NOMINAL.inertia[1]])
    law.delivered_torque = lambda: torque_eq
    torque, n_z = law.update(euler, rates, np.array([0.0, 0.0, 1.0]), motor)
    two_sided = 1 if motor in (1, 3) else 0
    assert torque[two_sided] == pytest.approx(torque_eq[two_sided], abs=1e-6)
    assert n_z == pytest.approx(math.cos(math.radians(10.0)))
    # The opposite rotor only pushes one way: its axis is the equilibrium value or zero.
    arm = ARM_DIRECTIONS[(motor + 2) % 4]
    sign = np.sign([arm[1], -arm[0]][1 - two_sided])
    assert sign * torque[1 - two_sided] >= 0.0


def test_bad_settings_are_rejected():
    for bad in ({'cone_deg': 50.0}, {'torque_weight': 0.0}, {'rotor_inertia': -1.0},
                {'max_tilt_deg': 70.0}, {'design_discount': -1.0}):
        with pytest.raises(ValueError):
            CompleteLossConfig(**bad).validate()
    with pytest.raises(ValueError):
        CompleteLossConfig.from_dict({'complete_loss_cone_deg': 60.0})


def _complete_loss_run(enabled: bool):
    """Hover at 4 m, motor 2 lost at 1 s, oracle FDI and ground truth; 3 s after it."""
    setpoint = Setpoint(t=0.0, position=np.array([0.0, 0.0, 4.0]))
    rate = {**load_node_parameters('rate_controller'), 'complete_loss_law': enabled}
    loop = ClosedLoop(SimConfig(initial_position=(0.0, 0.0, 4.0),
                                fault_schedule=[FaultEvent(1.0, 1, 1.0)]),
                      airframe_truth=TRUTH, airframe_nominal=NOMINAL, fault_detector='oracle',
                      setpoint_fn=lambda t: setpoint, rate_config=rate)
    log = loop.run(4.0)
    after = log.t >= 1.0
    tilt = np.degrees(np.abs(log.euler[after, :2]).max())
    return log, tilt


def test_three_rotor_law_keeps_roll_and_pitch_under_30_deg_after_a_complete_loss():
    log, tilt = _complete_loss_run(True)
    assert tilt < 30.0
    assert log.motor_command[-1, 1] == 0.0                     # the lost rotor is off
    assert abs(log.body_rates[-1, 2]) > 10.0                   # it spins (yaw given up)
    assert log.position[-1, 2] > 2.0                           # and stays up
    _, tilt_without = _complete_loss_run(False)
    assert tilt_without > 30.0                                 # the cascade alone cannot
