"""FDI campaign in wind on the headless closed loop (simulator core + EKF + FDI + NDI loops).

The flights of bench/fdi_campaign.py (core/fdi_calibration.py: the project's EKF and FDI,
the adaptive NDI rate loop, fault-aware mixing from fdi(k-1), sensor noise on, 2 m hover
or the paper-type manoeuvre), in wind (core/wind.py): a random mean wind of 0-5 m/s from a
random direction, Dryden turbulence of MIL-HDBK-1797 at low altitude, 1-cosine gusts, and
the rotors' first-order inflow correction (k_v = wind.S500_ROTOR_INFLOW).

* fault-free flights in light, moderate and severe turbulence, and in calm air with gusts
  (amplitude 1 m/s up to the moderate sigma_u at the flight altitude, 3.0 m/s at 2 m;
  duration 0.5-3 s, random directions, every 2-4 s), half hover, half manoeuvring;
* faulty flights in light and moderate turbulence: motors 1-4 in turn, losses uniform in
  10-50 %, fault times uniform on the sample grid, half hover, half manoeuvring.

The last line printed is one JSON object: false_alarms_light, false_alarms_moderate,
false_alarms_severe, false_alarms_gusts (fault-free flights with any motor flagged),
detect_delay_max_ms_moderate, isolation_moderate, magnitude_err_max_pp_moderate (faulty
flights in moderate turbulence with a loss >= 20 %), the same for light, the run counts and
the seeds. Deterministic: the same arguments give the same figures on any machine.

    .venv/bin/python bench/wind_campaign.py                 # small default (--runs 8)
    .venv/bin/python bench/wind_campaign.py --runs 200      # the issue's counts per level
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

# Small-matrix filter arithmetic: BLAS worker threads only contend (5x slower on 2 cores).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

import numpy as np  # noqa: E402

from quadftc_ros.core.closed_loop import ClosedLoop  # noqa: E402
from quadftc_ros.core.ekf import Estimator  # noqa: E402
from quadftc_ros.core.fdi import FaultDetector  # noqa: E402
from quadftc_ros.core.fdi_calibration import (  # noqa: E402
    HOVER_POSITION,
    _configs,
    hover_setpoint,
    manoeuvre_setpoint,
)
from quadftc_ros.core.simulator import FaultEvent, SimConfig  # noqa: E402
from quadftc_ros.core.wind import (  # noqa: E402
    S500_ROTOR_INFLOW,
    Gust,
    WindConfig,
    low_altitude_sigmas,
)

TS = 0.01
LEVELS = ('light', 'moderate', 'severe', 'gusts')


@dataclass(frozen=True)
class Flight:
    """One flight of the campaign (all it needs to be flown again)."""

    kind: str            # 'nominal' or 'fault'
    level: str           # 'light', 'moderate', 'severe' or 'gusts'
    seed: int
    manoeuvre: bool
    duration: float      # [s]
    wind: WindConfig
    motor: int = -1      # 0..3
    loss: float = 0.0
    t_fault: float = math.nan


def _wind(rng: np.random.Generator, level: str, duration: float) -> WindConfig:
    """A random mean wind (0-5 m/s, any direction) with the level's turbulence or gusts."""
    speed = float(rng.uniform(0.0, 5.0))
    direction = float(rng.uniform(0.0, 360.0))
    if level != 'gusts':
        return WindConfig(speed=speed, direction_deg=direction, turbulence=level,
                          rotor_inflow=S500_ROTOR_INFLOW)
    top = low_altitude_sigmas(HOVER_POSITION[2], 'moderate')[0]
    gusts, t = [], float(rng.uniform(1.0, 3.0))
    while t < duration - 0.5:
        gusts.append(Gust(t=round(t, 3), amplitude=float(rng.uniform(1.0, top)),
                          duration=float(rng.uniform(0.5, 3.0)),
                          direction_deg=float(rng.uniform(0.0, 360.0))))
        t += float(rng.uniform(2.0, 4.0))
    return WindConfig(speed=0.0, direction_deg=direction, gusts=tuple(gusts),
                      rotor_inflow=S500_ROTOR_INFLOW)


