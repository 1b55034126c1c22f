"""Recorder node over DDS: no loss at full rate, clean close, readable after SIGKILL.

Bags are read back with the independent rosbags (AnyReader) and mcap_ros2 libraries; every
message of every topic is deserialised.
"""

from __future__ import annotations

import json
import os
import signal
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from quadftc_ros.analysis import fault_truth, load_run
from quadftc_ros.bag import BagReader, full_definition, recover, rosbag2_directory

pytestmark = pytest.mark.integration

STEP_NS = 10_000_000

# A publisher process: /clock and /sim/motor_speeds (velocity[0] = k, stamp = k * 10 ms) at
# `rate` steps per second once the recorder subscribes, and a latched /aela/mode. The last
# step is sent twice, as the lockstep sim republishes the step it waits on.
PUBLISHER = '''
import sys, time, rclpy
from rclpy.node import Node
from rclpy.qos import QoSProfile, DurabilityPolicy, ReliabilityPolicy, HistoryPolicy
from sensor_msgs.msg import JointState
from std_msgs.msg import String
from rosgraph_msgs.msg import Clock
steps, rate = int(sys.argv[1]), float(sys.argv[2])
rclpy.init()
node = Node('test_publisher')
rel = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                 reliability=ReliabilityPolicy.RELIABLE)
lat = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                 reliability=ReliabilityPolicy.RELIABLE,
                 durability=DurabilityPolicy.TRANSIENT_LOCAL)
motors = node.create_publisher(JointState, '/sim/motor_speeds', rel)
clock = node.create_publisher(Clock, '/clock', rel)
extra = node.create_publisher(String, '/not/recorded', rel)
mode = node.create_publisher(String, '/aela/mode', lat)
mode.publish(String(data='NOMINAL: test'))
node.get_logger().info('test publisher up')
while motors.get_subscription_count() < 1 or clock.get_subscription_count() < 1:
    rclpy.spin_once(node, timeout_sec=0.05)
time.sleep(0.5)  # discovery of a subscription precedes its match by a few ms
msg = JointState()
msg.name = ['motor_1', 'motor_2', 'motor_3', 'motor_4']
start = time.perf_counter()
for k in range(steps):
    while time.perf_counter() < start + k / rate:
        pass
    tick = Clock()
    tick.clock.sec, tick.clock.nanosec = divmod(k * 10_000_000, 1_000_000_000)
    clock.publish(tick)
    msg.header.stamp = tick.clock
    msg.velocity = [float(k), 0.0, 0.0, 0.0]
    motors.publish(msg)
    extra.publish(String(data=str(k)))
clock.publish(tick)
motors.publish(msg)
print('published', steps, flush=True)
while rclpy.ok():
    rclpy.spin_once(node, timeout_sec=0.1)
'''


def _start(ros_graph, tmp_path: Path, output: Path, steps: int, rate: float, **params):
    recorder = ros_graph.start('recorder', {
        'output': str(output), 'summary_file': str(tmp_path / 'summary.json'),
        'exclude_topics': ['/not/recorded'], **params})
    ros_graph.wait_for_nodes(['recorder'])
    script = tmp_path / 'publisher.py'
    script.write_text(PUBLISHER)
    publisher = ros_graph.group.start('test_publisher',
                                      [sys.executable, str(script), str(steps), str(rate)])
    return recorder, publisher


def _wait_published(ros_graph, publisher, timeout_s: float) -> None:
    ros_graph.spin_until(lambda: 'published' in publisher.log_path.read_text(), timeout_s,
                         'the publisher to finish')


def _stop(process, sig: int, timeout_s: float = 10.0) -> int:
    os.killpg(process.popen.pid, sig)
    return process.popen.wait(timeout=timeout_s)


