"""/tf and /tf_static without DDS: TFMessage CDR, odometry transforms, the bag (bag/tf.py)."""

from __future__ import annotations

import math

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from quadftc_ros.bag import BagWriter, full_definition, qos_profile, rosbag2_directory
from quadftc_ros.bag.msgdefs import BUNDLED_TYPE_HASHES, type_hash
from quadftc_ros.bag.recording import Recording
from quadftc_ros.bag.tf import (
    TF_STATIC_TOPIC,
    TF_TOPIC,
    TF_TYPE,
    Transform,
    camera_transform,
    decode_tf,
    encode_tf,
    odometry_transform,
    quaternion_from_matrix,
)
from quadftc_ros.core.camera import BODY_FROM_CAMERA
from quadftc_ros.core.frames import rotation_matrix_from_quat

STORE = get_typestore(Stores.ROS2_JAZZY)
T = STORE.types
STEP_NS = 10_000_000


def _time(ns: int):
    sec, nsec = divmod(ns, 1_000_000_000)
    return T['builtin_interfaces/msg/Time'](sec=sec, nanosec=nsec)


def _odometry(k: int, position, quat_xyzw, child: str = 'base_link',
              little_endian: bool = True) -> bytes:
    """nav_msgs/Odometry stamped with step k, serialised by rosbags (an independent writer)."""
    pose = T['geometry_msgs/msg/Pose'](
        position=T['geometry_msgs/msg/Point'](*position),
        orientation=T['geometry_msgs/msg/Quaternion'](*quat_xyzw))
    twist = T['geometry_msgs/msg/Twist'](linear=T['geometry_msgs/msg/Vector3'](1.0, 2.0, 3.0),
                                         angular=T['geometry_msgs/msg/Vector3'](0.0, 0.0, 0.1))
    msg = T['nav_msgs/msg/Odometry'](
        header=T['std_msgs/msg/Header'](stamp=_time(k * STEP_NS), frame_id='map'),
        child_frame_id=child,
        pose=T['geometry_msgs/msg/PoseWithCovariance'](pose=pose, covariance=np.arange(36.0)),
        twist=T['geometry_msgs/msg/TwistWithCovariance'](twist=twist,
                                                         covariance=np.zeros(36)))
    serialize = STORE.serialize_cdr
    return bytes(serialize(msg, 'nav_msgs/msg/Odometry', little_endian=little_endian))


def _unit_quaternion(rng: np.random.Generator) -> tuple[float, ...]:
    q = rng.normal(size=4)
    return tuple(q / np.linalg.norm(q))


def test_tf_message_bytes_equal_rosbags_serialisation_and_decode_back():
    transforms = [Transform(1_234_567_890, 'map', 'base_link', (1.5, -2.25, 3.0),
                            (0.0, 0.0, math.sin(0.3), math.cos(0.3))),
                  Transform(-5, 'map', 'base_link_estimate_long_name', (0.1, 0.2, 0.3),
                            (0.5, 0.5, 0.5, 0.5))]
    data = encode_tf(transforms)
    msg = T['tf2_msgs/msg/TFMessage'](transforms=[
        T['geometry_msgs/msg/TransformStamped'](
            header=T['std_msgs/msg/Header'](stamp=_time(t.stamp_ns), frame_id=t.parent),
            child_frame_id=t.child,
            transform=T['geometry_msgs/msg/Transform'](
                translation=T['geometry_msgs/msg/Vector3'](*t.translation),
                rotation=T['geometry_msgs/msg/Quaternion'](*t.rotation)))
        for t in transforms])
    assert data == bytes(STORE.serialize_cdr(msg, TF_TYPE))
    assert decode_tf(data) == transforms
    big = bytes(STORE.serialize_cdr(msg, TF_TYPE, little_endian=False))
    assert decode_tf(big) == transforms
    with pytest.raises(ValueError):
        decode_tf(data[:-3])


@pytest.mark.parametrize('little_endian', [True, False])
def test_odometry_transform_copies_stamp_frame_and_pose_bit_for_bit(little_endian):
    rng = np.random.default_rng(20)
    position, quat = tuple(rng.normal(size=3) * 10), _unit_quaternion(rng)
    data = _odometry(123, position, quat, little_endian=little_endian)
    transform = odometry_transform(data, 'base_link_estimate')
    assert transform == Transform(123 * STEP_NS, 'map', 'base_link_estimate', position, quat)


def test_a_pose_no_visualiser_can_use_gives_no_transform():
    good = _odometry(1, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0))
    assert odometry_transform(good[:60], 'base_link') is None  # truncated
    assert odometry_transform(_odometry(1, (math.nan, 0.0, 1.0), (0.0, 0.0, 0.0, 1.0)),
                              'base_link') is None
    assert odometry_transform(_odometry(1, (0.0, 0.0, 1.0), (0.0, 0.0, 0.0, 0.5)),
                              'base_link') is None
    assert odometry_transform(b'', 'base_link') is None


def test_quaternion_from_matrix_inverts_the_project_rotation_for_any_rotation():
    rng = np.random.default_rng(7)
    for _ in range(200):
        w, x, y, z = _unit_quaternion(rng)
        q = quaternion_from_matrix(rotation_matrix_from_quat([w, x, y, z]))
        sign = 1.0 if w >= 0 else -1.0
        np.testing.assert_allclose(q, [sign * x, sign * y, sign * z, sign * w], atol=1e-12)


