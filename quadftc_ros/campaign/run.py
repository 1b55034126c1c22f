"""Run a campaign on Dask: a LocalCluster on this machine, or an existing scheduler.

Runs are submitted longest first (by sim duration) in a window of a few per worker (not all
at once: 10 000 futures would cost the scheduler more than the runs), gathered as they
complete, and the table is written every few seconds and at the end, sorted by run index,
so that it is the same whatever the completion order and ``--resume`` can pick up after an
interruption.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import logging
import math
import os
import sys
import time
import uuid
from collections.abc import Callable, Collection
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pyarrow as pa

from quadftc_ros.campaign import results
from quadftc_ros.campaign.spec import Campaign, CampaignError, Run
from quadftc_ros.campaign.worker import run_case

__all__ = ['CampaignResult', 'run_campaign', 'local_cluster', 'LOOPBACK']

LOOPBACK = '127.0.0.1'
#: Futures in flight per worker: enough that a worker never waits for the next run.
WINDOW_PER_WORKER = 4
#: How long joining a scheduler may take before the command gives up [s wall].
CONNECT_TIMEOUT_S = 20.0
#: The partial table is rewritten at most this often [s wall].
FLUSH_PERIOD_S = 10.0


@dataclass
class CampaignResult:
    """What a campaign produced: the table, its summary, the files and what was run."""

    table: pa.Table
    summary: dict[str, Any]
    out_dir: Path
    ran: int
    skipped: int
    workers: int
    plots: list[Path]
    #: The scheduler's address ('' when nothing had to run) and its workers' addresses.
    scheduler_address: str = ''
    worker_addresses: tuple[str, ...] = ()


def local_cluster(workers: int, *, host: str = LOOPBACK):
    """A LocalCluster of ``workers`` single-threaded processes on ``host``, no dashboard.

    Each worker process starts with loopback DDS, QUADFTC_JIT as this process has it and
    one BLAS thread (small matrices: more threads only contend).
    """
    from distributed import LocalCluster

    env = {'ROS_AUTOMATIC_DISCOVERY_RANGE': 'LOCALHOST', 'OPENBLAS_NUM_THREADS': '1',
           'OMP_NUM_THREADS': '1', 'MKL_NUM_THREADS': '1',
           'QUADFTC_JIT': os.environ.get('QUADFTC_JIT', '1')}
    if 'PYTHONPATH' in os.environ:
        env['PYTHONPATH'] = os.environ['PYTHONPATH']
    return LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, host=host,
                        dashboard_address=None, scheduler_port=0, env=env,
                        silence_logs=logging.ERROR)


def _matching_rows(table: pa.Table | None, campaign: Campaign) -> dict[int, dict[str, Any]]:
    """Rows of ``table`` whose run index, inputs and seed are those of the campaign's run."""
    if table is None:
        return {}
    runs = {run.index: run for run in campaign.runs}
    kept = {}
    for row in table.to_pylist():
        run = runs.get(int(row['run']))
        if run is None or int(row['seed']) != run.seed:
            continue
        if all(_same(row.get(key), value) for key, value in run.inputs.items()):
            kept[run.index] = row
    return kept


def _same(a: Any, b: Any) -> bool:
    if isinstance(b, dict):  # ``parameters``: the table holds its JSON text
        return a == json.dumps(b, sort_keys=True) or a == b
    if isinstance(b, (list, tuple)):
        return isinstance(a, (list, tuple)) and len(a) == len(b) and all(
            _same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(b, float):
        return isinstance(a, (int, float)) and (a == b or (math.isnan(a) and math.isnan(b)))
    return a == b


def _fault_inputs(campaign: Campaign, run: Run) -> dict[str, Any]:
    """The first fault's motor, loss and time as flown (columns of every table)."""
    case = campaign.case(run)
    if not case.faults:
        return {'motor': 0, 'loss': math.nan, 'fault_t': math.nan}
    t, motor, loss = case.faults[0]
    return {'motor': motor, 'loss': loss, 'fault_t': t}


class _Progress:
    """One line with done/total, errors, rate and ETA, rewritten in place on a terminal."""

    def __init__(self, total: int, enabled: bool) -> None:
        self.total, self.enabled = total, enabled
        self.started = time.monotonic()
        self.last = -math.inf

    def show(self, done: int, errors: int, final: bool = False) -> None:
        now = time.monotonic()
        if not self.enabled or (not final and now - self.last < 0.5):
            return
        self.last = now
        elapsed = now - self.started
        rate = done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - done) / rate if rate > 0 else math.inf
        eta_text = time.strftime('%H:%M:%S', time.gmtime(eta)) if math.isfinite(eta) else '--'
        sys.stderr.write(f'\r  {done}/{self.total} runs, {errors} errors, {rate:.2f} runs/s, '
                         f'ETA {eta_text}  ')
        if final:
            sys.stderr.write('\n')
        sys.stderr.flush()


