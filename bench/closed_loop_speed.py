"""Closed-loop speed (issue 16): real-time factor of the headless loop, shipped configuration.

The flight is the control bench's nominal one (bench/control_scenarios.py ``run()``: seed 1,
sensor noise on, the project's EKF and FDI, adaptive NDI rate loop, the waypoint reference,
20 s). Only ``ClosedLoop.run`` is timed (building the loop reads YAML files). Prints a few
progress lines, then ONE JSON object as the last line:

  closed_loop_rtf       simulated s per wall s, best of ``--repeats`` (3) fresh loops
  closed_loop_rtf_cpu   simulated s per CPU second (process time), best of the same runs
  us_per_step           best wall time of one 10 ms step [us]
  profile_top           the five largest cumulative shares of one cProfiled run (the loop's
                        own ``run``/``step`` frames, 100 % by definition, left out)
  loadavg_1min          the machine's load at the end (the machine is shared)
  jit                   whether the compiled kernels ran (numba present, QUADFTC_JIT not 0)

No RotorPy here: the side-by-side comparison with it is made outside the project.

    .venv/bin/python bench/closed_loop_speed.py [--repeats 3] [--duration 20]
"""

from __future__ import annotations

import argparse
import cProfile
import json
import os
import pstats
import sys
import time
from pathlib import Path

# Small-matrix arithmetic: BLAS worker threads only contend on a shared machine.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
os.environ.setdefault('OMP_NUM_THREADS', '1')

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(ROOT / 'bench'))

import numpy as np  # noqa: E402

from quadftc_ros.core import compiled  # noqa: E402
from quadftc_ros.core.airframe import default_config_dir  # noqa: E402
from quadftc_ros.core.closed_loop import ClosedLoop  # noqa: E402
from quadftc_ros.core.ekf import Estimator, load_ekf_config  # noqa: E402
from quadftc_ros.core.fdi import FaultDetector, load_fdi_config  # noqa: E402
from quadftc_ros.core.param_files import load_node_parameters  # noqa: E402
from quadftc_ros.core.sensors import SensorNoiseConfig  # noqa: E402
from quadftc_ros.core.simulator import SimConfig  # noqa: E402

#: Frames that contain the whole run by construction (left out of profile_top).
_WRAPPERS = ('closed_loop.py', ('run', 'step'))


def nominal_loop(seed: int = 1) -> ClosedLoop:
    """The loop of bench/control_scenarios.py ``run()`` with its defaults (nominal flight)."""
    import control_scenarios as bench

    cfg = SimConfig(initial_position=bench.START, seed=seed, fault_schedule=[],
                    noise=SensorNoiseConfig(enabled=True))
    config_dir = default_config_dir()
    return ClosedLoop(cfg, airframe_truth=bench.TRUTH, airframe_nominal=bench.NOMINAL,
                      rate_controller='adaptive_ndi',
                      estimator=Estimator(load_ekf_config(config_dir / 'ekf.yaml'),
                                          bench.NOMINAL),
                      fault_detector=FaultDetector(load_fdi_config(config_dir / 'fdi.yaml'),
                                                   bench.NOMINAL),
                      setpoint_fn=bench.reference(), rng=np.random.default_rng(seed),
                      rate_config=load_node_parameters('rate_controller'))


def timed_runs(duration: float, repeats: int) -> tuple[float, float]:
    """(best wall s, best CPU s) of ``repeats`` runs of ``duration`` [s], each a fresh loop."""
    best_wall, best_cpu = float('inf'), float('inf')
    for index in range(repeats):
        loop = nominal_loop()
        start, start_cpu = time.perf_counter(), time.process_time()
        loop.run(duration)
        wall, cpu = time.perf_counter() - start, time.process_time() - start_cpu
        best_wall, best_cpu = min(best_wall, wall), min(best_cpu, cpu)
        print(f'run {index + 1}/{repeats}: {duration / wall:.1f}x real time '
              f'({duration / cpu:.1f}x per CPU second)', flush=True)
    return best_wall, best_cpu


def profile_top(duration: float, count: int = 5) -> list[dict]:
    """The ``count`` largest cumulative-time shares of one profiled run, largest first."""
    loop = nominal_loop()
    profiler = cProfile.Profile()
    profiler.enable()
    loop.run(duration)
    profiler.disable()
    stats = pstats.Stats(profiler).stats
    rows = []
    total = 0.0
    for (filename, _line, name), (_cc, _nc, _tt, cumulative, _callers) in stats.items():
        if Path(filename).name == _WRAPPERS[0] and name in _WRAPPERS[1]:
            total = max(total, cumulative)
            continue
        if filename == '~' and name.startswith('<method \'disable\''):
            continue
        rows.append((cumulative, f'{Path(filename).name}:{name}'))
    rows.sort(reverse=True)
    return [{'function': where, 'share': round(cumulative / total, 3)}
            for cumulative, where in rows[:count]]


def main(argv: list[str] | None = None) -> int:
    """Measure and print the JSON summary last."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=3)
    parser.add_argument('--duration', type=float, default=20.0, help='[s] of sim time')
    args = parser.parse_args(argv)
    wall, cpu = timed_runs(args.duration, args.repeats)
    top = profile_top(args.duration)
    steps = round(args.duration / 0.01)
    print(json.dumps({
        'closed_loop_rtf': round(args.duration / wall, 2),
        'closed_loop_rtf_cpu': round(args.duration / cpu, 2),
        'us_per_step': round(1e6 * wall / steps, 1),
        'duration_s': args.duration,
        'repeats': args.repeats,
        'profile_top': top,
        'loadavg_1min': round(os.getloadavg()[0], 2),
        'jit': compiled.enabled(),
    }))
    return 0


if __name__ == '__main__':
    sys.exit(main())
