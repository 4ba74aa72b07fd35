"""Serial-arm kinematics on pinocchio: an immutable model plus explicit work buffers.

A :class:`RobotModel` is built once from a URDF (file or XML string) with a chosen
base frame, tool frame and joint list; every kinematic quantity is then computed by
a method that takes an explicit work buffer ``data`` (from :meth:`RobotModel.create_data`)
and a configuration ``q``, in the style of pinocchio's ``f(model, data, q)``.

Frames and conventions
----------------------
* Every pose, point and Jacobian returned here is expressed in the **base frame**
  ``b`` (by default the URDF's root link). ``bMtool`` is the tool placement in it.
* Jacobians are LOCAL_WORLD_ALIGNED at the tool origin, rotated into the base frame:
  rows ``[v (3, m/s per rad/s); omega (3, rad/s per rad/s)]``.
* ``q`` has shape ``(n,)`` in rad (revolute) or m (prismatic), ordered as
  :attr:`RobotModel.joint_names`.
"""

from __future__ import annotations

import copy
import math
import os
from dataclasses import dataclass
from typing import Optional, Sequence

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError, RobotModelError, UnknownJointError
from manip_planner.kinematics.robot_data import default_panda_urdf_path, default_ur10_urdf_path
from manip_planner.kinematics.urdf_chain import (
    CONTINUOUS_RANGE,
    continuous_as_revolute,
    frame_id_by_name,
    rename_locked_joints_named_as_links,
)
from manip_planner.validation import check_vector

__all__ = ["JointLimits", "RobotModel", "CONTINUOUS_RANGE", "default_ur10_urdf_path", "default_panda_urdf_path"]


def _limit_vector(field: str, value, n: int, allow_inf: bool) -> np.ndarray:
    try:
        arr = np.array(value, dtype=float).reshape(-1)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be a numeric vector") from None
    if arr.size == 1 and n != 1:
        arr = np.full(n, arr[0])
    if arr.size != n:
        raise InvalidInputError(field, value, f"expected {n} values, got {arr.size}")
    if np.any(np.isnan(arr)) or (not allow_inf and not np.all(np.isfinite(arr))):
        raise InvalidInputError(field, value, "contains NaN" + ("" if allow_inf else " or inf"))
    return arr


def _scaling(field: str, value) -> float:
    if isinstance(value, bool):
        raise InvalidInputError(field, value, "must be a number in (0, 1]")
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise InvalidInputError(field, value, "must be a number in (0, 1]") from None
    if not (math.isfinite(v) and 0.0 < v <= 1.0):
        raise InvalidInputError(field, value, "must be in (0, 1]")
    return v


