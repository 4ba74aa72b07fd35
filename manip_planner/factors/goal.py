r"""Goal factors on the final support state: tool position, optionally orientation (METHOD.md section 5).

Both use the :class:`~manip_planner.kinematics.robot_model.RobotModel` kinematics in the base
frame: ``robot.tool_position`` (m), ``robot.tool_placement`` and the
LOCAL_WORLD_ALIGNED ``robot.tool_jacobian`` with rows ``[J_v; J_w]`` in base axes.
``data`` is a work buffer from ``robot.create_data()`` reserved for the factor (it is
overwritten on every evaluation; do not share it across threads).
"""

from __future__ import annotations

from functools import partial

import gtsam
import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError
from manip_planner.factors._common import check_key, check_positive, noise_model
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.validation import check_vector

__all__ = ["goal_position_factor", "goal_pose_factor", "GoalTerm", "position_residual", "pose_residual"]


def _check_robot(robot) -> RobotModel:
    if not isinstance(robot, RobotModel):
        raise InvalidInputError("robot", robot, "must be a manip_planner.kinematics.robot_model.RobotModel")
    return robot


def _check_rotation(field: str, R) -> np.ndarray:
    try:
        R = np.array(R, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError(field, R, "must be a 3 x 3 rotation matrix") from None
    if R.shape != (3, 3) or not np.all(np.isfinite(R)):
        raise InvalidInputError(field, R, "must be a finite 3 x 3 rotation matrix")
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-6) or np.linalg.det(R) < 0.0:
        raise InvalidInputError(field, R, "must be orthonormal with determinant +1 (tolerance 1e-6)")
    U, _, Vt = np.linalg.svd(R)  # remove the rounding left within the tolerance
    return U @ Vt


def position_residual(robot: RobotModel, data, q: np.ndarray, p_goal: np.ndarray, jacobian: bool):
    """The goal position residual ``p_tool(q) - p_goal`` (m), shape (3,), and, when ``jacobian``,
    ``J_v(q)``, shape (3, n) (else None): the one implementation of the goal position cost."""
    e = robot.tool_position(data, q) - p_goal
    return e, (robot.tool_jacobian(data, q)[:3] if jacobian else None)


def _position_error(
    key: int, robot: RobotModel, data, p_goal: np.ndarray, this: gtsam.CustomFactor, values: gtsam.Values, H
) -> np.ndarray:
    x = values.atVector(key)
    n = robot.n_dof
    e, J = position_residual(robot, data, x[:n], p_goal, H is not None)
    if H is not None:
        Hx = np.zeros((3, 2 * n))
        Hx[:, :n] = J
        H[0] = Hx
    return e


def goal_position_factor(key: int, robot: RobotModel, data, goal_position, sigma: float) -> gtsam.CustomFactor:
    r"""Tool position at the final support equals a Cartesian goal (METHOD.md section 5).

    Residual ``e = p_tool(q_N) - p_goal``, shape (3,), m, noise
    ``Isotropic.Sigma(3, sigma)``.

    Parameters
    ----------
    key : int
        Key of ``x_N = [q_N; qd_N]``, a vector of shape (2n,).
    robot : RobotModel
        Kinematic model; n = ``robot.n_dof``.
    data : pinocchio.Data
        Work buffer of ``robot`` (``robot.create_data()``), reserved for this factor.
    goal_position : array_like
        Shape (3,): goal of the tool origin in the base frame, m.
    sigma : float
        Standard deviation, m (> 0).

    Returns
    -------
    gtsam.CustomFactor
        Jacobian ``H = [J_v(q_N), 0]``, shape (3, 2n).
    """
    key = check_key("key", key)
    robot = _check_robot(robot)
    p_goal = check_vector("goal_position", goal_position, 3)
    sigma = check_positive("sigma", sigma)
    return gtsam.CustomFactor(
        gtsam.noiseModel.Isotropic.Sigma(3, sigma), [key], partial(_position_error, key, robot, data, p_goal)
    )


