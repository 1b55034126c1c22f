"""Core types -> CDR bytes of the graph's per-step messages, as nodes/msgs/ builds them.

Every encoder returns the bytes a typed publisher puts on the wire for the message its
counterpart in nodes/msgs/ builds: the same values bit for bit, zero padding, exact
length (rclpy's serialize_message differs only in its padding bytes, which it leaves
uninitialised, and in trailing slack: it sizes its buffer by Fast-CDR's upper estimate).
Frames come from wire/names.py FRAMES / CHILD_FRAMES, read at each call (a frame_id
argument, where there is one, overrides them), as the decoders check them.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from quadftc_ros.core.frames import map_to_body, quat_from_euler, rotation_matrix_from_quat
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    SensorSample,
    Setpoint,
    Wrench,
)
from quadftc_ros.wire.cdr import (
    ENCAPSULATION,
    STAMP,
    U32,
    CdrWriter,
    FixedLayout,
    encode_string,
    float64_struct,
)
from quadftc_ros.wire.names import (
    ATTITUDE_SETPOINT_NAMES,
    CHILD_FRAMES,
    FRAMES,
    MOTOR_NAMES,
    RATE_SETPOINT_NAMES,
    SETPOINT_JOINTS,
    THRUST_DIRECTION_NAMES,
)

__all__ = ['estimated_state_to_odometry', 'joint_state_from_speeds', 'wrench_to_msg',
           'rate_setpoint_to_msg', 'attitude_setpoint_to_msg', 'setpoint_to_trajectory',
           'fault_estimate_to_diagnostics', 'key_values_to_diagnostics', 'SimOutputEncoder']

NANOSECONDS_PER_SECOND = 1_000_000_000
_F3 = float64_struct(3)
_F4 = float64_struct(4)
_F6 = float64_struct(6)
_F7 = float64_struct(7)
_F64 = np.dtype('<f8')
_ZERO_COVARIANCE = bytes(36 * 8)
_LEVEL_OK, _LEVEL_WARN, _LEVEL_ERROR = 0, 1, 2  # diagnostic_msgs/DiagnosticStatus levels


def _stamp(t: float) -> tuple[int, int]:
    """Sim time [s] -> (sec, nanosec), rounded to the nearest nanosecond like stamp_from_time."""
    total_ns = int(round(t * NANOSECONDS_PER_SECOND))
    return total_ns // NANOSECONDS_PER_SECOND, total_ns % NANOSECONDS_PER_SECOND


def _head(t: float) -> bytes:
    """Encapsulation header and stamp: the first 12 bytes of a header-first message."""
    return ENCAPSULATION + STAMP.pack(*_stamp(t))


@lru_cache(maxsize=64)
def _strings_then_doubles(*texts: str) -> bytes:
    """The bytes after the stamp: ``texts`` as strings, padding up to an 8-aligned float64."""
    writer = CdrWriter()
    writer.stamp(0, 0)
    for text in texts:
        writer.string(text)
    writer.align(8)
    return bytes(writer.buffer[12:])


def _covariance_bytes(matrix) -> bytes:
    """A 6x6 covariance as 36 float64, row-major (a wrong size raises like conversions)."""
    return np.asarray(matrix, dtype=float).reshape(6, 6).astype(_F64, copy=False).tobytes()


# --- odometry -------------------------------------------------------------------------------

def _odometry(t: float, position, velocity_map, quaternion, body_rates, pose_covariance=None,
              twist_covariance=None, frame_id: str | None = None,
              child_frame_id: str | None = None) -> bytes:
    """msgs.state_to_msg as bytes (twist rotated into the body frame).

    The frames default to FRAMES['odometry'] (map) and CHILD_FRAMES['odometry'] (base_link).
    """
    frame_id = FRAMES['odometry'] if frame_id is None else frame_id
    child_frame_id = CHILD_FRAMES['odometry'] if child_frame_id is None else child_frame_id
    qw, qx, qy, qz = (float(c) for c in quaternion)
    velocity_body = (rotation_matrix_from_quat((qw, qx, qy, qz)).T
                     @ np.asarray(velocity_map, dtype=float))
    return b''.join((
        _head(t), _strings_then_doubles(frame_id, child_frame_id),
        _F7.pack(float(position[0]), float(position[1]), float(position[2]), qx, qy, qz, qw),
        _ZERO_COVARIANCE if pose_covariance is None else _covariance_bytes(pose_covariance),
        _F6.pack(float(velocity_body[0]), float(velocity_body[1]), float(velocity_body[2]),
                 float(body_rates[0]), float(body_rates[1]), float(body_rates[2])),
        _ZERO_COVARIANCE if twist_covariance is None else _covariance_bytes(twist_covariance),
    ))


def estimated_state_to_odometry(est: EstimatedState) -> bytes:
    """EstimatedState -> /ekf/odom (nav_msgs/Odometry, covariances included)."""
    quaternion = quat_from_euler(*est.euler)
    return _odometry(est.t, est.position, est.velocity, quaternion, est.body_rates,
                     est.pose_covariance, est.twist_covariance)


# --- joint states ---------------------------------------------------------------------------

@lru_cache(maxsize=64)
def _joint_state_layout(frame_id: str, names: tuple[str, ...], n_position: int,
                        n_velocity: int, n_effort: int) -> FixedLayout:
    """A JointState of fixed names and sizes: stamp and the non-empty float64[] vary."""
    writer = CdrWriter()
    fields = [(writer.offset, STAMP)]
    writer.stamp(0, 0)
    writer.string(frame_id)
    writer.string_sequence(names)
    for count in (n_position, n_velocity, n_effort):
        writer.uint32(count)
        if count:
            writer.align(8)
            fields.append((writer.offset, float64_struct(count)))
            writer.raw(bytes(8 * count))
    return FixedLayout(writer.buffer, fields)


def _joint_state(t: float, frame_id: str, names, position: list[float],
                 velocity: list[float], effort: list[float] = ()) -> bytes:
    layout = _joint_state_layout(frame_id, tuple(names), len(position), len(velocity),
                                 len(effort))
    return layout.pack(_stamp(t), *(values for values in (position, velocity, effort)
                                    if values))


def joint_state_from_speeds(t: float, speeds, names=MOTOR_NAMES) -> bytes:
    """Rotor speeds [rad/s] -> JointState (velocity field, names motor_1..4, frame '')."""
    return _joint_state(t, '', names, [], [float(v) for v in speeds])


def _setpoint_joint_state(t: float, frame_id: str, names, axes, thrust: float, armed: bool,
                          yaw_enabled: bool, direction=None, feed_forward=None) -> bytes:
    """The named-array layout both inner setpoints share (msgs.control._setpoint_joint_state).

    ``feed_forward`` given: the velocity field, padded with zeros to the name count.
    """
    extra_names, extra = ((), []) if direction is None else \
        (THRUST_DIRECTION_NAMES, [float(v) for v in direction])
    names = (*names, *extra_names)
    position = [float(axes[0]), float(axes[1]), float(axes[2]), float(thrust),
                1.0 if armed else 0.0, 1.0 if yaw_enabled else 0.0, *extra]
    velocity = []
    if feed_forward is not None:
        velocity = [float(v) for v in feed_forward]
        velocity += [0.0] * (len(names) - len(velocity))
    return _joint_state(t, frame_id, names, position, velocity)


def rate_setpoint_to_msg(sp: RateSetpoint, armed: bool = True) -> bytes:
    """RateSetpoint -> JointState (names roll_rate, pitch_rate, yaw_rate, thrust, flags)."""
    return _setpoint_joint_state(sp.t, FRAMES['rate setpoint'], RATE_SETPOINT_NAMES,
                                 sp.body_rates,
                                 sp.thrust, armed, sp.yaw_enabled, sp.thrust_direction)


def attitude_setpoint_to_msg(sp: AttitudeSetpoint, armed: bool = True) -> bytes:
    """AttitudeSetpoint -> JointState (names roll, pitch, yaw, thrust, flags; velocity = ff)."""
    return _setpoint_joint_state(sp.t, FRAMES['attitude setpoint'], ATTITUDE_SETPOINT_NAMES,
                                 sp.euler, sp.thrust, armed, sp.yaw_enabled,
                                 sp.thrust_direction, sp.euler_rates_ff)


# --- wrench ---------------------------------------------------------------------------------

def wrench_to_msg(wrench: Wrench, frame_id: str | None = None) -> bytes:
    """Wrench -> WrenchStamped: force.z = u_z [N], torque = (u_phi, u_theta, u_psi) [N m].

    frame_id: None = FRAMES['wrench'] (base_link).
    """
    frame_id = FRAMES['wrench'] if frame_id is None else frame_id
    torque = wrench.torque
    return b''.join((_head(wrench.t), _strings_then_doubles(frame_id),
                     _F6.pack(0.0, 0.0, float(wrench.thrust), float(torque[0]),
                              float(torque[1]), float(torque[2]))))


# --- trajectory setpoint --------------------------------------------------------------------

@lru_cache(maxsize=8)
def _trajectory_layout(frame_id: str) -> FixedLayout:
    """One point, joints base_link + two flags; varying: stamp, pose, flags, first twists."""
    writer = CdrWriter()
    fields = [(writer.offset, STAMP)]
    writer.stamp(0, 0)
    writer.string(frame_id)
    writer.string_sequence(SETPOINT_JOINTS)
    writer.uint32(1)  # points
    writer.uint32(3)  # transforms: translation x y z, rotation x y z w
    writer.align(8)
    fields.append((writer.offset, _F7))
    writer.float64_array([0.0] * 7)
    for _flag in SETPOINT_JOINTS[1:]:
        fields.append((writer.offset, float64_struct(1)))
        writer.float64_array([0.0] * 6 + [1.0])  # 1.0 / 0.0 in translation.x, rotation w = 1
    writer.uint32(3)  # velocities: linear, angular
    writer.align(8)
    fields.append((writer.offset, _F6))
    writer.float64_array([0.0] * 18)
    writer.uint32(3)  # accelerations
    writer.align(8)
    fields.append((writer.offset, _F3))
    writer.float64_array([0.0] * 18)
    writer.int32(0)  # time_from_start
    writer.uint32(0)
    return FixedLayout(writer.buffer, fields)


def setpoint_to_trajectory(sp: Setpoint) -> bytes:
    """Setpoint -> MultiDOFJointTrajectory with one point (msgs.setpoint_to_msg)."""
    _, qx, qy, qz = quaternion = quat_from_euler(0.0, 0.0, sp.yaw)
    position, velocity, acceleration = sp.position, sp.velocity, sp.acceleration
    return _trajectory_layout(FRAMES['setpoint']).pack(
        _stamp(sp.t),
        (float(position[0]), float(position[1]), float(position[2]), float(qx), float(qy),
         float(qz), float(quaternion[0])),
        (1.0 if sp.motors_armed else 0.0,), (1.0 if sp.yaw_enabled else 0.0,),
        (float(velocity[0]), float(velocity[1]), float(velocity[2]), 0.0, 0.0,
         float(sp.yaw_rate)),
        (float(acceleration[0]), float(acceleration[1]), float(acceleration[2])))


# --- fault status ---------------------------------------------------------------------------

_ZEROS = tuple(bytes(n) for n in range(4))


def _fault_start() -> bytes:
    """The bytes after the stamp up to the first status: frame_id '', status count."""
    writer = CdrWriter()
    writer.stamp(0, 0)
    writer.string('')
    writer.uint32(len(MOTOR_NAMES))
    return bytes(writer.buffer[12:])


_FAULT_START = _fault_start()
_MOTOR_PIECES = tuple(encode_string(name) for name in MOTOR_NAMES)
_HEALTHY = encode_string('healthy')
_EFFECTIVENESS, _LOSS, _DETECTED_AT = (encode_string(key) for key in (
    'effectiveness', 'estimated_loss', 'detected_at'))
_TWO, _THREE = U32.pack(2), U32.pack(3)
_encoded = lru_cache(maxsize=16)(encode_string)


def fault_estimate_to_diagnostics(fault: FaultEstimate, hardware_id: str = 'quadftc_fdi',
                                  extra: tuple[tuple[str, str], ...] = ()) -> bytes:
    """FaultEstimate -> DiagnosticArray, one status per motor.

    Level OK when healthy, WARN below 50 % loss, ERROR above; keys effectiveness,
    estimated_loss and, once detected, detected_at [s], then ``extra`` (key, value) pairs
    in every status (msgs.fault_estimate_to_msg).
    """
    extra_pieces = [encode_string(text) for pair in extra for text in pair]
    hardware = _encoded(hardware_id)
    out = bytearray(_head(fault.t))
    out += _FAULT_START
    for index, name in enumerate(_MOTOR_PIECES):
        effectiveness = float(fault.effectiveness[index])
        loss = 1.0 - effectiveness
        detected = fault.detected[index]
        if not detected:
            level, message = _LEVEL_OK, _HEALTHY
        elif loss <= 0.5:
            level, message = _LEVEL_WARN, encode_string(
                f'partial thrust loss {100.0 * loss:.1f} %')
        else:
            level, message = _LEVEL_ERROR, encode_string(
                f'severe thrust loss {100.0 * loss:.1f} %')
        with_time = bool(detected) and math.isfinite(float(fault.detected_at[index]))
        # Strings align to 4, which relative to byte 4 is alignment of the absolute offset.
        out.append(level)
        count = U32.pack(2 + int(with_time) + len(extra)) if extra else (
            _THREE if with_time else _TWO)
        for piece in (name, message, hardware, count, _EFFECTIVENESS,
                      encode_string(f'{effectiveness:.6f}'), _LOSS,
                      encode_string(f'{loss:.6f}')):
            out += _ZEROS[-len(out) & 3]
            out += piece
        if with_time:
            out += _ZEROS[-len(out) & 3]
            out += _DETECTED_AT
            out += _ZEROS[-len(out) & 3]
            out += encode_string(f'{float(fault.detected_at[index]):.6f}')
        for piece in extra_pieces:
            out += _ZEROS[-len(out) & 3]
            out += piece
    return bytes(out)


def key_values_to_diagnostics(t: float, name: str, level: int, message: str,
                              values: dict, hardware_id: str = '') -> bytes:
    """One DiagnosticStatus holding ``values`` as KeyValues (floats written with repr).

    The bytes of msgs.key_values_to_msg's message (stamp t [s sim], frame '').
    """
    out = bytearray(_head(t))
    out += _FAULT_START[:-4]  # frame_id '' (the status count follows)
    out += U32.pack(1)
    out.append(int(level))
    pieces = [encode_string(name), encode_string(message),
              encode_string(hardware_id or name), U32.pack(len(values))]
    for key, value in values.items():
        pieces.append(encode_string(str(key)))
        pieces.append(encode_string(repr(value) if isinstance(value, float) else str(value)))
    for piece in pieces:
        out += _ZEROS[-len(out) & 3]
        out += piece
    return bytes(out)


# --- sim (per-step) -------------------------------------------------------------------------

def _diagonal3(variance: float) -> bytes:
    v = float(variance)
    return float64_struct(9).pack(v, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0, v)


class SimOutputEncoder:
    """The sim's six per-step messages as bytes, filled as msgs.SimOutputMessages.fill.

    The constant parts (strings, padding, IMU covariances, empty sequences) are built once
    here; ``fill`` packs the varying fields between them.

    Attributes:
        imu, position, velocity, motor_speeds, clock, ground_truth: the latest bytes of
            /sim/imu, /sim/position, /sim/velocity, /sim/motor_speeds, /clock and
            /sim/ground_truth (the zero state until the first fill).

    """

    def __init__(self, gyro_variance: float = 0.0, accel_variance: float = 0.0,
                 attitude_variance: float = 0.0) -> None:
        """Build the constant parts; the IMU covariances are fixed here (diagonal variances)."""
        self._attitude_covariance = _diagonal3(attitude_variance)
        self._gyro_covariance = _diagonal3(gyro_variance)
        self._accel_covariance = _diagonal3(accel_variance)
        # The frames as FRAMES says at construction (msgs.SimOutputMessages likewise).
        self._imu_frame = _strings_then_doubles(FRAMES['imu'])
        self._position_frame = _strings_then_doubles(FRAMES['position'])
        self._velocity_frame = _strings_then_doubles(FRAMES['velocity'])
        self._odometry_frames = _strings_then_doubles(FRAMES['odometry'],
                                                      CHILD_FRAMES['odometry'])
        four = _joint_state_layout('', MOTOR_NAMES, 0, 4, 0)
        (_, _), (speeds_offset, _) = four.fields
        self._speeds_middle = four.template[12:speeds_offset]
        self._speeds_tail = four.template[speeds_offset + 32:]
        zero3, identity = np.zeros(3), np.array([1.0, 0.0, 0.0, 0.0])
        self.fill(0.0, SensorSample(0.0, zero3, zero3, identity, zero3, zero3, np.zeros(4)),
                  zero3, zero3, identity, zero3, np.zeros(4))

    def fill(self, t: float, sample: SensorSample, position, velocity, quaternion,
             body_rates, rotor_speeds) -> tuple[bytes, bytes, bytes, bytes, bytes, bytes]:
        """Encode every message for sim time t [s].

        Args:
            t: stamp [s].
            sample: the step's sensor sample (imu, position, velocity messages).
            position: true position [m, map].
            velocity: true velocity [m/s, map] (rotated into base_link for the twist).
            quaternion: true attitude [w, x, y, z], body -> map.
            body_rates: true body rates [rad/s, FLU].
            rotor_speeds: true rotor speeds [rad/s].

        Returns:
            (imu, position, velocity, motor_speeds, clock, ground_truth), also kept as the
            attributes of the same names.

        """
        head = _head(t)
        gyro, accel, attitude = sample.gyro, sample.accel, sample.attitude
        self.imu = b''.join((
            head, self._imu_frame,
            _F4.pack(float(attitude[1]), float(attitude[2]), float(attitude[3]),
                     float(attitude[0])),
            self._attitude_covariance,
            _F3.pack(float(gyro[0]), float(gyro[1]), float(gyro[2])), self._gyro_covariance,
            _F3.pack(float(accel[0]), float(accel[1]), float(accel[2])),
            self._accel_covariance))
        p, v = sample.position, sample.velocity
        self.position = b''.join((head, self._position_frame,
                                  _F3.pack(float(p[0]), float(p[1]), float(p[2]))))
        self.velocity = b''.join((head, self._velocity_frame,
                                  _F3.pack(float(v[0]), float(v[1]), float(v[2]))))
        speeds = [float(s) for s in rotor_speeds]
        if len(speeds) == 4:
            self.motor_speeds = b''.join((head, self._speeds_middle, _F4.pack(*speeds),
                                          self._speeds_tail))
        else:
            self.motor_speeds = _joint_state(t, '', MOTOR_NAMES, [], speeds)
        self.clock = head
        qw, qx, qy, qz = (float(c) for c in quaternion)
        linear_x, linear_y, linear_z = map_to_body(quaternion, velocity)  # as the typed fill
        self.ground_truth = b''.join((
            head, self._odometry_frames,
            _F7.pack(float(position[0]), float(position[1]), float(position[2]), qx, qy, qz,
                     qw),
            _ZERO_COVARIANCE,
            _F6.pack(linear_x, linear_y, linear_z, float(body_rates[0]),
                     float(body_rates[1]), float(body_rates[2])),
            _ZERO_COVARIANCE))
        return (self.imu, self.position, self.velocity, self.motor_speeds, self.clock,
                self.ground_truth)
