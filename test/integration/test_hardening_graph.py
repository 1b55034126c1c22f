"""Bad messages from outside the graph, in the full graph of real processes (issue 17).

Each test flies the lockstep graph (sim, ekf, fdi, the three controllers, supervisor) in a
hover, sends what a stray or broken process could send, and checks what the graph does:
- NaN motor commands and NaN rate setpoints are dropped by their consumers, who say so in
  their input reports; the supervisor's watchdog watches what the consumers accept, so a
  few dropped messages are no FAILSAFE (they latched one before);
- one odometry stamped 1000 s ahead is dropped by every reader (stamp window) and counted;
  the chain keeps stepping (it stopped every odom-driven node for good before);
- a second publisher of the motor commands (zero speeds, answering each step first) is
  reported by the sim, the supervisor and /diagnostics within a second and the supervisor
  goes to FAILSAFE; the tests that inject on purpose set ``on_foreign_publisher: report``
  (then it is only noted in the mode's reason).
"""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

from diagnostic_msgs.msg import DiagnosticArray
from hover_graph import DEEP_QOS, MODE_QOS, TS, latest_report, sim_time, start_hover
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState
from std_msgs.msg import String

from quadftc_ros.nodes.msgs import key_values_from_msg
from quadftc_ros.runner.environment import graph_environment, isolated_domain
from quadftc_ros.wire.names import FRAMES, MOTOR_NAMES, RATE_SETPOINT_NAMES

QUADFTC = str(Path(sys.prefix) / 'bin' / 'quadftc')


def _stamped(msg, t: float):
    msg.header.stamp.sec = int(t)
    msg.header.stamp.nanosec = int(round((t - int(t)) * 1e9))
    return msg


