"""The wire codec against the typed path: the same bytes, the same values, the same errors.

Encoders are checked byte for byte against rclpy's serialize_message of the conversions'
message. serialize_message leaves alignment padding uninitialised and sizes its buffer by
Fast-CDR's upper estimate, so its bytes are also canonicalised through an independent CDR
implementation (rosbags: read back at the codec's length, which it checks, and written
again with zero padding); the codec must equal that exactly, which is what a typed publisher
sends. Decoders are checked for bit-equal results against the conversion of
deserialize_message, fed rclpy's bytes (dirty padding and trailing slack included), and for
the same MessageError text where the conversion raises one. Messages whose frame the graph
defines (wire/names.py FRAMES) are decoded in a tf-prefixed variant of those frames
(``prefixed_frames``): the right frames for both paths, of every length modulo 4 so that
every alignment of what follows is seen, and a check that both read the one table.
"""

from __future__ import annotations

import dataclasses
import math
import re
import string
import struct

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped, Transform, Twist, Vector3Stamped, WrenchStamped
from nav_msgs.msg import Odometry
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.typesys import Stores, get_typestore
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quadftc_ros import wire
from quadftc_ros.core.frames import quat_from_euler
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    SensorSample,
    Setpoint,
    Wrench,
)
from quadftc_ros.nodes import msgs as conv
from quadftc_ros.wire import names

STORE = get_typestore(Stores.ROS2_JAZZY)
SEEDS = [0, 1, 2, 3]
NAN, INF = math.nan, math.inf


# --- helpers --------------------------------------------------------------------------------

def _typename(msg) -> str:
    return f'{type(msg).__module__.split(".")[0]}/msg/{type(msg).__name__}'


def assert_wire_bytes(data: bytes, msg) -> None:
    """``data`` is ``msg`` as a typed publisher sends it (see the module docstring)."""
    assert isinstance(data, bytes)
    typed = serialize_message(msg)
    assert len(data) <= len(typed) < len(data) + 16
    name = _typename(msg)
    canonical = bytes(STORE.serialize_cdr(STORE.deserialize_cdr(typed[:len(data)], name), name))
    assert data == canonical
    ours, theirs = (np.frombuffer(b, np.uint8) for b in (data, typed[:len(data)]))
    assert not ours[ours != theirs].any()  # differences only where rclpy left padding
    assert deserialize_message(data, type(msg)) == msg


def _same_float(got, want) -> None:
    assert struct.pack('<d', got) == struct.pack('<d', want), (got, want)


def assert_same(got, want) -> None:
    """Equal types and bit-equal numbers, recursively through dataclasses and tuples."""
    assert type(got) is type(want), (type(got), type(want))
    if dataclasses.is_dataclass(want):
        for item in dataclasses.fields(want):
            assert_same(getattr(got, item.name), getattr(want, item.name))
    elif isinstance(want, tuple):
        assert len(got) == len(want)
        for a, b in zip(got, want, strict=True):
            assert_same(a, b)
    elif isinstance(want, np.ndarray):
        assert (got.dtype, got.shape) == (want.dtype, want.shape)
        np.testing.assert_array_equal(got, want, strict=True)
        assert got.tobytes() == want.tobytes()  # NaN payloads and signed zeros too
    elif isinstance(want, float):
        _same_float(got, want)
    else:
        assert got == want


def _typed(data: bytes, msg_type):
    return deserialize_message(data, msg_type)


def _frame(rng: np.random.Generator) -> str:
    """A frame id (or any name) of 0..9 characters: every alignment of what follows it.

    Only where the graph defines no frame (motor speeds, diagnostics) or for encoders given
    an explicit frame: a checked decoder rejects it (see prefixed_frames).
    """
    return ''.join(rng.choice(list(string.ascii_lowercase + '_/'), int(rng.integers(0, 10))))


@pytest.fixture
def prefixed_frames(monkeypatch):
    """A function of an rng that sets FRAMES / CHILD_FRAMES to a random tf prefix's frames.

    Prefixes of 0..7 letters: ``map`` becomes 3 or 5..11 characters, ``base_link`` 9 or
    11..17, every length modulo 4. The tables are changed in place (as a namespaced vehicle
    would), for the builders, encoders and both decoders at once; restored after the test.
    """
    def apply(rng: np.random.Generator) -> str:
        prefix = ''.join(rng.choice(list(string.ascii_lowercase), int(rng.integers(0, 8))))
        frames, children = names.frames_with_prefix(prefix)
        for kind, frame in frames.items():
            monkeypatch.setitem(names.FRAMES, kind, frame)
        for kind, frame in children.items():
            monkeypatch.setitem(names.CHILD_FRAMES, kind, frame)
        return prefix
    return apply


def _t(rng: np.random.Generator) -> float:
    return float(rng.integers(0, 100_000)) * 0.01 + float(rng.uniform(0.0, 1e-3))


def _vec(rng: np.random.Generator, n: int = 3, scale: float = 10.0) -> np.ndarray:
    return rng.normal(size=n) * scale


def _euler(rng: np.random.Generator) -> np.ndarray:
    return np.array([rng.uniform(-3.0, 3.0), rng.uniform(-1.4, 1.4), rng.uniform(-3.0, 3.0)])


def _estimate(rng: np.random.Generator) -> EstimatedState:
    return EstimatedState(t=_t(rng), position=_vec(rng), velocity=_vec(rng), euler=_euler(rng),
                          euler_rates=_vec(rng, scale=1.0), body_rates=_vec(rng, scale=1.0),
                          pose_covariance=rng.normal(size=(6, 6)),
                          twist_covariance=rng.normal(size=(6, 6)))


def _sample(rng: np.random.Generator, n_speeds: int = 4) -> SensorSample:
    return SensorSample(_t(rng), _vec(rng, scale=1.0), _vec(rng),
                        quat_from_euler(*_euler(rng)), _vec(rng), _vec(rng),
                        rng.uniform(0.0, 900.0, n_speeds))


def _fault(rng: np.random.Generator) -> FaultEstimate:
    fault = FaultEstimate(t=_t(rng), effectiveness=rng.uniform(0.0, 1.0, 4),
                          detected=rng.uniform(size=4) < 0.5)
    fault.detected_at = np.where(rng.uniform(size=4) < 0.7, rng.uniform(0, 100, 4), NAN)
    return fault


def _setpoint(rng: np.random.Generator) -> Setpoint:
    return Setpoint(t=_t(rng), position=_vec(rng), velocity=_vec(rng, scale=2.0),
                    acceleration=_vec(rng, scale=2.0), yaw=float(rng.uniform(-3, 3)),
                    yaw_rate=float(rng.normal()), motors_armed=bool(rng.integers(2)),
                    yaw_enabled=bool(rng.integers(2)))


