"""FDI campaign on the headless closed loop (simulator core + EKF + FDI + adaptive NDI).

Fault runs: motors 1-4 x losses {10, 20, 30, 40, 50, 100} % x N random fault times (on the
sample grid, seeded), at hover and while manoeuvring (moving setpoints on a circle, a
constant heading rate, as the paper's scenarios), sensor noise on. Plus 5 % losses at hover
(must stay undetected), faults at continuous random times at hover (reported apart), and
M fault-free noisy flights with aggressive setpoint steps.

The last line printed is one JSON object with the fields of issue 3:
runs, detect_delay_max_ms_hover, detect_delay_max_ms_maneuver, isolation_accuracy,
magnitude_err_max_pp_hover, magnitude_err_max_pp_maneuver, nominal_flights, false_alarms,
table_vs_paper_max_rel_err (+ undetected_5pct and a few details).

    .venv/bin/python bench/fdi_campaign.py                  # full campaign (~10 min)
    .venv/bin/python bench/fdi_campaign.py --times 1 --nominal 2 --nominal-duration 10
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from pathlib import Path

# Small-matrix filter arithmetic: BLAS worker threads only contend (5x slower on 2 cores).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

import numpy as np  # noqa: E402
import yaml  # noqa: E402

from quadftc_ros.core.airframe import default_config_dir  # noqa: E402
from quadftc_ros.core.fdi_calibration import run_fault, run_nominal  # noqa: E402

LOSSES = (0.1, 0.2, 0.3, 0.4, 0.5, 1.0)
TS = 0.01


def _fault_times(rng: np.random.Generator, count: int, low: float, high: float) -> list[float]:
    """``count`` random fault times in [low, high) [s], on the Ts grid (as the paper's 10 s)."""
    steps = rng.integers(round(low / TS), round(high / TS), size=count)
    return [round(int(k) * TS, 2) for k in steps]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--times', type=int, default=5, help='fault times per cell')
    parser.add_argument('--nominal', type=int, default=50, help='fault-free flights')
    parser.add_argument('--nominal-duration', type=float, default=60.0, help='[s] each')
    parser.add_argument('--seed', type=int, default=2021)
    parser.add_argument('--after', type=float, default=0.5, help='[s] flown after a fault')
    args = parser.parse_args(argv)
    rng = np.random.default_rng(args.seed)
    started = time.monotonic()
    runs = []
    seed = 1000
    for manoeuvre, (low, high) in ((False, (2.0, 6.0)), (True, (4.0, 9.0))):
        for motor in range(4):
            for loss in LOSSES:
                for t_fault in _fault_times(rng, args.times, low, high):
                    seed += 1
                    runs.append(run_fault(motor, loss, t_fault, manoeuvre=manoeuvre, seed=seed,
                                          after=args.after))
        print(f'{"manoeuvre" if manoeuvre else "hover"}: {len(runs)} fault runs, '
              f'{time.monotonic() - started:.0f} s', file=sys.stderr)
    # Faults that start inside a step (continuous random times), reported apart: the first
    # sample then carries only part of the jump.
    offgrid = []
    for motor in range(4):
        for loss in LOSSES:
            for t_fault in rng.uniform(2.0, 6.0, size=2):
                seed += 1
                offgrid.append(run_fault(motor, loss, float(t_fault), manoeuvre=False,
                                         seed=seed, after=args.after))
    small = []
    for motor in range(4):
        for t_fault in _fault_times(rng, args.times, 2.0, 6.0):
            seed += 1
            small.append(run_fault(motor, 0.05, t_fault, manoeuvre=False, seed=seed, after=2.0))
    nominal_alarms = []
    for index in range(args.nominal):
        nominal_alarms.append(run_nominal(args.nominal_duration, seed=5000 + index))
    print(f'nominal: {args.nominal} flights, {time.monotonic() - started:.0f} s',
          file=sys.stderr)

    def pick(manoeuvre: bool) -> list:
        return [r for r in runs if r.manoeuvre == manoeuvre]

    def worst(values) -> float:
        values = [v for v in values if math.isfinite(v)]
        return round(max(values), 3) if values else math.nan

    correct = [r.detected_motor == r.motor and r.false_motors == 0 and r.delay > 0 for r in runs]
    early = sum(1 for r in runs if math.isfinite(r.delay) and r.delay <= 0.0)
    failures = [dict(motor=r.motor + 1, loss=r.loss, t=r.t_fault, manoeuvre=r.manoeuvre,
                     detected=r.detected_motor + 1, delay=r.delay,
                     effectiveness=r.effectiveness)
                for r, ok in zip(runs, correct, strict=True) if not ok]
    with open(default_config_dir() / 'fdi_table.yaml', encoding='utf-8') as stream:
        table = yaml.safe_load(stream)
    for r in runs:
        if r.detected_motor == r.motor:
            print(f'm{r.motor + 1} f={r.loss:.2f} t={r.t_fault:5.2f} '
                  f'{"man" if r.manoeuvre else "hov"} delay={1e3 * r.delay:5.1f} ms '
                  f'eff={r.effectiveness:.3f} err={r.magnitude_error_pp:.2f} pp',
                  file=sys.stderr)
    for failure in failures:
        print(f'FAILED: {failure}', file=sys.stderr)
    result = {
        'runs': len(runs) + len(offgrid) + len(small) + args.nominal,
        'fault_runs': len(runs),
        'detect_delay_max_ms_hover': worst(1e3 * r.delay for r in pick(False)),
        'detect_delay_max_ms_maneuver': worst(1e3 * r.delay for r in pick(True)),
        'isolation_accuracy': round(float(np.mean(correct)), 4),
        'magnitude_err_max_pp_hover': worst(r.magnitude_error_pp for r in pick(False)),
        'magnitude_err_max_pp_maneuver': worst(r.magnitude_error_pp for r in pick(True)),
        'offgrid_runs': len(offgrid),
        'offgrid_isolation_accuracy': round(float(np.mean(
            [r.detected_motor == r.motor and r.false_motors == 0 for r in offgrid])), 4),
        'offgrid_detect_delay_max_ms_hover': worst(1e3 * r.delay for r in offgrid),
        'offgrid_magnitude_err_max_pp_hover': worst(r.magnitude_error_pp for r in offgrid),
        'nominal_flights': args.nominal,
        'nominal_duration_s': args.nominal_duration,
        'false_alarms': int(sum(1 for a in nominal_alarms if a) + early),
        'undetected_5pct': f'{sum(1 for r in small if r.detected_motor < 0)}/{len(small)}',
        'table_vs_paper_max_rel_err': table['max_rel_err_vs_paper'],
        'wall_s': round(time.monotonic() - started, 1),
        'table': str(Path('config') / 'fdi_table.yaml'),
    }
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
