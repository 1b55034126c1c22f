"""campaign/run.py on a real Dask LocalCluster bound to 127.0.0.1: rows, errors, resume.

An 8-run campaign of 1 s hovers (fault at 0.5 s), run 3 flying motor 5 through the test
hook (the cores refuse it): 8 rows, 1 with its error; ``--resume`` runs nothing; one
worker and two give the same table.
"""

from __future__ import annotations

import dataclasses
import json
import math
import subprocess
import sys

import pytest
import yaml

from quadftc_ros.campaign import results
from quadftc_ros.campaign.run import local_cluster, run_campaign
from quadftc_ros.campaign.spec import CampaignError, load_campaign

FAILING_RUN = 3


@pytest.fixture(scope='module')
def campaign(tmp_path_factory):
    path = tmp_path_factory.mktemp('spec') / 'eight.yaml'
    path.write_text(yaml.safe_dump({
        'scenario': 'hover_fault', 'seed': 5, 'duration_s': 1.0,
        'vary': {'motor': [1, 2, 3, 4], 'loss': [0.3, 0.6], 'fault_t': [0.5]}}),
        encoding='utf-8')
    return load_campaign(str(path))


@pytest.fixture(scope='module')
def two_workers(campaign, tmp_path_factory):
    out = tmp_path_factory.mktemp('two')
    return run_campaign(campaign, out, workers=2, quiet=True, fail_runs={FAILING_RUN})


def test_scheduler_and_workers_are_bound_to_loopback(two_workers):
    assert two_workers.scheduler_address.startswith('tcp://127.0.0.1:')
    assert len(two_workers.worker_addresses) == 2
    assert all(a.startswith('tcp://127.0.0.1:') for a in two_workers.worker_addresses)


def test_eight_rows_one_error_and_the_summary_counts_them(two_workers):
    table = two_workers.table
    assert table.num_rows == 8 and two_workers.ran == 8
    rows = table.to_pylist()
    assert [row['run'] for row in rows] == list(range(8))
    failed = [row for row in rows if row['error']]
    assert [row['run'] for row in failed] == [FAILING_RUN]
    assert 'ValueError' in failed[0]['error'] and '1..4' in failed[0]['error']
    assert not failed[0]['detected'] and math.isnan(failed[0]['detection_delay_s'])
    flown = [row for row in rows if not row['error']]
    assert all(row['detected'] and row['isolation_correct'] for row in flown)
    assert all(row['detected_motor'] == row['motor'] for row in flown)
    assert all(0.0 < row['detection_delay_s'] <= 0.02 + 1e-9 for row in flown)
    summary = json.loads((two_workers.out_dir / 'summary.json').read_text(encoding='utf-8'))
    assert summary['runs'] == 8 and summary['errors'] == 1 and summary['workers'] == 2
    assert summary['fault_runs'] == 7 and summary['detection_rate'] == 1.0
    assert summary['isolation_rate'] == 1.0
    for name in results.PLOT_NAMES:
        assert (two_workers.out_dir / name).stat().st_size > 1000


def test_table_file_is_the_returned_table(two_workers):
    on_disk = results.read_table(two_workers.out_dir / results.TABLE_NAME)
    assert results.tables_equal(on_disk, two_workers.table, ignore=())
    assert on_disk.column_names[:5] == ['run', 'motor', 'loss', 'fault_t', 'seed']


def test_resume_runs_nothing_new(campaign, two_workers):
    again = run_campaign(campaign, two_workers.out_dir, resume=True, quiet=True,
                         fail_runs={FAILING_RUN})
    assert again.ran == 0 and again.skipped == 8
    assert results.tables_equal(again.table, two_workers.table, ignore=())


def test_existing_table_without_resume_is_refused(campaign, two_workers):
    with pytest.raises(FileExistsError, match='--resume'):
        run_campaign(campaign, two_workers.out_dir, workers=1, quiet=True)


def test_resume_runs_only_the_missing_rows(campaign, two_workers, tmp_path):
    partial = two_workers.table.filter([row['run'] != 6 for row in
                                        two_workers.table.to_pylist()])
    results.write_table(partial, tmp_path / results.TABLE_NAME)
    resumed = run_campaign(campaign, tmp_path, workers=1, resume=True, quiet=True,
                           fail_runs={FAILING_RUN}, plots=False)
    assert resumed.ran == 1 and resumed.skipped == 7
    assert results.tables_equal(resumed.table, two_workers.table)


def test_one_worker_gives_the_same_table_as_two(campaign, two_workers, tmp_path):
    one = run_campaign(campaign, tmp_path, workers=1, quiet=True, fail_runs={FAILING_RUN},
                       plots=False)
    assert results.tables_equal(one.table, two_workers.table)
    # ... and wall time is the only column left out of the comparison.
    assert one.table.column('wall_time_s') != two_workers.table.column('wall_time_s')


def test_cli_joins_a_running_scheduler_and_writes_table_summary_plots(tmp_path):
    spec = tmp_path / 'tiny.yaml'
    spec.write_text(yaml.safe_dump({
        'scenario': 'hover_fault', 'seed': 1, 'duration_s': 0.6,
        'vary': {'motor': [1, 4], 'loss': [0.5], 'fault_t': [0.3]}}), encoding='utf-8')
    out = tmp_path / 'out'
    with local_cluster(1) as cluster:
        assert cluster.scheduler_address.startswith('tcp://127.0.0.1:')
        done = subprocess.run(
            [sys.executable, '-m', 'quadftc_ros.cli', 'campaign', str(spec), '--out', str(out),
             '--scheduler', cluster.scheduler_address, '--quiet'],
            capture_output=True, text=True, timeout=300, check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    assert '2 runs (2 run now, 0 from the table), 0 errors' in done.stdout
    table = results.read_table(out / results.TABLE_NAME)
    assert table.column('motor').to_pylist() == [1, 4]
    assert table.column('detected_motor').to_pylist() == [1, 4]
    summary = json.loads((out / results.SUMMARY_NAME).read_text(encoding='utf-8'))
    assert summary['workers'] == 1 and summary['isolation_rate'] == 1.0
    assert all((out / name).is_file() for name in results.PLOT_NAMES)
    again = subprocess.run(
        [sys.executable, '-m', 'quadftc_ros.cli', 'campaign', str(spec), '--out', str(out)],
        capture_output=True, text=True, timeout=300, check=False)
    assert again.returncode == 2 and '--resume' in again.stderr


def test_resume_refuses_a_table_of_another_base_scenario(campaign, two_workers, tmp_path):
    results.write_table(two_workers.table, tmp_path / results.TABLE_NAME)
    longer = dataclasses.replace(campaign, scenario=campaign.scenario.replace(duration_s=2.0))
    with pytest.raises(CampaignError, match='another base scenario'):
        run_campaign(longer, tmp_path, resume=True, quiet=True)


def test_any_row_replays_headless_from_the_table_alone(two_workers):
    from quadftc_ros.core.headless import run_headless

    table = results.read_table(two_workers.out_dir / results.TABLE_NAME)
    row = table.to_pylist()[6]
    case = results.case_from_row(table, 6)
    assert case.faults[0][1:] == (row['motor'], row['loss'])
    assert case.seed == row['seed']
    replay = {**row, **run_headless(case).as_dict()}
    assert results.tables_equal(results.rows_to_table([replay], ['fault_t']),
                                results.rows_to_table([row], ['fault_t']))
