r"""Signed distances between the arm's collision capsules and static obstacles, with Jacobians.

For every pair (capsule c, obstacle o) the checker returns the signed distance
``d(q)`` (m; positive when apart, negative when penetrating) and its Jacobian

.. math::

    \frac{\partial d}{\partial q} = n^T J_p(q)

where ``p`` is the arm's nearest point (a point rigidly attached to the capsule's
link), ``n`` the unit normal from the obstacle's nearest point towards the arm's, and
``J_p`` (3 x n) the Jacobian of ``p`` (the quantity of
:meth:`RobotModel.frame_point_jacobian`). Obstacles are static, so only the arm point
contributes (envelope theorem: the nearest points may slide, the first-order change of
``d`` does not see it).

How the distance is computed
----------------------------
:meth:`ArmCollisionChecker.evaluate` computes the closed forms below for many states at
once (vectorized over states, capsules and obstacles, METHOD.md section 17); it serves
the batched collision cost of the planner
(:class:`~manip_planner.factors.collision.CollisionBatch`), the dense clearance check
(:meth:`ArmCollisionChecker.min_clearance_along`) and the per-state query with
Jacobian (:meth:`ArmCollisionChecker.signed_distances`). The per-state distance-only
query uses pinocchio's ``computeDistances`` on a ``GeometryModel`` holding the capsules
(on their joints) and the obstacles (on the universe): coal's capsule-sphere routine and
its GJK (bounded iterations), which agrees with the closed forms to ~5e-11 m on
separated pairs; a pair whose coal distance is at most ``SEPARATED_TOL`` (touching or
penetrating) is recomputed in closed form, as coal's EPA depths are not exact (see
below), and coal's normals are never used for Jacobians (not accurate enough for
finite-difference-consistent rows). A capsule is its core segment ``[a, b]`` swept by a ball of
radius ``r``, hence, for a convex obstacle ``O`` that the core does not touch,

.. math::

    d = \min_{t \in [0, 1]} \operatorname{dist}(a + t (b - a), O) - r

exactly (shallow penetration, depth < ``r``). The minimum is solved in closed form for
spheres (nearest segment point to the centre; a sphere is its centre inflated by its
radius, so ``d = |s - centre| - R - r`` holds at any depth) and boxes (a convex piecewise
quadratic in ``t``: the root of its piecewise-linear derivative is found between
consecutive breakpoints), and by at most ``NEWTON_ITERATIONS`` Newton steps inside a
bisection bracket for upright cylinders (kernels in :mod:`manip_planner.collision.primitive_distance`).
The nearest core point ``s`` and obstacle point ``c`` give ``n = (s - c)/|s - c|`` and ``p = s``.

Deep penetration (the core itself touches the obstacle, ``|s - c| <= CORE_CONTACT_TOL``):

* sphere: ``d = |s - centre| - R - r`` still holds; when the core passes exactly through
  the centre (``s = centre``, e.g. a goal at a sphere obstacle's centre), ``n`` is a fixed
  unit vector perpendicular to the core (any such direction increases ``d`` at unit
  rate: a valid subgradient);
* box: the signed distance of the core segment ``S`` to the box ``B`` is
  ``max_n [min_{x in S} n.x - max_{y in B} n.y]`` over unit ``n``; inside, the maximum is
  attained at a facet normal of the polytope ``S - B``, i.e. one of the box axes
  ``e_k`` or ``e_k x u / |e_k x u|`` (``u = b - a``), with both signs: twelve candidates,
  evaluated in closed form, exact. ``p`` is the core point of the witness feature (the
  deeper end point for a box face, the point nearest the box edge for an edge normal);
* cylinder: the same formula over unit ``n``; the end points' nearest faces in closed
  form and, on the great circle ``n . u = 0``, a bounded 1D search (fixed samples and
  golden-section steps, :func:`~manip_planner.collision.primitive_distance.cylinder_deep`). coal's
  EPA is not used for penetration: on capsule-in-cylinder cases it was measured 1 cm
  off (and further off with more iterations allowed).

The Jacobian is always finite. python-fcl is not used: its capsule-sphere distance
never returns for coincident centres (and holds the GIL), and its capsule-box GJK was
measured off by up to 1.6e-4 m.

Frames: obstacles are given in the robot's base frame; internally every shape is placed
in pinocchio's world frame (obstacle poses mapped once at construction) so that the
joint Jacobians ``data.J`` (WORLD convention) apply directly; distances and Jacobians
do not depend on the frame.
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import coal
import numpy as np
import pinocchio as pin

from manip_planner.collision.capsule_batch import CapsuleKinematics, ObstacleDistances
from manip_planner.collision.capsules import LinkCapsule
from manip_planner.collision.obstacles import Box, Cylinder, Sphere
from manip_planner.collision.primitive_batch import (
    box_deep_batch,
    box_parameters,
    closest_on_boxes,
    closest_on_cylinders,
    cylinder_parameters,
    sphere_parameters,
)
from manip_planner.collision.primitive_distance import (
    BOX,
    CYLINDER,
    SPHERE,
    box_deep,
    closest_on_obstacle,
    cylinder_deep,
    nearest_parameter,
    perpendicular,
)
from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = ["ArmCollisionChecker", "CORE_CONTACT_TOL", "SEPARATED_TOL", "capsule_geometry_object"]

#: Core-segment-to-obstacle distance (m) at or below which the deep-penetration formulas are used.
CORE_CONTACT_TOL = 1e-9
#: coal distance (m) above which coal's GJK result is used as is.
SEPARATED_TOL = 1e-6

#: coal's GJK/EPA convergence tolerance (its default 1e-6 leaves cylinder distances ~1e-6 m off).
GJK_TOLERANCE = 1e-12


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third column is the unit vector along ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ z) * z
    x /= np.linalg.norm(x)
    y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]])
    return np.column_stack((x, y, z))


def capsule_geometry_object(robot: RobotModel, capsule: LinkCapsule, name: str) -> pin.GeometryObject:
    """A pinocchio ``GeometryObject`` (coal capsule, or sphere when degenerate) for ``capsule``.

    Placed on the capsule's parent joint, its axis (z) along ``p1 - p0``.
    """
    frame = robot.pin_model.frames[capsule.frame_id]
    axis = capsule.p1 - capsule.p0
    length = float(np.linalg.norm(axis))
    if length > 0.0:
        geometry, fRc = coal.Capsule(capsule.radius, length), _rotation_z_to(axis)
    else:
        geometry, fRc = coal.Sphere(capsule.radius), np.eye(3)
    jMc = frame.placement * pin.SE3(fRc, 0.5 * (capsule.p0 + capsule.p1))
    return pin.GeometryObject(name, frame.parentJoint, jMc, geometry)


def _obstacle_geometry(obstacle) -> coal.CollisionGeometry:
    if isinstance(obstacle, Box):
        return coal.Box(*map(float, obstacle.size))
    if isinstance(obstacle, Sphere):
        return coal.Sphere(float(obstacle.radius))
    return coal.Cylinder(float(obstacle.radius), float(obstacle.length))


class ArmCollisionChecker:
    """Signed distances of arm capsules to obstacles and their Jacobians.

    Parameters
    ----------
    robot : RobotModel
        The arm.
    capsules : sequence of LinkCapsule
        Arm shapes (e.g. from :func:`derive_link_capsules`); their ``frame_id`` must be
        frames of ``robot`` moved by a planned joint.
    obstacles : sequence of Box, Sphere or Cylinder
        Static obstacles in the base frame.

    Attributes
    ----------
    robot : RobotModel
    capsules : tuple of LinkCapsule
    obstacles : tuple
    pair_names : list of (str, str)
        ``(link, obstacle name)`` of each pair, capsule-major: pair ``k`` is capsule
        ``k // len(obstacles)`` against obstacle ``k % len(obstacles)``.
    n_pairs : int
        ``P = len(capsules) * len(obstacles)``.

    Raises
    ------
    InvalidInputError
        On capsules that do not belong to ``robot`` or objects that are not obstacles.

    Notes
    -----
    The checker holds a default coal work buffer (``GeometryData``); threads or factors
    sharing a checker pass their own from :meth:`create_geometry_data`, as they pass
    their own pinocchio ``data``.
    """

    def __init__(self, robot: RobotModel, capsules: Sequence[LinkCapsule], obstacles: Sequence):
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        capsules = tuple(capsules)
        obstacles = tuple(obstacles)
        model = robot.pin_model
        for c in capsules:
            if not isinstance(c, LinkCapsule):
                raise InvalidInputError("capsules", c, "must be LinkCapsule instances")
            if c.frame_id >= model.nframes or model.frames[c.frame_id].name != c.link:
                raise InvalidInputError("capsules", c, "frame_id does not name the link in this robot model")
            if model.frames[c.frame_id].parentJoint == 0:
                raise InvalidInputError("capsules", c, "is not moved by any planned joint")
        for o in obstacles:
            if not isinstance(o, (Box, Sphere, Cylinder)):
                raise InvalidInputError("obstacles", o, "must be Box, Sphere or Cylinder instances")
        self.robot = robot
        self.capsules = capsules
        self.obstacles = obstacles
        self.pair_names: List[Tuple[str, str]] = [(c.link, o.name) for c in capsules for o in obstacles]
        self.n_pairs = len(self.pair_names)
        n = robot.n_dof
        self._n = n
        n_caps, n_obs = len(capsules), len(obstacles)
        self._n_obs = n_obs

        # Capsules: frame ids, end points as homogeneous columns (C, 4, 2), radii.
        self._frame_ids = [c.frame_id for c in capsules]
        self._ends_h = np.ones((n_caps, 4, 2))
        for k, c in enumerate(capsules):
            self._ends_h[k, :3, 0] = c.p0
            self._ends_h[k, :3, 1] = c.p1
        self._radius_list = [c.radius for c in capsules]
        self._kin = CapsuleKinematics(robot, capsules)
        self._radius = np.array(self._radius_list, dtype=float)

        # Obstacles in the world frame: centre and rotation world <- obstacle axes (the
        # base axes), plus the kernel parameters (half extents; radius; radius, half height).
        oMb = robot.oMbase
        self._R_ob = np.array(oMb.rotation)
        self._R_list = self._R_ob.tolist()
        self._rotated = not np.allclose(self._R_ob, np.eye(3), atol=1e-15)
        self._obs_centers = np.array([oMb.act(np.array(o.center, dtype=float)) for o in obstacles]).reshape(n_obs, 3)
        self._obs_specs = []
        for o in obstacles:
            if isinstance(o, Box):
                self._obs_specs.append((BOX, (0.5 * o.size).tolist(), 0.0))
            elif isinstance(o, Sphere):
                self._obs_specs.append((SPHERE, [o.radius], o.radius))
            else:
                self._obs_specs.append((CYLINDER, [o.radius, 0.5 * o.length], 0.0))
        # Obstacles grouped by kind for the batched kernels: indices and per-obstacle parameters.
        self._groups = []
        for kind in (SPHERE, BOX, CYLINDER):
            idx = [i for i, spec in enumerate(self._obs_specs) if spec[0] == kind]
            if idx:
                params = np.array([self._obs_specs[i][1] for i in idx], dtype=float)
                offsets = np.array([self._obs_specs[i][2] for i in idx], dtype=float)
                if kind == BOX:
                    extents = params
                elif kind == CYLINDER:
                    extents = params[:, [0, 0, 1]]
                else:
                    extents = np.repeat(params[:, :1], 3, axis=1)
                self._groups.append((kind, np.array(idx), self._obs_centers[idx], params, offsets, extents))
        self._row_cache: dict = {}

        # coal geometry: capsules on their joints, obstacles on the universe, all pairs.
        self._geom_model = pin.GeometryModel()
        for k, c in enumerate(capsules):
            self._geom_model.addGeometryObject(capsule_geometry_object(robot, c, f"capsule_{k}_{c.link}"))
        for i, o in enumerate(obstacles):
            oMo = pin.SE3(self._R_ob, self._obs_centers[i])
            self._geom_model.addGeometryObject(pin.GeometryObject(f"obstacle_{i}", 0, oMo, _obstacle_geometry(o)))
        for ci in range(n_caps):
            for oi in range(n_obs):
                self._geom_model.addCollisionPair(pin.CollisionPair(ci, n_caps + oi))
        self._geom_data = self.create_geometry_data()

    # ------------------------------------------------------------------ construction
    def with_obstacles(self, obstacles: Sequence) -> ArmCollisionChecker:
        """A new checker with the same robot and capsules and other obstacles."""
        return ArmCollisionChecker(self.robot, self.capsules, obstacles)

    # ------------------------------------------------------------------ queries
    def create_geometry_data(self) -> pin.GeometryData:
        """A new coal work buffer for :meth:`signed_distances` (one per thread or factor)."""
        gd = pin.GeometryData(self._geom_model)
        for request in gd.distanceRequests:
            request.gjk_tolerance = GJK_TOLERANCE
            request.epa_tolerance = GJK_TOLERANCE
        return gd

    def signed_distances(
        self, data: pin.Data, q: np.ndarray, with_jacobian: bool = True, geom_data: Optional[pin.GeometryData] = None
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """Signed distances of all (capsule, obstacle) pairs and their Jacobian.

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()`` (its placements are updated).
        q : np.ndarray
            Shape (n,): joint configuration, rad.
        with_jacobian : bool
            Also compute ``D``.
        geom_data : pinocchio.GeometryData, optional
            coal work buffer from :meth:`create_geometry_data`; default the checker's own.

        Returns
        -------
        d : np.ndarray
            Shape (P,): signed distances, m (negative in penetration), ordered as
            :attr:`pair_names`.
        D : np.ndarray or None
            Shape (P, n): ``dd/dq``, m/rad; ``None`` when ``with_jacobian`` is False.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self._n,) or not math.isfinite(q.sum()):
            q = self.robot.check_q(q)
        if self.n_pairs == 0:
            return np.zeros(0), (np.zeros((0, self._n)) if with_jacobian else None)
        if not with_jacobian:
            gd = self._geom_data if geom_data is None else geom_data
            return self._coal_distances(data, q, gd), None
        d, D = self.distances_and_jacobians(q[None, :])
        return d[0], D[0]

    # ------------------------------------------------------------------ batched kernel
    def evaluate(self, Q: np.ndarray, cutoff: Optional[float] = None) -> ObstacleDistances:
        """Signed distances of all pairs at K configurations in one vectorized pass (METHOD.md section 17).

        Parameters
        ----------
        Q : np.ndarray
            Shape (K, n): configurations, rad (finite; not checked here, see
            :meth:`signed_distances_batch`).
        cutoff : float, optional
            Distance, m, beyond which a pair's exact value is not needed (a hinge's
            largest margin): a box or cylinder pair whose exact lower bound (the distance
            between the axis-aligned boxes of the core segment and of the obstacle, in the
            obstacle's frame, minus the capsule radius; none when the boxes overlap) is at
            least ``cutoff`` gets that bound as ``d`` and no nearest points (NaN). None:
            every pair exact.

        Returns
        -------
        ObstacleDistances
            ``d`` (K, P), m, ordered as :attr:`pair_names`, plus the nearest points and
            normals that :meth:`jacobian_rows` needs.
        """
        K, C, O = Q.shape[0], len(self.capsules), self._n_obs
        T = self._kin.placements(Q)
        A, U = self._kin.segments(T)  # (K, C, 3), world
        KC, P = K * C, C * O
        A, U = A.reshape(KC, 3), U.reshape(KC, 3)
        d = np.empty(K * P)
        points = np.full((K * P, 3), np.nan)
        normals = np.full((K * P, 3), np.nan)
        R = self._R_ob
        for (kind, idx, centers, params, offsets, _), rows in zip(self._groups, self._rows(K)):
            kc, jj, dest, r, e, ne = rows
            a = (A[:, None, :] - centers).reshape(-1, 3)
            u = U[kc] if idx.size > 1 else U
            if self._rotated:
                a, u = a @ R, u @ R
            if cutoff is not None and kind != SPHERE:
                b = a + u
                gap = np.maximum(np.maximum(np.minimum(a, b) - e, ne - np.maximum(a, b)), 0.0)
                gap2 = np.einsum("ij,ij->i", gap, gap)
                # overlapping boxes bound nothing: the core may be inside the obstacle (d < -r)
                lb = np.where(gap2 > 0.0, np.sqrt(gap2) - r, -np.inf)
                d[dest] = lb
                near = np.flatnonzero(lb < cutoff)
                if near.size == 0:
                    continue
                if near.size < lb.size:
                    a, u, r, kc, jj, dest = a[near], u[near], r[near], kc[near], jj[near], dest[near]
            prm = params[jj]
            if kind == SPHERE:
                t = sphere_parameters(a, u)
                v = a + t[:, None] * u
            elif kind == BOX:
                t = box_parameters(a, u, prm)
                v = a + t[:, None] * u
                v = v - closest_on_boxes(v, prm)
            else:
                t = cylinder_parameters(a, u, prm[:, 0], prm[:, 1])
                v = a + t[:, None] * u
                v = v - closest_on_cylinders(v, prm[:, 0], prm[:, 1])
            g = np.sqrt(v[:, 0] * v[:, 0] + v[:, 1] * v[:, 1] + v[:, 2] * v[:, 2])
            dg = g - offsets[jj] - r
            deep = g <= CORE_CONTACT_TOL
            n_w = v / np.where(deep, 1.0, g)[:, None]
            if self._rotated:
                n_w = n_w @ R.T
            p_w = A[kc] + t[:, None] * U[kc]
            deep_rows = np.flatnonzero(deep)
            if kind == BOX and deep_rows.size:  # the core inside a box: the exact formula, vectorized
                sd, td, nd = box_deep_batch(a[deep_rows], u[deep_rows], prm[deep_rows])
                dg[deep_rows] = sd - r[deep_rows]
                p_w[deep_rows] = A[kc[deep_rows]] + td[:, None] * U[kc[deep_rows]]
                n_w[deep_rows] = nd @ R.T if self._rotated else nd
                deep_rows = deep_rows[:0]
            for row in deep_rows:  # the core touches a sphere's centre or a cylinder: exact formulas, row by row
                s_row = (a[row] + t[row] * u[row]).tolist()
                dg[row], p_w[row], n_w[row] = self._deep(
                    None,
                    None,
                    int(kc[row] % C),
                    int(idx[jj[row]]),
                    a[row].tolist(),
                    u[row].tolist(),
                    A[kc[row]].tolist(),
                    U[kc[row]].tolist(),
                    float(t[row]),
                    s_row,
                    None,
                )
            d[dest], points[dest], normals[dest] = dg, p_w, n_w
        return ObstacleDistances(Q, T, d.reshape(K, P), points.reshape(K, P, 3), normals.reshape(K, P, 3))

    def _rows(self, K: int):
        """Per obstacle group, for K states: (capsule-state row, obstacle in group, pair slot, capsule
        radius, obstacle half extents, their negatives) of every pair row; cached per K."""
        cached = self._row_cache.get(K)
        if cached is None:
            C, O = len(self.capsules), self._n_obs
            radius = np.tile(self._radius, K)
            cached = []
            for _, idx, _, _, _, extents in self._groups:
                kc = np.repeat(np.arange(K * C), idx.size)
                jj = np.tile(np.arange(idx.size), K * C)
                e = extents[jj]
                cached.append((kc, jj, kc * O + idx[jj], radius[kc], e, -e))
            if len(self._row_cache) > 16:
                self._row_cache.clear()
            self._row_cache[K] = cached
        return cached

    def jacobian_rows(self, geometry: ObstacleDistances, states: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """``dd/dq`` (R, n), m/rad, of the pairs ``pairs`` (R,) at the states ``states`` (R,) of ``geometry``."""
        states, pairs = np.asarray(states, dtype=np.int64), np.asarray(pairs, dtype=np.int64)
        if states.size == 0:
            return np.zeros((0, self._n))
        return self._kin.rows_at(
            geometry, states, pairs // self._n_obs, geometry.points[states, pairs], geometry.normals[states, pairs]
        )

    def distances_and_jacobians(self, Q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """All distances ``d`` (K, P), m, and their Jacobians ``D`` (K, P, n), m/rad, at Q (K, n)."""
        Q = np.asarray(Q, dtype=float)
        geometry = self.evaluate(Q)
        K, P = geometry.d.shape
        states, pairs = np.divmod(np.arange(K * P), P)
        return geometry.d, self.jacobian_rows(geometry, states, pairs).reshape(K, P, self._n)

    def signed_distances_batch(
        self, data: Optional[pin.Data], Q: np.ndarray, with_jacobian: bool = True
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """:meth:`signed_distances` of K configurations ``Q`` (K, n) in one pass: d (K, P), D (K, P, n).

        ``data`` is unused (the batched kernel has its own buffers); kept for symmetry
        with :meth:`SelfCollisionChecker.signed_distances_batch`.
        """
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self._n or not np.all(np.isfinite(Q)):
            raise InvalidInputError("Q", Q.shape, f"must be finite, shape (K, {self._n})")
        if self.n_pairs == 0:
            return np.zeros((Q.shape[0], 0)), (np.zeros((Q.shape[0], 0, self._n)) if with_jacobian else None)
        if not with_jacobian:
            return self.evaluate(Q).d, None
        return self.distances_and_jacobians(Q)

    def _coal_distances(self, data: pin.Data, q: np.ndarray, gd: pin.GeometryData) -> np.ndarray:
        """Distances only: one coal call for all pairs; touching or penetrating pairs in closed form."""
        self.robot.forward(data, q)
        pin.updateGeometryPlacements(self.robot.pin_model, data, self._geom_model, gd)
        pin.computeDistances(self._geom_model, gd)
        d = [r.min_distance for r in gd.distanceResults]
        for k, dk in enumerate(d):
            if not dk > SEPARATED_TOL:
                ci, oi = divmod(k, self._n_obs)
                ends = data.oMf[self._frame_ids[ci]].homogeneous @ self._ends_h[ci]
                d[k] = self._pair_closed_form(data, q, ci, oi, ends[:3, 0], ends[:3, 1] - ends[:3, 0], gd)
        return np.array(d)

    def _pair_closed_form(self, data, q, ci: int, oi: int, a_w: np.ndarray, u_w: np.ndarray, gd) -> float:
        """Closed-form signed distance of one pair (world end point ``a_w`` and axis ``u_w``), m."""
        kind, params, offset = self._obs_specs[oi]
        a = (a_w - self._obs_centers[oi]) @ self._R_ob if self._rotated else a_w - self._obs_centers[oi]
        u = u_w @ self._R_ob if self._rotated else u_w
        a, u = a.tolist(), u.tolist()
        t = nearest_parameter(kind, a, u, params)
        sl = [a[0] + t * u[0], a[1] + t * u[1], a[2] + t * u[2]]
        cl = closest_on_obstacle(kind, sl, params)
        g = math.sqrt(sum((x - y) ** 2 for x, y in zip(sl, cl)))
        if g > CORE_CONTACT_TOL:
            return g - offset - self._radius_list[ci]
        return self._deep(data, q, ci, oi, a, u, a_w.tolist(), u_w.tolist(), t, sl, gd)[0]

    def _deep(self, data, q, ci: int, oi: int, a, u, a_w, u_w, t: float, sl, gd):
        """Deep penetration (the core touches obstacle ``oi``): d, p_arm, n (world, 3-lists).

        ``a``, ``u`` and ``sl`` (the core point nearest the obstacle, parameter ``t``) are
        in the obstacle's frame, ``a_w``, ``u_w`` in the world frame.
        """
        kind, params, offset = self._obs_specs[oi]
        r = self._radius_list[ci]
        R = self._R_list

        def world(n):
            if not self._rotated:
                return n
            return [R[i][0] * n[0] + R[i][1] * n[1] + R[i][2] * n[2] for i in range(3)]

        def point(t):
            return [a_w[0] + t * u_w[0], a_w[1] + t * u_w[1], a_w[2] + t * u_w[2]]

        if kind == SPHERE:
            g = math.sqrt(sl[0] * sl[0] + sl[1] * sl[1] + sl[2] * sl[2])
            n = [sl[0] / g, sl[1] / g, sl[2] / g] if g > 0.0 else perpendicular(u)
            return g - offset - r, point(t), world(n)
        if kind == BOX:
            sd, t, n = box_deep(a, u, params)
            return sd - r, point(t), world(n)
        sd, t, n = cylinder_deep(a, u, params[0], params[1])
        return sd - r, point(t), world(n)

    def min_clearance(self, data: pin.Data, q: np.ndarray) -> Tuple[float, str, str]:
        """The smallest signed distance over all pairs.

        Parameters
        ----------
        data : pinocchio.Data
            Work buffer from ``robot.create_data()``.
        q : np.ndarray
            Shape (n,): joint configuration, rad.

        Returns
        -------
        clearance : float
            Smallest signed distance, m (negative in penetration); ``inf`` without pairs.
        link, obstacle : str
            Names of the closest pair (empty strings without pairs).

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        d, _ = self.signed_distances(data, q, with_jacobian=False)
        if d.size == 0:
            return math.inf, "", ""
        k = int(np.argmin(d))
        link, obstacle = self.pair_names[k]
        return float(d[k]), link, obstacle

    def min_clearance_along(self, data: Optional[pin.Data], positions: np.ndarray) -> Tuple[float, str, str, int]:
        """Smallest signed distance over configurations ``positions`` (K, n), in one batched pass.

        Returns ``(clearance m, link, obstacle, index of the configuration)``; ``(inf, "", "", -1)``
        without pairs or configurations. Exact closed forms (:meth:`evaluate`), the dense
        check of a planned trajectory. ``data`` is unused.

        Two passes: the exact minimum ``c`` over every 16th configuration bounds the
        answer from above, so pairs whose lower bound is beyond ``c`` cannot hold it and
        are not computed exactly (``evaluate(positions, cutoff=c + 1e-6)``).
        """
        positions = np.asarray(positions, dtype=float)
        if self.n_pairs == 0 or positions.shape[0] == 0:
            return math.inf, "", "", -1
        if positions.ndim != 2 or positions.shape[1] != self._n or not np.all(np.isfinite(positions)):
            raise InvalidInputError("positions", positions.shape, f"must be finite, shape (K, {self._n})")
        bound = float(self.evaluate(positions[:: max(1, positions.shape[0] // 16)]).d.min())
        d = self.evaluate(positions, cutoff=bound + 1e-6).d
        k, p = np.unravel_index(int(np.argmin(d)), d.shape)
        return float(d[k, p]), self.pair_names[p][0], self.pair_names[p][1], int(k)

    def __repr__(self) -> str:
        return f"ArmCollisionChecker(capsules={len(self.capsules)}, obstacles={len(self.obstacles)})"
