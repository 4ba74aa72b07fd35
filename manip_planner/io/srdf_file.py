"""Read an SRDF (MoveIt's semantic robot description) for the self-collision pairs.

``load_srdf(path, robot)`` returns the SRDF text that
:class:`~manip_planner.planner.Planner` (``srdf_xml``) and
:func:`~manip_planner.collision.self_collision.self_collision_pairs` take. ``path = ""`` selects
the SRDF shipped for the robot (by ``robot.name``):

=========  ==================================================================
robot      SRDF
=========  ==================================================================
``ur10``   ``config/ur10.srdf`` of this package, generated from the UR10's
           collision meshes by ``python -m manip_planner.cli.mesh_check srdf ur10``
           (MoveIt setup assistant's rule, 10000 samples). The UR5 SRDF of
           example-robot-data (same link names) disables forearm-wrist_2 and
           forearm-wrist_3, whose UR10 meshes touch in 0.8 % and 5.7 % of random
           configurations (5000 samples): a folded wrist would go unchecked.
``panda``  ``panda_description/srdf/panda.srdf`` of the installed
           ``example-robot-data`` wheel (Franka's MoveIt configuration)
=========  ==================================================================

A robot without a shipped SRDF gets ``None`` (the planner then checks every
non-adjacent pair except those in contact at the zero configuration or always in
contact, see :mod:`manip_planner.collision.self_collision`). ``path = "none"`` also gives
``None``: no SRDF.
"""

from __future__ import annotations

import os
from typing import Optional

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["load_srdf", "shipped_srdf_path", "SHIPPED_SRDF"]

#: robot name -> ("config", file in this package's config folder) or
#: ("example-robot-data", path inside its ``robots`` folder).
SHIPPED_SRDF = {
    "ur10": ("config", "ur10.srdf"),
    "panda": ("example-robot-data", "panda_description", "srdf", "panda.srdf"),
}


def shipped_srdf_path(robot: RobotModel) -> Optional[str]:
    """Path of the SRDF shipped for ``robot`` (by ``robot.name``), or None."""
    from manip_planner.io.joint_limits_file import _candidate_dirs
    from manip_planner.kinematics.robot_data import example_robot_data_path

    entry = SHIPPED_SRDF.get(getattr(robot, "name", ""))
    if entry is None:
        return None
    if entry[0] == "config":
        for d in _candidate_dirs():
            path = os.path.join(d, entry[1])
            if os.path.isfile(path):
                return path
        return None
    try:
        return example_robot_data_path(robot.name, *entry[1:])
    except InvalidInputError:
        return None


def load_srdf(path: Optional[str], robot: RobotModel) -> Optional[str]:
    """The SRDF text at ``path``; ``""`` or ``None`` = the shipped default, ``"none"`` = no SRDF.

    Raises
    ------
    InvalidInputError
        Field ``srdf``: unreadable file or not an SRDF document (no ``<robot>`` element).
    """
    if path is not None and str(path).strip().lower() == "none":
        return None
    if not path:
        path = shipped_srdf_path(robot)
        if path is None:
            return None
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read()
    except OSError as exc:
        raise InvalidInputError("srdf", path, f"cannot be read: {exc.strerror or exc}") from None
    except UnicodeDecodeError:
        raise InvalidInputError("srdf", path, "is not a text file") from None
    if "<robot" not in text:
        raise InvalidInputError("srdf", path, "not an SRDF document (no <robot> element)")
    return text


def srdf_path_for(path: Optional[str], robot: RobotModel) -> Optional[str]:
    """The file :func:`load_srdf` would read for ``path`` (None for no SRDF)."""
    if path is not None and str(path).strip().lower() == "none":
        return None
    return os.path.abspath(path) if path else shipped_srdf_path(robot)
