"""A start whose capsules touch, decided on the collision meshes (METHOD.md section 26).

The self-collision capsules contain the links' collision meshes (section 15), so capsules
apart implies meshes apart, but not the converse: a start where two capsules overlap may
have its meshes millimetres apart (measured on the random benchmark: 0-24 mm for the UR10's
forearm and wrist_3). Such a start used to be refused. When the planner is given the
robot's collision geometry (a ``pinocchio.GeometryModel`` with its coal meshes, loaded at
the edge: the core reads no files), the capsule verdict is only a filter:

* :func:`decide_start`: a checked capsule pair that overlaps at the start is looked up on
  the meshes of its two links (exact coal distance); if the meshes touch (distance <= 0),
  or no geometry was given, the start is refused as before
  (:class:`~manip_planner.exceptions.StartInSelfCollisionError`); otherwise the link pair
  is a *start contact*.
* :func:`self_clearance_along`: the self-clearance of a trajectory, the rule the plan's
  result and the feasibility rounds use. For a start-contact link pair, a sample where one
  of its capsule pairs overlaps is judged by the exact mesh distance of the two links
  instead; every other pair and sample keeps the capsule distance. A plan is
  self-collision-free when this clearance is >= 0.

The optimizer is unchanged: its hinges on the capsule distance push the start pair apart
from the first state on. The exactness replaces the capsules' conservatism only where the
capsules cannot decide, and only for the pairs in contact at the start.
"""

from __future__ import annotations

import math
from typing import Dict, FrozenSet, Optional, Tuple

import numpy as np

from manip_planner.exceptions import InvalidInputError, StartInSelfCollisionError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["LinkMeshDistance", "StartContacts", "decide_start", "self_clearance_along"]


class LinkMeshDistance:
    """Exact distances between the collision geometries of two links (coal, via pinocchio).

    Parameters
    ----------
    robot : RobotModel
    geometry : pinocchio.GeometryModel
        The robot's collision geometry (e.g. ``pinocchio.buildGeomFromUrdf(...,
        GeometryType.COLLISION)``), built for ``robot.pin_model``.

    Notes
    -----
    A link's geometry is every geometry object on the same rigid body (the same parent
    joint) as the link's frame: a link fixed to another shares its meshes, which can only
    lower the distance (the conservative direction). Keeps pinocchio work buffers: not
    thread-safe (the planner calls it under its lock).
    """

    def __init__(self, robot: RobotModel, geometry):
        import coal
        import pinocchio as pin

        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        if not isinstance(geometry, pin.GeometryModel):
            raise InvalidInputError("collision_meshes", type(geometry).__name__, "must be a pinocchio.GeometryModel")
        model = robot.pin_model
        for obj in geometry.geometryObjects:
            if obj.parentJoint >= model.njoints or obj.parentFrame >= model.nframes:
                raise InvalidInputError("collision_meshes", obj.name, "does not belong to this robot model")
        self._coal, self._pin = coal, pin
        self.robot = robot
        self._geom = geometry
        self._gdata = pin.GeometryData(geometry)
        self._data = model.createData()
        self._by_joint: Dict[int, Tuple[int, ...]] = {}
        for k, obj in enumerate(geometry.geometryObjects):
            self._by_joint.setdefault(int(obj.parentJoint), ())
            self._by_joint[int(obj.parentJoint)] += (k,)

    def _objects(self, link: str) -> Tuple[int, ...]:
        model = self.robot.pin_model
        if not model.existFrame(link):
            raise InvalidInputError("link", link, "is not a frame of the robot model")
        joint = int(model.frames[model.getFrameId(link)].parentJoint)
        return self._by_joint.get(joint, ())

    def has_link(self, link: str) -> bool:
        """True when the geometry holds at least one object on ``link``'s body."""
        return bool(self._objects(link))

    def distances(self, positions: np.ndarray, link_a: str, link_b: str) -> np.ndarray:
        """Smallest distance between the two links' geometries at each configuration.

        Parameters
        ----------
        positions : np.ndarray
            Shape (K, n) or (n,), rad.
        link_a, link_b : str
            Link (frame) names.

        Returns
        -------
        np.ndarray
            Shape (K,), m; <= 0 where coal finds the geometries in contact; ``inf`` when a
            link has no geometry.
        """
        Q = np.atleast_2d(np.asarray(positions, dtype=float))
        if Q.ndim != 2 or Q.shape[1] != self.robot.n_dof or not np.all(np.isfinite(Q)):
            raise InvalidInputError("positions", Q.shape, f"must be finite, shape (K, {self.robot.n_dof})")
        A, B = self._objects(link_a), self._objects(link_b)
        out = np.full(Q.shape[0], math.inf)
        if not A or not B:
            return out
        coal, pin = self._coal, self._pin
        objs = self._geom.geometryObjects
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        for k, q in enumerate(Q):
            pin.updateGeometryPlacements(self.robot.pin_model, self._data, self._geom, self._gdata, q)
            placed = {i: self._gdata.oMg[i] for i in A + B}
            best = math.inf
            for i in A:
                Mi = placed[i]
                Ti = coal.Transform3s(Mi.rotation, Mi.translation)
                for j in B:
                    Mj = placed[j]
                    res.clear()
                    d = coal.distance(
                        objs[i].geometry, Ti, objs[j].geometry, coal.Transform3s(Mj.rotation, Mj.translation), req, res
                    )
                    best = min(best, float(d))
            out[k] = best
        return out


