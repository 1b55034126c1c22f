"""One inner-loop sample (core/rate_loop.py): the rate law and the three-rotor law handing over."""

import numpy as np

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.complete_loss import CompleteLossConfig, ThreeRotorController
from quadftc_ros.core.mixer import Mixer, MixerConfig
from quadftc_ros.core.param_files import load_node_parameters
from quadftc_ros.core.rate_control import make_rate_controller
from quadftc_ros.core.rate_loop import rate_loop_and_mix
from quadftc_ros.core.types import RateSetpoint

NOMINAL = load_airframe(section='nominal')


def test_when_the_rotor_comes_back_the_rate_law_starts_from_the_measured_rates():
    # Three-rotor flight, then the FDI cleared (effectiveness 1 again): the adaptive law must
    # not resume with a Delta estimate from before the loss and the three-rotor steps.
    rate = load_node_parameters('rate_controller')
    law = make_rate_controller('adaptive_ndi', rate, NOMINAL)
    three_rotor = ThreeRotorController(CompleteLossConfig.from_dict(rate), NOMINAL)
    mixer = Mixer(NOMINAL, MixerConfig.from_dict(rate))
    sp = RateSetpoint(t=0.0, body_rates=np.zeros(3), thrust=NOMINAL.weight)
    euler, rates = np.zeros(3), np.array([0.2, -0.1, 0.0])
    for k in range(5):
        rate_loop_and_mix(k * 0.01, sp, euler, rates, np.ones(4), True, law, three_rotor, mixer)
    for k in range(5, 50):
        rate_loop_and_mix(k * 0.01, sp, euler, np.array([0.5, 1.0, 8.0]),
                          np.array([1.0, 0.0, 1.0, 1.0]), True, law, three_rotor, mixer)
    wrench, _ = rate_loop_and_mix(0.5, sp, euler, rates, np.ones(4), True, law, three_rotor, mixer)
    # ... exactly as a law that never flew before.
    fresh = make_rate_controller('adaptive_ndi', rate, NOMINAL)
    expected = fresh.update(0.5, rates, sp)
    np.testing.assert_array_equal(law.delta_hat, np.zeros(3))
    np.testing.assert_array_equal(law.reference, fresh.reference)
    np.testing.assert_array_equal(wrench.torque, expected.torque)
