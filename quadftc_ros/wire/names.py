"""The names the graph's messages carry: joint names of the setpoints and the frame ids.

One place for both the typed conversions (nodes/msgs/) and the codec (wire/), so
that the two encoder and decoder sets cannot disagree on them.

Frames (REP-103, docs/architecture.md "Topics and services"): the world is ENU ``map``, the
body FLU ``base_link``. ``FRAMES`` maps a message kind to the frame_id its header carries
and ``CHILD_FRAMES`` to its child_frame_id (nav_msgs/Odometry only). Encoders write them
and decoders reject any other with ``MessageError``: a message in another frame is a
malformed message (issue 17: a setpoint with frame_id ``spoof`` used to be flown). Both
read the mappings at every call (the sim's encoders at construction), so a tf prefix for a
namespaced vehicle (``uav1/map``, ``uav1/base_link``) is a change of these values in one
place, made in place so that every importer sees it: ``FRAMES.update(frames[0])`` and
``CHILD_FRAMES.update(frames[1])`` with ``frames = frames_with_prefix('uav1')``. Messages
without a defined frame (motor speeds and commands, diagnostics) are not listed and not
checked; the camera's ``camera`` and the markers' ``map`` are not decoded by the graph.
"""

from __future__ import annotations

from quadftc_ros.core.rotors import MOTOR_NAMES
from quadftc_ros.wire.errors import MessageError

__all__ = ['MOTOR_NAMES', 'RATE_SETPOINT_NAMES', 'THRUST_DIRECTION_NAMES',
           'ATTITUDE_SETPOINT_NAMES', 'SETPOINT_JOINTS', 'WORLD_FRAME', 'BODY_FRAME',
           'FRAMES', 'CHILD_FRAMES', 'frames_with_prefix', 'frame_error', 'require_frame']

RATE_SETPOINT_NAMES = ('roll_rate', 'pitch_rate', 'yaw_rate', 'thrust', 'motors_armed',
                       'yaw_enabled')
THRUST_DIRECTION_NAMES = ('thrust_dir_x', 'thrust_dir_y', 'thrust_dir_z')
ATTITUDE_SETPOINT_NAMES = ('roll', 'pitch', 'yaw', 'thrust', 'motors_armed', 'yaw_enabled')
SETPOINT_JOINTS = ('base_link', 'flags/motors_armed', 'flags/yaw_enabled')

WORLD_FRAME = 'map'  # REP-103 world frame: x east, y north, z up
BODY_FRAME = 'base_link'  # REP-103 body frame: x forward, y left, z up

# Message kind (also the name an error gives the message) -> header.frame_id.
FRAMES: dict[str, str] = {
    'odometry': WORLD_FRAME,  # /ekf/odom, /sim/ground_truth: the pose's frame
    'imu': BODY_FRAME,  # /sim/imu
    'position': WORLD_FRAME,  # /sim/position (PointStamped)
    'velocity': WORLD_FRAME,  # /sim/velocity (Vector3Stamped)
    'rate setpoint': BODY_FRAME,  # /control/rate_setpoint: body rates [FLU]
    'attitude setpoint': WORLD_FRAME,  # /control/attitude_setpoint: Euler angles to map
    'setpoint': WORLD_FRAME,  # /aela/setpoint (MultiDOFJointTrajectory)
    'wrench': BODY_FRAME,  # /control/wrench
}
# Message kind -> child_frame_id.
CHILD_FRAMES: dict[str, str] = {
    'odometry': BODY_FRAME,  # the twist's frame (nav_msgs convention)
}


def frames_with_prefix(prefix: str) -> tuple[dict[str, str], dict[str, str]]:
    """(FRAMES, CHILD_FRAMES) with a tf prefix: ``'uav1'`` -> ``'uav1/map'``, ... ('' = same).

    Not applied anywhere yet: the graph runs one vehicle with unprefixed frames.
    """
    def prefixed(frame: str) -> str:
        return f'{prefix.strip("/")}/{frame}' if prefix.strip('/') else frame

    return ({kind: prefixed(frame) for kind, frame in FRAMES.items()},
            {kind: prefixed(frame) for kind, frame in CHILD_FRAMES.items()})


def frame_error(kind: str, received: str, field: str = 'frame_id') -> MessageError:
    """The error for a ``kind`` message whose ``field`` holds ``received`` (both decoders)."""
    table = CHILD_FRAMES if field == 'child_frame_id' else FRAMES
    return MessageError(f'{kind} message in the wrong frame: {field} {received!r}, '
                        f'expected {table[kind]!r}')


def require_frame(kind: str, received: str, field: str = 'frame_id') -> None:
    """MessageError (frame_error) unless ``received`` is the frame defined for ``kind``."""
    table = CHILD_FRAMES if field == 'child_frame_id' else FRAMES
    if received != table[kind]:
        raise frame_error(kind, received, field)
