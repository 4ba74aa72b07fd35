r"""End configurations of the initial trajectories of singularity-aware plans (METHOD.md section 19).

The planner initializes with the straight line in joint space from the start to an
IK solution of the goal (:mod:`manip_planner.kinematics.ik`). For a position goal a 6-joint arm
keeps a 3-dimensional family of such solutions (a 7-joint arm a 4-dimensional one, with
several branches); the damped least-squares IK returns the one closest to its seed,
whatever its manipulability. For singularity-aware plans

* :func:`manipulability_ascent` moves that solution along the family towards higher
  manipulability (METHOD.md section 1), so that the optimizer starts nearer the
  trajectories it ends with (about a third fewer iterations on the UR10 scenarios);
* :func:`end_configuration_candidates` looks for other branches of the family: IK from
  several deterministic seeds, each ascended, the ones the arm can reach within the
  plan's duration, ranked by manipulability. The planner solves from the best of them
  as well when it is clearly better than the nearby one (``solvers.attempts``).

Each ascent iteration takes a projected gradient step on ``ln lambda`` in the null space of
the position Jacobian ``J_v``,

.. math::

    \Delta q = -\alpha \, (I - J_f^+ J_f) \, \nabla h, \qquad h = \ln(\lambda_{max}/\lambda),

clipped to ``MAX_STEP``, followed by Gauss-Newton steps ``q <- q - J_f^+ (p(q) - p_goal)``
back onto the goal; the step size grows after a step that lowers ``h`` and halves (the
step undone) after one that does not. ``J_f`` holds the columns of the *free* joints:
a joint at its bound (the position limits less ``margin``) that the step would push
outwards is held there (an active set), so that an IK solution next to a limit can
still move along the family. Without that (the plain clipped step), of the 10 Panda IK
solutions of the random benchmark (seeds 0 and 1) that lay within the margin of a limit,
9 kept their manipulability to three digits; with it 8 of them rise (e.g. 0.15 to 0.70
lambda_max).
"""

from __future__ import annotations

from typing import List

import numpy as np
import pinocchio as pin

from manip_planner.kinematics.ik import solve_position_ik
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.trajectory.duration import minimum_duration
from manip_planner.validation import check_vector

__all__ = ["manipulability_ascent", "end_configuration_candidates", "EndCandidate", "line_manipulability"]

#: Largest joint change of one null-space step, rad.
MAX_STEP = 0.3
#: Gauss-Newton corrections back onto the goal after each step.
GOAL_CORRECTIONS = 3
#: Stop when the null-space step is below this, rad.
STEP_TOL = 1e-3
#: A joint closer than this to its bound counts as on it, rad.
BOUND_TOL = 1e-9
#: Largest goal error of an accepted ascent step, m.
GOAL_TOL = 1e-6
#: Two candidates closer than this (largest joint difference) are the same, rad.
DISTINCT = 0.2
#: Iteration limit of the IK from each seed of :func:`end_configuration_candidates`.
IK_ITERATIONS = 100


def _pinv_rows(J: np.ndarray) -> np.ndarray:
    """Right pseudo-inverse ``J^T (J J^T)^-1`` of a full-row-rank J (lightly regularized)."""
    return J.T @ np.linalg.inv(J @ J.T + 1e-10 * np.eye(J.shape[0]))


def _onto_goal(robot: RobotModel, data: pin.Data, q: np.ndarray, goal: np.ndarray, lower, upper) -> np.ndarray:
    """Gauss-Newton steps onto the goal; a joint that a step would push through its bound is held there."""
    for _ in range(GOAL_CORRECTIONS):
        e = robot.tool_position(data, q) - goal
        J = robot.tool_jacobian(data, q)[:3]
        free = np.ones(q.size, dtype=bool)
        step = np.zeros(q.size)
        for _pass in range(q.size):
            step = np.zeros(q.size)
            step[free] = -_pinv_rows(J[:, free]) @ e
            out = free & (((q + step) < lower) | ((q + step) > upper))
            if not out.any() or out.sum() == free.sum():
                break
            free &= ~out
        q = np.clip(q + step, lower, upper)
    return q


