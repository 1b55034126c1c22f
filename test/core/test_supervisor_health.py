"""The supervisor's watchdog inputs (core/supervisor_health.py): monitor and lateness guard."""

from __future__ import annotations

import math

import pytest

from quadftc_ros.core.supervisor_health import (
    LATE_DEFER_MAX_S,
    LATE_S,
    HealthMonitor,
    LatenessGuard,
)

REPORT = 0.1  # [s] input report period (10 steps at 100 Hz)


def test_the_monitor_keeps_the_newest_stamp_and_when_it_last_moved():
    monitor = HealthMonitor()
    monitor.seen('odom', 1.00, now=10.0)
    monitor.seen('odom', 0.90, now=10.5)  # older stamp: not a sign of life
    assert monitor.report.last_seen == {'odom': 1.00} and monitor.moved == {'odom': 10.0}
    monitor.silence(now=10.7)
    assert monitor.report.silent_for['odom'] == pytest.approx(0.7, abs=1e-12)
    monitor.silence(now=10.7, listening_since=10.6)  # silence counts from listening on
    assert monitor.report.silent_for['odom'] == pytest.approx(0.1, abs=1e-12)


def test_a_supervisor_keeping_up_is_never_behind():
    guard = LatenessGuard(REPORT)
    for k in range(200):  # 100 Hz, a constant 3 ms transport delay
        assert not guard.behind(k * 0.01, now=100.0 + k * 0.01 + 0.003)
    assert guard.deferrals == 0 and guard.listening_since == -math.inf


def test_a_paused_supervisor_defers_judging_and_listens_again_one_report_later():
    guard = LatenessGuard(REPORT)
    for k in range(100):
        guard.behind(k * 0.01, now=100.0 + k * 0.01)
    # Stopped 0.35 s (SIGSTOP): its queue now hands it the step after the pause, late.
    now = 100.0 + 0.99 + 0.35
    assert guard.behind(1.00, now=now)
    # 0.34 s later than the best recent delay, less what that may creep in 0.35 s (0.1/s).
    assert guard.deferrals == 1 and guard.lateness == pytest.approx(0.34 - 0.035, abs=1e-9)
    assert guard.listening_since == pytest.approx(now + REPORT)
    # Catching up (one queued step per ms): still behind while the delay exceeds LATE_S.
    t = 1.00
    while guard.behind(t, now=now):
        t, now = t + 0.01, now + 0.001
    # Caught up (delay back within LATE_S of the crept baseline) well before the limit.
    assert (now - t) - 100.0 <= LATE_S + LATE_DEFER_MAX_S * 0.1 and now - 101.34 < 0.1
    assert guard.listening_since == pytest.approx(now + REPORT)  # from the catch-up on
    assert guard.lateness is None


def test_a_supervisor_that_stays_behind_judges_again_after_the_defer_limit():
    guard = LatenessGuard(REPORT)
    guard.behind(0.0, now=100.0)
    now, t = 100.5, 0.01  # 0.49 s late, and it stays so
    assert guard.behind(t, now)
    while guard.behind(t, now):
        t, now = t + 0.001, now + 0.001
    assert now - 100.5 == pytest.approx(LATE_DEFER_MAX_S, abs=0.002)
    assert guard.deferrals == 1
