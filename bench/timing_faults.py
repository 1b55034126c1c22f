"""FDI under transport timing faults: the realtime-semantics headless loop (issue 15, point 4).

core/realtime_loop.RealtimeLoop runs the graph's cores as the nodes do in realtime mode
(compute on arrival with the secondary inputs at hand, the simulator on its newest motor
command), with every per-step message of every link passed through a seeded
core/transport_faults channel that drops it, delays it by 1-3 steps or duplicates it with
probability p. The FDI gets the step stamps of odom and wrench (its continuity check),
hold_steps = 3 (a lost or late motor command leaves the motors on an older one) and every
/sim/motor_speeds message that its own link delivers (the residual on the measured rotor
speeds, docs/fdi.md).

* Fault-free flights at p = 1, 5 and 20 % (all links at once): hover for 2 s, then the
  aggressive manoeuvre of the FDI campaign (circle, altitude oscillation, heading rate,
  random 2 m setpoint steps every 2 s), sensor noise on. Target: no false alarm.
* At 5 %: a loss of 15, 30, 50 or 100 % on each motor at several fault times, at hover and
  on the FDI campaign's manoeuvre (circle, altitude oscillation, heading rate: the paper's
  scenario type). Targets: isolation 1.0, detection delay <= 30 ms (detected_at - fault
  time, stamps). The same faults in the aggressive part of the fault-free flights are
  reported apart (``aggressive_*``), as the campaign reports its off-grid runs.
* For comparison, at 5 % on the first flights: the FDI as before (no stamps, hold_steps
  0), with stamps but hold_steps 0, and the shipped FDI with the ekf taking the imu before
  the other sensor messages of its step (what the ekf node's subscription order does when
  they arrive together; by default the loop hands it the secondaries first), the shipped
  FDI without the measured rotor speeds (the detector of the last session), and with
  rotor-speed noise of 1 rad/s in the simulator and in the FDI's threshold.

The last line printed is one JSON object (runs, false_alarms, detect_delay_max_ms_5pct,
isolation_5pct, timing_skips, wall_s and details).

    .venv/bin/python bench/timing_faults.py                    # full bench
    .venv/bin/python bench/timing_faults.py --flights 10 --compare 5 --jobs 1   # quick look
    .venv/bin/python bench/timing_faults.py --only 50619 --jobs 1    # one run of the list
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import json
import math
import os
import sys
import time

# Small-matrix filter arithmetic: BLAS worker threads only contend.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

import multiprocessing  # noqa: E402

import numpy as np  # noqa: E402

from quadftc_ros.core.airframe import default_config_dir, load_airframe  # noqa: E402
from quadftc_ros.core.ekf import Estimator, load_ekf_config  # noqa: E402
from quadftc_ros.core.fdi import FaultDetector, load_fdi_config  # noqa: E402
from quadftc_ros.core.fdi_calibration import (  # noqa: E402
    HOVER_POSITION,
    aggressive_setpoint,
    hover_setpoint,
    manoeuvre_setpoint,
)
from quadftc_ros.core.realtime_loop import RealtimeLoop  # noqa: E402
from quadftc_ros.core.sensors import SensorNoiseConfig  # noqa: E402
from quadftc_ros.core.simulator import FaultEvent, SimConfig  # noqa: E402
from quadftc_ros.core.transport_faults import TransportFaultConfig  # noqa: E402

RATES = (0.01, 0.05, 0.20)
LOSSES = (0.15, 0.3, 0.5, 1.0)
TS = 0.01
HOVER_S = 2.0       # [s] hover before the manoeuvre
FLIGHT_S = 6.0      # [s] each fault-free flight
AFTER_S = 0.3       # [s] flown after a fault
#: Comparison flights at 5 %: (name, stamps, hold_steps (None: the shipped one), imu first,
#: measured rotor speeds at the FDI, their noise sigma [rad/s]).
VARIANTS = (('no stamps, hold_steps 0', False, 0, False, False, 0.0),
            ('stamps, hold_steps 0', True, 0, False, False, 0.0),
            ('shipped, ekf takes the imu first', True, None, True, True, 0.0),
            ('shipped without measured rotor speeds', True, None, False, False, 0.0),
            ('shipped, rotor speed noise 1 rad/s', True, None, False, True, 1.0))


class _Profile:
    """Hover, then the aggressive manoeuvre started at the hover point."""

    def __init__(self, seed: int) -> None:
        self._hover = hover_setpoint()
        self._manoeuvre = aggressive_setpoint(seed, step_period=2.0)

    def __call__(self, t: float):
        if t < HOVER_S:
            return self._hover(t)
        sp = self._manoeuvre(t - HOVER_S)
        sp.t = t
        return sp


def _setpoints(job: dict):
    """The setpoint function of a job's profile: 'nominal', 'hover' or 'manoeuvre'."""
    if job['profile'] == 'hover':
        return hover_setpoint()
    if job['profile'] == 'manoeuvre':
        return manoeuvre_setpoint
    return _Profile(job['seed'])


