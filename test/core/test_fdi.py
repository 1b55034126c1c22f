"""FDI core (core/fdi.py): residual, isolation, magnitude, latching; closed-loop checks.

The synthetic tests feed hand-built estimates and wrenches (ms). The closed-loop tests fly
the simulator core with the EKF, the FDI and the adaptive NDI controllers (headless
harness, sensor noise on) through core/fdi_calibration.py.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml

from quadftc_ros.core.airframe import default_config_dir, load_airframe
from quadftc_ros.core.fdi import FaultDetector, FdiConfig, load_fdi_config
from quadftc_ros.core.fdi_calibration import PAPER_TABLE2_DPS, make_loop, run_fault, run_nominal
from quadftc_ros.core.simulator import FaultEvent
from quadftc_ros.core.types import EstimatedState, Wrench
from quadftc_ros.tools.calibrate_fdi import main as calibration_main

NOMINAL = load_airframe(section='nominal')
TS = 0.01
HOVER = Wrench(t=0.0, thrust=NOMINAL.weight, torque=np.zeros(3))
#: Synthetic tests arm at once; the settling window after a reset is tested on its own.
CONFIG = FdiConfig(settle_samples=0)


def _est(t: float, rates) -> EstimatedState:
    return EstimatedState(t=t, position=np.zeros(3), velocity=np.zeros(3), euler=np.zeros(3),
                          euler_rates=np.asarray(rates, float),
                          body_rates=np.asarray(rates, float))


def _jump_per_loss(axis: int) -> float:
    """One-sample rate jump of a unit loss at hover [rad/s]: l (W/4) Ts / I (Eqs 48-49)."""
    return NOMINAL.arm_length * NOMINAL.hover_thrust_per_motor * TS / NOMINAL.inertia[axis]


def _feed(detector: FaultDetector, rates_seq, wrench=HOVER):
    out = None
    for k, rates in enumerate(rates_seq):
        out = detector.update(_est(k * TS, rates), wrench)
    return out


def test_config_file_loads_the_papers_2_deg_per_s_thresholds():
    cfg = load_fdi_config(default_config_dir() / 'fdi.yaml')
    np.testing.assert_allclose([cfg.p_threshold, cfg.q_threshold], math.radians(2.0))
    with pytest.raises(ValueError):
        FdiConfig(p_threshold=-1.0)
    with pytest.raises(ValueError):
        FdiConfig.from_dict({'no_such_key': 1.0})


def test_the_node_parameters_map_ts_to_the_period_and_skip_the_node_keys(tmp_path):
    # The headless loader and the node read the same keys: ts is the FDI's period.
    path = tmp_path / 'fdi.yaml'
    path.write_text('/fdi:\n  ros__parameters:\n    ts: 0.02\n    odom_topic: /x\n'
                    '    p_threshold_dps: 3.0\n')
    cfg = load_fdi_config(path)
    assert cfg.period == 0.02
    assert cfg.p_threshold == pytest.approx(math.radians(3.0))


def test_commanded_rate_change_leaves_no_residual():
    """Rates that follow the commanded torque (through the motor lag) are not a fault."""
    detector = FaultDetector(CONFIG, NOMINAL)
    torque = np.array([0.05, -0.03, 0.0])
    wrench = Wrench(t=0.0, thrust=NOMINAL.weight, torque=torque)
    detector.update(_est(0.0, np.zeros(3)), HOVER)     # lag state at hover
    # Thrust lag in closed form for a step at k = 0: mean over each step of 1 - e^-w0 s.
    w0 = NOMINAL.motor_bandwidth
    rates = np.zeros(3)
    for k in range(1, 30):
        s0, s1 = (k - 1) * TS, k * TS
        mean_fraction = 1.0 - (math.exp(-w0 * s0) - math.exp(-w0 * s1)) / (w0 * TS)
        rates = rates + TS * torque * mean_fraction / np.array(NOMINAL.inertia)
        out = detector.update(_est(k * TS, rates), wrench)
        np.testing.assert_allclose(detector.last_residual[:2], 0.0, atol=1e-6)
    assert not out.any_detected


@pytest.mark.parametrize('motor, axis, sign', [(0, 1, +1), (1, 0, -1), (2, 1, -1), (3, 0, +1)])
def test_isolation_signs_and_magnitude_in_the_projects_flu_convention(motor, axis, sign):
    detector = FaultDetector(CONFIG, NOMINAL)
    jump = np.zeros(3)
    jump[axis] = sign * 0.3 * _jump_per_loss(axis)         # a 30 % loss at hover
    out = _feed(detector, [np.zeros(3)] * 5 + [jump, 2 * jump])
    expected = np.zeros(4, dtype=bool)
    expected[motor] = True
    np.testing.assert_array_equal(out.detected, expected)
    assert out.detected_at[motor] == pytest.approx(5 * TS)
    np.testing.assert_allclose(out.effectiveness[motor], 0.70, atol=1e-6)


def test_five_percent_loss_stays_below_threshold_and_ten_percent_does_not():
    for loss, detected in ((0.05, False), (0.10, True)):
        detector = FaultDetector(CONFIG, NOMINAL)
        jump = np.array([-loss * _jump_per_loss(0), 0.0, 0.0])
        out = _feed(detector, [np.zeros(3)] * 3 + [k * jump for k in range(1, 20)])
        assert bool(out.detected[1]) is detected


def test_complete_loss_saturates_the_magnitude_at_one():
    detector = FaultDetector(CONFIG, NOMINAL)
    jump = np.array([0.0, 1.2 * _jump_per_loss(1), 0.0])
    out = _feed(detector, [np.zeros(3)] * 3 + [jump, 2 * jump])
    assert out.detected[0] and out.effectiveness[0] == 0.0


def test_detection_is_latched_until_clear_and_reset():
    detector = FaultDetector(CONFIG, NOMINAL)
    jump = np.array([0.3 * _jump_per_loss(0), 0.0, 0.0])
    out = _feed(detector, [np.zeros(3)] * 3 + [jump] + [jump] * 20)   # rate then constant
    assert out.detected[3] and not out.detected[:3].any()
    detector.clear()
    out = detector.update(_est(1.0, jump), HOVER)
    assert not out.any_detected
    detector.reset()
    assert not detector.update(_est(0.0, np.zeros(3)), HOVER).any_detected


def test_no_detection_while_settling_after_a_reset():
    detector = FaultDetector(FdiConfig(settle_samples=20), NOMINAL)
    jump = np.array([0.3 * _jump_per_loss(0), 0.0, 0.0])
    assert not _feed(detector, [np.zeros(3)] * 3 + [jump]).any_detected       # restart
    detector.reset()
    assert _feed(detector, [np.zeros(3)] * 25 + [jump]).detected[3]           # armed later


def test_bad_input_changes_nothing():
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, [np.zeros(3)] * 3)
    with pytest.raises(ValueError, match='stale'):
        detector.update(_est(0.01, np.zeros(3)), HOVER)
    with pytest.raises(ValueError):
        detector.update(_est(math.nan, np.zeros(3)), HOVER)
    out = detector.update(_est(0.03, [math.nan, 1.0, 0.0]), HOVER)   # NaN rates: skipped
    assert not out.any_detected and np.all(np.isnan(detector.last_residual))
    out = detector.update(_est(0.04, np.zeros(3)), None)           # no wrench yet
    assert not out.any_detected


# --- closed loop: simulator core + EKF + FDI + adaptive NDI controllers ------------------

@pytest.mark.parametrize('motor', [0, 1, 2, 3])
@pytest.mark.parametrize('loss', [0.1, 0.4])
def test_hover_fault_is_isolated_one_sample_later_with_magnitude_within_3_pp(motor, loss):
    run = run_fault(motor, loss, 1.0, manoeuvre=False, seed=motor + 10, after=0.3)
    assert run.detected_motor == motor and run.false_motors == 0
    assert run.delay == pytest.approx(TS, abs=1e-6)
    assert run.magnitude_error_pp <= 3.0


def test_fault_inside_a_step_is_still_sized_within_3_pp():
    """A fault 5 ms into a step shows half its jump in the first sample; the next one is kept."""
    run = run_fault(1, 0.4, 1.005, manoeuvre=False, seed=6, after=0.3)
    assert run.detected_motor == 1 and run.delay <= 0.015 + 1e-9
    assert run.magnitude_error_pp <= 3.0


def test_hover_complete_rotor_loss_is_detected_in_one_sample():
    run = run_fault(2, 1.0, 1.0, manoeuvre=False, seed=5, after=0.2)
    assert run.detected_motor == 2 and run.delay == pytest.approx(TS, abs=1e-6)
    assert run.effectiveness <= 0.05


def test_hover_five_percent_loss_is_not_detected():
    run = run_fault(1, 0.05, 1.0, manoeuvre=False, seed=4, after=2.0)
    assert run.detected_motor == -1


def test_manoeuvre_fault_within_30_ms_and_5_pp():
    run = run_fault(0, 0.3, 6.0, manoeuvre=True, seed=8, after=0.3)
    assert run.detected_motor == 0 and run.false_motors == 0
    assert run.delay <= 0.03 + 1e-9
    assert run.magnitude_error_pp <= 5.0


def test_no_false_alarm_in_a_noisy_aggressive_nominal_flight():
    assert run_nominal(20.0, seed=21) == 0


# --- calibration (quadftc calibrate-fdi) -------------------------------------------------

def test_calibration_writes_a_table_with_the_projects_signs(tmp_path):
    out = tmp_path / 'fdi_table.yaml'
    assert calibration_main(['--seeds', '1', '--losses', '0.5', '--output', str(out)]) == 0
    table = yaml.safe_load(out.read_text())
    signs = {name: motor['sign'] for name, motor in table['motors'].items()}
    assert signs == {'motor_1': 1, 'motor_2': -1, 'motor_3': -1, 'motor_4': 1}
    for motor in table['motors'].values():
        row = motor['jumps']['0.50']
        assert np.sign(row['jump_dps']) == motor['sign']
        np.testing.assert_allclose(abs(row['jump_dps']), 12.62, rtol=0.06)  # one noisy seed


def test_committed_table_is_within_5_percent_of_the_papers_table_2():
    table = yaml.safe_load((default_config_dir() / 'fdi_table.yaml').read_text())
    for motor in table['motors'].values():
        for loss, row in motor['jumps'].items():
            np.testing.assert_allclose(abs(row['jump_dps']), PAPER_TABLE2_DPS[float(loss)],
                                       rtol=0.05)


def test_a_persisting_fault_is_reidentified_at_its_size_after_clear():
    """/fdi/clear during a 40 % loss (issue 17): found again at once, within 3 pp.

    The rate loop mixes with the published effectiveness (Eq 47), so while the fault is
    latched motor 2 runs faster than Eq 8 of the wrench says; the residual's lag model
    follows those speeds, and the first sample after the clear shows the whole loss.
    """
    loop, _, detector = make_loop(seed=3, faults=[FaultEvent(t=1.0, motor_index=1, loss=0.4)])
    loop.run(2.0)
    assert detector.last.detected[1]
    detector.detector.clear()
    t_clear = detector.last.t
    for _ in range(30):
        loop.step()
    fault = detector.last
    np.testing.assert_array_equal(fault.detected, [False, True, False, False])
    assert t_clear < fault.detected_at[1] <= t_clear + TS + 1e-9
    np.testing.assert_allclose(fault.effectiveness[1], 0.60, atol=0.03)
