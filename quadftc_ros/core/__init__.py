"""Functional core: dynamics, sensors, estimation, FDI, control, supervision (no ROS)."""
