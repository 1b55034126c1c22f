"""The whole graph as separate processes: the paper's scenario 1 end to end, live injection.

Scenario 1 (40 % loss on motor 2) inside the emergency-landing mission: the fault must be
identified one sample after it happens, the vehicle must recover, and the supervisor must
land it. Live injection goes through the product path: `quadftc run ... --no-faults` in one
process, `quadftc fault` in another (the standard parameter service).
"""

from __future__ import annotations

import math
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rosgraph_msgs.msg import Clock

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_tools import diagnostic_values, read_topics, stamp_s  # noqa: E402
from process_audit import processes_on_domain  # noqa: E402

from quadftc_ros.analysis.metrics import compute_metrics  # noqa: E402
from quadftc_ros.analysis.series import load_run  # noqa: E402
from quadftc_ros.core.frames import euler_from_quat  # noqa: E402
from quadftc_ros.runner.environment import isolated_domain  # noqa: E402
from quadftc_ros.runner.graph import run_scenario  # noqa: E402
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')
FAULT_TIME = 14.0
TS = 0.01


def _level(status) -> int:
    # byte fields decode as int (mcap_ros2) or as a one-byte bytes object (rclpy).
    level = status.level
    return level[0] if isinstance(level, (bytes, bytearray)) else int(level)


def _first_detection(statuses) -> tuple[float, dict[str, dict[str, str]]]:
    for msg in statuses:
        flagged = {s.name: diagnostic_values(s) for s in msg.status if _level(s) != 0}
        if flagged:
            return stamp_s(msg.header), flagged
    raise AssertionError('no motor was ever flagged on /fdi/status')


@pytest.fixture(scope='module')
def scenario1_bag(tmp_path_factory) -> Path:
    bag = tmp_path_factory.mktemp('scenario1') / 'emergency_landing.mcap'
    result = run_scenario(load_scenario('emergency_landing'), bag=bag, quiet=True,
                          log_dir=bag.parent / 'logs')
    assert result.exit_code == 0, f'run ended with {result.reason} (logs {result.log_dir})'
    assert result.reason == 'landed'
    # The runner's own summary shows every transition, also the two of one step
    # (RECONFIGURED and EMERGENCY_LANDING).
    assert [m.split(':')[0] for m in result.modes] == [
        'NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED', 'EMERGENCY_LANDING', 'LANDED'], result.modes
    return bag


def test_scenario1_fault_on_motor2_identified_one_sample_later(scenario1_bag):
    topics = read_topics(scenario1_bag, ['/fdi/status'])
    detected_at, flagged = _first_detection(topics['/fdi/status'])
    assert list(flagged) == ['motor_2'], f'wrong isolation: {flagged}'
    assert detected_at == pytest.approx(FAULT_TIME + TS, abs=1e-6)
    assert float(flagged['motor_2']['detected_at']) == pytest.approx(FAULT_TIME + TS, abs=1e-6)
    final = {s.name: diagnostic_values(s) for s in topics['/fdi/status'][-1].status}
    assert float(final['motor_2']['effectiveness']) == pytest.approx(0.60, abs=0.03)


def test_scenario1_recovers_then_lands(scenario1_bag):
    topics = read_topics(scenario1_bag, ['/sim/ground_truth', '/aela/mode',
                                         '/control/attitude_setpoint', '/aela/setpoint'])
    truth = topics['/sim/ground_truth']
    t = np.array([stamp_s(m.header) for m in truth])
    z = np.array([m.pose.pose.position.z for m in truth])
    euler = {round(stamp_s(m.header), 2): euler_from_quat(
        [m.pose.pose.orientation.w, m.pose.pose.orientation.x, m.pose.pose.orientation.y,
         m.pose.pose.orientation.z]) for m in truth}
    # Attitude error against what the position loop commanded: the fault's own transient
    # (the vehicle is braking from cruise at the same time, so the absolute tilt is the
    # plan's, not the fault's). Measured: 8.6 deg peak.
    errors = []
    for msg in topics['/control/attitude_setpoint']:
        k = round(stamp_s(msg.header), 2)
        if FAULT_TIME <= k <= FAULT_TIME + 5.0 and k in euler:
            roll, pitch, _ = euler[k]
            errors.append((k, math.degrees(max(abs(roll - msg.position[0]),
                                               abs(pitch - msg.position[1])))))
    peak = max(e for _, e in errors)
    assert peak < 10.0, f'attitude error after the fault peaks at {peak:.1f} deg'
    # Recovered: the position error against the supervisor's setpoint stays within 10 cm
    # (measured: 5 cm at most, 2-3 cm RMS, in the 6 s after the fault).
    position = {round(stamp_s(m.header), 2): np.array(
        [m.pose.pose.position.x, m.pose.pose.position.y, m.pose.pose.position.z])
        for m in truth}
    tracking = [float(np.linalg.norm(position[k] - np.array(
        [p.x, p.y, p.z]))) for k, p in (
        (round(stamp_s(m.header), 2), m.points[0].transforms[0].translation)
        for m in topics['/aela/setpoint']) if FAULT_TIME <= k <= FAULT_TIME + 6.0
        and k in position]
    assert max(tracking) < 0.10, f'position error after the fault {max(tracking):.3f} m'
    after = (t >= FAULT_TIME) & (t <= FAULT_TIME + 3.0)
    z_at_fault = z[np.searchsorted(t, FAULT_TIME)]
    assert z_at_fault - z[after].min() < 0.3, 'altitude drop after the fault'
    modes = [m.data.split(':')[0] for m in topics['/aela/mode']]
    expected = ['NOMINAL', 'FAULT_DETECTED', 'RECONFIGURED', 'EMERGENCY_LANDING', 'LANDED']
    assert [m for m in modes if m in expected] == expected, f'modes {modes}'
    assert 'FAILSAFE' not in modes
    assert z[-1] < 0.05, 'not on the ground at the end'


