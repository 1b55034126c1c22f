"""The supervisor's watchdog in realtime: its own lateness is not a silence, a dead node is.

A realtime graph hovering (every node with ``lockstep: false``, the sim paced by the wall
clock). The supervisor process is stopped (SIGSTOP) for 0.35 s, longer than
``health_timeout`` (0.2 s), as a busy machine can do to the graph's least urgent process,
and continued: on resuming it finds its queues full of old messages; it must see that it is
behind them and not take its own pause for every input's silence (that was a FAILSAFE 'no
odom for 0.22 s' with both cores busy). Killing the ekf, by contrast, must still give a
FAILSAFE within a second of wall time.
"""

from __future__ import annotations

import os
import signal
import time

from hover_graph import HOVER, MODE_QOS, NODES
from nav_msgs.msg import Odometry
from rcl_interfaces.msg import Log
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
PAUSE_S = 0.35  # [s wall] > health_timeout and health_wall_timeout (0.2 s)


def _start_realtime(ros_graph) -> dict:
    procs = {'sim': ros_graph.start('sim', {'initial_position': HOVER, 'seed': 3,
                                            'paused': True, 'mode': 'realtime'})}
    for name in NODES[1:-1]:
        procs[name] = ros_graph.start(name, {'lockstep': False})
    procs['supervisor'] = ros_graph.start('supervisor', {'mission': {'waypoints': HOVER},
                                                         'lockstep': False})
    ros_graph.wait_for_nodes(list(NODES), timeout_s=60.0)
    ros_graph.release_sim()
    return procs


def test_a_supervisor_paused_longer_than_the_timeout_does_not_take_it_for_silence(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    logs = ros_graph.collect('/rosout', Log, DEEP_QOS)
    procs = _start_realtime(ros_graph)
    ros_graph.spin_until(lambda: len(odom) > 150, timeout_s=60.0, what='1.5 s of flight')
    group = procs['supervisor'].popen.pid
    os.killpg(group, signal.SIGSTOP)
    time.sleep(PAUSE_S)
    os.killpg(group, signal.SIGCONT)
    seen = len(odom)
    ros_graph.spin_until(lambda: len(odom) > seen + 150, timeout_s=60.0,
                         what='1.5 s more of flight')
    texts = [m.data for m in modes]
    behind = [m.msg for m in logs if m.name == 'supervisor' and 'behind its inputs' in m.msg]
    print(texts, behind)
    assert texts and not any(t.startswith('FAILSAFE') for t in texts), (texts, behind)


def test_a_dead_ekf_is_still_a_failsafe_in_realtime(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    odom = ros_graph.collect('/ekf/odom', Odometry, DEEP_QOS)
    procs = _start_realtime(ros_graph)
    ros_graph.spin_until(lambda: len(odom) > 150, timeout_s=60.0, what='1.5 s of flight')
    ros_graph.group.expected_exit.add('ekf')
    os.killpg(procs['ekf'].popen.pid, signal.SIGKILL)
    killed = time.monotonic()
    ros_graph.spin_until(lambda: any(m.data.startswith('FAILSAFE') for m in modes),
                         timeout_s=10.0, what='FAILSAFE on /aela/mode')
    waited = time.monotonic() - killed
    failsafe = next(m.data for m in modes if m.data.startswith('FAILSAFE'))
    assert 'no odom for' in failsafe or 'no ' in failsafe, failsafe
    # health_timeout 0.2 s (sim = wall here) plus the report cadence and delivery.
    assert waited < 1.0, (waited, failsafe)
