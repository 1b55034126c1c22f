"""Recorder logic without DDS: topic selection, QoS adaptation, received/written/gap counts."""

from __future__ import annotations

import json

import pytest

from quadftc_ros.bag import BagReader, BagWriter, qos_profile
from quadftc_ros.bag.recording import Recording, TopicSelector, subscription_qos

# An empty std_msgs/String in CDR (little endian): encapsulation header + length 1 + NUL.
EMPTY_STRING_CDR = b'\x00\x01\x00\x00\x01\x00\x00\x00\x00\x00\x00\x00'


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
    assert totals == {'received': 7, 'written': 6, 'failed': 1, 'gaps': 2, 'dropped': 3}
    report = recording.close()
    assert report is recording.close()  # idempotent
    assert json.loads((tmp_path / 's.json').read_text())['per_topic']['/aela/mode'] == {
        'received': 6, 'written': 6, 'failed': 0, 'gaps': 2, 'dropped': 2}
    assert BagReader(tmp_path / 'r.mcap').scan().topics['/aela/mode'].count == 6
