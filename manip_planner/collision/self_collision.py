r"""Self-collision: signed distances between capsules of non-adjacent links, with Jacobians.

The arm's links are the capsules of :func:`~manip_planner.collision.capsules.derive_link_capsules`
(with ``include_fixed=True``: the base link takes part). For a pair of capsules
``A = S_1 + B(r_1)`` and ``B = S_2 + B(r_2)`` on two links, with core segments
``S_k = [a_k, a_k + u_k]``,

.. math::

    d = |s_1 - s_2| - r_1 - r_2, \qquad
    \frac{\partial d}{\partial q} = n^T \left(J_{s_1}(q) - J_{s_2}(q)\right),
    \quad n = \frac{s_1 - s_2}{|s_1 - s_2|}

where ``s_1, s_2`` are the closest points of the two segments (envelope theorem: their
sliding does not change ``d`` to first order). This is the exact signed distance at any
depth: the Minkowski difference of two segments is a flat parallelogram, so two cores
that cross have penetration depth 0 and the capsules' depth is ``r_1 + r_2`` minus the
core distance.

Closest points of two segments (closed form, vectorized over all pairs and states):
minimize ``|a_1 + s u_1 - a_2 - t u_2|^2`` over ``[0, 1]^2``; the unconstrained
``s`` is clamped, ``t`` follows and is clamped, and ``s`` is recomputed for a clamped
``t``. Degenerate cases have fixed answers, never an iteration: a zero-length segment
(a sphere) takes parameter 0; parallel segments (``|u_1 x u_2|^2 <= 1e-12 |u_1|^2
|u_2|^2``) take ``s = 0``; crossing cores (``|s_1 - s_2| <= CORE_CONTACT_TOL``) take
``n = u_1 x u_2 / |u_1 x u_2|`` (the parallelogram's normal), or a fixed perpendicular
of ``u_1`` when that vanishes, oriented from the second capsule's centre towards the
first's: a valid subgradient, so the Jacobian is always finite.

Which pairs are checked (:func:`self_collision_pairs`)
------------------------------------------------------
Never: two capsules on the same rigid body (same parent joint) or on adjacent bodies
(one joint apart: their capsules overlap at the joint by construction). With an SRDF
(text, as MoveIt's ``robot_description_semantic``), its ``<disable_collisions link1
link2>`` pairs are not checked either, whatever their ``reason``. The rules of MoveIt's
setup assistant are applied to the capsules themselves, over ``PAIR_SAMPLES`` seeded
random configurations within the limits: with or without an SRDF, pairs in contact at
the zero configuration (clipped into the limits; "Default") or in every sample
("Always") are not checked (capsules are larger than the meshes, so such a pair would
mark the rest pose as self-colliding); without an SRDF, pairs in contact in no sample
("Never") are not checked either. On the UR10 with its shipped SRDF the "Default" rule
drops forearm-wrist_2 (capsules 2 mm into each other at zero, meshes apart), whose
meshes can still touch (0.8 % of random configurations): the one pair the independent
mesh check sees and the factors do not.

Cost (METHOD.md section 15): hinge ``max(0, eps_self - d)`` per pair, on the support states
and the GP-interpolated states, as the obstacle factors (:mod:`manip_planner.factors.collision`),
all pairs of all states of a trajectory in one evaluation (METHOD.md section 17).
"""

from __future__ import annotations

import math
from typing import FrozenSet, List, Mapping, Optional, Sequence, Tuple

import numpy as np
import pinocchio as pin

from manip_planner.collision.capsule_batch import CapsuleKinematics, ChainKinematics, SelfDistances
from manip_planner.collision.capsules import LinkCapsule
from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.robot_model import RobotModel

__all__ = [
    "SelfCollisionChecker",
    "self_collision_pairs",
    "self_collision_shapes",
    "srdf_disabled_pairs",
    "segment_distances",
    "ChainKinematics",
    "PAIR_SAMPLES",
    "CORE_CONTACT_TOL",
]

