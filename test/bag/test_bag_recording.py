"""Recorder logic without DDS: topic selection, QoS adaptation, counts, republish filter."""

from __future__ import annotations

import json

import pytest
from rosbags.typesys import Stores, get_typestore

from quadftc_ros.bag import BagReader, BagWriter, qos_profile
from quadftc_ros.bag.recording import Recording, TopicSelector, subscription_qos

# An empty std_msgs/String in CDR (little endian): encapsulation header + length 1 + NUL.
EMPTY_STRING_CDR = b'\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00'
STORE = get_typestore(Stores.ROS2_JAZZY)
_T = STORE.types
STEP_NS = 10_000_000


def _point(k: int, x: float = 0.0, frame: str = 'map') -> bytes:
    """geometry_msgs/PointStamped stamped with step k (a stamped per-step message)."""
    sec, nsec = divmod(k * STEP_NS, 1_000_000_000)
    msg = _T['geometry_msgs/msg/PointStamped'](
        header=_T['std_msgs/msg/Header'](stamp=_T['builtin_interfaces/msg/Time'](
            sec=sec, nanosec=nsec), frame_id=frame),
        point=_T['geometry_msgs/msg/Point'](x=x, y=0.0, z=0.0))
    return bytes(STORE.serialize_cdr(msg, 'geometry_msgs/msg/PointStamped'))


def _log(text: str) -> bytes:
    """rcl_interfaces/Log at t = 0 (stamped, on an event topic)."""
    msg = _T['rcl_interfaces/msg/Log'](
        stamp=_T['builtin_interfaces/msg/Time'](sec=0, nanosec=0), level=20, name='sim',
        msg=text, file='', function='', line=0)
    return bytes(STORE.serialize_cdr(msg, 'rcl_interfaces/msg/Log'))


def test_selector_records_all_visible_topics_or_exactly_the_configured_list():
    everything = TopicSelector(exclude=('/sim/camera/image',))
    assert everything.wants('/sim/imu')
    assert not everything.wants('/sim/camera/image')
    assert not everything.wants('/_action/hidden')
    listed = TopicSelector(include=('/sim/imu', '/rosout'))
    assert listed.wants('/rosout') and not listed.wants('/sim/position')
    with pytest.raises(ValueError):
        TopicSelector(include=('sim/imu',))


def test_subscription_qos_is_compatible_with_every_publisher():
    latched = qos_profile(depth=1, durability='transient_local')
    best_effort = qos_profile(reliability='best_effort')
    assert subscription_qos([latched], depth=100)['durability'] == 'transient_local'
    assert subscription_qos([latched, qos_profile()], depth=100)['durability'] == 'volatile'
    assert subscription_qos([qos_profile()], depth=100)['reliability'] == 'reliable'
    assert subscription_qos([qos_profile(), best_effort], depth=7) == qos_profile(
        depth=7, reliability='best_effort')
    with pytest.raises(ValueError):
        subscription_qos([], depth=0)


def test_counts_written_received_and_publisher_sequence_gaps(tmp_path):
    recording = Recording(BagWriter(tmp_path / 'r.mcap'), summary_file=tmp_path / 's.json')
    recording.add_topic('/aela/mode', 'std_msgs/msg/String', [qos_profile()])
    for seq in (1, 2, 3, 6, 7):  # 4 and 5 lost before the recorder saw them
        assert recording.on_message('/aela/mode', seq * 10, EMPTY_STRING_CDR, seq, True)
    assert not recording.on_message('/never/registered', 0, EMPTY_STRING_CDR)
    # With several publishers the sequence numbers interleave: no gap is inferred.
    assert recording.on_message('/aela/mode', 80, EMPTY_STRING_CDR, 1, False)
    totals = recording.totals()
    assert totals == {'received': 7, 'written': 6, 'republished': 0, 'failed': 1, 'gaps': 2,
                      'dropped': 3}
    report = recording.close()
    assert report is recording.close()  # idempotent
    assert json.loads((tmp_path / 's.json').read_text())['per_topic']['/aela/mode'] == {
        'received': 6, 'written': 6, 'republished': 0, 'failed': 0, 'gaps': 2, 'dropped': 2}
    assert BagReader(tmp_path / 'r.mcap').scan().topics['/aela/mode'].count == 6


def test_a_republished_step_is_written_once_and_not_counted_as_dropped(tmp_path):
    recording = Recording(BagWriter(tmp_path / 'r.mcap'))
    recording.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
    # Steps 0, 1, then step 1 twice more (the sim waits), and a first-step pair (trim k,
    # computed k + 1) sent twice in the same order, as a node's republish does.
    sent = [_point(0), _point(1), _point(1), _point(1), _point(2), _point(3, 1.0),
            _point(2), _point(3, 1.0)]
    written = [recording.on_message('/sim/position', i, data) for i, data in enumerate(sent)]
    assert written == [True, True, False, False, True, True, False, False]
    stats = recording.stats['/sim/position']
    assert (stats.received, stats.written, stats.republished, stats.dropped) == (8, 4, 4, 0)
    recording.close()
    assert BagReader(tmp_path / 'r.mcap').scan().topics['/sim/position'].count == 4


def test_a_republish_is_found_whatever_its_padding_bytes_hold(tmp_path):
    # rclpy's typed publishers leave CDR alignment padding uninitialised (and may add
    # trailing slack): the same message sent twice can differ there.
    recording = Recording(BagWriter(tmp_path / 'r.mcap'))
    recording.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
    clean = _point(4, 1.0, frame='base_link')  # 10-byte frame id: 2 padding bytes after it
    padding = 4 + 8 + 4 + len('base_link') + 1  # encapsulation, stamp, length, chars + NUL
    assert clean[padding:padding + 2] == b'\x00\x00'
    dirty = clean[:padding] + b'se' + clean[padding + 2:] + b'\x07'
    assert recording.on_message('/sim/position', 0, clean)
    assert not recording.on_message('/sim/position', 0, dirty)
    assert recording.stats['/sim/position'].republished == 1
    recording.close()


def test_the_same_stamp_with_other_bytes_is_a_new_message(tmp_path):
    recording = Recording(BagWriter(tmp_path / 'r.mcap'))
    recording.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
    assert recording.on_message('/sim/position', 0, _point(5, 0.0))
    assert recording.on_message('/sim/position', 0, _point(5, 0.5))
    recording.close()


def test_equal_unstamped_or_event_messages_are_all_written(tmp_path):
    # A latched or state topic may say the same thing twice, and two equal log lines are
    # two events: only stamped per-step data is taken for a republish.
    recording = Recording(BagWriter(tmp_path / 'r.mcap'))
    recording.add_topic('/aela/mode', 'std_msgs/msg/String', [qos_profile()])
    recording.add_topic('/rosout', 'rcl_interfaces/msg/Log', [qos_profile()])
    assert all(recording.on_message('/aela/mode', k, EMPTY_STRING_CDR) for k in range(3))
    assert all(recording.on_message('/rosout', k, _log('waiting')) for k in range(3))
    assert recording.totals()['republished'] == 0
    recording.close()


def test_the_republish_filter_can_be_switched_off(tmp_path):
    recording = Recording(BagWriter(tmp_path / 'r.mcap'), drop_republished=False)
    recording.add_topic('/sim/position', 'geometry_msgs/msg/PointStamped', [qos_profile()])
    assert all(recording.on_message('/sim/position', 0, _point(1)) for _ in range(3))
    recording.close()