def _rate(rng: np.random.Generator, direction: bool) -> RateSetpoint:
    return RateSetpoint(t=_t(rng), body_rates=_vec(rng, scale=1.0),
                        thrust=float(rng.uniform(0, 30)), yaw_enabled=bool(rng.integers(2)),
                        thrust_direction=_unit(rng) if direction else None)


def _attitude(rng: np.random.Generator, direction: bool) -> AttitudeSetpoint:
    return AttitudeSetpoint(t=_t(rng), euler=_euler(rng), thrust=float(rng.uniform(0, 30)),
                            euler_rates_ff=_vec(rng, scale=1.0),
                            yaw_enabled=bool(rng.integers(2)),
                            thrust_direction=_unit(rng) if direction else None)


def _unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _wrench(rng: np.random.Generator) -> Wrench:
    return Wrench(t=_t(rng), thrust=float(rng.uniform(0, 30)), torque=_vec(rng, scale=0.1))


def _assert_decodes_like_conversion(decode, convert, msg) -> None:
    """The codec on rclpy's bytes of ``msg`` == the conversion of those bytes deserialized."""
    data = serialize_message(msg)
    assert_same(decode(data), convert(_typed(data, type(msg))))


def _assert_same_error(decode, convert, msg, match: str | None = None) -> None:
    """Both paths raise MessageError for ``msg`` with the same text (matching ``match``)."""
    data = serialize_message(msg)
    with pytest.raises(wire.MessageError, match=match) as typed_error:
        convert(_typed(data, type(msg)))
    with pytest.raises(wire.MessageError, match=match) as wire_error:
        decode(data)
    assert str(wire_error.value) == str(typed_error.value)


# --- contract -------------------------------------------------------------------------------

def test_conversions_raise_the_codec_error_class_and_share_its_names():
    assert conv.MessageError is wire.MessageError
    assert issubclass(wire.MessageError, ValueError)
    assert (conv.RATE_SETPOINT_NAMES, conv.THRUST_DIRECTION_NAMES,
            conv.ATTITUDE_SETPOINT_NAMES, conv.SETPOINT_JOINTS) == (
        wire.RATE_SETPOINT_NAMES, wire.THRUST_DIRECTION_NAMES, wire.ATTITUDE_SETPOINT_NAMES,
        wire.SETPOINT_JOINTS)


def test_the_package_imports_neither_rclpy_nor_message_types():
    import ast
    from pathlib import Path

    forbidden = ('rclpy', 'rosidl', 'std_msgs', 'builtin_interfaces', 'geometry_msgs',
                 'nav_msgs', 'sensor_msgs', 'trajectory_msgs', 'diagnostic_msgs',
                 'rosgraph_msgs', 'quadftc_ros.nodes')
    for path in Path(wire.__file__).parent.glob('*.py'):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                modules = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                modules = [node.module or '']
            else:
                continue
            assert not [m for m in modules if m.startswith(forbidden)], (path.name, modules)


def test_public_names_are_exported():
    for name in wire.__all__:
        assert hasattr(wire, name), name


# --- CDR primitives -------------------------------------------------------------------------

def test_writer_aligns_after_the_header_and_reader_reads_back():
    writer = wire.CdrWriter()
    writer.octet(7)
    writer.string('abc')
    writer.float64(1.5)
    writer.float64_sequence([])
    writer.float64_sequence([2.0, -3.0])
    writer.string_sequence(['x', 'yz'])
    writer.int32(-4)
    data = writer.getvalue()
    assert data[:4] == wire.ENCAPSULATION
    # octet at 4, pad 3, length 4 at 8, 'abc\0' at 12, float64 at 16 (8-aligned from byte 4)
    assert data[4:20] == b'\x07\x00\x00\x00\x04\x00\x00\x00abc\x00\x00\x00\x00\x00'
    reader = wire.CdrReader(data)
    assert reader.octet() == 7
    assert reader.string() == 'abc'
    assert reader.float64() == 1.5
    assert reader.float64_sequence() == ()
    assert reader.float64_sequence() == (2.0, -3.0)
    assert reader.string_sequence() == ['x', 'yz']
    assert reader.int32() == -4
    assert reader.pos == len(data)
    with pytest.raises(wire.MessageError, match='truncated'):
        reader.uint32()


def test_reader_decodes_strings_as_rclpy_does():
    # The frame check reads the frame as rclpy does: 'map' however it is terminated is
    # accepted by both paths, anything else rejected by both in the same words.
    for raw, text in ((b'ab\x00', 'ab'), (b'a\x00b\x00', 'a'), (b'ab', 'ab'), (b'', ''),
                      (b'\xff\x00', '\ufffd'), (b'map\x00', 'map'), (b'map', 'map'),
                      (b'map\x00junk\x00', 'map'), (b'map\x00\x00', 'map'),
                      (b'ma\x00p\x00', 'ma'), (b'\xffmap\x00', '\ufffdmap')):
        data = wire.ENCAPSULATION + struct.pack('<iII', 1, 2, len(raw)) + raw
        data += bytes(wire.padding(len(data), 8)) + struct.pack('<3d', 1.0, 2.0, 3.0)
        typed = _typed(data, PointStamped)
        assert wire.frame_id(data) == text == typed.header.frame_id
        if text != 'map':
            with pytest.raises(wire.MessageError) as typed_error:
                names.require_frame('position', typed.header.frame_id)
            with pytest.raises(wire.MessageError) as wire_error:
                wire.point_from_msg(data)
            assert str(wire_error.value) == str(typed_error.value)
            assert repr(text) in str(wire_error.value)
            continue
        assert_same(wire.point_from_msg(data),
                    (conv.time_from_msg(typed.header.stamp), np.array([1.0, 2.0, 3.0])))


def test_reader_rejects_another_encapsulation():
    with pytest.raises(wire.MessageError, match='little-endian'):
        wire.CdrReader(b'\x00\x00\x00\x00')
    with pytest.raises(wire.MessageError, match='little-endian'):
        wire.stamp_ns(b'\x00\x00\x00\x00' + bytes(8))


# --- stamps ---------------------------------------------------------------------------------