def pose_residual(robot: RobotModel, data, q: np.ndarray, p_goal: np.ndarray, R_goal_T: np.ndarray, jacobian: bool):
    """The goal pose residual of :func:`goal_pose_factor`, shape (6,), and, when ``jacobian``, its
    Jacobian on ``q``, shape (6, n) (else None): the one implementation of the goal pose cost."""
    e = np.empty(6)
    if not jacobian:
        bMtool = robot.tool_placement(data, q)
    else:
        J = robot.tool_jacobian(data, q)  # also updates the frame placements at q
        bMtool = robot.oMbase.actInv(data.oMf[robot.tool_frame_id])
    R_tool = bMtool.rotation
    R_err = R_goal_T @ R_tool
    e[:3] = bMtool.translation - p_goal
    e[3:] = pin.log3(R_err)
    if not jacobian:
        return e, None
    # dR_tool = [J_w dq]x R_tool (base axes) gives dR_err = R_err [R_tool^T J_w dq]x,
    # a right perturbation of R_err, so d log(R_err) = Jlog3(R_err) R_tool^T J_w dq.
    Hq = np.empty((6, J.shape[1]))
    Hq[:3] = J[:3]
    Hq[3:] = pin.Jlog3(R_err) @ (R_tool.T @ J[3:])
    return e, Hq


def _pose_error(
    key: int,
    robot: RobotModel,
    data,
    p_goal: np.ndarray,
    R_goal_T: np.ndarray,
    this: gtsam.CustomFactor,
    values: gtsam.Values,
    H,
) -> np.ndarray:
    x = values.atVector(key)
    n = robot.n_dof
    e, Hq = pose_residual(robot, data, x[:n], p_goal, R_goal_T, H is not None)
    if H is not None:
        Hx = np.zeros((6, 2 * n))
        Hx[:, :n] = Hq
        H[0] = Hx
    return e


def goal_pose_factor(
    key: int, robot: RobotModel, data, goal_position, goal_rotation, sigma_position: float, sigma_rotation: float
) -> gtsam.CustomFactor:
    r"""Tool position and orientation at the final support equal a goal pose.

    Residual, shape (6,)::

        e = [p_tool(q_N) - p_goal;            (m)
             log(R_goal^T R_tool(q_N))]       (rad, rotation vector in the goal frame)

    noise ``Diagonal.Sigmas([sigma_position] * 3 + [sigma_rotation] * 3)``.

    Parameters
    ----------
    key : int
        Key of ``x_N = [q_N; qd_N]``, a vector of shape (2n,).
    robot, data
        As in :func:`goal_position_factor`.
    goal_position : array_like
        Shape (3,): goal of the tool origin in the base frame, m.
    goal_rotation : array_like
        Shape (3, 3): goal orientation of the tool frame in the base frame.
    sigma_position : float
        Standard deviation of the position rows, m (> 0).
    sigma_rotation : float
        Standard deviation of the rotation rows, rad (> 0).

    Returns
    -------
    gtsam.CustomFactor
        Jacobian, shape (6, 2n)::

            H = [[J_v,                                  0],
                 [Jlog3(R_err) R_tool^T J_w,            0]]

        with ``R_err = R_goal^T R_tool`` and ``Jlog3`` pinocchio's Jacobian of
        ``log3`` (right perturbation).
    """
    key = check_key("key", key)
    robot = _check_robot(robot)
    p_goal = check_vector("goal_position", goal_position, 3)
    R_goal = _check_rotation("goal_rotation", goal_rotation)
    sp = check_positive("sigma_position", sigma_position)
    sr = check_positive("sigma_rotation", sigma_rotation)
    noise = noise_model(np.array([sp, sp, sp, sr, sr, sr]))
    return gtsam.CustomFactor(
        noise, [key], partial(_pose_error, key, robot, data, p_goal, np.ascontiguousarray(R_goal.T))
    )


