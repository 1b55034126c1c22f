"""FDI campaign (bench/campaigns/fdi.yaml) on Dask workers, through the one headless setup.

The cases (358 by default): motors 1-4 x losses {10, 20, 30, 40, 50, 100} % x N random
fault times (on the sample grid, seeded), at hover and while manoeuvring (moving setpoints
on a circle, a constant heading rate, as the paper's scenarios), 0.5 s flown after the
fault, sensor noise on; faults at continuous random times at hover (reported apart); 5 %
losses at hover flown 2 s after the fault (must stay undetected); M fault-free noisy
flights with aggressive setpoint steps. Each case is a row of the campaign file's ``runs``
list (its ``label`` names the group); each run is core/headless.run_headless of the case
(simulator, EKF, FDI, adaptive NDI, the bench reference instead of the supervisor).

The last line printed is one JSON object with the fields of issue 3: runs,
detect_delay_max_ms_hover, detect_delay_max_ms_maneuver, isolation_accuracy,
magnitude_err_max_pp_hover, magnitude_err_max_pp_maneuver, nominal_flights, false_alarms,
table_vs_paper_max_rel_err (+ undetected_5pct and a few details); with several
``--workers`` counts also serial_s (1 worker), two_workers_s, ratio and tables_identical.

    .venv/bin/python bench/fdi_campaign.py                      # bench/campaigns/fdi.yaml
    .venv/bin/python bench/fdi_campaign.py --workers 1,2        # serial vs 2 workers
    .venv/bin/python bench/fdi_campaign.py --times 1 --nominal 2 --nominal-duration 10
    .venv/bin/python bench/fdi_campaign.py --write-spec bench/campaigns/fdi.yaml
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import tempfile
import time
from pathlib import Path

# Small-matrix filter arithmetic: BLAS worker threads only contend (5x slower on 2 cores).
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

import numpy as np  # noqa: E402
import yaml  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.core.airframe import default_config_dir  # noqa: E402

LOSSES = (0.1, 0.2, 0.3, 0.4, 0.5, 1.0)
TS = 0.01
SPEC = Path(__file__).resolve().parent / 'campaigns' / 'fdi.yaml'
#: The case arguments' defaults: with these the shipped campaign file is flown.
DEFAULTS = {'times': 5, 'nominal': 50, 'nominal_duration': 60.0, 'seed': 2021, 'after': 0.5}


def _fault_times(rng: np.random.Generator, count: int, low: float, high: float) -> list[float]:
    """``count`` random fault times in [low, high) [s], on the Ts grid (as the paper's 10 s)."""
    steps = rng.integers(round(low / TS), round(high / TS), size=count)
    return [round(int(k) * TS, 2) for k in steps]


def campaign_cases(times: int, nominal: int, nominal_duration: float, seed: int,
                   after: float) -> list[dict]:
    """The bench's cases in its order, with its seeds and fault times (one seeded stream).

    Noise seeds count from 1001 over the fault runs and from 5000 over the nominal
    flights; the fault times come from ``default_rng(seed)`` in the order the groups
    are listed (hover, manoeuvre, off-grid, 5 %).
    """
    rng = np.random.default_rng(seed)
    cases = []
    noise_seed = 1000
    for label, reference, (low, high) in (('hover', 'hover', (2.0, 6.0)),
                                          ('maneuver', 'manoeuvre', (4.0, 9.0))):
        for motor in range(4):
            for loss in LOSSES:
                for t_fault in _fault_times(rng, times, low, high):
                    noise_seed += 1
                    cases.append({'label': label, 'reference': reference, 'motor': motor + 1,
                                  'loss': loss, 'fault_t': t_fault, 'noise_seed': noise_seed,
                                  'after_fault_s': after})
    # Faults that start inside a step (continuous random times), reported apart: the first
    # sample then carries only part of the jump.
    for motor in range(4):
        for loss in LOSSES:
            for t_fault in rng.uniform(2.0, 6.0, size=2):
                noise_seed += 1
                cases.append({'label': 'offgrid', 'reference': 'hover', 'motor': motor + 1,
                              'loss': loss, 'fault_t': float(t_fault), 'noise_seed': noise_seed,
                              'after_fault_s': after})
    for motor in range(4):
        for t_fault in _fault_times(rng, times, 2.0, 6.0):
            noise_seed += 1
            cases.append({'label': 'small', 'reference': 'hover', 'motor': motor + 1,
                          'loss': 0.05, 'fault_t': t_fault, 'noise_seed': noise_seed,
                          'after_fault_s': 2.0})
    for index in range(nominal):
        cases.append({'label': 'nominal', 'reference': 'aggressive', 'noise_seed': 5000 + index,
                      'duration_s': float(nominal_duration)})
    return cases


def campaign_dict(cases: list[dict], seed: int) -> dict:
    """The campaign file's mapping: the fault-free 2 m hover scenario and the cases."""
    return {
        'description': 'FDI campaign (bench/fdi_campaign.py): fault runs at hover and '
                       'manoeuvring, off-grid fault times, 5 % losses, fault-free flights',
        'scenario': 'hover_2m.yaml', 'seed': seed, 'runs': cases}


def write_spec(path: Path, raw: dict) -> None:
    """The campaign file, with a header saying where it comes from."""
    header = ('# Generated by bench/fdi_campaign.py --write-spec (its default arguments): the\n'
              '# cases of the FDI bench, in its order, with its noise seeds and fault times.\n'
              '# label: the bench group (hover, maneuver, offgrid, small, nominal).\n')
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump(raw, sort_keys=False, width=100,
                                                    default_flow_style=None),
                    encoding='utf-8')


