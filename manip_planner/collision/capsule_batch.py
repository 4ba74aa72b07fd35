r"""Capsule core segments and point Jacobians for many configurations at once (METHOD.md section 17).

The batched distance kernels (:meth:`ArmCollisionChecker.evaluate
<manip_planner.collision.arm.ArmCollisionChecker.evaluate>`, :meth:`SelfCollisionChecker.evaluate
<manip_planner.collision.self_collision.SelfCollisionChecker.evaluate>`) need, for K
configurations ``Q`` (K, n):

* the world placements ``oMi`` of every joint, (K, njoints, 4, 4);
* each capsule's core segment ``[a, a + u]`` in the world frame, (K, C, 3) each;
* for a few (state, capsule, point, normal) rows, the row ``n^T J_p(q)`` (m/rad), with
  ``J_p = Jv - [p]_x Jw`` the Jacobian of a point ``p`` rigidly attached to the
  capsule's link and ``J = [Jv; Jw]`` pinocchio's WORLD joint Jacobian, masked by the
  joints that move the capsule: ``n^T Jv + (p x n)^T Jw``.

:class:`ChainKinematics` computes placements and Jacobians in numpy, vectorized over
states, for chains of revolute or prismatic joints about a frame axis (the UR10, the
Panda); other models go through pinocchio state by state (same results to rounding).
"""

from __future__ import annotations

import threading
import weakref
from typing import Optional, Sequence

import numpy as np
import pinocchio as pin

from manip_planner.collision.capsules import LinkCapsule
from manip_planner.kinematics.robot_model import RobotModel

__all__ = [
    "ChainKinematics",
    "CapsuleKinematics",
    "BatchGeometry",
    "ObstacleDistances",
    "SelfDistances",
    "cross_rows",
    "shared_chain_kinematics",
]

_AXES = {"X": 0, "Y": 1, "Z": 2}


