"""The simulator's wind ground truth <-> /sim/wind (geometry_msgs/Vector3Stamped, frame map)."""

from __future__ import annotations

from geometry_msgs.msg import Vector3Stamped

from quadftc_ros.nodes.msgs.sensors import velocity_to_msg
from quadftc_ros.nodes.msgs.stamps import time_from_msg

__all__ = ['WIND_FRAME', 'wind_to_msg', 'wind_from_msg']

#: The wind is the air's velocity in the world frame (REP-103 ENU).
WIND_FRAME = 'map'


def wind_to_msg(t: float, wind) -> Vector3Stamped:
    """(t [s sim], wind velocity [m/s, map]) -> /sim/wind."""
    return velocity_to_msg(t, wind, WIND_FRAME)


def wind_from_msg(msg: Vector3Stamped) -> tuple[float, tuple[float, float, float]]:
    """/sim/wind -> (t [s sim], wind velocity [m/s, map])."""
    v = msg.vector
    return time_from_msg(msg.header.stamp), (float(v.x), float(v.y), float(v.z))
