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
A capsule is its core segment ``[a, b]`` swept by a ball of radius ``r``, hence, for a
convex obstacle ``O`` that the core does not touch,

.. math::

    d = \min_{t \in [0, 1]} \operatorname{dist}(a + t (b - a), O) - r

exactly, both apart and in shallow penetration (depth < ``r``). The minimum is solved
in closed form for spheres (nearest segment point to the centre; a sphere is its centre
inflated by its radius, so ``d = |s - centre| - R - r`` holds at any depth) and boxes
(a convex piecewise quadratic in ``t``: the root of its piecewise-linear derivative is
found between consecutive breakpoints), and by Newton steps inside a bisection bracket
for upright cylinders (the squared distance is convex and C1 in ``t``). The nearest core
point ``s`` and obstacle point ``c`` give ``n = (s - c)/|s - c|`` and ``p = s`` (any
point on the normal line through the contact gives the same ``n^T J_p``). These are
exact to rounding, so the Jacobian agrees with finite differences of ``d``.

When the core segment itself touches or enters a box or cylinder (penetration of at
least the capsule radius; ``|s - c| <= CORE_CONTACT_TOL``) or passes through a
sphere's centre, there is no nearest-point pair;
then python-fcl's signed distance (``fcl.distance`` with
``DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)``, i.e.
GJK/EPA) gives ``d``, the arm's deepest point ``p`` and the obstacle's point ``p_o``,
and ``n = (p - p_o)/d``: ``p - p_o = d n`` holds on both sides of contact, so the sign
is right in penetration. Should that be degenerate too, the direction from the
obstacle's centre to the capsule's centre is used, and a zero row as the last resort:
the Jacobian is always finite.

Why not python-fcl for every pair: python-fcl 0.7 evaluates capsule-box and
capsule-cylinder distances with libccd's GJK, whose results were measured here to be
off by up to 6e-5 m in distance and 1.5e-2 rad in normal direction (its
``gjk_solver_type`` setting made no difference), which makes ``dd/dq`` disagree with
finite differences of ``d`` at the 1e-4 level. fcl's (unsigned) distances from a
sphere to a box, sphere or cylinder are exact, and the analytic distances above match
them to rounding.

Frames: obstacles are given in the robot's base frame; internally every shape is placed
in pinocchio's world frame (obstacle poses mapped once at construction) so that the
joint Jacobians ``data.J`` (WORLD convention) apply directly; distances and Jacobians
do not depend on the frame.
"""

from __future__ import annotations

import math
from typing import List, Optional, Sequence, Tuple

import fcl
import numpy as np
import pinocchio as pin

from .collision_model import LinkCapsule
from .exceptions import InvalidInputError
from .obstacles import Box, Cylinder, Sphere
from .robot_model import RobotModel

__all__ = ["ArmCollisionChecker", "CORE_CONTACT_TOL"]

#: Core-segment-to-obstacle distance (m) at or below which python-fcl's EPA is used.
CORE_CONTACT_TOL = 1e-9

_NEWTON_ITERATIONS = 60
_NEWTON_TOL = 1e-15


def _rotation_z_to(axis: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third column is the unit vector along ``axis``."""
    z = axis / np.linalg.norm(axis)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    x = helper - (helper @ z) * z
    x /= np.linalg.norm(x)
    y = np.array([z[1] * x[2] - z[2] * x[1], z[2] * x[0] - z[0] * x[2], z[0] * x[1] - z[1] * x[0]])
    return np.column_stack((x, y, z))


# ---------------------------------------------------------------------------- segment vs primitive
# Each kernel takes one segment a + t u, t in [0, 1] (3-lists of floats, m) in the
# obstacle's frame (origin at its centre, base-frame axes) and returns the parameter t
# of its point nearest the obstacle. Plain floats: for the handful of pairs of an arm,
# scalar Python is several times faster than small-array numpy.


