r"""Independent self-collision check on the URDF's collision meshes, and capsule fitting.

This module reads files (the URDF and its collision meshes, an SRDF), so it lives at the
edge, not in the core. It uses pinocchio's ``GeometryModel`` with coal, independently of
the capsules the planner optimizes with:

* :func:`mesh_self_collision`: is a joint trajectory free of self-collision on the
  meshes? Every pair of collision geometries on different links is checked
  (``addAllCollisionPairs``) except the SRDF's ``disable_collisions`` pairs
  (``pin.removeCollisionPairs``) and, without an SRDF, adjacent links (joined by one
  joint). Returns the smallest mesh distance and the closest pair.
* :func:`fit_link_capsules`: the smallest capsule containing all vertices of each link's
  collision meshes (and primitives). A capsule is convex, so containing the vertices
  means containing the mesh: capsule-free implies mesh-free. This generated the per-robot
  tables :data:`manip_planner.collision.capsules.ROBOT_LINK_CAPSULES`
  (``python -m manip_planner.cli.mesh_check fit ur10``).

Mesh files are found with ``package_dirs`` (default: the folder holding the
``example-robot-data`` share directory of the installed wheel, so ``package://`` URIs
of its robots resolve).

Example
-------
>>> from manip_planner.kinematics.robot_model import RobotModel
>>> from manip_planner.cli.mesh_check import mesh_self_collision
>>> robot = RobotModel.ur10()
>>> free, d_min, pair = mesh_self_collision(robot, [[0, -1.2, 1.0, -1.4, -1.5, 0]])  # doctest: +SKIP
"""

from __future__ import annotations

import functools
import math
import os
import sys
from typing import List, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError, RobotModelError
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path

__all__ = [
    "MeshCollisionChecker",
    "mesh_self_collision",
    "fit_link_capsules",
    "default_package_dirs",
    "default_srdf_path",
    "generate_srdf",
]


def default_package_dirs() -> List[str]:
    """Folders that resolve the ``package://example-robot-data/...`` mesh URIs."""
    erd = default_ur10_urdf_path().split(os.sep + "robots" + os.sep)[0]  # .../share/example-robot-data
    return [os.path.dirname(erd)]


def default_srdf_path(robot: RobotModel) -> Optional[str]:
    """The SRDF shipped with this package for ``robot`` (by URDF robot name), or None."""
    from manip_planner.io.srdf_file import shipped_srdf_path

    return shipped_srdf_path(robot)


def _urdf_path(robot: RobotModel) -> str:
    path = getattr(robot, "urdf_path", None)
    if not path or not os.path.isfile(path):
        raise RobotModelError("urdf_path", path, "the mesh check needs a robot loaded from a URDF file")
    return path


class MeshCollisionChecker:
    """Self-collision of a robot's collision meshes (pinocchio ``GeometryModel`` + coal).

    Parameters
    ----------
    robot : RobotModel
        Loaded from a URDF file (``robot.urdf_path``).
    srdf_path : str, optional
        SRDF whose ``disable_collisions`` pairs are removed. Without it, pairs of
        adjacent links (one joint apart, or on the same rigid body) are removed.
    package_dirs : sequence of str, optional
        Where ``package://`` mesh URIs resolve; default :func:`default_package_dirs`.

    Attributes
    ----------
    pairs : list of (str, str)
        Link names of every checked geometry pair.
    """

    def __init__(
        self, robot: RobotModel, srdf_path: Optional[str] = None, package_dirs: Optional[Sequence[str]] = None
    ):
        self.robot = robot
        model = robot.pin_model
        dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
        try:
            geom = pin.buildGeomFromUrdf(model, _urdf_path(robot), pin.GeometryType.COLLISION, package_dirs=dirs)
        except (ValueError, RuntimeError) as exc:
            raise RobotModelError("urdf", robot.urdf_path, f"collision meshes cannot be loaded: {exc}") from None
        geom.addAllCollisionPairs()
        if srdf_path:
            if not os.path.isfile(srdf_path):
                raise InvalidInputError("srdf_path", srdf_path, "no such file")
            pin.removeCollisionPairs(model, geom, srdf_path)
        # Same rigid body or adjacent joints: never checked (also with an SRDF: the
        # pair cannot move relative to each other or always touches at the joint).
        keep = []
        for cp in geom.collisionPairs:
            j1 = geom.geometryObjects[cp.first].parentJoint
            j2 = geom.geometryObjects[cp.second].parentJoint
            if j1 == j2 or model.parents[j1] == j2 or model.parents[j2] == j1:
                continue
            keep.append(cp)
        geom.removeAllCollisionPairs()
        for cp in keep:
            geom.addCollisionPair(cp)
        self._geom = geom
        self._gdata = pin.GeometryData(geom)
        self._data = model.createData()
        frames = model.frames
        self.pairs: List[Tuple[str, str]] = [
            (
                frames[geom.geometryObjects[cp.first].parentFrame].name,
                frames[geom.geometryObjects[cp.second].parentFrame].name,
            )
            for cp in geom.collisionPairs
        ]

    def min_distance(self, q: np.ndarray) -> Tuple[float, Tuple[str, str]]:
        """Smallest distance over the checked pairs at ``q`` (m; <= 0 in contact) and its pair."""
        if not self.pairs:
            return math.inf, ("", "")
        q = self.robot.check_q(q)
        pin.computeDistances(self.robot.pin_model, self._data, self._geom, self._gdata, q)
        d = np.array([r.min_distance for r in self._gdata.distanceResults])
        k = int(np.argmin(d))
        return float(d[k]), self.pairs[k]

    def in_collision(self, q: np.ndarray) -> bool:
        """True when any checked pair is in contact at ``q`` (coal's boolean collision test)."""
        if not self.pairs:
            return False
        q = self.robot.check_q(q)
        return bool(pin.computeCollisions(self.robot.pin_model, self._data, self._geom, self._gdata, q, False))


