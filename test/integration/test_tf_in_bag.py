"""A recorded graph's bag carries /tf and /tf_static that match its ground truth (rosbags)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability

from quadftc_ros.bag import rosbag2_directory
from quadftc_ros.core.camera import BODY_FROM_CAMERA
from quadftc_ros.core.frames import rotation_matrix_from_quat
from quadftc_ros.runner.graph import run_scenario
from quadftc_ros.runner.scenario import load_scenario

pytestmark = pytest.mark.integration


def _stamp(header) -> int:
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def _pose(pose) -> tuple[tuple[float, ...], tuple[float, ...]]:
    p, q = pose.position, pose.orientation
    return (p.x, p.y, p.z), (q.x, q.y, q.z, q.w)


DURATION_S = 2.0


@pytest.fixture(scope='module')
def run_bag(tmp_path_factory) -> Path:
    """The bag of a short graph run (hover_fault, 2 s), recorded by `quadftc run`'s runner."""
    folder = tmp_path_factory.mktemp('tf_run')
    scenario = load_scenario('hover_fault')
    scenario.duration_s = DURATION_S
    bag = folder / 'run.mcap'
    result = run_scenario(scenario, bag=bag, quiet=True, log_dir=folder / 'logs')
    assert result.exit_code == 0, result.reason
    return bag


def test_the_bag_of_a_run_places_vehicle_estimate_and_camera(run_bag, tmp_path):
    bag = run_bag
    topics = ('/sim/ground_truth', '/ekf/odom', '/tf', '/tf_static')
    seen: dict[str, list] = {topic: [] for topic in topics}
    with AnyReader([rosbag2_directory(bag, tmp_path / 'view')]) as reader:
        connections = [c for c in reader.connections if c.topic in topics]
        qos = {c.topic: c.ext.offered_qos_profiles for c in connections}
        for connection, _, raw in reader.messages(connections=connections):
            seen[connection.topic].append(reader.deserialize(raw, connection.msgtype))
    assert [p.durability for p in qos['/tf_static']] == [QosDurability.TRANSIENT_LOCAL]
    transforms = {}
    for msg in seen['/tf']:
        (item,) = msg.transforms
        t, r = item.transform.translation, item.transform.rotation
        key = (item.header.frame_id, item.child_frame_id, _stamp(item.header))
        assert key not in transforms, key  # one transform per recorded odometry message
        transforms[key] = ((t.x, t.y, t.z), (r.x, r.y, r.z, r.w))
    steps = int(round(DURATION_S / 0.01)) + 1
    assert len(seen['/sim/ground_truth']) == steps and len(seen['/ekf/odom']) > steps - 5
    for source, child in (('/sim/ground_truth', 'base_link'), ('/ekf/odom',
                                                                'base_link_estimate')):
        for msg in seen[source]:
            position, quat = transforms.pop(('map', child, _stamp(msg.header)))
            want_position, want_quat = _pose(msg.pose.pose)
            np.testing.assert_allclose(position, want_position, rtol=0, atol=1e-9)
            np.testing.assert_allclose(quat, want_quat, rtol=0, atol=1e-9)
    assert not transforms  # nothing else on /tf
    ((mount,),) = [msg.transforms for msg in seen['/tf_static']]
    assert (mount.header.frame_id, mount.child_frame_id) == ('base_link', 'camera')
    assert _stamp(mount.header) == _stamp(seen['/sim/ground_truth'][0].header)
    t, r = mount.transform.translation, mount.transform.rotation
    np.testing.assert_allclose([t.x, t.y, t.z], [0.0, 0.0, 0.0], atol=1e-12)
    # The sim's camera (docs/simulator.md): the mount of core/camera.py, which its frames use.
    np.testing.assert_allclose(rotation_matrix_from_quat([r.w, r.x, r.y, r.z]),
                               BODY_FROM_CAMERA, rtol=0, atol=1e-9)


def test_replay_skips_the_transforms_it_has_no_typesupport_for(run_bag, ros_graph):
    # No tf2_msgs wheel here: the replay publishes the rest and says why /tf is left out.
    replay = ros_graph.start('replay', {'bag': str(run_bag), 'rate': 0.0,
                                        'topics': ['/tf', '/tf_static', '/sim/imu'],
                                        'use_sim_time': False})
    ros_graph.group.expected_exit.add('replay')
    assert replay.popen.wait(timeout=60) == 0, replay.log_tail()
    log = replay.log_path.read_text()
    assert 'not replaying /tf: no typesupport for tf2_msgs/msg/TFMessage installed' in log
    assert 'not replaying /tf_static: no typesupport' in log
    assert f'"published": {int(round(DURATION_S / 0.01)) + 1}' in log, log