def test_camera_transform_is_the_documented_mount():
    # core/camera.py: at the body origin, camera x = body -y, y = body -x, z = body -z.
    transform = camera_transform(42)
    assert (transform.parent, transform.child, transform.stamp_ns) == ('base_link', 'camera',
                                                                      42)
    assert transform.translation == (0.0, 0.0, 0.0)
    x, y, z, w = transform.rotation
    np.testing.assert_allclose(rotation_matrix_from_quat([w, x, y, z]), BODY_FROM_CAMERA,
                               atol=1e-12)
    np.testing.assert_allclose(transform.rotation, [math.sqrt(0.5), -math.sqrt(0.5), 0, 0],
                               atol=1e-15)


def test_the_bundled_tf2_msgs_definition_and_hash_are_what_ros_would_store():
    text = full_definition(TF_TYPE)
    assert text.startswith('geometry_msgs/TransformStamped[] transforms\n' + '=' * 80 +
                           '\nMSG: geometry_msgs/TransformStamped\n')
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, TF_TYPE))
    assert store.hash_rihs01(TF_TYPE) == STORE.hash_rihs01(TF_TYPE) == type_hash(TF_TYPE)
    assert type_hash(TF_TYPE) == BUNDLED_TYPE_HASHES[TF_TYPE]


def _recorded(tmp_path, transform_topics=(TF_TOPIC, TF_STATIC_TOPIC), steps: int = 20):
    """A bag of ground truth and odometry through Recording, the last step republished."""
    rng = np.random.default_rng(3)
    path = tmp_path / 'run.mcap'
    recording = Recording(BagWriter(path), transform_topics=transform_topics)
    recording.add_topic('/sim/ground_truth', 'nav_msgs/msg/Odometry', [qos_profile()])
    recording.add_topic('/ekf/odom', 'nav_msgs/msg/Odometry', [qos_profile()])
    truth, estimate = [], []
    for k in range(steps):
        truth.append((tuple(rng.normal(size=3)), _unit_quaternion(rng)))
        estimate.append((tuple(rng.normal(size=3)), _unit_quaternion(rng)))
        recording.on_message('/sim/ground_truth', k * STEP_NS, _odometry(k, *truth[-1]))
        recording.on_message('/ekf/odom', k * STEP_NS, _odometry(k, *estimate[-1]))
    # A republish of the last step (lockstep) is written once, so it adds no transform.
    recording.on_message('/sim/ground_truth', steps * STEP_NS, _odometry(steps - 1, *truth[-1]))
    # An invalid estimate gives no transform.
    recording.on_message('/ekf/odom', steps * STEP_NS,
                         _odometry(steps, (math.nan,) * 3, (0.0, 0.0, 0.0, 1.0)))
    report = recording.close()
    return path, truth, estimate, report


def test_recording_derives_one_transform_per_written_odometry_readable_by_rosbags(tmp_path):
    path, truth, estimate, report = _recorded(tmp_path)
    assert report['transforms_skipped'] == 1
    assert report['per_topic'][TF_TOPIC]['written'] == 2 * len(truth)
    assert report['per_topic'][TF_STATIC_TOPIC]['written'] == 1
    seen: dict[str, list] = {TF_TOPIC: [], TF_STATIC_TOPIC: []}
    with AnyReader([rosbag2_directory(path, tmp_path / 'view')]) as reader:
        connections = [c for c in reader.connections if c.topic in seen]
        qos = {c.topic: c.ext.offered_qos_profiles for c in connections}
        assert qos[TF_STATIC_TOPIC][0].durability == QosDurability.TRANSIENT_LOCAL
        assert qos[TF_STATIC_TOPIC][0].reliability == QosReliability.RELIABLE
        assert qos[TF_STATIC_TOPIC][0].depth == 1
        assert qos[TF_TOPIC][0].durability == QosDurability.VOLATILE
        assert {c.msgtype for c in connections} == {TF_TYPE}
        for connection, log_time, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            seen[connection.topic].append((log_time, msg))
    got = {}
    for log_time, msg in seen[TF_TOPIC]:
        (item,) = msg.transforms
        stamp = item.header.stamp.sec * 10**9 + item.header.stamp.nanosec
        assert log_time == stamp
        t, r = item.transform.translation, item.transform.rotation
        got[(item.header.frame_id, item.child_frame_id, stamp)] = ((t.x, t.y, t.z),
                                                                   (r.x, r.y, r.z, r.w))
    for k, (truth_k, estimate_k) in enumerate(zip(truth, estimate, strict=True)):
        assert got.pop(('map', 'base_link', k * STEP_NS)) == truth_k
        assert got.pop(('map', 'base_link_estimate', k * STEP_NS)) == estimate_k
    assert not got
    # The MCAP channel metadata, which `ros2 bag play` reads to latch /tf_static again.
    with open(path, 'rb') as stream:
        channels = {c.topic: c for c in make_reader(stream).get_summary().channels.values()}
    (offered,) = yaml.safe_load(channels[TF_STATIC_TOPIC].metadata['offered_qos_profiles'])
    assert (offered['durability'], offered['reliability'], offered['history'],
            offered['depth']) == ('transient_local', 'reliable', 'keep_last', 1)
    assert channels[TF_TOPIC].metadata['topic_type_hash'] == BUNDLED_TYPE_HASHES[TF_TYPE]
    ((_, static),) = seen[TF_STATIC_TOPIC]
    (mount,) = static.transforms
    assert (mount.header.frame_id, mount.child_frame_id) == ('base_link', 'camera')


def test_recording_derives_nothing_when_the_transforms_are_not_selected(tmp_path):
    path, _, _, report = _recorded(tmp_path, transform_topics=(), steps=3)
    assert TF_TOPIC not in report['per_topic'] and 'transforms_skipped' not in report
    only_dynamic = _recorded(tmp_path / 'b', transform_topics=(TF_TOPIC,), steps=3)[3]
    assert TF_STATIC_TOPIC not in only_dynamic['per_topic']