def _wait_for_sim_time(domain: int, t_s: float, timeout_s: float) -> None:
    """Block until /clock on ``domain`` reaches ``t_s`` [s sim] (a probe node of its own)."""
    context = Context()
    rclpy.init(context=context, domain_id=domain)
    try:
        node = Node('clock_probe', context=context)
        executor = SingleThreadedExecutor(context=context)
        executor.add_node(node)
        latest = [0.0]
        node.create_subscription(
            Clock, '/clock',
            lambda m: latest.__setitem__(0, m.clock.sec + m.clock.nanosec * 1e-9), 10)
        deadline = time.monotonic() + timeout_s
        while latest[0] < t_s:
            assert time.monotonic() < deadline, f'sim time never reached {t_s} s'
            executor.spin_once(timeout_sec=0.1)
        executor.shutdown()
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_live_fault_injection_through_the_parameter_service(tmp_path):
    bag = tmp_path / 'live.mcap'
    with isolated_domain() as domain:
        run = subprocess.Popen(
            [QUADFTC, 'run', 'emergency_landing', '--no-faults', '--bag', str(bag),
             '--domain-id', str(domain), '--quiet', '--log-dir', str(tmp_path / 'logs')],
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        try:
            # Inject once the mission is under way: after 5 s of sim time (airborne; the
            # FDI is armed), not while the sim still waits at step 0 for its release.
            _wait_for_sim_time(domain, 5.0, timeout_s=120.0)
            deadline = time.monotonic() + 60.0
            injected = None
            while injected is None and time.monotonic() < deadline:
                attempt = subprocess.run(
                    [QUADFTC, 'fault', '--motor', '2', '--loss', '0.4', '--domain-id',
                     str(domain), '--timeout', '2'], capture_output=True, text=True)
                if attempt.returncode == 0:
                    injected = attempt.stdout
            assert injected and '0.4' in injected, 'fault injection never accepted'
            output, _ = run.communicate(timeout=300)
        finally:
            if run.poll() is None:
                run.kill()
        assert run.returncode == 0, output
        assert processes_on_domain(domain) == []
    topics = read_topics(bag, ['/fdi/status', '/aela/mode'])
    _, flagged = _first_detection(topics['/fdi/status'])
    assert list(flagged) == ['motor_2']
    modes = [m.data.split(':')[0] for m in topics['/aela/mode']]
    assert modes[-1] == 'LANDED', modes
    # The analysis times the live fault in sim time (the sim stamps its parameter events
    # with the system clock) at the step it acted in: identified one sample later, with
    # the one-sample rate jump of a 40 % loss on motor 2 (7-10 deg/s in roll, depending on
    # the flight's state at the wall-clock moment the live injection lands: 6.9999 was seen
    # once; a healthy step moves the roll rate by well under 1 deg/s).
    metrics = compute_metrics(load_run(bag))
    assert 0.0 < metrics['fault_t_s'] < 60.0, metrics['fault_t_s']
    assert (metrics['fault_motor'], metrics['fault_loss']) == (2, 0.4)
    assert metrics['detection_delay_steps'] == 1, metrics['detection_delay_s']
    assert abs(metrics['rate_jump_dps'][0]) > 5.0, metrics['rate_jump_dps']


def test_invalid_live_fault_is_rejected_with_a_reason(ros_graph):
    ros_graph.start('sim', {'mode': 'lockstep'})
    ros_graph.wait_for_nodes(['sim'])
    env = dict(os.environ, ROS_DOMAIN_ID=str(ros_graph.domain))
    attempt = subprocess.run([QUADFTC, 'fault', '--motor', '2', '--loss', '1.5',
                              '--domain-id', str(ros_graph.domain)],
                             capture_output=True, text=True, env=env)
    assert attempt.returncode == 1
    assert 'rejected' in attempt.stderr and 'motor_loss' in attempt.stderr
    value = ros_graph.get_parameters('sim', ['motor_loss'])[0].double_array_value
    assert list(value) == [0.0, 0.0, 0.0, 0.0]
