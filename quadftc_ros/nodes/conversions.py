"""Message <-> core-type conversions, the only place where message fields meet numpy.

Stamps are exact: sim time t [s] <-> builtin_interfaces/Time via integer nanoseconds, so that
a lockstep step index k = round(t / Ts) survives the round trip.

Frames: builders write, and readers require, the frames of quadftc_ros/wire/names.py
(``FRAMES``, ``CHILD_FRAMES``: REP-103 ``map`` and ``base_link``), the same table the wire
codec uses; a message in another frame is a MessageError (names.frame_error) checked before
anything else in it.
"""

from __future__ import annotations

import math

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import (
    PointStamped,
    Quaternion,
    Transform,
    Twist,
    Vector3,
    Vector3Stamped,
    WrenchStamped,
)
from nav_msgs.msg import Odometry
from sensor_msgs.msg import Imu, JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quadftc_ros.core.frames import (
    body_rates_from_euler_rates,
    euler_from_quat,
    euler_rates_from_body_rates,
    map_to_body,
    quat_from_euler,
    rotation_matrix_from_quat,
)
from quadftc_ros.core.rotors import MOTOR_NAMES
from quadftc_ros.core.types import (
    AttitudeSetpoint,
    EstimatedState,
    FaultEstimate,
    RateSetpoint,
    SensorSample,
    Setpoint,
    Wrench,
)
from quadftc_ros.wire.errors import MessageError
from quadftc_ros.wire.names import CHILD_FRAMES, FRAMES, require_frame

__all__ = [
    'stamp_from_time', 'time_from_stamp', 'step_from_stamp',
    'joint_state_from_speeds', 'speeds_from_joint_state', 'odometry_from_state',
    'state_from_odometry', 'estimated_state_to_odometry', 'odometry_to_estimated_state',
    'imu_from_sample', 'point_stamped', 'vector3_stamped', 'sensor_sample_from_msgs',
    'wrench_to_msg', 'wrench_from_msg', 'rate_setpoint_to_msg', 'rate_setpoint_from_msg',
    'attitude_setpoint_to_msg', 'attitude_setpoint_from_msg', 'setpoint_to_trajectory',
    'trajectory_to_setpoint', 'fault_estimate_to_diagnostics',
    'diagnostics_to_fault_estimate', 'MessageError',
]

NANOSECONDS_PER_SECOND = 1_000_000_000
RATE_SETPOINT_NAMES = ('roll_rate', 'pitch_rate', 'yaw_rate', 'thrust', 'motors_armed',
                       'yaw_enabled')
THRUST_DIRECTION_NAMES = ('thrust_dir_x', 'thrust_dir_y', 'thrust_dir_z')
ATTITUDE_SETPOINT_NAMES = ('roll', 'pitch', 'yaw', 'thrust', 'motors_armed', 'yaw_enabled')
SETPOINT_JOINTS = ('base_link', 'flags/motors_armed', 'flags/yaw_enabled')


# --- time -----------------------------------------------------------------------------------

def stamp_from_time(t: float) -> Time:
    """Sim time [s] -> builtin_interfaces/Time, rounded to the nearest nanosecond."""
    total_ns = int(round(t * NANOSECONDS_PER_SECOND))
    return Time(sec=total_ns // NANOSECONDS_PER_SECOND,
                nanosec=total_ns % NANOSECONDS_PER_SECOND)