@pytest.mark.parametrize('seed', SEEDS)
def test_stamp_and_frame_of_any_header_first_message(seed):
    rng = np.random.default_rng(seed)
    t = _t(rng)
    messages = [conv.position_to_msg(t, _vec(rng), frame_id=_frame(rng)),
                conv.wrench_to_msg(_wrench(rng), frame_id=_frame(rng)),
                conv.motor_speeds_to_msg(t, _vec(rng, 4)),
                conv.fault_estimate_to_msg(_fault(rng))]
    for msg in messages:
        data = serialize_message(msg)
        assert wire.stamp_ns(data) == conv.nanoseconds_from_msg(msg.header.stamp)
        assert wire.frame_id(data) == msg.header.frame_id
        assert wire.step_from_stamp_ns(wire.stamp_ns(data), 0.01) == conv.step_from_msg(
            msg.header.stamp, 0.01)
    clock = Clock(clock=conv.time_to_msg(t))
    assert wire.stamp_ns(serialize_message(clock)) == conv.nanoseconds_from_msg(clock.clock)


# --- encoders: bytes ------------------------------------------------------------------------

@pytest.mark.parametrize('seed', SEEDS)
def test_odometry_bytes(seed):
    est = _estimate(np.random.default_rng(seed))
    assert_wire_bytes(wire.estimated_state_to_odometry(est),
                      conv.estimated_state_to_msg(est))
    bare = dataclasses.replace(est, pose_covariance=None, twist_covariance=None)
    assert_wire_bytes(wire.estimated_state_to_odometry(bare),
                      conv.estimated_state_to_msg(bare))


@pytest.mark.parametrize('seed', SEEDS)
def test_joint_state_bytes(seed):
    rng = np.random.default_rng(seed)
    t, speeds = _t(rng), rng.uniform(0, 900, 4)
    assert_wire_bytes(wire.joint_state_from_speeds(t, speeds),
                      conv.motor_speeds_to_msg(t, speeds))
    names = [_frame(rng) for _ in range(3)]
    assert_wire_bytes(wire.joint_state_from_speeds(t, speeds[:3], names),
                      conv.motor_speeds_to_msg(t, speeds[:3], names))


@pytest.mark.parametrize('seed', SEEDS)
def test_wrench_bytes(seed):
    rng = np.random.default_rng(seed)
    wrench, frame = _wrench(rng), _frame(rng)
    assert_wire_bytes(wire.wrench_to_msg(wrench), conv.wrench_to_msg(wrench))
    assert_wire_bytes(wire.wrench_to_msg(wrench, frame), conv.wrench_to_msg(wrench, frame))


@pytest.mark.parametrize('seed', SEEDS)
def test_rate_and_attitude_setpoint_bytes(seed):
    rng = np.random.default_rng(seed)
    for direction in (False, True):
        armed = bool(rng.integers(2))
        rate, attitude = _rate(rng, direction), _attitude(rng, direction)
        assert_wire_bytes(wire.rate_setpoint_to_msg(rate, armed),
                          conv.rate_setpoint_to_msg(rate, armed))
        assert_wire_bytes(wire.attitude_setpoint_to_msg(attitude, armed),
                          conv.attitude_setpoint_to_msg(attitude, armed))


@pytest.mark.parametrize('seed', SEEDS)
def test_trajectory_bytes(seed):
    sp = _setpoint(np.random.default_rng(seed))
    assert_wire_bytes(wire.setpoint_to_trajectory(sp), conv.setpoint_to_msg(sp))


@pytest.mark.parametrize('seed', SEEDS)
def test_fault_status_bytes(seed):
    rng = np.random.default_rng(seed)
    fault = _fault(rng)
    fault.effectiveness[0] = 0.3  # one of each level whatever the draw
    fault.detected[:2] = True
    fault.effectiveness[1] = 0.9
    hardware_id = _frame(rng)
    assert_wire_bytes(wire.fault_estimate_to_diagnostics(fault),
                      conv.fault_estimate_to_msg(fault))
    assert_wire_bytes(wire.fault_estimate_to_diagnostics(fault, hardware_id),
                      conv.fault_estimate_to_msg(fault, hardware_id))


def _key_values(rng: np.random.Generator) -> dict:
    values = {_frame(rng): float(v) for v in rng.normal(0, 1e3, int(rng.integers(0, 5)))}
    values[_frame(rng) + '_count'] = int(rng.integers(0, 10**6))
    values[_frame(rng) + '_text'] = _frame(rng)
    return values


@pytest.mark.parametrize('seed', SEEDS)
def test_key_value_status_bytes(seed):
    rng = np.random.default_rng(seed)
    for hardware_id in ('', _frame(rng)):
        args = (_t(rng), _frame(rng), int(rng.integers(0, 4)), _frame(rng), _key_values(rng))
        assert_wire_bytes(wire.key_values_to_diagnostics(*args, hardware_id=hardware_id),
                          conv.key_values_to_msg(*args, hardware_id=hardware_id))