@functools.lru_cache(maxsize=8)
def _cached_checker(robot: RobotModel, srdf_path: Optional[str]) -> MeshCollisionChecker:
    return MeshCollisionChecker(robot, srdf_path)


def mesh_self_collision(
    robot: RobotModel, positions, srdf_path: Optional[str] = "default"
) -> Tuple[bool, float, Tuple[str, str]]:
    """Independent self-collision check of joint positions on the URDF's collision meshes.

    Parameters
    ----------
    robot : RobotModel
        The arm, loaded from a URDF file whose collision meshes are reachable.
    positions : array_like
        Shape (n,) or (K, n): joint configurations, rad (e.g. ``result.sampled.positions``).
    srdf_path : str or None
        SRDF whose ``disable_collisions`` pairs are not checked; ``"default"`` (default)
        = the SRDF this package ships for the robot if any (UR10, Panda), ``None`` =
        none (adjacent links are never checked).

    Returns
    -------
    collision_free : bool
        No checked mesh pair touches at any configuration.
    min_distance_m : float
        Smallest mesh distance over all configurations and pairs, m (<= 0 in contact;
        ``inf`` without pairs).
    pair : (str, str)
        Link names of that closest pair.

    Raises
    ------
    InvalidInputError
        Wrong shape or non-finite positions, missing SRDF file.
    RobotModelError
        When the URDF's meshes cannot be loaded.
    """
    Q = np.asarray(positions, dtype=float)
    if Q.ndim == 1:
        Q = Q[None, :]
    if Q.ndim != 2 or Q.shape[1] != robot.n_dof or not np.all(np.isfinite(Q)):
        raise InvalidInputError("positions", Q.shape, f"must be finite, shape (n,) or (K, n) with n = {robot.n_dof}")
    if srdf_path == "default":
        srdf_path = default_srdf_path(robot)
    checker = _cached_checker(robot, srdf_path)
    best, best_pair, free = math.inf, ("", ""), True
    for q in Q:
        d, pair = checker.min_distance(q)
        if d < best:
            best, best_pair = d, pair
        if free and checker.in_collision(q):
            free = False
    return free and best > 0.0, best, best_pair


# ---------------------------------------------------------------------------- capsule fitting
def _link_vertices(robot: RobotModel, package_dirs=None) -> dict:
    """Collision vertices of every link, in the link's own frame: name -> (K, 3)."""
    return {k: v[0] for k, v in _link_meshes(robot, package_dirs).items()}


