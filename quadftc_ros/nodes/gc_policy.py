"""Garbage-collector policy of a node process: no collector pause through the start-up heap.

CPython's cyclic collector runs a full (generation 2) collection now and then; it traverses
every tracked object of the process, and a node's heap after start-up is large (rclpy, the
message classes, numpy, scipy, numba's compiled kernels: about 50 000 to 200 000 objects).
Such a pause costs 15-60 ms on this machine, several 10 ms periods: in realtime a deadline
miss that no algorithm caused, at a time nobody chose (measured: bench/graph_perf.py, the
``gc`` figures of each process). Almost all of that heap is made once and lives as long as
the process, so after the nodes are built the process collects once and *freezes* what is
left (``gc.freeze``: moved to a permanent generation that collections never traverse). The
collector keeps running for what the flight allocates (messages, arrays: young objects,
sub-millisecond collections), so reference cycles made later are still freed; only the
frozen start-up objects are never collected, which they would not have been anyway.

Every collection's pause is measured (``gc.callbacks``, two clock reads each) and left at
exit in ``$QUADFTC_STATS_DIR/<process>.gc.json`` for the benchmarks: per generation the
number of collections, their total and their longest pause [ms].

``QUADFTC_GC_FREEZE=0`` keeps CPython's default behaviour (for comparison).
"""

from __future__ import annotations

import gc
import json
import os
import time

__all__ = ['GcMonitor', 'freeze_startup_heap', 'FREEZE_VARIABLE']

#: Environment variable: '0' leaves the collector as CPython has it (no freeze).
FREEZE_VARIABLE = 'QUADFTC_GC_FREEZE'


class GcMonitor:
    """Pause of every garbage collection of this process, per generation [ms]."""

    def __init__(self) -> None:
        self.count = [0, 0, 0]
        self.total_ms = [0.0, 0.0, 0.0]
        self.max_ms = [0.0, 0.0, 0.0]
        self.frozen = 0
        self.startup_collect_ms = 0.0
        self._started: float | None = None
        gc.callbacks.append(self._callback)

    def _callback(self, phase: str, info: dict) -> None:
        if phase == 'start':
            self._started = time.perf_counter()
            return
        if self._started is None:
            return
        pause_ms = (time.perf_counter() - self._started) * 1e3
        self._started = None
        generation = int(info.get('generation', 0))
        self.count[generation] += 1
        self.total_ms[generation] += pause_ms
        self.max_ms[generation] = max(self.max_ms[generation], pause_ms)

    def reset(self) -> None:
        """Forget the collections counted so far."""
        self.count = [0, 0, 0]
        self.total_ms = [0.0, 0.0, 0.0]
        self.max_ms = [0.0, 0.0, 0.0]

    def close(self) -> None:
        """Stop measuring (idempotent)."""
        if self._callback in gc.callbacks:
            gc.callbacks.remove(self._callback)

    def as_dict(self) -> dict:
        """Collections, total and longest pause per generation, and how much was frozen."""
        return {'frozen_objects': self.frozen,
                'startup_collect_ms': round(self.startup_collect_ms, 3),
                'collections': list(self.count),
                'total_ms': [round(v, 3) for v in self.total_ms],
                'max_ms': [round(v, 3) for v in self.max_ms]}

    def write(self, label: str) -> None:
        """Leave the figures in $QUADFTC_STATS_DIR/<label>.gc.json (nothing when unset)."""
        folder = os.environ.get('QUADFTC_STATS_DIR')
        if not folder:
            return
        try:
            with open(os.path.join(folder, f'{label}.gc.json'), 'w',
                      encoding='utf-8') as handle:
                json.dump(self.as_dict(), handle, sort_keys=True)
        except OSError:
            pass  # a developer aid: never a reason to fail a shutdown


def freeze_startup_heap(monitor: GcMonitor | None = None) -> int:
    """Collect once, then freeze every object left: the start-up heap is never traversed again.

    Returns the number of objects frozen (0 when disabled by QUADFTC_GC_FREEZE=0). The
    monitor's counts restart here: they are the flight's collections, the start-up one is
    ``startup_collect_ms``.
    """
    if os.environ.get(FREEZE_VARIABLE, '1').strip() == '0':
        return 0
    started = time.perf_counter()
    gc.collect()
    gc.freeze()
    frozen = gc.get_freeze_count()
    if monitor is not None:
        monitor.reset()
        monitor.frozen = frozen
        monitor.startup_collect_ms = (time.perf_counter() - started) * 1e3
    return frozen
