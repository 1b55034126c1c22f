"""CDR bytes of the graph's per-step messages -> core types, as nodes/msgs/ does.

Every decoder returns what its counterpart in nodes/msgs/ returns for
``deserialize_message(data, type)`` (the same values, bit for bit, and the same checks,
raising MessageError where it raises it). Bytes that are not a complete message of the type
(truncated, wrong encapsulation) raise MessageError too, where rclpy would raise its
RMWError. A message whose frame the graph defines (wire/names.py ``FRAMES``) is checked
first: another header.frame_id (or child_frame_id) is a MessageError with the message of
names.frame_error, the same as the conversions'.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from functools import lru_cache

import numpy as np

from quadftc_ros.core.frames import (
    euler_from_quat,
    euler_rates_from_body_rates,
    rotation_matrix_from_quat,
)
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    SensorSample,
    Setpoint,
    Wrench,
)
from quadftc_ros.wire.cdr import HEADER_SIZE, STAMP, U32, decode_string, float64_struct
from quadftc_ros.wire.errors import MessageError
from quadftc_ros.wire.names import (
    ATTITUDE_SETPOINT_NAMES,
    CHILD_FRAMES,
    FRAMES,
    MOTOR_NAMES,
    RATE_SETPOINT_NAMES,
    SETPOINT_JOINTS,
    THRUST_DIRECTION_NAMES,
    frame_error,
)

__all__ = ['stamp_ns', 'frame_id', 'frame_checked', 'step_from_stamp_ns',
           'odometry_to_estimated_state',
           'imu_from_msg', 'point_from_msg', 'vector3_from_msg', 'rotor_speeds_from_msg',
           'sensor_sample_from_msgs', 'speeds_from_joint_state', 'rate_setpoint_from_msg',
           'attitude_setpoint_from_msg', 'trajectory_to_setpoint',
           'diagnostics_to_fault_estimate', 'diagnostics_to_key_values', 'wrench_from_msg']

NANOSECONDS_PER_SECOND = 1_000_000_000
_LITTLE_ENDIAN_CDR = b'\x00\x01'
_HEAD = struct.Struct('<iII')  # header stamp (sec, nanosec) and frame_id length, at byte 4
_F1 = float64_struct(1)
_F3 = float64_struct(3)
_F4 = float64_struct(4)
_F6 = float64_struct(6)
_F7 = float64_struct(7)
_F85 = float64_struct(85)
_F64 = np.dtype('<f8')
_unpack_u32 = U32.unpack_from
# Odometry after its strings: pose (position 3, orientation x y z w 4, covariance 36), twist
# (linear 3, angular 3, covariance 36), 85 float64 in a row [index into them].
_ODOM_POSE_COV, _ODOM_LINEAR, _ODOM_ANGULAR, _ODOM_TWIST_COV = 7, 43, 46, 49
# Imu after its header: orientation 4, covariance 9, angular_velocity 3, covariance 9,
# linear_acceleration 3, covariance 9 (37 float64) [byte offsets from the first].
_IMU_SIZE, _IMU_GYRO, _IMU_ACCEL = 37 * 8, 13 * 8, 25 * 8
_TRANSFORM_SIZE, _TWIST_SIZE = 7 * 8, 6 * 8
_OK_LEVEL = 0  # diagnostic_msgs/DiagnosticStatus.OK


# --- framing --------------------------------------------------------------------------------

def _truncated(data: bytes, offset: int, size: int) -> MessageError:
    return MessageError(f'message truncated: {size} bytes needed at offset {offset}, '
                        f'{len(data)} in all')


def _header(data: bytes) -> tuple[int, int, int]:
    """(sec, nanosec, offset after frame_id) of a message that starts with a std_msgs/Header."""
    if not data.startswith(_LITTLE_ENDIAN_CDR):
        raise MessageError(f'not a little-endian CDR message: {bytes(data[:4])!r}')
    if len(data) < 16:
        raise _truncated(data, HEADER_SIZE, 12)
    sec, nanosec, size = _HEAD.unpack_from(data, HEADER_SIZE)
    end = 16 + size
    if end > len(data):
        raise _truncated(data, 16, size)
    return sec, nanosec, end


@lru_cache(maxsize=64)
def _string_payload(text: str) -> bytes:
    """A string's CDR payload as every encoder writes it: UTF-8 and the terminating NUL."""
    return text.encode() + b'\x00'


