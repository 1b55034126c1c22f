"""QoS profiles <-> rosbag2 QoS dicts (bag/qos.py): what a bag stores and what replay offers."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from quadftc_ros.bag.qos import qos_from_profile_dict, qos_to_profile_dict


def test_a_latched_best_effort_profile_survives_the_round_trip():
    qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=3,
                     reliability=ReliabilityPolicy.BEST_EFFORT,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
    stored = qos_to_profile_dict(qos)
    assert (stored['reliability'], stored['durability'], stored['depth']) == (
        'best_effort', 'transient_local', 3)
    back = qos_from_profile_dict(stored)
    assert (back.reliability, back.durability, back.depth) == (
        ReliabilityPolicy.BEST_EFFORT, DurabilityPolicy.TRANSIENT_LOCAL, 3)


def test_a_recorded_zero_depth_becomes_the_default_depth_and_history_keep_last():
    # DDS does not propagate a writer's history: bags hold unknown/0 for it.
    back = qos_from_profile_dict({'history': 'unknown', 'depth': 0}, default_depth=7)
    assert (back.history, back.depth, back.reliability, back.durability) == (
        HistoryPolicy.KEEP_LAST, 7, ReliabilityPolicy.RELIABLE, DurabilityPolicy.VOLATILE)
