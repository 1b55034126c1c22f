"""quadftc_ros: fault-tolerant control and emergency landing of a quadcopter on ROS 2."""

__version__ = '0.1.0'
