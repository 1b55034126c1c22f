"""A campaign row through the full graph equals its headless row (issue 19, point 4).

A 1-row landing campaign (the demo's park survey with the supervisor and its camera, a
30 % loss on motor 2 or 3 at 9 s; headless, one Dask worker, a few seconds a row once the
cores are compiled), then ``quadftc run --from-campaign results.parquet --row 1 --bag F``
as separate node processes (about 25 s wall for its 23 s of flight): the same mode
sequence, the same detected motor and detection step, the landing error (touchdown to the
chosen site) within 1 cm, and the command saying so (exit 0). The camera stage is in the
comparison: the site comes from the images the sim node renders with its RNG rule
``[seed, 2, step]``, which the headless setup repeats (core/headless.py).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from quadftc_ros.campaign.replay import LANDING_TOLERANCE_M, compare, graph_figures
from quadftc_ros.campaign.run import run_campaign
from quadftc_ros.campaign.spec import load_campaign

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
ROW = 0


@pytest.fixture(scope='module')
def campaign_table(tmp_path_factory) -> Path:
    folder = tmp_path_factory.mktemp('replay')
    spec = folder / 'one_landing.yaml'
    spec.write_text(yaml.safe_dump({
        'description': 'an emergency landing for the graph replay test',
        'scenario': 'emergency_landing', 'seed': 5,
        'vary': {'motor': [3], 'loss': [0.3], 'fault_t': [9.0]}}), encoding='utf-8')
    result = run_campaign(load_campaign(str(spec)), folder / 'out', workers=1, quiet=True,
                          plots=False)
    assert result.summary['errors'] == 0
    assert result.summary['landing_success'] == 1.0
    return folder / 'out' / 'results.parquet'


@pytest.fixture(scope='module')
def replay(campaign_table, tmp_path_factory):
    bag = tmp_path_factory.mktemp('replay_bag') / 'row.mcap'
    completed = subprocess.run(
        [QUADFTC, 'run', '--from-campaign', str(campaign_table), '--row', str(ROW),
         '--bag', str(bag), '--quiet'], capture_output=True, text=True, timeout=600)
    return completed, bag


def _row(table: Path, run: int) -> dict:
    import pyarrow.parquet as pq

    return next(r for r in pq.read_table(table).to_pylist() if r['run'] == run)


def test_the_command_runs_the_row_and_says_graph_and_row_agree(replay):
    completed, bag = replay
    assert completed.returncode == 0, completed.stdout[-3000:] + completed.stderr[-3000:]
    assert 'ended: landed' in completed.stdout
    assert 'graph and campaign row agree' in completed.stdout
    assert bag.is_file() and bag.stat().st_size > 0


def test_graph_gives_the_rows_modes_detection_step_and_landing_error(replay, campaign_table):
    _, bag = replay
    row = _row(campaign_table, ROW)
    graph = graph_figures(bag)
    print('graph', graph)
    print('row', {k: row[k] for k in ('mode_sequence', 'detection_delay_s', 'landing_error_m',
                                      'identified_loss', 'touchdown_speed_mps')})
    assert row['landed'] and row['mode_sequence'] == \
        'NOMINAL FAULT_DETECTED RECONFIGURED EMERGENCY_LANDING LANDED'
    assert graph['mode_sequence'] == row['mode_sequence']
    assert graph['detected_motor'] == row['detected_motor'] == 3
    assert graph['detection_step'] == round(row['detection_delay_s'] / 0.01) == 1
    assert math.isfinite(graph['landing_error_m'])
    assert abs(graph['landing_error_m'] - row['landing_error_m']) <= LANDING_TOLERANCE_M
    assert all(check.agrees for check in compare(graph, row)), compare(graph, row)


def test_a_row_that_is_not_in_the_table_is_one_line_exit_2(campaign_table):
    completed = subprocess.run([QUADFTC, 'run', '--from-campaign', str(campaign_table),
                                '--row', '7', '--no-bag'], capture_output=True, text=True,
                               timeout=120)
    assert completed.returncode == 2
    assert 'no row with run index 7' in completed.stderr
    assert len(completed.stderr.strip().splitlines()) == 1
