"""The `quadftc run` machinery: scenarios, isolated ROS environments, node processes."""
