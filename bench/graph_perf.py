"""Full-graph performance: CPU per sim second, lockstep speed, realtime deadline (issue 15).

Measures, in one run (issue 15's figures):
- limit_rtf: a bare DDS relay chain of minimal nodes with the graph's number of hops in
  series (sim -> ekf -> rate_controller -> sim: ``chain_hops``), steps per wall second;
- lockstep_rtf: the whole graph in lockstep (100 Hz, with the recorder), sim seconds per
  wall second over a hover-with-fault scenario, from the sim's release to the end (process
  start-up and discovery excluded; with them: lockstep_rtf_with_startup);
- cpu_per_sim_s_total: CPU seconds per sim second of the seven nodes (the recorder on its
  own: cpu_recorder_per_sim_s), cpu_per_node (per process: with ``--compose`` a process
  holds several nodes), algorithm_us_per_step (per node: wall time inside its step
  computation, core calls + encoding + publishing, from the nodes' own statistics);
- realtime_latency_p50_ms / p99_ms: step k's outputs out -> motor command stamped k back at
  the sim, realtime mode, over ``--realtime-s`` (default 600 s, the issue's 10 minutes);
  overruns (steps started more than a period late), own_step_fraction (steps whose own
  command came back before the next step began), timeouts (lockstep);
- loaded_realtime_latency_p99_ms / loaded_overruns_fraction: the same realtime run with a
  CPU burner (a busy loop) on one core (``--loaded-s``, default 120 s).

``--compose`` runs the graph with that process layout (runner/graph.py COMPOSE_PRESETS),
``--layouts`` measures several layouts in the same run (CPU and lockstep only).
Last line: one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from relay_chain import measure_relay_chain  # noqa: E402

from quadftc_ros.runner.graph import (  # noqa: E402
    check_rt_priority,
    parse_compose,
    run_scenario,
)
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

CHAIN_HOPS = 3
SEVEN_NODES = ('sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
               'position_controller', 'supervisor')
BUSY_LOOP = 'while True:\n    pass\n'


def _json(path: Path) -> dict:
    return json.loads(path.read_text()) if path.exists() else {}


def _node_statistics(log_dir: Path) -> dict[str, dict]:
    return {path.name.split('.')[0]: _json(path) for path in sorted(log_dir.glob('*.stats.json'))}


def _run(scenario_name: str, mode: str, duration_s: float, work: Path, label: str,
         compose, record: bool, rt_priority: int | None = None, equal_nice: bool = False):
    scenario = load_scenario(scenario_name)
    scenario.mode = mode
    scenario.duration_s = duration_s
    scenario.end_on_landed = False
    log_dir = work / label
    bag = (work / f'{label}.mcap') if record else None
    result = run_scenario(scenario, bag=bag, quiet=True, log_dir=log_dir, compose=compose,
                          rt_priority=rt_priority if mode == 'realtime' else None,
                          chain_first=False if equal_nice else None)
    return result, log_dir


def _gc_pauses(log_dir: Path) -> dict[str, float]:
    """Longest garbage-collector pause of each process in flight [ms] (nodes/gc_policy.py)."""
    return {path.name.split('.')[0]: max(_json(path).get('max_ms', [0.0]))
            for path in sorted(log_dir.glob('*.gc.json'))}


def _lockstep_figures(result, log_dir: Path) -> dict:
    sim_s = max(result.sim_time_s, 1e-9)
    cpu = _json(log_dir / 'cpu_seconds.json')
    recorder = cpu.pop('recorder', 0.0)
    stats = _node_statistics(log_dir)
    return {
        'lockstep_rtf': round(result.running_real_time_factor, 3),
        'lockstep_rtf_with_startup': round(result.real_time_factor, 3),
        'lockstep_reason': result.reason,
        'cpu_per_sim_s_total': round(sum(cpu.values()) / sim_s, 3),
        'cpu_recorder_per_sim_s': round(recorder / sim_s, 3),
        'cpu_per_node': {name: round(seconds / sim_s, 3) for name, seconds in sorted(cpu.items())},
        'algorithm_us_per_step': {name: stats[name].get('compute_us_per_step')
                                  for name in SEVEN_NODES if name in stats},
        'timeouts': int(_json(log_dir / 'sim_status.json').get('timeouts', -1)),
    }


def _realtime_figures(result, log_dir: Path) -> dict:
    status = _json(log_dir / 'sim_status.json')
    steps = max(float(status.get('step', 0) or 0), 1.0)
    return {
        'p50': status.get('latency_p50_ms'), 'p99': status.get('latency_p99_ms'),
        'samples': status.get('latency_samples'), 'overruns': int(status.get('overruns', -1)),
        'overruns_fraction': round(float(status.get('overruns', 0)) / steps, 5),
        'own_step_fraction': status.get('own_step_fraction'),
        'gc_max_pause_ms': _gc_pauses(log_dir),
        'reason': result.reason, 'modes': result.modes,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--lockstep-s', type=float, default=30.0, help='lockstep run [sim s]')
    parser.add_argument('--realtime-s', type=float, default=600.0, help='realtime run [s]')
    parser.add_argument('--loaded-s', type=float, default=120.0,
                        help='realtime run with a CPU burner on one core [s] (0: skip)')
    parser.add_argument('--scenario', default='hover_fault')
    parser.add_argument('--compose', default='', help='process layout (default: one process '
                        'per node; e.g. two-process)')
    parser.add_argument('--layouts', default='', help="also measure these layouts' lockstep "
                        "CPU in the same run, e.g. 'separate,two-process'")
    parser.add_argument('--rt-priority', type=int, default=None,
                        help='realtime runs with the nodes SCHED_FIFO (quadftc run '
                             '--rt-priority N)')
    parser.add_argument('--equal-nice', action='store_true',
                        help='realtime runs with every node at the same niceness (quadftc '
                             'run --equal-nice; default: chain first)')
    args = parser.parse_args(argv)
    compose = parse_compose(args.compose) if args.compose else None
    if args.rt_priority is not None:
        check_rt_priority(args.rt_priority)

    work = Path(tempfile.mkdtemp(prefix='quadftc-graph-perf-'))
    limit = measure_relay_chain(CHAIN_HOPS, steps=2000, log_dir=work / 'relay')
    lockstep, log_dir = _run(args.scenario, 'lockstep', args.lockstep_s, work, 'lockstep',
                             compose, record=True)
    result = {'layout': args.compose or 'separate', 'chain_hops': CHAIN_HOPS,
              'rt_priority': args.rt_priority,
              'chain_first_nice': args.rt_priority is None and not args.equal_nice,
              'limit_rtf': round(limit['rtf'], 3)}
    result.update(_lockstep_figures(lockstep, log_dir))
    result['lockstep_vs_limit'] = round(result['lockstep_rtf'] / result['limit_rtf'], 3)

    for layout in [name for name in args.layouts.split(',') if name]:
        other = None if layout == 'separate' else parse_compose(layout)
        run, other_dir = _run(args.scenario, 'lockstep', args.lockstep_s, work,
                              f'lockstep-{layout}', other, record=True)
        figures = _lockstep_figures(run, other_dir)
        result.setdefault('layouts', {})[layout] = {
            key: figures[key] for key in ('lockstep_rtf', 'cpu_per_sim_s_total',
                                          'cpu_recorder_per_sim_s', 'cpu_per_node')}

    if args.realtime_s > 0:
        started = time.monotonic()
        realtime, rt_dir = _run(args.scenario, 'realtime', args.realtime_s, work, 'realtime',
                                compose, record=True, rt_priority=args.rt_priority,
                                equal_nice=args.equal_nice)
        rt = _realtime_figures(realtime, rt_dir)
        result.update({
            'realtime_latency_p50_ms': rt['p50'], 'realtime_latency_p99_ms': rt['p99'],
            'realtime_latency_samples': rt['samples'], 'overruns': rt['overruns'],
            'own_step_fraction': rt['own_step_fraction'],
            'realtime_run_s': round(time.monotonic() - started, 1),
            'realtime_gc_max_pause_ms': rt['gc_max_pause_ms'],
            'realtime_reason': rt['reason'], 'realtime_modes': rt['modes']})
    if args.loaded_s > 0:
        burner = subprocess.Popen([sys.executable, '-c', BUSY_LOOP])
        try:
            loaded, loaded_dir = _run(args.scenario, 'realtime', args.loaded_s, work,
                                      'loaded', compose, record=True,
                                      rt_priority=args.rt_priority,
                                      equal_nice=args.equal_nice)
        finally:
            burner.kill()
            burner.wait()
        rt = _realtime_figures(loaded, loaded_dir)
        result.update({
            'loaded_realtime_latency_p50_ms': rt['p50'],
            'loaded_realtime_latency_p99_ms': rt['p99'],
            'loaded_overruns': rt['overruns'],
            'loaded_overruns_fraction': rt['overruns_fraction'],
            'loaded_own_step_fraction': rt['own_step_fraction'],
            'loaded_gc_max_pause_ms': rt['gc_max_pause_ms'],
            'loaded_reason': rt['reason'], 'loaded_modes': rt['modes']})
    result['load_average'] = [round(v, 2) for v in os.getloadavg()]
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