def _t_sphere(a, u) -> float:
    """Nearest segment point to the sphere's centre (the origin)."""
    uu = u[0] * u[0] + u[1] * u[1] + u[2] * u[2]
    if uu == 0.0:
        return 0.0
    t = -(a[0] * u[0] + a[1] * u[1] + a[2] * u[2]) / uu
    return 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)


def _box_slope(t: float, a, u, h) -> float:
    """f'(t)/2 of ``f(t) = sum_i max(|a_i + t u_i| - h_i, 0)^2``."""
    g = 0.0
    for ai, ui, hi in zip(a, u, h):
        x = ai + t * ui
        if x > hi:
            g += (x - hi) * ui
        elif x < -hi:
            g += (x + hi) * ui
    return g


def _t_box(a, u, h) -> float:
    """Minimizer of the squared segment-box distance ``f`` (box ``[-h, h]``).

    ``f`` is convex and piecewise quadratic, so ``f'`` is continuous, nondecreasing and
    linear between the breakpoints ``t = (+-h_i - a_i) / u_i``: the root of ``f'`` is
    found exactly by walking the breakpoints and interpolating on the piece where ``f'``
    changes sign.
    """
    g0 = _box_slope(0.0, a, u, h)
    if g0 >= 0.0:
        return 0.0
    if _box_slope(1.0, a, u, h) <= 0.0:
        return 1.0
    knots = []
    for ai, ui, hi in zip(a, u, h):
        if ui != 0.0:
            for k in ((hi - ai) / ui, (-hi - ai) / ui):
                if 0.0 < k < 1.0:
                    knots.append(k)
    knots.sort()
    knots.append(1.0)
    t0 = 0.0
    for k in knots:
        g1 = _box_slope(k, a, u, h)
        if g1 >= 0.0:
            return t0 - g0 * (k - t0) / (g1 - g0) if g1 > g0 else k
        t0, g0 = k, g1
    return 1.0


def _cylinder_slope(t: float, a, u, radius: float, half: float):
    """f'(t)/2 and f''(t)/2 of ``f = max(rho - R, 0)^2 + max(|z| - h, 0)^2``."""
    x = a[0] + t * u[0]
    y = a[1] + t * u[1]
    z = a[2] + t * u[2]
    g1 = g2 = 0.0
    rho = math.hypot(x, y)
    if rho > radius:
        drho = (x * u[0] + y * u[1]) / rho
        phi = rho - radius
        g1 += phi * drho
        g2 += drho * drho + phi * (u[0] * u[0] + u[1] * u[1] - drho * drho) / rho
    if z > half:
        g1 += (z - half) * u[2]
        g2 += u[2] * u[2]
    elif z < -half:
        g1 += (z + half) * u[2]
        g2 += u[2] * u[2]
    return g1, g2


def _t_cylinder(a, u, radius: float, half: float) -> float:
    """Minimizer of the squared segment-cylinder distance (axis z, ``|z| <= half``).

    The squared distance is convex and C1 in ``t`` (the cylinder is a disk times an
    interval), so its minimum on [0, 1] is an end point or the root of ``f'``, found by
    Newton steps kept inside a shrinking bisection bracket.
    """
    if _cylinder_slope(0.0, a, u, radius, half)[0] >= 0.0:
        return 0.0
    if _cylinder_slope(1.0, a, u, radius, half)[0] <= 0.0:
        return 1.0
    lo, hi, t = 0.0, 1.0, 0.5
    for _ in range(_NEWTON_ITERATIONS):
        g1, g2 = _cylinder_slope(t, a, u, radius, half)
        if g1 == 0.0:
            return t
        if g1 < 0.0:
            lo = t
        else:
            hi = t
        t_new = t - g1 / g2 if g2 > 0.0 else 0.5 * (lo + hi)
        if not lo < t_new < hi:
            t_new = 0.5 * (lo + hi)
        if abs(t_new - t) <= _NEWTON_TOL:
            return t_new
        t = t_new
    return t