@dataclass(frozen=True)
class JointLimits:
    """Joint position, velocity and acceleration limits of the planned joints.

    Attributes
    ----------
    lower, upper : np.ndarray
        Shape (n,). Position limits in rad (revolute) or m (prismatic), lower < upper.
    velocity : np.ndarray
        Shape (n,). Symmetric speed limit in rad/s or m/s (strictly positive).
    acceleration : np.ndarray, optional
        Shape (n,). Symmetric acceleration limit in rad/s^2 or m/s^2 (strictly
        positive; ``np.inf`` = no limit, the URDF default). Default: all ``np.inf``.
    velocity_scaling, acceleration_scaling : float
        MoveIt's default scaling factors in (0, 1]: the planner keeps to
        ``velocity_scaling * velocity`` and ``acceleration_scaling * acceleration``.
        Default 1.0.

    Raises
    ------
    InvalidInputError
        On construction, for wrong sizes, NaN, non-positive limits, lower >= upper or a
        scaling outside (0, 1].

    Notes
    -----
    The arrays are read-only copies; use :meth:`replace` for a modified copy.
    """

    lower: np.ndarray
    upper: np.ndarray
    velocity: np.ndarray
    acceleration: Optional[np.ndarray] = None
    velocity_scaling: float = 1.0
    acceleration_scaling: float = 1.0

    def __post_init__(self):
        lower = _limit_vector("lower", self.lower, np.size(self.lower), allow_inf=True)
        n = lower.size
        upper = _limit_vector("upper", self.upper, n, allow_inf=True)
        vel = _limit_vector("velocity", self.velocity, n, allow_inf=True)
        acc = (
            np.full(n, np.inf)
            if self.acceleration is None
            else _limit_vector("acceleration", self.acceleration, n, True)
        )
        if not np.all(lower < upper):
            j = int(np.flatnonzero(~(lower < upper))[0])
            raise InvalidInputError("upper", upper.tolist(), f"entry {j} must exceed lower = {lower[j]}")
        for field, arr in (("velocity", vel), ("acceleration", acc)):
            if not np.all(arr > 0.0):
                raise InvalidInputError(field, arr.tolist(), "every limit must be > 0 (inf = no limit)")
        for field, arr in (("lower", lower), ("upper", upper), ("velocity", vel), ("acceleration", acc)):
            arr.setflags(write=False)
            object.__setattr__(self, field, arr)
        object.__setattr__(self, "velocity_scaling", _scaling("velocity_scaling", self.velocity_scaling))
        object.__setattr__(self, "acceleration_scaling", _scaling("acceleration_scaling", self.acceleration_scaling))

    @property
    def n_dof(self) -> int:
        """Number of joints n."""
        return self.lower.size

    @property
    def max_velocity(self) -> np.ndarray:
        """Speed limit the planner keeps to, ``velocity_scaling * velocity``, shape (n,), rad/s."""
        return self.velocity * self.velocity_scaling

    @property
    def max_acceleration(self) -> np.ndarray:
        """Acceleration limit the planner keeps to, ``acceleration_scaling * acceleration``, shape (n,), rad/s^2."""
        return self.acceleration * self.acceleration_scaling

    @property
    def has_acceleration_limits(self) -> bool:
        """True when at least one joint has a finite acceleration limit."""
        return bool(np.any(np.isfinite(self.acceleration)))

    def replace(self, **changes) -> JointLimits:
        """A validated copy with some attributes changed."""
        values = {
            "lower": self.lower,
            "upper": self.upper,
            "velocity": self.velocity,
            "acceleration": self.acceleration,
            "velocity_scaling": self.velocity_scaling,
            "acceleration_scaling": self.acceleration_scaling,
        }
        unknown = sorted(set(changes) - set(values))
        if unknown:
            raise InvalidInputError("limits", unknown, f"unknown JointLimits attributes; known: {sorted(values)}")
        values.update(changes)
        return JointLimits(**values)

    def contains(self, q: np.ndarray, tol: float = 1e-9) -> bool:
        """True when every entry of ``q`` lies within [lower - tol, upper + tol]."""
        return bool(np.all(q >= self.lower - tol) and np.all(q <= self.upper + tol))