def time_from_stamp(stamp: Time) -> float:
    """builtin_interfaces/Time -> sim time [s]."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_nanoseconds(stamp: Time) -> int:
    """builtin_interfaces/Time -> integer nanoseconds."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def step_from_stamp(stamp: Time, period: float) -> int:
    """Header stamp -> lockstep step index, computed in integer nanoseconds (exact)."""
    period_ns = int(round(period * NANOSECONDS_PER_SECOND))
    total_ns = stamp_nanoseconds(stamp)
    return (total_ns + period_ns // 2) // period_ns


# --- small helpers --------------------------------------------------------------------------

def _quaternion_msg(q) -> Quaternion:
    return Quaternion(w=float(q[0]), x=float(q[1]), y=float(q[2]), z=float(q[3]))


def _quaternion_array(msg: Quaternion) -> np.ndarray:
    return np.array([msg.w, msg.x, msg.y, msg.z])


def _vector3(v) -> Vector3:
    return Vector3(x=float(v[0]), y=float(v[1]), z=float(v[2]))


def _array3(msg) -> np.ndarray:
    return np.array([msg.x, msg.y, msg.z])


def _covariance36(matrix) -> list[float]:
    matrix = np.asarray(matrix, dtype=float).reshape(6, 6)
    return [float(v) for v in matrix.ravel()]


def _require_finite(what: str, *values) -> None:
    """MessageError unless every number in ``values`` (scalars or arrays) is finite."""
    for value in values:
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise MessageError(f'non-finite {what}: {value}')


def _named_values(msg: JointState, field_name: str, names) -> dict[str, float]:
    values = getattr(msg, field_name)
    if len(values) != len(msg.name):
        raise MessageError(f'{field_name} has {len(values)} entries for {len(msg.name)} names')
    table = dict(zip(msg.name, values, strict=True))
    missing = [name for name in names if name not in table]
    if missing:
        raise MessageError(f'missing joint names {missing} (got {list(msg.name)})')
    return table


# --- motor speeds ---------------------------------------------------------------------------

def joint_state_from_speeds(t: float, speeds, names=MOTOR_NAMES) -> JointState:
    """Rotor speeds [rad/s] -> JointState (velocity field, names motor_1..4)."""
    msg = JointState()
    msg.header.stamp = stamp_from_time(t)
    msg.name = list(names)
    msg.velocity = [float(v) for v in speeds]
    return msg


def speeds_from_joint_state(msg: JointState, names=MOTOR_NAMES) -> tuple[float, np.ndarray]:
    """JointState -> (t [s], speeds [rad/s] ordered motor_1..4); MessageError if malformed."""
    table = _named_values(msg, 'velocity', names)
    speeds = np.array([table[name] for name in names], dtype=float)
    if not np.all(np.isfinite(speeds)):
        raise MessageError(f'non-finite motor speed in {speeds}')
    return time_from_stamp(msg.header.stamp), speeds


# --- odometry -------------------------------------------------------------------------------

def odometry_from_state(t: float, position, velocity_map, quaternion, body_rates,
                        frame_id: str | None = None, child_frame_id: str | None = None,
                        pose_covariance=None, twist_covariance=None) -> Odometry:
    """State -> nav_msgs/Odometry: pose in ``frame_id``, twist in ``child_frame_id`` (body).

    Args:
        t: stamp [s].
        position: [m, map].
        velocity_map: [m/s, map] (rotated into the body frame, as nav_msgs requires).
        quaternion: [w, x, y, z] body -> map.
        body_rates: [rad/s, FLU].
        frame_id: pose frame (None: FRAMES['odometry'], map).
        child_frame_id: twist frame, the body (None: CHILD_FRAMES['odometry'], base_link).
        pose_covariance: 6x6 or None.
        twist_covariance: 6x6 or None.

    """
    frame_id = FRAMES['odometry'] if frame_id is None else frame_id
    child_frame_id = CHILD_FRAMES['odometry'] if child_frame_id is None else child_frame_id
    msg = Odometry()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(position[0])
    msg.pose.pose.position.y = float(position[1])
    msg.pose.pose.position.z = float(position[2])
    msg.pose.pose.orientation = _quaternion_msg(quaternion)
    rotation = rotation_matrix_from_quat(quaternion)
    velocity_body = rotation.T @ np.asarray(velocity_map, dtype=float)
    msg.twist.twist = Twist(linear=_vector3(velocity_body), angular=_vector3(body_rates))
    if pose_covariance is not None:
        msg.pose.covariance = _covariance36(pose_covariance)
    if twist_covariance is not None:
        msg.twist.covariance = _covariance36(twist_covariance)
    return msg


def state_from_odometry(msg: Odometry) -> tuple[float, np.ndarray, np.ndarray, np.ndarray,
                                                np.ndarray]:
    """Odometry -> (t [s], position [m, map], velocity [m/s, map], quaternion, rates [rad/s]).

    Raises:
        MessageError: frame_id not map, child_frame_id not base_link (FRAMES, CHILD_FRAMES),
            a zero or non-finite orientation quaternion.

    """
    require_frame('odometry', msg.header.frame_id)
    require_frame('odometry', msg.child_frame_id, 'child_frame_id')
    pose = msg.pose.pose
    position = np.array([pose.position.x, pose.position.y, pose.position.z])
    quaternion = _quaternion_array(pose.orientation)
    norm = float(np.linalg.norm(quaternion))
    if not math.isfinite(norm) or norm < 1e-9:
        raise MessageError(f'invalid orientation quaternion {quaternion}')
    quaternion = quaternion / norm
    rotation = rotation_matrix_from_quat(quaternion)
    velocity_map = rotation @ _array3(msg.twist.twist.linear)
    rates = _array3(msg.twist.twist.angular)
    return time_from_stamp(msg.header.stamp), position, velocity_map, quaternion, rates


def estimated_state_to_odometry(est: EstimatedState) -> Odometry:
    """EstimatedState -> /ekf/odom (covariances included)."""
    quaternion = quat_from_euler(*est.euler)
    return odometry_from_state(est.t, est.position, est.velocity, quaternion, est.body_rates,
                               pose_covariance=est.pose_covariance,
                               twist_covariance=est.twist_covariance)


def odometry_to_estimated_state(msg: Odometry) -> EstimatedState:
    """/ekf/odom -> EstimatedState (valid = False when any field is NaN)."""
    t, position, velocity, quaternion, rates = state_from_odometry(msg)
    euler = np.array(euler_from_quat(quaternion))
    euler_rates = euler_rates_from_body_rates(euler[0], euler[1], rates)
    finite = all(np.all(np.isfinite(a)) for a in (position, velocity, quaternion, rates))
    return EstimatedState(
        t=t, position=position, velocity=velocity, euler=euler, euler_rates=euler_rates,
        body_rates=rates,
        pose_covariance=np.array(msg.pose.covariance, dtype=float).reshape(6, 6),
        twist_covariance=np.array(msg.twist.covariance, dtype=float).reshape(6, 6),
        valid=finite)


# --- sensors --------------------------------------------------------------------------------

def imu_from_sample(sample: SensorSample, gyro_variance: float = 0.0,
                    accel_variance: float = 0.0, attitude_variance: float = 0.0,
                    frame_id: str | None = None) -> Imu:
    """SensorSample -> sensor_msgs/Imu (orientation = attitude measurement), diag covariances.

    frame_id: None = FRAMES['imu'] (base_link).
    """
    msg = Imu()
    msg.header.stamp = stamp_from_time(sample.t)
    msg.header.frame_id = FRAMES['imu'] if frame_id is None else frame_id
    msg.orientation = _quaternion_msg(sample.attitude)
    msg.angular_velocity = _vector3(sample.gyro)
    msg.linear_acceleration = _vector3(sample.accel)
    msg.orientation_covariance = [float(attitude_variance), 0.0, 0.0, 0.0,
                                  float(attitude_variance), 0.0, 0.0, 0.0,
                                  float(attitude_variance)]
    msg.angular_velocity_covariance = [float(gyro_variance), 0.0, 0.0, 0.0,
                                       float(gyro_variance), 0.0, 0.0, 0.0,
                                       float(gyro_variance)]
    msg.linear_acceleration_covariance = [float(accel_variance), 0.0, 0.0, 0.0,
                                          float(accel_variance), 0.0, 0.0, 0.0,
                                          float(accel_variance)]
    return msg


def point_stamped(t: float, xyz, frame_id: str | None = None) -> PointStamped:
    """Position [m] -> PointStamped (frame_id None: FRAMES['position'], map)."""
    msg = PointStamped()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = FRAMES['position'] if frame_id is None else frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def vector3_stamped(t: float, vector, frame_id: str | None = None) -> Vector3Stamped:
    """3-vector -> Vector3Stamped (frame_id None: FRAMES['velocity'], map)."""
    msg = Vector3Stamped()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = FRAMES['velocity'] if frame_id is None else frame_id
    msg.vector = _vector3(vector)
    return msg


def sensor_sample_from_msgs(imu: Imu, position: PointStamped, velocity: Vector3Stamped,
                            motor_speeds: JointState) -> SensorSample:
    """The sim's four sensor messages of one step -> SensorSample.

    NaNs are kept for the EKF to reject; a wrong motor name set raises MessageError, and so
    does a frame other than FRAMES' for the imu, then the position, then the velocity (the
    order the wire decoder finds them in).
    """
    _, speeds = speeds_from_joint_state(motor_speeds) if all(
        math.isfinite(v) for v in motor_speeds.velocity) else (
        0.0, np.array(list(motor_speeds.velocity), dtype=float))
    require_frame('imu', imu.header.frame_id)
    require_frame('position', position.header.frame_id)
    require_frame('velocity', velocity.header.frame_id)
    return SensorSample(
        t=time_from_stamp(imu.header.stamp),
        gyro=_array3(imu.angular_velocity),
        accel=_array3(imu.linear_acceleration),
        attitude=_quaternion_array(imu.orientation),
        position=np.array([position.point.x, position.point.y, position.point.z]),
        velocity=_array3(velocity.vector),
        rotor_speeds=speeds,
    )


# --- wrench ---------------------------------------------------------------------------------

def wrench_to_msg(wrench: Wrench, frame_id: str | None = None) -> WrenchStamped:
    """Wrench -> WrenchStamped: force.z = u_z [N], torque = (u_phi, u_theta, u_psi) [N m].

    frame_id: None = FRAMES['wrench'] (base_link).
    """
    msg = WrenchStamped()
    msg.header.stamp = stamp_from_time(wrench.t)
    msg.header.frame_id = FRAMES['wrench'] if frame_id is None else frame_id
    msg.wrench.force.z = float(wrench.thrust)
    msg.wrench.torque = _vector3(wrench.torque)
    return msg


def wrench_from_msg(msg: WrenchStamped) -> Wrench:
    """WrenchStamped -> Wrench; MessageError in a frame other than base_link, on a NaN/inf."""
    require_frame('wrench', msg.header.frame_id)
    thrust, torque = float(msg.wrench.force.z), _array3(msg.wrench.torque)
    _require_finite('wrench', thrust, torque)
    return Wrench(t=time_from_stamp(msg.header.stamp), thrust=thrust, torque=torque)


# --- setpoints ------------------------------------------------------------------------------

def _setpoint_joint_state(t: float, frame_id: str, names, axes, thrust: float, armed: bool,
                          yaw_enabled: bool, direction=None) -> JointState:
    """The named-array layout both inner setpoints share: 3 axes, thrust, armed, yaw flag.

    The wanted thrust direction [map], when given, rides along as three more names
    ``thrust_dir_x/y/z`` (the three-rotor law steers by it, core/complete_loss.py).
    """
    msg = JointState()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = frame_id
    extra_names, extra = ((), []) if direction is None else \
        (THRUST_DIRECTION_NAMES, [float(v) for v in direction])
    msg.name = [*names, *extra_names]
    msg.position = [float(axes[0]), float(axes[1]), float(axes[2]), float(thrust),
                    1.0 if armed else 0.0, 1.0 if yaw_enabled else 0.0, *extra]
    return msg


def rate_setpoint_to_msg(sp: RateSetpoint, armed: bool = True) -> JointState:
    """RateSetpoint -> JointState (names roll_rate, pitch_rate, yaw_rate, thrust, flags)."""
    return _setpoint_joint_state(sp.t, FRAMES['rate setpoint'], RATE_SETPOINT_NAMES,
                                 sp.body_rates, sp.thrust, armed, sp.yaw_enabled,
                                 sp.thrust_direction)


def rate_setpoint_from_msg(msg: JointState) -> tuple[RateSetpoint, bool]:
    """JointState -> (RateSetpoint, motors_armed).

    MessageError in a frame other than base_link (FRAMES['rate setpoint']), on missing
    names or a NaN/inf.
    """
    require_frame('rate setpoint', msg.header.frame_id)
    table = _named_values(msg, 'position', RATE_SETPOINT_NAMES[:4])
    _require_finite('rate setpoint', [table[name] for name in RATE_SETPOINT_NAMES[:4]])
    sp = RateSetpoint(t=time_from_stamp(msg.header.stamp),
                      body_rates=np.array([table['roll_rate'], table['pitch_rate'],
                                           table['yaw_rate']]),
                      thrust=float(table['thrust']),
                      yaw_enabled=bool(table.get('yaw_enabled', 1.0) > 0.5),
                      thrust_direction=_thrust_direction(table))
    return sp, bool(table.get('motors_armed', 1.0) > 0.5)


def _thrust_direction(table: dict[str, float]) -> np.ndarray | None:
    """The optional thrust_dir_x/y/z entries as a unit vector [map], or None."""
    if not all(name in table for name in THRUST_DIRECTION_NAMES):
        return None
    direction = np.array([table[name] for name in THRUST_DIRECTION_NAMES], dtype=float)
    norm = float(np.linalg.norm(direction))
    if not np.all(np.isfinite(direction)) or norm < 1e-9:
        raise MessageError(f'thrust direction must be a finite non-zero vector, got {direction}')
    return direction / norm


def attitude_setpoint_to_msg(sp: AttitudeSetpoint, armed: bool = True) -> JointState:
    """AttitudeSetpoint -> JointState (names roll, pitch, yaw, thrust, flags; velocity = ff)."""
    msg = _setpoint_joint_state(sp.t, FRAMES['attitude setpoint'], ATTITUDE_SETPOINT_NAMES,
                                sp.euler, sp.thrust, armed, sp.yaw_enabled,
                                sp.thrust_direction)
    feed_forward = [float(v) for v in sp.euler_rates_ff]
    msg.velocity = feed_forward + [0.0] * (len(msg.name) - len(feed_forward))
    return msg


def attitude_setpoint_from_msg(msg: JointState) -> tuple[AttitudeSetpoint, bool]:
    """JointState -> (AttitudeSetpoint, motors_armed).

    MessageError in a frame other than map (FRAMES['attitude setpoint']), on missing names
    or a NaN/inf.
    """
    require_frame('attitude setpoint', msg.header.frame_id)
    table = _named_values(msg, 'position', ATTITUDE_SETPOINT_NAMES[:4])
    feed_forward = np.zeros(3)
    if len(msg.velocity) == len(msg.name):
        rates = dict(zip(msg.name, msg.velocity, strict=True))
        feed_forward = np.array([rates.get('roll', 0.0), rates.get('pitch', 0.0),
                                 rates.get('yaw', 0.0)])
    _require_finite('attitude setpoint',
                    [table[name] for name in ATTITUDE_SETPOINT_NAMES[:4]], feed_forward)
    sp = AttitudeSetpoint(t=time_from_stamp(msg.header.stamp),
                          euler=np.array([table['roll'], table['pitch'], table['yaw']]),
                          thrust=float(table['thrust']), euler_rates_ff=feed_forward,
                          yaw_enabled=bool(table.get('yaw_enabled', 1.0) > 0.5),
                          thrust_direction=_thrust_direction(table))
    return sp, bool(table.get('motors_armed', 1.0) > 0.5)


def _flag_transform(value: bool) -> Transform:
    transform = Transform()
    transform.translation.x = 1.0 if value else 0.0
    transform.rotation.w = 1.0
    return transform


def setpoint_to_trajectory(sp: Setpoint) -> MultiDOFJointTrajectory:
    """Setpoint -> MultiDOFJointTrajectory with one point.

    Joint `base_link`: transform = position [m, map] and yaw (as a rotation about z),
    velocity (linear [m/s], angular.z = yaw rate [rad/s]), acceleration [m/s^2]. Two flag
    joints, `flags/motors_armed` and `flags/yaw_enabled`, carry 1.0/0.0 in translation.x.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = stamp_from_time(sp.t)
    msg.header.frame_id = FRAMES['setpoint']
    msg.joint_names = list(SETPOINT_JOINTS)
    point = MultiDOFJointTrajectoryPoint()
    pose = Transform()
    pose.translation.x, pose.translation.y, pose.translation.z = (float(v) for v in
                                                                  sp.position)
    pose.rotation = _quaternion_msg(quat_from_euler(0.0, 0.0, sp.yaw))
    velocity = Twist(linear=_vector3(sp.velocity), angular=Vector3(z=float(sp.yaw_rate)))
    acceleration = Twist(linear=_vector3(sp.acceleration))
    point.transforms = [pose, _flag_transform(sp.motors_armed),
                        _flag_transform(sp.yaw_enabled)]
    point.velocities = [velocity, Twist(), Twist()]
    point.accelerations = [acceleration, Twist(), Twist()]
    msg.points = [point]
    return msg


def trajectory_to_setpoint(msg: MultiDOFJointTrajectory) -> Setpoint:
    """MultiDOFJointTrajectory (first point) -> Setpoint.

    MessageError in a frame other than map (FRAMES['setpoint']), or if malformed.
    """
    require_frame('setpoint', msg.header.frame_id)
    if not msg.points or not msg.joint_names or msg.joint_names[0] != 'base_link':
        raise MessageError('setpoint needs at least one point and joint base_link first')
    point = msg.points[0]
    if not point.transforms:
        raise MessageError('setpoint point has no transform')
    pose = point.transforms[0]
    flags = {name: point.transforms[i].translation.x > 0.5
             for i, name in enumerate(msg.joint_names) if i < len(point.transforms)}
    velocity = point.velocities[0] if point.velocities else Twist()
    acceleration = point.accelerations[0] if point.accelerations else Twist()
    _, _, yaw = euler_from_quat(_quaternion_array(pose.rotation))
    position = _array3(pose.translation)
    linear = _array3(velocity.linear)
    accel = _array3(acceleration.linear)
    yaw_rate = float(velocity.angular.z)
    _require_finite('setpoint position', position)
    _require_finite('setpoint velocity, acceleration or heading', linear, accel, yaw, yaw_rate)
    return Setpoint(t=time_from_stamp(msg.header.stamp), position=position,
                    velocity=linear, acceleration=accel, yaw=yaw, yaw_rate=yaw_rate,
                    motors_armed=flags.get('flags/motors_armed', True),
                    yaw_enabled=flags.get('flags/yaw_enabled', True))


# --- fault status ---------------------------------------------------------------------------

def fault_estimate_to_diagnostics(fault: FaultEstimate, hardware_id: str = 'quadftc_fdi',
                                  extra: tuple[tuple[str, str], ...] = ()) -> DiagnosticArray:
    """FaultEstimate -> DiagnosticArray, one status per motor (GRAPH.md, Fixed).

    Level: OK when healthy, WARN when a fault is detected with loss below 50 %, ERROR above
    (the vehicle must give up yaw). Keys: effectiveness, estimated_loss, detected_at (only
    once detected, sim seconds), then the ``extra`` (key, value) pairs (the FDI's input
    timing) in every status.
    """
    msg = DiagnosticArray()
    msg.header.stamp = stamp_from_time(fault.t)
    for index, name in enumerate(MOTOR_NAMES):
        status = DiagnosticStatus()
        status.name = name
        status.hardware_id = hardware_id
        effectiveness = float(fault.effectiveness[index])
        loss = 1.0 - effectiveness
        if not fault.detected[index]:
            status.level = DiagnosticStatus.OK
            status.message = 'healthy'
        elif loss <= 0.5:
            status.level = DiagnosticStatus.WARN
            status.message = f'partial thrust loss {100.0 * loss:.1f} %'
        else:
            status.level = DiagnosticStatus.ERROR
            status.message = f'severe thrust loss {100.0 * loss:.1f} %'
        status.values = [KeyValue(key='effectiveness', value=f'{effectiveness:.6f}'),
                         KeyValue(key='estimated_loss', value=f'{loss:.6f}')]
        if fault.detected[index] and math.isfinite(float(fault.detected_at[index])):
            status.values.append(KeyValue(key='detected_at',
                                          value=f'{float(fault.detected_at[index]):.6f}'))
        status.values.extend(KeyValue(key=key, value=value) for key, value in extra)
        msg.status.append(status)
    return msg


def _finite_value(values: dict[str, str], key: str, status_name: str,
                  default: str | None = None) -> float:
    """A KeyValue's value as a finite float, or MessageError naming the status and key."""
    text = values.get(key, default)
    try:
        value = float(text)
    except (TypeError, ValueError) as error:
        raise MessageError(f'bad {key} for {status_name}: {text!r}') from error
    if not math.isfinite(value):
        raise MessageError(f'non-finite {key} for {status_name}')
    return value


def diagnostics_to_fault_estimate(msg: DiagnosticArray) -> FaultEstimate:
    """/fdi/status -> FaultEstimate (statuses matched by name; unknown names ignored)."""
    fault = FaultEstimate(t=time_from_stamp(msg.header.stamp))
    found = 0
    for status in msg.status:
        if status.name not in MOTOR_NAMES:
            continue
        index = MOTOR_NAMES.index(status.name)
        values = {kv.key: kv.value for kv in status.values}
        effectiveness = _finite_value(values, 'effectiveness', status.name, default='1.0')
        fault.effectiveness[index] = min(1.0, max(0.0, effectiveness))
        fault.detected[index] = status.level != DiagnosticStatus.OK
        if 'detected_at' in values:
            fault.detected_at[index] = _finite_value(values, 'detected_at', status.name)
        found += 1
    if found != len(MOTOR_NAMES):
        raise MessageError(f'/fdi/status carries {found} of {len(MOTOR_NAMES)} motors')
    return fault


# Euler-rate helpers re-exported for nodes that need them with the conversions.
__all__ += ['body_rates_from_euler_rates', 'euler_rates_from_body_rates']


# --- recording (owner: recording) -----------------------------------------------------------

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


__all__ += ['qos_to_profile_dict', 'qos_from_profile_dict']


# --- sim ------------------------------------------------------------------------------------

def key_values_to_diagnostics(t: float, name: str, level: int, message: str,
                              values: dict, hardware_id: str = '') -> DiagnosticArray:
    """One DiagnosticStatus holding ``values`` as KeyValues (floats written with repr)."""
    status = DiagnosticStatus(level=bytes([int(level)]), name=name, message=message,
                              hardware_id=hardware_id or name)
    status.values = [KeyValue(key=str(key), value=repr(value) if isinstance(value, float)
                              else str(value)) for key, value in values.items()]
    msg = DiagnosticArray()
    msg.header.stamp = stamp_from_time(t)
    msg.status = [status]
    return msg


def diagnostics_to_key_values(msg: DiagnosticArray, name: str) -> dict[str, str]:
    """The KeyValues of the status called ``name`` (empty dict when absent)."""
    for status in msg.status:
        if status.name == name:
            return {kv.key: kv.value for kv in status.values}
    return {}


def image_from_array(t: float, pixels, frame_id: str = 'camera'):
    """2-D uint8 array (row 0 = image top) -> sensor_msgs/Image, encoding mono8."""
    from sensor_msgs.msg import Image

    pixels = np.ascontiguousarray(pixels, dtype=np.uint8)
    if pixels.ndim != 2:
        raise MessageError(f'mono8 image needs a 2-D array, got shape {pixels.shape}')
    msg = Image()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = frame_id
    msg.height, msg.width = (int(v) for v in pixels.shape)
    msg.encoding = 'mono8'
    msg.is_bigendian = 0
    msg.step = msg.width
    msg.data = pixels.tobytes()
    return msg


def array_from_image(msg) -> np.ndarray:
    """sensor_msgs/Image (mono8) -> 2-D uint8 array (height x width)."""
    if msg.encoding != 'mono8':
        raise MessageError(f'expected mono8, got {msg.encoding!r}')
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8)
    if data.size != msg.step * msg.height:
        raise MessageError(f'image data has {data.size} bytes for {msg.height} x {msg.step}')
    return data.reshape(msg.height, msg.step)[:, :msg.width].copy()