def test_full_rate_recording_drops_nothing_and_sigint_writes_summary_and_index(
        ros_graph, tmp_path):
    steps, rate = 3000, 2000.0  # 3 topics x 2000/s: beyond the graph's lockstep rate
    output = tmp_path / 'run.mcap'
    recorder, publisher = _start(ros_graph, tmp_path, output, steps, rate)
    _wait_published(ros_graph, publisher, 60)
    ros_graph.spin_for(1.0)
    ros_graph.group.expected_exit.add('recorder')
    assert _stop(recorder, signal.SIGINT) == 0, recorder.log_tail()
    summary = json.loads((tmp_path / 'summary.json').read_text())
    motors = summary['per_topic']['/sim/motor_speeds']
    # The repeated last step (same stamp, same bytes) is written once.
    assert motors == {'received': steps + 1, 'written': steps, 'republished': 1, 'failed': 0,
                      'gaps': 0, 'dropped': 0}
    assert summary['dropped'] == 0
    assert summary['received'] == summary['written'] + summary['republished']
    assert '/not/recorded' not in summary['per_topic']
    assert 'closed' in recorder.log_path.read_text()

    with open(output, 'rb') as handle:  # SIGINT: summary section with index + statistics
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        info = reader.get_summary()
        assert info is not None and info.chunk_indexes and info.statistics
        assert info.statistics.message_count == summary['message_count']
        channels = {c.topic: c for c in info.channels.values()}
        assert {'/clock', '/sim/motor_speeds', '/aela/mode', '/rosout',
                '/parameter_events'} <= set(channels)
        for schema in info.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == full_definition(schema.name)
        ks, log_times = [], []
        for _, channel, message, ros_msg in reader.iter_decoded_messages():
            if channel.topic == '/sim/motor_speeds':
                ks.append(int(ros_msg.velocity[0]))
                stamp = ros_msg.header.stamp.sec * 10**9 + ros_msg.header.stamp.nanosec
                # Publish time is the stamp; log time is the recorder's sim clock at
                # reception (/clock and data arrive on separate readers: near, not equal).
                assert message.publish_time == stamp
                assert abs(stamp - message.log_time) <= 500 * STEP_NS
                log_times.append(message.log_time)
    assert ks == list(range(steps))
    assert log_times == sorted(log_times) and log_times[-1] >= (steps - 500) * STEP_NS

    with AnyReader([_as_rosbag2_dir(output)]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts['/sim/motor_speeds'] == steps
        assert counts['/aela/mode'] == 1
        n = 0
        for connection, _, raw in bag.messages():
            bag.deserialize(raw, connection.msgtype)
            n += 1
        assert n == summary['message_count']


def _as_rosbag2_dir(mcap_file: Path) -> Path:
    """A rosbag2 directory view (metadata.yaml + link) of a single-file bag, for rosbags."""
    return rosbag2_directory(mcap_file, mcap_file.parent / (mcap_file.stem + '_dir'))


def test_sigterm_closes_a_directory_bag_cleanly(ros_graph, tmp_path):
    output = tmp_path / 'run_dir'
    recorder, publisher = _start(ros_graph, tmp_path, output, 500, 500.0)
    _wait_published(ros_graph, publisher, 60)
    ros_graph.spin_for(0.5)
    ros_graph.group.expected_exit.add('recorder')
    assert _stop(recorder, signal.SIGTERM) == 0, recorder.log_tail()
    assert (output / 'metadata.yaml').is_file()
    with AnyReader([output]) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts['/sim/motor_speeds'] == 500 and counts['/clock'] == 500
        for connection, _, raw in bag.messages():
            bag.deserialize(raw, connection.msgtype)


def test_sigkill_leaves_every_complete_chunk_readable_and_recoverable(ros_graph, tmp_path):
    output = tmp_path / 'killed.mcap'
    recorder, publisher = _start(ros_graph, tmp_path, output, 100000, 1000.0,
                                 chunk_size=16384)
    ros_graph.spin_until(lambda: output.exists() and output.stat().st_size > 60000, 60,
                         'a few chunks on disk')
    ros_graph.group.expected_exit.add('recorder')
    assert _stop(recorder, signal.SIGKILL) == -signal.SIGKILL
    reader = BagReader(output)
    ks = [m for m in reader.messages(['/sim/motor_speeds'])]
    assert not reader.complete and reader.chunk_count >= 3
    assert len(ks) > 100
    decoder = DecoderFactory().decoder_for('cdr', _schema(reader, '/sim/motor_speeds'))
    values = [int(decoder(m.data).velocity[0]) for m in ks]
    assert values == list(range(len(values)))  # a gap-free prefix of the run

    summary, why = recover(output, tmp_path / 'recovered')
    assert why  # it says where the damaged file ended
    with AnyReader([tmp_path / 'recovered']) as bag:
        counts = {c.topic: c.msgcount for c in bag.connections}
        assert counts['/sim/motor_speeds'] == len(values)
        for connection, _, raw in bag.messages():
            bag.deserialize(raw, connection.msgtype)
    ros_graph.group.stop('test_publisher')
    time.sleep(0.1)


def _schema(reader: BagReader, topic: str):
    from mcap.records import Schema
    info = reader.topics[topic]
    return Schema(id=1, name=info.type_name, encoding='ros2msg',
                  data=info.definition.encode())


def test_fault_injection_through_the_parameter_service_is_in_the_bag(ros_graph, tmp_path):
    """`ros2 param set /sim motor_loss ...` shows up in /parameter_events and in analysis."""
    output = tmp_path / 'faults.mcap'
    recorder = ros_graph.start('recorder', {'output': str(output)})
    ros_graph.wait_for_nodes(['recorder'])
    ros_graph.start('sim', {'paused': True})
    ros_graph.wait_for_nodes(['sim'])
    ros_graph.spin_until(lambda: 'recorder' in {
        i.node_name for i in ros_graph.node.get_subscriptions_info_by_topic('/sim/status')},
        20, 'the recorder on /sim/status')
    ros_graph.spin_for(1.5)  # endpoint matching after discovery
    assert ros_graph.set_parameters('sim', {'motor_loss': [0.0, 0.4, 0.0, 0.0]})[0][0]
    ros_graph.spin_for(1.0)
    ros_graph.group.expected_exit.add('recorder')
    assert _stop(recorder, signal.SIGINT) == 0, recorder.log_tail()

    run = load_run(output)
    injections = [(node, name, value) for _, node, name, value in run.fault_parameters
                  if name == 'motor_loss']
    assert ('/sim', 'motor_loss', [0.0, 0.4, 0.0, 0.0]) in injections
    truth = fault_truth(run)
    assert (truth.motor, truth.loss) == (2, 0.4)
