"""The joint names of the setpoint messages (the same tuples as nodes/conversions.py)."""

from __future__ import annotations

from quadftc_ros.core.rotors import MOTOR_NAMES

__all__ = ['MOTOR_NAMES', 'RATE_SETPOINT_NAMES', 'THRUST_DIRECTION_NAMES',
           'ATTITUDE_SETPOINT_NAMES', 'SETPOINT_JOINTS']

RATE_SETPOINT_NAMES = ('roll_rate', 'pitch_rate', 'yaw_rate', 'thrust', 'motors_armed',
                       'yaw_enabled')
THRUST_DIRECTION_NAMES = ('thrust_dir_x', 'thrust_dir_y', 'thrust_dir_z')
ATTITUDE_SETPOINT_NAMES = ('roll', 'pitch', 'yaw', 'thrust', 'motors_armed', 'yaw_enabled')
SETPOINT_JOINTS = ('base_link', 'flags/motors_armed', 'flags/yaw_enabled')
