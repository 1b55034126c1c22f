"""Bag writer/reader: rosbag2 MCAP layout read back by rosbags and mcap_ros2, truncation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from quadftc_ros.bag import (
    BagReader,
    BagWriter,
    BagWriterError,
    full_definition,
    qos_profile,
    recover,
    rosbag2_directory,
)
from quadftc_ros.bag.__main__ import main as bag_tool
from quadftc_ros.bag.msgdefs import DEFINITION_SEPARATOR, share_dirs

STEP_NS = 10_000_000  # 100 Hz lockstep step [ns]
# CDR bytes are produced by rosbags' serializer: independent of the code under test and
# exact-sized (rclpy's serialize_message pads some types past rosbags' size check).
STORE = get_typestore(Stores.ROS2_JAZZY)
_T = STORE.types


def _header(k: int, frame: str = 'base_link'):
    sec, nsec = divmod(k * STEP_NS, 1_000_000_000)
    return _T['std_msgs/msg/Header'](stamp=_T['builtin_interfaces/msg/Time'](sec=sec,
                                     nanosec=nsec), frame_id=frame)


def _imu(k: int) -> bytes:
    vec, quat = _T['geometry_msgs/msg/Vector3'], _T['geometry_msgs/msg/Quaternion']
    msg = _T['sensor_msgs/msg/Imu'](
        header=_header(k), orientation=quat(x=0.0, y=0.0, z=0.0, w=1.0),
        orientation_covariance=np.zeros(9), angular_velocity=vec(x=0.001 * k, y=0.0, z=0.0),
        angular_velocity_covariance=np.zeros(9),
        linear_acceleration=vec(x=0.0, y=0.0, z=9.81),
        linear_acceleration_covariance=np.zeros(9))
    return bytes(STORE.serialize_cdr(msg, 'sensor_msgs/msg/Imu'))


def _joints(k: int) -> bytes:
    msg = _T['sensor_msgs/msg/JointState'](
        header=_header(k, ''), name=['motor_1', 'motor_2', 'motor_3', 'motor_4'],
        position=np.zeros(0), velocity=np.array([float(k), 2.0 * k, 3.0, 4.0]),
        effort=np.zeros(0))
    return bytes(STORE.serialize_cdr(msg, 'sensor_msgs/msg/JointState'))


def _string(text: str) -> bytes:
    return bytes(STORE.serialize_cdr(_T['std_msgs/msg/String'](data=text),
                                     'std_msgs/msg/String'))


def _write_bag(path: Path, steps: int, chunk_size: int = 256 * 1024) -> None:
    with BagWriter(path, chunk_size=chunk_size) as bag:
        imu = bag.add_topic('/sim/imu', 'sensor_msgs/msg/Imu', [qos_profile(depth=10)])
        motors = bag.add_topic('/sim/motor_speeds', 'sensor_msgs/JointState',
                               [qos_profile(depth=10)])
        mode = bag.add_topic('/aela/mode', 'std_msgs/msg/String',
                             [qos_profile(depth=1, durability='transient_local')])
        for k in range(steps):
            bag.write(imu, k * STEP_NS, _imu(k))
            bag.write(motors, k * STEP_NS, _joints(k))
            if k % 50 == 0:
                bag.write(mode, k * STEP_NS, _string(f'NOMINAL: {k}'))


def test_full_definition_starts_with_own_msg_and_lists_every_dependency_once():
    text = full_definition('sensor_msgs/msg/Imu')
    own = (share_dirs()[0] / 'sensor_msgs' / 'msg' / 'Imu.msg').read_text()
    assert text.startswith(own.rstrip('\n'))
    names = [line[5:] for line in text.splitlines() if line.startswith('MSG: ')]
    assert names == ['std_msgs/Header', 'builtin_interfaces/Time', 'geometry_msgs/Quaternion',
                     'geometry_msgs/Vector3']
    assert text.count(DEFINITION_SEPARATOR) == len(names)


@pytest.mark.parametrize('type_name', [
    'nav_msgs/msg/Odometry', 'diagnostic_msgs/msg/DiagnosticArray',
    'rcl_interfaces/msg/ParameterEvent', 'rcl_interfaces/msg/Log',
    'trajectory_msgs/msg/MultiDOFJointTrajectory', 'visualization_msgs/msg/MarkerArray',
    'rosgraph_msgs/msg/Clock', 'sensor_msgs/msg/CameraInfo', 'geometry_msgs/msg/WrenchStamped'])
def test_full_definition_parses_to_the_same_fields_as_the_ros2_jazzy_store(type_name):
    parsed = get_types_from_msg(full_definition(type_name), type_name)
    reference = get_typestore(Stores.ROS2_JAZZY)
    for name, (consts, fields) in parsed.items():
        ref_consts, ref_fields = reference.fielddefs[name]
        assert [f[0] for f in fields] == [f[0] for f in ref_fields], name
        assert sorted(c[0] for c in consts) == sorted(c[0] for c in ref_consts), name


def test_directory_bag_reads_back_with_rosbags_anyreader(tmp_path):
    path = tmp_path / 'run'
    _write_bag(path, steps=300)
    assert (path / 'metadata.yaml').is_file() and (path / 'run_0.mcap').is_file()
    with AnyReader([path]) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
        assert counts == {'/sim/imu': 300, '/sim/motor_speeds': 300, '/aela/mode': 6}
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/sim/imu'] == 'sensor_msgs/msg/Imu'
        qos = {c.topic: c.ext.offered_qos_profiles for c in reader.connections}
        assert qos['/aela/mode'][0].depth == 1
        assert qos['/aela/mode'][0].durability.name == 'TRANSIENT_LOCAL'
        seen = 0
        for connection, timestamp, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            if connection.topic == '/sim/imu':
                k = timestamp // STEP_NS
                np.testing.assert_allclose(msg.angular_velocity.x, 0.001 * k, rtol=0, atol=0)
                assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == timestamp
            seen += 1
        assert seen == 606


def test_single_file_bag_decodes_every_message_with_mcap_ros2(tmp_path):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=120, chunk_size=4096)
    with open(path, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == 'ros2'
        summary = reader.get_summary()
        assert summary.statistics.message_count == 243
        assert len(summary.chunk_indexes) > 1
        assert {c.compression for c in summary.chunk_indexes} == {'lz4'}
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == full_definition(schema.name)
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert 'offered_qos_profiles' in channel.metadata
            assert channel.metadata['topic_type_hash'].startswith('RIHS01_')
        meta = {m.name: m.metadata for m in reader.iter_metadata()}
        assert 'serialized_metadata' in meta['rosbag2'] and meta['rosbag2']['ros_distro']
        decoded = 0
        for _, channel, message, ros_msg in reader.iter_decoded_messages():
            if channel.topic == '/sim/motor_speeds':
                assert list(ros_msg.name) == ['motor_1', 'motor_2', 'motor_3', 'motor_4']
                assert ros_msg.velocity[0] == message.log_time // STEP_NS
            decoded += 1
        assert decoded == 243


def test_truncated_file_yields_exactly_the_complete_chunks(tmp_path):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=400, chunk_size=8192)
    full = path.read_bytes()
    with open(path, 'rb') as handle:
        chunks = make_reader(handle).get_summary().chunk_indexes
    assert len(chunks) >= 5
    # Cut inside the fourth chunk: the first three (and nothing of the fourth) survive.
    cut = chunks[3].chunk_start_offset + chunks[3].chunk_length // 2
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(full[:cut])
    reader = BagReader(broken)
    messages = list(reader.messages())
    assert not reader.complete and reader.error
    assert reader.chunk_count == 3
    expected_end = chunks[2].message_end_time
    assert messages[-1].log_time_ns == expected_end
    with open(path, 'rb') as handle:  # mcap's own chunk parser as the reference
        chunk_records = [r for r in StreamReader(handle, emit_chunks=True).records
                         if isinstance(r, Chunk)]
    first_three = [m for c in chunk_records[:3] for m in breakup_chunk(c)
                   if isinstance(m, Message)]
    assert len(messages) == len(first_three)
    assert [m.data for m in messages] == [m.data for m in first_three]


def test_recover_turns_a_truncated_file_into_a_complete_bag(tmp_path):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=400, chunk_size=8192)
    data = path.read_bytes()
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(data[: len(data) * 2 // 3])
    summary, why = recover(broken, tmp_path / 'fixed')
    assert why and summary.closed and summary.message_count > 0
    with AnyReader([tmp_path / 'fixed']) as reader:
        n = sum(1 for c, _, raw in reader.messages() if reader.deserialize(raw, c.msgtype))
    assert n == summary.message_count


def test_complete_bag_scan_reports_complete_and_counts(tmp_path):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=50)
    reader = BagReader(path).scan()
    assert reader.complete and reader.error == ''
    assert reader.topics['/sim/imu'].count == 50
    assert reader.topics['/aela/mode'].qos_profiles()[0]['durability'] == 'transient_local'
    assert 'rosbag2' in reader.metadata


def test_writer_rejects_bad_input_without_changing_state(tmp_path):
    path = tmp_path / 'run.mcap'
    bag = BagWriter(path)
    imu = bag.add_topic('/sim/imu', 'sensor_msgs/msg/Imu')
    with pytest.raises(BagWriterError):
        bag.add_topic('/sim/imu', 'std_msgs/msg/String')
    with pytest.raises(BagWriterError):
        bag.add_topic('/x', 'no_such_pkg/msg/Nothing')
    with pytest.raises(BagWriterError):
        bag.add_topic('relative', 'std_msgs/msg/String')
    with pytest.raises(BagWriterError):
        bag.write(imu + 99, 0, b'\x00\x01\x00\x00')
    with pytest.raises(BagWriterError):
        bag.write(imu, -1, _imu(0))
    assert bag.message_count == 0
    bag.write(imu, 0, _imu(0))
    summary = bag.close()
    assert summary.message_count == 1 and summary.closed
    with pytest.raises(BagWriterError):
        bag.write(imu, 1, _imu(1))
    with pytest.raises(BagWriterError):
        BagWriter(path)
    with pytest.raises(ValueError):
        qos_profile(reliability='sometimes')


def test_directory_view_of_a_single_file_reads_with_anyreader(tmp_path):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=40)
    view = rosbag2_directory(path, tmp_path / 'view')
    with AnyReader([view]) as reader:
        assert {c.topic: c.msgcount for c in reader.connections}['/sim/imu'] == 40
        assert sum(1 for c, _, raw in reader.messages()
                   if reader.deserialize(raw, c.msgtype) is not None) == 81


def test_bag_tool_filters_recovers_and_reports(tmp_path, capsys):
    path = tmp_path / 'run.mcap'
    _write_bag(path, steps=200, chunk_size=4096)
    assert bag_tool(['filter', str(path), str(tmp_path / 'f.mcap'), '--exclude',
                     '/sim/motor_speeds']) == 0
    kept = BagReader(tmp_path / 'f.mcap').scan().topics
    assert set(kept) == {'/sim/imu', '/aela/mode'} and kept['/sim/imu'].count == 200
    broken = tmp_path / 'broken.mcap'
    broken.write_bytes(path.read_bytes()[:20000])
    assert bag_tool(['recover', str(broken), str(tmp_path / 'fixed.mcap')]) == 0
    assert BagReader(tmp_path / 'fixed.mcap').scan().complete
    capsys.readouterr()
    assert bag_tool(['info', str(broken)]) == 0
    assert 'complete:  False' in capsys.readouterr().out
    assert bag_tool(['info', str(tmp_path / 'missing.mcap')]) == 2