def run_campaign(campaign: Campaign, out_dir: Path, *, workers: int | None = None,
                 scheduler: str | None = None, resume: bool = False, quiet: bool = False,
                 plots: bool = True, fail_runs: Collection[int] = (),
                 on_row: Callable[[dict[str, Any]], None] | None = None) -> CampaignResult:
    """Run every run of ``campaign`` not already in the table; write table, summary, plots.

    Args:
        campaign: the expanded campaign (spec.load_campaign).
        out_dir: where results.parquet, summary.json and the PNGs go.
        workers: LocalCluster worker processes (default: one per core); ignored with
            ``scheduler``.
        scheduler: ``tcp://HOST:PORT`` of a running scheduler to join instead.
        resume: keep the rows of an existing table that match a run (index, inputs, seed).
        quiet: no progress line (also off when stderr is not a terminal).
        plots: write the PNGs.
        fail_runs: test hook: these run indices fly motor 5, which the cores refuse.
        on_row: called with each new row as it arrives.

    Raises:
        FileExistsError: a table exists in ``out_dir`` and ``resume`` is false.
        CampaignError: ``resume`` on a table made from another base scenario.
        ConnectionError: ``scheduler`` cannot be reached.

    """
    from distributed import Client, as_completed

    out_dir = Path(out_dir)
    table_path = out_dir / results.TABLE_NAME
    if table_path.exists() and not resume:
        raise FileExistsError(f'{table_path} exists: use --resume to continue it, or another '
                              '--out')
    existing = results.read_table(table_path) if resume and table_path.exists() else None
    base = results.base_fingerprint(campaign)
    if existing is not None:
        made_with = results.table_fingerprint(existing)
        if made_with is not None and made_with != base:
            raise CampaignError(f'{table_path} was made from another base scenario (or '
                                'duration): its rows would not be this campaign\'s; use '
                                'another --out')
    rows = _matching_rows(existing, campaign)
    # Longest first (by sim duration; stable, so equal ones keep their order): the last run
    # to finish is then a short one and no worker idles long at the end. The table is sorted
    # by run index whatever the completion order.
    todo = sorted((run for run in campaign.runs if run.index not in rows),
                  key=lambda run: -campaign.case(run).duration_s)
    jit = os.environ.get('QUADFTC_JIT')
    cluster = None
    started = time.monotonic()
    if scheduler is None:
        workers = workers or os.cpu_count() or 1
        cluster = local_cluster(workers) if todo else None
    client = None
    try:
        if todo and cluster is not None:
            client = Client(cluster)
        elif todo and scheduler:
            try:
                client = Client(scheduler, timeout=CONNECT_TIMEOUT_S)
            except (OSError, TimeoutError) as error:
                raise ConnectionError(f'cannot reach the scheduler {scheduler}: {error}') \
                    from None
        addresses: tuple[str, ...] = ()
        if client is not None:
            info = client.scheduler_info()
            addresses = tuple(info['workers'])
            scheduler_address = info['address']
            if scheduler is not None:
                workers = len(addresses) or 1
        else:
            scheduler_address = ''
        progress = _Progress(len(todo), enabled=not quiet and sys.stderr.isatty())
        new = 0
        errors = 0
        last_flush = time.monotonic()
        pending = iter(todo)
        window = max(1, (workers or 1) * WINDOW_PER_WORKER)
        # Unique per invocation: a shared scheduler may still know an earlier campaign's keys.
        token = uuid.uuid4().hex[:8]

        submitted: dict[str, Run] = {}

        def submit(run: Run):
            case = campaign.case(run)
            if run.index in fail_runs:
                t, _, loss = case.faults[0] if case.faults else (1.0, 0, 0.5)
                case = case.replace(faults=((t, 5, loss),))
            inputs = {**_fault_inputs(campaign, run), **run.inputs}
            key = f'quadftc-{campaign.name}-{token}-{run.index}'
            submitted[key] = run
            return client.submit(run_case, run.index, dataclasses.asdict(case), inputs,
                                 run.seed, jit, key=key, pure=False)

        if client is not None:
            # islice, not zip: zip would take one run too many from ``pending`` and drop it.
            futures = as_completed([submit(run) for run in itertools.islice(pending, window)])
            for future in futures:
                try:
                    row = future.result()
                except Exception as error:  # noqa: BLE001 - e.g. the worker process died
                    run = submitted[future.key]
                    row = {'run': run.index, **_fault_inputs(campaign, run), **run.inputs,
                           'seed': run.seed, 'error': f'{type(error).__name__}: {error}'}
                future.release()
                rows[int(row['run'])] = row
                new += 1
                errors += bool(row.get('error'))
                if on_row is not None:
                    on_row(row)
                following = next(pending, None)
                if following is not None:
                    futures.add(submit(following))
                progress.show(new, errors)
                if time.monotonic() - last_flush > FLUSH_PERIOD_S:
                    results.write_table(results.rows_to_table(rows.values(), campaign.keys, base),
                                        table_path)
                    last_flush = time.monotonic()
            progress.show(new, errors, final=True)
    except BaseException:
        # Interrupted (Ctrl-C) or failed: keep what was done for --resume, then stop.
        if rows:
            results.write_table(results.rows_to_table(rows.values(), campaign.keys, base),
                                table_path)
        raise
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    table = results.rows_to_table(rows.values(), campaign.keys, base)
    results.write_table(table, table_path)
    values = results.summary(table, wall_time_s=time.monotonic() - started,
                             workers=workers or 0)
    values = {'campaign': campaign.name, **values, 'ran': new, 'resumed': len(rows) - new}
    results.write_summary(values, out_dir / results.SUMMARY_NAME)
    paths = results.write_plots(table, out_dir) if plots else []
    return CampaignResult(table, values, out_dir, new, len(rows) - new, workers or 0, paths,
                          scheduler_address, addresses)
