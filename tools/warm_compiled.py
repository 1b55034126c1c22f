"""Compile the numba kernels once, at install time, into numba's on-disk cache.

The simulator's period and the EKF step are numba-compiled (core/compiled.py,
core/compiled_ekf.py); the first process that calls them compiles (about 20 s of CPU for
both on this machine) and leaves the result next to the sources, every later process loads
it in about half a second. Without this the first node started on a fresh clone would
compile while the runner waits for the graph to connect. ``make venv`` runs it; it does
nothing useful (and costs nothing) with QUADFTC_JIT=0 or without numba.

    .venv/bin/python tools/warm_compiled.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from quadftc_ros.core import compiled  # noqa: E402
from quadftc_ros.core.airframe import default_config_dir, load_airframe  # noqa: E402
from quadftc_ros.core.ekf import Estimator, load_ekf_config  # noqa: E402
from quadftc_ros.core.simulator import SimConfig, Simulator  # noqa: E402


def main() -> int:
    """Build an estimator (loads the EKF kernel) and step the simulator (its kernel)."""
    started = time.perf_counter()
    if not compiled.enabled():
        print('warm_compiled: numba disabled or missing: nothing to compile')
        return 0
    nominal = load_airframe(section='nominal')
    Estimator(load_ekf_config(default_config_dir() / 'ekf.yaml'), nominal)
    sim = Simulator(SimConfig(initial_position=np.array([0.0, 0.0, 2.0])),
                    load_airframe(section='truth'))
    for _ in range(3):
        sim.step(sim.motor_command)
    print(f'warm_compiled: kernels ready in {time.perf_counter() - started:.1f} s')
    return 0


if __name__ == '__main__':
    sys.exit(main())
