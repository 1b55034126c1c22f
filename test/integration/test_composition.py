"""Composition (quadftc run --compose) runs the same graph: same names, bit-identical steps."""

from __future__ import annotations

import sys
from pathlib import Path

from rosgraph_msgs.msg import Clock

sys.path.insert(0, str(Path(__file__).resolve().parent))

from bag_tools import read_raw  # noqa: E402

from quadftc_ros.runner.graph import parse_compose, run_scenario  # noqa: E402
from quadftc_ros.runner.scenario import load_scenario  # noqa: E402

COMPARED = ('/sim/ground_truth', '/ekf/odom', '/control/motor_command', '/fdi/status',
            '/aela/setpoint')


def _distinct(payloads: list[bytes]) -> list[bytes]:
    """The sequence of distinct consecutive payloads (a republished step counts once)."""
    out: list[bytes] = []
    for data in payloads:
        if not out or out[-1] != data:
            out.append(data)
    return out


def _hover(duration_s: float):
    scenario = load_scenario('hover_fault')
    scenario.duration_s = duration_s
    return scenario


def test_two_process_layout_records_the_same_steps_as_one_process_per_node(tmp_path):
    separate, composed = tmp_path / 'separate.mcap', tmp_path / 'composed.mcap'
    first = run_scenario(_hover(6.0), bag=separate, quiet=True, log_dir=tmp_path / 's')
    assert first.exit_code == 0, first.reason
    second = run_scenario(_hover(6.0), bag=composed, quiet=True, log_dir=tmp_path / 'c',
                          compose=parse_compose('two-process'))
    assert second.exit_code == 0, second.reason
    # Two node processes (and the recorder) instead of seven.
    processes = set((tmp_path / 'c' / 'cpu_seconds.json').read_text().split('"')[1::2])
    assert processes == {'sim+ekf+rate_controller',
                         'fdi+attitude_controller+position_controller+supervisor', 'recorder'}
    assert second.modes == first.modes
    for topic in COMPARED:
        a, b = _distinct(read_raw(separate, topic)), _distinct(read_raw(composed, topic))
        steps = min(len(a), len(b))
        assert steps >= 550, (topic, steps)
        assert a[:steps] == b[:steps], topic


def test_step_driven_nodes_take_sim_time_from_their_inputs_not_from_clock(ros_graph):
    ros_graph.start('sim', {'mode': 'lockstep', 'paused': True})
    for name in ('ekf', 'fdi', 'rate_controller', 'attitude_controller',
                 'position_controller', 'supervisor'):
        ros_graph.start(name)
    ros_graph.wait_for_nodes(['sim', 'ekf', 'fdi', 'rate_controller', 'attitude_controller',
                              'position_controller', 'supervisor'])
    ros_graph.release_sim()
    clocks = ros_graph.collect('/clock', Clock)
    ros_graph.spin_until(lambda: len(clocks) > 50, 30.0, '/clock running')
    readers = {info.node_name for info in
               ros_graph.node.get_subscriptions_info_by_topic('/clock')}
    # Only the supervisor's watchdog (and this test's probe) read /clock; no rclpy
    # TimeSource subscription is left in the step-driven nodes.
    assert readers - {'test_probe'} == {'supervisor'}
    # ... and they still run on sim time.
    assert [v.bool_value for v in ros_graph.get_parameters('ekf', ['use_sim_time'])] == [True]
