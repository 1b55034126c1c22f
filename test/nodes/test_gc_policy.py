"""Collector policy of the node processes (nodes/gc_policy.py): start-up heap frozen."""

from __future__ import annotations

import gc
import json

import pytest

from quadftc_ros.nodes import gc_policy


@pytest.fixture
def unfrozen():
    yield
    gc.unfreeze()  # the test process's heap goes back to normal collection


def test_every_collection_is_counted_per_generation():
    monitor = gc_policy.GcMonitor()
    try:
        gc.collect(0)
        gc.collect(2)
    finally:
        monitor.close()
    assert monitor.count[0] >= 1 and monitor.count[2] >= 1
    assert monitor.max_ms[2] > 0.0
    assert monitor.total_ms[2] >= monitor.max_ms[2]
    counted = monitor.count[2]
    gc.collect(2)
    assert monitor.count[2] == counted  # closed: nothing more added


def test_the_startup_heap_is_frozen_and_the_flight_counts_start_afresh(unfrozen):
    monitor = gc_policy.GcMonitor()
    try:
        gc.collect(1)
        frozen = gc_policy.freeze_startup_heap(monitor)
    finally:
        monitor.close()
    # A pytest process holds tens of thousands of objects; all of them are frozen now.
    # (the count may shrink by a few objects freed since: frozen is not immortal)
    assert frozen > 10000 and abs(gc.get_freeze_count() - frozen) < 100
    assert monitor.frozen == frozen
    assert monitor.count == [0, 0, 0]  # the start-up collection is not a flight pause
    assert monitor.startup_collect_ms > 0.0


def test_a_full_collection_after_the_freeze_does_not_traverse_the_startup_heap(unfrozen):
    gc.collect()
    started = gc.get_stats()[2]['collected']
    gc_policy.freeze_startup_heap()
    assert gc.get_freeze_count() > 10000
    # Fewer objects tracked by the collector than frozen: the frozen ones are not walked.
    assert len(gc.get_objects()) < gc.get_freeze_count()
    assert gc.get_stats()[2]['collected'] >= started


def test_the_freeze_can_be_turned_off_for_comparison(monkeypatch, unfrozen):
    monkeypatch.setenv(gc_policy.FREEZE_VARIABLE, '0')
    assert gc_policy.freeze_startup_heap() == 0
    assert gc.get_freeze_count() == 0


def test_the_figures_are_left_for_the_benchmark(tmp_path, monkeypatch):
    monkeypatch.setenv('QUADFTC_STATS_DIR', str(tmp_path))
    monitor = gc_policy.GcMonitor()
    monitor.close()
    monitor.write('ekf')
    figures = json.loads((tmp_path / 'ekf.gc.json').read_text())
    assert figures['collections'] == [0, 0, 0]
    assert set(figures) == {'frozen_objects', 'startup_collect_ms', 'collections',
                            'total_ms', 'max_ms'}