def camera_info_from_intrinsics(t: float, width: int, height: int, fx: float, fy: float,
                                cx: float, cy: float, frame_id: str = 'camera'):
    """Pinhole intrinsics [pixels] -> sensor_msgs/CameraInfo (plumb_bob, no distortion)."""
    from sensor_msgs.msg import CameraInfo

    msg = CameraInfo()
    msg.header.stamp = stamp_from_time(t)
    msg.header.frame_id = frame_id
    msg.width, msg.height = int(width), int(height)
    msg.distortion_model = 'plumb_bob'
    msg.d = [0.0] * 5
    msg.k = [float(fx), 0.0, float(cx), 0.0, float(fy), float(cy), 0.0, 0.0, 1.0]
    msg.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
    msg.p = [float(fx), 0.0, float(cx), 0.0, 0.0, float(fy), float(cy), 0.0, 0.0, 0.0, 1.0,
             0.0]
    return msg


__all__ += ['key_values_to_diagnostics', 'diagnostics_to_key_values', 'image_from_array',
            'array_from_image', 'camera_info_from_intrinsics']


# --- supervisor (owner: supervisor) ---------------------------------------------------------

def camera_model_from_info(msg):
    """sensor_msgs/CameraInfo -> core CameraModel (pinhole K; mounting of docs/simulator.md)."""
    from quadftc_ros.core.landing_site import CameraModel

    if len(msg.k) != 9 or not all(math.isfinite(float(v)) for v in msg.k):
        raise MessageError('camera_info K must be 9 finite numbers')
    model = CameraModel.from_k(msg.width, msg.height, msg.k)
    try:
        model.validate()
    except ValueError as error:
        raise MessageError(str(error)) from error
    return model