class RobotModel:
    """Immutable kinematic model of a serial arm.

    Parameters
    ----------
    pin_model : pinocchio.Model
        Model whose joints are exactly the planned joints (1-DOF each).
    base_frame : str
        Reference frame of all outputs; must be fixed to the model's root.
    tool_frame : str
        Frame whose origin is the controlled point.
    urdf_xml : str, optional
        Source URDF text (kept for collision-geometry derivation and caching keys).
    urdf_path : str, optional
        Source URDF path, when loaded from a file (used to resolve mesh paths).
    velocity_limits : sequence of float, optional
        Override of the model's velocity limits, rad/s, shape (n,).
    name : str, optional
        Robot name (default: the URDF's ``<robot name>``); ``"ur10"`` and ``"panda"``
        select the shipped default joint limits (``config/joint_limits_<name>.yaml``).

    Attributes
    ----------
    name : str
    limits : JointLimits
        URDF position and velocity limits (no acceleration limits) unless replaced by
        :meth:`with_limits`.

    Notes
    -----
    Use the constructors :meth:`from_urdf_file`, :meth:`from_urdf_string`,
    :meth:`ur10` and :meth:`panda`. The model is never mutated after construction; all scratch
    space lives in the ``data`` buffer from :meth:`create_data`.
    """

    def __init__(
        self,
        pin_model: pin.Model,
        base_frame: str,
        tool_frame: str,
        urdf_xml: Optional[str] = None,
        urdf_path: Optional[str] = None,
        velocity_limits: Optional[Sequence[float]] = None,
        name: Optional[str] = None,
    ):
        self._model = pin_model
        self.urdf_xml = urdf_xml
        self.urdf_path = urdf_path
        self.name = name if name is not None else (pin_model.name or "robot")
        names = tuple(pin_model.names[j] for j in range(1, pin_model.njoints))
        for j in range(1, pin_model.njoints):
            if pin_model.joints[j].nq != 1 or pin_model.joints[j].nv != 1:
                raise RobotModelError(
                    "joint_names",
                    pin_model.names[j],
                    "only 1-DOF revolute, continuous or prismatic joints are supported (continuous joints "
                    "must be loaded through from_urdf_string / from_urdf_file, which plan their angle)",
                )
        self.joint_names = names
        self.n_dof = len(names)
        #: Planned joints that are ``continuous`` in the URDF (planned as revolute joints
        #: within :data:`CONTINUOUS_RANGE`); set by :meth:`from_urdf_string`.
        self.continuous_joints: tuple = ()
        self.base_frame = base_frame
        self.tool_frame = tool_frame
        self.base_frame_id = frame_id_by_name(pin_model, "base_frame", base_frame)
        self.tool_frame_id = frame_id_by_name(pin_model, "tool_frame", tool_frame)
        base_joint = pin_model.frames[self.base_frame_id].parentJoint
        if base_joint != 0:
            moving = [pin_model.names[j] for j in pin_model.supports[base_joint] if j != 0]
            raise RobotModelError(
                "base_frame",
                base_frame,
                f"is moved by the planned joint(s) {moving}: plan only the joints between the base and the tool "
                "(the default joint list) or choose a base frame above them",
            )
        self.tool_joint_id = pin_model.frames[self.tool_frame_id].parentJoint
        if self.tool_joint_id == 0:
            raise RobotModelError("tool_frame", tool_frame, "is not moved by any planned joint")
        # Chain check: every planned joint must be an ancestor of the tool.
        support = set(pin_model.supports[self.tool_joint_id])
        off_chain = [pin_model.names[j] for j in range(1, pin_model.njoints) if j not in support]
        if off_chain:
            raise RobotModelError(
                "joint_names", off_chain, f"joints not on the chain from {base_frame!r} to {tool_frame!r}"
            )
        data = pin_model.createData()
        pin.framesForwardKinematics(pin_model, data, pin.neutral(pin_model))
        self.oMbase = data.oMf[self.base_frame_id].copy()
        self._R_bo = self.oMbase.rotation.T.copy()
        self._base_is_world = bool(np.allclose(self._R_bo, np.eye(3), atol=1e-15))
        lower = np.array(pin_model.lowerPositionLimit, dtype=float)
        upper = np.array(pin_model.upperPositionLimit, dtype=float)
        vel = (
            np.array(pin_model.velocityLimit, dtype=float)
            if velocity_limits is None
            else check_vector("velocity_limits", velocity_limits, self.n_dof)
        )
        if not (np.all(np.isfinite(lower)) and np.all(np.isfinite(upper)) and np.all(lower < upper)):
            raise RobotModelError(
                "joint limits",
                (lower.tolist(), upper.tolist()),
                "every planned joint needs finite position limits with lower < upper",
            )
        if not np.all(vel > 0) or not np.all(np.isfinite(vel)):
            missing = [names[j] for j in np.flatnonzero(~((vel > 0) & np.isfinite(vel)))]
            raise RobotModelError(
                "velocity limits",
                dict(zip(missing, vel[~((vel > 0) & np.isfinite(vel))].tolist())),
                f"joint(s) {missing} have no finite positive velocity limit in the URDF (<limit velocity=...> "
                "missing or 0): pass velocity_limits=... (rad/s or m/s, one per planned joint) or fix the URDF",
            )
        self.limits = JointLimits(lower=lower, upper=upper, velocity=vel)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_urdf_string(
        cls,
        urdf_xml: str,
        base_frame: Optional[str] = None,
        tool_frame: str = "tool0",
        joint_names: Optional[Sequence[str]] = None,
        locked_positions: Optional[dict] = None,
        velocity_limits: Optional[Sequence[float]] = None,
        urdf_path: Optional[str] = None,
        name: Optional[str] = None,
    ) -> RobotModel:
        """Build a model from URDF XML text.

        Parameters
        ----------
        urdf_xml : str
            The URDF document.
        base_frame : str, optional
            Reference frame of all outputs; default: the URDF's root link.
        tool_frame : str
            Controlled frame (default ``tool0``).
        joint_names : sequence of str, optional
            Planned joints, in the order of ``q``; default: every 1-DOF joint on the
            chain from the root to ``tool_frame``. Other joints are locked.
        locked_positions : dict, optional
            Positions (rad or m) of locked joints; default 0 (clamped to limits).
        velocity_limits : sequence of float, optional
            Override of the URDF's velocity limits (rad/s), shape (n,).
        urdf_path : str, optional
            Where the text was read from (mesh paths).
        name : str, optional
            Robot name; default the URDF's ``<robot name>``.

        Raises
        ------
        RobotModelError, UnknownFrameError, UnknownJointError
        """
        if not isinstance(urdf_xml, str) or "<robot" not in urdf_xml:
            raise RobotModelError(
                "urdf",
                (urdf_xml or "")[:80] if isinstance(urdf_xml, str) else urdf_xml,
                "not a URDF document (no <robot> element)",
            )
        model_xml, continuous = continuous_as_revolute(urdf_xml, urdf_path)
        try:
            full = pin.buildModelFromXML(model_xml)
        except Exception as exc:  # pinocchio raises ValueError/RuntimeError on malformed XML
            raise RobotModelError("urdf", urdf_path or "<xml string>", f"cannot be parsed: {exc}") from None
        if base_frame is None:
            base_frame = _root_link_name(full)
        base_joint = full.frames[frame_id_by_name(full, "base_frame", base_frame)].parentJoint
        tool_joint = full.frames[frame_id_by_name(full, "tool_frame", tool_frame)].parentJoint
        # the joints between base and tool: the tool's ancestors that do not also move the base
        # (a sub-chain of a bigger robot: torso, other arm, head and wheels are locked)
        above_base = set(full.supports[base_joint])
        chain = [j for j in full.supports[tool_joint] if j != 0 and j not in above_base]
        all_names = [full.names[j] for j in range(1, full.njoints)]
        if joint_names is None:
            joint_names = [full.names[j] for j in chain]
            if not joint_names:
                raise RobotModelError(
                    "tool_frame", tool_frame, f"no joint moves it relative to the base frame {base_frame!r}"
                )
        joint_names = list(joint_names)
        for jname in joint_names:
            if jname not in all_names:
                raise UnknownJointError("joint_names", jname, f"not a joint of the model; joints: {all_names}")
        locked_positions = dict(locked_positions or {})
        lock_ids, q_ref = [], pin.neutral(full)
        for j in range(1, full.njoints):
            jname = full.names[j]
            if jname in joint_names:
                continue
            lock_ids.append(j)
            if jname in locked_positions and full.joints[j].nq == 1:
                idx = full.joints[j].idx_q
                q_ref[idx] = float(locked_positions[jname])
        for jname in locked_positions:
            if jname not in all_names:
                raise UnknownJointError("locked_positions", jname, f"not a joint of the model; joints: {all_names}")
        q_ref = np.clip(q_ref, full.lowerPositionLimit, full.upperPositionLimit) if lock_ids else q_ref
        if lock_ids:
            rename_locked_joints_named_as_links(full, lock_ids)
            model = pin.buildReducedModel(full, lock_ids, q_ref)
        else:
            model = full
        # Keep the requested joint order: pinocchio orders joints by tree depth; for a
        # serial chain that is the chain order, which we require.
        reduced_names = [model.names[j] for j in range(1, model.njoints)]
        if reduced_names != joint_names:
            raise RobotModelError(
                "joint_names", joint_names, f"must list the chain's joints from base to tool, i.e. {reduced_names}"
            )
        robot = cls(
            model,
            base_frame,
            tool_frame,
            urdf_xml=urdf_xml,
            urdf_path=urdf_path,
            velocity_limits=velocity_limits,
            name=name if name is not None else (full.name or None),
        )
        robot.continuous_joints = tuple(j for j in robot.joint_names if j in continuous)
        return robot

    @classmethod
    def from_urdf_file(cls, path: str, **kwargs) -> RobotModel:
        """Build a model from a URDF file; keyword arguments as :meth:`from_urdf_string`."""
        try:
            with open(path, encoding="utf-8") as fh:
                xml = fh.read()
        except OSError as exc:
            raise RobotModelError("urdf", path, f"cannot be read: {exc.strerror}") from None
        return cls.from_urdf_string(xml, urdf_path=os.path.abspath(path), **kwargs)

    @classmethod
    def ur10(cls, **kwargs) -> RobotModel:
        """The default robot: the UR10 of ``example-robot-data`` (base ``base_link``, tool ``tool0``)."""
        kwargs.setdefault("base_frame", "base_link")
        kwargs.setdefault("name", "ur10")
        return cls.from_urdf_file(default_ur10_urdf_path(), **kwargs)

    @classmethod
    def panda(cls, **kwargs) -> RobotModel:
        """The Franka Emika Panda of ``example-robot-data``: the 7 arm joints ``panda_joint1..7``.

        Base ``panda_link0``; tool ``panda_hand_tcp`` by default (the point between the
        fingertips, 0.1034 m beyond the flange ``panda_link8``; pass ``tool_frame="panda_link8"``
        for the flange). The finger joints are not on that chain and stay locked at 0.
        Keyword arguments as :meth:`from_urdf_string`.
        """
        kwargs.setdefault("base_frame", "panda_link0")
        kwargs.setdefault("tool_frame", "panda_hand_tcp")
        kwargs.setdefault("name", "panda")
        return cls.from_urdf_file(default_panda_urdf_path(), **kwargs)

    def with_limits(self, limits: JointLimits) -> RobotModel:
        """A copy of this model that plans with other joint limits (same kinematics).

        Parameters
        ----------
        limits : JointLimits
            Limits of the n planned joints (validated by :class:`JointLimits`).

        Raises
        ------
        InvalidInputError
            When ``limits`` is not a JointLimits of n joints or has infinite position or
            velocity limits (the planner needs finite ones).
        """
        if not isinstance(limits, JointLimits):
            raise InvalidInputError("limits", limits, "must be a JointLimits")
        if limits.n_dof != self.n_dof:
            raise InvalidInputError("limits", limits.n_dof, f"expected limits of {self.n_dof} joints")
        for field in ("lower", "upper", "velocity"):
            arr = getattr(limits, field)
            if not np.all(np.isfinite(arr)):
                j = int(np.flatnonzero(~np.isfinite(arr))[0])
                raise InvalidInputError(
                    f"limits.{field}", arr.tolist(), f"joint {self.joint_names[j]!r} needs a finite {field} limit"
                )
        out = copy.copy(self)
        out.limits = limits
        return out

    # ------------------------------------------------------------------ accessors
    @property
    def pin_model(self) -> pin.Model:
        """The underlying pinocchio model (treat as read-only)."""
        return self._model

    def frame_names(self) -> list:
        """Names of all frames of the model."""
        return [f.name for f in self._model.frames]

    def frame_id(self, name: str) -> int:
        """Pinocchio id of a frame; raises :class:`UnknownFrameError`."""
        return frame_id_by_name(self._model, "frame", name)

    def create_data(self) -> pin.Data:
        """A fresh work buffer for this model (one per thread)."""
        return self._model.createData()

    def check_q(self, q, field: str = "q") -> np.ndarray:
        """Validate a configuration vector (length, finiteness); returns a float array."""
        return check_vector(field, q, self.n_dof)

    def random_configuration(self, rng: np.random.Generator) -> np.ndarray:
        """A configuration drawn uniformly within the position limits, shape (n,)."""
        return rng.uniform(self.limits.lower, self.limits.upper)

    # ------------------------------------------------------------------ kinematics
    def forward(self, data: pin.Data, q: np.ndarray) -> None:
        """Update joint and frame placements of ``data`` at ``q`` (rad)."""
        pin.framesForwardKinematics(self._model, data, q)

    def bMframe(self, data: pin.Data, frame_id: int) -> pin.SE3:
        """Placement of a frame in the base frame, after :meth:`forward`."""
        return self.oMbase.actInv(data.oMf[frame_id])

    def tool_placement(self, data: pin.Data, q: np.ndarray) -> pin.SE3:
        """``bMtool``: the tool placement in the base frame at ``q``."""
        self.forward(data, q)
        return self.oMbase.actInv(data.oMf[self.tool_frame_id])

    def tool_position(self, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Tool origin in the base frame at ``q``, shape (3,), m."""
        self.forward(data, q)
        return self._R_bo @ (data.oMf[self.tool_frame_id].translation - self.oMbase.translation)

    def tool_jacobian(self, data: pin.Data, q: np.ndarray) -> np.ndarray:
        """Tool Jacobian at ``q``, shape (6, n): rows [v; omega] in base-frame axes at the tool origin.

        Also leaves the frame placements of ``data`` updated at ``q``.
        """
        J = pin.computeFrameJacobian(self._model, data, q, self.tool_frame_id, pin.LOCAL_WORLD_ALIGNED)
        pin.updateFramePlacements(self._model, data)
        return self._rotate_jacobian(J)

    def tool_jacobian_hessian(self, data: pin.Data, q: np.ndarray):
        """Tool Jacobian and its derivative (kinematic Hessian) at ``q``.

        Returns
        -------
        J : np.ndarray
            Shape (6, n), as :meth:`tool_jacobian`.
        H : np.ndarray
            Shape (n, 6, n), ``H[k] = dJ/dq_k`` (same frame and point convention as J).

        Notes
        -----
        pinocchio's joint kinematic Hessian is taken at the origin of the tool's
        parent joint (LOCAL_WORLD_ALIGNED); it is moved to the tool point with
        ``J_v,tool = J_v,joint - [r]x J_w`` and its derivative, where ``r`` is the
        world vector from the joint origin to the tool origin and
        ``dr/dq_k = J_w[:, k] x r``.
        """
        model = self._model
        pin.computeJointJacobians(model, data, q)
        pin.updateFramePlacements(model, data)
        pin.computeJointKinematicHessians(model, data)
        Hj = pin.getJointKinematicHessian(model, data, self.tool_joint_id, pin.LOCAL_WORLD_ALIGNED)
        # pinocchio 4.1 reports shape (6, nv, nv) but the memory holds [k, j, r] =
        # d J[r, j] / d q_k (checked against finite differences in test/test_robot_model.py,
        # also for chains with nv != 6); reorder to (k, r, j).
        nv = model.nv
        Hj = np.transpose(np.asarray(Hj).reshape(nv, nv, 6), (0, 2, 1))
        Jj = pin.getJointJacobian(model, data, self.tool_joint_id, pin.LOCAL_WORLD_ALIGNED)
        r = data.oMf[self.tool_frame_id].translation - data.oMi[self.tool_joint_id].translation
        Jw = Jj[3:]
        S = _skew(r)
        J = Jj.copy()
        J[:3] -= S @ Jw
        # dr/dq_k = Jw[:, k] x r, and [a x b]x = b a^T - a b^T, so
        # [dr_k]x Jw = r (Jw[:, k]^T Jw) - Jw[:, k] (r^T Jw).
        G = Jw.T @ Jw
        s = r @ Jw
        H = Hj.copy()
        H[:, :3] -= r[None, :, None] * G[:, None, :] - Jw.T[:, :, None] * s[None, None, :]
        H[:, :3] -= S @ Hj[:, 3:]
        return self._rotate_jacobian(J), self._rotate_hessian(H)

    def frame_point_jacobian(self, data: pin.Data, frame_id: int, point_b: np.ndarray) -> np.ndarray:
        """Jacobian of a point rigidly attached to ``frame_id``'s body, shape (3, n), base axes.

        Parameters
        ----------
        point_b : np.ndarray
            Shape (3,): the point's current position in the base frame (m). Requires
            joint Jacobians computed at the current q (:meth:`compute_joint_jacobians`).
        """
        joint_id = self._model.frames[frame_id].parentJoint
        Jj = pin.getJointJacobian(self._model, data, joint_id, pin.LOCAL_WORLD_ALIGNED)
        Jv = self._R_bo @ Jj[:3]
        Jw = self._R_bo @ Jj[3:]
        p_joint_b = self._R_bo @ (data.oMi[joint_id].translation - self.oMbase.translation)
        return Jv - _skew(point_b - p_joint_b) @ Jw

    def compute_joint_jacobians(self, data: pin.Data, q: np.ndarray) -> None:
        """Compute all joint Jacobians and frame placements of ``data`` at ``q``."""
        pin.computeJointJacobians(self._model, data, q)
        pin.updateFramePlacements(self._model, data)

    # ------------------------------------------------------------------ helpers
    def _rotate_jacobian(self, J: np.ndarray) -> np.ndarray:
        if self._base_is_world:
            return J
        out = np.empty_like(J)
        out[:3] = self._R_bo @ J[:3]
        out[3:] = self._R_bo @ J[3:]
        return out

    def _rotate_hessian(self, H: np.ndarray) -> np.ndarray:
        if self._base_is_world:
            return H
        out = np.empty_like(H)
        out[:, :3] = np.einsum("ab,kbj->kaj", self._R_bo, H[:, :3])
        out[:, 3:] = np.einsum("ab,kbj->kaj", self._R_bo, H[:, 3:])
        return out

    def __repr__(self) -> str:
        return (
            f"RobotModel(n_dof={self.n_dof}, base_frame={self.base_frame!r}, "
            f"tool_frame={self.tool_frame!r}, joints={list(self.joint_names)})"
        )


def _skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _root_link_name(model: pin.Model) -> str:
    """The URDF root link: the first BODY frame attached to the universe joint."""
    for frame in model.frames:
        if frame.parentJoint == 0 and frame.type == pin.FrameType.BODY:
            return frame.name
    return model.frames[0].name