def _link_meshes(robot: RobotModel, package_dirs=None) -> dict:
    """Collision geometry of every link in the link's own frame: name -> (vertices (K, 3), triangles (M, 3)
    indices into them; primitives contribute their corners and no triangles)."""
    model = robot.pin_model
    dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
    geom = pin.buildGeomFromUrdf(model, _urdf_path(robot), pin.GeometryType.COLLISION, package_dirs=dirs)
    out = {}
    for g in geom.geometryObjects:
        shape = g.geometry
        if hasattr(shape, "vertices"):
            V = np.array(shape.vertices(), dtype=float)
        elif hasattr(shape, "halfSide"):
            h = np.array(shape.halfSide)
            V = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * h
        elif hasattr(shape, "radius") and hasattr(shape, "halfLength"):  # cylinder/capsule: bound by a box
            r, hl = shape.radius, shape.halfLength
            V = np.array(
                [
                    [sx * r, sy * r, sz * (hl + (r if type(shape).__name__ == "Capsule" else 0.0))]
                    for sx in (-1, 1)
                    for sy in (-1, 1)
                    for sz in (-1, 1)
                ]
            )
        elif hasattr(shape, "radius"):
            r = shape.radius
            V = np.array([[sx * r, sy * r, sz * r] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        else:
            continue
        frame = model.frames[g.parentFrame]
        # geometry placement is relative to the parent joint; express in the link frame
        lMg = frame.placement.actInv(g.placement)
        P = V @ lMg.rotation.T + lMg.translation
        if hasattr(shape, "num_tris") and hasattr(shape, "vertices"):
            T = np.array([[t[0], t[1], t[2]] for t in (shape.tri_indices(i) for i in range(shape.num_tris))], dtype=int)
        else:
            T = np.zeros((0, 3), dtype=int)
        out.setdefault(frame.name, []).append((P, T))
    merged = {}
    for link, parts in out.items():
        offset, Vs, Ts = 0, [], []
        for P, T in parts:
            Vs.append(P)
            Ts.append(T.reshape(-1, 3) + offset)
            offset += len(P)
        merged[link] = (np.vstack(Vs), np.vstack(Ts))
    return merged


def _clip(V: np.ndarray, T: np.ndarray, axis: np.ndarray, split: float):
    """Points whose convex hulls cover the parts ``z <= split`` and ``z >= split`` of the mesh
    (``z = x . axis``): each side's vertices plus the points where triangle edges cross the plane."""
    z = V @ axis
    below, above = [V[z <= split]], [V[z >= split]]
    for i, j in ((0, 1), (1, 2), (2, 0)):
        a, b = T[:, i], T[:, j]
        za, zb = z[a], z[b]
        cross = (za - split) * (zb - split) < 0.0
        if np.any(cross):
            w = ((split - za[cross]) / (zb[cross] - za[cross]))[:, None]
            X = V[a[cross]] + w * (V[b[cross]] - V[a[cross]])
            below.append(X)
            above.append(X)
    return np.vstack(below), np.vstack(above)


def _capsule_for_axis(P: np.ndarray, axis: np.ndarray, centre: np.ndarray):
    """Smallest capsule with its axis along ``axis`` through ``centre`` containing ``P``."""
    z = (P - centre) @ axis
    perp = P - centre - np.outer(z, axis)
    rho = np.linalg.norm(perp, axis=1)
    r_min = float(rho.max())
    span = float(z.max() - z.min())
    best = None
    for r in r_min + np.linspace(0.0, max(span, 1e-3), 120):
        s = np.sqrt(np.maximum(r * r - rho * rho, 0.0))
        t1 = float(np.max(z - s))
        t0 = float(np.min(z + s))
        length = max(t1 - t0, 0.0)
        vol = math.pi * r * r * length + 4.0 / 3.0 * math.pi * r**3
        if best is None or vol < best[0]:
            mid = 0.5 * (t0 + t1)
            a, b = (t0, t1) if t1 > t0 else (mid, mid)
            best = (vol, centre + a * axis, centre + b * axis, r)
    return best


def _fit_capsule(P: np.ndarray, quick: bool = False):
    from scipy.optimize import minimize

    c0 = P.mean(axis=0)
    _, _, vt = np.linalg.svd(P - c0, full_matrices=False)

    def unpack(x):
        th, ph = x[0], x[1]
        axis = np.array([math.sin(th) * math.cos(ph), math.sin(th) * math.sin(ph), math.cos(th)])
        # offsets in the plane perpendicular to the axis
        e1 = np.cross(axis, [1.0, 0.0, 0.0] if abs(axis[0]) < 0.9 else [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(axis, e1)
        return axis, c0 + x[2] * e1 + x[3] * e2

    best = None
    for axis in [vt[0]] if quick else list(vt) + list(np.eye(3)):
        th = math.acos(max(-1.0, min(1.0, axis[2])))
        ph = math.atan2(axis[1], axis[0])
        res = minimize(
            lambda x: _capsule_for_axis(P, *unpack(x))[0],
            [th, ph, 0.0, 0.0],
            method="Nelder-Mead",
            options={"xatol": 1e-5, "fatol": 1e-9, "maxiter": 400},
        )
        cand = _capsule_for_axis(P, *unpack(res.x))
        if best is None or cand[0] < best[0]:
            best = cand
    return best


def _parts(V: np.ndarray, T: np.ndarray, axis: np.ndarray, cuts) -> list:
    """Point sets whose convex hulls cover the slabs of the mesh between consecutive ``cuts``."""
    if not cuts:
        return [V]
    parts = []
    clipped = [_clip(V, T, axis, c) for c in cuts]  # (below, above) per cut
    bounds = [-np.inf] + list(cuts) + [np.inf]
    for k in range(len(cuts) + 1):
        lo, hi = bounds[k], bounds[k + 1]
        pts = []
        if k > 0:
            above = clipped[k - 1][1]
            pts.append(above[above @ axis <= hi + 1e-12])
        if k < len(cuts):
            below = clipped[k][0]
            pts.append(below[below @ axis >= lo - 1e-12])
        parts.append(np.vstack(pts))
    return parts


#: A link's mesh is cut into several capsules only when its extent along the principal
#: axis is at least this multiple of its extent along the second axis.
ELONGATION = 2.0


def _fit_link(V: np.ndarray, T: np.ndarray):
    """One, two or three capsules along the principal axis of an elongated link, the fewest whose
    volume is within 75 % of the next-fewer (triangles clipped at every cut plane: each capsule contains its
    slab of the mesh exactly)."""
    best = [_fit_capsule(V)]
    if len(T) == 0:
        return best
    c = V.mean(axis=0)
    vt = np.linalg.svd(V - c, full_matrices=False)[2]
    axis = vt[0]
    z = V @ axis
    if np.ptp(z) < ELONGATION * np.ptp((V - c) @ vt[1]):
        return best  # not elongated (a disc, a housing): cutting across it does not pay
    grid = [float(np.quantile(z, q)) for q in (0.15, 0.3, 0.5, 0.7, 0.85)]
    for cuts in ([[g] for g in grid], [[a, b] for i, a in enumerate(grid) for b in grid[i + 1 :]]):
        candidate = None
        for cut in cuts:
            caps = [_fit_capsule(P, quick=True) for P in _parts(V, T, axis, cut)]
            volume = sum(cap[0] for cap in caps)
            if candidate is None or volume < candidate[0]:
                candidate = (volume, caps)
        if candidate[0] < 0.75 * sum(cap[0] for cap in best):
            best = candidate[1]
    return best


def fit_link_capsules(robot: RobotModel, package_dirs=None, margin: float = 0.002) -> dict:
    """The smallest capsule containing each link's collision geometry (link frame, m).

    Parameters
    ----------
    robot : RobotModel
        Loaded from a URDF file.
    package_dirs : sequence of str, optional
        Where mesh URIs resolve.
    margin : float
        Added to each radius, m (rounding of the printed table; containment is exact
        before it).

    Returns
    -------
    dict
        ``link -> [{"p0": [x, y, z], "p1": [x, y, z], "radius": r}, ...]``: one capsule, or
        two or three when cutting the mesh across its principal axis (triangles clipped at
        the cut planes, so each capsule contains its slab exactly) saves a quarter of the
        volume at each step.
    """
    out = {}
    for link, (V, T) in _link_meshes(robot, package_dirs).items():
        out[link] = [
            {"p0": np.round(a, 4).tolist(), "p1": np.round(b, 4).tolist(), "radius": round(r + margin, 3)}
            for _, a, b, r in _fit_link(V, T)
        ]
    return out


def generate_srdf(robot: RobotModel, samples: int = 10000, seed: int = 0, package_dirs=None) -> str:
    """An SRDF whose ``disable_collisions`` come from sampling the collision meshes.

    The procedure of MoveIt's setup assistant, on this robot's own meshes: a link pair
    is disabled when the links are on the same rigid body or one joint apart
    ("Adjacent"), in contact at the zero configuration clipped into the limits
    ("Default"), in contact in every sample ("Always"), or in none of ``samples``
    uniformly random configurations within the limits ("Never"). Every other pair can
    touch and is checked.
    """
    model = robot.pin_model
    dirs = list(package_dirs) if package_dirs is not None else default_package_dirs()
    geom = pin.buildGeomFromUrdf(model, _urdf_path(robot), pin.GeometryType.COLLISION, package_dirs=dirs)
    geom.addAllCollisionPairs()
    gdata = pin.GeometryData(geom)
    data = model.createData()
    frames = model.frames
    names = [frames[g.parentFrame].name for g in geom.geometryObjects]
    joints = [g.parentJoint for g in geom.geometryObjects]
    link_pairs = {}
    for k, cp in enumerate(geom.collisionPairs):
        a, b = names[cp.first], names[cp.second]
        if a == b:
            continue
        link_pairs.setdefault(tuple(sorted((a, b))), []).append((k, joints[cp.first], joints[cp.second]))

    def contacts(q):
        pin.computeCollisions(model, data, geom, gdata, q, False)
        return np.array([r.isCollision() for r in gdata.collisionResults])

    lim = robot.limits
    zero = contacts(np.clip(np.zeros(robot.n_dof), lim.lower, lim.upper))
    rng = np.random.default_rng(seed)
    hits = np.zeros(len(geom.collisionPairs))
    for _ in range(samples):
        hits += contacts(rng.uniform(lim.lower, lim.upper))
    lines = []
    for (a, b), items in sorted(link_pairs.items()):
        ks = [k for k, _, _ in items]
        _, j1, j2 = items[0]
        if j1 == j2 or model.parents[j1] == j2 or model.parents[j2] == j1:
            reason = "Adjacent"
        elif zero[ks].any():
            reason = "Default"
        elif (hits[ks] == samples).any():
            reason = "Always"
        elif not hits[ks].any():
            reason = "Never"
        else:
            continue
        lines.append(f'  <disable_collisions link1="{a}" link2="{b}" reason="{reason}"/>')
    joints_xml = "\n".join(f'    <joint name="{j}"/>' for j in robot.joint_names)
    return (
        '<?xml version="1.0"?>\n'
        f"<!-- Generated by `python -m manip_planner.cli.mesh_check srdf {robot.name}`: collision meshes of\n"
        f"     {os.path.basename(robot.urdf_path)}, {samples} random configurations (seed {seed}). -->\n"
        f'<robot name="{robot.name}">\n'
        '  <group name="arm">\n'
        f"{joints_xml}\n"
        "  </group>\n" + "\n".join(lines) + "\n</robot>\n"
    )


def _main(argv: Sequence[str]) -> int:
    """``python -m manip_planner.cli.mesh_check {fit|srdf} {ur10|panda}``: print the fitted
    capsule table, or a sampled SRDF."""
    if len(argv) != 2 or argv[0] not in ("fit", "srdf"):
        print("usage: python -m manip_planner.cli.mesh_check {fit|srdf} {ur10|panda}", file=sys.stderr)
        return 2
    from manip_planner.collision.capsules import _urdf_collisions, collision_digest

    name = argv[1]
    robot = RobotModel.ur10() if name == "ur10" else _panda()
    if argv[0] == "srdf":
        print(generate_srdf(robot), end="")
        return 0
    _, collisions = _urdf_collisions(robot.urdf_xml)
    for link, caps in fit_link_capsules(robot).items():
        digest = collision_digest(collisions[link])
        shapes = ", ".join(f"({tuple(c['p0'])}, {tuple(c['p1'])}, {c['radius']})" for c in caps)
        print(f'        "{link}": ("{digest}", ({shapes},)),')
    return 0


def _panda() -> RobotModel:
    if hasattr(RobotModel, "panda"):
        return RobotModel.panda()
    erd = default_ur10_urdf_path().split(os.sep + "robots" + os.sep)[0]
    return RobotModel.from_urdf_file(
        os.path.join(erd, "robots", "panda_description", "urdf", "panda.urdf"), tool_frame="panda_hand_tcp"
    )


if __name__ == "__main__":
    sys.exit(_main(sys.argv[1:]))
