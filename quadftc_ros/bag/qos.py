"""QoS profiles <-> the rosbag2 (metadata v9) QoS dicts bags store per channel.

rclpy is imported inside the functions only, so that ``quadftc_ros.bag`` stays free of it.
"""

from __future__ import annotations

__all__ = ['qos_from_profile_dict', 'qos_to_profile_dict']


def qos_to_profile_dict(qos) -> dict:
    """A QoSProfile (rclpy) -> rosbag2 (metadata v9) QoS dict, as stored in bag channels."""
    from quadftc_ros.bag.writer import qos_profile

    def _name(policy) -> str:
        return policy.name.lower()

    return qos_profile(
        history=_name(qos.history), depth=int(qos.depth), reliability=_name(qos.reliability),
        durability=_name(qos.durability), liveliness=_name(qos.liveliness),
        deadline_ns=qos.deadline.nanoseconds, lifespan_ns=qos.lifespan.nanoseconds,
        liveliness_lease_ns=qos.liveliness_lease_duration.nanoseconds,
        avoid_ros_namespace_conventions=bool(qos.avoid_ros_namespace_conventions))


def qos_from_profile_dict(profile: dict, default_depth: int = 10):
    """rosbag2 QoS dict -> rclpy QoSProfile for re-publishing a recorded topic.

    History is always keep-last: DDS does not propagate a writer's history, so bags hold
    ``unknown``/depth 0 for it; ``default_depth`` [messages] replaces a zero depth.
    """
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    reliable = str(profile.get('reliability', 'reliable')).lower() != 'best_effort'
    latched = str(profile.get('durability', 'volatile')).lower() == 'transient_local'
    depth = int(profile.get('depth', 0) or 0) or default_depth
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE)
