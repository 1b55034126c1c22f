"""Vehicle state <-> nav_msgs/Odometry, rotor speeds <-> sensor_msgs/JointState."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import Twist
from nav_msgs.msg import Odometry
from sensor_msgs.msg import JointState

from quadftc_ros.core.frames import (
    euler_from_quat,
    euler_rates_from_body_rates,
    quat_from_euler,
    rotation_matrix_from_quat,
)
from quadftc_ros.core.rotors import MOTOR_NAMES
from quadftc_ros.core.types import EstimatedState
from quadftc_ros.nodes.msgs._fields import (
    _array3,
    _covariance36,
    _named_values,
    _quaternion_array,
    _quaternion_msg,
    _vector3,
)
from quadftc_ros.nodes.msgs.stamps import time_from_msg, time_to_msg
from quadftc_ros.wire.errors import MessageError
from quadftc_ros.wire.names import CHILD_FRAMES, FRAMES, require_frame

__all__ = ['motor_speeds_to_msg', 'motor_speeds_from_msg', 'state_to_msg',
           'state_from_msg', 'estimated_state_to_msg', 'estimated_state_from_msg']


def motor_speeds_to_msg(t: float, speeds, names=MOTOR_NAMES) -> JointState:
    """Rotor speeds [rad/s] -> JointState (velocity field, names motor_1..4)."""
    msg = JointState()
    msg.header.stamp = time_to_msg(t)
    msg.name = list(names)
    msg.velocity = [float(v) for v in speeds]
    return msg


def motor_speeds_from_msg(msg: JointState, names=MOTOR_NAMES) -> tuple[float, np.ndarray]:
    """JointState -> (t [s], speeds [rad/s] ordered motor_1..4); MessageError if malformed."""
    table = _named_values(msg, 'velocity', names)
    speeds = np.array([table[name] for name in names], dtype=float)
    if not np.all(np.isfinite(speeds)):
        raise MessageError(f'non-finite motor speed in {speeds}')
    return time_from_msg(msg.header.stamp), speeds


def state_to_msg(t: float, position, velocity_map, quaternion, body_rates,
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
    msg.header.stamp = time_to_msg(t)
    msg.header.frame_id = frame_id
    msg.child_frame_id = child_frame_id
    msg.pose.pose.position.x = float(position[0])
    msg.pose.pose.position.y = float(position[1])
    msg.pose.pose.position.z = float(position[2])
    msg.pose.pose.orientation = _quaternion_msg(quaternion)
    # R^T v as a matrix product, not frames.map_to_body (the closed form SimOutputMessages.fill
    # uses): the two differ in the last bit for most inputs, and wire.encode's /ekf/odom
    # encoder computes this product, to which this builder must stay equal bit for bit.
    rotation = rotation_matrix_from_quat(quaternion)
    velocity_body = rotation.T @ np.asarray(velocity_map, dtype=float)
    msg.twist.twist = Twist(linear=_vector3(velocity_body), angular=_vector3(body_rates))
    if pose_covariance is not None:
        msg.pose.covariance = _covariance36(pose_covariance)
    if twist_covariance is not None:
        msg.twist.covariance = _covariance36(twist_covariance)
    return msg


def state_from_msg(msg: Odometry) -> tuple[float, np.ndarray, np.ndarray, np.ndarray,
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
    return time_from_msg(msg.header.stamp), position, velocity_map, quaternion, rates


def estimated_state_to_msg(est: EstimatedState) -> Odometry:
    """EstimatedState -> /ekf/odom (covariances included)."""
    quaternion = quat_from_euler(*est.euler)
    return state_to_msg(est.t, est.position, est.velocity, quaternion, est.body_rates,
                        pose_covariance=est.pose_covariance,
                        twist_covariance=est.twist_covariance)


def estimated_state_from_msg(msg: Odometry) -> EstimatedState:
    """/ekf/odom -> EstimatedState (valid = False when any field is NaN)."""
    t, position, velocity, quaternion, rates = state_from_msg(msg)
    euler = np.array(euler_from_quat(quaternion))
    euler_rates = euler_rates_from_body_rates(euler[0], euler[1], rates)
    finite = all(np.all(np.isfinite(a)) for a in (position, velocity, quaternion, rates))
    return EstimatedState(
        t=t, position=position, velocity=velocity, euler=euler, euler_rates=euler_rates,
        body_rates=rates,
        pose_covariance=np.array(msg.pose.covariance, dtype=float).reshape(6, 6),
        twist_covariance=np.array(msg.twist.covariance, dtype=float).reshape(6, 6),
        valid=finite)