def _worker_counts(text: str) -> list[int]:
    try:
        counts = [int(v) for v in text.split(',')]
    except ValueError:
        counts = []
    if not counts or any(c < 1 for c in counts):
        raise argparse.ArgumentTypeError(f'must be integers >= 1 like 2 or 1,2, got {text!r}')
    return counts


def _worst(values) -> float:
    values = [v for v in values if math.isfinite(v)]
    return round(max(values), 3) if values else math.nan


def _magnitude_error_pp(row: dict) -> float:
    """|identified - true loss| in percentage points (NaN unless the right motor)."""
    if row['detected_motor'] != row['motor']:
        return math.nan
    return 100.0 * abs(row['identified_loss'] - min(row['loss'], 1.0))


def figures(rows: list[dict], nominal_duration: float) -> dict:
    """The bench's JSON fields from the table's rows (grouped by their label)."""
    group = {name: [r for r in rows if r['label'] == name]
             for name in ('hover', 'maneuver', 'offgrid', 'small', 'nominal')}
    faults = group['hover'] + group['maneuver']
    faults.sort(key=lambda r: r['run'])
    correct = [r['isolation_correct'] and r['detection_delay_s'] > 0 for r in faults]
    early = sum(1 for r in faults if math.isfinite(r['detection_delay_s'])
                and r['detection_delay_s'] <= 0.0)
    for r, ok in zip(faults, correct, strict=True):
        if r['detected_motor'] == r['motor']:
            print(f'm{r["motor"]} f={r["loss"]:.2f} t={r["fault_t"]:5.2f} '
                  f'{"man" if r["label"] == "maneuver" else "hov"} '
                  f'delay={1e3 * r["detection_delay_s"]:5.1f} ms '
                  f'eff={1.0 - r["identified_loss"]:.3f} err={_magnitude_error_pp(r):.2f} pp',
                  file=sys.stderr)
        if not ok:
            print(f'FAILED: run {r["run"]}: motor {r["motor"]} loss {r["loss"]} t '
                  f'{r["fault_t"]} {r["label"]}: detected {r["detected_motor"]} delay '
                  f'{r["detection_delay_s"]} error {r["error"]!r}', file=sys.stderr)
    with open(default_config_dir() / 'fdi_table.yaml', encoding='utf-8') as stream:
        table = yaml.safe_load(stream)

    def delays_ms(name: str) -> list[float]:
        return [1e3 * r['detection_delay_s'] for r in group[name]]

    return {
        'runs': len(rows),
        'fault_runs': len(faults),
        'detect_delay_max_ms_hover': _worst(delays_ms('hover')),
        'detect_delay_max_ms_maneuver': _worst(delays_ms('maneuver')),
        'isolation_accuracy': round(float(np.mean(correct)), 4),
        'magnitude_err_max_pp_hover': _worst(_magnitude_error_pp(r) for r in group['hover']),
        'magnitude_err_max_pp_maneuver': _worst(_magnitude_error_pp(r)
                                                for r in group['maneuver']),
        'offgrid_runs': len(group['offgrid']),
        'offgrid_isolation_accuracy': round(float(np.mean(
            [r['isolation_correct'] for r in group['offgrid']])), 4),
        'offgrid_detect_delay_max_ms_hover': _worst(delays_ms('offgrid')),
        'offgrid_magnitude_err_max_pp_hover': _worst(_magnitude_error_pp(r)
                                                     for r in group['offgrid']),
        'nominal_flights': len(group['nominal']),
        'nominal_duration_s': nominal_duration,
        'false_alarms': int(sum(1 for r in group['nominal'] if r['detected']) + early),
        'undetected_5pct': f'{sum(1 for r in group["small"] if not r["detected"])}'
                           f'/{len(group["small"])}',
        'table_vs_paper_max_rel_err': table['max_rel_err_vs_paper'],
    }