class GoalTerm:
    r"""The goal factor of a graph as a direct term of the batch solver (no gtsam callback).

    Same residual, Jacobian and noise as :func:`goal_position_factor` (``goal_rotation``
    None) or :func:`goal_pose_factor`, through the same kernels
    (:func:`position_residual`, :func:`pose_residual`), on the support state ``block``
    of the (N+1, 2n) state array. It follows the batched-term protocol of
    :func:`manip_planner.solvers.chain_lm.optimize_chain` (``error``, ``add_normal``) and
    provides the goal's second-order correction (``correct``): after a step ``d`` the
    whitened residual differs from the linear prediction ``r + A d`` by ``delta``; the
    minimum-norm change of the final state that removes ``delta`` to first order is
    ``-A^T (A A^T)^-1 delta`` (METHOD.md section 5).

    Parameters
    ----------
    robot : RobotModel
    data : callable
        Returns the work buffer of this term (``robot.create_data()``, made once).
    block : int
        Index of the support state (N).
    goal_position : np.ndarray
        Shape (3,), base frame, m (validated).
    goal_rotation : np.ndarray or None
        Shape (3, 3), validated rotation, or None for a position goal.
    sigmas : np.ndarray
        Shape (3,) or (6,): standard deviations of the residual rows (m; rad), already
        divided by the goal weight.
    """

    kind = "goal"
    indices = ()

    def __init__(self, robot: RobotModel, data, block: int, goal_position, goal_rotation, sigmas):
        self.robot = robot
        self._data = data
        self.block = int(block)
        self.p_goal = np.asarray(goal_position, dtype=float)
        self.R_goal_T = None if goal_rotation is None else np.ascontiguousarray(np.asarray(goal_rotation).T)
        self.inv_sigma = 1.0 / np.asarray(sigmas, dtype=float)
        self._A = None
        self._r = None

    def residual(self, q: np.ndarray, jacobian: bool):
        """Unwhitened residual at ``q`` and, when ``jacobian``, its Jacobian on q."""
        if self.R_goal_T is None:
            return position_residual(self.robot, self._data(), q, self.p_goal, jacobian)
        return pose_residual(self.robot, self._data(), q, self.p_goal, self.R_goal_T, jacobian)

    def error(self, X: np.ndarray) -> float:
        """``1/2 |whitened residual|^2`` at support states X (N+1, 2n)."""
        n = X.shape[1] // 2
        r = self.inv_sigma * self.residual(X[self.block, :n], False)[0]
        return 0.5 * float(r @ r)

    def add_normal(self, X: np.ndarray, Dg: np.ndarray, U: np.ndarray, Atb: np.ndarray) -> None:
        """Add ``A^T A`` and ``-A^T r`` (whitened) at X in place; remembers ``A``, ``r`` for :meth:`correct`."""
        n = X.shape[1] // 2
        e, J = self.residual(X[self.block, :n], True)
        if not (np.all(np.isfinite(e)) and np.all(np.isfinite(J))):
            raise FloatingPointError("non-finite goal residual or Jacobian")
        A = np.zeros((e.size, X.shape[1]))
        A[:, :n] = self.inv_sigma[:, None] * J
        r = self.inv_sigma * e
        Dg[self.block] += A.T @ A
        Atb[self.block] -= A.T @ r
        self._A, self._r = A, r

    def correct(self, states: np.ndarray, d: np.ndarray) -> None:
        """Second-order correction of ``states`` (= X + d, modified in place) after :meth:`add_normal` at X."""
        if self._A is None:
            return
        k, A = self.block, self._A
        n = states.shape[1] // 2
        actual = self.inv_sigma * self.residual(states[k, :n], False)[0]
        delta = actual - (self._r + A @ d[k])
        if not np.all(np.isfinite(delta)):
            return
        AAt = A @ A.T
        try:
            states[k] -= A.T @ np.linalg.solve(AAt, delta)
        except np.linalg.LinAlgError:
            states[k] -= A.T @ np.linalg.lstsq(AAt, delta, rcond=None)[0]
