"""Campaign scaling on Dask (issue 19): 64 runs on 1 and 2 local workers, and on a cluster.

The cluster: a scheduler and two workers started as separate processes on loopback. The
campaign: hover_fault, motors 1-4 x losses 20/40/60/100 % x 4 fault times drawn in
[0.5, 1.5) s, flown to ``--duration`` s (default 8). Each pass gets its workers ready
first (a LocalCluster, or ``dask scheduler`` + 2 x ``dask worker`` on 127.0.0.1), then
times the campaign alone: ``speedup_2_workers`` is the throughput ratio 2 workers / 1
worker. ``tables_identical``: the 1- and 2-worker tables are equal row for row (wall time
aside); ``cluster_identical``: the separate-process cluster's table equals them too.

    .venv/bin/python bench/campaign_scaling.py [--duration S] [--out DIR]

One line per pass, then the JSON (keys runs, speedup_2_workers, tables_identical,
cluster_identical, ...) as the last line. The speedup needs an idle machine.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.campaign import results  # noqa: E402
from quadftc_ros.campaign.run import LOOPBACK, local_cluster, run_campaign  # noqa: E402
from quadftc_ros.campaign.spec import parse_campaign  # noqa: E402
from quadftc_ros.campaign.worker import run_case  # noqa: E402

SPEC = {'scenario': 'hover_fault', 'seed': 64, 'count': 4,
        'vary': {'motor': [1, 2, 3, 4], 'loss': [0.2, 0.4, 0.6, 1.0],
                 'fault_t': {'uniform': [0.5, 1.49], 'grid': 0.01}}}
#: The dask command next to this interpreter (the project's venv).
DASK = str(Path(sys.executable).with_name('dask'))


def _free_port() -> int:
    with socket.socket() as sock:
        sock.bind((LOOPBACK, 0))
        return int(sock.getsockname()[1])


def _worker_env() -> dict[str, str]:
    env = dict(os.environ)
    env.update(ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST', OPENBLAS_NUM_THREADS='1',
               OMP_NUM_THREADS='1', MKL_NUM_THREADS='1',
               QUADFTC_JIT=os.environ.get('QUADFTC_JIT', '1'))
    # The workers import this checkout's package, as this process does.
    env['PYTHONPATH'] = os.pathsep.join(
        p for p in (str(Path(__file__).resolve().parents[1]), env.get('PYTHONPATH')) if p)
    return env


def _warm_up(client, campaign) -> None:
    """One short run on every worker before the clock starts.

    Imports, numba cache loads and config parsing (about 1-2 s a process) are then not
    part of the throughput.
    """
    case = campaign.case(campaign.runs[0]).replace(duration_s=0.05)
    client.run(run_case, 0, dataclasses.asdict(case), {}, 0, os.environ.get('QUADFTC_JIT'))


def _timed(campaign, out: Path, address: str) -> tuple[float, object]:
    started = time.monotonic()
    result = run_campaign(campaign, out, scheduler=address, quiet=True, plots=False)
    return time.monotonic() - started, result


def _local_pass(campaign, workers: int, out: Path) -> tuple[float, object]:
    from distributed import Client

    with local_cluster(workers) as cluster, Client(cluster) as client:
        client.wait_for_workers(workers, timeout=300)
        _warm_up(client, campaign)
        return _timed(campaign, out, cluster.scheduler_address)


def _cluster_pass(campaign, out: Path) -> tuple[float, object]:
    """``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, then the campaign."""
    from distributed import Client

    port = _free_port()
    address = f'tcp://{LOOPBACK}:{port}'
    env = _worker_env()
    logs = out / 'logs'
    logs.mkdir(parents=True, exist_ok=True)
    commands = [[DASK, 'scheduler', '--host', LOOPBACK, '--port', str(port), '--no-dashboard']]
    commands += [[DASK, 'worker', address, '--nworkers', '1', '--nthreads', '1',
                  '--host', LOOPBACK, '--no-dashboard']] * 2
    processes = []
    try:
        for index, command in enumerate(commands):
            log = (logs / f'{command[1]}{index}.log').open('w', encoding='utf-8')
            processes.append(subprocess.Popen(command, env=env, stdout=log,
                                              stderr=subprocess.STDOUT))
            if index == 0:
                time.sleep(1.0)  # the scheduler listens before the workers dial it
        with Client(address, timeout=120) as client:
            client.wait_for_workers(2, timeout=300)
            _warm_up(client, campaign)
        return _timed(campaign, out, address)
    finally:
        for process in reversed(processes):  # workers first, then the scheduler
            process.terminate()
        for process in reversed(processes):
            try:
                process.wait(timeout=30)
            except subprocess.TimeoutExpired:
                process.kill()
                process.wait()


def main(argv: list[str] | None = None) -> int:
    """Run the three passes; print the JSON last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--duration', type=float, default=8.0,
                        help='[s] sim per run (1 for a quick check: Dask overhead then counts)')
    parser.add_argument('--out', help='where the three tables go (default: a temp dir)')
    args = parser.parse_args(argv)
    campaign = parse_campaign({**SPEC, 'duration_s': args.duration}, 'campaign_scaling')
    root = Path(args.out) if args.out else Path(tempfile.mkdtemp(prefix='campaign_scaling_'))
    walls, tables = {}, {}
    for label, run in (('1_worker', lambda out: _local_pass(campaign, 1, out)),
                       ('2_workers', lambda out: _local_pass(campaign, 2, out)),
                       ('cluster', lambda out: _cluster_pass(campaign, out))):
        out = root / label
        walls[label], result = run(out)
        tables[label] = result.table
        print(f'{label}: {result.table.num_rows} runs, {result.summary["errors"]} errors, '
              f'{walls[label]:.1f} s ({result.table.num_rows / walls[label]:.2f} runs/s) on '
              f'{result.workers} workers; table {out / results.TABLE_NAME}', flush=True)
    load = os.getloadavg()  # the machine is shared: figures under load say so
    summary = {
        'runs': len(campaign.runs),
        'speedup_2_workers': round(walls['1_worker'] / walls['2_workers'], 3),
        'tables_identical': results.tables_equal(tables['1_worker'], tables['2_workers']),
        'cluster_identical': results.tables_equal(tables['1_worker'], tables['cluster']),
        'wall_s': {k: round(v, 2) for k, v in walls.items()},
        'sim_s_per_run': args.duration,
        'cpus': os.cpu_count(),
        'load_average': [round(v, 2) for v in load],
        'errors': sum(int(sum(bool(e) for e in t.column('error').to_pylist()))
                      for t in tables.values()),
    }
    print(json.dumps(summary))
    return 0


if __name__ == '__main__':
    sys.exit(main())
