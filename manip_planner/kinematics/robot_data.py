"""Where example-robot-data's robot descriptions are installed (the default UR10 and Panda).

Environment lookups and path checks only; the files are read by
:meth:`manip_planner.kinematics.robot_model.RobotModel.from_urdf_file`.
"""

from __future__ import annotations

import os
from typing import Optional

from manip_planner.exceptions import RobotModelError

__all__ = ["default_ur10_urdf_path", "default_panda_urdf_path", "example_robot_data_path"]


def _example_robot_data_in_ros_prefixes(*parts: str) -> Optional[str]:
    """``robots/<parts>`` of example-robot-data installed as a ROS / CMake package, or None.

    Looked up, in order, in ``$EXAMPLE_ROBOT_DATA_MODEL_DIR`` (example-robot-data's own
    variable: its ``robots`` folder), then ``<prefix>/share/example-robot-data/robots`` of
    every prefix of ``AMENT_PREFIX_PATH`` and ``CMAKE_PREFIX_PATH`` (a sourced ROS 2
    workspace, a Debian ``ros-<distro>-example-robot-data``, a conda env) and
    ``/opt/ros/$ROS_DISTRO``. Environment variables only: no ROS import.
    """
    roots = [os.environ.get("EXAMPLE_ROBOT_DATA_MODEL_DIR", "")]
    prefixes = []
    for var in ("AMENT_PREFIX_PATH", "CMAKE_PREFIX_PATH"):
        prefixes += [p for p in os.environ.get(var, "").split(os.pathsep) if p]
    if os.environ.get("ROS_DISTRO"):
        prefixes.append(os.path.join("/opt/ros", os.environ["ROS_DISTRO"]))
    roots += [os.path.join(p, "share", "example-robot-data", "robots") for p in prefixes]
    for root in roots:
        path = os.path.join(root, *parts) if root else ""
        if path and os.path.isfile(path):
            return path
    return None


def example_robot_data_path(robot: str, *parts: str) -> str:
    """``robots/<parts>`` of example-robot-data: a ROS / CMake install first, else the PyPI wheel."""
    import site
    import sys

    found = _example_robot_data_in_ros_prefixes(*parts)
    if found is not None:
        return found
    rel = os.path.join("cmeel.prefix", "share", "example-robot-data", "robots", *parts)
    candidates = list(site.getsitepackages()) + [p for p in sys.path if p]
    for base in candidates:
        path = os.path.join(base, rel)
        if os.path.isfile(path):
            return path
    raise RobotModelError("robot", robot, f"the example-robot-data package ({robot} URDF) is not installed")


def default_ur10_urdf_path() -> str:
    """Path of example-robot-data's UR10 URDF (ROS install or PyPI wheel); RobotModelError when absent."""
    return example_robot_data_path("ur10", "ur_description", "urdf", "ur10_robot.urdf")


def default_panda_urdf_path() -> str:
    """Path of example-robot-data's Panda URDF (ROS install or PyPI wheel); RobotModelError when absent."""
    return example_robot_data_path("panda", "panda_description", "urdf", "panda.urdf")