def _null_space_step(g: np.ndarray, Jv: np.ndarray, q: np.ndarray, lower, upper) -> np.ndarray:
    """Minus the gradient projected into the null space of the free joints' position Jacobian."""
    free = np.ones(q.size, dtype=bool)
    step = np.zeros(q.size)
    for _ in range(q.size):
        step = np.zeros(q.size)
        if free.sum() <= Jv.shape[0]:
            return step
        Jf, gf = Jv[:, free], g[free]
        step[free] = -(gf - _pinv_rows(Jf) @ (Jf @ gf))
        held = free & (((q <= lower + BOUND_TOL) & (step < 0.0)) | ((q >= upper - BOUND_TOL) & (step > 0.0)))
        if not held.any():
            return step
        free &= ~held
    return step


def manipulability_ascent(
    model: ManipulabilityModel, data: pin.Data, goal_position, q0, iterations: int = 40, margin: float = 0.1
) -> np.ndarray:
    """Raise the manipulability of an IK solution while keeping the tool on the goal.

    Parameters
    ----------
    model : ManipulabilityModel
        Manipulability of the robot (``model.robot``).
    data : pinocchio.Data
        Work buffer of the robot (overwritten).
    goal_position : array_like
        Shape (3,): the goal of the tool origin, base frame, m.
    q0 : array_like
        Shape (n,): an IK solution of the goal, rad.
    iterations : int
        Null-space steps at most.
    margin : float
        Distance kept from the joint position limits, rad (a joint of ``q0`` already
        closer to its limit may stay where it is, but does not move closer).

    Returns
    -------
    np.ndarray
        Shape (n,): a configuration with the tool on the goal (to the accuracy of the
        corrections, ~1e-9 m) and manipulability at least that of ``q0``; ``q0``
        itself when no step helps.

    Raises
    ------
    InvalidInputError
        On a goal or configuration of the wrong shape or with NaN/inf.
    """
    robot = model.robot
    goal = check_vector("goal_position", goal_position, 3)
    q = robot.check_q(q0, "q0").copy()
    lower = np.minimum(robot.limits.lower + margin, q)
    upper = np.maximum(robot.limits.upper - margin, q)
    h, g = model.costs_and_gradients(data, q[None])
    h, g = float(h[0]), g[0]
    alpha = 1.0
    for _ in range(int(iterations)):
        Jv = robot.tool_jacobian(data, q)[:3]
        step = alpha * _null_space_step(g, Jv, q, lower, upper)
        size = float(np.max(np.abs(step)))
        if size < STEP_TOL or h <= 0.0:
            break
        if size > MAX_STEP:
            step *= MAX_STEP / size
        q_new = _onto_goal(robot, data, np.clip(q + step, lower, upper), goal, lower, upper)
        h_new, g_new = model.costs_and_gradients(data, q_new[None])
        if h_new[0] < h and np.linalg.norm(robot.tool_position(data, q_new) - goal) < GOAL_TOL:
            q, h, g = q_new, float(h_new[0]), g_new[0]
            alpha *= 1.5
        else:
            alpha *= 0.5
    return q


class EndCandidate:
    """An end configuration for the initial trajectory.

    Attributes
    ----------
    q : np.ndarray
        Shape (n,): the configuration, rad (tool on the goal).
    manipulability : float
        lambda(q).
    line_manipulability : float
        Mean of lambda over the straight joint-space line from the start to ``q`` (the
        initial trajectory), :data:`LINE_SAMPLES` evenly spaced points.
    motion_time : float
        Rest-to-rest lower bound of the joint motion from the start to ``q``, s
        (:func:`~manip_planner.trajectory.duration.minimum_duration`).
    """

    __slots__ = ("q", "manipulability", "line_manipulability", "motion_time")

    def __init__(self, q: np.ndarray, manipulability: float, line_manipulability: float, motion_time: float):
        self.q = q
        self.manipulability = float(manipulability)
        self.line_manipulability = float(line_manipulability)
        self.motion_time = float(motion_time)

    def __repr__(self):
        return (
            f"EndCandidate(lambda={self.manipulability:.4g}, line lambda={self.line_manipulability:.4g}, "
            f"motion_time={self.motion_time:.3g} s)"
        )