def mode_to_msg(text: str):
    """'MODE: reason' -> std_msgs/String (/aela/mode)."""
    from std_msgs.msg import String

    return String(data=str(text))


def aela_markers(t: float, *, site=None, site_radius: float = 0.0, path=None,
                 candidates=(), mode: str = '', frame_id: str = 'map'):
    """Supervisor state -> visualization_msgs/MarkerArray for /aela/markers.

    Markers (namespace 'aela'): id 0 the chosen site (a flat cylinder whose radius is the
    required clearance [m]; DELETE when there is none), id 1 the planned path (LINE_STRIP
    through ``path`` N x 3 [m, map]), id 2 the tracked candidates (SPHERE_LIST), id 3 the
    mode as text above the site.
    """
    from geometry_msgs.msg import Point
    from std_msgs.msg import ColorRGBA
    from visualization_msgs.msg import Marker, MarkerArray

    stamp = stamp_from_time(t)

    def marker(mid: int, kind: int) -> Marker:
        m = Marker()
        m.header.stamp = stamp
        m.header.frame_id = frame_id
        m.ns = 'aela'
        m.id = mid
        m.type = kind
        m.action = Marker.ADD
        m.pose.orientation.w = 1.0
        return m

    out = MarkerArray()
    site_marker = marker(0, Marker.CYLINDER)
    if site is None:
        site_marker.action = Marker.DELETE
    else:
        site_marker.pose.position = Point(x=float(site[0]), y=float(site[1]),
                                          z=float(site[2]) + 0.01)
        diameter = 2.0 * max(float(site_radius), 0.05)
        site_marker.scale = Vector3(x=diameter, y=diameter, z=0.02)
        site_marker.color = ColorRGBA(r=0.1, g=0.9, b=0.2, a=0.6)
    out.markers.append(site_marker)
    line = marker(1, Marker.LINE_STRIP)
    line.scale.x = 0.05
    line.color = ColorRGBA(r=0.2, g=0.4, b=1.0, a=1.0)
    if path is not None and len(path) >= 2:
        line.points = [Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in path]
    else:
        line.action = Marker.DELETE
    out.markers.append(line)
    spheres = marker(2, Marker.SPHERE_LIST)
    spheres.scale = Vector3(x=0.3, y=0.3, z=0.3)
    spheres.color = ColorRGBA(r=1.0, g=0.8, b=0.1, a=0.8)
    spheres.points = [Point(x=float(c[0]), y=float(c[1]), z=float(c[2])) for c in candidates]
    if not spheres.points:
        spheres.action = Marker.DELETE
    out.markers.append(spheres)
    text = marker(3, Marker.TEXT_VIEW_FACING)
    text.text = mode
    text.scale.z = 0.5
    text.color = ColorRGBA(r=1.0, g=1.0, b=1.0, a=1.0)
    if site is not None:
        text.pose.position = Point(x=float(site[0]), y=float(site[1]), z=float(site[2]) + 2.0)
    out.markers.append(text)
    return out