def _closest_on_obstacle(kind: int, s, params):
    """Point of the obstacle nearest ``s`` (its own frame), as a 3-list; a sphere's centre.

    A sphere is its centre inflated by its radius, so the signed distance of a capsule
    to it is ``|s - centre| - radius - r`` whether apart or penetrating, however deep.
    """
    if kind == _BOX:
        return [min(max(si, -hi), hi) for si, hi in zip(s, params)]
    if kind == _SPHERE:
        return [0.0, 0.0, 0.0]  # the centre: sphere distances are |s - centre| - radius
    radius, half = params
    rho = math.hypot(s[0], s[1])
    scale = radius / rho if rho > radius else 1.0
    return [s[0] * scale, s[1] * scale, min(max(s[2], -half), half)]


_BOX, _SPHERE, _CYLINDER = 0, 1, 2


def _nearest_parameter(kind: int, a, u, params) -> float:
    if kind == _BOX:
        return _t_box(a, u, params)
    if kind == _SPHERE:
        return _t_sphere(a, u)
    return _t_cylinder(a, u, params[0], params[1])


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
    The python-fcl objects used for deep penetrations are built once and moved in place,
    so a checker (like a pinocchio ``data``) must not be shared between threads.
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
        self._radius = np.array([c.radius for c in capsules], dtype=float)
        self._radius_list = self._radius.tolist()
        # Column mask of each capsule: the joints supporting its link.
        mask = np.zeros((n_caps, n))
        for k, c in enumerate(capsules):
            for j in model.supports[model.frames[c.frame_id].parentJoint]:
                if j > 0:
                    mask[k, model.joints[j].idx_v] = 1.0
        self._mask = np.repeat(mask, n_obs, axis=0)

        # Obstacles in the world frame: centre and rotation world <- obstacle axes (the
        # base axes), plus the kernel parameters (half extents; radius; radius, half height).
        oMb = robot.oMbase
        self._R_ob = np.array(oMb.rotation)
        self._rotated = not np.allclose(self._R_ob, np.eye(3), atol=1e-15)
        self._obs_centers = np.array([oMb.act(np.array(o.center, dtype=float)) for o in obstacles]).reshape(n_obs, 3)
        self._obs_specs = []
        for o in obstacles:
            if isinstance(o, Box):
                self._obs_specs.append((_BOX, (0.5 * o.size).tolist(), 0.0))
            elif isinstance(o, Sphere):
                self._obs_specs.append((_SPHERE, [o.radius], o.radius))
            else:
                self._obs_specs.append((_CYLINDER, [o.radius, 0.5 * o.length], 0.0))
        self._centers_list = self._obs_centers.tolist()

        # python-fcl objects for deep penetrations (core segment touching an obstacle).
        self._request = fcl.DistanceRequest(enable_nearest_points=True, enable_signed_distance=True)
        self._fcl_obstacles = []
        for i, o in enumerate(obstacles):
            obj = o.fcl_object()
            obj.setTransform(fcl.Transform(self._R_ob.copy(), self._obs_centers[i].copy()))
            self._fcl_obstacles.append(obj)
        self._fcl_capsules = []
        self._fMc = []
        for c in capsules:
            axis = c.p1 - c.p0
            length = float(np.linalg.norm(axis))
            if length > 0.0:
                geom, fRc = fcl.Capsule(c.radius, length), _rotation_z_to(axis)
            else:
                geom, fRc = fcl.Sphere(c.radius), np.eye(3)
            self._fMc.append(pin.SE3(fRc, 0.5 * (c.p0 + c.p1)))
            self._fcl_capsules.append(fcl.CollisionObject(geom, fcl.Transform()))

    # ------------------------------------------------------------------ construction
    def with_obstacles(self, obstacles: Sequence) -> ArmCollisionChecker:
        """A new checker with the same robot and capsules and other obstacles."""
        return ArmCollisionChecker(self.robot, self.capsules, obstacles)

    # ------------------------------------------------------------------ queries
    def signed_distances(
        self, data: pin.Data, q: np.ndarray, with_jacobian: bool = True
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
        if with_jacobian:
            self.robot.compute_joint_jacobians(data, q)
        else:
            self.robot.forward(data, q)
        oMf = data.oMf
        ends = np.array([oMf[fid].homogeneous for fid in self._frame_ids]) @ self._ends_h  # (C, 4, 2)
        A = ends[:, :3, 0]
        U = ends[:, :3, 1] - A
        A_list, U_list = A.tolist(), U.tolist()
        rotated = self._rotated
        if rotated:
            U_loc = (U @ self._R_ob).tolist()
            R = self._R_ob.tolist()
        d = []
        rows = [] if with_jacobian else None
        for ci in range(len(A_list)):
            a_w, u_w = A_list[ci], U_list[ci]
            r = self._radius_list[ci]
            for oi, (kind, params, offset) in enumerate(self._obs_specs):
                cx, cy, cz = self._centers_list[oi]
                if rotated:
                    a = (A[ci] - self._obs_centers[oi]) @ self._R_ob
                    a = a.tolist()
                    u = U_loc[ci]
                else:
                    a = [a_w[0] - cx, a_w[1] - cy, a_w[2] - cz]
                    u = u_w
                t = _nearest_parameter(kind, a, u, params)
                sl = [a[0] + t * u[0], a[1] + t * u[1], a[2] + t * u[2]]
                cl = _closest_on_obstacle(kind, sl, params)
                vx, vy, vz = sl[0] - cl[0], sl[1] - cl[1], sl[2] - cl[2]
                g = math.sqrt(vx * vx + vy * vy + vz * vz)
                if g <= CORE_CONTACT_TOL:
                    dk, p, nrm = self._deep(data, ci * self._n_obs + oi)
                    d.append(dk)
                    if with_jacobian:
                        px, py, pz = p.tolist()
                        nx, ny, nz = nrm.tolist()
                        rows.append([nx, ny, nz, py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx])
                    continue
                d.append(g - offset - r)
                if not with_jacobian:
                    continue
                nx, ny, nz = vx / g, vy / g, vz / g
                if rotated:
                    nx, ny, nz = (
                        R[0][0] * nx + R[0][1] * ny + R[0][2] * nz,
                        R[1][0] * nx + R[1][1] * ny + R[1][2] * nz,
                        R[2][0] * nx + R[2][1] * ny + R[2][2] * nz,
                    )
                # Arm point p = s (world) on the core; row [n; p x n] maps the WORLD
                # joint Jacobian to dd/dq = n^T (Jv_o - [p]x Jw).
                px, py, pz = a_w[0] + t * u_w[0], a_w[1] + t * u_w[1], a_w[2] + t * u_w[2]
                rows.append([nx, ny, nz, py * nz - pz * ny, pz * nx - px * nz, px * ny - py * nx])
        d = np.array(d)
        if not with_jacobian:
            return d, None
        D = np.array(rows) @ data.J
        D *= self._mask
        return d, D

    def _deep(self, data: pin.Data, k: int):
        """python-fcl signed distance of pair ``k`` (core touching the obstacle): d, p_arm, n (world)."""
        ci, oi = divmod(k, self._n_obs)
        oMc = data.oMf[self._frame_ids[ci]] * self._fMc[ci]
        cap = self._fcl_capsules[ci]
        cap.setRotation(oMc.rotation)
        cap.setTranslation(oMc.translation)
        result = fcl.DistanceResult()
        dk = float(fcl.distance(cap, self._fcl_obstacles[oi], self._request, result))
        p_arm, p_obs = (np.asarray(p, dtype=float) for p in result.nearest_points)
        v = p_arm - p_obs
        if float(np.linalg.norm(v)) > 1e-12 and abs(dk) > 1e-12:
            return dk, p_arm, v / dk
        v = oMc.translation - self._obs_centers[oi]
        norm = float(np.linalg.norm(v))
        return dk, p_arm, (v / norm if norm > 0.0 else np.zeros(3))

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

    def __repr__(self) -> str:
        return f"ArmCollisionChecker(capsules={len(self.capsules)}, obstacles={len(self.obstacles)})"