class StartContacts:
    """Link pairs whose capsules overlap at the start while their meshes are apart.

    Attributes
    ----------
    link_pairs : frozenset of frozenset of str
        The start-contact link pairs.
    capsule_pairs : tuple of int
        Indices into the self-collision checker's pairs of every capsule pair of those links.
    start_mesh_distance : dict
        frozenset link pair -> mesh distance at the start, m (> 0).
    meshes : LinkMeshDistance
    """

    __slots__ = ("link_pairs", "capsule_pairs", "start_mesh_distance", "meshes")

    def __init__(self, link_pairs, capsule_pairs, start_mesh_distance, meshes: LinkMeshDistance):
        self.link_pairs: FrozenSet[FrozenSet[str]] = frozenset(link_pairs)
        self.capsule_pairs: Tuple[int, ...] = tuple(capsule_pairs)
        self.start_mesh_distance = dict(start_mesh_distance)
        self.meshes = meshes

    def __repr__(self):
        pairs = ", ".join("-".join(sorted(p)) for p in self.link_pairs)
        return f"StartContacts({pairs})"


def decide_start(self_checker, meshes: Optional[LinkMeshDistance], data, q0) -> Optional[StartContacts]:
    """Refuse a start in self-collision, or name the capsule overlaps the meshes clear.

    Parameters
    ----------
    self_checker : SelfCollisionChecker
    meshes : LinkMeshDistance or None
        The exact geometry; None refuses every capsule overlap (the conservative rule).
    data : pinocchio.Data
        Work buffer of the robot.
    q0 : np.ndarray
        Shape (n,): the start configuration, rad.

    Returns
    -------
    StartContacts or None
        None when no checked capsule pair overlaps at ``q0``.

    Raises
    ------
    StartInSelfCollisionError
        When a pair's capsules overlap and there is no geometry, a link has no mesh, or the
        two links' meshes touch (distance <= 0).
    """
    d, _ = self_checker.signed_distances(data, q0, with_jacobian=False)
    overlapping = np.flatnonzero(d < 0.0)
    if overlapping.size == 0:
        return None
    names = self_checker.pair_names
    worst = int(overlapping[np.argmin(d[overlapping])])
    if meshes is None:
        raise StartInSelfCollisionError(float(d[worst]), *names[worst])
    link_pairs, distances = [], {}
    for p in overlapping:
        a, b = names[int(p)]
        key = frozenset((a, b))
        if key in distances:
            continue
        if not (meshes.has_link(a) and meshes.has_link(b)):
            raise StartInSelfCollisionError(float(d[p]), a, b)
        dm = float(meshes.distances(q0, a, b)[0])
        if not dm > 0.0:
            raise StartInSelfCollisionError(float(d[p]), a, b, mesh_distance_m=dm)
        distances[key] = dm
        link_pairs.append(key)
    capsule_pairs = [k for k, (a, b) in enumerate(names) if frozenset((a, b)) in distances]
    return StartContacts(link_pairs, capsule_pairs, distances, meshes)


def self_clearance_along(
    self_checker, data, positions: np.ndarray, contacts: Optional[StartContacts] = None
) -> Tuple[float, str, str, int]:
    """Smallest self-clearance of configurations, start contacts judged on the meshes.

    Parameters
    ----------
    self_checker : SelfCollisionChecker
    data : pinocchio.Data or None
    positions : np.ndarray
        Shape (K, n), rad (e.g. the dense samples of a plan).
    contacts : StartContacts, optional
        From :func:`decide_start`; None = the capsule distances alone.

    Returns
    -------
    (clearance m, link, link, sample index)
        As :meth:`SelfCollisionChecker.min_clearance_along`; for a start-contact pair, a
        sample where its capsules overlap counts with the exact mesh distance (when the
        meshes are apart; where they touch, the capsule distance stays).
    """
    positions = np.asarray(positions, dtype=float)
    if contacts is None or not contacts.capsule_pairs:
        return self_checker.min_clearance_along(data, positions)
    if self_checker.n_pairs == 0 or positions.shape[0] == 0:
        return math.inf, "", "", -1
    d, _ = self_checker.signed_distances_batch(data, positions, with_jacobian=False)
    d = np.array(d, dtype=float)
    names = self_checker.pair_names
    by_links: Dict[FrozenSet[str], list] = {}
    for p in contacts.capsule_pairs:
        by_links.setdefault(frozenset(names[p]), []).append(p)
    for cols in by_links.values():
        rows = np.flatnonzero(np.any(d[:, cols] < 0.0, axis=1))
        if rows.size == 0:
            continue
        a, b = names[cols[0]]
        dm = contacts.meshes.distances(positions[rows], a, b)
        apart = dm > 0.0
        for c in cols:
            d[rows[apart], c] = dm[apart]
    k, p = np.unravel_index(int(np.argmin(d)), d.shape)
    return float(d[k, p]), names[p][0], names[p][1], int(k)
