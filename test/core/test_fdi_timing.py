"""FDI input continuity (core/fdi.py stamps), transport faults and the realtime loop.

Synthetic streams feed the detector body rates that follow the commanded wrenches exactly
through the nominal motor lag (the residual's own model), so a residual is zero unless a
sample is missing, late, duplicated or mispaired, or a rotor loses thrust.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.closed_loop import ClosedLoop
from quadftc_ros.core.ekf import Estimator, load_ekf_config
from quadftc_ros.core.fdi import FaultDetector, FdiConfig, load_fdi_config
from quadftc_ros.core.fdi_calibration import HOVER_POSITION, aggressive_setpoint
from quadftc_ros.core.motors import lag_mean_square
from quadftc_ros.core.realtime_loop import RealtimeLoop
from quadftc_ros.core.rotors import thrusts_from_wrench, wrench_from_thrusts
from quadftc_ros.core.simulator import SimConfig, Simulator
from quadftc_ros.core.transport_faults import TransportChannel, TransportFaultConfig
from quadftc_ros.core.types import EstimatedState, Wrench

NOMINAL = load_airframe(section='nominal')
TRUTH = load_airframe(section='truth')
TS = 0.01
INERTIA = np.array(NOMINAL.inertia)
HOVER = Wrench(t=0.0, thrust=NOMINAL.weight, torque=np.zeros(3))
#: Synthetic tests arm at once (the settling window is tested in test_fdi.py).
CONFIG = FdiConfig(settle_samples=0)


def _est(k: int, rates) -> EstimatedState:
    rates = np.asarray(rates, dtype=float)
    return EstimatedState(t=k * TS, position=np.zeros(3), velocity=np.zeros(3),
                          euler=np.zeros(3), euler_rates=rates.copy(), body_rates=rates.copy())


def _speeds(wrench: Wrench) -> np.ndarray:
    thrusts = thrusts_from_wrench(NOMINAL, [wrench.thrust, *wrench.torque])
    speeds = np.sqrt(np.maximum(thrusts, 0.0) / NOMINAL.thrust_coefficient)
    return np.clip(speeds, NOMINAL.motor_speed_min, NOMINAL.motor_speed_max)


def _fly(wrenches: list[Wrench], loss_from: int | None = None, loss=0.0, motor=0):
    """Body rates [rad/s] at steps 0..n: step k driven by wrenches[k] through the lag.

    With ``loss_from`` the motor loses ``loss`` of its thrust from that step on.
    """
    b, w0 = NOMINAL.thrust_coefficient, NOMINAL.motor_bandwidth
    speed = _speeds(wrenches[0])        # settled on the first wrench, as the detector takes
    omega = np.zeros(3)
    rates = [omega]
    for k, wrench in enumerate(wrenches):
        target = _speeds(wrench)
        thrusts = b * lag_mean_square(target, speed - target, TS, w0)
        if loss_from is not None and k >= loss_from:
            thrusts[motor] *= 1.0 - loss
        torque = wrench_from_thrusts(NOMINAL, thrusts)[1:]
        omega = omega + TS * (torque - np.cross(omega, INERTIA * omega)) / INERTIA
        speed = target + (speed - target) * math.exp(-w0 * TS)
        rates.append(omega)
    return rates


def _manoeuvre(n: int, amplitude: float = 0.2) -> list[Wrench]:
    """Roll and pitch torques that change a lot from step to step [N m]."""
    return [Wrench(t=k * TS, thrust=NOMINAL.weight,
                   torque=amplitude * np.array([math.sin(0.9 * k), math.cos(0.7 * k), 0.0]))
            for k in range(n)]


def _ramp(n: int) -> list[Wrench]:
    """Torques that grow linearly (a hole is then filled exactly by its neighbours)."""
    return [Wrench(t=k * TS, thrust=NOMINAL.weight,
                   torque=np.array([2e-3 * k, -1.5e-3 * k, 0.0])) for k in range(n)]


def _feed(detector, rates, wrenches, steps, wrench_steps=None, stamps=True):
    """update(odom(k), wrench(j)) for each k of ``steps`` (j = k - 1 unless given)."""
    out = None
    for i, k in enumerate(steps):
        j = k - 1 if wrench_steps is None else wrench_steps[i]
        wrench = wrenches[j] if j >= 0 else None
        if stamps:
            out = detector.update(_est(k, rates[k]), wrench, step=k,
                                  wrench_step=None if wrench is None else j)
        else:
            out = detector.update(_est(k, rates[k]), wrench)
    return out


# --- skipped samples ---------------------------------------------------------------------

def test_a_consistent_manoeuvre_leaves_no_residual_with_stamps():
    wrenches = _manoeuvre(40)
    rates = _fly(wrenches)
    detector = FaultDetector(CONFIG, NOMINAL)
    for k in range(40):
        out = _feed(detector, rates, wrenches, [k])
        if k >= 2:
            np.testing.assert_allclose(detector.last_residual[:2], 0.0, atol=1e-9)
    assert not out.any_detected and detector.timing_skips == 0 and detector.last_timing == ''


def test_a_mispaired_wrench_is_skipped_instead_of_raising_a_false_alarm():
    wrenches = _manoeuvre(40, amplitude=0.8)           # rates up to 90 deg/s
    rates = _fly(wrenches)
    steps = list(range(40))
    paired = [k - 1 for k in steps]
    paired[20] = 17                                    # odom(20) arrives with wrench(17)
    old = _feed(FaultDetector(CONFIG, NOMINAL), rates, wrenches, steps, paired, stamps=False)
    assert old.any_detected                            # the failure seen in realtime mode
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, wrenches, steps[:21], paired[:21])
    assert detector.timing_skips == 1 and detector.last_timing == 'wrench k-3 for odom k'
    assert np.all(np.isnan(detector.last_residual))
    out = _feed(detector, rates, wrenches, steps[21:])
    assert not out.any_detected and detector.last_timing == ''


@pytest.mark.parametrize('lost, reason', [(1, 'gap 2 steps'), (2, 'gap 3 steps')])
def test_lost_odometry_is_a_gap_skipped_with_its_size(lost, reason):
    wrenches = _manoeuvre(40)
    rates = _fly(wrenches)
    steps = [k for k in range(40) if not 20 <= k < 20 + lost]
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, wrenches, steps[:20 + 1])
    assert detector.timing_skips == 1 and detector.last_timing == reason
    out = _feed(detector, rates, wrenches, steps[21:])
    assert not out.any_detected and detector.timing_skips == 1


def test_a_duplicate_or_late_odometry_changes_nothing():
    wrenches = _manoeuvre(30)
    rates = _fly(wrenches)
    detector = FaultDetector(CONFIG, NOMINAL)
    before = _feed(detector, rates, wrenches, range(20))
    again = detector.update(_est(19, rates[19]), wrenches[18], step=19, wrench_step=18)
    assert detector.last_timing == 'duplicate step' and not again.any_detected
    late = detector.update(_est(17, rates[17] + 1.0), wrenches[16], step=17, wrench_step=16)
    assert detector.last_timing == 'late: 2 steps behind' and not late.any_detected
    assert detector.timing_skips == 2
    np.testing.assert_array_equal(again.effectiveness, before.effectiveness)
    out = _feed(detector, rates, wrenches, range(20, 30))
    assert not out.any_detected and detector.timing_skips == 2
    np.testing.assert_allclose(detector.last_residual[:2], 0.0, atol=1e-9)
    # Without stamps the old contract holds: a repeated time is an error.
    with pytest.raises(ValueError, match='stale'):
        detector.update(_est(29, rates[29]), wrenches[28])


def test_a_missing_wrench_is_skipped_with_its_reason():
    rates = _fly([HOVER] * 10)
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, [HOVER] * 10, range(5))
    out = detector.update(_est(5, rates[5]), None, step=5)
    assert detector.last_timing == 'no wrench for odom k' and detector.timing_skips == 1
    assert not out.any_detected


def test_the_next_pair_after_a_lost_wrench_is_not_contaminated():
    """The lag model fills the lost step from its neighbours: exact on a ramp."""
    wrenches = _ramp(40)
    rates = _fly(wrenches)
    steps = list(range(40))
    paired = [k - 1 for k in steps]
    paired[20] = 18                                    # wrench(19) never reaches the FDI
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, wrenches, steps[:21], paired[:21])
    assert detector.last_timing == 'wrench k-2 for odom k'
    _feed(detector, rates, wrenches, [21])
    # Not to the bit: the fill takes the midpoint of the rotor speeds, which are the square
    # roots of the thrusts that ramp. The threshold is 3.5e-2 rad/s.
    np.testing.assert_allclose(detector.last_residual[:2], 0.0, atol=1e-8)
    # On a jerky manoeuvre the fill is not exact; the threshold widens by what it may miss.
    wrenches = _manoeuvre(40)
    rates = _fly(wrenches)
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, wrenches, steps[:21], paired[:21])
    for k in range(21, 40):
        out = _feed(detector, rates, wrenches, [k])
        assert np.all(np.abs(detector.last_residual[:2]) < detector.last_threshold)
    assert not out.any_detected


def test_ekf_odometry_after_a_missing_sensor_sample_is_a_gap_not_a_fault():
    """The EKF predicts over 2 steps when a sensor sample is lost; the stamp gap says so."""
    sim = Simulator(SimConfig(initial_position=HOVER_POSITION, seed=3), TRUTH)
    ekf = Estimator(load_ekf_config(), NOMINAL)
    detector = FaultDetector(load_fdi_config(), NOMINAL)
    hover = sim.motor_command
    wrench = HOVER
    reasons = []
    for k in range(45):
        sample = sim.sensors()
        if k != 30:                                    # sample 30 is lost before the EKF
            est = ekf.update(sample, sample.rotor_speeds)
            out = detector.update(est, wrench if k else None, step=k,
                                  wrench_step=k - 1 if k else None)
            reasons.append(detector.last_timing)
        sim.step(hover)
    assert reasons.count('gap 2 steps') == 1 and detector.timing_skips == 1
    assert not out.any_detected
    assert np.all(np.isfinite(detector.last_residual))     # tested again after the gap


@pytest.mark.parametrize('kind', ['lost odom', 'lost wrench', 'duplicate'])
def test_a_30pct_fault_right_after_a_skipped_sample_is_detected_within_2_samples(kind):
    wrenches = [HOVER] * 40
    rates = _fly(wrenches, loss_from=21, loss=0.3, motor=0)   # first shows in rates[22]
    detector = FaultDetector(CONFIG, NOMINAL)
    _feed(detector, rates, wrenches, range(20))
    if kind == 'lost odom':
        _feed(detector, rates, wrenches, [21])                  # odom(20) never came
    elif kind == 'lost wrench':
        _feed(detector, rates, wrenches, [20, 21], [19, 19])    # wrench(20) never came
    else:
        _feed(detector, rates, wrenches, [20, 21, 21])
    assert detector.timing_skips == 1
    detected_at = []
    for k in (22, 23):
        out = _feed(detector, rates, wrenches, [k])
        detected_at.append(out.detected_at[0])
    assert out.detected[0] and not out.detected[1:].any()
    assert detected_at[0] == pytest.approx(22 * TS)             # the first sample after it
    np.testing.assert_allclose(out.effectiveness[0], 0.70, atol=0.01)


def _lost_step(wrenches: list[Wrench], lost: int) -> list[Wrench]:
    """What the motors flew when the estimator lost step ``lost``: command lost-1 held."""
    flown = list(wrenches)
    flown[lost] = wrenches[lost - 1]
    return flown


def _feed_around_a_lost_step(detector, rates, wrenches, lost: int, end: int):
    """odom(lost) and wrench(lost) never come; odom(lost+1) brings wrench(lost-1)."""
    _feed(detector, rates, wrenches, range(lost))
    out = _feed(detector, rates, wrenches, [lost + 1], [lost - 1])
    residual, threshold = detector.last_residual[:2], detector.last_threshold
    out = _feed(detector, rates, wrenches, range(lost + 2, end)) or out
    return out, residual, threshold


def test_the_step_the_estimator_lost_is_tested_over_two_steps_on_the_held_command():
    wrenches = _manoeuvre(40)
    flown = _lost_step(wrenches, 20)
    rates = _fly(flown)
    detector = FaultDetector(CONFIG, NOMINAL)
    out, residual, _ = _feed_around_a_lost_step(detector, rates, flown, 20, 40)
    # The rates follow the held command exactly: the 2-step residual is rounding only.
    np.testing.assert_allclose(residual, 0.0, atol=1e-9)
    assert detector.held_tests == 1 and detector.timing_skips == 0
    assert not out.any_detected
    # Afterwards the lag state goes on as after a skip (the step a hole filled from both
    # sides, not the guess): within 1e-3 of the threshold's 3.5e-2 rad/s.
    assert np.all(np.abs(detector.last_residual[:2]) < 1e-3)


def test_a_fault_in_the_lost_step_is_detected_at_the_next_sample_and_sized_after():
    hover = [HOVER] * 40
    rates = _fly(hover, loss_from=20, loss=0.3, motor=0)      # shows first in rates[21]
    detector = FaultDetector(CONFIG, NOMINAL)
    out, _, _ = _feed_around_a_lost_step(detector, rates, hover, 20, 23)
    assert out.detected[0] and not out.detected[1:].any()
    assert out.detected_at[0] == pytest.approx(21 * TS)
    # The 2-step sample alone gives half (the loss was in one of its two steps); the
    # next one-step sample gives all of it and the larger is kept.
    np.testing.assert_allclose(out.effectiveness[0], 0.70, atol=0.01)


def test_an_unseen_command_in_the_lost_step_stays_inside_the_widened_threshold():
    """odom(20) and wrench(20) both lost on the way to the FDI, the motors flew wrench(20)."""
    wrenches = _manoeuvre(40)                                  # rates up to 20 deg/s
    rates = _fly(wrenches)
    detector = FaultDetector(CONFIG, NOMINAL)
    out, residual, threshold = _feed_around_a_lost_step(detector, rates, wrenches, 20, 40)
    assert detector.held_tests == 1
    assert np.all(np.abs(residual) > 1e-4)                     # the held guess is wrong ...
    assert np.all(np.abs(residual) < threshold)                # ... within its allowance
    assert not out.any_detected


def _marginal_jump(wrenches, rates, k: int) -> tuple[float, float]:
    """A roll-rate jump [rad/s] at sample k just beyond the hold_steps threshold.

    Beyond the widened threshold by half of its widening (the part that the hold
    allowance adds over the plain threshold), so it is within the widening again.
    """
    widened = FaultDetector(FdiConfig(settle_samples=0, hold_steps=2), NOMINAL)
    plain = FaultDetector(CONFIG, NOMINAL)
    _feed(widened, rates, wrenches, range(k + 1))
    _feed(plain, rates, wrenches, range(k + 1))
    threshold, base = widened.last_threshold[0], plain.last_threshold[0]
    assert threshold > base + 1e-3                      # the commands move: a widening
    return -(threshold + 0.5 * (threshold - base)), threshold


def test_a_marginal_residual_resting_on_the_command_bounds_needs_a_second_sample():
    """Beyond the threshold by less than the widening: a transient is never reported."""
    wrenches = _manoeuvre(40, amplitude=0.1)
    rates = _fly(wrenches)
    jump, threshold = _marginal_jump(wrenches, rates, 30)
    # A one-sample rate step (what an unseen command's error does): candidate, dropped.
    stepped = [r + (np.array([jump, 0.0, 0.0]) if k >= 30 else 0.0)
               for k, r in enumerate(rates)]
    detector = FaultDetector(FdiConfig(settle_samples=0, hold_steps=2), NOMINAL)
    _feed(detector, stepped, wrenches, range(31))
    assert abs(detector.last_residual[0]) > detector.last_threshold[0]     # beyond it
    out = _feed(detector, stepped, wrenches, range(31, 40))
    assert not out.any_detected
    # A loss leaves its residual sample after sample: confirmed by the next one, reported
    # then (motor 2: a negative roll residual).
    ramp = [r + (np.array([jump * (2 * (k - 30) + 1 if k > 30 else 1), 0.0, 0.0])
                 if k >= 30 else 0.0) for k, r in enumerate(rates)]
    detector = FaultDetector(FdiConfig(settle_samples=0, hold_steps=2), NOMINAL)
    assert not _feed(detector, ramp, wrenches, range(31)).any_detected
    out = _feed(detector, ramp, wrenches, [31])
    assert out.detected[1] and out.detected_at[1] == pytest.approx(31 * TS)


def test_stamps_change_nothing_for_a_continuous_stream():
    """Consecutive steps and paired wrenches: the same numbers as without stamps."""
    wrenches = _manoeuvre(40, amplitude=0.05)
    rates = _fly(wrenches, loss_from=30, loss=0.4, motor=2)
    plain, stamped = FaultDetector(CONFIG, NOMINAL), FaultDetector(CONFIG, NOMINAL)
    for k in range(40):
        a = _feed(plain, rates, wrenches, [k], stamps=False)
        b = _feed(stamped, rates, wrenches, [k])
        np.testing.assert_array_equal(plain.last_residual, stamped.last_residual)
        np.testing.assert_array_equal(plain.last_threshold, stamped.last_threshold)
        np.testing.assert_array_equal(a.effectiveness, b.effectiveness)
    assert b.detected[2]


def test_hold_steps_widen_the_threshold_only_while_the_commands_move():
    config = FdiConfig(settle_samples=0, hold_steps=2)
    detector = FaultDetector(config, NOMINAL)
    hover = [HOVER] * 10
    _feed(detector, _fly(hover), hover, range(10))
    np.testing.assert_array_equal(detector.last_threshold, [config.p_threshold,
                                                            config.q_threshold])
    wrenches = _manoeuvre(30)
    rates = _fly(wrenches)
    detector = FaultDetector(config, NOMINAL)
    out = _feed(detector, rates, wrenches, range(30))
    assert np.all(detector.last_threshold > [config.p_threshold, config.q_threshold])
    assert not out.any_detected
    with pytest.raises(ValueError):
        FdiConfig(hold_steps=-1)


def test_bad_stamps_raise_and_change_nothing():
    detector = FaultDetector(CONFIG, NOMINAL)
    with pytest.raises(ValueError):
        detector.update(_est(0, np.zeros(3)), HOVER, step=0.5)
    with pytest.raises(ValueError):
        detector.update(_est(0, np.zeros(3)), HOVER, wrench_step=-1)
    assert detector.timing_skips == 0


# --- transport faults --------------------------------------------------------------------

def _deliveries(seed: int, config: TransportFaultConfig, n: int = 300):
    channel = TransportChannel(config, np.random.default_rng(seed), ticks_per_step=8)
    kinds = [channel.send(8 * k, k) for k in range(n)]
    out = [(d.due, d.message) for d in channel.receive(8 * (n + 4))]
    return kinds, out, channel.counts


def test_the_transport_channel_repeats_for_a_seed():
    config = TransportFaultConfig(0.2)
    assert _deliveries(7, config) == _deliveries(7, config)
    assert _deliveries(7, config)[0] != _deliveries(8, config)[0]
    kinds, out, counts = _deliveries(7, config)
    assert counts['sent'] == 300 and 0 < counts['drop'] and 0 < counts['duplicate']
    assert len(out) == 300 - counts['drop'] + counts['duplicate']
    for k, kind in enumerate(kinds):
        dues = [due for due, message in out if message == k]
        if kind == 'ok':
            assert dues == [8 * k]
        elif kind == 'drop':
            assert dues == []
        elif kind == 'delay':
            assert len(dues) == 1 and 8 <= dues[0] - 8 * k <= 24
        else:
            assert len(dues) == 2 and 8 * k in dues and max(dues) - 8 * k <= 24


def test_a_clean_channel_delivers_everything_at_once_in_order():
    channel = TransportChannel(TransportFaultConfig(), np.random.default_rng(1))
    for k in range(5):
        assert channel.send(k, k) == 'ok'
        assert [d.message for d in channel.receive(k)] == [k]
    assert channel.pending == 0
    with pytest.raises(ValueError):
        TransportFaultConfig(1.5)


# --- realtime loop -----------------------------------------------------------------------

def _realtime(probability: float, seed: int = 5):
    return RealtimeLoop(SimConfig(initial_position=HOVER_POSITION, seed=seed),
                        transport=TransportFaultConfig(probability), transport_seed=seed,
                        airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                        estimator=Estimator(load_ekf_config(), NOMINAL),
                        fault_detector=FaultDetector(load_fdi_config(), NOMINAL),
                        setpoint_fn=aggressive_setpoint(seed, step_period=0.1))


def test_the_realtime_loop_without_faults_is_the_lockstep_loop_to_the_bit():
    lockstep = ClosedLoop(SimConfig(initial_position=HOVER_POSITION, seed=5),
                          airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                          estimator=Estimator(load_ekf_config(), NOMINAL),
                          fault_detector=FaultDetector(load_fdi_config(), NOMINAL),
                          setpoint_fn=aggressive_setpoint(5, step_period=0.1)).run(0.3)
    realtime = _realtime(0.0).run(0.3)
    for name in ('position', 'est_body_rates', 'wrench', 'motor_command', 'sp_position'):
        np.testing.assert_array_equal(getattr(realtime, name), getattr(lockstep, name))


def test_the_realtime_loop_with_transport_faults_repeats_for_a_seed():
    a, b = _realtime(0.2), _realtime(0.2)
    log_a, log_b = a.run(0.3), b.run(0.3)
    np.testing.assert_array_equal(log_a.motor_command, log_b.motor_command)
    assert a.transport_counts == b.transport_counts and a.transport_counts['drop'] > 0
    assert a.fault_detector.timing_skips == b.fault_detector.timing_skips > 0
    a.reset()                                          # a new episode repeats the faults
    np.testing.assert_array_equal(a.run(0.3).motor_command, log_a.motor_command)
