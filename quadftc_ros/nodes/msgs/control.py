"""Controller outputs <-> messages: wrench, rate/attitude/position setpoints.

Size: four message kinds (wrench, rate, attitude and position setpoints), each a builder
and a checking reader.
"""

from __future__ import annotations

import numpy as np
from geometry_msgs.msg import Transform, Twist, Vector3, WrenchStamped
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import MultiDOFJointTrajectory, MultiDOFJointTrajectoryPoint

from quadftc_ros.core.frames import euler_from_quat, quat_from_euler
from quadftc_ros.core.types import AttitudeSetpoint, RateSetpoint, Setpoint, Wrench
from quadftc_ros.nodes.msgs._fields import (
    _array3,
    _named_values,
    _quaternion_array,
    _quaternion_msg,
    _require_finite,
    _vector3,
)
from quadftc_ros.nodes.msgs.stamps import time_from_msg, time_to_msg
from quadftc_ros.wire.errors import MessageError
from quadftc_ros.wire.names import FRAMES, require_frame

__all__ = ['RATE_SETPOINT_NAMES', 'THRUST_DIRECTION_NAMES', 'ATTITUDE_SETPOINT_NAMES',
           'SETPOINT_JOINTS', 'wrench_to_msg', 'wrench_from_msg',
           'rate_setpoint_to_msg', 'rate_setpoint_from_msg', 'attitude_setpoint_to_msg',
           'attitude_setpoint_from_msg', 'setpoint_to_msg', 'setpoint_from_msg']


RATE_SETPOINT_NAMES = ('roll_rate', 'pitch_rate', 'yaw_rate', 'thrust', 'motors_armed',
                       'yaw_enabled')


THRUST_DIRECTION_NAMES = ('thrust_dir_x', 'thrust_dir_y', 'thrust_dir_z')


ATTITUDE_SETPOINT_NAMES = ('roll', 'pitch', 'yaw', 'thrust', 'motors_armed', 'yaw_enabled')


SETPOINT_JOINTS = ('base_link', 'flags/motors_armed', 'flags/yaw_enabled')


def wrench_to_msg(wrench: Wrench, frame_id: str | None = None) -> WrenchStamped:
    """Wrench -> WrenchStamped: force.z = u_z [N], torque = (u_phi, u_theta, u_psi) [N m].

    frame_id: None = FRAMES['wrench'] (base_link).
    """
    msg = WrenchStamped()
    msg.header.stamp = time_to_msg(wrench.t)
    msg.header.frame_id = FRAMES['wrench'] if frame_id is None else frame_id
    msg.wrench.force.z = float(wrench.thrust)
    msg.wrench.torque = _vector3(wrench.torque)
    return msg


def wrench_from_msg(msg: WrenchStamped) -> Wrench:
    """WrenchStamped -> Wrench; MessageError in a frame other than base_link, on a NaN/inf."""
    require_frame('wrench', msg.header.frame_id)
    thrust, torque = float(msg.wrench.force.z), _array3(msg.wrench.torque)
    _require_finite('wrench', thrust, torque)
    return Wrench(t=time_from_msg(msg.header.stamp), thrust=thrust, torque=torque)


def _setpoint_joint_state(t: float, frame_id: str, names, axes, thrust: float, armed: bool,
                          yaw_enabled: bool, direction=None) -> JointState:
    """The named-array layout both inner setpoints share: 3 axes, thrust, armed, yaw flag.

    The wanted thrust direction [map], when given, rides along as three more names
    ``thrust_dir_x/y/z`` (the three-rotor law steers by it, core/complete_loss.py).
    """
    msg = JointState()
    msg.header.stamp = time_to_msg(t)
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
    sp = RateSetpoint(t=time_from_msg(msg.header.stamp),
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
    sp = AttitudeSetpoint(t=time_from_msg(msg.header.stamp),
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


def setpoint_to_msg(sp: Setpoint) -> MultiDOFJointTrajectory:
    """Setpoint -> MultiDOFJointTrajectory with one point.

    Joint `base_link`: transform = position [m, map] and yaw (as a rotation about z),
    velocity (linear [m/s], angular.z = yaw rate [rad/s]), acceleration [m/s^2]. Two flag
    joints, `flags/motors_armed` and `flags/yaw_enabled`, carry 1.0/0.0 in translation.x.
    """
    msg = MultiDOFJointTrajectory()
    msg.header.stamp = time_to_msg(sp.t)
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


def setpoint_from_msg(msg: MultiDOFJointTrajectory) -> Setpoint:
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
    return Setpoint(t=time_from_msg(msg.header.stamp), position=position,
                    velocity=linear, acceleration=accel, yaw=yaw, yaw_rate=yaw_rate,
                    motors_armed=flags.get('flags/motors_armed', True),
                    yaw_enabled=flags.get('flags/yaw_enabled', True))