def _check_frame(raw: bytes, kind: str, field: str = 'frame_id') -> None:
    """MessageError unless the string payload ``raw`` reads as the frame of ``kind``.

    The payload compared whole first (what the graph's encoders write); otherwise it is read
    as rclpy reads it (cut at the first NUL, replacement decoding), so that a frame the typed
    path accepts is accepted here too and a rejected one is named in the same words.
    """
    expected = (CHILD_FRAMES if field == 'child_frame_id' else FRAMES)[kind]
    if raw == _string_payload(expected):
        return
    received = decode_string(raw)
    if received != expected:
        raise frame_error(kind, received, field)


def _framed_header(data: bytes, kind: str) -> tuple[int, int, int]:
    """_header, then header.frame_id checked against the frame of ``kind``."""
    sec, nanosec, end = _header(data)
    _check_frame(data[16:end], kind)
    return sec, nanosec, end


# Alignment to 4 relative to byte 4 is alignment to 4 of the absolute offset: -offset & 3.

def _block(data: bytes, offset: int, size: int) -> int:
    """Offset of an 8-aligned block of ``size`` bytes at or after ``offset``, checked."""
    offset += (HEADER_SIZE - offset) % 8
    if offset + size > len(data):
        raise _truncated(data, offset, size)
    return offset


def _uint32(data: bytes, offset: int) -> tuple[int, int]:
    """(value, offset after it) of a uint32 at or after ``offset`` (4-aligned), checked."""
    offset += -offset & 3
    end = offset + 4
    if end > len(data):
        raise _truncated(data, offset, 4)
    return _unpack_u32(data, offset)[0], end


def _string(data: bytes, offset: int) -> tuple[bytes, int]:
    """(payload bytes, offset after it) of a string at or after ``offset``."""
    offset += -offset & 3
    start = offset + 4
    if start > len(data):
        raise _truncated(data, offset, 4)
    end = start + _unpack_u32(data, offset)[0]
    if end > len(data):
        raise _truncated(data, start, end - start)
    return data[start:end], end


def _doubles(data: bytes, offset: int) -> tuple[tuple[float, ...], int]:
    """(values, offset after them) of a float64[] at or after ``offset``."""
    count, offset = _uint32(data, offset)
    if not count:
        return (), offset
    offset = _block(data, offset, 8 * count)
    return float64_struct(count).unpack_from(data, offset), offset + 8 * count


class _NameBlock:
    """The canonical CDR encoding of a string[] of known names, matched piece by piece.

    Pieces are compared one string at a time, so whatever a sender left in the padding
    between strings does not matter; anything else falls back to the generic parse.
    """

    __slots__ = ('names', 'count', 'pieces', 'size', 'whole')

    def __init__(self, names: tuple[str, ...]) -> None:
        self.names = names
        self.count = U32.pack(len(names))
        pieces, offset = [], 4
        for name in names:
            offset += -offset % 4
            raw = name.encode()
            piece = U32.pack(len(raw) + 1) + raw + b'\x00'
            pieces.append((offset, piece))
            offset += len(piece)
        self.pieces = tuple(pieces)
        self.size = offset
        whole = bytearray(self.count)
        for relative, piece in self.pieces:
            whole += bytes(relative - len(whole)) + piece
        self.whole = bytes(whole)

    def match(self, data: bytes, offset: int) -> int:
        """Offset after the block when ``data`` holds it at (4-aligned) ``offset``, else -1."""
        if data.startswith(self.whole, offset):  # zero padding: one comparison
            return offset + self.size
        if not data.startswith(self.count, offset):
            return -1
        for relative, piece in self.pieces:
            if not data.startswith(piece, offset + relative):
                return -1
        return offset + self.size


