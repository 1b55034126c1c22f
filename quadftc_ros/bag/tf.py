"""/tf and /tf_static for bags: tf2_msgs/msg/TFMessage written as CDR bytes, without ROS.

What Foxglove's 3D panel and RViz need to place the vehicle and its camera (issue 20.7).
The recorder derives them from messages it records anyway, byte to byte, with no message
objects: each written ``nav_msgs/Odometry`` of a source topic becomes one TFMessage on
``/tf`` holding one transform, ``header.frame_id`` (``map``) -> the source's child frame,
with the message's stamp, position and orientation copied bit for bit:

- ``/sim/ground_truth`` -> ``map -> base_link`` (the true pose);
- ``/ekf/odom`` -> ``map -> base_link_estimate`` (the estimate, its own frame so that both
  poses can be shown side by side).

``/tf_static`` holds ``base_link -> camera`` once, with the first transform's stamp: the
camera's fixed mount (core/camera.BODY_FROM_CAMERA, at the body origin; the sim has no
parameter for it), published latched as tf2's static broadcaster does (QoS below).

No tf2_msgs wheel exists for this environment, so the type cannot go over DDS here; a bag
can still carry it, with the full ``ros2msg`` definition (bag/msgdefs.py, BUNDLED_DEFINITIONS)
that rosbags, mcap_ros2 and Foxglove decode. CDR layout (XCDR1, little endian, alignment
counted from the end of the 4-byte encapsulation header): uint32 count, then per transform
int32 sec, uint32 nanosec, string frame_id, string child_frame_id (uint32 length with the
NUL, bytes), pad to 8, 3 x float64 translation, 4 x float64 rotation (x, y, z, w).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from quadftc_ros.bag.writer import qos_profile

__all__ = ['TF_TOPIC', 'TF_STATIC_TOPIC', 'TF_TYPE', 'TF_QOS', 'TF_STATIC_QOS',
           'TRANSFORM_SOURCES', 'CAMERA_FRAME', 'Transform', 'encode_tf', 'decode_tf',
           'odometry_transform', 'camera_transform', 'quaternion_from_matrix']

TF_TOPIC = '/tf'
TF_STATIC_TOPIC = '/tf_static'
TF_TYPE = 'tf2_msgs/msg/TFMessage'
#: What tf2_ros's TransformBroadcaster offers (DynamicBroadcasterQoS): reliable, volatile,
#: keep last 100.
TF_QOS = qos_profile(depth=100)
#: What tf2_ros's StaticTransformBroadcaster offers (StaticBroadcasterQoS): reliable,
#: transient local, keep last 1: ``ros2 bag play`` then latches it for late subscribers.
TF_STATIC_QOS = qos_profile(depth=1, durability='transient_local')
#: Odometry topic -> the child frame of its transform (the parent is its header.frame_id).
TRANSFORM_SOURCES: dict[str, str] = {'/sim/ground_truth': 'base_link',
                                     '/ekf/odom': 'base_link_estimate'}
CAMERA_FRAME = 'camera'
#: The body frame the camera is mounted on.
BODY_FRAME = 'base_link'

_HEADER = b'\x00\x01\x00\x00'  # CDR_LE encapsulation
_U32 = struct.Struct('<I')
_STAMP = struct.Struct('<iI')
_POSE = struct.Struct('<7d')  # x, y, z, qx, qy, qz, qw


@dataclass(frozen=True)
class Transform:
    """One geometry_msgs/TransformStamped.

    Attributes:
        stamp_ns: header.stamp [ns, sim time].
        parent: header.frame_id. child: child_frame_id.
        translation: child origin in the parent frame [m] (x, y, z).
        rotation: child -> parent rotation, unit quaternion in ROS order (x, y, z, w).

    """

    stamp_ns: int
    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def _pad(size: int, alignment: int) -> int:
    """Bytes of padding before an item of ``alignment`` at payload offset ``size``."""
    return -size % alignment


def _string(text: str) -> bytes:
    raw = text.encode('utf-8') + b'\x00'
    return _U32.pack(len(raw)) + raw


def encode_tf(transforms: Sequence[Transform]) -> bytes:
    """A tf2_msgs/msg/TFMessage as CDR (little endian, zero padding: deterministic bytes)."""
    body = bytearray(_U32.pack(len(transforms)))
    for item in transforms:
        sec, nanosec = divmod(int(item.stamp_ns), 1_000_000_000)
        body += b'\x00' * _pad(len(body), 4)
        body += _STAMP.pack(sec, nanosec)
        body += _string(item.parent)
        body += b'\x00' * _pad(len(body), 4)
        body += _string(item.child)
        body += b'\x00' * _pad(len(body), 8)
        body += _POSE.pack(*item.translation, *item.rotation)
    return _HEADER + bytes(body)


def _read_string(data: bytes, offset: int, little: bool) -> tuple[str, int]:
    """(text, offset after it) of a CDR string at payload ``offset`` (after alignment)."""
    offset += _pad(offset, 4)
    (length,) = struct.unpack_from('<I' if little else '>I', data, 4 + offset)
    start = 4 + offset + 4
    if length < 1 or start + length > len(data) or data[start + length - 1] != 0:
        raise ValueError('malformed CDR string')
    return data[start:start + length - 1].decode('utf-8'), offset + 4 + length


def decode_tf(data: bytes) -> list[Transform]:
    """The transforms of a CDR tf2_msgs/msg/TFMessage (either byte order).

    Raises:
        ValueError: truncated or malformed bytes.

    """
    try:
        little = data[1] & 1 == 1
        end = '<' if little else '>'
        (count,) = struct.unpack_from(f'{end}I', data, 4)
        offset, out = 4, []
        for _ in range(count):
            offset += _pad(offset, 4)
            sec, nanosec = struct.unpack_from(f'{end}iI', data, 4 + offset)
            parent, offset = _read_string(data, offset + 8, little)
            child, offset = _read_string(data, offset, little)
            offset += _pad(offset, 8)
            values = struct.unpack_from(f'{end}7d', data, 4 + offset)
            offset += 56
            out.append(Transform(sec * 1_000_000_000 + nanosec, parent, child,
                                 values[:3], values[3:]))
        return out
    except (IndexError, struct.error, UnicodeDecodeError) as error:
        raise ValueError(f'malformed TFMessage: {error}') from error


def odometry_transform(data: bytes, child: str) -> Transform | None:
    """The ``header.frame_id -> child`` transform of a CDR nav_msgs/msg/Odometry, or None.

    Reads the stamp, the frame id and pose.pose (position, orientation) straight from the
    bytes, in the message's byte order. None for bytes that are truncated or malformed, or
    a pose that is not finite or whose quaternion is not unit (an estimate the EKF flagged
    invalid must not reach a visualiser as a transform).
    """
    try:
        little = data[1] & 1 == 1
        end = '<' if little else '>'
        sec, nanosec = struct.unpack_from(f'{end}iI', data, 4)
        parent, offset = _read_string(data, 8, little)
        _, offset = _read_string(data, offset, little)  # the message's own child frame
        offset += _pad(offset, 8)
        values = struct.unpack_from(f'{end}7d', data, 4 + offset)
    except (IndexError, struct.error, UnicodeDecodeError, ValueError):
        return None
    if nanosec >= 1_000_000_000 or not all(math.isfinite(v) for v in values):
        return None
    if abs(math.fsum(v * v for v in values[3:]) - 1.0) > 1e-6 or not parent:
        return None
    return Transform(sec * 1_000_000_000 + nanosec, parent, child, values[:3], values[3:])


def quaternion_from_matrix(matrix: Sequence[Sequence[float]]) -> tuple[float, float, float,
                                                                        float]:
    """A proper rotation matrix -> unit quaternion (x, y, z, w), w >= 0 (Shepperd's method).

    The largest of the four squared components is taken from the diagonal, so the division
    is always by the largest magnitude (well conditioned for every rotation, including the
    half turns that a camera mount often is).
    """
    (m00, m01, m02), (m10, m11, m12), (m20, m21, m22) = ((float(v) for v in row)
                                                         for row in matrix)
    trace = m00 + m11 + m22
    candidates = (trace, m00, m11, m22)
    best = max(range(4), key=lambda i: candidates[i])
    if best == 0:
        s = 2.0 * math.sqrt(1.0 + trace)
        q = ((m21 - m12) / s, (m02 - m20) / s, (m10 - m01) / s, 0.25 * s)
    elif best == 1:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif best == 2:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    sign = -1.0 if q[3] < 0.0 else 1.0
    return tuple(sign * v + 0.0 for v in q)  # type: ignore[return-value]


def camera_transform(stamp_ns: int) -> Transform:
    """``base_link -> camera``: the camera's fixed mount (core/camera.py), at ``stamp_ns``."""
    from quadftc_ros.core.camera import BODY_FROM_CAMERA

    return Transform(int(stamp_ns), BODY_FRAME, CAMERA_FRAME, (0.0, 0.0, 0.0),
                     quaternion_from_matrix(BODY_FROM_CAMERA))
