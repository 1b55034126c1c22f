"""Full-graph performance: lockstep real-time factor against a bare relay chain, realtime latency.

Measures, in one run:
- lockstep_rtf: the whole graph (every node its own process, 100 Hz, no recorder) in
  lockstep, sim seconds per wall second over a hover-with-fault scenario, from the sim's
  release to the end (process start-up and discovery excluded; with them:
  lockstep_rtf_with_startup);
- chain_hops: messages in series per lockstep step (sim -> ekf -> rate_controller -> sim);
- limit_rtf: a bare DDS relay chain of minimal nodes with the same number of hops;
- realtime_latency_p50_ms / p99_ms: sensor stamp to motor command received by the sim, in
  realtime mode (reported by the sim on /sim/status);
- timeouts (lockstep) and overruns (realtime) over the realtime run (default 600 s, the
  issue's 10 minutes; `--realtime-s` shortens it for a quick look);
- cpu_per_node: CPU seconds per sim second of each node process in the lockstep run.

Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from relay_chain import measure_relay_chain  # noqa: E402

from quadftc_ros.runner.graph import run_scenario  # noqa: E402
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

CHAIN_HOPS = 3


def _cpu_seconds(log_dir: Path) -> dict[str, float]:
    path = log_dir / 'cpu_seconds.json'
    return json.loads(path.read_text()) if path.exists() else {}


def _sim_status(log_dir: Path) -> dict[str, float]:
    path = log_dir / 'sim_status.json'
    return json.loads(path.read_text()) if path.exists() else {}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lockstep-s', type=float, default=30.0, help='lockstep run [sim s]')
    parser.add_argument('--realtime-s', type=float, default=600.0, help='realtime run [s]')
    parser.add_argument('--scenario', default='hover_fault')
    args = parser.parse_args(argv)

    work = Path(tempfile.mkdtemp(prefix='quadftc-graph-perf-'))
    limit = measure_relay_chain(CHAIN_HOPS, steps=2000, log_dir=work / 'relay')

    scenario = load_scenario(args.scenario)
    scenario.duration_s = args.lockstep_s
    scenario.end_on_landed = False
    lockstep = run_scenario(scenario, bag=None, quiet=True, log_dir=work / 'lockstep')
    cpu = _cpu_seconds(work / 'lockstep')
    lockstep_status = _sim_status(work / 'lockstep')

    realtime_scenario = load_scenario(args.scenario)
    realtime_scenario.mode = 'realtime'
    realtime_scenario.duration_s = args.realtime_s
    realtime_scenario.end_on_landed = False
    started = time.monotonic()
    realtime = run_scenario(realtime_scenario, bag=None, quiet=True,
                            log_dir=work / 'realtime')
    realtime_status = _sim_status(work / 'realtime')

    result = {
        'lockstep_rtf': round(lockstep.running_real_time_factor, 3),
        'lockstep_rtf_with_startup': round(lockstep.real_time_factor, 3),
        'lockstep_reason': lockstep.reason,
        'chain_hops': CHAIN_HOPS,
        'limit_rtf': round(limit['rtf'], 3),
        'lockstep_vs_limit': round(lockstep.running_real_time_factor / limit['rtf'], 3),
        'realtime_latency_p50_ms': realtime_status.get('latency_p50_ms'),
        'realtime_latency_p99_ms': realtime_status.get('latency_p99_ms'),
        'realtime_latency_samples': realtime_status.get('latency_samples'),
        'realtime_run_s': round(time.monotonic() - started, 1),
        'realtime_reason': realtime.reason,
        'timeouts': int(lockstep_status.get('timeouts', -1)),
        'overruns': int(realtime_status.get('overruns', -1)),
        'cpu_total': round(sum(cpu.values()) / max(lockstep.sim_time_s, 1e-9), 3),
        'cpu_per_node': {name: round(seconds / max(lockstep.sim_time_s, 1e-9), 3)
                         for name, seconds in sorted(cpu.items())},
    }
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