@lru_cache(maxsize=32)
def _name_block(names: tuple[str, ...]) -> _NameBlock:
    return _NameBlock(names)


def _strings(data: bytes, offset: int, *expected: _NameBlock) -> tuple[tuple[str, ...], int]:
    """(strings, offset after them) of a string[]; ``expected`` blocks are tried first."""
    offset += -offset & 3
    for block in expected:
        end = block.match(data, offset)
        if end >= 0:
            return block.names, end
    count, offset = _uint32(data, offset)
    if offset + 4 * count > len(data):
        raise _truncated(data, offset, 4 * count)
    texts = []
    for _ in range(count):
        raw, offset = _string(data, offset)
        texts.append(decode_string(raw))
    return tuple(texts), offset


def _time(sec: int, nanosec: int) -> float:
    """The float msgs.time_from_msg makes of a stamp [s]."""
    return sec + nanosec * 1e-9


# --- stamps ---------------------------------------------------------------------------------

def stamp_ns(data: bytes) -> int:
    """Header stamp [ns] of any header-first message; also the clock of rosgraph_msgs/Clock.

    Raises:
        MessageError: not a little-endian CDR message of at least a stamp.

    """
    if not data.startswith(_LITTLE_ENDIAN_CDR) or len(data) < 12:
        raise MessageError(f'not a little-endian CDR message with a stamp: {data[:12]!r}')
    sec, nanosec = STAMP.unpack_from(data, HEADER_SIZE)
    return sec * NANOSECONDS_PER_SECOND + nanosec