def cross_rows(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross products of (..., 3) arrays (cheaper than ``np.cross`` on small arrays)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


class ChainKinematics:
    """Forward kinematics of many configurations at once, in numpy (vectorized over states).

    For models whose joints are all 1-DOF revolute or prismatic joints about a frame axis
    (pinocchio's ``JointModelR{X,Y,Z}``, ``JointModelP{X,Y,Z}``: the UR10 and the Panda):
    ``oMi[j] = oMi[parent(j)] * jointPlacement[j] * exp(axis q_j)`` for every state in a
    few array operations, instead of one pinocchio call and one placement read per state
    and frame. Checked against pinocchio in the tests. ``supported`` is False for other
    models, whose callers use pinocchio state by state.

    Attributes
    ----------
    supported : bool
    """

    def __init__(self, model: pin.Model):
        self.njoints = model.njoints
        self.parents = [int(model.parents[j]) for j in range(model.njoints)]
        self.placements = [np.array(model.jointPlacements[j].homogeneous) for j in range(model.njoints)]
        self.kinds, self.axes, self.idx_q, self.idx_v = [None], [None], [None], [None]
        self.supported = True
        for j in range(1, model.njoints):
            joint = model.joints[j]
            name = joint.shortname()
            kind, axis = name[10:11], name[11:12]
            ok = joint.nq == 1 and joint.nv == 1 and name.startswith("JointModel") and len(name) == 12
            if not (ok and kind in "RP" and axis in _AXES):
                self.supported = False
                break
            self.kinds.append(kind)
            self.axes.append(_AXES[axis])
            self.idx_q.append(joint.idx_q)
            self.idx_v.append(joint.idx_v)

    def _motion_maps(self) -> None:
        """Per joint, ``jointPlacement[j] exp(axis q_j) = E0 + f1(q_j) E1 + f2(q_j) E2`` as one (12, 4)
        matrix ``[E0^T; E1^T; E2^T]``: ``(cos, sin)`` for a revolute joint (``E1``, ``E2`` mix the two
        rotation columns about the axis), ``(q, 0)`` for a prismatic one (``E1`` shifts the translation)."""
        self._maps = [None]
        for j in range(1, self.njoints):
            P, a = self.placements[j], self.axes[j]
            E = np.zeros((3, 4, 4))
            if self.kinds[j] == "R":
                b, c = (a + 1) % 3, (a + 2) % 3
                E[0, :, a], E[0, :, 3] = P[:, a], P[:, 3]
                E[1, :, b], E[1, :, c] = P[:, b], P[:, c]  # cos q
                E[2, :, b], E[2, :, c] = P[:, c], -P[:, b]  # sin q
            else:
                E[0] = P
                E[1, :, 3] = P[:, a]  # q
            self._maps.append(np.ascontiguousarray(E.transpose(0, 2, 1).reshape(12, 4)))

    def placements_of(self, Q: np.ndarray) -> np.ndarray:
        """World placements ``oMi`` of every joint, shape (S, njoints, 4, 4), for states Q (S, nq).

        ``oMi[j] = oMi[parent] jointPlacement[j] exp(axis q_j)``: the joint motion only
        mixes two rotation columns (revolute) or shifts the translation (prismatic), so
        ``jointPlacement[j] exp(axis q_j)`` is a fixed map with two coefficients
        (:meth:`_motion_maps`), applied to the columns of ``[R t]`` of ``oMi[parent]``
        of all states with one matrix product per joint (states innermost).
        """
        if getattr(self, "_maps", None) is None:
            self._motion_maps()
        S = Q.shape[0]
        cols = np.empty((self.njoints, 4, 3 * S))  # column l of [R t], rows (row r, state s)
        cols[0] = np.repeat(self.placements[0][:3].T, S, axis=1)
        Qt = np.ascontiguousarray(Q.T)
        cq, sq = np.cos(Qt), np.sin(Qt)
        for j in range(1, self.njoints):
            X = (self._maps[j] @ cols[self.parents[j]]).reshape(3, 4, 3, S)
            out = cols[j].reshape(4, 3, S)
            i = self.idx_q[j]
            if self.kinds[j] == "R":
                np.multiply(X[1], cq[i], out=out)
                out += X[0]
                out += X[2] * sq[i]
            else:
                np.multiply(X[1], Qt[i], out=out)
                out += X[0]
        T = np.empty((S, self.njoints, 4, 4))
        T[:, :, :3, :] = cols.reshape(self.njoints, 4, 3, S).transpose(3, 0, 2, 1)
        T[:, :, 3, :3] = 0.0
        T[:, :, 3, 3] = 1.0
        return T

    def world_jacobians(self, T: np.ndarray, nv: int, rows: Optional[np.ndarray] = None) -> np.ndarray:
        """pinocchio's WORLD joint Jacobians ``data.J`` for placements ``T``, shape (S, 6, nv).

        Column of joint j: ``[o_j x w_j; w_j]`` (revolute, ``w_j`` its axis in the world)
        or ``[w_j; 0]`` (prismatic): the twist at the world origin. ``rows``: only the
        states ``T[rows]`` (R,), shape (R, 6, nv).
        """
        if getattr(self, "_jac_index", None) is None or self._jac_index[0].shape[0] != nv:
            joint_of_v = np.zeros(nv, dtype=np.int64)
            for j in range(1, self.njoints):
                joint_of_v[self.idx_v[j]] = j
            r = np.arange(3)[None, :]
            axes = np.array([self.axes[j] for j in joint_of_v])[:, None]
            prismatic = np.array([self.kinds[j] == "P" for j in joint_of_v])
            self._jac_index = (joint_of_v[:, None] * 16 + r * 4 + axes, joint_of_v[:, None] * 16 + r * 4 + 3, prismatic)
        w_index, o_index, prismatic = self._jac_index
        Tf = T.reshape(T.shape[0], -1)
        if rows is not None:
            Tf = Tf[rows]
        W = Tf[:, w_index]  # (S, nv, 3) joint axes
        J = np.empty((Tf.shape[0], 6, nv))
        J[:, :3, :] = cross_rows(Tf[:, o_index], W).transpose(0, 2, 1)
        J[:, 3:, :] = W.transpose(0, 2, 1)
        if prismatic.any():
            J[:, :3, prismatic] = J[:, 3:, prismatic]
            J[:, 3:, prismatic] = 0.0
        return J


_SHARED_KINEMATICS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


class _Placements:
    """The placements of one robot, shared by its checkers, remembering the last batch of states.

    The obstacle and self-collision groups of a graph evaluate the same stacked
    configurations one after the other; the second reuses the first's placements. The
    memo is one ``(bytes, T)`` tuple replaced atomically, so concurrent callers at worst
    recompute.
    """

    def __init__(self, robot: RobotModel):
        self.chain = ChainKinematics(robot.pin_model)
        self._memo = None

    def of(self, Q: np.ndarray) -> np.ndarray:
        key = Q.tobytes()
        memo = self._memo
        if memo is not None and memo[0] == key and memo[1].shape[0] == Q.shape[0]:
            return memo[1]
        T = self.chain.placements_of(Q)
        T.setflags(write=False)
        self._memo = (key, T)
        return T


def _shared_placements(robot: RobotModel) -> _Placements:
    shared = _SHARED_KINEMATICS.get(robot)
    if shared is None:
        shared = _SHARED_KINEMATICS[robot] = _Placements(robot)
    return shared


def shared_chain_kinematics(robot: RobotModel):
    """``(placements, chain)`` shared by the robot's collision checkers, or None when the robot
    has none or its joints are outside :class:`ChainKinematics`.

    ``placements(Q)`` returns the joint placements (K, njoints, 4, 4) of configurations Q
    (K, n), remembering the last batch: another kernel on the same stacked states (the
    singularity group, METHOD.md section 17) takes the placements the collision groups
    then reuse, and its joint Jacobians from ``chain.world_jacobians``.
    """
    shared = _SHARED_KINEMATICS.get(robot)
    if shared is None or not shared.chain.supported:
        return None
    return shared.of, shared.chain


class CapsuleKinematics:
    """World core segments of a set of capsules, and point-Jacobian rows, for K configurations.

    Parameters
    ----------
    robot : RobotModel
    capsules : sequence of LinkCapsule
        Shapes on frames of ``robot`` (capsules fixed to the base are allowed).

    Attributes
    ----------
    mask : np.ndarray
        Shape (C, n): 1 where joint (velocity index) moves capsule c, else 0.
    """

    def __init__(self, robot: RobotModel, capsules: Sequence[LinkCapsule]):
        model = robot.pin_model
        self.robot = robot
        self.n = robot.n_dof
        capsules = tuple(capsules)
        C = len(capsules)
        self._shared = _shared_placements(robot)
        self._kin = self._shared.chain
        self._cap_joint = np.array([model.frames[c.frame_id].parentJoint for c in capsules], dtype=int)
        ends = np.ones((C, 4, 2))
        for k, c in enumerate(capsules):
            ends[k, :3, 0] = c.p0
            ends[k, :3, 1] = c.p1
        self._joint_ends = np.array(
            [np.array(model.frames[c.frame_id].placement.homogeneous) @ ends[k] for k, c in enumerate(capsules)]
        ).reshape(C, 4, 2)
        self.mask = np.zeros((C, self.n))
        for k, c in enumerate(capsules):
            for jt in model.supports[model.frames[c.frame_id].parentJoint]:
                if jt > 0:
                    self.mask[k, model.joints[jt].idx_v] = 1.0
        self._local = threading.local()
        self._w_index = self._o_index = self._prismatic = None

    def _buffer(self) -> pin.Data:
        """A pinocchio work buffer of the calling thread (models outside ChainKinematics)."""
        data = getattr(self._local, "data", None)
        if data is None:
            data = self._local.data = self.robot.create_data()
        return data

    def placements(self, Q: np.ndarray) -> np.ndarray:
        """Joint placements ``oMi`` (K, njoints, 4, 4) at configurations Q (K, n), rad."""
        if self._kin.supported:
            return self._shared.of(Q)
        data, model = self._buffer(), self.robot.pin_model
        T = np.empty((Q.shape[0], model.njoints, 4, 4))
        for k in range(Q.shape[0]):
            pin.forwardKinematics(model, data, Q[k])
            for j in range(model.njoints):
                T[k, j] = data.oMi[j].homogeneous
        return T

    def segments(self, T: np.ndarray):
        """Core segments of every capsule: start points A and axes U, (K, C, 3) each, m, world frame."""
        Tc = T[:, self._cap_joint, :3]  # (K, C, 3, 4)
        A = np.einsum("kcij,cj->kci", Tc, self._joint_ends[:, :, 0])
        B = np.einsum("kcij,cj->kci", Tc, self._joint_ends[:, :, 1])
        return A, B - A

    def joint_jacobians(self, T: np.ndarray, Q: np.ndarray) -> np.ndarray:
        """WORLD joint Jacobians (K, 6, n) at placements ``T`` of configurations ``Q``."""
        if self._kin.supported:
            return self._kin.world_jacobians(T, self.n)
        data, model = self._buffer(), self.robot.pin_model
        J = np.empty((Q.shape[0], 6, self.n))
        for k in range(Q.shape[0]):
            pin.computeJointJacobians(model, data, Q[k])
            J[k] = data.J
        return J

    def rows_at(self, geometry: BatchGeometry, states, caps, points, normals) -> np.ndarray:
        """Rows ``n^T J_p`` (R, n), m/rad, at the states ``states`` (R,) of a batched evaluation.

        ``points`` (R, 3) are attached to capsules ``caps`` (R,), ``normals`` (R, 3) unit
        vectors, world frame. With :class:`ChainKinematics`, straight from the placements:
        ``w_j . ((p - o_j) x n)`` for a revolute joint of axis ``w_j`` through ``o_j``,
        ``w_j . n`` for a prismatic one (the WORLD Jacobian columns, never formed);
        otherwise through pinocchio's joint Jacobians of the states involved.
        """
        if not self._kin.supported:
            J, local = geometry.joint_jacobians(self, states)
            return self.point_rows(J, local, caps, points, normals)
        if self._w_index is None:
            self._chain_indices(geometry.T.shape[1])
        Tf = geometry.T.reshape(geometry.T.shape[0], -1)[states]  # (R, 16 njoints)
        W = Tf[:, self._w_index]  # (R, n, 3) joint axes
        O = Tf[:, self._o_index]  # (R, n, 3) joint origins
        lever = cross_rows(points[:, None, :] - O, normals[:, None, :])
        lever[:, self._prismatic] = normals[:, None, :]
        return np.einsum("rji,rji->rj", lever, W) * self.mask[caps]

    def _chain_indices(self, njoints: int) -> None:
        kin = self._kin
        joint_of_v = np.zeros(self.n, dtype=np.int64)
        for j in range(1, njoints):
            joint_of_v[kin.idx_v[j]] = j
        rows = np.arange(3)
        axes = np.array([kin.axes[j] for j in joint_of_v])
        self._w_index = joint_of_v[:, None] * 16 + rows[None, :] * 4 + axes[:, None]
        self._o_index = joint_of_v[:, None] * 16 + rows[None, :] * 4 + 3
        self._prismatic = np.array([kin.kinds[j] == "P" for j in joint_of_v])

    def point_rows(
        self, J: np.ndarray, states: np.ndarray, caps: np.ndarray, points: np.ndarray, normals: np.ndarray
    ) -> np.ndarray:
        """Rows ``n^T J_p`` (R, n), m/rad, of points ``p`` (R, 3) attached to capsules ``caps`` (R,).

        ``J`` (K', 6, n) are joint Jacobians; row r uses ``J[states[r]]``; ``normals`` (R, 3)
        are unit vectors (world frame).
        """
        Js = J[states]  # (R, 6, n)
        row = np.einsum("ri,rij->rj", normals, Js[:, :3]) + np.einsum(
            "ri,rij->rj", cross_rows(points, normals), Js[:, 3:]
        )
        return row * self.mask[caps]


class BatchGeometry:
    """What one batched distance evaluation leaves for its Jacobian rows (like a pinocchio ``data``).

    Attributes
    ----------
    Q : np.ndarray
        (K, n) configurations, rad.
    T : np.ndarray
        (K, njoints, 4, 4) joint placements.
    d : np.ndarray
        (K, P) signed distances, m.
    """

    def __init__(self, Q: np.ndarray, T: np.ndarray, d: np.ndarray):
        self.Q, self.T, self.d = Q, T, d

    def joint_jacobians(self, kin: CapsuleKinematics, states: np.ndarray):
        """Joint Jacobians of the states ``states`` (R,) only: ``(J (K', 6, n), local (R,))``, with
        ``J[local[r]]`` the Jacobian of state ``states[r]``."""
        unique, local = np.unique(states, return_inverse=True)
        if unique.size == self.Q.shape[0]:
            return kin.joint_jacobians(self.T, self.Q), states
        return kin.joint_jacobians(self.T[unique], self.Q[unique]), local


class ObstacleDistances(BatchGeometry):
    """:class:`BatchGeometry` of arm-obstacle pairs: ``points`` and ``normals`` (K, P, 3), world frame.

    ``points[k, p]`` is the arm's nearest core point, ``normals[k, p]`` the unit normal
    from the obstacle towards it (the Jacobian row is ``n^T J_p``).
    """

    def __init__(self, Q, T, d, points, normals):
        super().__init__(Q, T, d)
        self.points, self.normals = points, normals


class SelfDistances(BatchGeometry):
    """:class:`BatchGeometry` of link pairs: nearest core points ``P1``, ``P2`` and the unit
    normal ``N`` from the second capsule to the first, (K, P, 3) each, world frame."""

    def __init__(self, Q, T, d, P1, P2, N):
        super().__init__(Q, T, d)
        self.P1, self.P2, self.N = P1, P2, N
