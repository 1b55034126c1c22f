"""A campaign's results: the Parquet table (one row per run), summary.json and the PNG plots."""

from __future__ import annotations

import dataclasses
import json
import math
import os
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from quadftc_ros.core.headless import OUTCOME_FIELDS, Outcome

__all__ = ['TABLE_NAME', 'SUMMARY_NAME', 'PLOT_NAMES', 'input_columns', 'schema',
           'rows_to_table', 'write_table', 'read_table', 'tables_equal', 'summary',
           'write_summary', 'write_plots', 'NONDETERMINISTIC_COLUMNS', 'base_fingerprint',
           'table_fingerprint', 'case_from_row']

TABLE_NAME = 'results.parquet'
SUMMARY_NAME = 'summary.json'
PLOT_NAMES = ('landing_map.png', 'detection_delay.png', 'touchdown_speed.png')
#: Columns that differ from one execution to the next (left out of ``tables_equal``).
NONDETERMINISTIC_COLUMNS = ('wall_time_s',)
#: The first fault's columns, in every table (the plots' axes): motor 0 / NaN = no fault.
FAULT_COLUMNS = ('motor', 'loss', 'fault_t')
_ARROW_TYPES = {'motor': pa.int64(), 'loss': pa.float64(), 'fault_t': pa.float64(),
                'world': pa.string(), 'initial_position': pa.list_(pa.float64(), 3),
                'noise_seed': pa.int64(), 'rate_loop': pa.string(), 'use_fdi': pa.bool_(),
                'reference': pa.string(), 'after_fault_s': pa.float64(),
                'duration_s': pa.float64(), 'label': pa.string(),
                'waypoints': pa.list_(pa.float64()), 'noise': pa.bool_(),
                # {node: {name: value}} as JSON text (sorted keys): one column of any shape.
                'parameters': pa.string()}


def input_columns(keys: Iterable[str]) -> list[str]:
    """The input columns of a table: the fault's three, then the other varied keys."""
    return [*FAULT_COLUMNS, *(k for k in keys if k not in FAULT_COLUMNS)]


def _outcome_type(name: str, default: Any) -> pa.DataType:
    if isinstance(default, bool):
        return pa.bool_()
    if isinstance(default, int):
        return pa.int64()
    if isinstance(default, str):
        return pa.string()
    return pa.float64()


def schema(keys: Iterable[str]) -> pa.Schema:
    """run, the inputs, seed, every outcome field, error."""
    defaults = Outcome().as_dict()
    fields = [pa.field('run', pa.int64())]
    fields += [pa.field(k, _ARROW_TYPES[k]) for k in input_columns(keys)]
    fields.append(pa.field('seed', pa.int64()))
    fields += [pa.field(k, _outcome_type(k, defaults[k])) for k in OUTCOME_FIELDS]
    fields.append(pa.field('error', pa.string()))
    return pa.schema(fields)


#: Schema metadata key of the base scenario a table was made from (``--resume`` checks it).
BASE_KEY = b'quadftc.campaign.base'


def base_fingerprint(campaign: Any) -> str:
    """The campaign's base scenario (every field, the duration included) as JSON text."""
    return json.dumps(dataclasses.asdict(campaign.scenario), sort_keys=True, default=str)


def table_fingerprint(table: pa.Table) -> str | None:
    """The base scenario a table was made from (None: not recorded)."""
    value = (table.schema.metadata or {}).get(BASE_KEY)
    return value.decode('utf-8') if value is not None else None


def case_from_row(table: pa.Table, run: int):
    """The HeadlessScenario that row ``run`` of ``table`` flew, from the table alone.

    The base scenario comes from the schema metadata, the inputs and seed from the row:
    ``run_headless`` of it gives the row's outcomes again (wall time aside).

    Raises:
        KeyError: no such row, or a table without its base scenario recorded.

    """
    from quadftc_ros.campaign.spec import VARY_KEYS, apply_inputs
    from quadftc_ros.core.headless import HeadlessScenario

    base_text = table_fingerprint(table)
    if base_text is None:
        raise KeyError('the table does not record its base scenario')
    fields = json.loads(base_text)
    fields['faults'] = tuple(tuple(f) for f in fields['faults'])
    fields['initial_position'] = tuple(fields['initial_position'])
    base = HeadlessScenario(**fields)
    rows = [row for row in table.to_pylist() if row['run'] == run]
    if not rows:
        raise KeyError(f'no row with run index {run}')
    row = rows[0]
    inputs = {k: row[k] for k in VARY_KEYS if k in row and row[k] is not None}
    if inputs.get('motor', 0) == 0:  # no fault flown
        for key in FAULT_COLUMNS:
            inputs.pop(key, None)
    name = base.name.split('#')[0]
    return apply_inputs(base, inputs, int(row['seed']), f'{name}#{run}')