__all__ += ['camera_model_from_info', 'mode_to_msg', 'aela_markers']


# --- sim (per-step fast path, owner: sim) ---------------------------------------------------

class SimOutputMessages:
    """The sim's per-step messages, allocated once and refilled in place every step.

    Building a message costs 5-25 us in rclpy (constructors re-check every field); setting the
    scalar fields of an existing one costs ~2 us. Publishing serialises at once, so a message
    can be refilled right after it was published. The fields follow imu_from_sample,
    point_stamped, vector3_stamped, joint_state_from_speeds and odometry_from_state exactly.
    """

    def __init__(self, gyro_variance: float = 0.0, accel_variance: float = 0.0,
                 attitude_variance: float = 0.0) -> None:
        """Allocate the messages; the IMU covariances are fixed here (diagonal variances)."""
        from rosgraph_msgs.msg import Clock

        self.imu = imu_from_sample(SensorSample(0.0, np.zeros(3), np.zeros(3),
                                                np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3),
                                                np.zeros(3), np.zeros(4)),
                                   gyro_variance, accel_variance, attitude_variance)
        self.position = point_stamped(0.0, np.zeros(3))
        self.velocity = vector3_stamped(0.0, np.zeros(3))
        self.motor_speeds = joint_state_from_speeds(0.0, np.zeros(4))
        self.clock = Clock()
        self.ground_truth = odometry_from_state(0.0, np.zeros(3), np.zeros(3),
                                                np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3))

    def fill(self, t: float, sample: SensorSample, position, velocity, quaternion,
             body_rates, rotor_speeds) -> None:
        """Refill every message for sim time t [s].

        Args:
            t: stamp [s].
            sample: the step's sensor sample (imu, position, velocity messages).
            position: true position [m, map].
            velocity: true velocity [m/s, map] (rotated into base_link for the twist).
            quaternion: true attitude [w, x, y, z], body -> map.
            body_rates: true body rates [rad/s, FLU].
            rotor_speeds: true rotor speeds [rad/s].

        """
        total_ns = int(round(t * NANOSECONDS_PER_SECOND))
        sec, nanosec = total_ns // NANOSECONDS_PER_SECOND, total_ns % NANOSECONDS_PER_SECOND
        for header in (self.imu.header, self.position.header, self.velocity.header,
                       self.motor_speeds.header, self.ground_truth.header):
            header.stamp.sec, header.stamp.nanosec = sec, nanosec
        self.clock.clock.sec, self.clock.clock.nanosec = sec, nanosec
        _set3(self.imu.angular_velocity, sample.gyro)
        _set3(self.imu.linear_acceleration, sample.accel)
        _set_quaternion(self.imu.orientation, sample.attitude)
        _set3(self.position.point, sample.position)
        _set3(self.velocity.vector, sample.velocity)
        self.motor_speeds.velocity = [float(v) for v in rotor_speeds]
        pose = self.ground_truth.pose.pose
        _set3(pose.position, position)
        _set_quaternion(pose.orientation, quaternion)
        twist = self.ground_truth.twist.twist
        twist.linear.x, twist.linear.y, twist.linear.z = map_to_body(quaternion, velocity)
        _set3(twist.angular, body_rates)


def _set3(msg, values) -> None:
    msg.x, msg.y, msg.z = (float(v) for v in values)


def _set_quaternion(msg, q) -> None:
    msg.w, msg.x, msg.y, msg.z = (float(v) for v in q)


__all__ += ['SimOutputMessages']
