"""Kinematics: the robot model, its limits, frames, manipulability and IK."""