def _reason_kind(reason: str) -> str:
    """'gap', 'wrench', 'no wrench', 'duplicate' or 'late' from FaultDetector.last_timing."""
    if reason.startswith('no wrench'):
        return 'no wrench'
    return reason.split(' ')[0].rstrip(':')


class _Watched(FaultDetector):
    """The detector, counting skip reasons and the closest approach to a detection."""

    def reset(self) -> None:
        super().reset()
        self.reasons: collections.Counter = collections.Counter()
        self.margin = 0.0  # largest |residual| / threshold of an armed test before any alarm
        self.tests = 0

    def update(self, est, previous_wrench, **stamps):
        skips = self.timing_skips
        fault = super().update(est, previous_wrench, **stamps)
        if self.timing_skips > skips:
            self.reasons[_reason_kind(self.last_timing)] += 1
        residual = self.last_residual[:2]
        if not np.all(np.isfinite(residual)):
            return fault  # not tested
        self.tests += 1
        if self.tests > self.config.settle_samples \
                and not np.any(fault.detected & (fault.detected_at < est.t)):
            self.margin = max(self.margin, float(np.max(np.abs(residual)
                                                        / self.last_threshold)))
        return fault


def _flight(job: dict) -> dict:
    """One flight: ``job`` has rate, seed, duration, fault (or None), stamps, hold."""
    config_dir = default_config_dir()
    nominal = load_airframe(config_dir / 'airframe.yaml', 'nominal')
    truth = load_airframe(config_dir / 'airframe.yaml', 'truth')
    fdi_config = dataclasses.replace(load_fdi_config(config_dir / 'fdi.yaml'),
                                     hold_steps=job['hold'], speed_noise_std=job['noise'])
    detector = _Watched(fdi_config, nominal)
    faults = [] if job['fault'] is None else [FaultEvent(t=job['fault'][2],
                                                         motor_index=job['fault'][0],
                                                         loss=job['fault'][1])]
    loop = RealtimeLoop(SimConfig(initial_position=HOVER_POSITION, seed=job['seed'],
                                  fault_schedule=faults,
                                  noise=SensorNoiseConfig(rotor_speed_std=job['noise'])),
                        transport=TransportFaultConfig(job['rate']),
                        transport_seed=100_000 + job['seed'], fdi_stamps=job['stamps'],
                        fdi_speeds=job['speeds'],
                        primary_first=job['primary_first'],
                        airframe_truth=truth, airframe_nominal=nominal,
                        estimator=Estimator(load_ekf_config(config_dir / 'ekf.yaml'), nominal),
                        fault_detector=detector, setpoint_fn=_setpoints(job))
    loop.run(job['duration'])
    fault = loop.last_fault
    detected = np.flatnonzero(fault.detected)
    first = int(detected[np.argmin(fault.detected_at[detected])]) if detected.size else -1
    counts = loop.transport_counts
    return {**job, 'detected': [int(m) for m in detected], 'first': first,
            'detected_at': float(fault.detected_at[first]) if first >= 0 else math.nan,
            'skips': detector.timing_skips, 'reasons': dict(detector.reasons),
            'measured': detector.measured_tests,
            'margin': detector.margin, 'tests': detector.tests,
            'faults': counts['drop'] + counts['delay'] + counts['duplicate'],
            'messages': counts['sent']}


def _jobs(args) -> list[dict]:
    jobs = []
    base = dict(fault=None, stamps=True, hold=args.hold_steps, primary_first=False,
                duration=FLIGHT_S, profile='nominal', speeds=True, noise=0.0)
    for r, rate in enumerate(RATES):
        for i in range(args.flights):
            jobs.append({**base, 'group': 'nominal', 'rate': rate,
                         'seed': 10_000 * (r + 1) + i})
    rng = np.random.default_rng(args.seed)
    for group, profile, (low, high) in (('fault', 'hover', (1.0, 4.0)),
                                        ('fault', 'manoeuvre', (2.0, 5.5)),
                                        ('aggressive', 'nominal', (HOVER_S + 0.5, 5.7))):
        for motor in range(4):
            for loss in LOSSES:
                # Fault times on the sample grid (as the campaign's).
                for k in rng.integers(round(low / TS), round(high / TS), size=args.times):
                    t_fault = round(int(k) * TS, 2)
                    jobs.append({**base, 'group': group, 'rate': 0.05, 'profile': profile,
                                 'seed': 50_000 + len(jobs), 'fault': (motor, loss, t_fault),
                                 'duration': t_fault + AFTER_S})
    for variant, stamps, hold, imu_first, speeds, noise in VARIANTS:
        for i in range(args.compare):
            jobs.append({**base, 'group': variant, 'rate': 0.05, 'stamps': stamps,
                         'hold': args.hold_steps if hold is None else hold,
                         'primary_first': imu_first, 'speeds': speeds, 'noise': noise,
                         'seed': 20_000 + i})
    return jobs