#: Seeded random configurations that classify capsule pairs as "Always" / "Never" in contact.
PAIR_SAMPLES = 1000
#: Distance of two core segments (m) at or below which they count as crossing.
CORE_CONTACT_TOL = 1e-12
_PARALLEL_TOL = 1e-12


def srdf_disabled_pairs(srdf_xml: str) -> FrozenSet[FrozenSet[str]]:
    """The ``disable_collisions`` link pairs of an SRDF document.

    Raises
    ------
    InvalidInputError
        Field ``srdf``: not parseable XML, no ``<robot>`` root, or a
        ``disable_collisions`` element without ``link1``/``link2``.
    """
    import xml.etree.ElementTree as ET

    if not isinstance(srdf_xml, str):
        raise InvalidInputError("srdf", type(srdf_xml).__name__, "must be the SRDF text")
    try:
        root = ET.fromstring(srdf_xml)
    except ET.ParseError as exc:
        raise InvalidInputError("srdf", srdf_xml[:80], f"cannot be parsed: {exc}") from None
    if root.tag != "robot":
        raise InvalidInputError("srdf", root.tag, "not an SRDF document (root element must be <robot>)")
    pairs = set()
    for k, elem in enumerate(root.iter("disable_collisions")):
        a, b = elem.get("link1"), elem.get("link2")
        if not a or not b:
            raise InvalidInputError(f"srdf.disable_collisions[{k}]", dict(elem.attrib), "needs link1 and link2")
        pairs.add(frozenset((a, b)))
    return frozenset(pairs)


def segment_distances(A1, U1, A2, U2):
    """Closest points of segment pairs ``[a1, a1 + u1]``, ``[a2, a2 + u2]``, vectorized.

    Parameters
    ----------
    A1, U1, A2, U2 : np.ndarray
        Shape (K, 3): start points and axes, m.

    Returns
    -------
    dist : np.ndarray
        Shape (K,): distance of the segments, m.
    P1, P2 : np.ndarray
        Shape (K, 3): closest points on each segment.
    """
    W = np.stack((U1, U2, A1 - A2))  # (3, K, 3)
    G = np.einsum("aki,bki->kab", W, W)  # Gram matrix per pair
    a, b, c, e, f = G[:, 0, 0], G[:, 0, 1], G[:, 0, 2], G[:, 1, 1], G[:, 1, 2]
    denom = a * e - b * b
    a_ok, e_ok = a > 0.0, e > 0.0
    a_safe = np.where(a_ok, a, 1.0)
    e_safe = np.where(e_ok, e, 1.0)
    general = denom > _PARALLEL_TOL * a * e
    # s: unconstrained minimizer (general), 0 for parallel segments or a point, the
    # nearest parameter to the second segment's point when that one is a point
    s = np.where(general, (b * f - c * e) / np.where(general, denom, 1.0), 0.0)
    s = np.where(e_ok, s, -c / a_safe)
    s = np.clip(np.where(a_ok, s, 0.0), 0.0, 1.0)
    t = (b * s + f) / e_safe
    t_clipped = np.clip(np.where(e_ok, t, 0.0), 0.0, 1.0)
    # a clamped t moves s to the point nearest the clamped end
    s = np.where(a_ok & (t != t_clipped) & e_ok, np.clip((b * t_clipped - c) / a_safe, 0.0, 1.0), s)
    P1 = A1 + s[:, None] * U1
    P2 = A2 + t_clipped[:, None] * U2
    V = P1 - P2
    return np.sqrt(np.einsum("ki,ki->k", V, V)), P1, P2


