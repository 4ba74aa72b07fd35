"""Load a robot's collision meshes for the planner's start-contact decision (METHOD.md section 26).

:func:`load_collision_meshes` reads the URDF's collision geometry (mesh files included)
into a ``pinocchio.GeometryModel``; the planner (``Planner(..., collision_meshes=...)``)
uses it, through :class:`~manip_planner.collision.start_contact.LinkMeshDistance`, to
decide starts whose collision capsules overlap. File I/O, hence at the edge.
"""

from __future__ import annotations

import os
from typing import Optional, Sequence

import pinocchio as pin

from manip_planner.exceptions import RobotModelError
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path

__all__ = ["load_collision_meshes", "default_package_dirs"]


def default_package_dirs() -> list:
    """Folders that resolve the ``package://example-robot-data/...`` mesh URIs."""
    erd = default_ur10_urdf_path().split(os.sep + "robots" + os.sep)[0]  # .../share/example-robot-data
    return [os.path.dirname(erd)]


def load_collision_meshes(robot: RobotModel, package_dirs: Optional[Sequence[str]] = None) -> pin.GeometryModel:
    """The collision geometry of ``robot``'s URDF file.

    Parameters
    ----------
    robot : RobotModel
        Loaded from a URDF file (``robot.urdf_path``).
    package_dirs : sequence of str, optional
        Where ``package://`` URIs resolve; default :func:`default_package_dirs`.

    Raises
    ------
    RobotModelError
        Without a URDF file, or when the meshes cannot be loaded.
    """
    path = getattr(robot, "urdf_path", None)
    if not path or not os.path.isfile(path):
        raise RobotModelError("urdf_path", path, "collision meshes need a robot loaded from a URDF file")
    dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
    try:
        return pin.buildGeomFromUrdf(robot.pin_model, path, pin.GeometryType.COLLISION, package_dirs=dirs)
    except (ValueError, RuntimeError) as exc:
        raise RobotModelError("urdf", path, f"collision meshes cannot be loaded: {exc}") from None
