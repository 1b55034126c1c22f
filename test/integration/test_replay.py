"""Replay node over DDS: a bag published back and re-recorded is the same data, paced."""

from __future__ import annotations

import json
import os
import signal

import numpy as np
import pytest
from mcap.records import Schema
from mcap_ros2.decoder import DecoderFactory
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.bag import BagReader, BagWriter, qos_profile
from quadftc_ros.bag.replay import stamp_ns

pytestmark = pytest.mark.integration

STEP_NS = 10_000_000


def _cdr_joint_state(k: int) -> bytes:
    store = get_typestore(Stores.ROS2_JAZZY)
    t = store.types
    sec, nsec = divmod(k * STEP_NS, 10**9)
    msg = t['sensor_msgs/msg/JointState'](
        header=t['std_msgs/msg/Header'](stamp=t['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=''),
        name=['motor_1', 'motor_2', 'motor_3', 'motor_4'], position=np.zeros(0),
        velocity=np.array([float(k), 0.0, 0.0, 0.0]), effort=np.zeros(0))
    return bytes(store.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _source_bag(path, steps: int) -> None:
    """A recording whose log times are shuffled against the stamps (as a busy recorder's)."""
    with BagWriter(path) as bag:
        motors = bag.add_topic('/sim/motor_speeds', 'sensor_msgs/msg/JointState',
                               [qos_profile()])
        for k in range(steps):
            jitter = (k % 3) * STEP_NS  # log time lags the stamp by 0..2 steps
            bag.write(motors, k * STEP_NS + jitter, _cdr_joint_state(k))


def _record_replay(ros_graph, tmp_path, steps: int, replay_params: dict):
    source = tmp_path / 'source.mcap'
    _source_bag(source, steps)
    output = tmp_path / 'again.mcap'
    recorder = ros_graph.start('recorder', {'output': str(output),
                                            'topics': ['/clock', '/replayed/motors']})
    ros_graph.wait_for_nodes(['recorder'])
    replay = ros_graph.start('replay', {
        'bag': str(source), 'remap': ['/sim/motor_speeds:=/replayed/motors'],
        'wait_for_topics': ['/replayed/motors', '/clock'], 'use_sim_time': False,
        **replay_params})
    ros_graph.group.expected_exit.add('replay')
    ros_graph.spin_until(lambda: replay.popen.poll() is not None, 60, 'replay to finish')
    assert replay.popen.returncode == 0, replay.log_tail()
    ros_graph.spin_for(0.5)
    ros_graph.group.expected_exit.add('recorder')
    os.killpg(recorder.popen.pid, signal.SIGINT)
    assert recorder.popen.wait(timeout=10) == 0, recorder.log_tail()
    return output, replay.log_path.read_text()


@pytest.mark.parametrize('rate', [0.0, 2.0])
def test_replayed_bag_rerecords_identically_with_generated_clock(ros_graph, tmp_path, rate):
    steps = 300  # 3 s of sim time
    output, log = _record_replay(ros_graph, tmp_path, steps, {'rate': rate})
    reader = BagReader(output)
    decode = None
    ks, clocks = [], []
    for message in reader.messages():
        if message.topic == '/replayed/motors':
            if decode is None:
                info = reader.topics[message.topic]
                decode = DecoderFactory().decoder_for('cdr', Schema(
                    id=1, name=info.type_name, encoding='ros2msg',
                    data=info.definition.encode()))
            ks.append(int(decode(message.data).velocity[0]))
            assert stamp_ns(message.type_name, message.data) == ks[-1] * STEP_NS
        elif message.topic == '/clock':
            clocks.append(stamp_ns(message.type_name, message.data))
    assert ks == list(range(steps))  # every message, in stamp order
    assert clocks == [k * STEP_NS for k in range(steps)]  # /clock generated from the stamps
    # The node's work has an end: it says so and exits 0 without a fatal callback error.
    assert 'FATAL' not in log and 'Traceback' not in log, log
    report = log.split('[replay] done ', 1)[1].splitlines()[0]
    speed = json.loads(report)['speed']
    if rate > 0:
        assert speed == pytest.approx(rate, rel=0.1)


def test_replay_refuses_a_missing_bag_with_a_reason(ros_graph, tmp_path):
    replay = ros_graph.start('replay', {'bag': str(tmp_path / 'nope.mcap')})
    ros_graph.group.expected_exit.add('replay')
    assert replay.popen.wait(timeout=20) == 2
    assert 'cannot replay' in replay.log_path.read_text()
