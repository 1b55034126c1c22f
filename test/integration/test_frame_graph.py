"""A message in another frame, from outside the graph, in the full graph of real processes.

Issue 17 (point 1): a stray `/aela/setpoint` with frame_id `spoof`, stamped for the steps the
graph was about to take, moved the hovering vehicle 5.4 m in mode NOMINAL: no reader checked
frame_id. Now every decoder requires the frame of wire/names.py FRAMES (`map` for the
setpoint) and the position controller drops the spoofed ones as malformed messages, counted
and named in its input report, while the supervisor's own setpoints keep it in the hover.
"""

from __future__ import annotations

import math

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from nav_msgs.msg import Odometry
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String
from trajectory_msgs.msg import MultiDOFJointTrajectory

from quadftc_ros.core.types import Setpoint
from quadftc_ros.nodes.conversions import (
    diagnostics_to_key_values,
    setpoint_to_trajectory,
    state_from_odometry,
    time_from_stamp,
)
from quadftc_ros.nodes.step_node import input_report_name

DEEP_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000,
                      reliability=ReliabilityPolicy.RELIABLE)
MODE_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
HOVER = [0.0, 0.0, 5.0]
NODES = ('sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller', 'position_controller',
         'supervisor')
TS = 0.01  # [s] the graph's step
SPOOFED = 8  # spoofed setpoints for the steps k+2.. (fewer than the reader's depth, 10)


def _sim_time(messages: list) -> float:
    return time_from_stamp(messages[-1].header.stamp) if messages else -math.inf


def _latest_report(reports: list, node: str) -> dict[str, str]:
    name = input_report_name(f'/{node}')
    for msg in reversed(reports):
        values = diagnostics_to_key_values(msg, name)
        if values:
            return values
    return {}


def test_a_setpoint_in_a_spoofed_frame_is_dropped_and_the_hover_holds(ros_graph):
    modes = ros_graph.collect('/aela/mode', String, MODE_QOS)
    truth = ros_graph.collect('/sim/ground_truth', Odometry, DEEP_QOS)
    reports = ros_graph.collect('/diagnostics', DiagnosticArray, DEEP_QOS)
    stray = ros_graph.publisher('/aela/setpoint', MultiDOFJointTrajectory)
    ros_graph.start('sim', {'initial_position': HOVER, 'seed': 3, 'paused': True})
    for name in NODES[1:-1]:
        ros_graph.start(name)
    ros_graph.start('supervisor', {'mission': {'waypoints': HOVER}})
    ros_graph.wait_for_nodes(list(NODES), timeout_s=60.0)
    ros_graph.release_sim()
    ros_graph.spin_until(lambda: _sim_time(truth) > 2.0, timeout_s=300.0, what='2 s of hover')
    ros_graph.spin_for(1.0)  # the stray publisher matched by the position controller
    # Paused, the graph holds at a known step k, whatever this process lags behind it (under
    # load it did by over 1 s: stamps taken from it were outside the readers' stamp window).
    [(ok, reason)] = ros_graph.set_parameters('sim', {'paused': True})
    assert ok, reason
    ros_graph.spin_for(1.0)
    k = round(_sim_time(truth) / TS)
    t = k * TS
    for step in range(k + 2, k + 2 + SPOOFED):  # ahead of the supervisor's own: taken first
        msg = setpoint_to_trajectory(Setpoint(t=step * TS, position=np.array([5.0, 0.0, 5.0])))
        msg.header.frame_id = 'spoof'
        stray.publish(msg)
    ros_graph.spin_for(1.0)  # delivered to the idle reader, whose queue holds them all
    [(ok, reason)] = ros_graph.set_parameters('sim', {'paused': False})
    assert ok, reason
    ros_graph.spin_until(lambda: _sim_time(truth) > t + 2.0, timeout_s=300.0,
                         what='2 s more of hover')
    ros_graph.spin_for(0.5)
    report = _latest_report(reports, 'position_controller')
    print(report)
    assert int(report['setpoint.dropped']) == SPOOFED, report
    assert report['setpoint.last_drop'] == (
        "setpoint message in the wrong frame: frame_id 'spoof', expected 'map'"), report
    assert int(report['out_of_window']) == 0, report
    assert float(report['setpoint.accepted_t']) >= t + 1.9, report  # the supervisor's
    after = [state_from_odometry(m)[1] for m in truth if time_from_stamp(m.header.stamp) > t]
    drift = max(float(np.linalg.norm(p - np.array(HOVER))) for p in after)
    print(f'largest distance from the hover after the spoof: {drift:.3f} m')
    assert drift < 0.3  # hover noise; no step flown toward the point 5 m east
    texts = [m.data for m in modes]
    print('\n'.join(texts))
    assert texts and texts[-1].startswith('NOMINAL')
    assert not any(text.startswith('FAILSAFE') for text in texts)
