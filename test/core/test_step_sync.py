"""StepSync: lockstep alignment fires exactly when a step's inputs are in."""

import pytest

from quadftc_ros.core.step_sync import StepSync


def make_sync(**kwargs) -> StepSync:
    return StepSync({'setpoint': 0, 'fdi': -1}, **kwargs)


def test_step_waits_for_every_secondary_of_its_step():
    sync = make_sync()
    sync.push_secondary('setpoint', 5, 'sp5')
    sync.push_primary(5, 'odom5', wall_time=0.0)
    assert [r.step for r in sync.poll(0.0)] == [5]  # first step: fdi(4) can never come
    sync.push_primary(6, 'odom6', wall_time=0.0)
    sync.push_secondary('setpoint', 6, 'sp6')
    assert sync.poll(0.0) == []
    sync.push_secondary('fdi', 5, 'fdi5')
    ready = sync.poll(0.0)
    assert [r.step for r in ready] == [6]
    assert ready[0].secondary == {'setpoint': 'sp6', 'fdi': 'fdi5'}
    assert ready[0].stale == []


def test_first_step_rule_does_not_depend_on_arrival_order():
    results = {}
    for name in ('fdi_first', 'odom_first'):
        sync = make_sync(optional_before=('fdi',))
        if name == 'fdi_first':
            sync.push_secondary('fdi', 0, 'fdi0')  # fdi(0) overtakes odom(1) in one run only
        sync.push_secondary('setpoint', 0, 'sp0')
        sync.push_primary(0, 'odom0', wall_time=0.0)
        first = sync.poll(0.0)
        sync.push_secondary('setpoint', 1, 'sp1')
        sync.push_primary(1, 'odom1', wall_time=0.0)
        second = sync.poll(0.0)
        if name == 'odom_first':
            assert second == []  # step 1 waits for fdi(0), it is not skipped
            sync.push_secondary('fdi', 0, 'fdi0')
            second = sync.poll(0.0)
        results[name] = [(r.step, r.secondary) for r in first + second]
    assert results['fdi_first'] == results['odom_first']


def test_optional_secondary_without_a_producer_is_not_waited_for():
    sync = StepSync({'fdi': -1}, optional_before=('fdi',), source_present=lambda name: False)
    for step in range(3):
        sync.push_primary(step, step, wall_time=0.0)
        assert [r.step for r in sync.poll(0.0)] == [step]


def test_newer_primary_waits_for_the_pending_step_instead_of_skipping_it():
    sync = make_sync()
    sync.push_secondary('setpoint', 4, 'sp4')
    sync.push_primary(4, 'odom4', wall_time=0.0)
    assert [r.step for r in sync.poll(0.0)] == [4]
    sync.push_secondary('fdi', 4, 'fdi4')
    sync.push_primary(5, 'odom5', wall_time=0.0)
    sync.push_primary(6, 'odom6', wall_time=0.01)  # the setpoint producer is slow
    assert sync.poll(0.01) == []
    sync.push_secondary('setpoint', 5, 'sp5')
    ready = sync.poll(0.02)
    assert [r.step for r in ready] == [5]
    assert ready[0].stale == [] and sync.stale_count == 0


def test_timeout_fires_with_latest_inputs():
    sync = make_sync(timeout_s=0.1)
    sync.push_secondary('fdi', 2, 'fdi2')
    sync.push_primary(3, 'odom3', wall_time=1.0)
    assert sync.poll(1.05) == []
    ready = sync.poll(1.1)
    assert [r.step for r in ready] == [3]
    assert ready[0].secondary['setpoint'] is None


def test_repeated_primary_is_ignored():
    sync = make_sync(lockstep=False)
    sync.push_primary(1, 'a', 0.0)
    assert len(sync.poll(0.0)) == 1
    sync.push_primary(1, 'a again', 0.0)
    assert sync.poll(0.0) == []
    assert sync.duplicate_count == 1


def test_realtime_fires_every_primary_at_once():
    sync = make_sync(lockstep=False)
    sync.push_primary(7, 'odom7', 0.0)
    ready = sync.poll(0.0)
    assert [r.step for r in ready] == [7]


def test_invalid_timeout_is_rejected():
    with pytest.raises(ValueError, match='timeout_s'):
        StepSync({}, timeout_s=0.0)
