"""An independent self-collision check on the URDF's collision meshes (pinocchio GeometryModel + coal).

It shares nothing with the planner's collision model (capsules derived from the URDF):
it loads the URDF's own ``<collision>`` meshes with ``pinocchio.buildGeomFromUrdf``,
takes every pair of links, removes the pairs an SRDF's ``disable_collisions`` lists
(MoveIt's convention: adjacent links and pairs that can never touch) and pairs of the
same link, and asks coal (FCL's successor, through ``pinocchio.computeCollisions``)
whether any pair intersects. Used by the random benchmark to check the plans, and to
draw problems whose start and goal configurations are free of self-collision.

SRDFs: given explicitly, or for the shipped robots the example-robot-data ones
(``panda_description/srdf/panda.srdf``; for the UR10 ``ur_description/srdf/ur5.srdf``,
whose link names match). Without an SRDF only pairs of links joined by a joint are
removed.

Joints the planner does not move (e.g. the Panda's fingers) are held where
:meth:`RobotModel.from_urdf_string` locks them by default: 0 clamped to their limits.
"""

from __future__ import annotations

import os
from typing import List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from ..exceptions import RobotModelError
from ..robot_model import RobotModel

__all__ = ["MeshCollisionChecker", "default_srdf_path"]


def _example_robot_data_dir() -> Optional[str]:
    """The ``share`` folder holding example-robot-data, or None."""
    from ..robot_model import default_ur10_urdf_path

    try:
        urdf = default_ur10_urdf_path()
    except RobotModelError:
        return None
    # .../share/example-robot-data/robots/ur_description/urdf/ur10_robot.urdf
    return os.path.abspath(os.path.join(os.path.dirname(urdf), *([os.pardir] * 4)))


def default_srdf_path(robot: RobotModel) -> Optional[str]:
    """The example-robot-data SRDF of a shipped robot ("ur10", "panda"), or None."""
    share = _example_robot_data_dir()
    if share is None:
        return None
    rel = {
        "ur10": ("ur_description", "srdf", "ur5.srdf"),
        "panda": ("panda_description", "srdf", "panda.srdf"),
    }.get(getattr(robot, "name", ""))
    if rel is None:
        return None
    path = os.path.join(share, "example-robot-data", "robots", *rel)
    return path if os.path.isfile(path) else None


class MeshCollisionChecker:
    """Self-collision of an arm's collision meshes.

    Parameters
    ----------
    robot : RobotModel
        Must come from a URDF file (its meshes are loaded relative to it and through
        ``package://`` URIs resolved in ``package_dirs``).
    srdf_path : str, optional
        SRDF whose ``disable_collisions`` pairs are not checked; default
        :func:`default_srdf_path`. ``""`` = none.
    package_dirs : sequence of str, optional
        Folders in which ``package://`` URIs are resolved; default the folder holding
        example-robot-data and the URDF's own folder.

    Attributes
    ----------
    pairs : list of (str, str)
        The link pairs checked.
    """

    def __init__(self, robot: RobotModel, srdf_path: Optional[str] = None, package_dirs: Sequence[str] = None):
        if robot.urdf_path is None:
            raise RobotModelError("urdf", None, "the mesh check needs a robot loaded from a URDF file")
        dirs = list(package_dirs) if package_dirs is not None else []
        if package_dirs is None:
            share = _example_robot_data_dir()
            if share is not None:
                dirs.append(share)
            dirs.append(os.path.dirname(robot.urdf_path))
        self.robot = robot
        self.model = pin.buildModelFromUrdf(robot.urdf_path)
        try:
            self.geom = pin.buildGeomFromUrdf(
                self.model, robot.urdf_path, pin.GeometryType.COLLISION, package_dirs=dirs
            )
        except (ValueError, RuntimeError) as exc:
            raise RobotModelError("urdf", robot.urdf_path, f"collision meshes cannot be loaded: {exc}") from None
        self.geom.addAllCollisionPairs()
        srdf = default_srdf_path(robot) if srdf_path is None else srdf_path
        self.srdf_path = srdf or None
        if self.srdf_path:
            pin.removeCollisionPairs(self.model, self.geom, self.srdf_path)
        keep = []
        for cp in self.geom.collisionPairs:
            a, b = self.geom.geometryObjects[cp.first], self.geom.geometryObjects[cp.second]
            if a.parentJoint == b.parentJoint or self._adjacent(a.parentJoint, b.parentJoint):
                continue
            keep.append(cp)
        self.geom.removeAllCollisionPairs()
        for cp in keep:
            self.geom.addCollisionPair(cp)
        self.pairs: List[Tuple[str, str]] = [
            (self._link(cp.first), self._link(cp.second)) for cp in self.geom.collisionPairs
        ]
        self._data = self.model.createData()
        self._gdata = pin.GeometryData(self.geom)
        # Map of the planned joints into the full model's configuration.
        q_ref = np.clip(pin.neutral(self.model), self.model.lowerPositionLimit, self.model.upperPositionLimit)
        self._q_ref = q_ref
        self._idx = np.array([self.model.joints[self.model.getJointId(name)].idx_q for name in robot.joint_names])

    def _adjacent(self, ja: int, jb: int) -> bool:
        """Links moved by consecutive joints in the tree (always touching at the joint)."""
        if self.srdf_path:
            return False
        parents = self.model.parents
        return parents[ja] == jb or parents[jb] == ja

    def _link(self, geom_index: int) -> str:
        obj = self.geom.geometryObjects[geom_index]
        frame = self.model.frames[obj.parentFrame].name if obj.parentFrame < len(self.model.frames) else obj.name
        return frame

    def full_configuration(self, q: np.ndarray) -> np.ndarray:
        """The full model's configuration for planned joints ``q`` (rad), shape (model.nq,)."""
        full = self._q_ref.copy()
        full[self._idx] = np.asarray(q, dtype=float)
        return full

    def colliding_pairs(self, q: np.ndarray) -> List[Tuple[str, str]]:
        """Link pairs whose meshes intersect at the planned joint positions ``q``."""
        pin.computeCollisions(self.model, self._data, self.geom, self._gdata, self.full_configuration(q), False)
        return [self.pairs[k] for k, r in enumerate(self._gdata.collisionResults) if r.isCollision()]

    def in_collision(self, q: np.ndarray) -> bool:
        """True when any checked pair intersects at ``q``."""
        return bool(
            pin.computeCollisions(self.model, self._data, self.geom, self._gdata, self.full_configuration(q), True)
        )

    def first_collision(self, times, positions) -> Optional[str]:
        """The first sample in self-collision, as "link_a-link_b at t = ... s", or None.

        Parameters
        ----------
        times : array_like
            Shape (K,), s.
        positions : array_like
            Shape (K, n), rad.
        """
        for t, q in zip(np.asarray(times, dtype=float), np.asarray(positions, dtype=float)):
            if self.in_collision(q):
                a, b = self.colliding_pairs(q)[0]
                return f"{a}-{b} at t = {t:.3f} s"
        return None

    def __repr__(self) -> str:
        return f"MeshCollisionChecker({self.robot.name!r}, {len(self.pairs)} pairs, srdf={self.srdf_path!r})"
