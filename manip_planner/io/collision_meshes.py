"""Load a robot's collision meshes for the planner's start-contact decision (METHOD.md section 26).

:func:`load_collision_meshes` reads the URDF's collision geometry (mesh files included)
into a ``pinocchio.GeometryModel``; the planner (``Planner(..., collision_meshes=...)``)
uses it, through :class:`~manip_planner.collision.start_contact.LinkMeshDistance`, to
decide starts whose collision capsules overlap. File I/O, hence at the edge.

The user paths (the node's planning workers, ``manip-plan plan``) load the meshes only when
a start is refused on its capsules: :func:`mesh_retry_planner` turns a planner that raised
:class:`~manip_planner.exceptions.StartInSelfCollisionError` without meshes into the same
planner with them (loading costs 15-20 ms for the UR10, 8 ms for the Panda, about the cost
of a short plan; measured in METHOD.md section 26).

``package://<pkg>/...`` mesh URIs resolve in ``package_dirs`` (default
:func:`default_package_dirs`, the example-robot-data share folder) and then, by pinocchio,
in the folders of the ``ROS_PACKAGE_PATH`` and ``AMENT_PREFIX_PATH`` (``<prefix>/share``)
environment variables, so a ``robot_description`` of a sourced ROS workspace finds its
meshes. Relative mesh paths of a URDF file resolve against its folder.
"""

from __future__ import annotations

import os
from typing import Optional, Sequence, Tuple

import pinocchio as pin

from manip_planner.exceptions import RobotModelError, StartInSelfCollisionError
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path

__all__ = ["load_collision_meshes", "default_package_dirs", "meshes_key", "mesh_retry_planner"]


def default_package_dirs() -> list:
    """Folders that resolve the ``package://example-robot-data/...`` mesh URIs."""
    erd = default_ur10_urdf_path().split(os.sep + "robots" + os.sep)[0]  # .../share/example-robot-data
    return [os.path.dirname(erd)]


def load_collision_meshes(robot: RobotModel, package_dirs: Optional[Sequence[str]] = None) -> pin.GeometryModel:
    """The collision geometry of ``robot``'s URDF (its file, else its XML text).

    Parameters
    ----------
    robot : RobotModel
        Loaded from a URDF file (``robot.urdf_path``) or text (``robot.urdf_xml``, e.g. a
        node's ``robot_description``).
    package_dirs : sequence of str, optional
        Where ``package://`` URIs resolve first (see the module docstring); default
        :func:`default_package_dirs`. The folder of ``robot.urdf_path`` is added.

    Raises
    ------
    RobotModelError
        Without a URDF, or when the meshes cannot be loaded (a mesh file not found).
    """
    path = getattr(robot, "urdf_path", None)
    xml = getattr(robot, "urdf_xml", None)
    dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
    try:
        if path and os.path.isfile(path):
            dirs.append(os.path.dirname(os.path.abspath(path)))
            return pin.buildGeomFromUrdf(robot.pin_model, path, pin.GeometryType.COLLISION, package_dirs=dirs)
        if xml:
            return pin.buildGeomFromUrdfString(robot.pin_model, xml, pin.GeometryType.COLLISION, package_dirs=dirs)
    except (ValueError, RuntimeError, OSError) as exc:
        raise RobotModelError(
            "urdf", path or "<robot_description>", f"collision meshes cannot be loaded: {exc}"
        ) from None
    raise RobotModelError("urdf_path", path, "collision meshes need a robot loaded from a URDF")


def meshes_key(robot: RobotModel) -> tuple:
    """What the collision geometry of ``robot`` depends on (its URDF and model), for caches."""
    return (getattr(robot, "urdf_path", None), hash(getattr(robot, "urdf_xml", None) or ""), robot.pin_model.nq)


def mesh_retry_planner(planner, exc: BaseException, meshes=None) -> Tuple[Optional[object], Optional[str]]:
    """The planner to retry a start refused on its capsules alone with, and a warning.

    Parameters
    ----------
    planner : Planner
        The planner that raised ``exc``.
    exc : BaseException
        What its plan raised.
    meshes : pinocchio.GeometryModel, optional
        The robot's collision geometry when already loaded (loaded here otherwise).

    Returns
    -------
    (Planner or None, str or None)
        ``planner`` with the collision meshes (same robot, settings, lambda_max and checked
        pairs) when ``exc`` is a :class:`StartInSelfCollisionError` decided without meshes
        and the meshes load; None otherwise (re-raise ``exc``: the conservative capsule
        decision). The warning text says why the meshes could not be loaded, else None.
    """
    if not isinstance(exc, StartInSelfCollisionError) or getattr(planner, "collision_meshes", None) is not None:
        return None, None
    if meshes is None:
        try:
            meshes = load_collision_meshes(planner.robot)
        except RobotModelError as err:
            return None, (
                f"{err}; a start whose self-collision capsules overlap is refused without the mesh check "
                "(METHOD.md section 26)"
            )
    return planner.with_collision_meshes(meshes), None
