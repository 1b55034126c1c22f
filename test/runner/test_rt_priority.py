"""Real-time priorities of the graph's processes (quadftc run --rt-priority N)."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest

from quadftc_ros.runner.environment import graph_environment, isolated_domain
from quadftc_ros.runner.graph import RT_PRIORITY_OFFSET, check_rt_priority, rt_prefix

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')


def test_the_sim_gets_the_priority_and_the_chain_comes_next():
    assert rt_prefix(('sim',), 50) == ['chrt', '-f', '50']
    assert rt_prefix(('rate_controller',), 50) == ['chrt', '-f', '45']
    assert rt_prefix(('supervisor',), 50) == ['chrt', '-f', '35']
    # A composed process runs at its most urgent member's priority.
    assert rt_prefix(('fdi', 'ekf'), 50) == ['chrt', '-f', '45']
    assert rt_prefix(('recorder',), 50) == []  # logging never takes time from the flight
    assert rt_prefix(('sim',), None) == []
    assert set(RT_PRIORITY_OFFSET) == {'sim', 'ekf', 'fdi', 'rate_controller',
                                       'attitude_controller', 'position_controller',
                                       'supervisor'}


def test_a_priority_out_of_range_is_refused():
    for bad in (0, 15, 100):
        with pytest.raises(ValueError, match='rt-priority'):
            check_rt_priority(bad)


def _domain_of(pid: int) -> int | None:
    """ROS_DOMAIN_ID of a process (None if gone or unset): this graph's, not another's."""
    try:
        environ = Path(f'/proc/{pid}/environ').read_bytes().split(b'\0')
    except OSError:
        return None
    value = next((v for v in environ if v.startswith(b'ROS_DOMAIN_ID=')), None)
    return int(value.split(b'=', 1)[1]) if value else None


def _fifo_allowed() -> bool:
    return subprocess.run(['chrt', '-f', '20', 'true'], capture_output=True).returncode == 0


@pytest.mark.skipif(not _fifo_allowed(), reason='SCHED_FIFO not allowed on this machine')
def test_a_realtime_run_puts_every_node_but_the_recorder_on_sched_fifo(tmp_path):
    with isolated_domain() as domain:
        run = subprocess.Popen(
            [QUADFTC, 'run', 'hover_fault', '--mode', 'realtime', '--duration', '6',
             '--rt-priority', '40', '--domain-id', str(domain), '--bag',
             str(tmp_path / 'run.mcap'), '--quiet'], env=graph_environment(domain),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            seen: dict[str, tuple[str, str]] = {}
            deadline = time.monotonic() + 120
            while len(seen) < 8 and time.monotonic() < deadline and run.poll() is None:
                table = subprocess.run(['ps', '-ww', '-eo', 'pid=,cls=,rtprio=,args='],
                                       capture_output=True, text=True).stdout
                for line in table.splitlines():
                    pid, cls, prio, args = line.split(None, 3)
                    node = next((n for n in (*RT_PRIORITY_OFFSET, 'recorder')
                                 if f'lib/quadftc_ros/{n} ' in args + ' '), None)
                    if node is not None and _domain_of(int(pid)) == domain:
                        seen[node] = (cls, prio)
                time.sleep(0.5)
            output, _ = run.communicate(timeout=120)
        finally:
            if run.poll() is None:
                run.kill()
    print(seen, output[-500:])
    # The run flies to its end (no crash, no refusal). Its verdict is not what this test
    # checks: with SCHED_FIFO a realtime start sometimes ends in a start-up FAILSAFE (a
    # consumer without input for ~0.3 s while the graph comes up; issue 15, open, see
    # docs/architecture.md "Performance"), which makes the exit code 1.
    assert run.returncode in (0, 1), output
    assert 'ended: completed' in output, output
    for node, offset in RT_PRIORITY_OFFSET.items():
        assert seen[node] == ('FF', str(40 + offset)), (node, seen)
    assert seen['recorder'][0] == 'TS', seen


def test_without_fifo_the_nodes_off_the_critical_path_run_at_a_higher_niceness():
    from quadftc_ros.runner.graph import NICE_OFFSET, nice_prefix

    assert nice_prefix(('sim',), True) == []  # the loop's critical path keeps the runner's
    assert nice_prefix(('ekf',), True) == [] and nice_prefix(('rate_controller',), True) == []
    assert nice_prefix(('attitude_controller',), True) == ['nice', '-n', '4']
    assert nice_prefix(('supervisor',), True) == ['nice', '-n', '8']
    assert nice_prefix(('recorder',), True) == ['nice', '-n', '8']
    assert nice_prefix(('fdi', 'supervisor'), True) == ['nice', '-n', '4']  # most urgent
    assert nice_prefix(('sim', 'supervisor'), True) == []
    assert nice_prefix(('supervisor',), False) == []  # --equal-nice
    assert set(NICE_OFFSET) == set(RT_PRIORITY_OFFSET) | {'recorder'}
