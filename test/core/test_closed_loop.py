"""Headless closed loop: pipelining, determinism, fault recovery on ground truth."""

import numpy as np

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.simulator import FaultEvent, SimConfig
from quadftc_ros.core.types import Setpoint

TRUTH = load_airframe(section='truth')
NOMINAL = load_airframe(section='nominal')


def _loop(**kwargs):
    cfg = SimConfig(initial_position=(0.0, 0.0, 2.0),
                    fault_schedule=[FaultEvent(1.0, 1, 0.3)])
    return ClosedLoop(cfg, airframe_truth=TRUTH, airframe_nominal=NOMINAL, **kwargs)


def test_same_seed_gives_the_same_run():
    a = _loop(fault_detector='oracle').run(1.5)
    b = _loop(fault_detector='oracle').run(1.5)
    np.testing.assert_array_equal(a.position, b.position)
    np.testing.assert_array_equal(a.motor_command, b.motor_command)


def test_rate_loop_uses_the_previous_steps_fault_estimate():
    log = _loop(fault_detector='oracle').run(1.1)
    k_fault = int(round(1.0 / 0.01))
    # The fault acts from t = 1 s, inside the step k_fault -> k_fault + 1, so sample
    # k_fault + 1 is the first that shows it; the oracle reports it in fdi(k_fault + 1)
    # and the rate loop uses fdi(k-1) (docs/architecture.md pipelining): from k_fault + 2.
    assert log.motor_loss[k_fault, 1] == 0.0 and log.motor_loss[k_fault + 1, 1] == 0.3
    first_used = int(np.argmax(log.effectiveness[:, 1] < 1.0))
    assert first_used == k_fault + 2


def test_holds_position_through_a_30pct_fault_with_oracle_fdi():
    setpoint = Setpoint(t=0.0, position=np.array([0.0, 0.0, 2.0]))
    log = _loop(fault_detector='oracle', setpoint_fn=lambda t: setpoint).run(4.0)
    assert np.degrees(np.abs(log.euler[:, :2]).max()) < 5.0
    assert log.position_error().max() < 0.05
    assert log.position_error()[-1] < 0.01
