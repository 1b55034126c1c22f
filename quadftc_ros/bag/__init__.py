"""MCAP bags in the rosbag2 layout: writer, truncation-tolerant reader, recovery (no rclpy)."""

from quadftc_ros.bag.msgdefs import full_definition, normalize_type_name, type_hash
from quadftc_ros.bag.reader import (
    BagMessage,
    BagReader,
    BagReadError,
    TopicInfo,
    recover,
    rosbag2_directory,
)
from quadftc_ros.bag.writer import (
    BagSummary,
    BagWriter,
    BagWriterError,
    bag_file_path,
    qos_profile,
    qos_profiles_yaml,
)

__all__ = ['BagMessage', 'BagReadError', 'BagReader', 'BagSummary', 'BagWriter',
           'BagWriterError', 'TopicInfo', 'bag_file_path', 'full_definition',
           'normalize_type_name', 'qos_profile', 'qos_profiles_yaml', 'recover',
           'rosbag2_directory', 'type_hash']
