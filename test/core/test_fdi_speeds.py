"""FDI on the measured rotor speeds (core/fdi.py add_rotor_speeds; docs/fdi.md).

Synthetic streams: the motors fly commands through the nominal motor lag (Eq 5), the body
rates follow their thrusts exactly, and the measured speeds are the lag's speeds at the
sample times. The wrench stream the detector gets may differ from what was flown (held,
lost or unseen commands), as in realtime mode.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quadftc_ros.core.airframe import load_airframe
from quadftc_ros.core.ekf import Estimator, load_ekf_config
from quadftc_ros.core.fdi import FaultDetector, FdiConfig, load_fdi_config
from quadftc_ros.core.fdi_calibration import HOVER_POSITION
from quadftc_ros.core.motors import lag_mean_square
from quadftc_ros.core.realtime_loop import RealtimeLoop
from quadftc_ros.core.rotors import thrusts_from_wrench, wrench_from_thrusts
from quadftc_ros.core.simulator import FaultEvent, SimConfig, Simulator
from quadftc_ros.core.transport_faults import TransportFaultConfig
from quadftc_ros.core.types import EstimatedState, Wrench

NOMINAL = load_airframe(section='nominal')
TRUTH = load_airframe(section='truth')
TS = 0.01
INERTIA = np.array(NOMINAL.inertia)
HOVER = Wrench(t=0.0, thrust=NOMINAL.weight, torque=np.zeros(3))
#: Realtime settings (hold_steps 3, as the node and the bench), armed at once.
REALTIME = FdiConfig(settle_samples=0, hold_steps=3)


def _est(k: int, rates) -> EstimatedState:
    rates = np.asarray(rates, dtype=float)
    return EstimatedState(t=k * TS, position=np.zeros(3), velocity=np.zeros(3),
                          euler=np.zeros(3), euler_rates=rates.copy(), body_rates=rates.copy())


def _speeds(wrench: Wrench) -> np.ndarray:
    thrusts = thrusts_from_wrench(NOMINAL, [wrench.thrust, *wrench.torque])
    speeds = np.sqrt(np.maximum(thrusts, 0.0) / NOMINAL.thrust_coefficient)
    return np.clip(speeds, NOMINAL.motor_speed_min, NOMINAL.motor_speed_max)


def _fly(flown: list[Wrench], loss_from: int | None = None, loss: float = 0.0,
         motor: int = 0) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Body rates and rotor speeds at steps 0..n, step k flying flown[k] through the lag.

    With ``loss_from`` the motor loses ``loss`` of its thrust from that step on (its speed
    is unchanged: the simulator's fault scales the thrust).
    """
    b, w0 = NOMINAL.thrust_coefficient, NOMINAL.motor_bandwidth
    speed = _speeds(flown[0])
    omega = np.zeros(3)
    rates, speeds = [omega], [speed]
    for k, wrench in enumerate(flown):
        target = _speeds(wrench)
        thrusts = b * lag_mean_square(target, speed - target, TS, w0)
        if loss_from is not None and k >= loss_from:
            thrusts[motor] *= 1.0 - loss
        torque = wrench_from_thrusts(NOMINAL, thrusts)[1:]
        omega = omega + TS * (torque - np.cross(omega, INERTIA * omega)) / INERTIA
        speed = target + (speed - target) * math.exp(-w0 * TS)
        rates.append(omega)
        speeds.append(speed)
    return rates, speeds


def _manoeuvre(n: int, amplitude: float = 0.2) -> list[Wrench]:
    """Roll and pitch torques that change a lot from step to step [N m]."""
    return [Wrench(t=k * TS, thrust=NOMINAL.weight,
                   torque=amplitude * np.array([math.sin(0.9 * k), math.cos(0.7 * k), 0.0]))
            for k in range(n)]


def _feed(detector, rates, wrenches, pairs, speeds=None):
    """update(odom(k), wrench(j)) for each (k, j) of ``pairs`` (j None: no wrench).

    ``speeds`` (by step) are filed up to step k before each update, as the node files
    every /sim/motor_speeds on arrival; a step missing from it never came.
    """
    out = None
    filed = set()
    for k, j in pairs:
        if speeds is not None:
            for s in sorted(speeds):
                if s <= k and s not in filed:
                    detector.add_rotor_speeds(s, speeds[s])
                    filed.add(s)
        wrench = wrenches[j] if j is not None and j >= 0 else None
        out = detector.update(_est(k, rates[k]), wrench, step=k,
                              wrench_step=None if wrench is None else j)
    return out


def _pattern_50619() -> list[tuple[int, int | None]]:
    """The bench's slowest run before this change (seed 50619, motor 3, 30 % at 1.50 s).

    odom(151) came with wrench(149) (wrench(150) lost), odom(152) was lost and odom(153)
    came with wrench(149) again; from 154 on the stream is clean.
    """
    return [(k, k - 1) for k in range(151)] + [(151, 149), (153, 149)] + \
        [(k, k - 1) for k in range(154, 160)]