def _contact_normals(V, dist, U1, U2, M12):
    """Unit normals from the second capsule to the first; fixed directions for crossing cores."""
    N = V / np.where(dist > CORE_CONTACT_TOL, dist, 1.0)[:, None]
    if dist.min() <= CORE_CONTACT_TOL:
        for k in np.flatnonzero(dist <= CORE_CONTACT_TOL):
            c = np.cross(U1[k], U2[k])
            nc = float(np.linalg.norm(c))
            if nc <= _PARALLEL_TOL * max(float(np.linalg.norm(U1[k]) * np.linalg.norm(U2[k])), 1e-300):
                u = U1[k] if np.any(U1[k]) else U2[k]
                c = _perpendicular(u)
                nc = 1.0
            n = c / nc
            if n @ M12[k] < 0.0:
                n = -n
            N[k] = n
    return N


def _perpendicular(u: np.ndarray) -> np.ndarray:
    if not np.any(u):
        return np.array([0.0, 0.0, 1.0])
    e = np.zeros(3)
    e[int(np.argmin(np.abs(u)))] = 1.0
    v = np.cross(u, e)
    return v / np.linalg.norm(v)


class SelfCollisionChecker:
    """Signed distances between capsules of the arm's links and their Jacobians.

    Parameters
    ----------
    robot : RobotModel
    capsules : sequence of LinkCapsule
        Link shapes, e.g. ``derive_link_capsules(robot, include_fixed=True)``.
    pairs : sequence of (int, int), optional
        Indices into ``capsules`` of the checked pairs; default
        ``self_collision_pairs(robot, capsules, srdf_xml)``.
    srdf_xml : str, optional
        SRDF text whose ``disable_collisions`` pairs are not checked.

    Attributes
    ----------
    pairs : tuple of (int, int)
    pair_names : list of (str, str)
        Link names of each pair.
    n_pairs : int
        P.

    Raises
    ------
    InvalidInputError
        On capsules that do not belong to ``robot``, invalid pair indices or SRDF text.

    Notes
    -----
    Keeps only caches (index rows per batch size; the placements of the last batch,
    shared with the robot's other checkers, replaced atomically; for models outside
    :class:`ChainKinematics`, a pinocchio work buffer per thread): safe to share between
    factors and threads.
    """

    def __init__(
        self,
        robot: RobotModel,
        capsules: Sequence[LinkCapsule],
        pairs: Optional[Sequence[Tuple[int, int]]] = None,
        srdf_xml: Optional[str] = None,
    ):
        if not isinstance(robot, RobotModel):
            raise InvalidInputError("robot", robot, "must be a RobotModel")
        capsules = tuple(capsules)
        model = robot.pin_model
        for c in capsules:
            if not isinstance(c, LinkCapsule):
                raise InvalidInputError("capsules", c, "must be LinkCapsule instances")
            if c.frame_id >= model.nframes or model.frames[c.frame_id].name != c.link:
                raise InvalidInputError("capsules", c, "frame_id does not name the link in this robot model")
        self.robot = robot
        self.capsules = capsules
        n = robot.n_dof
        self._n = n
        C = len(capsules)
        self._radius = np.array([c.radius for c in capsules], dtype=float)
        if pairs is None:
            pairs = self_collision_pairs(robot, capsules, srdf_xml)
        checked = []
        for p in pairs:
            try:
                i, j = (int(v) for v in p)
            except (TypeError, ValueError):
                raise InvalidInputError("pairs", p, "must be pairs of capsule indices") from None
            if not (0 <= i < C and 0 <= j < C) or i == j:
                raise InvalidInputError("pairs", p, f"capsule indices must be distinct and in [0, {C})")
            checked.append((i, j))
        self.pairs = tuple(checked)
        self.pair_names: List[Tuple[str, str]] = [(capsules[i].link, capsules[j].link) for i, j in self.pairs]
        self.n_pairs = len(self.pairs)
        self._I = np.array([i for i, _ in self.pairs], dtype=int)
        self._J = np.array([j for _, j in self.pairs], dtype=int)
        self._rsum = self._radius[self._I] + self._radius[self._J] if self.n_pairs else np.zeros(0)
        # bounding balls of the capsules (centred mid-core), with a relative margin for rounding
        rho = np.array([0.5 * float(np.linalg.norm(np.subtract(c.p1, c.p0))) + c.radius for c in capsules])
        rho *= 1.0 + 1e-12
        self._rho_sum = rho[self._I] + rho[self._J] if self.n_pairs else np.zeros(0)
        self._pair_map = np.zeros((C, self.n_pairs))  # +1 at the first capsule of a pair, -1 at the second
        self._pair_map[self._I, np.arange(self.n_pairs)] = 1.0
        self._pair_map[self._J, np.arange(self.n_pairs)] = -1.0
        self._kin = CapsuleKinematics(robot, capsules)
        self._row_cache: dict = {}

    @classmethod
    def for_robot(
        cls,
        robot: RobotModel,
        capsules: Optional[Sequence[LinkCapsule]] = None,
        srdf_xml: Optional[str] = None,
        pairs: Optional[Sequence[Tuple[int, int]]] = None,
        fitted: Optional[Mapping[str, Sequence[tuple]]] = None,
    ) -> SelfCollisionChecker:
        """The checker of a planner: the shapes of :func:`self_collision_shapes` (``fitted`` as
        there), pairs by :func:`self_collision_pairs` unless ``pairs`` (indices into those
        shapes, e.g. that selection kept across processes by
        :mod:`manip_planner.io.self_collision_cache`) are given."""
        return cls(robot, self_collision_shapes(robot, capsules, fitted), pairs=pairs, srdf_xml=srdf_xml)

    # ------------------------------------------------------------------ batched kernel
    def _pair_geometry(self, A, U, cutoff: Optional[float] = None):
        """d (K,), P1, P2, N (K, 3) for stacked capsule segments A, U of shape (S, C, 3).

        With ``cutoff``, pairs whose lower bound (distance of the capsules' bounding balls,
        centred mid-core with radius ``|u|/2 + r``) is at least ``cutoff`` get that bound
        and NaN points.
        """
        S, C = A.shape[0], A.shape[1]
        i1, i2, rsum, rho = self._pair_rows(S, C)
        Af, Uf = A.reshape(-1, 3), U.reshape(-1, 3)
        near = None
        if cutoff is not None:
            # centre differences of every (state, pair) as one product with the +-1 pair map
            gap = np.matmul((A + 0.5 * U).transpose(0, 2, 1), self._pair_map)  # (S, 3, P)
            lb = np.sqrt(np.einsum("sip,sip->sp", gap, gap)).reshape(-1) - rho
            near = np.flatnonzero(lb < cutoff)
            if near.size == lb.size:
                near = None
            else:
                d = lb
                P1, P2, N = np.full((3, lb.size, 3), np.nan)
                if near.size == 0:
                    return d, P1, P2, N
                i1, i2, rsum = i1[near], i2[near], rsum[near]
        A1, U1, A2, U2 = Af[i1], Uf[i1], Af[i2], Uf[i2]
        dist, Q1, Q2 = segment_distances(A1, U1, A2, U2)
        if dist.min() <= CORE_CONTACT_TOL:
            M = _contact_normals(Q1 - Q2, dist, U1, U2, (A1 + 0.5 * U1) - (A2 + 0.5 * U2))
        else:
            M = (Q1 - Q2) / dist[:, None]
        if near is None:
            return dist - rsum, Q1, Q2, M
        d[near], P1[near], P2[near], N[near] = dist - rsum, Q1, Q2, M
        return d, P1, P2, N

    def _pair_rows(self, S: int, C: int):
        """Rows of the first and second capsule of every (state, pair) in the (S C, 3) stacks, the
        radius sums and the sums of the bounding-ball radii ``|u|/2 + r``; cached per S."""
        cached = self._row_cache.get(S)
        if cached is None:
            base = (np.arange(S) * C)[:, None]
            cached = (
                (base + self._I).reshape(-1),
                (base + self._J).reshape(-1),
                np.tile(self._rsum, S),
                np.tile(self._rho_sum, S),
            )
            if len(self._row_cache) > 16:
                self._row_cache.clear()
            self._row_cache[S] = cached
        return cached

    def evaluate(self, Q: np.ndarray, cutoff: Optional[float] = None) -> SelfDistances:
        """Signed distances of all checked pairs at K configurations in one vectorized pass
        (METHOD.md section 17).

        Parameters
        ----------
        Q : np.ndarray
            Shape (K, n): configurations, rad (finite; not checked here, see
            :meth:`signed_distances_batch`).
        cutoff : float, optional
            Distance, m, beyond which a pair's exact value is not needed: a pair whose
            lower bound (distance between the capsules' bounding balls: centred mid-core,
            radius half the core length plus the capsule radius, 1e-12 larger for
            rounding) is at least ``cutoff`` gets that bound as ``d`` and NaN nearest
            points. None: every pair exact.

        Returns
        -------
        SelfDistances
            ``d`` (K, P), m, ordered as :attr:`pair_names`, plus the nearest core points
            and normals that :meth:`jacobian_rows` needs.
        """
        K, P = Q.shape[0], self.n_pairs
        T = self._kin.placements(Q)
        A, U = self._kin.segments(T)
        d, P1, P2, N = self._pair_geometry(A, U, cutoff)
        return SelfDistances(Q, T, d.reshape(K, P), P1.reshape(K, P, 3), P2.reshape(K, P, 3), N.reshape(K, P, 3))

    def jacobian_rows(self, geometry: SelfDistances, states: np.ndarray, pairs: np.ndarray) -> np.ndarray:
        """``dd/dq`` (R, n), m/rad, of the pairs ``pairs`` (R,) at the states ``states`` (R,) of ``geometry``:
        ``n^T (J_p1 - J_p2)``, each point's Jacobian masked by the joints that move its capsule."""
        states, pairs = np.asarray(states, dtype=np.int64), np.asarray(pairs, dtype=np.int64)
        if states.size == 0:
            return np.zeros((0, self._n))
        N = geometry.N[states, pairs]
        R = states.size
        rows = self._kin.rows_at(
            geometry,
            np.concatenate((states, states)),
            np.concatenate((self._I[pairs], self._J[pairs])),
            np.concatenate((geometry.P1[states, pairs], geometry.P2[states, pairs])),
            np.concatenate((N, N)),
        )
        return rows[:R] - rows[R:]

    def distances_and_jacobians(self, Q: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
        """All distances ``d`` (K, P), m, and their Jacobians ``D`` (K, P, n), m/rad, at Q (K, n)."""
        geometry = self.evaluate(np.asarray(Q, dtype=float))
        K, P = geometry.d.shape
        states, pairs = np.divmod(np.arange(K * P), P)
        return geometry.d, self.jacobian_rows(geometry, states, pairs).reshape(K, P, self._n)

    # ------------------------------------------------------------------ queries
    def signed_distances(
        self, data: Optional[pin.Data], q: np.ndarray, with_jacobian: bool = True
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """Signed distances of all checked pairs and their Jacobian.

        Parameters
        ----------
        data : pinocchio.Data or None
            Unused (the batched kernel has its own buffers); kept for symmetry with
            :meth:`ArmCollisionChecker.signed_distances`.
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
            Shape (P, n): ``dd/dq``, m/rad.

        Raises
        ------
        InvalidInputError
            When ``q`` has the wrong length or a non-finite entry.
        """
        q = np.asarray(q, dtype=float)
        if q.shape != (self._n,) or not math.isfinite(q.sum()):
            q = self.robot.check_q(q)
        d, D = self.signed_distances_batch(data, q[None, :], with_jacobian)
        return d[0], (D[0] if with_jacobian else None)

    def signed_distances_batch(
        self, data: Optional[pin.Data], Q: np.ndarray, with_jacobian: bool = True
    ) -> Tuple[np.ndarray, Optional[np.ndarray]]:
        """:meth:`signed_distances` of several configurations in one vectorized pass.

        Parameters
        ----------
        data : pinocchio.Data or None
            Unused (see :meth:`signed_distances`).
        Q : np.ndarray
            Shape (m, n): configurations, rad.

        Returns
        -------
        d : np.ndarray
            Shape (m, P), m.
        D : np.ndarray or None
            Shape (m, P, n), m/rad.
        """
        Q = np.asarray(Q, dtype=float)
        if Q.ndim != 2 or Q.shape[1] != self._n or not np.all(np.isfinite(Q)):
            raise InvalidInputError("Q", Q.shape, f"must be finite, shape (m, {self._n})")
        m = Q.shape[0]
        if self.n_pairs == 0:
            return np.zeros((m, 0)), (np.zeros((m, 0, self._n)) if with_jacobian else None)
        if not with_jacobian:
            return self.evaluate(Q).d, None
        return self.distances_and_jacobians(Q)

    def min_clearance(self, data: pin.Data, q: np.ndarray) -> Tuple[float, str, str]:
        """The smallest signed distance over the checked pairs: (m, link, link); ``inf`` without pairs."""
        d, _ = self.signed_distances(data, q, with_jacobian=False)
        if d.size == 0:
            return math.inf, "", ""
        k = int(np.argmin(d))
        return float(d[k]), self.pair_names[k][0], self.pair_names[k][1]

    def min_clearance_along(self, data: pin.Data, positions: np.ndarray) -> Tuple[float, str, str, int]:
        """Smallest signed distance over configurations ``positions`` (K, n): (m, link, link, index).

        Exact (the pair holding the minimum is computed in closed form); ``data`` is unused.
        Raises :class:`InvalidInputError` when ``positions`` is not a finite (K, n) array.
        """
        positions = np.asarray(positions, dtype=float)
        if self.n_pairs == 0 or positions.shape[0] == 0:
            return math.inf, "", "", -1
        if positions.ndim != 2 or positions.shape[1] != self._n or not np.all(np.isfinite(positions)):
            raise InvalidInputError("Q", positions.shape, f"must be finite, shape (m, {self._n})")
        # Two passes, as ArmCollisionChecker.min_clearance_along: the exact minimum over every
        # 16th configuration bounds the answer from above, so pairs whose lower bound is beyond
        # it cannot hold the minimum and are not computed exactly.
        A, U = self._kin.segments(self._kin.placements(positions))
        step = max(1, positions.shape[0] // 16)
        bound = float(self._pair_geometry(A[::step], U[::step])[0].min())
        d = self._pair_geometry(A, U, bound + 1e-6)[0].reshape(positions.shape[0], self.n_pairs)
        k, p = np.unravel_index(int(np.argmin(d)), d.shape)
        return float(d[k, p]), self.pair_names[p][0], self.pair_names[p][1], int(k)

    def __repr__(self) -> str:
        return f"SelfCollisionChecker(capsules={len(self.capsules)}, pairs={self.n_pairs})"


def self_collision_shapes(
    robot: RobotModel,
    capsules: Optional[Sequence[LinkCapsule]] = None,
    fitted: Optional[Mapping[str, Sequence[tuple]]] = None,
) -> Tuple[LinkCapsule, ...]:
    """The capsules of a planner's self-collision checker: ``capsules`` (default derived from
    the URDF) plus the derived capsules of links fixed to the base (which replace given ones
    of the same link). ``fitted`` (``link -> ((p0, p1, radius), ...)``, capsules fitted to
    the robot's meshes, as for :func:`~manip_planner.collision.capsules.derive_link_capsules`)
    gives the base links' shapes of an arm without a shipped table (METHOD.md section 28)."""
    from manip_planner.collision.capsules import derive_link_capsules

    derived = derive_link_capsules(robot, include_fixed=True, fitted=fitted)
    if capsules is None:
        return tuple(derived)
    model = robot.pin_model
    base = tuple(c for c in derived if model.frames[c.frame_id].parentJoint == 0)
    return base + tuple(c for c in tuple(capsules) if c.link not in {b.link for b in base})


def self_collision_pairs(
    robot: RobotModel, capsules: Sequence[LinkCapsule], srdf_xml: Optional[str] = None
) -> Tuple[Tuple[int, int], ...]:
    """Capsule index pairs checked for self-collision (rule in the module docstring).

    Parameters
    ----------
    robot : RobotModel
    capsules : sequence of LinkCapsule
    srdf_xml : str, optional
        SRDF text (not a path); its ``disable_collisions`` pairs are excluded.

    Returns
    -------
    tuple of (int, int)
        ``(i, j)`` with ``i < j``, indices into ``capsules``.

    Raises
    ------
    InvalidInputError
        Invalid SRDF text, or an SRDF naming none of the capsules' links (another robot's).
    """
    model = robot.pin_model
    capsules = tuple(capsules)
    disabled = srdf_disabled_pairs(srdf_xml) if srdf_xml is not None else None
    if disabled is not None and disabled:
        links = {c.link for c in capsules}
        named = {name for pair in disabled for name in pair}
        if not links & named:
            raise InvalidInputError(
                "srdf", sorted(named)[:6], f"names none of the robot's links {sorted(links)}: another robot's SRDF?"
            )
    candidates = []
    for i in range(len(capsules)):
        for j in range(i + 1, len(capsules)):
            ci, cj = capsules[i], capsules[j]
            ji = model.frames[ci.frame_id].parentJoint
            jj = model.frames[cj.frame_id].parentJoint
            if ci.link == cj.link or ji == jj or model.parents[ji] == jj or model.parents[jj] == ji:
                continue
            if disabled is not None and frozenset((ci.link, cj.link)) in disabled:
                continue
            candidates.append((i, j))
    if not candidates:
        return ()
    d_zero, ever, always = _sampled_contacts(robot, capsules, tuple(candidates))
    keep = (d_zero >= 0.0) & ~always
    if disabled is None:
        keep &= ever
    return tuple(p for k, p in enumerate(candidates) if keep[k])


_CONTACT_CACHE: dict = {}


def _sampled_contacts(robot: RobotModel, capsules: Tuple[LinkCapsule, ...], pairs: Tuple[Tuple[int, int], ...]):
    """Per pair: capsule distance at the zero configuration, and whether the capsules touch in
    any / every one of ``PAIR_SAMPLES`` seeded random configurations (cached per robot and shapes)."""
    key = (id(robot), capsules, pairs)
    hit = _CONTACT_CACHE.get(key)
    if hit is not None and hit[0] is robot:
        return hit[1]
    checker = SelfCollisionChecker(robot, capsules, pairs=pairs)
    data = robot.create_data()
    lim = robot.limits
    q_zero = np.clip(np.zeros(robot.n_dof), lim.lower, lim.upper)
    rng = np.random.default_rng(0)
    samples = rng.uniform(lim.lower, lim.upper, size=(PAIR_SAMPLES, robot.n_dof))
    d_zero, _ = checker.signed_distances(data, q_zero, with_jacobian=False)
    d_samples, _ = checker.signed_distances_batch(data, samples, with_jacobian=False)
    out = (d_zero, np.any(d_samples < 0.0, axis=0), np.all(d_samples < 0.0, axis=0))
    if len(_CONTACT_CACHE) > 32:
        _CONTACT_CACHE.clear()
    _CONTACT_CACHE[key] = (robot, out)
    return out