def plan(runs: int, fault_runs: int, duration: float, seed: int) -> list[Flight]:
    """The campaign's flights, drawn from one seeded generator."""
    rng = np.random.default_rng(seed)
    flights = []
    index = 0
    for level in LEVELS:
        for i in range(runs):
            index += 1
            flights.append(Flight('nominal', level, seed * 1000 + index, bool(i % 2),
                                  duration, _wind(rng, level, duration)))
    for level in ('light', 'moderate'):
        for i in range(fault_runs):
            index += 1
            manoeuvre = bool((i // 4) % 2)
            low, high = (4.0, 9.0) if manoeuvre else (2.0, 6.0)
            t_fault = round(int(rng.integers(round(low / TS), round(high / TS))) * TS, 2)
            flights.append(Flight('fault', level, seed * 1000 + index, manoeuvre,
                                  t_fault + 0.5, _wind(rng, level, t_fault + 0.5),
                                  motor=i % 4, loss=round(float(rng.uniform(0.1, 0.5)), 3),
                                  t_fault=t_fault))
    return flights


def fly(flight: Flight, legacy: bool = False) -> dict:
    """Fly one flight; the first detection (motor, time, effectiveness) and the final one.

    ``legacy``: the detector and estimator without their disturbance models (FDI
    ``disturbance_samples`` 0, EKF ``turbulence_floor_std`` out of reach): the still-air
    design, as it was before issue 21.
    """
    ekf_cfg, fdi_cfg, truth, nominal = _configs(None)
    if legacy:
        ekf_cfg = dataclasses.replace(ekf_cfg, turbulence_floor_std=1e3)
        fdi_cfg = dataclasses.replace(fdi_cfg, disturbance_samples=0)
    detector = FaultDetector(fdi_cfg, nominal)
    faults = [] if flight.kind == 'nominal' else [
        FaultEvent(t=flight.t_fault, motor_index=flight.motor, loss=flight.loss)]
    config = SimConfig(initial_position=HOVER_POSITION, seed=flight.seed,
                       fault_schedule=faults, wind=flight.wind)

    class Watched:
        last = None

        def reset(self) -> None:
            detector.reset()

        def update(self, est, previous_wrench):
            self.last = detector.update(est, previous_wrench)
            return self.last

    watched = Watched()
    loop = ClosedLoop(config, airframe_truth=truth, airframe_nominal=nominal,
                      estimator=Estimator(ekf_cfg, nominal), fault_detector=watched,
                      setpoint_fn=manoeuvre_setpoint if flight.manoeuvre else hover_setpoint())
    first = None
    residual_ratio = 0.0
    wind_max = 0.0
    for _ in range(int(round(flight.duration / TS))):
        loop.step()
        fault = watched.last
        wind_max = max(wind_max, float(np.linalg.norm(loop.sim.wind)))
        if first is None:
            ratio = detector.last_test_ratio   # the residual as tested / its threshold
            if math.isfinite(ratio):
                residual_ratio = max(residual_ratio, ratio)
            if fault.any_detected:
                flagged = np.flatnonzero(fault.detected)
                motor = int(flagged[np.argmin(fault.detected_at[flagged])])
                first = (motor, float(fault.detected_at[motor]))
    final = watched.last
    out = {'kind': flight.kind, 'level': flight.level, 'seed': flight.seed,
           'manoeuvre': flight.manoeuvre, 'motor': flight.motor, 'loss': flight.loss,
           't_fault': flight.t_fault, 'wind_speed': flight.wind.speed,
           'wind_max': round(wind_max, 2), 'ratio_before_alarm': round(residual_ratio, 3),
           'detected_motor': -1, 'detected_at': math.nan, 'effectiveness': math.nan,
           'flagged': int(np.count_nonzero(final.detected))}
    if first is not None:
        out.update(detected_motor=first[0], detected_at=first[1],
                   effectiveness=float(final.effectiveness[first[0]]))
    return out


def summarise(results: list[dict], min_loss: float = 0.2) -> dict:
    """The JSON figures of the issue from the flights' outcomes."""
    summary: dict = {}
    for level in LEVELS:
        nominal = [r for r in results if r['kind'] == 'nominal' and r['level'] == level]
        summary[f'false_alarms_{level}'] = sum(1 for r in nominal if r['flagged'])
        summary[f'runs_nominal_{level}'] = len(nominal)
        summary[f'ratio_max_nominal_{level}'] = max((r['ratio_before_alarm'] for r in nominal),
                                                    default=math.nan)
    for level in ('light', 'moderate'):
        faulty = [r for r in results if r['kind'] == 'fault' and r['level'] == level]
        big = [r for r in faulty if r['loss'] >= min_loss]
        right = [r for r in big if r['detected_motor'] == r['motor'] and r['flagged'] == 1
                 and r['detected_at'] > r['t_fault']]
        delays = [1e3 * (r['detected_at'] - r['t_fault']) for r in right]
        errors = [100.0 * abs(1.0 - r['effectiveness'] - r['loss']) for r in right]
        summary[f'runs_fault_{level}'] = len(faulty)
        summary[f'runs_fault_{level}_ge20'] = len(big)
        summary[f'isolation_{level}'] = round(len(right) / len(big), 4) if big else math.nan
        summary[f'detect_delay_max_ms_{level}'] = round(max(delays), 1) if delays else math.nan
        summary[f'magnitude_err_max_pp_{level}'] = round(max(errors), 2) if errors else math.nan
        small = [r for r in faulty if r['loss'] < min_loss]
        summary[f'false_alarms_before_fault_{level}'] = sum(
            1 for r in faulty if r['detected_motor'] >= 0 and r['detected_at'] <= r['t_fault'])
        summary[f'detected_below20_{level}'] = \
            f"{sum(1 for r in small if r['detected_motor'] == r['motor'])}/{len(small)}"
    return summary


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--runs', type=int, default=8,
                        help='fault-free flights per level (the issue: >= 200)')
    parser.add_argument('--fault-runs', type=int, default=None,
                        help='faulty flights per level (default: --runs)')
    parser.add_argument('--duration', type=float, default=20.0,
                        help='[s] each fault-free flight')
    parser.add_argument('--seed', type=int, default=21)
    parser.add_argument('--workers', type=int, default=1)
    parser.add_argument('--verbose', action='store_true', help='one line per flight (stderr)')
    parser.add_argument('--legacy', action='store_true',
                        help='FDI and EKF without their disturbance models (pre-issue-21)')
    args = parser.parse_args(argv)
    fault_runs = args.runs if args.fault_runs is None else args.fault_runs
    started = time.monotonic()
    flights = plan(args.runs, fault_runs, args.duration, args.seed)
    run = functools.partial(fly, legacy=args.legacy)
    if args.workers > 1:
        with ProcessPoolExecutor(args.workers) as pool:
            results = list(pool.map(run, flights, chunksize=1))
    else:
        results = [run(f) for f in flights]
    for r in results:
        bad = (r['kind'] == 'nominal' and r['flagged']) or (
            r['kind'] == 'fault' and r['detected_motor'] != r['motor'])
        if args.verbose or bad:
            print(('FAILED ' if bad else '') + json.dumps(r), file=sys.stderr)
    summary = summarise(results)
    summary.update(runs=len(results), seed=args.seed, duration_s=args.duration,
                   legacy=args.legacy,
                   wall_s=round(time.monotonic() - started, 1))
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
