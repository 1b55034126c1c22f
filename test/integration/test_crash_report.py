"""A node SIGKILLed mid-run: the runner's end line says the sim time the run had reached.

It said "after 0.00 s sim time" for a crash (issue 17): the result's sim time was filled in
only on a normal end. test_graph_lifecycle kills a node as soon as the processes are up
(possibly before the sim is released); this test kills it once the run has flown 2 s.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from pathlib import Path

import rclpy
from mcap.reader import make_reader
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

sys.path.insert(0, str(Path(__file__).resolve().parent))

from process_audit import processes_on_domain  # noqa: E402

from quadftc_ros.runner.environment import isolated_domain  # noqa: E402
from quadftc_ros.runner.monitor import CLOCK_QOS  # noqa: E402

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
#: Sim time [s] the run must have reached before the kill.
KILL_AFTER_S = 2.0


def _wait_for_sim_time(domain: int, t_s: float, run: subprocess.Popen,
                       timeout_s: float = 120.0) -> float:
    """Block until /clock on ``domain`` reaches ``t_s`` [s]; returns the time seen."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)  # loopback discovery (conftest/testing)
    node = Node('crash_report_probe', context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    latest = {'t': 0.0}

    def on_clock(msg: Clock) -> None:
        latest['t'] = max(latest['t'], msg.clock.sec + msg.clock.nanosec * 1e-9)

    node.create_subscription(Clock, '/clock', on_clock, CLOCK_QOS)
    try:
        deadline = time.monotonic() + timeout_s
        while latest['t'] < t_s:
            assert run.poll() is None, 'the run ended before the kill'
            assert time.monotonic() < deadline, f'sim time stayed at {latest["t"]:.2f} s'
            executor.spin_once(timeout_sec=0.1)
        return latest['t']
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown(context=context)


def test_a_node_killed_mid_run_is_reported_with_the_sim_time_reached(tmp_path):
    bag = tmp_path / 'b.mcap'
    with isolated_domain() as domain:
        run = subprocess.Popen(
            [QUADFTC, 'run', 'hover_fault', '--duration', '300', '--bag', str(bag),
             '--domain-id', str(domain), '--quiet', '--log-dir', str(tmp_path / 'logs')],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            seen = _wait_for_sim_time(domain, KILL_AFTER_S, run)
            pid = next(p for p, cmd in processes_on_domain(domain)
                       if 'lib/quadftc_ros/ekf' in cmd)
            subprocess.run(['kill', '-9', str(pid)], check=True)
            output, _ = run.communicate(timeout=60)
        finally:
            if run.poll() is None:
                run.kill()
            for pid, _ in processes_on_domain(domain):  # never leave them to later tests
                subprocess.run(['kill', '-9', str(pid)], check=False)
    assert run.returncode == 3, output
    match = re.search(r'ended: node ekf crashed with exit code -9 after ([0-9.]+) s sim time',
                      output)
    assert match, output
    reached = float(match.group(1))
    # The bag's ground truth ends where the sim stood when the runner stopped it: the same
    # step as the end line, give or take the steps in flight (the sim waits for the dead
    # ekf's command, so it can step at most once more, after its step timeout).
    with open(bag, 'rb') as stream:
        recorded = max(message.log_time for _, _, message in
                       make_reader(stream).iter_messages(topics=['/sim/ground_truth'])) * 1e-9
    assert reached >= seen >= KILL_AFTER_S
    assert abs(reached - recorded) <= 0.05, (reached, recorded)
