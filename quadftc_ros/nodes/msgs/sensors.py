"""SensorSample <-> the sim's sensor messages (Imu, PointStamped, Vector3Stamped, JointState)."""

from __future__ import annotations

import math

import numpy as np
from geometry_msgs.msg import PointStamped, Vector3Stamped
from sensor_msgs.msg import Imu, JointState

from quadftc_ros.core.types import SensorSample
from quadftc_ros.nodes.msgs._fields import _array3, _quaternion_array, _quaternion_msg, _vector3
from quadftc_ros.nodes.msgs.stamps import time_from_msg, time_to_msg
from quadftc_ros.nodes.msgs.state import motor_speeds_from_msg
from quadftc_ros.wire.names import FRAMES, require_frame

__all__ = ['imu_to_msg', 'position_to_msg', 'velocity_to_msg', 'sensor_sample_from_msgs']


def imu_to_msg(sample: SensorSample, gyro_variance: float = 0.0,
               accel_variance: float = 0.0, attitude_variance: float = 0.0,
               frame_id: str | None = None) -> Imu:
    """SensorSample -> sensor_msgs/Imu (orientation = attitude measurement), diag covariances.

    frame_id: None = FRAMES['imu'] (base_link).
    """
    msg = Imu()
    msg.header.stamp = time_to_msg(sample.t)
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


def position_to_msg(t: float, xyz, frame_id: str | None = None) -> PointStamped:
    """Position [m] -> PointStamped (frame_id None: FRAMES['position'], map)."""
    msg = PointStamped()
    msg.header.stamp = time_to_msg(t)
    msg.header.frame_id = FRAMES['position'] if frame_id is None else frame_id
    msg.point.x, msg.point.y, msg.point.z = (float(v) for v in xyz)
    return msg


def velocity_to_msg(t: float, vector, frame_id: str | None = None) -> Vector3Stamped:
    """3-vector -> Vector3Stamped (frame_id None: FRAMES['velocity'], map)."""
    msg = Vector3Stamped()
    msg.header.stamp = time_to_msg(t)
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
    _, speeds = motor_speeds_from_msg(motor_speeds) if all(
        math.isfinite(v) for v in motor_speeds.velocity) else (
        0.0, np.array(list(motor_speeds.velocity), dtype=float))
    require_frame('imu', imu.header.frame_id)
    require_frame('position', position.header.frame_id)
    require_frame('velocity', velocity.header.frame_id)
    return SensorSample(
        t=time_from_msg(imu.header.stamp),
        gyro=_array3(imu.angular_velocity),
        accel=_array3(imu.linear_acceleration),
        attitude=_quaternion_array(imu.orientation),
        position=np.array([position.point.x, position.point.y, position.point.z]),
        velocity=_array3(velocity.vector),
        rotor_speeds=speeds,
    )
