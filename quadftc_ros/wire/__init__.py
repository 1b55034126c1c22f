"""Hand-written CDR codec for the graph's per-step messages (no rclpy, no message types).

Why: on the hot path most of a node's per-message CPU went into rclpy's typed conversion
(message constructors re-checking every field, C <-> Python conversion, then Fast-CDR).
With ``raw=True`` subscriptions and ``publisher.publish(bytes)`` a node sees the CDR bytes
instead, and these functions turn them into the core types and back directly with
precompiled ``struct.Struct`` objects and constant byte templates: a few microseconds per
message instead of tens.

Contract: each function here has a typed counterpart in nodes/msgs/ and agrees with it
exactly (the codec kept the conversions' former names; nodes/msgs/__init__.py maps them). A
decoder returns what the conversion returns for ``deserialize_message(data)``, with the
same checks (MessageError, the same class, which nodes/msgs imports from here). An encoder
returns the bytes a typed publisher of the conversion's message puts on the wire (checked
over DDS: equal for all thirteen kinds). rclpy's own ``serialize_message`` differs from
those only where it does not write: its alignment padding is uninitialised heap memory, and
its length is Fast-CDR's upper estimate (a few bytes of trailing slack on messages with
float64 sequences, JointState and the like).

Frames: every message whose frame the graph defines carries the one of names.FRAMES /
CHILD_FRAMES (REP-103 ``map``, ``base_link``), which the encoders write and both decoder
sets require; a message in another frame is a MessageError (names.frame_error), checked
before the rest of the message. ``frame_checked(kind)`` does that check alone for a node
that keeps a message's bytes for later.

Layout rules (XCDR1 = plain CDR, little-endian, as rmw_fastrtps writes it):

* The message starts with the encapsulation header ``00 01 00 00`` (CDR_LE, options 0).
  All alignment is relative to the byte after it: a field of size n (1, 4 or 8) starts at
  an absolute offset p with (p - 4) % n == 0; the padding bytes are zeros here.
* Structures are their fields in order, with no alignment of their own; a
  builtin_interfaces/Time is int32 sec + uint32 nanosec; a std_msgs/Header is the stamp
  and then frame_id, so the stamp always sits at bytes 4..12 (``stamp_ns`` reads it there,
  for rosgraph_msgs/Clock too) and frame_id's length at byte 12.
* A string is a uint32 length counting the terminating NUL, the UTF-8 bytes, the NUL. A
  reader keeps the text up to the first NUL and decodes with replacement, as rclpy does.
* A sequence (T[]) is a uint32 count and then its elements; a float64 block after a count
  is 8-aligned only when it is not empty. A fixed array (T[N]) has no count.
* Geometry messages are float64 only, so after the header's strings every one of them is
  a single contiguous float64 block from the next 8-aligned offset: nav_msgs/Odometry is
  85 float64 (position 3, orientation x y z w, covariance 36, linear 3, angular 3,
  covariance 36), sensor_msgs/Imu 37, PointStamped/Vector3Stamped 3, WrenchStamped 6.
  Decoders read them with one unpack at a computed offset; encoders join the constant
  parts (built once) with the packed values.
* The known name sets of JointState (motor_1..4, the setpoint names) and of the
  trajectory's joints are matched against their precomputed encoding string by string
  (so padding a sender left dirty does not matter) before falling back to a generic parse.

Node authors: decoders take the ``bytes`` a raw subscription delivers; encoders return
``bytes`` for ``publisher.publish``. ``SimOutputEncoder`` is the one object to build once
(it holds the IMU covariances and the constant parts of the six sim messages); everything
else is a plain function (its layouts are cached per frame and name set).
"""

from __future__ import annotations

from quadftc_ros.wire.cdr import (
    ENCAPSULATION,
    CdrReader,
    CdrWriter,
    FixedLayout,
    decode_string,
    encode_string,
    padding,
)
from quadftc_ros.wire.decode import (
    attitude_setpoint_from_msg,
    diagnostics_to_fault_estimate,
    diagnostics_to_key_values,
    frame_checked,
    frame_id,
    imu_from_msg,
    odometry_to_estimated_state,
    point_from_msg,
    rate_setpoint_from_msg,
    rotor_speeds_from_msg,
    sensor_sample_from_msgs,
    speeds_from_joint_state,
    stamp_ns,
    step_from_stamp_ns,
    trajectory_to_setpoint,
    vector3_from_msg,
    wrench_from_msg,
)
from quadftc_ros.wire.encode import (
    SimOutputEncoder,
    attitude_setpoint_to_msg,
    estimated_state_to_odometry,
    fault_estimate_to_diagnostics,
    joint_state_from_speeds,
    key_values_to_diagnostics,
    rate_setpoint_to_msg,
    setpoint_to_trajectory,
    wrench_to_msg,
)
from quadftc_ros.wire.errors import MessageError
from quadftc_ros.wire.names import (
    ATTITUDE_SETPOINT_NAMES,
    BODY_FRAME,
    CHILD_FRAMES,
    FRAMES,
    MOTOR_NAMES,
    RATE_SETPOINT_NAMES,
    SETPOINT_JOINTS,
    THRUST_DIRECTION_NAMES,
    WORLD_FRAME,
    frame_error,
    frames_with_prefix,
    require_frame,
)

__all__ = [
    # errors, names and frames
    'MessageError', 'MOTOR_NAMES', 'RATE_SETPOINT_NAMES', 'THRUST_DIRECTION_NAMES',
    'ATTITUDE_SETPOINT_NAMES', 'SETPOINT_JOINTS', 'WORLD_FRAME', 'BODY_FRAME', 'FRAMES',
    'CHILD_FRAMES', 'frames_with_prefix', 'frame_error', 'require_frame',
    # CDR primitives
    'ENCAPSULATION', 'CdrReader', 'CdrWriter', 'FixedLayout', 'padding', 'encode_string',
    'decode_string',
    # stamps and frames
    'stamp_ns', 'step_from_stamp_ns', 'frame_id', 'frame_checked',
    # decoders
    'odometry_to_estimated_state', 'imu_from_msg', 'point_from_msg', 'vector3_from_msg',
    'rotor_speeds_from_msg', 'sensor_sample_from_msgs', 'speeds_from_joint_state',
    'rate_setpoint_from_msg', 'attitude_setpoint_from_msg', 'trajectory_to_setpoint',
    'diagnostics_to_fault_estimate', 'diagnostics_to_key_values', 'wrench_from_msg',
    # encoders
    'estimated_state_to_odometry', 'joint_state_from_speeds', 'wrench_to_msg',
    'rate_setpoint_to_msg', 'attitude_setpoint_to_msg', 'setpoint_to_trajectory',
    'fault_estimate_to_diagnostics', 'key_values_to_diagnostics', 'SimOutputEncoder',
]