#: Points of the straight line on which :attr:`EndCandidate.line_manipulability` is averaged.
LINE_SAMPLES = 21


def line_manipulability(model: ManipulabilityModel, data: pin.Data, q_start, q_end) -> float:
    """Mean manipulability over the straight joint-space line from ``q_start`` to ``q_end``."""
    s = np.linspace(0.0, 1.0, LINE_SAMPLES)[:, None]
    Q = (1.0 - s) * np.asarray(q_start, dtype=float)[None, :] + s * np.asarray(q_end, dtype=float)[None, :]
    return float(np.mean(model.values(data, Q)))


def end_configuration_candidates(
    model: ManipulabilityModel,
    data: pin.Data,
    goal_position,
    q_start,
    qd_start,
    limits,
    max_motion_time: float,
    seeds: int = 8,
    seed: int = 0,
    ascent_iterations: int = 40,
) -> List[EndCandidate]:
    """Distinct ascended IK solutions of a position goal that the arm can reach in time, best first.

    Parameters
    ----------
    model : ManipulabilityModel
    data : pinocchio.Data
        Work buffer (overwritten).
    goal_position : array_like
        Shape (3,), base frame, m.
    q_start, qd_start : array_like
        Shape (n,): the plan's start state (rad, rad/s; ``qd_start`` None = at rest).
    limits : JointLimits
        Speed and acceleration limits of the plan (the rest-to-rest bound uses them).
    max_motion_time : float
        Candidates whose rest-to-rest bound from the start exceeds this are dropped, s.
    seeds : int
        IK seeds, drawn uniformly in the box of joint positions the arm can reach from the
        start within ``max_motion_time`` (per joint, at its speed limit; cut to the position
        limits) by a generator seeded with ``seed``: deterministic, so every call for the
        same problem gives the same list.
    seed : int

    Returns
    -------
    list of EndCandidate
        Sorted by decreasing :attr:`~EndCandidate.line_manipulability` (a straight line
        that crosses a singular configuration scores low); two candidates are distinct
        when some joint differs by more than :data:`DISTINCT`.
    """
    robot = model.robot
    goal = check_vector("goal_position", goal_position, 3)
    q_start = robot.check_q(q_start, "q_start")
    qd_start = np.zeros(robot.n_dof) if qd_start is None else np.asarray(qd_start, dtype=float)
    rng = np.random.default_rng(seed)
    reach = np.asarray(limits.max_velocity, dtype=float) * float(max_motion_time)
    lo = np.maximum(robot.limits.lower, q_start - reach)
    hi = np.minimum(robot.limits.upper, q_start + reach)
    found: List[EndCandidate] = []
    for _ in range(int(seeds)):
        ik = solve_position_ik(robot, data, goal, rng.uniform(lo, hi), restarts=0, max_iterations=IK_ITERATIONS)
        if not ik.converged:
            continue
        if any(np.max(np.abs(ik.q - c.q)) < DISTINCT for c in found):
            continue  # the same branch as one already ascended
        q = manipulability_ascent(model, data, goal, ik.q, iterations=ascent_iterations)
        t_motion, _ = minimum_duration(q_start, qd_start, q, limits.max_velocity, limits.max_acceleration)
        if t_motion > max_motion_time or any(np.max(np.abs(q - c.q)) < DISTINCT for c in found):
            continue
        found.append(EndCandidate(q, model.value(data, q), line_manipulability(model, data, q_start, q), t_motion))
    found.sort(key=lambda c: -c.line_manipulability)
    return found
