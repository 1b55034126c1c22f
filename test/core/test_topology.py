"""The graph description's single-writer rule (quadftc_ros/topology.py)."""

from __future__ import annotations

from quadftc_ros.topology import CHAIN_CONNECTIONS, SINGLE_WRITERS, foreign_publishers


def test_the_writer_alone_is_no_foreign_publisher():
    assert foreign_publishers('/control/motor_command', [('rate_controller', '/')]) == []
    assert foreign_publishers('/control/motor_command', []) == []


def test_any_other_node_or_a_second_writer_is_foreign():
    publishers = [('stray', '/'), ('rate_controller', '/'), ('rate_controller', '/uav2')]
    assert foreign_publishers('/control/motor_command', publishers) == [
        '/stray', '/uav2/rate_controller']
    # Two processes of the same node name: one of them is not the writer.
    assert foreign_publishers('/ekf/odom', [('ekf', '/'), ('ekf', '/')]) == ['/ekf']


def test_the_writer_of_a_namespaced_graph_is_its_own_node():
    assert foreign_publishers('/ekf/odom', [('ekf', '/uav1')], '/uav1') == []
    assert foreign_publishers('/ekf/odom', [('ekf', '/')], '/uav1') == ['/ekf']


def test_replay_stands_in_for_the_sim_but_never_next_to_it():
    assert foreign_publishers('/sim/imu', [('replay', '/')]) == []
    assert foreign_publishers('/sim/imu', [('sim', '/'), ('replay', '/')]) == ['/replay']


def test_topics_without_a_rule_and_every_chain_topic_has_one():
    assert foreign_publishers('/aela/markers', [('a', '/'), ('b', '/')]) == []
    for topic, writers, _ in CHAIN_CONNECTIONS:
        assert set(writers) <= set(SINGLE_WRITERS[topic]), topic