def rows_to_table(rows: Iterable[dict[str, Any]], keys: Sequence[str],
                  base: str | None = None) -> pa.Table:
    """Rows (dicts) -> a table sorted by run index, in ``schema(keys)``'s column order.

    ``base``: the campaign's ``base_fingerprint``, kept in the schema metadata.
    """
    table_schema = schema(keys)
    defaults = {**Outcome().as_dict(), 'error': '', 'motor': 0, 'loss': math.nan,
                'fault_t': math.nan}
    ordered = sorted(rows, key=lambda row: int(row['run']))
    columns = {}
    for field in table_schema:
        values = [row.get(field.name, defaults.get(field.name)) for row in ordered]
        if field.name == 'parameters':
            values = [json.dumps(v, sort_keys=True) if isinstance(v, dict) else v
                      for v in values]
        columns[field.name] = pa.array(values, type=field.type)
    table = pa.table(columns, schema=table_schema)
    return table.replace_schema_metadata({BASE_KEY: base}) if base is not None else table


def write_table(table: pa.Table, path: Path) -> None:
    """Write atomically (a temporary file renamed over): a reader never sees half a table."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + '.partial')
    pq.write_table(table, partial)
    os.replace(partial, path)


def read_table(path: Path) -> pa.Table:
    """The table at ``path``."""
    return pq.read_table(path)


def _nan_free(value: Any) -> Any:
    """NaN as a marker, so that NaN == NaN in a row comparison (floats otherwise exact)."""
    if isinstance(value, float) and math.isnan(value):
        return 'NaN'
    if isinstance(value, list):
        return [_nan_free(v) for v in value]
    if isinstance(value, dict):
        return {k: _nan_free(v) for k, v in value.items()}
    return value


def tables_equal(a: pa.Table, b: pa.Table, *, ignore: Iterable[str] = NONDETERMINISTIC_COLUMNS
                 ) -> bool:
    """Same schema and the same values row for row, bit for bit (NaN equals NaN).

    The columns in ``ignore`` (by default the wall time) are left out.
    """
    ignored = set(ignore)
    a = a.drop_columns([c for c in a.column_names if c in ignored])
    b = b.drop_columns([c for c in b.column_names if c in ignored])
    if a.schema != b.schema or a.num_rows != b.num_rows:
        return False
    return all(_nan_free(x) == _nan_free(y) for x, y in zip(a.to_pylist(), b.to_pylist(),
                                                            strict=True))


def _quantile(values: np.ndarray, q: float) -> float | None:
    values = values[np.isfinite(values)]
    return float(np.quantile(values, q)) if values.size else None


def _rate(hits: np.ndarray, among: np.ndarray) -> float | None:
    return float(np.mean(hits[among])) if np.any(among) else None


def summary(table: pa.Table, *, wall_time_s: float, workers: int) -> dict[str, Any]:
    """The headline figures of a results table (None where nothing was measured)."""
    data = table.to_pydict()
    error = np.array([bool(e) for e in data['error']], dtype=bool)
    ok = ~error
    faulted = ok & (np.array(data['motor']) > 0)
    detected = np.array(data['detected'], dtype=bool)
    isolated = np.array(data['isolation_correct'], dtype=bool)
    landed = np.array(data['landed'], dtype=bool)
    delay = np.array(data['detection_delay_s'], dtype=float)
    landing_error = np.array(data['landing_error_m'], dtype=float)
    speed = np.array(data['touchdown_speed_mps'], dtype=float)
    touched = ok & np.isfinite(speed)
    delay_ok = delay[faulted & detected]
    return {
        'runs': int(table.num_rows),
        'errors': int(error.sum()),
        'fault_runs': int(faulted.sum()),
        'detection_rate': _rate(detected, faulted),
        'isolation_rate': _rate(isolated, faulted),
        'false_alarm_runs': int(np.sum(detected & ok & ~faulted)),
        'detection_delay_p50_s': _quantile(delay_ok, 0.5),
        'detection_delay_p95_s': _quantile(delay_ok, 0.95),
        'detection_delay_max_s': float(np.max(delay_ok)) if delay_ok.size else None,
        'landing_success': _rate(landed, ok),
        'landing_error_p50_m': _quantile(landing_error[ok & landed], 0.5),
        'landing_error_p95_m': _quantile(landing_error[ok & landed], 0.95),
        'touchdown_speed_max_mps': float(np.max(speed[touched])) if np.any(touched) else None,
        'violations': int(np.sum(np.array(data['violations'])[ok])),
        'wall_time_s': round(float(wall_time_s), 2),
        'workers': int(workers),
    }


def write_summary(values: dict[str, Any], path: Path) -> None:
    """summary.json (indented, keys in their order)."""
    path.write_text(json.dumps(values, indent=2) + '\n', encoding='utf-8')


def write_plots(table: pa.Table, out_dir: Path) -> list[Path]:
    """The three PNGs of PLOT_NAMES (matplotlib, Agg); returns their paths."""
    import matplotlib

    matplotlib.use('Agg')
    import matplotlib.pyplot as plt

    data = table.to_pydict()
    ok = np.array([not e for e in data['error']], dtype=bool)
    motor = np.array(data['motor'], dtype=int)
    loss = np.array(data['loss'], dtype=float)
    paths = []

    # 1. Success and landing error over loss x motor (mean per cell; losses binned to 5 pp
    # when they are drawn at random, so the grid stays readable).
    fig, axes = plt.subplots(1, 2, figsize=(11, 3.6), constrained_layout=True)
    cells = ok & (motor > 0) & np.isfinite(loss)
    levels = np.unique(np.round(loss[cells], 3))
    if levels.size > 20:
        levels = np.unique(np.round(loss[cells] * 20) / 20)
        loss_key = np.round(loss * 20) / 20
    else:
        loss_key = np.round(loss, 3)
    landed = np.array(data['landed'], dtype=bool)
    isolated = np.array(data['isolation_correct'], dtype=bool)
    # A campaign without landings (e.g. hover) is judged by its FDI isolation instead.
    success_name = 'landed' if np.any(landed[ok]) else 'isolation correct'
    success = landed if np.any(landed[ok]) else isolated
    landing_error = np.array(data['landing_error_m'], dtype=float)
    grid_rate = np.full((4, max(levels.size, 1)), np.nan)
    grid_err = np.full_like(grid_rate, np.nan)
    for i in range(4):
        for j, level in enumerate(levels):
            sel = cells & (motor == i + 1) & (loss_key == level)
            if np.any(sel):
                grid_rate[i, j] = np.mean(success[sel])
                errors = landing_error[sel & np.isfinite(landing_error)]
                grid_err[i, j] = np.median(errors) if errors.size else np.nan
    labels = [f'{100 * v:.0f}' for v in levels]
    for ax, grid, title, cmap in ((axes[0], grid_rate, f'{success_name} [fraction]', 'RdYlGn'),
                                  (axes[1], grid_err, 'landing error, median [m]', 'viridis')):
        image = ax.imshow(grid, aspect='auto', origin='lower', cmap=cmap,
                          vmin=0.0 if grid is grid_rate else None,
                          vmax=1.0 if grid is grid_rate else None)
        ax.set_yticks(range(4), [f'motor {m}' for m in range(1, 5)])
        ax.set_xticks(range(len(labels)), labels, rotation=90 if len(labels) > 10 else 0)
        ax.set_xlabel('loss [%]')
        ax.set_title(title)
        if not np.any(np.isfinite(grid)):
            ax.text(0.5, 0.5, 'no runs landed' if grid is grid_err else 'no faulted runs',
                    transform=ax.transAxes, ha='center', va='center')
        fig.colorbar(image, ax=ax)
    paths.append(out_dir / PLOT_NAMES[0])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # 2. Detection delay histogram [ms] of the runs that detected their fault.
    delay = np.array(data['detection_delay_s'], dtype=float)
    detected = np.array(data['detected'], dtype=bool) & ok & (motor > 0) & np.isfinite(delay)
    fig, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    values = np.round(1e3 * delay[detected], 6)
    if values.size:
        # 1 ms bins centred on whole milliseconds (delays are whole sample periods on the
        # 10 ms grid, or fractions of one for off-grid faults); wider when the spread is large.
        low, high = math.floor(values.min()), math.ceil(values.max())
        width = max(1.0, (high - low) / 40.0)
        ax.hist(values, bins=np.arange(low - 0.5 * width, high + 1.5 * width, width),
                color='tab:blue')
    ax.set_xlabel('detection delay [ms]')
    ax.set_ylabel('runs')
    ax.set_title(f'detection delay ({values.size} detected of {int(np.sum(ok & (motor > 0)))} '
                 'faulted runs)')
    paths.append(out_dir / PLOT_NAMES[1])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)

    # 3. Touchdown speed vs loss, one colour per motor.
    speed = np.array(data['touchdown_speed_mps'], dtype=float)
    fig, ax = plt.subplots(figsize=(6, 3.6), constrained_layout=True)
    for m in range(1, 5):
        sel = ok & (motor == m) & np.isfinite(speed)
        if np.any(sel):
            ax.scatter(100 * loss[sel], speed[sel], s=12, label=f'motor {m}')
    ax.set_xlabel('loss [%]')
    ax.set_ylabel('touchdown speed [m/s]')
    ax.set_title('touchdown vertical speed')
    if ax.get_legend_handles_labels()[0]:
        ax.legend()
    paths.append(out_dir / PLOT_NAMES[2])
    fig.savefig(paths[-1], dpi=100)
    plt.close(fig)
    return paths