def main(argv: list[str] | None = None) -> int:
    """Run the campaign (once per worker count) and print the JSON last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--times', type=int, default=DEFAULTS['times'],
                        help='fault times per cell')
    parser.add_argument('--nominal', type=int, default=DEFAULTS['nominal'],
                        help='fault-free flights')
    parser.add_argument('--nominal-duration', type=float,
                        default=DEFAULTS['nominal_duration'], help='[s] each')
    parser.add_argument('--seed', type=int, default=DEFAULTS['seed'])
    parser.add_argument('--after', type=float, default=DEFAULTS['after'],
                        help='[s] flown after a fault')
    parser.add_argument('--workers', type=_worker_counts, default=[os.cpu_count() or 1],
                        help='local Dask worker processes, or a list (1,2: the campaign once '
                             'per count, the tables compared; default one per core)')
    parser.add_argument('--out', help='results folder (one sub-folder per worker count; '
                                      'default a temporary one)')
    parser.add_argument('--write-spec', metavar='PATH',
                        help='write the campaign file of these arguments and exit')
    args = parser.parse_args(argv)
    cases = campaign_cases(args.times, args.nominal, args.nominal_duration, args.seed,
                           args.after)
    raw = campaign_dict(cases, args.seed)
    if args.write_spec:
        write_spec(Path(args.write_spec), raw)
        print(f'{args.write_spec}: {len(cases)} runs')
        return 0

    from quadftc_ros.campaign import results
    from quadftc_ros.campaign.run import run_campaign
    from quadftc_ros.campaign.spec import load_campaign, parse_campaign

    defaults = all(getattr(args, k) == v for k, v in DEFAULTS.items())
    # The defaults fly the shipped file (what a user edits); other arguments their own cases.
    campaign = load_campaign(str(SPEC)) if defaults else \
        parse_campaign(raw, 'fdi', SPEC.parent)
    out_root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix='fdi_campaign-'))
    walls: dict[int, float] = {}
    tables = {}
    for workers in args.workers:
        started = time.monotonic()
        result = run_campaign(campaign, out_root / f'workers_{workers}', workers=workers,
                              quiet=True, plots=False)
        walls[workers] = time.monotonic() - started
        tables[workers] = result.table
        print(f'{workers} worker(s): {len(campaign.runs)} runs, {result.summary["errors"]} '
              f'errors, {walls[workers]:.0f} s', file=sys.stderr)
    last = args.workers[-1]
    rows = tables[last].to_pylist()
    out = figures(rows, args.nominal_duration)
    out['wall_s'] = round(walls[last], 1)
    out['table'] = str(Path('config') / 'fdi_table.yaml')
    out['errors'] = sum(1 for r in rows if r['error'])
    if len(args.workers) > 1:
        first = args.workers[0]
        out['serial_s' if first == 1 else f'workers_{first}_s'] = round(walls[first], 1)
        out['two_workers_s' if last == 2 else f'workers_{last}_s'] = round(walls[last], 1)
        out['ratio'] = round(walls[last] / walls[first], 3)
        out['tables_identical'] = all(results.tables_equal(tables[first], t)
                                      for t in tables.values())
    out['results'] = str(out_root)
    print(json.dumps(out))
    return 0


if __name__ == '__main__':
    sys.exit(main())
