"""The sim's per-step messages, allocated once and refilled in place (fast path)."""

from __future__ import annotations

import numpy as np

from quadftc_ros.core.frames import map_to_body
from quadftc_ros.core.types import SensorSample
from quadftc_ros.nodes.msgs.sensors import imu_to_msg, position_to_msg, velocity_to_msg
from quadftc_ros.nodes.msgs.stamps import NANOSECONDS_PER_SECOND
from quadftc_ros.nodes.msgs.state import motor_speeds_to_msg, state_to_msg

__all__ = ['SimOutputMessages']


class SimOutputMessages:
    """The sim's per-step messages, allocated once and refilled in place every step.

    Building a message costs 5-25 us in rclpy (constructors re-check every field); setting the
    scalar fields of an existing one costs ~2 us. Publishing serialises at once, so a message
    can be refilled right after it was published. The fields follow imu_to_msg,
    position_to_msg, velocity_to_msg, motor_speeds_to_msg and state_to_msg exactly.
    """

    def __init__(self, gyro_variance: float = 0.0, accel_variance: float = 0.0,
                 attitude_variance: float = 0.0) -> None:
        """Allocate the messages; the IMU covariances are fixed here (diagonal variances)."""
        from rosgraph_msgs.msg import Clock

        self.imu = imu_to_msg(SensorSample(0.0, np.zeros(3), np.zeros(3),
                                           np.array([1.0, 0.0, 0.0, 0.0]), np.zeros(3),
                                           np.zeros(3), np.zeros(4)),
                              gyro_variance, accel_variance, attitude_variance)
        self.position = position_to_msg(0.0, np.zeros(3))
        self.velocity = velocity_to_msg(0.0, np.zeros(3))
        self.motor_speeds = motor_speeds_to_msg(0.0, np.zeros(4))
        self.clock = Clock()
        self.ground_truth = state_to_msg(0.0, np.zeros(3), np.zeros(3),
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