@pytest.mark.parametrize('seed', SEEDS)
def test_key_values_decode_like_the_conversion(seed):
    rng = np.random.default_rng(seed)
    msg = conv.fault_estimate_to_msg(_fault(rng), _frame(rng))
    wanted = conv.key_values_to_msg(_t(rng), 'node: inputs', 1, 'x', _key_values(rng))
    msg.status.insert(int(rng.integers(5)), wanted.status[0])
    data = serialize_message(msg)
    for name in ('node: inputs', 'motor_3', 'absent'):
        assert wire.diagnostics_to_key_values(data, name) == \
            conv.key_values_from_msg(msg, name)
    with pytest.raises(wire.MessageError):
        wire.diagnostics_to_key_values(data[:len(data) // 2], 'node: inputs')


@pytest.mark.parametrize('seed', SEEDS)
def test_sim_output_bytes_after_each_fill(seed):
    rng = np.random.default_rng(seed)
    variances = tuple(rng.uniform(0, 1e-2, 3))
    encoder, messages = wire.SimOutputEncoder(*variances), conv.SimOutputMessages(*variances)
    names = ('imu', 'position', 'velocity', 'motor_speeds', 'clock', 'ground_truth')
    for _ in range(2):  # the zero state of the constructors, then a fill
        for name in names:
            assert_wire_bytes(getattr(encoder, name), getattr(messages, name))
        args = (_t(rng), _sample(rng), _vec(rng), _vec(rng), quat_from_euler(*_euler(rng)),
                _vec(rng, scale=1.0), rng.uniform(0, 900, 4))
        out = encoder.fill(*args)
        messages.fill(*args)
        assert out == tuple(getattr(encoder, name) for name in names)
    for name in names:
        assert_wire_bytes(getattr(encoder, name), getattr(messages, name))
    args = (*args[:-1], rng.uniform(0, 900, 3))  # another rotor count: the generic layout
    encoder.fill(*args)
    messages.fill(*args)
    assert_wire_bytes(encoder.motor_speeds, messages.motor_speeds)


# --- decoders: values and errors ------------------------------------------------------------

@pytest.mark.parametrize('seed', SEEDS)
def test_odometry_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    msg = conv.estimated_state_to_msg(_estimate(rng))  # in FRAMES' (prefixed) frames
    _assert_decodes_like_conversion(wire.odometry_to_estimated_state,
                                    conv.estimated_state_from_msg, msg)
    msg.pose.pose.orientation.x *= 3.0  # not normalised
    msg.twist.twist.linear.y = NAN  # invalid, not an error
    _assert_decodes_like_conversion(wire.odometry_to_estimated_state,
                                    conv.estimated_state_from_msg, msg)
    assert not wire.odometry_to_estimated_state(serialize_message(msg)).valid


@pytest.mark.parametrize('quaternion', [(0.0, 0.0, 0.0, 0.0), (NAN, 0.0, 0.0, 1.0),
                                        (INF, 0.0, 0.0, 0.0), (1e-10, 0.0, 0.0, 0.0)])
def test_odometry_with_a_bad_quaternion_is_an_error(quaternion):
    msg = conv.estimated_state_to_msg(_estimate(np.random.default_rng(0)))
    o = msg.pose.pose.orientation
    o.w, o.x, o.y, o.z = quaternion
    _assert_same_error(wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                       msg, 'quaternion')


def _sensor_messages(rng: np.random.Generator, speeds=None):
    """The sim's four sensor messages, in FRAMES' frames (motor speeds: any frame)."""
    sample = _sample(rng)
    imu = conv.imu_to_msg(sample, *rng.uniform(0, 1e-2, 3))
    position = conv.position_to_msg(sample.t, sample.position)
    velocity = conv.velocity_to_msg(sample.t, sample.velocity)
    motors = conv.motor_speeds_to_msg(sample.t, sample.rotor_speeds if speeds is None
                                      else speeds)
    motors.header.frame_id = _frame(rng)  # no frame is defined for rotor speeds: unchecked
    return imu, position, velocity, motors


def _decode_sensors(messages):
    data = [serialize_message(msg) for msg in messages]
    typed = [_typed(d, type(msg)) for d, msg in zip(data, messages, strict=True)]
    return wire.sensor_sample_from_msgs(*data), conv.sensor_sample_from_msgs(*typed)


@pytest.mark.parametrize('seed', SEEDS)
def test_sensor_sample_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    messages = _sensor_messages(rng)
    assert_same(*_decode_sensors(messages))
    imu, position, velocity, motors = messages
    imu.angular_velocity.y = NAN  # NaNs kept for the EKF
    position.point.z = INF
    motors.velocity[2] = NAN  # then the speeds are taken as they come, names unchecked
    motors.name[0] = 'other'
    assert_same(*_decode_sensors(messages))
    motors.velocity = [1.0, NAN]
    assert_same(*_decode_sensors(messages))


@pytest.mark.parametrize('seed', SEEDS)
def test_per_sensor_decoders_give_the_sample_fields(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    messages = _sensor_messages(rng)
    data = [serialize_message(msg) for msg in messages]
    sample = wire.sensor_sample_from_msgs(*data)
    assert_same(wire.imu_from_msg(data[0]),
                (sample.t, sample.gyro, sample.accel, sample.attitude))
    assert_same(wire.point_from_msg(data[1]), (sample.t, sample.position))
    assert_same(wire.vector3_from_msg(data[2]), (sample.t, sample.velocity))
    assert_same(wire.rotor_speeds_from_msg(data[3]), sample.rotor_speeds)


def test_sensor_sample_with_wrong_motor_names_is_an_error():
    rng = np.random.default_rng(4)
    messages = _sensor_messages(rng)
    messages[3].name[1] = 'motor_x'
    data = [serialize_message(msg) for msg in messages]
    with pytest.raises(wire.MessageError, match='motor_2'):
        conv.sensor_sample_from_msgs(*[_typed(d, type(m)) for d, m in zip(data, messages,
                                                                           strict=True)])
    with pytest.raises(wire.MessageError, match='motor_2'):
        wire.sensor_sample_from_msgs(*data)


@pytest.mark.parametrize('seed', SEEDS)
def test_motor_speeds_decode_like_the_conversion(seed):
    rng = np.random.default_rng(seed)
    msg = conv.motor_speeds_to_msg(_t(rng), rng.uniform(0, 900, 4))
    msg.header.frame_id = _frame(rng)
    _assert_decodes_like_conversion(wire.speeds_from_joint_state,
                                    conv.motor_speeds_from_msg, msg)
    order = rng.permutation(4)
    msg.name = [msg.name[i] for i in order] + ['extra']  # reordered, one more joint
    msg.velocity = [msg.velocity[i] for i in order] + [1.0]
    msg.position = [0.5] * 5
    _assert_decodes_like_conversion(wire.speeds_from_joint_state,
                                    conv.motor_speeds_from_msg, msg)
    names = [_frame(rng) + str(i) for i in range(3)]
    custom = conv.motor_speeds_to_msg(_t(rng), rng.uniform(0, 900, 3), names)
    _assert_decodes_like_conversion(lambda d: wire.speeds_from_joint_state(d, names),
                                    lambda m: conv.motor_speeds_from_msg(m, names), custom)


@pytest.mark.parametrize(('change', 'match'), [
    (lambda m: m.name.__setitem__(3, 'motor_x'), 'motor_4'),
    (lambda m: setattr(m, 'velocity', [1.0, 2.0, 3.0]), 'entries'),
    (lambda m: setattr(m, 'velocity', []), 'entries'),
    (lambda m: m.velocity.__setitem__(1, NAN), 'non-finite'),
    (lambda m: m.velocity.__setitem__(0, -INF), 'non-finite'),
])
def test_bad_motor_speeds_are_an_error(change, match):
    msg = conv.motor_speeds_to_msg(0.5, [300.0, 310.0, 320.0, 330.0])
    change(msg)
    _assert_same_error(wire.speeds_from_joint_state, conv.motor_speeds_from_msg, msg, match)


@pytest.mark.parametrize('seed', SEEDS)
def test_rate_setpoint_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    for direction in (False, True):
        msg = conv.rate_setpoint_to_msg(_rate(rng, direction), bool(rng.integers(2)))
        _assert_decodes_like_conversion(wire.rate_setpoint_from_msg,
                                        conv.rate_setpoint_from_msg, msg)
        msg.name = list(reversed(msg.name))  # any order, through the generic parse
        msg.position = list(reversed(msg.position))
        _assert_decodes_like_conversion(wire.rate_setpoint_from_msg,
                                        conv.rate_setpoint_from_msg, msg)
    minimal = JointState(name=['thrust', 'roll_rate', 'yaw_rate', 'pitch_rate'],
                         position=list(rng.normal(size=4)))  # flags default to true
    minimal.header.frame_id = names.FRAMES['rate setpoint']
    _assert_decodes_like_conversion(wire.rate_setpoint_from_msg, conv.rate_setpoint_from_msg,
                                    minimal)


def _rate_msg(direction=(0.0, 0.6, 0.8)) -> JointState:
    return conv.rate_setpoint_to_msg(RateSetpoint(
        t=1.0, body_rates=np.array([0.1, -0.2, 0.3]), thrust=15.7,
        thrust_direction=None if direction is None else np.array(direction)))


@pytest.mark.parametrize(('change', 'match'), [
    (lambda m: m.position.__setitem__(0, NAN), 'non-finite'),
    (lambda m: m.position.__setitem__(3, INF), 'non-finite'),
    (lambda m: m.position.__setitem__(7, NAN), 'thrust direction'),
    (lambda m: setattr(m, 'position', [0.0] * 6 + [0.0, 0.0, 0.0]), 'thrust direction'),
    (lambda m: m.name.__setitem__(2, 'yaw'), 'yaw_rate'),
    (lambda m: setattr(m, 'position', list(m.position)[:5]), 'entries'),
])
def test_bad_rate_setpoints_are_an_error(change, match):
    msg = _rate_msg()
    change(msg)
    _assert_same_error(wire.rate_setpoint_from_msg, conv.rate_setpoint_from_msg, msg, match)


@pytest.mark.parametrize('seed', SEEDS)
def test_attitude_setpoint_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    for direction in (False, True):
        msg = conv.attitude_setpoint_to_msg(_attitude(rng, direction), bool(rng.integers(2)))
        _assert_decodes_like_conversion(wire.attitude_setpoint_from_msg,
                                        conv.attitude_setpoint_from_msg, msg)
        msg.velocity = list(msg.velocity)[:2]  # feed-forward ignored unless sized like names
        _assert_decodes_like_conversion(wire.attitude_setpoint_from_msg,
                                        conv.attitude_setpoint_from_msg, msg)


@pytest.mark.parametrize(('change', 'match'), [
    (lambda m: m.position.__setitem__(1, NAN), 'non-finite'),
    (lambda m: m.velocity.__setitem__(2, INF), 'non-finite'),
    (lambda m: m.position.__setitem__(8, INF), 'thrust direction'),
    (lambda m: m.name.__setitem__(0, 'roll_rate'), 'roll'),
    (lambda m: setattr(m, 'position', list(m.position) + [1.0]), 'entries'),
])
def test_bad_attitude_setpoints_are_an_error(change, match):
    msg = conv.attitude_setpoint_to_msg(AttitudeSetpoint(
        t=1.0, euler=np.array([0.1, 0.2, 0.3]), thrust=15.0,
        euler_rates_ff=np.array([0.0, 0.0, 0.05]), thrust_direction=np.array([0.6, 0.0, 0.8])))
    change(msg)
    _assert_same_error(wire.attitude_setpoint_from_msg, conv.attitude_setpoint_from_msg, msg,
                       match)


@pytest.mark.parametrize('seed', SEEDS)
def test_trajectory_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    msg = conv.setpoint_to_msg(_setpoint(rng))
    _assert_decodes_like_conversion(wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    msg)
    second = conv.setpoint_to_msg(_setpoint(rng)).points[0]
    msg.points.append(second)  # only the first point counts
    msg.joint_names = ['base_link', _frame(rng), 'flags/yaw_enabled']  # generic names parse
    _assert_decodes_like_conversion(wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    msg)
    point = msg.points[0]
    point.transforms, point.velocities, point.accelerations = point.transforms[:1], [], []
    _assert_decodes_like_conversion(wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    msg)


def _trajectory() -> MultiDOFJointTrajectory:
    return conv.setpoint_to_msg(Setpoint(t=1.0, position=np.array([1.0, 2.0, 3.0]),
                                         velocity=np.array([0.1, 0.0, 0.0]), yaw=0.3))


def _set_nan_rotation(msg: MultiDOFJointTrajectory) -> None:
    msg.points[0].transforms[0].rotation.z = NAN


@pytest.mark.parametrize(('change', 'match'), [
    (lambda m: setattr(m, 'points', []), 'base_link first'),
    (lambda m: setattr(m, 'joint_names', []), 'base_link first'),
    (lambda m: setattr(m, 'joint_names', ['body', 'a', 'b']), 'base_link first'),
    (lambda m: setattr(m.points[0], 'transforms', []), 'no transform'),
    (lambda m: setattr(m.points[0].transforms[0].translation, 'y', INF), 'position'),
    (lambda m: setattr(m.points[0].velocities[0].linear, 'z', NAN), 'non-finite'),
    (lambda m: setattr(m.points[0].velocities[0].angular, 'z', NAN), 'non-finite'),
    (lambda m: setattr(m.points[0].accelerations[0].linear, 'x', -INF), 'non-finite'),
    (_set_nan_rotation, 'heading'),
])
def test_bad_trajectories_are_an_error(change, match):
    msg = _trajectory()
    change(msg)
    _assert_same_error(wire.trajectory_to_setpoint, conv.setpoint_from_msg, msg, match)


def test_a_bare_trajectory_point_decodes_like_the_conversion():
    # One transform and nothing else: the flags and the twists take their defaults.
    msg = MultiDOFJointTrajectory(joint_names=list(conv.SETPOINT_JOINTS))
    msg.header.frame_id = 'map'
    msg.points = [MultiDOFJointTrajectoryPoint(transforms=[Transform()])]
    _assert_decodes_like_conversion(wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    msg)
    msg.points[0].velocities = [Twist()]
    _assert_decodes_like_conversion(wire.trajectory_to_setpoint, conv.setpoint_from_msg,
                                    msg)


@pytest.mark.parametrize('seed', SEEDS)
def test_fault_status_decodes_like_the_conversion(seed):
    rng = np.random.default_rng(seed)
    msg = conv.fault_estimate_to_msg(_fault(rng), _frame(rng))
    msg.header.frame_id = _frame(rng)
    _assert_decodes_like_conversion(wire.diagnostics_to_fault_estimate,
                                    conv.fault_estimate_from_msg, msg)
    msg.status.insert(int(rng.integers(5)), DiagnosticStatus(name='other', message='x'))
    msg.status[2].values = [kv for kv in msg.status[2].values if kv.key != 'effectiveness']
    msg.status[3].values.append(KeyValue(key='effectiveness', value=' 7e-1 '))  # later wins
    msg.status[4].values.append(KeyValue(key='effectiveness', value='-3'))  # clipped to 0
    _assert_decodes_like_conversion(wire.diagnostics_to_fault_estimate,
                                    conv.fault_estimate_from_msg, msg)
    msg.status[1].name = 'motor_1'  # counted twice, motor_2 never set: no error either way
    _assert_decodes_like_conversion(wire.diagnostics_to_fault_estimate,
                                    conv.fault_estimate_from_msg, msg)


def _fault_msg() -> DiagnosticArray:
    fault = FaultEstimate(t=10.01)
    fault.detected[1] = True
    fault.detected_at[1] = 10.01
    return conv.fault_estimate_to_msg(fault)


def _set_value(key: str, text: str):
    def change(msg: DiagnosticArray) -> None:
        for kv in msg.status[1].values:
            if kv.key == key:
                kv.value = text
    return change


@pytest.mark.parametrize(('change', 'match'), [
    (_set_value('effectiveness', 'x'), 'effectiveness for motor_2'),
    (_set_value('effectiveness', 'nan'), 'effectiveness for motor_2'),
    (_set_value('effectiveness', ''), 'effectiveness for motor_2'),
    (_set_value('detected_at', 'soon'), 'detected_at for motor_2'),
    (_set_value('detected_at', '-inf'), 'detected_at for motor_2'),
    (lambda m: m.status.pop(2), '3 of 4'),
    (lambda m: m.status.append(m.status[0]), '5 of 4'),
])
def test_bad_fault_statuses_are_an_error(change, match):
    msg = _fault_msg()
    change(msg)
    _assert_same_error(wire.diagnostics_to_fault_estimate, conv.fault_estimate_from_msg,
                       msg, match)


@pytest.mark.parametrize('seed', SEEDS)
def test_wrench_decodes_like_the_conversion(seed, prefixed_frames):
    rng = np.random.default_rng(seed)
    prefixed_frames(rng)
    msg = conv.wrench_to_msg(_wrench(rng))
    msg.wrench.force.x = 1.0  # ignored
    _assert_decodes_like_conversion(wire.wrench_from_msg, conv.wrench_from_msg, msg)


@pytest.mark.parametrize(('field', 'value'), [('force', NAN), ('torque', INF)])
def test_a_non_finite_wrench_is_an_error(field, value):
    msg = conv.wrench_to_msg(Wrench(t=0.0, thrust=15.0, torque=np.zeros(3)))
    getattr(msg.wrench, field).z = value
    _assert_same_error(wire.wrench_from_msg, conv.wrench_from_msg, msg, 'non-finite')


# --- frames ---------------------------------------------------------------------------------

def _odometry_msg() -> Odometry:
    return conv.estimated_state_to_msg(_estimate(np.random.default_rng(11)))


# kind -> wire decoder, conversion, a good message in FRAMES' frames
FRAMED = {
    'odometry': (wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                 _odometry_msg),
    'rate setpoint': (wire.rate_setpoint_from_msg, conv.rate_setpoint_from_msg, _rate_msg),
    'attitude setpoint': (wire.attitude_setpoint_from_msg, conv.attitude_setpoint_from_msg,
                          lambda: conv.attitude_setpoint_to_msg(AttitudeSetpoint(
                              t=1.0, euler=np.array([0.1, 0.2, 0.3]), thrust=15.0))),
    'setpoint': (wire.trajectory_to_setpoint, conv.setpoint_from_msg, _trajectory),
    'wrench': (wire.wrench_from_msg, conv.wrench_from_msg,
               lambda: conv.wrench_to_msg(Wrench(t=1.0, thrust=15.0, torque=np.zeros(3)))),
}
BAD_FRAMES = ('spoof', '', 'Map', 'map/', '/base_link', 'base_link ', 'uav1/map')


def _other_frame(frame: str) -> str:
    """The other REP-103 frame: a message in the body frame where the world is wanted."""
    return names.BODY_FRAME if frame == names.WORLD_FRAME else names.WORLD_FRAME


def _frame_match(kind: str, field: str, received: str, expected: str) -> str:
    return re.escape(f"{kind} message in the wrong frame: {field} {received!r}, "
                     f"expected {expected!r}")


def test_every_framed_kind_has_a_rep103_frame_and_its_encoders_write_it():
    assert set(names.FRAMES) == {*FRAMED, 'imu', 'position', 'velocity'}
    assert set(names.FRAMES.values()) | set(names.CHILD_FRAMES.values()) == {'map',
                                                                              'base_link'}
    rng = np.random.default_rng(12)
    rate, attitude, sp, wrench = _rate(rng, True), _attitude(rng, True), _setpoint(rng), \
        _wrench(rng)
    written = {
        'odometry': (wire.estimated_state_to_odometry(_estimate(rng)),
                     conv.estimated_state_to_msg(_estimate(rng))),
        'rate setpoint': (wire.rate_setpoint_to_msg(rate), conv.rate_setpoint_to_msg(rate)),
        'attitude setpoint': (wire.attitude_setpoint_to_msg(attitude),
                              conv.attitude_setpoint_to_msg(attitude)),
        'setpoint': (wire.setpoint_to_trajectory(sp), conv.setpoint_to_msg(sp)),
        'wrench': (wire.wrench_to_msg(wrench), conv.wrench_to_msg(wrench)),
    }
    sample = _sample(rng)
    args = (sample.t, sample, _vec(rng), _vec(rng), quat_from_euler(*_euler(rng)), _vec(rng),
            sample.rotor_speeds)
    encoded = wire.SimOutputEncoder().fill(*args)
    typed = conv.SimOutputMessages()
    typed.fill(*args)
    written.update(imu=(encoded[0], typed.imu), position=(encoded[1], typed.position),
                   velocity=(encoded[2], typed.velocity))
    for kind, (data, msg) in written.items():
        assert wire.frame_id(data) == msg.header.frame_id == names.FRAMES[kind], kind
    truth = _typed(encoded[5], Odometry)
    assert (truth.header.frame_id, truth.child_frame_id) == ('map', 'base_link')
    assert _typed(written['odometry'][0], Odometry).child_frame_id == 'base_link'
    assert written['odometry'][1].child_frame_id == 'base_link'


@pytest.mark.parametrize('bad', BAD_FRAMES + ('other',))
@pytest.mark.parametrize('kind', list(FRAMED))
def test_a_message_in_another_frame_is_the_same_error_in_both_decoders(kind, bad):
    decode, convert, build = FRAMED[kind]
    msg = build()
    expected = names.FRAMES[kind]
    bad = _other_frame(expected) if bad == 'other' else bad
    msg.header.frame_id = bad
    _assert_same_error(decode, convert, msg, _frame_match(kind, 'frame_id', bad, expected))


@pytest.mark.parametrize('bad', BAD_FRAMES + ('map',))
def test_odometry_with_another_child_frame_is_the_same_error_in_both_decoders(bad):
    msg = _odometry_msg()
    msg.child_frame_id = bad
    _assert_same_error(wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                       msg, _frame_match('odometry', 'child_frame_id', bad, 'base_link'))
    msg.header.frame_id = 'spoof'  # the header's frame is checked first
    _assert_same_error(wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                       msg, _frame_match('odometry', 'frame_id', 'spoof', 'map'))


def test_the_frame_is_checked_before_the_rest_of_the_message():
    # A spoofed message is named as such even when it is malformed otherwise too.
    rate = _rate_msg()
    rate.header.frame_id = 'spoof'
    rate.position[0] = NAN
    _assert_same_error(wire.rate_setpoint_from_msg, conv.rate_setpoint_from_msg, rate,
                       'wrong frame')
    trajectory = _trajectory()
    trajectory.header.frame_id = 'spoof'
    trajectory.joint_names = ['body']
    _assert_same_error(wire.trajectory_to_setpoint, conv.setpoint_from_msg, trajectory,
                       'wrong frame')
    odometry = _odometry_msg()
    odometry.child_frame_id = 'spoof'
    odometry.pose.pose.orientation.w = NAN
    _assert_same_error(wire.odometry_to_estimated_state, conv.estimated_state_from_msg,
                       odometry, 'child_frame_id')


@pytest.mark.parametrize('which', [0, 1, 2])
@pytest.mark.parametrize('bad', ['spoof', '', 'other'])
def test_sensors_in_another_frame_are_the_same_error_in_both_decoders(which, bad):
    kind = ('imu', 'position', 'velocity')[which]
    messages = _sensor_messages(np.random.default_rng(13))
    expected = names.FRAMES[kind]
    bad = _other_frame(expected) if bad == 'other' else bad
    messages[which].header.frame_id = bad
    data = [serialize_message(msg) for msg in messages]
    match = _frame_match(kind, 'frame_id', bad, expected)
    with pytest.raises(wire.MessageError, match=match) as typed_error:
        conv.sensor_sample_from_msgs(*[_typed(d, type(m)) for d, m in zip(data, messages,
                                                                           strict=True)])
    with pytest.raises(wire.MessageError, match=match) as wire_error:
        wire.sensor_sample_from_msgs(*data)
    assert str(wire_error.value) == str(typed_error.value)
    single = (wire.imu_from_msg, wire.point_from_msg, wire.vector3_from_msg)[which]
    with pytest.raises(wire.MessageError, match=match):
        single(data[which])
    messages[3].header.frame_id = 'spoof'  # rotor speeds have no frame: still the same error
    with pytest.raises(wire.MessageError, match=match):
        wire.sensor_sample_from_msgs(*data[:3], serialize_message(messages[3]))


def test_sensor_frames_are_checked_in_one_order_in_both_decoders():
    messages = _sensor_messages(np.random.default_rng(14))
    for msg in messages[:3]:
        msg.header.frame_id = 'spoof'
    while messages:
        data = [serialize_message(msg) for msg in messages]
        with pytest.raises(wire.MessageError) as typed_error:
            conv.sensor_sample_from_msgs(*[_typed(d, type(m)) for d, m in zip(
                data, messages, strict=True)])
        with pytest.raises(wire.MessageError) as wire_error:
            wire.sensor_sample_from_msgs(*data)
        assert str(wire_error.value) == str(typed_error.value)
        first_bad = next(i for i, m in enumerate(messages[:3]) if m.header.frame_id == 'spoof')
        assert ('imu', 'position', 'velocity')[first_bad] in str(wire_error.value)
        messages[first_bad].header.frame_id = names.FRAMES[('imu', 'position',
                                                            'velocity')[first_bad]]
        if first_bad == 2:
            break
    messages[3].name[0] = 'motor_x'  # the motor names are checked before any frame
    messages[0].header.frame_id = 'spoof'
    data = [serialize_message(msg) for msg in messages]
    with pytest.raises(wire.MessageError, match='motor_1'):
        wire.sensor_sample_from_msgs(*data)
    with pytest.raises(wire.MessageError, match='motor_1'):
        conv.sensor_sample_from_msgs(*[_typed(d, type(m)) for d, m in zip(data, messages,
                                                                           strict=True)])


def test_motor_speeds_and_fault_statuses_have_no_frame_to_check():
    speeds = conv.motor_speeds_to_msg(1.0, [1.0, 2.0, 3.0, 4.0])
    speeds.header.frame_id = 'spoof'
    _assert_decodes_like_conversion(wire.speeds_from_joint_state, conv.motor_speeds_from_msg,
                                    speeds)
    status = _fault_msg()
    status.header.frame_id = 'spoof'
    _assert_decodes_like_conversion(wire.diagnostics_to_fault_estimate,
                                    conv.fault_estimate_from_msg, status)


def test_a_frame_checked_input_keeps_its_bytes_and_drops_another_frame():
    messages = _sensor_messages(np.random.default_rng(15))
    for which, kind in enumerate(('imu', 'position', 'velocity')):
        check = wire.frame_checked(kind)
        data = serialize_message(messages[which])
        assert check(data) is data
        messages[which].header.frame_id = 'spoof'
        with pytest.raises(wire.MessageError,
                           match=_frame_match(kind, 'frame_id', 'spoof', names.FRAMES[kind])):
            check(serialize_message(messages[which]))
        with pytest.raises(wire.MessageError, match='truncated'):
            check(data[:14])
    with pytest.raises(KeyError):
        wire.frame_checked('motor speeds')


def test_tf_prefixed_frames_and_a_changed_table_apply_to_both_paths(monkeypatch):
    assert names.frames_with_prefix('') == (names.FRAMES, names.CHILD_FRAMES)
    frames, children = names.frames_with_prefix('/uav1/')
    assert frames['setpoint'] == 'uav1/map' and frames['imu'] == 'uav1/base_link'
    assert children == {'odometry': 'uav1/base_link'}
    plain = serialize_message(_trajectory())  # built in 'map'
    monkeypatch.setitem(names.FRAMES, 'setpoint', frames['setpoint'])
    match = _frame_match('setpoint', 'frame_id', 'map', 'uav1/map')
    with pytest.raises(wire.MessageError, match=match):
        wire.trajectory_to_setpoint(plain)
    with pytest.raises(wire.MessageError, match=match):
        conv.setpoint_from_msg(_typed(plain, MultiDOFJointTrajectory))
    sp = _setpoint(np.random.default_rng(16))
    assert_wire_bytes(wire.setpoint_to_trajectory(sp), conv.setpoint_to_msg(sp))
    assert wire.frame_id(wire.setpoint_to_trajectory(sp)) == 'uav1/map'
    assert_same(wire.trajectory_to_setpoint(wire.setpoint_to_trajectory(sp)),
                conv.setpoint_from_msg(conv.setpoint_to_msg(sp)))


# --- round trips and malformed bytes --------------------------------------------------------

@pytest.mark.parametrize('seed', SEEDS)
def test_round_trips_equal_the_typed_round_trips(seed):
    rng = np.random.default_rng(seed)
    est, sp, fault, wrench = _estimate(rng), _setpoint(rng), _fault(rng), _wrench(rng)
    rate, attitude = _rate(rng, True), _attitude(rng, False)
    t, speeds = _t(rng), rng.uniform(0, 900, 4)
    pairs = [
        (wire.odometry_to_estimated_state(wire.estimated_state_to_odometry(est)),
         conv.estimated_state_from_msg(conv.estimated_state_to_msg(est))),
        (wire.trajectory_to_setpoint(wire.setpoint_to_trajectory(sp)),
         conv.setpoint_from_msg(conv.setpoint_to_msg(sp))),
        (wire.diagnostics_to_fault_estimate(wire.fault_estimate_to_diagnostics(fault)),
         conv.fault_estimate_from_msg(conv.fault_estimate_to_msg(fault))),
        (wire.wrench_from_msg(wire.wrench_to_msg(wrench)),
         conv.wrench_from_msg(conv.wrench_to_msg(wrench))),
        (wire.rate_setpoint_from_msg(wire.rate_setpoint_to_msg(rate, False)),
         conv.rate_setpoint_from_msg(conv.rate_setpoint_to_msg(rate, False))),
        (wire.attitude_setpoint_from_msg(wire.attitude_setpoint_to_msg(attitude)),
         conv.attitude_setpoint_from_msg(conv.attitude_setpoint_to_msg(attitude))),
        (wire.speeds_from_joint_state(wire.joint_state_from_speeds(t, speeds)),
         conv.motor_speeds_from_msg(conv.motor_speeds_to_msg(t, speeds))),
    ]
    for got, want in pairs:
        assert_same(got, want)
    sample = _sample(rng)
    args = (sample.t, sample, _vec(rng), _vec(rng), quat_from_euler(*_euler(rng)), _vec(rng),
            sample.rotor_speeds)
    imu, position, velocity, motors, _, _ = wire.SimOutputEncoder().fill(*args)
    messages = conv.SimOutputMessages()
    messages.fill(*args)
    assert_same(wire.sensor_sample_from_msgs(imu, position, velocity, motors),
                conv.sensor_sample_from_msgs(messages.imu, messages.position, messages.velocity,
                                             messages.motor_speeds))


def _encoded_messages() -> dict:
    rng = np.random.default_rng(5)
    encoder = wire.SimOutputEncoder()
    imu, position, velocity, motors, clock, _ = encoder.fill(
        1.0, _sample(rng), _vec(rng), _vec(rng), quat_from_euler(*_euler(rng)), _vec(rng),
        rng.uniform(0, 900, 4))
    return {
        wire.odometry_to_estimated_state: wire.estimated_state_to_odometry(_estimate(rng)),
        wire.imu_from_msg: imu, wire.point_from_msg: position,
        wire.vector3_from_msg: velocity, wire.rotor_speeds_from_msg: motors,
        wire.speeds_from_joint_state: wire.joint_state_from_speeds(1.0, [1.0, 2, 3, 4]),
        wire.rate_setpoint_from_msg: wire.rate_setpoint_to_msg(_rate(rng, True)),
        wire.attitude_setpoint_from_msg: wire.attitude_setpoint_to_msg(_attitude(rng, True)),
        wire.trajectory_to_setpoint: wire.setpoint_to_trajectory(_setpoint(rng)),
        wire.diagnostics_to_fault_estimate: wire.fault_estimate_to_diagnostics(_fault(rng)),
        wire.wrench_from_msg: wire.wrench_to_msg(_wrench(rng)),
        wire.stamp_ns: clock,
    }


@pytest.mark.parametrize(('decode', 'data'), list(_encoded_messages().items()),
                         ids=lambda v: getattr(v, '__name__', None))
def test_truncated_or_foreign_bytes_are_an_error(decode, data):
    decode(data)
    for cut in (1, 7, len(data) // 2, len(data) - 3):
        with pytest.raises(wire.MessageError):
            decode(data[:-cut])
    with pytest.raises(wire.MessageError):
        decode(b'\x00\x00' + data[2:])  # big-endian CDR


def test_bytes_of_other_point_types_decode_too():
    # PointStamped and Vector3Stamped share one layout.
    msg = Vector3Stamped()
    msg.header.frame_id = 'map'
    msg.vector.x, msg.vector.y, msg.vector.z = 1.0, 2.0, 3.0
    assert_same(wire.point_from_msg(serialize_message(msg))[1], np.array([1.0, 2.0, 3.0]))
    imu = Imu()
    imu.header.frame_id = 'base_link'
    imu.orientation.w = 0.5
    assert_same(wire.imu_from_msg(serialize_message(imu))[3], np.array([0.5, 0.0, 0.0, 0.0]))
    odom = Odometry()
    odom.header.frame_id, odom.child_frame_id = 'map', 'base_link'
    odom.pose.pose.orientation.w = 1.0
    assert wire.odometry_to_estimated_state(serialize_message(odom)).valid
    assert wire.frame_id(serialize_message(WrenchStamped())) == ''


def test_fault_status_with_extra_keys_matches_the_typed_message():
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.serialization import deserialize_message

    from quadftc_ros import wire
    from quadftc_ros.core.types import FaultEstimate
    from quadftc_ros.nodes import msgs as conv

    fault = FaultEstimate(t=1.23)
    fault.detected[1] = True
    fault.effectiveness[1] = 0.6
    fault.detected_at[1] = 1.2
    extra = (('timing', 'gap 2 steps'), ('timing_skips', '7'))
    data = wire.fault_estimate_to_diagnostics(fault, extra=extra)
    assert deserialize_message(data, DiagnosticArray) == conv.fault_estimate_to_msg(
        fault, extra=extra)
    decoded = wire.diagnostics_to_fault_estimate(data)
    np.testing.assert_array_equal(decoded.effectiveness, fault.effectiveness)