def test_the_seed_50619_pattern_is_detected_within_30_ms_on_measured_speeds():
    hover = [HOVER] * 170
    rates, speeds = _fly(hover, loss_from=150, loss=0.3, motor=2)   # shows in rates[151]
    by_step = dict(enumerate(speeds))
    detector = FaultDetector(REALTIME, NOMINAL)
    out = _feed(detector, rates, hover, _pattern_50619(), by_step)
    assert out.detected[2] and not out.detected[[0, 1, 3]].any()
    delay = out.detected_at[2] - 1.50
    assert delay <= 0.030 + 1e-9                       # target: <= 30 ms at 5 %
    assert out.detected_at[2] == pytest.approx(1.51)   # the first sample that shows it
    np.testing.assert_allclose(out.effectiveness[2], 0.70, atol=0.01)
    assert detector.timing_skips == 0 and detector.measured_tests > 0
    # Without the speeds both mispaired samples are skipped: found at 154 (40 ms).
    blind = FaultDetector(REALTIME, NOMINAL)
    out = _feed(blind, rates, hover, _pattern_50619())
    assert out.detected_at[2] == pytest.approx(1.54) and blind.timing_skips == 2


def test_held_and_unseen_commands_with_measured_speeds_leave_no_residual():
    """The motors fly other commands than the wrench stream says: no false alarm."""
    sent = _manoeuvre(80)                                 # rates up to ~20 deg/s
    flown = list(sent)
    for k in (20, 21, 40, 55, 56, 57):                    # commands lost: older one held
        flown[k] = flown[k - 1]
    flown[30] = Wrench(t=0.3, thrust=NOMINAL.weight,       # a spike the FDI never saw
                       torque=np.array([0.4, -0.4, 0.0]))
    rates, speeds = _fly(flown)
    by_step = dict(enumerate(speeds))
    pairs = [(k, k - 1) for k in range(30)] + [(31, 29)] + [(k, k - 1) for k in range(32, 80)]
    detector = FaultDetector(REALTIME, NOMINAL)
    residuals = []
    for pair in pairs:
        out = _feed(detector, rates, sent, [pair], by_step)
        residuals.append(detector.last_residual[:2])
    assert not out.any_detected and detector.timing_skips == 0
    np.testing.assert_allclose(np.array(residuals[1:]), 0.0, atol=1e-9)   # exact model
    # The commands alone could not know: the same stream without the speeds is wrong by
    # more than the plain threshold somewhere (the test above is not trivially passed).
    blind = FaultDetector(FdiConfig(settle_samples=0), NOMINAL)
    worst = 0.0
    for pair in pairs:
        _feed(blind, rates, sent, [pair])
        if np.all(np.isfinite(blind.last_residual)):
            worst = max(worst, float(np.max(np.abs(blind.last_residual[:2]))))
    assert worst > REALTIME.p_threshold


def test_a_gap_of_two_steps_is_tested_on_measured_speeds():
    hover = [HOVER] * 40
    rates, speeds = _fly(hover, loss_from=20, loss=0.3, motor=0)     # shows in rates[21]
    pairs = [(k, k - 1) for k in range(20)] + [(21, 20), (22, 21), (23, 22)]   # odom(20) lost
    detector = FaultDetector(REALTIME, NOMINAL)
    out = _feed(detector, rates, hover, pairs, dict(enumerate(speeds)))
    assert out.detected[0] and out.detected_at[0] == pytest.approx(0.21)
    np.testing.assert_allclose(out.effectiveness[0], 0.70, atol=0.01)
    # A 4-step gap is longer than the measured test takes: skipped, as before.
    detector = FaultDetector(REALTIME, NOMINAL)
    _feed(detector, rates, hover, [(k, k - 1) for k in range(15)] + [(19, 18)],
          dict(enumerate(speeds)))
    assert detector.last_timing == 'gap 5 steps'


def test_lockstep_with_speeds_stays_on_the_commands_to_the_bit():
    """hold_steps 0 and clean pairs: the measured speeds change nothing."""
    wrenches = _manoeuvre(40, amplitude=0.05)
    rates, speeds = _fly(wrenches, loss_from=30, loss=0.4, motor=2)
    config = FdiConfig(settle_samples=0)
    plain, fed = FaultDetector(config, NOMINAL), FaultDetector(config, NOMINAL)
    for k in range(40):
        a = _feed(plain, rates, wrenches, [(k, k - 1)])
        b = _feed(fed, rates, wrenches, [(k, k - 1)], {k: speeds[k]})
        np.testing.assert_array_equal(plain.last_residual, fed.last_residual)
        np.testing.assert_array_equal(plain.last_threshold, fed.last_threshold)
        np.testing.assert_array_equal(a.effectiveness, b.effectiveness)
    assert b.detected[2] and fed.measured_tests == 0


