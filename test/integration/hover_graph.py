"""The lockstep hover graph the hardening tests attack, and what they read of it.

Shared by test_hardening_graph.py and test_frame_graph.py: the seven nodes hovering at
HOVER, the supervisor with ``on_foreign_publisher`` chosen by the test (a test that injects
on purpose is a foreign publisher itself), and the readers of the nodes' input reports.
"""

from __future__ import annotations

import math

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from quadftc_ros.nodes.msgs import key_values_from_msg, time_from_msg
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


def start_hover(ros_graph, on_foreign: str = 'report') -> None:
    """Start the seven nodes hovering at HOVER (lockstep) and release the sim."""
    ros_graph.start('sim', {'initial_position': HOVER, 'seed': 3, 'paused': True})
    for name in NODES[1:-1]:
        ros_graph.start(name)
    ros_graph.start('supervisor', {'mission': {'waypoints': HOVER},
                                   'on_foreign_publisher': on_foreign})
    ros_graph.wait_for_nodes(list(NODES), timeout_s=60.0)
    ros_graph.release_sim()


def sim_time(messages: list) -> float:
    """Stamp of the newest message [s] (-inf before the first)."""
    return time_from_msg(messages[-1].header.stamp) if messages else -math.inf


def latest_report(reports: list, node: str) -> dict[str, str]:
    """The key/values of ``node``'s newest input report among /diagnostics messages."""
    name = input_report_name(f'/{node}')
    for msg in reversed(reports):
        values = key_values_from_msg(msg, name)
        if values:
            return values
    return {}