def step_from_stamp_ns(total_ns: int, period: float) -> int:
    """Stamp [ns] -> lockstep step index, exactly as msgs.step_from_msg."""
    period_ns = int(round(period * NANOSECONDS_PER_SECOND))
    return (total_ns + period_ns // 2) // period_ns


def frame_id(data: bytes) -> str:
    """header.frame_id of a header-first message."""
    _, _, end = _header(data)
    return decode_string(data[16:end])


def frame_checked(kind: str) -> Callable[[bytes], bytes]:
    """A decoder that returns the bytes as they are once their header frame is that of ``kind``.

    For a node that keeps a message's bytes to decode them later (the EKF's sensors): a
    message in another frame is then dropped on arrival (MessageError, frame_error), not
    found at the step. ``kind`` is a key of wire/names.py FRAMES (KeyError otherwise).
    """
    FRAMES[kind]  # an unknown kind fails here, not at the first message

    def check(data: bytes) -> bytes:
        _framed_header(data, kind)
        return data

    check.__name__ = check.__qualname__ = f'frame_checked_{kind.replace(" ", "_")}'
    return check


# --- odometry -------------------------------------------------------------------------------

def odometry_to_estimated_state(data: bytes) -> EstimatedState:
    """/ekf/odom (nav_msgs/Odometry) -> EstimatedState (valid = False when any field is NaN).

    Raises:
        MessageError: frame_id not map or child_frame_id not base_link (FRAMES), a zero
            or non-finite orientation quaternion.

    """
    sec, nanosec, offset = _framed_header(data, 'odometry')
    child, offset = _string(data, offset)
    _check_frame(child, 'odometry', 'child_frame_id')
    offset = _block(data, offset, 85 * 8)
    f = _F85.unpack_from(data, offset)
    quaternion = np.array((f[6], f[3], f[4], f[5]))
    # = float(np.linalg.norm(quaternion)), which numpy computes as sqrt(q.dot(q)).
    norm = math.sqrt(quaternion.dot(quaternion))
    if not math.isfinite(norm) or norm < 1e-9:
        raise MessageError(f'invalid orientation quaternion {quaternion}')
    quaternion = quaternion / norm
    unit = quaternion.tolist()  # the same numbers, as floats (cheaper for frames.*)
    velocity = rotation_matrix_from_quat(unit) @ np.array(f[_ODOM_LINEAR:_ODOM_LINEAR + 3])
    roll, pitch, yaw = euler_from_quat(unit)
    rates = f[_ODOM_ANGULAR:_ODOM_ANGULAR + 3]
    # The unit quaternion is finite once its norm is.
    valid = all(map(math.isfinite, f[0:3] + rates + tuple(velocity.tolist())))
    return EstimatedState(
        t=_time(sec, nanosec), position=np.array(f[0:3]), velocity=velocity,
        euler=np.array((roll, pitch, yaw)),
        euler_rates=euler_rates_from_body_rates(roll, pitch, rates),
        body_rates=np.array(rates),
        pose_covariance=np.frombuffer(data, _F64, 36, offset + 8 * _ODOM_POSE_COV
                                      ).reshape(6, 6).copy(),
        twist_covariance=np.frombuffer(data, _F64, 36, offset + 8 * _ODOM_TWIST_COV
                                       ).reshape(6, 6).copy(),
        valid=valid)


# --- sensors --------------------------------------------------------------------------------

def imu_from_msg(data: bytes) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """/sim/imu (sensor_msgs/Imu) -> (t [s], gyro [rad/s, FLU], accel [m/s^2, FLU], attitude).

    The attitude is the orientation field as [w, x, y, z] (body -> map); NaNs are kept.
    MessageError for a frame_id other than base_link (FRAMES['imu']).
    """
    sec, nanosec, offset = _framed_header(data, 'imu')
    offset = _block(data, offset, _IMU_SIZE)
    x, y, z, w = _F4.unpack_from(data, offset)
    gyro = np.array(_F3.unpack_from(data, offset + _IMU_GYRO))
    accel = np.array(_F3.unpack_from(data, offset + _IMU_ACCEL))
    return _time(sec, nanosec), gyro, accel, np.array((w, x, y, z))


def _stamped_vector(data: bytes, kind: str) -> tuple[float, np.ndarray]:
    sec, nanosec, offset = _framed_header(data, kind)
    offset = _block(data, offset, 24)
    return _time(sec, nanosec), np.array(_F3.unpack_from(data, offset))


def point_from_msg(data: bytes) -> tuple[float, np.ndarray]:
    """/sim/position (geometry_msgs/PointStamped) -> (t [s], position [m, map]).

    MessageError for a frame_id other than map (FRAMES['position']).
    """
    return _stamped_vector(data, 'position')


def vector3_from_msg(data: bytes) -> tuple[float, np.ndarray]:
    """/sim/velocity (geometry_msgs/Vector3Stamped) -> (t [s], velocity [m/s, map]).

    MessageError for a frame_id other than map (FRAMES['velocity']).
    """
    return _stamped_vector(data, 'velocity')


_MOTOR_BLOCK = _name_block(MOTOR_NAMES)


def _joint_state(data: bytes, *expected: _NameBlock, kind: str | None = None):
    """(sec, nanosec, names, position, velocity) of a sensor_msgs/JointState.

    ``kind`` given: its header frame is checked first (FRAMES; motor speeds have none).
    """
    sec, nanosec, offset = _header(data) if kind is None else _framed_header(data, kind)
    names, offset = _strings(data, offset, *expected)
    position, offset = _doubles(data, offset)
    velocity, offset = _doubles(data, offset)
    _doubles(data, offset)  # effort: unused, but it must be there
    return sec, nanosec, names, position, velocity


def _named_values(names: tuple[str, ...], values: tuple[float, ...], field_name: str,
                  wanted) -> dict[str, float]:
    if len(values) != len(names):
        raise MessageError(f'{field_name} has {len(values)} entries for {len(names)} names')
    table = dict(zip(names, values, strict=True))
    missing = [name for name in wanted if name not in table]
    if missing:
        raise MessageError(f'missing joint names {missing} (got {list(names)})')
    return table


def _ordered_speeds(names: tuple[str, ...], velocity: tuple[float, ...],
                    wanted) -> np.ndarray:
    table = _named_values(names, velocity, 'velocity', wanted)
    speeds = np.array([table[name] for name in wanted], dtype=float)
    if not np.isfinite(speeds).all():
        raise MessageError(f'non-finite motor speed in {speeds}')
    return speeds


def speeds_from_joint_state(data: bytes, names=MOTOR_NAMES) -> tuple[float, np.ndarray]:
    """JointState -> (t [s], speeds [rad/s] ordered as ``names``).

    Raises:
        MessageError: velocity and name counts differ, a name is missing, a NaN/inf speed.

    """
    names = tuple(names)
    sec, nanosec, found, _, velocity = _joint_state(data, _name_block(names))
    return _time(sec, nanosec), _ordered_speeds(found, velocity, names)


def rotor_speeds_from_msg(data: bytes) -> np.ndarray:
    """/sim/motor_speeds -> rotor speeds [rad/s] as sensor_sample_from_msgs takes them.

    All finite: checked and ordered motor_1..4 (MessageError as speeds_from_joint_state).
    Any NaN/inf: the velocity field as it is, for the EKF to reject.
    """
    _, _, names, _, velocity = _joint_state(data, _MOTOR_BLOCK)
    if all(map(math.isfinite, velocity)):
        return _ordered_speeds(names, velocity, MOTOR_NAMES)
    return np.array(velocity, dtype=float)


def sensor_sample_from_msgs(imu: bytes, position: bytes, velocity: bytes,
                            motor_speeds: bytes) -> SensorSample:
    """The sim's four sensor messages of one step -> SensorSample (t from the IMU stamp).

    NaNs are kept for the EKF to reject; a wrong motor name set raises MessageError, and so
    does a frame other than FRAMES' for the imu, then the position, then the velocity.
    """
    speeds = rotor_speeds_from_msg(motor_speeds)
    t, gyro, accel, attitude = imu_from_msg(imu)
    return SensorSample(t=t, gyro=gyro, accel=accel, attitude=attitude,
                        position=_stamped_vector(position, 'position')[1],
                        velocity=_stamped_vector(velocity, 'velocity')[1], rotor_speeds=speeds)


# --- checks ---------------------------------------------------------------------------------

def _require_finite(what: str, *values) -> None:
    """MessageError unless every number in ``values`` (scalars or arrays) is finite.

    The conversions' check and message; callers run it only once a cheap test on the same
    numbers found a NaN/inf, so that the error names the same value.
    """
    for value in values:
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise MessageError(f'non-finite {what}: {value}')


def _all_finite(values) -> bool:
    return all(map(math.isfinite, values))


# --- wrench ---------------------------------------------------------------------------------

def wrench_from_msg(data: bytes) -> Wrench:
    """WrenchStamped -> Wrench (thrust = force.z [N], torque [N m]).

    Raises:
        MessageError: frame_id not base_link (FRAMES['wrench']), a NaN/inf.

    """
    sec, nanosec, offset = _framed_header(data, 'wrench')
    offset = _block(data, offset, 48)
    f = _F6.unpack_from(data, offset)
    torque = np.array(f[3:6])
    if not _all_finite(f[2:6]):
        _require_finite('wrench', f[2], torque)
    return Wrench(t=_time(sec, nanosec), thrust=f[2], torque=torque)


# --- setpoints ------------------------------------------------------------------------------

_RATE_BLOCKS = (_name_block(RATE_SETPOINT_NAMES),
                _name_block(RATE_SETPOINT_NAMES + THRUST_DIRECTION_NAMES))
_ATTITUDE_BLOCKS = (_name_block(ATTITUDE_SETPOINT_NAMES),
                    _name_block(ATTITUDE_SETPOINT_NAMES + THRUST_DIRECTION_NAMES))


def _thrust_direction(table: dict[str, float]) -> np.ndarray | None:
    """The optional thrust_dir_x/y/z entries as a unit vector [map], or None."""
    if not all(name in table for name in THRUST_DIRECTION_NAMES):
        return None
    components = [table[name] for name in THRUST_DIRECTION_NAMES]
    direction = np.array(components, dtype=float)
    # = float(np.linalg.norm(direction)), computed as numpy does (sqrt of the dot product).
    norm = math.sqrt(direction.dot(direction))
    if not _all_finite(components) or norm < 1e-9:
        raise MessageError(f'thrust direction must be a finite non-zero vector, got {direction}')
    return direction / norm


def _flags(table: dict[str, float]) -> tuple[bool, bool]:
    """(motors_armed, yaw_enabled) of a setpoint table (absent: true)."""
    return (bool(table.get('motors_armed', 1.0) > 0.5),
            bool(table.get('yaw_enabled', 1.0) > 0.5))


def rate_setpoint_from_msg(data: bytes) -> tuple[RateSetpoint, bool]:
    """JointState -> (RateSetpoint, motors_armed).

    Raises:
        MessageError: frame_id not base_link (FRAMES['rate setpoint']), a NaN/inf, a bad
            name set.

    """
    sec, nanosec, names, position, _ = _joint_state(data, *_RATE_BLOCKS, kind='rate setpoint')
    table = _named_values(names, position, 'position', RATE_SETPOINT_NAMES[:4])
    values = [table[name] for name in RATE_SETPOINT_NAMES[:4]]
    if not _all_finite(values):
        _require_finite('rate setpoint', values)
    armed, yaw_enabled = _flags(table)
    sp = RateSetpoint(t=_time(sec, nanosec), body_rates=np.array(values[:3]),
                      thrust=values[3], yaw_enabled=yaw_enabled,
                      thrust_direction=_thrust_direction(table))
    return sp, armed


def attitude_setpoint_from_msg(data: bytes) -> tuple[AttitudeSetpoint, bool]:
    """JointState -> (AttitudeSetpoint, motors_armed).

    Raises:
        MessageError: frame_id not map (FRAMES['attitude setpoint']), a NaN/inf, bad names.

    """
    sec, nanosec, names, position, velocity = _joint_state(data, *_ATTITUDE_BLOCKS,
                                                           kind='attitude setpoint')
    table = _named_values(names, position, 'position', ATTITUDE_SETPOINT_NAMES[:4])
    values = [table[name] for name in ATTITUDE_SETPOINT_NAMES[:4]]
    rates = (0.0, 0.0, 0.0)
    if len(velocity) == len(names):
        by_name = dict(zip(names, velocity, strict=True))
        rates = (by_name.get('roll', 0.0), by_name.get('pitch', 0.0), by_name.get('yaw', 0.0))
    feed_forward = np.array(rates)
    if not _all_finite(values) or not _all_finite(rates):
        _require_finite('attitude setpoint', values, feed_forward)
    armed, yaw_enabled = _flags(table)
    sp = AttitudeSetpoint(t=_time(sec, nanosec), euler=np.array(values[:3]),
                          thrust=values[3], euler_rates_ff=feed_forward,
                          yaw_enabled=yaw_enabled, thrust_direction=_thrust_direction(table))
    return sp, armed


_SETPOINT_BLOCK = _name_block(SETPOINT_JOINTS)
_NO_TWIST = (0.0,) * 6


def _array_of(data: bytes, offset: int, element_size: int) -> tuple[int, int, int]:
    """(count, first element's offset, offset after) of a float64-only struct sequence."""
    offset += -offset & 3
    if offset + 4 > len(data):
        raise _truncated(data, offset, 4)
    count = _unpack_u32(data, offset)[0]
    offset += 4
    if not count:
        return 0, offset, offset
    offset = _block(data, offset, count * element_size)
    return count, offset, offset + count * element_size


def trajectory_to_setpoint(data: bytes) -> Setpoint:
    """MultiDOFJointTrajectory (first point) -> Setpoint.

    Raises:
        MessageError: frame_id not map (FRAMES['setpoint']), no point, base_link not the
            first joint, no transform, a NaN/inf in the position, velocity, acceleration or
            heading.

    """
    sec, nanosec, offset = _framed_header(data, 'setpoint')
    joint_names, offset = _strings(data, offset, _SETPOINT_BLOCK)
    points, offset = _uint32(data, offset)
    first = None
    for _ in range(points):  # walked to the end: the message must be complete
        transforms, transform0, offset = _array_of(data, offset, _TRANSFORM_SIZE)
        velocities, twist0, offset = _array_of(data, offset, _TWIST_SIZE)
        accelerations, accel0, offset = _array_of(data, offset, _TWIST_SIZE)
        offset += (-offset & 3) + 8  # time_from_start
        if offset > len(data):
            raise _truncated(data, offset - 8, 8)
        if first is None:
            first = (transforms, transform0, velocities, twist0, accelerations, accel0)
    if not points or not joint_names or joint_names[0] != 'base_link':
        raise MessageError('setpoint needs at least one point and joint base_link first')
    transforms, transform0, velocities, twist0, accelerations, accel0 = first
    if not transforms:
        raise MessageError('setpoint point has no transform')
    tx, ty, tz, qx, qy, qz, qw = _F7.unpack_from(data, transform0)
    flags = {name: _F1.unpack_from(data, transform0 + i * _TRANSFORM_SIZE)[0] > 0.5
             for i, name in enumerate(joint_names) if i < transforms}
    twist = _F6.unpack_from(data, twist0) if velocities else _NO_TWIST
    accel = _F3.unpack_from(data, accel0) if accelerations else _NO_TWIST[:3]
    _, _, yaw = euler_from_quat((qw, qx, qy, qz))
    position = (tx, ty, tz)
    yaw_rate = twist[5]
    if not _all_finite(position):
        _require_finite('setpoint position', np.array(position))
    if not _all_finite(twist[:3] + accel + (yaw, yaw_rate)):
        _require_finite('setpoint velocity, acceleration or heading', np.array(twist[:3]),
                        np.array(accel), yaw, yaw_rate)
    return Setpoint(t=_time(sec, nanosec), position=np.array(position),
                    velocity=np.array(twist[:3]), acceleration=np.array(accel), yaw=yaw,
                    yaw_rate=yaw_rate, motors_armed=flags.get('flags/motors_armed', True),
                    yaw_enabled=flags.get('flags/yaw_enabled', True))


# --- fault status ---------------------------------------------------------------------------

# Payloads (with their NUL) of the strings a DiagnosticArray from the fdi node repeats.
_KNOWN_TEXT = {f'{text}\x00'.encode(): text
               for text in (*MOTOR_NAMES, 'effectiveness', 'estimated_loss', 'detected_at')}
_USED_KEYS = ('effectiveness', 'detected_at')


def _text(raw: bytes) -> str:
    text = _KNOWN_TEXT.get(raw)
    return decode_string(raw) if text is None else text


def finite_float(text: str | None, key: str, status_name: str) -> float:
    """A KeyValue's text as a finite float, or MessageError naming the status and key.

    Shared by this decoder and the typed one (nodes/msgs/fault.py), so both reject alike.
    """
    try:
        value = float(text)
    except (TypeError, ValueError) as error:
        raise MessageError(f'bad {key} for {status_name}: {text!r}') from error
    if not math.isfinite(value):
        raise MessageError(f'non-finite {key} for {status_name}')
    return value


def _finite_value(values: dict[str, bytes], key: str, status_name: str,
                  default: str | None = None) -> float:
    """A KeyValue's value (raw payload) as a finite float, or MessageError naming the key."""
    raw = values.get(key)
    return finite_float(default if raw is None else decode_string(raw), key, status_name)


def _statuses(data: bytes, offset: int, count: int,
              keys: tuple[str, ...] | None = _USED_KEYS) -> list[tuple[int, str, dict]]:
    """(level, name, {key: raw value}) of each DiagnosticStatus, later keys winning.

    Only ``keys`` are kept (all of them when None).

    The strings are walked inline (this is most of the message): a length running past
    the end makes the next read fail (struct.error, IndexError) or the end check below.
    """
    size, unpack, statuses = len(data), _unpack_u32, []
    for _ in range(count):
        level = data[offset]
        offset += 1
        offset += -offset & 3
        start = offset + 4
        offset = start + unpack(data, offset)[0]
        name = data[start:offset]
        for _string_field in ('message', 'hardware_id'):
            offset += -offset & 3
            offset += 4 + unpack(data, offset)[0]
        offset += -offset & 3
        pairs = unpack(data, offset)[0]
        offset += 4
        values = {}
        for _ in range(pairs):
            offset += -offset & 3
            start = offset + 4
            offset = start + unpack(data, offset)[0]
            key = _text(data[start:offset])
            offset += -offset & 3
            start = offset + 4
            offset = start + unpack(data, offset)[0]
            if keys is None or key in keys:
                values[key] = data[start:offset]
        if offset > size:
            raise _truncated(data, start, offset - start)
        statuses.append((level, _text(name), values))
    return statuses


def diagnostics_to_fault_estimate(data: bytes) -> FaultEstimate:
    """/fdi/status (DiagnosticArray) -> FaultEstimate; statuses matched by name.

    Raises:
        MessageError: not exactly one status per motor, a bad or non-finite value.

    """
    sec, nanosec, offset = _header(data)
    count, offset = _uint32(data, offset)
    if offset + 17 * count > len(data):  # a status is at least 1 + 4 x 4 bytes
        raise _truncated(data, offset, 17 * count)
    try:
        statuses = _statuses(data, offset, count)
    except (struct.error, IndexError) as error:
        raise MessageError(f'message truncated ({len(data)} bytes): {error}') from None
    effectiveness, detected, detected_at = [1.0] * 4, [False] * 4, [math.nan] * 4
    found = 0
    for level, name, values in statuses:
        if name not in MOTOR_NAMES:
            continue
        index = MOTOR_NAMES.index(name)
        value = _finite_value(values, 'effectiveness', name, default='1.0')
        effectiveness[index] = min(1.0, max(0.0, value))
        detected[index] = level != _OK_LEVEL
        if 'detected_at' in values:
            detected_at[index] = _finite_value(values, 'detected_at', name)
        found += 1
    if found != len(MOTOR_NAMES):
        raise MessageError(f'/fdi/status carries {found} of {len(MOTOR_NAMES)} motors')
    return FaultEstimate(t=_time(sec, nanosec), effectiveness=np.array(effectiveness),
                         detected=np.array(detected, dtype=bool),
                         detected_at=np.array(detected_at))


def diagnostics_to_key_values(data: bytes, name: str) -> dict[str, str]:
    """The KeyValues of the status called ``name`` (empty dict when absent).

    Raises:
        MessageError: a malformed or truncated message.

    """
    _, _, offset = _header(data)
    count, offset = _uint32(data, offset)
    if offset + 17 * count > len(data):  # a status is at least 1 + 4 x 4 bytes
        raise _truncated(data, offset, 17 * count)
    try:
        statuses = _statuses(data, offset, count, keys=None)
    except (struct.error, IndexError) as error:
        raise MessageError(f'malformed DiagnosticArray: {error}') from error
    for _, status_name, values in statuses:
        if status_name == name:
            return {key: decode_string(raw) for key, raw in values.items()}
    return {}