def test_a_complete_loss_keeps_its_rotor_speed_and_is_found_in_one_sample():
    """A lost rotor spins on as commanded: its measured speed explains none of the loss.

    The simulator's loss scales the thrust (Eqs 9-10), not the speed.
    """
    fault = FaultEvent(t=0.50, motor_index=1, loss=1.0)
    sim = Simulator(SimConfig(initial_position=HOVER_POSITION, seed=3,
                              fault_schedule=[fault]), TRUTH)
    healthy = Simulator(SimConfig(initial_position=HOVER_POSITION, seed=3), TRUTH)
    ekf = Estimator(load_ekf_config(), NOMINAL)
    detector = FaultDetector(FdiConfig(settle_samples=20, hold_steps=3), NOMINAL)
    hover = sim.motor_command
    out = None
    for k in range(54):
        sample, reference = sim.sensors(), healthy.sensors()
        np.testing.assert_array_equal(sample.rotor_speeds, reference.rotor_speeds)
        est = ekf.update(sample, sample.rotor_speeds)
        detector.add_rotor_speeds(k, sample.rotor_speeds)
        out = detector.update(est, HOVER if k else None, step=k,
                              wrench_step=k - 1 if k else None)
        if k <= 50:
            assert not out.any_detected
        sim.step(hover)
        healthy.step(hover)
    assert out.detected[1] and not out.detected[[0, 2, 3]].any()
    assert out.detected_at[1] == pytest.approx(0.51)                 # one sample
    assert out.effectiveness[1] <= 0.03
    assert detector.measured_tests == 54 - 2      # from k = 2 on (speeds of k-2 .. k)


def test_speed_noise_widens_the_threshold_by_five_sigmas_of_its_effect():
    """The derived residual sigma (docs/fdi.md) against 3000 noisy hover samples, 10 %."""
    sigma = 2.0                                                      # [rad/s]
    config = FdiConfig(settle_samples=0, hold_steps=3, speed_noise_std=sigma)
    n = 3000
    hover = [HOVER] * n
    rates, speeds = _fly(hover)
    rng = np.random.default_rng(11)
    noisy = {k: s + sigma * rng.standard_normal(4) for k, s in enumerate(speeds)}
    detector = FaultDetector(config, NOMINAL)
    residuals, widening = [], None
    for k in range(n):
        out = _feed(detector, rates, hover, [(k, k - 1)], {k: noisy[k]})
        if detector.measured_tests and k > 2:
            residuals.append(detector.last_residual[:2])
            plain = np.array([config.p_threshold, config.q_threshold])
            widening = detector.last_threshold - plain                # guard >= 0 on top
    assert not out.any_detected
    measured_std = np.std(np.array(residuals), axis=0)
    # The guard (command change of the recovered commands) only adds; the noise part:
    reference = FaultDetector(config, NOMINAL)
    derived = reference._speed_noise_widening([speeds[0]] * 3, 1) / 5.0
    np.testing.assert_allclose(measured_std, derived, rtol=0.10)
    assert np.all(widening >= 5.0 * derived - 1e-12)
    # Roughly 0.16 deg/s of residual per rad/s of speed noise at hover (docs/fdi.md).
    np.testing.assert_allclose(np.degrees(derived) / sigma, [0.159, 0.153], rtol=0.03)


def test_bad_rotor_speeds_raise_and_change_nothing():
    detector = FaultDetector(REALTIME, NOMINAL)
    good = _speeds(HOVER)
    for step, speeds in ((0.5, good), (1, good[:3]), (1, [np.nan] * 4), (1, -good),
                         ('x', good)):
        with pytest.raises(ValueError):
            detector.add_rotor_speeds(step, speeds)
    assert detector._speeds == {}
    with pytest.raises(ValueError):
        FdiConfig(speed_noise_std=-1.0)


def test_the_realtime_loop_feeds_the_fdi_every_measured_speed_it_gets():
    """Its own link (appended: the other links keep their faults) and the tests on it."""
    def loop(speeds: bool) -> RealtimeLoop:
        config = dataclasses.replace(load_fdi_config(), hold_steps=3)
        return RealtimeLoop(SimConfig(initial_position=HOVER_POSITION, seed=5),
                            transport=TransportFaultConfig(0.05), transport_seed=5,
                            fdi_speeds=speeds, airframe_truth=TRUTH, airframe_nominal=NOMINAL,
                            estimator=Estimator(load_ekf_config(), NOMINAL),
                            fault_detector=FaultDetector(config, NOMINAL))
    fed, blind = loop(True), loop(False)
    fed.run(0.5)
    blind.run(0.5)
    # 50 steps at 5 % on every link: most samples are tested on the measured speeds.
    assert fed.fault_detector.measured_tests >= 35 and blind.fault_detector.measured_tests == 0
    assert fed.fault_detector.timing_skips < blind.fault_detector.timing_skips
    for link in ('imu', 'ekf'), ('odom', 'fdi'), ('wrench', 'fdi'), ('motor_command', 'sim'):
        assert fed.links[link].counts == blind.links[link].counts    # same faults
    assert fed.links[('motor_speeds', 'fdi')].counts['sent'] == 50
