"""`quadftc analyze BAG [BAG2 ...] [--json] [--plots DIR]`: run metrics and figures.

``main(argv)`` is the command (wired into ``quadftc`` by quadftc_ros/cli.py); the pieces are
`series.load_run` (bag -> numpy), `metrics.compute_metrics` and `plots.plot_runs`.
"""

from __future__ import annotations

import argparse
import json
import math
import struct
import sys
from collections.abc import Sequence

from mcap.exceptions import McapError

from quadftc_ros.analysis.metrics import compute_metrics, fault_truth
from quadftc_ros.analysis.plots import FIGURES, plot_runs
from quadftc_ros.analysis.series import Run, load_run
from quadftc_ros.bag.reader import BagReadError

__all__ = ['FIGURES', 'Run', 'compute_metrics', 'fault_truth', 'format_table', 'load_run',
           'main', 'plot_runs']

#: (key, label, format) rows of the printed table.
TABLE_ROWS = (
    ('fault_t_s', 'fault time [s]', '{:.3f}'),
    ('fault_motor', 'fault motor (truth)', '{}'),
    ('fault_loss', 'fault loss (truth)', '{:.3f}'),
    ('rmse_before_m', 'tracking RMSE before fault [m]', '{:.4f}'),
    ('rmse_after_m', 'tracking RMSE after fault [m]', '{:.4f}'),
    ('attitude_excursion_deg', 'max attitude excursion [deg]', '{:.2f}'),
    ('max_yaw_error_deg', 'max yaw error after fault [deg]', '{:.2f}'),
    ('altitude_loss_m', 'altitude loss [m]', '{:.3f}'),
    ('rate_jump_dps', 'rate jump p, q, r at fault [deg/s]', None),
    ('max_tilt_after_fault_deg', 'max tilt, fault to touchdown [deg]', '{:.2f}'),
    ('max_spin_rate_radps', 'max spin rate |r| after fault [rad/s]', '{:.2f}'),
    ('max_sink_below_setpoint_m', 'max sink below setpoint [m]', '{:.3f}'),
    ('max_horizontal_error_m', 'max horizontal error after fault [m]', '{:.3f}'),
    ('identified_motor', 'identified motor', '{}'),
    ('identified_loss', 'identified loss', '{:.3f}'),
    ('loss_error', 'identified - true loss', '{:+.3f}'),
    ('detected_at_s', 'detected at [s]', '{:.3f}'),
    ('detection_delay_s', 'detection delay [s]', '{:.3f}'),
    ('detection_delay_steps', 'detection delay [steps]', '{}'),
    ('touchdown_speed_mps', 'touchdown speed [m/s]', '{:.3f}'),
    ('touchdown_tilt_deg', 'touchdown tilt [deg]', '{:.2f}'),
    ('landing_error_m', 'landing error [m]', '{:.3f}'),
    ('lockstep_timeouts', 'lockstep timeouts', '{}'),
    ('duration_s', 'duration [s]', '{:.2f}'),
)


def _cell(value: object, fmt: str | None) -> str:
    if isinstance(value, float) and math.isnan(value):
        return '-'
    if fmt is None and isinstance(value, (list, tuple)):
        return ', '.join('-' if math.isnan(v) else f'{v:+.2f}' for v in value)
    try:
        return fmt.format(value) if fmt else str(value)
    except (TypeError, ValueError):
        return str(value)


def format_table(results: Sequence[dict], labels: Sequence[str]) -> str:
    """The metrics of one or more runs as an aligned text table (one column per run)."""
    rows = [('metric', *labels)] + [
        (label, *(_cell(r.get(key, float('nan')), fmt) for r in results))
        for key, label, fmt in TABLE_ROWS]
    widths = [max(len(row[i]) for row in rows) for i in range(len(rows[0]))]
    lines = ['  '.join(cell.ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip()
             for row in rows]
    lines.insert(1, '  '.join('-' * w for w in widths))
    modes = ['  '.join(f'{t:.2f}s {m}' for t, m in r.get('modes', [])) or '-' for r in results]
    lines += [f'modes ({label}): {text}' for label, text in zip(labels, modes, strict=True)]
    return '\n'.join(lines)


def _json_safe(value: object) -> object:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_json_safe(v) for v in value]
    if hasattr(value, 'item'):
        return _json_safe(value.item())
    return value


def main(argv: Sequence[str] | None = None) -> int:
    """``quadftc analyze``: print metrics (table or --json) and write --plots; exit code."""
    parser = argparse.ArgumentParser(prog='quadftc analyze', description=__doc__.split('\n')[0])
    parser.add_argument('bags', nargs='+', help='bag(s): .mcap file or rosbag2 directory; '
                        'several are compared (columns, overlaid plots)')
    parser.add_argument('--json', action='store_true', help='print JSON instead of a table')
    parser.add_argument('--plots', metavar='DIR', help='write the PNG figures into DIR')
    parser.add_argument('--window', type=float, default=10.0,
                        help='before/after-fault window for the metrics [s] (default 10)')
    args = parser.parse_args(list(sys.argv[1:] if argv is None else argv))
    if not args.window > 0:
        parser.error('--window must be > 0')
    runs: list[Run] = []
    for bag in args.bags:
        try:
            runs.append(load_run(bag))
        except BagReadError as err:  # not a bag, no readable chunk: its one line says why
            print(f'quadftc analyze: cannot read: {err}', file=sys.stderr)
            return 2
        except (OSError, RuntimeError, ValueError, KeyError, IndexError, EOFError,
                struct.error, McapError) as err:
            # A bag whose messages do not decode as their schemas say.
            text = str(err).splitlines()[0] if str(err) else type(err).__name__
            print(f'quadftc analyze: cannot read {bag}: {text}', file=sys.stderr)
            return 2
        if runs[-1].loss:
            print(f'warning: {bag}: {runs[-1].loss}', file=sys.stderr)
    results = [compute_metrics(run, window_s=args.window) for run in runs]
    labels = [run.label for run in runs]
    if len(set(labels)) != len(labels):
        labels = [f'{i + 1}:{label}' for i, label in enumerate(labels)]
    figures = [str(p) for p in plot_runs(runs, args.plots)] if args.plots else []
    if args.json:
        doc = {'runs': [_json_safe(r) for r in results], 'plots': figures,
               'warnings': {str(run.path): run.loss for run in runs if run.loss}}
        print(json.dumps(doc, indent=2))
    else:
        print(format_table(results, labels))
        for run in runs:
            if not run.complete and not run.loss:  # else the warning above said it
                print(f'note: {run.path} is not closed (read up to its last complete chunk)')
        for path in figures:
            print(f'plot: {path}')
    return 0
