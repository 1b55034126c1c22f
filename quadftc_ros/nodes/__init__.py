"""Thin rclpy nodes, one per executable: parameters in, messages in, core call, messages out."""
