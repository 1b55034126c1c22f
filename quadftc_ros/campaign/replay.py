"""Any campaign row through the full graph: its case as a runnable scenario, and the check.

``quadftc run --from-campaign results.parquet --row N`` rebuilds row N's case from the
table alone (``results.case_from_row``: the base scenario from the schema metadata, the
inputs and seed from the row), runs it as separate ROS processes (runner/graph.py) and
prints, beside the usual summary, the row's headless outcome next to the graph's:
``graph_figures`` reads from the run's bag the quantities a row records (modes, detection,
identification, landing error to the chosen site, touchdown), ``compare`` lines them up.

Imports rclpy only through the runner (``scenario_for_row``); ``graph_figures`` reads the
bag with the project's own reader (no ROS installation needed).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ['ReplayCheck', 'row_of', 'scenario_for_row', 'graph_figures', 'compare',
           'format_checks', 'LANDING_TOLERANCE_M']

#: Largest landing-error difference [m] between the graph and its row that still agrees.
LANDING_TOLERANCE_M = 0.01
#: The output period of the graph's sim [s] (detection steps are counted in it).
_TS = 0.01


def row_of(table_path: str | os.PathLike, run: int) -> dict[str, Any]:
    """Row ``run`` of a campaign table, as a dict (KeyError: no such row)."""
    from quadftc_ros.campaign.results import read_table

    table = read_table(Path(table_path))
    rows = [row for row in table.to_pylist() if int(row['run']) == int(run)]
    if not rows:
        raise KeyError(f'{table_path} has no row with run index {run} (runs '
                       f'{_run_span(table)})')
    return rows[0]


def _run_span(table) -> str:
    runs = sorted(int(r) for r in table.column('run').to_pylist())
    return f'{runs[0]}..{runs[-1]}' if runs else 'none'


def scenario_for_row(table_path: str | os.PathLike, run: int, *, mode: str = 'lockstep'):
    """(runner Scenario, the row) of row ``run`` of the table at ``table_path``.

    Raises:
        KeyError: no such row, or a table without its base scenario.
        OSError: the table cannot be read.
        ScenarioError: the case is refused by the nodes' rules.

    """
    from quadftc_ros.campaign.results import case_from_row, read_table
    from quadftc_ros.runner.scenario import scenario_from_case

    table = read_table(Path(table_path))
    row = row_of(table_path, run)
    if row.get('error'):
        raise KeyError(f'row {run} did not fly headless ({row["error"]}): nothing to compare')
    case = case_from_row(table, int(run))
    base = case.name.split('#')[0]
    scenario = scenario_from_case(case, name=f'{base}_row{int(run)}', mode=mode,
                                  description=f'row {run} of {table_path}')
    return scenario, row


@dataclass
class ReplayCheck:
    """One compared quantity: its name, the graph's and the row's values, and if they agree."""

    name: str
    graph: Any
    row: Any
    agrees: bool


def graph_figures(bag: str | os.PathLike) -> dict[str, Any]:
    """What a campaign row records, measured on a graph run's bag.

    Keys: ``mode_sequence`` (/aela/mode, one entry per change), ``final_mode``,
    ``detected_motor`` (1..4, 0: none), ``detection_delay_s`` [s] and
    ``detection_step`` (steps of 10 ms; /fdi/status ``detected_at`` minus the first
    scheduled fault), ``identified_loss`` [-] (last /fdi/status of that motor),
    ``landing_error_m`` (touchdown point, the truth at the sim's touchdown stamp, to the
    last site /aela/markers showed [m, horizontal]; NaN without a touchdown or a site),
    ``touchdown_speed_mps``, ``touchdown_tilt_deg`` (the sim's report).
    """
    from quadftc_ros.analysis.metrics import fault_truth
    from quadftc_ros.analysis.series import load_run

    run = load_run(bag)
    out: dict[str, Any] = {}
    sequence: list[str] = []
    for _, text in run.modes:
        mode = text.split(':', 1)[0].strip()
        if not sequence or sequence[-1] != mode:
            sequence.append(mode)
    out['mode_sequence'] = ' '.join(sequence)
    out['final_mode'] = sequence[-1] if sequence else ''
    truth = fault_truth(run)
    detected = np.asarray(run.detected_at, dtype=float)
    out.update(detected_motor=0, detection_delay_s=math.nan, detection_step=None,
               identified_loss=math.nan)
    if np.any(np.isfinite(detected)):
        motor = int(np.nanargmin(detected))
        out['detected_motor'] = motor + 1
        if math.isfinite(truth.t):
            delay = float(detected[motor]) - truth.t
            out['detection_delay_s'] = delay
            out['detection_step'] = int(round(delay / _TS))
        losses = run.estimated_loss.values[:, motor] if len(run.estimated_loss) else []
        finite = [v for v in losses if math.isfinite(v)]
        out['identified_loss'] = float(finite[-1]) if finite else math.nan
    out['landing_error_m'] = math.nan
    out['touchdown_speed_mps'] = math.nan
    out['touchdown_tilt_deg'] = math.nan
    if run.touchdown is not None:
        out['touchdown_speed_mps'] = abs(float(run.touchdown['speed']))
        out['touchdown_tilt_deg'] = math.degrees(float(run.touchdown['tilt']))
        site = _last_site(bag)
        t = float(run.touchdown['t'])
        if site is not None and len(run.position) and math.isfinite(t):
            # The truth sample at or just after the touchdown: the sim stamps its report at
            # the physics step of the contact, the truth at the output steps.
            index = min(int(np.searchsorted(run.position.t, t - 1e-9)),
                        len(run.position) - 1)
            where = run.position.values[index]
            out['landing_error_m'] = float(np.hypot(where[0] - site[0], where[1] - site[1]))
    return out


def _last_site(bag: str | os.PathLike) -> tuple[float, float] | None:
    """The last chosen site (/aela/markers, marker id 0 added) [m, map], or None."""
    from mcap.records import Schema
    from mcap_ros2.decoder import DecoderFactory

    from quadftc_ros.bag.reader import BagReader

    reader = BagReader(bag)
    decode = None
    site = None
    for message in reader.messages(('/aela/markers',)):
        if decode is None:
            info = reader.topics[message.topic]
            decode = DecoderFactory().decoder_for('cdr', Schema(
                id=1, name=info.type_name, encoding='ros2msg', data=info.definition.encode()))
        msg = decode(message.data)
        for marker in msg.markers:
            if marker.id == 0 and marker.ns == 'aela':
                # ADD (0) shows the committed site; DELETE (2) means none is chosen.
                site = (float(marker.pose.position.x), float(marker.pose.position.y)) \
                    if marker.action == 0 else None
    return site


def _close(a: Any, b: Any, tolerance: float) -> bool:
    a = math.nan if a is None else float(a)
    b = math.nan if b is None else float(b)
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    return abs(a - b) <= tolerance


def compare(graph: dict[str, Any], row: dict[str, Any]) -> list[ReplayCheck]:
    """The graph's figures against the row's headless outcome, quantity by quantity.

    Modes, the detected motor and the detection step must be the same; the landing error
    within LANDING_TOLERANCE_M; identification within 0.01 and the touchdown speed within
    0.02 m/s (reported: the graph's estimator sees the same samples, a difference here
    means another path).
    """
    delay = row.get('detection_delay_s')
    row_step = int(round(float(delay) / _TS)) if delay is not None and \
        math.isfinite(float(delay)) else None
    recorded_modes = row.get('mode_sequence')
    checks = [
        # A table made before the column existed has no modes to compare: not a difference.
        ReplayCheck('modes', graph['mode_sequence'],
                    recorded_modes if recorded_modes is not None else '(not in the table)',
                    recorded_modes is None or graph['mode_sequence'] == recorded_modes),
        ReplayCheck('detected motor', graph['detected_motor'], row.get('detected_motor'),
                    graph['detected_motor'] == row.get('detected_motor')),
        ReplayCheck('detection step', graph['detection_step'], row_step,
                    graph['detection_step'] == row_step),
        ReplayCheck('identified loss', graph['identified_loss'], row.get('identified_loss'),
                    _close(graph['identified_loss'], row.get('identified_loss'), 0.01)),
        ReplayCheck('landing error [m]', graph['landing_error_m'], row.get('landing_error_m'),
                    _close(graph['landing_error_m'], row.get('landing_error_m'),
                           LANDING_TOLERANCE_M)),
        ReplayCheck('touchdown speed [m/s]', graph['touchdown_speed_mps'],
                    row.get('touchdown_speed_mps'),
                    _close(graph['touchdown_speed_mps'], row.get('touchdown_speed_mps'), 0.02)),
    ]
    return checks


def format_checks(checks: list[ReplayCheck]) -> str:
    """The comparison as aligned lines: quantity, graph, headless row, ok / DIFFERS."""
    def cell(value: Any) -> str:
        if value is None or (isinstance(value, float) and math.isnan(value)):
            return '-'
        if isinstance(value, float):
            return f'{value:.4f}'
        return str(value)

    rows = [('', 'graph', 'campaign row (headless)', '')]
    rows += [(c.name, cell(c.graph), cell(c.row), 'ok' if c.agrees else 'DIFFERS')
             for c in checks]
    widths = [max(len(r[i]) for r in rows) for i in range(4)]
    return '\n'.join('   ' + '  '.join(v.ljust(w) for v, w in zip(r, widths, strict=True))
                     .rstrip() for r in rows)
