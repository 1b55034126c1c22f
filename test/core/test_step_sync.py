"""StepSync: lockstep alignment fires exactly when a step's inputs are in."""

import pytest

from quadftc_ros.core.step_sync import StepSync


def make_sync(**kwargs) -> StepSync:
    return StepSync({'setpoint': 0, 'fdi': -1}, **kwargs)


def test_step_waits_for_every_secondary_of_its_step():
    sync = make_sync()
    sync.push_primary(5, 'odom5', wall_time=0.0)
    sync.push_secondary('setpoint', 5, 'sp5')
    assert sync.poll(0.0) == []
    sync.push_secondary('fdi', 4, 'fdi4')
    ready = sync.poll(0.0)
    assert [r.step for r in ready] == [5]
    assert ready[0].secondary == {'setpoint': 'sp5', 'fdi': 'fdi4'}
    assert ready[0].stale == []


def test_newer_primary_flushes_the_pending_step_as_stale():
    sync = make_sync()
    sync.push_secondary('fdi', 4, 'fdi4')
    sync.push_secondary('setpoint', 4, 'sp4')
    sync.push_primary(5, 'odom5', wall_time=0.0)
    sync.push_primary(6, 'odom6', wall_time=0.01)
    ready = sync.poll(0.01)
    assert [r.step for r in ready] == [5]
    assert ready[0].secondary['setpoint'] == 'sp4'
    assert ready[0].stale == ['setpoint']
    assert sync.stale_count == 1


def test_timeout_fires_with_latest_inputs():
    sync = make_sync(timeout_s=0.1)
    sync.push_secondary('fdi', 2, 'fdi2')
    sync.push_primary(3, 'odom3', wall_time=1.0)
    assert sync.poll(1.05) == []
    ready = sync.poll(1.1)
    assert [r.step for r in ready] == [3]
    assert ready[0].secondary['setpoint'] is None


def test_optional_secondary_is_not_waited_for_until_it_appears():
    sync = make_sync(optional_before=('fdi',))
    sync.push_secondary('setpoint', 0, 'sp0')
    sync.push_primary(0, 'odom0', wall_time=0.0)
    assert [r.step for r in sync.poll(0.0)] == [0]
    sync.push_secondary('fdi', 0, 'fdi0')
    sync.push_primary(1, 'odom1', wall_time=0.0)
    sync.push_secondary('setpoint', 1, 'sp1')
    ready = sync.poll(0.0)
    assert ready[0].secondary == {'setpoint': 'sp1', 'fdi': 'fdi0'}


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
