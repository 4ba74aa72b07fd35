r"""Inverse kinematics by damped least squares, and a reach check (planner initialization).

The planner initializes its trajectory with the straight line in joint space from the
start to an IK solution of the goal (METHOD.md section 5: the goal factor constrains
the tool *position*, optionally also its orientation).

:func:`solve_position_ik` iterates, from ``q0``,

.. math::

    \Delta q = J^T (J J^T + \mu^2 I)^{-1} e, \qquad q \leftarrow \mathrm{clip}(q + \Delta q)

with ``e`` the position error (m), stacked with the orientation error
``log(R_goal R(q)^T)`` (rad, base-frame axes) when a goal rotation is given, ``J`` the
matching rows of the tool Jacobian, and ``clip`` the joint position limits. The damping
``mu`` adapts (Levenberg-Marquardt style): it shrinks after a step that reduces the
error and grows after one that does not (which is then rejected), so the iteration is
robust far from the goal and converges quadratically close to it. Joints at a limit
that a step would push further out are frozen for that step. Joint limits create local
minima (e.g. the UR10's elbow folded against its +-pi stop); when the attempt from
``q0`` ends in one, a few deterministic restarts from the central half of the joint
ranges are tried.

:func:`reach_radius` bounds the distance from the first joint's origin (a point on its
axis) to the tool by the sum of the chain's link lengths (triangle inequality);
:func:`check_goal_reachable` rejects goals beyond it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

import numpy as np
import pinocchio as pin

from manip_planner.exceptions import InvalidInputError, UnreachableGoalError
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.validation import check_positive, check_vector

__all__ = ["IKResult", "solve_position_ik", "reach_radius", "check_goal_reachable"]

#: Largest joint step of one iteration, rad (keeps the linearization meaningful).
MAX_STEP = 0.5
#: Smallest and largest adaptive damping (units of the error); the floor keeps
#: J J^T + mu^2 I invertible.
MIN_DAMPING = 1e-6
MAX_DAMPING = 1e3
#: |J^T e| below which a non-converged iterate is a stationary point (local minimum).
STATIONARY_GRADIENT = 1e-12


def _dls_step(J: np.ndarray, e: np.ndarray, mu: float) -> np.ndarray:
    """Damped least-squares step J^T (J J^T + mu^2 I)^-1 e, shape (n,)."""
    rows = J.shape[0]
    return J.T @ np.linalg.solve(J @ J.T + (mu * mu) * np.eye(rows), e)


@dataclass(frozen=True)
class IKResult:
    """Outcome of :func:`solve_position_ik`.

    Attributes
    ----------
    q : np.ndarray
        Shape (n,): the best configuration found, rad (within the joint limits).
    position_error_m : float
        Distance from the tool origin at ``q`` to the goal position, m.
    iterations : int
        Iterations performed.
    converged : bool
        True when the position error (and the orientation error, if a goal rotation
        was given) is below ``tol``.
    orientation_error_rad : float
        Angle of ``R_goal R(q)^T``, rad; 0 when no goal rotation was given.
    """

    q: np.ndarray
    position_error_m: float
    iterations: int
    converged: bool
    orientation_error_rad: float = 0.0


def _check_rotation(value) -> np.ndarray:
    try:
        R = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise InvalidInputError("goal_rotation", value, "not a numeric 3 x 3 matrix") from None
    if R.shape != (3, 3):
        raise InvalidInputError("goal_rotation", value, f"must have shape (3, 3), got {R.shape}")
    if not np.all(np.isfinite(R)):
        raise InvalidInputError("goal_rotation", value, "contains NaN or inf")
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or np.linalg.det(R) <= 0.0:
        raise InvalidInputError("goal_rotation", value, "is not a rotation matrix (orthonormal, det +1)")
    return R


def solve_position_ik(
    robot: RobotModel,
    data: pin.Data,
    goal_position,
    q0,
    goal_rotation: Optional[np.ndarray] = None,
    max_iterations: int = 300,
    damping: float = 1e-2,
    tol: float = 1e-6,
    restarts: int = 8,
    seed: int = 0,
) -> IKResult:
    """Damped least-squares IK of the tool position (and optionally orientation).

    Parameters
    ----------
    robot : RobotModel
        The arm.
    data : pinocchio.Data
        Work buffer from ``robot.create_data()``.
    goal_position : array_like
        Shape (3,): goal of the tool origin in the base frame, m.
    q0 : array_like
        Shape (n,): initial configuration, rad (clipped to the limits first).
    goal_rotation : array_like, optional
        Shape (3, 3): goal orientation of the tool frame in the base frame.
    max_iterations : int
        Iteration limit of each attempt (>= 1).
    damping : float
        Initial damping ``mu`` (> 0), in the units of the error (m, rad).
    tol : float
        Convergence threshold on the position error (m) and orientation error (rad).
    restarts : int
        Further attempts (>= 0) when the one from ``q0`` ends in a local minimum (joint
        limits, e.g. an elbow folded against its stop, create such minima). They start
        from configurations drawn in the central half of each joint range with a
        generator seeded by ``seed``, so the result is deterministic; the first
        converged attempt wins, else the one with the smallest error.
    seed : int
        Seed of the restart configurations.

    Returns
    -------
    IKResult
        ``iterations`` counts all attempts; ``converged`` is False when no attempt
        reached ``tol`` (e.g. an unreachable goal), ``q`` is then the best found.

    Raises
    ------
    InvalidInputError
        On a goal or start of the wrong shape or with NaN/inf, an invalid rotation or
        non-positive settings.
    """
    p_goal = check_vector("goal_position", goal_position, 3)
    q_start = np.clip(robot.check_q(q0, "q0"), robot.limits.lower, robot.limits.upper)
    R_goal = None if goal_rotation is None else _check_rotation(goal_rotation)
    for field, value, minimum in (("max_iterations", max_iterations, 1), ("restarts", restarts, 0)):
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
            raise InvalidInputError(field, value, f"must be an integer >= {minimum}")
    mu0 = check_positive("damping", damping)
    tol = check_positive("tol", tol)
    lower, upper = robot.limits.lower, robot.limits.upper
    best = None
    total = 0
    rng = None
    for attempt in range(int(restarts) + 1):
        if attempt == 0:
            q_init = q_start
        else:
            if rng is None:
                rng = np.random.default_rng(seed)
            mid, half = 0.5 * (lower + upper), 0.25 * (upper - lower)
            q_init = rng.uniform(mid - half, mid + half)
        q, pos_err, rot_err, its = _dls(robot, data, p_goal, R_goal, q_init, int(max_iterations), mu0, tol)
        total += its
        converged = pos_err < tol and rot_err < tol
        if best is None or converged or pos_err + rot_err < best[1] + best[2]:
            best = (q, pos_err, rot_err)
        if converged:
            break
    q, pos_err, rot_err = best
    return IKResult(
        q=q,
        position_error_m=pos_err,
        iterations=total,
        converged=bool(pos_err < tol and rot_err < tol),
        orientation_error_rad=rot_err,
    )


def _dls(
    robot: RobotModel,
    data: pin.Data,
    p_goal: np.ndarray,
    R_goal: Optional[np.ndarray],
    q: np.ndarray,
    max_iterations: int,
    mu: float,
    tol: float,
):
    """One damped least-squares attempt from q; returns (q, position error, orientation error, iterations)."""
    rows = 3 if R_goal is None else 6
    lower, upper = robot.limits.lower, robot.limits.upper

    def error(qv):
        bMt = robot.tool_placement(data, qv)
        e = np.empty(rows)
        e[:3] = p_goal - bMt.translation
        if R_goal is not None:
            e[3:] = pin.log3(R_goal @ bMt.rotation.T)
        return e

    def split(e):
        return float(np.linalg.norm(e[:3])), (float(np.linalg.norm(e[3:])) if rows == 6 else 0.0)

    e = error(q)
    cost = float(e @ e)
    pos_err, rot_err = split(e)
    iterations = 0
    while iterations < max_iterations and not (pos_err < tol and rot_err < tol):
        iterations += 1
        J = robot.tool_jacobian(data, q)[:rows]
        dq = _dls_step(J, e, mu)
        # Joints at a limit that the step pushes outwards are frozen and the step is
        # recomputed without them, so that the other joints take over.
        blocked = ((q <= lower) & (dq < 0.0)) | ((q >= upper) & (dq > 0.0))
        if blocked.any():
            J = J.copy()
            J[:, blocked] = 0.0
            dq = _dls_step(J, e, mu)
            dq[blocked] = 0.0
        if float(np.max(np.abs(J.T @ e))) < STATIONARY_GRADIENT:
            break  # a stationary point that is not a solution: a local minimum
        step = float(np.max(np.abs(dq)))
        if step > MAX_STEP:
            dq *= MAX_STEP / step
        q_new = np.clip(q + dq, lower, upper)
        e_new = error(q_new)
        cost_new = float(e_new @ e_new)
        if cost_new < cost:
            q, e, cost = q_new, e_new, cost_new
            pos_err, rot_err = split(e)
            mu = max(mu * 0.3, MIN_DAMPING)
        elif mu >= MAX_DAMPING:
            break  # no descent even with the smallest steps
        else:
            mu = min(mu * 4.0, MAX_DAMPING)
    return q, pos_err, rot_err, iterations


def _first_joint_origin(robot: RobotModel) -> np.ndarray:
    """Origin of the first planned joint in the base frame, m (it does not move with q)."""
    model = robot.pin_model
    oM1 = model.jointPlacements[1]  # the first joint's parent is the universe
    return robot.oMbase.actInv(oM1).translation.copy()


def reach_radius(robot: RobotModel) -> float:
    """Upper bound on the distance from the first joint's origin to the tool origin, m.

    By the triangle inequality the tool is at most the sum of the link lengths from the
    first joint: the distances between consecutive joint origins, plus the distance from
    the last joint to the tool origin (each constant for revolute joints), plus the
    largest travel ``max(|lower|, |upper|)`` of each prismatic joint. The first joint's
    origin lies on its axis and is fixed in the base frame.

    Returns
    -------
    float
        The bound, m (the UR10: 1.75 m; its true reach from the shoulder is about 1.3 m).
    """
    model = robot.pin_model
    total = 0.0
    for j in range(2, model.njoints):
        total += float(np.linalg.norm(model.jointPlacements[j].translation))
    total += float(np.linalg.norm(model.frames[robot.tool_frame_id].placement.translation))
    for j in range(1, model.njoints):
        kind = model.joints[j].shortname()
        if kind in ("JointModelPX", "JointModelPY", "JointModelPZ") or "Prismatic" in kind:
            idx = model.joints[j].idx_q
            total += max(abs(float(model.lowerPositionLimit[idx])), abs(float(model.upperPositionLimit[idx])))
    return total


def check_goal_reachable(robot: RobotModel, goal_position) -> float:
    """Reject a goal position beyond :func:`reach_radius`.

    Parameters
    ----------
    robot : RobotModel
        The arm.
    goal_position : array_like
        Shape (3,): goal of the tool origin in the base frame, m.

    Returns
    -------
    float
        The goal's distance from the first joint's origin, m (<= the reach).

    Raises
    ------
    InvalidInputError
        When the goal does not have 3 finite entries.
    UnreachableGoalError
        When the goal is farther than the reach radius.
    """
    p = check_vector("goal_position", goal_position, 3)
    distance = float(np.linalg.norm(p - _first_joint_origin(robot)))
    reach = reach_radius(robot)
    if distance > reach:
        raise UnreachableGoalError(p, distance, reach)
    return distance