def _fault_figures(faults: list[dict], prefix: str) -> dict:
    """Isolation and delays of fault runs at 5 % (keys prefixed with ``prefix``)."""
    delays, correct = [], []
    for r in faults:
        motor, loss, t_fault = r['fault']
        delay = r['detected_at'] - t_fault
        ok = r['detected'] == [motor] and delay > 0.0
        correct.append(ok)
        if ok:
            delays.append(delay)
        print(f'{"ok    " if ok else "FAILED"} {r["profile"]:9} m{motor + 1} f={loss:.2f} '
              f't={t_fault:4.2f} detected {[m + 1 for m in r["detected"]]} delay '
              f'{1e3 * delay:5.1f} ms skips {r["skips"]}', file=sys.stderr)
    return {
        f'{prefix}fault_runs_5pct': len(faults),
        f'{prefix}isolation_5pct': round(float(np.mean(correct)), 4) if faults else None,
        f'{prefix}detect_delay_max_ms_5pct': round(1e3 * max(delays), 1) if delays else None,
        f'{prefix}detect_delay_mean_ms_5pct':
            round(1e3 * float(np.mean(delays)), 1) if delays else None,
        f'{prefix}detect_delays_ms_5pct': dict(sorted(collections.Counter(
            round(1e3 * d) for d in delays).items())),
        f'{prefix}fault_timing_skips_5pct': sum(r['skips'] for r in faults),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--flights', type=int, default=200, help='fault-free flights per rate')
    parser.add_argument('--times', type=int, default=2,
                        help='fault times per motor, loss and phase (hover, manoeuvre)')
    parser.add_argument('--compare', type=int, default=30,
                        help='flights of each comparison variant at 5 %%')
    parser.add_argument('--jobs', type=int, default=2, help='worker processes (results do '
                        'not depend on it)')
    parser.add_argument('--seed', type=int, default=2024, help='seed of the fault times')
    parser.add_argument('--hold-steps', type=int, default=3,
                        help='FdiConfig.hold_steps of the realtime FDI')
    parser.add_argument('--only', type=int, nargs='+', metavar='SEED',
                        help='run only the jobs with these seeds (of the full job list, so '
                        'a seed is the same run as in the full bench), e.g. --only 50619')
    args = parser.parse_args(argv)
    started = time.monotonic()
    jobs = _jobs(args)
    if args.only:
        jobs = [job for job in jobs if job['seed'] in set(args.only)]
        if not jobs:
            parser.error(f'no job has a seed in {args.only}')
    if args.jobs > 1:
        with multiprocessing.Pool(args.jobs) as pool:
            results = pool.map(_flight, jobs, chunksize=4)
    else:
        results = [_flight(job) for job in jobs]
    wall = time.monotonic() - started

    def pick(group: str, rate: float | None = None) -> list[dict]:
        return [r for r in results if r['group'] == group and (rate is None or
                                                               r['rate'] == rate)]

    result: dict = {'runs': len(results), 'false_alarms': {}, 'timing_skips': {},
                    'measured_tests': {},
                    'skip_reasons': {}, 'margin_max': {}, 'link_faults': {}}
    for rate in RATES:
        key = f'{round(100 * rate)}pct'
        flights = pick('nominal', rate)
        alarms = [r for r in flights if r['detected']]
        for r in alarms:
            print(f'FALSE ALARM at {key}: seed {r["seed"]} motor {r["first"] + 1} at '
                  f'{r["detected_at"]:.2f} s', file=sys.stderr)
        reasons = collections.Counter()
        for r in flights:
            reasons.update(r['reasons'])
        result['false_alarms'][key] = len(alarms)
        result['timing_skips'][key] = sum(r['skips'] for r in flights)
        result['measured_tests'][key] = sum(r['measured'] for r in flights)
        result['skip_reasons'][key] = dict(sorted(reasons.items()))
        result['margin_max'][key] = round(max((r['margin'] for r in flights), default=0.0), 3)
        result['link_faults'][key] = (f'{sum(r["faults"] for r in flights)} of '
                                      f'{sum(r["messages"] for r in flights)} messages')
        print(f'{key}: {len(flights)} flights of {FLIGHT_S} s, false alarms {len(alarms)}, '
              f'timing skips {result["timing_skips"][key]} {result["skip_reasons"][key]}, '
              f'largest residual/threshold {result["margin_max"][key]}', file=sys.stderr)
    result['false_alarms']['total'] = sum(result['false_alarms'][f'{round(100 * r)}pct']
                                          for r in RATES)
    result['timing_skips']['total'] = sum(result['timing_skips'][f'{round(100 * r)}pct']
                                          for r in RATES)
    result['nominal_flights_per_rate'] = args.flights
    result['nominal_flight_s'] = FLIGHT_S
    for group, prefix in (('fault', ''), ('aggressive', 'aggressive_')):
        result.update(_fault_figures(pick(group), prefix))
    result['comparison_5pct'] = {}
    for variant, *_ in VARIANTS:
        flights = pick(variant)
        if flights:
            result['comparison_5pct'][variant] = (
                f'{sum(1 for r in flights if r["detected"])} false alarms in '
                f'{len(flights)} flights, largest residual/threshold '
                f'{max(r["margin"] for r in flights):.3f}')
    result['wall_s'] = round(wall, 1)
    result['jobs'] = args.jobs
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