def test_nan_commands_and_setpoints_are_dropped_by_their_consumers_and_no_failsafe(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    reports = ros_graph.collect('/diagnostics', DiagnosticArray, DEEP_QOS)
    status = ros_graph.collect('/sim/status', DiagnosticArray, DEEP_QOS)
    stray_command = ros_graph.publisher('/control/motor_command', JointState)
    stray_rate = ros_graph.publisher('/control/rate_setpoint', JointState)
    start_hover(ros_graph)
    ros_graph.spin_until(lambda: sim_time(odom) > 2.0, timeout_s=300.0, what='2 s of hover')
    ros_graph.spin_for(1.0)  # the stray publishers matched by the nodes
    t = sim_time(odom)
    for k in range(5):  # stamped with steps the graph is about to take
        stray_command.publish(_stamped(JointState(
            name=list(MOTOR_NAMES), velocity=[math.nan] * 4), t + (k + 2) * TS))
    for k in range(3):  # in the rate setpoint's frame: dropped for the NaN, not the frame
        rate = JointState(name=list(RATE_SETPOINT_NAMES),
                          position=[math.nan, 0.0, 0.0, 20.0, 1.0, 1.0])
        rate.header.frame_id = FRAMES['rate setpoint']
        stray_rate.publish(_stamped(rate, t + (k + 2) * TS))
    ros_graph.spin_until(lambda: sim_time(odom) > t + 2.0, timeout_s=300.0,
                         what='2 s more of hover')
    ros_graph.spin_for(0.5)
    texts = [m.data for m in modes]
    print('\n'.join(texts))
    assert not any(text.startswith('FAILSAFE') for text in texts)
    # The stray publishers are seen (and only noted, as configured for this test).
    assert any('[foreign publisher: on /control/motor_command: /test_probe' in text
               for text in texts), texts
    rate = latest_report(reports, 'rate_controller')
    print(rate)
    assert int(rate['rate_setpoint.dropped']) == 3, rate
    assert 'non-finite' in rate['rate_setpoint.last_drop'] or 'NaN' in \
        rate['rate_setpoint.last_drop'], rate
    assert float(rate['rate_setpoint.accepted_t']) >= t + 1.9  # still fed by its producer
    sim = key_values_from_msg(status[-1], 'sim')
    assert int(sim['ignored_commands']) >= 5, sim
    assert float(sim['command_accepted_t']) >= t + 1.9, sim


def test_one_odometry_stamped_1000_s_ahead_is_dropped_and_the_chain_goes_on(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)  # the test's clock
    reports = ros_graph.collect('/diagnostics', DiagnosticArray, DEEP_QOS)
    stray = ros_graph.publisher('/ekf/odom', Odometry)
    start_hover(ros_graph)
    ros_graph.spin_until(lambda: sim_time(truth) > 2.0, timeout_s=300.0, what='2 s of hover')
    ros_graph.spin_for(1.0)
    genuine = odom[-1]
    t = sim_time(truth)
    stray.publish(_stamped(genuine, t + 1000.0))  # a valid odometry, one bad stamp
    ros_graph.spin_until(lambda: sim_time(truth) > t + 2.0, timeout_s=120.0,
                         what='the chain stepping on after the bad stamp')
    ros_graph.spin_for(0.5)
    for node in ('position_controller', 'attitude_controller', 'rate_controller', 'fdi',
                 'supervisor'):
        report = latest_report(reports, node)
        print(node, report)
        assert int(report['out_of_window']) == 1, (node, report)
        assert float(report['odom.accepted_t']) < t + 10.0, (node, report)
        assert 'from the current step' in report['odom.last_drop']
    assert not any(m.data.startswith('FAILSAFE') for m in modes)


def test_a_second_motor_command_publisher_is_reported_and_gives_failsafe(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    status = ros_graph.collect('/sim/status', DiagnosticArray, DEEP_QOS)
    start_hover(ros_graph, on_foreign='failsafe')
    ros_graph.spin_until(lambda: sim_time(truth) > 1.0, timeout_s=300.0, what='1 s of hover')
    stray = ros_graph.publisher('/control/motor_command', JointState)
    t_stray = sim_time(truth)

    def failsafe():
        return next((m.data for m in modes if m.data.startswith('FAILSAFE')), None)

    # A taker-over answers each step first with zero speeds (what was seen: the vehicle
    # fell 2 m in 1 s). Sent until the supervisor reacts, at most 5 s of wall time.
    deadline_steps = 0
    while failsafe() is None and deadline_steps < 250:
        stray.publish(_stamped(JointState(name=list(MOTOR_NAMES), velocity=[0.0] * 4),
                               sim_time(truth) + TS))
        ros_graph.spin_for(0.02)
        deadline_steps += 1
    reason = failsafe()
    print(reason, f'{sim_time(truth) - t_stray:.2f} s of sim time after the stray started')
    assert reason is not None
    assert 'foreign publisher on /control/motor_command: /test_probe' in reason
    # The sim looks at the graph on its own schedule (twice a second): its status says so
    # within a second.
    ros_graph.spin_until(
        lambda: status and '/test_probe' in key_values_from_msg(
            status[-1], 'sim').get('foreign_publishers', ''), 5.0, 'the sim naming the stray')


STRAY = '''
import time, rclpy
from geometry_msgs.msg import WrenchStamped
rclpy.init()
node = rclpy.create_node('stray')
node.create_publisher(WrenchStamped, '/control/wrench', 10)  # only there, sending nothing
end = time.monotonic() + 120
while time.monotonic() < end:
    rclpy.spin_once(node, timeout_sec=0.1)
'''


def test_the_runner_summary_names_a_foreign_publisher_and_the_run_is_not_completed(tmp_path):
    with isolated_domain() as domain:
        env = graph_environment(domain)
        stray = subprocess.Popen([sys.executable, '-c', STRAY], env=env)
        try:
            run = subprocess.run(
                [QUADFTC, 'run', 'hover_fault', '--duration', '4', '--domain-id', str(domain),
                 '--bag', str(tmp_path / 'run.mcap')], env=env, capture_output=True,
                text=True, timeout=300)
        finally:
            stray.kill()
            stray.wait()
    print(run.stdout[-3000:], run.stderr[-2000:])
    assert run.returncode == 1, run.stdout
    assert 'foreign publisher on /control/wrench (/stray)' in run.stdout
    assert 'FAILSAFE (foreign publisher on /control/wrench: /stray' in run.stdout
    assert 'NOMINAL' not in run.stdout.split('modes (run):')[-1]  # it stays in FAILSAFE
