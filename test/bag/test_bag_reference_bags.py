"""The reference bags in bags/ read with rosbags (AnyReader) and mcap_ros2, every message.

Also: schema names are the ROS type names and schema texts are the full ROS definitions
(the installed .msg sources, as rosbag2 concatenates them), matching rosbags' own Jazzy
type store field for field.
"""

from __future__ import annotations

from pathlib import Path

import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from quadftc_ros.bag import full_definition, rosbag2_directory

BAGS = sorted((Path(__file__).resolve().parents[2] / 'bags').glob('ref_*.mcap'))
GRAPH_TOPICS = {'/clock', '/sim/ground_truth', '/sim/imu', '/sim/position', '/sim/velocity',
                '/sim/motor_speeds', '/sim/status', '/control/motor_command',
                '/control/wrench', '/ekf/odom', '/fdi/status', '/aela/setpoint', '/aela/mode',
                '/parameter_events', '/rosout'}


@pytest.fixture(params=BAGS, ids=[b.name for b in BAGS])
def bag(request):
    return request.param


def test_reference_bags_exist_and_are_small():
    assert len(BAGS) >= 2
    for path in BAGS:
        assert path.stat().st_size <= 5 * 2**20, path


def test_every_message_decodes_with_mcap_ros2_and_schemas_are_the_ros_definitions(bag):
    jazzy = get_typestore(Stores.ROS2_JAZZY)
    with open(bag, 'rb') as handle:
        reader = make_reader(handle, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert reader.get_header().profile == 'ros2'
        topics = {c.topic for c in summary.channels.values()}
        assert GRAPH_TOPICS <= topics, GRAPH_TOPICS - topics
        for schema in summary.schemas.values():
            assert schema.encoding == 'ros2msg'
            assert schema.data.decode() == full_definition(schema.name)
            parsed = get_types_from_msg(schema.data.decode(), schema.name)
            for name, (_, fields) in parsed.items():
                assert [f[0] for f in fields] == [f[0] for f in jazzy.fielddefs[name][1]]
        for channel in summary.channels.values():
            assert channel.message_encoding == 'cdr'
            assert channel.metadata['offered_qos_profiles'].startswith('- ')
        count = sum(1 for _ in reader.iter_decoded_messages())
    assert count == summary.statistics.message_count


def test_every_message_deserialises_with_rosbags_anyreader(bag, tmp_path):
    with AnyReader([rosbag2_directory(bag, tmp_path / 'view')]) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        assert types['/sim/ground_truth'] == 'nav_msgs/msg/Odometry'
        assert types['/fdi/status'] == 'diagnostic_msgs/msg/DiagnosticArray'
        count = 0
        for connection, _, raw in reader.messages():
            reader.deserialize(raw, connection.msgtype)
            count += 1
        assert count == sum(c.msgcount for c in reader.connections)
