r"""A NEO-style reactive controller: one quadratic program per control step.

The greedy baseline of the experiments, after Haviland & Corke, "NEO: A Novel
Expeditious Optimisation Algorithm for Reactive Motion Control of Manipulators"
(RA-L 2021). At every control step k (period ``dt``) it sees only the present state
``(q_k, qd_k)`` and chooses the next joint velocity ``qd_{k+1}`` and a Cartesian slack
``delta`` by solving

.. math::

    \min_{x = [\dot q; \delta]} \; \tfrac12 x^T \mathrm{diag}(w_q I_n, w_\delta I_3) x
        + c^T x, \qquad c = [-k_m \nabla_q(\lambda/\lambda_{max}); 0]

    \text{s.t.} \quad J_v(q_k) \dot q + \delta = \nu = k_p (p_{goal} - p(q_k)),
    \qquad l \le x \le u

* The task is the tool *position* (3 rows of the tool Jacobian), like the planner's
  goal; the slack lets the controller give up task velocity for manipulability
  while the goal is far; ``w_delta = 1 / max(|e|, e_min)`` (NEO's choice) makes the
  task dominate near the goal.
* The linear cost is the gradient of the same manipulability the planner maximizes
  (Yoshikawa's, ``ManipulabilityModel``, full 6 x n Jacobian by default), normalized
  by ``lambda_max``.
* Speed limits are bounds ``|qd| <= v_max``; acceleration limits are bounds on the
  change of the joint velocity per control step, ``|qd_{k+1} - qd_k| <= a_max dt``.
* Joint position limits are NEO's velocity dampers: within the influence distance
  ``rho_i`` of a limit, the speed towards it is at most
  ``xi (rho - rho_s) / (rho_i - rho_s)``. NEO writes them as inequality rows of a
  single joint each, which are bounds; they are intersected with a braking bound
  (the speed from which the acceleration limit still stops the joint before
  ``limit - rho_s``), needed once accelerations are limited. Where a position bound
  asks for more deceleration than the acceleration limit allows, the acceleration
  limit wins and the joint brakes as hard as allowed.
* Obstacles (optional, an :class:`~manip_planner.collision.arm.ArmCollisionChecker`) are
  NEO's collision velocity dampers: for every capsule-obstacle pair closer than
  ``d_i``, its signed distance ``d`` may shrink at most at
  ``xi_c (d - d_s) / (d_i - d_s)``, i.e. ``-D(q_k) qd <= xi_c (d - d_s) / (d_i - d_s)``
  with ``D = dd/dq``. As the acceleration limit can make these rows unsatisfiable, they
  share one slack ``sigma >= 0`` (``-D qd - sigma <= ...``) weighted ``w_sigma``, so the
  QP always has a solution; steps with ``sigma`` > 1 mm/s are counted. Self-collision (an
  optional :class:`~manip_planner.collision.self_collision.SelfCollisionChecker`, the planner's
  capsule pairs) adds the same damper rows for the arm's own link pairs.

Between control instants the velocity ramps linearly from ``qd_k`` to ``qd_{k+1}``
(constant acceleration over the step, positions by the trapezoidal rule), so the
recorded samples are exactly the piecewise-quadratic motion whose cubic Hermite
interpolation (what the one limit check inspects) has acceleration
``(qd_{k+1} - qd_k) / dt``. The run is deterministic.

The controller *arrives* at the first control instant where the tool is within
``goal_tolerance`` of the goal and every joint moves slower than ``rest_speed``
(near rest); its figures are taken over ``[0, arrival]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import qpsolvers

from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_model import JointLimits, RobotModel

__all__ = ["DEFAULT_NEO_SETTINGS", "NeoSettings", "ReactiveResult", "run_neo", "step_bounds", "effective_limits"]


@dataclass(frozen=True)
class NeoSettings:
    """Settings of the NEO-style controller.

    Attributes
    ----------
    dt : float
        Control period, s.
    position_gain : float
        k_p of the Cartesian servo nu = k_p (p_goal - p), 1/s.
    max_task_speed : float
        Cap on |nu|, m/s (inf = none).
    manipulability_gain : float
        k_m: weight of the normalized manipulability gradient in the linear cost.
    joint_velocity_weight : float
        w_q of the joint-velocity term, (rad/s)^-2 (NEO uses 0.01).
    slack_bound : float
        Bound on each slack component, m/s.
    min_slack_error : float
        e_min of the slack weight 1 / max(|e|, e_min), m.
    damper_influence, damper_stop : float
        rho_i and rho_s of the position-limit velocity damper, rad.
    damper_gain : float
        xi of the velocity damper, rad/s.
    goal_tolerance : float
        Distance of the tool from the goal counted as arrived, m.
    rest_speed : float
        Largest joint speed counted as (near) rest at arrival, rad/s.
    max_time : float
        The run stops here when it has not arrived, s.
    manipulability : str
        "full" or "translation", as the planner's ``manipulability`` setting.
    collision_influence, collision_stop : float
        d_i and d_s of the collision damper, m.
    collision_gain : float
        xi_c of the collision damper, m/s.
    collision_slack_weight : float
        w_sigma of the collision rows' common slack, (m/s)^-2.
    """

    dt: float = 0.01
    position_gain: float = 4.0
    max_task_speed: float = math.inf
    manipulability_gain: float = 0.3
    joint_velocity_weight: float = 0.01
    slack_bound: float = 10.0
    min_slack_error: float = 1e-4
    damper_influence: float = 0.5
    damper_stop: float = 0.05
    damper_gain: float = 1.0
    goal_tolerance: float = 1e-3
    rest_speed: float = 0.05
    max_time: float = 10.0
    manipulability: str = "full"
    collision_influence: float = 0.3
    collision_stop: float = 0.02
    collision_gain: float = 1.0
    collision_slack_weight: float = 1e6

    def __post_init__(self):
        for name in ("dt", "position_gain", "joint_velocity_weight", "slack_bound", "min_slack_error",
                     "damper_gain", "goal_tolerance", "rest_speed", "max_time", "max_task_speed"):  # fmt: skip
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and value > 0 and not math.isnan(value)):
                raise InvalidInputError(name, value, "must be a positive number")
        if not (self.manipulability_gain >= 0 and math.isfinite(self.manipulability_gain)):
            raise InvalidInputError("manipulability_gain", self.manipulability_gain, "must be finite and >= 0")
        if not (0 <= self.collision_stop < self.collision_influence):
            raise InvalidInputError(
                "collision_stop",
                self.collision_stop,
                f"must lie in [0, collision_influence = {self.collision_influence})",
            )
        if not (self.collision_gain > 0 and self.collision_slack_weight > 0):
            raise InvalidInputError(
                "collision_gain",
                (self.collision_gain, self.collision_slack_weight),
                "gain and slack weight must be > 0",
            )
        if not (0 <= self.damper_stop < self.damper_influence):
            raise InvalidInputError(
                "damper_stop", self.damper_stop, f"must lie in [0, damper_influence = {self.damper_influence})"
            )


#: The controller's default settings.
DEFAULT_NEO_SETTINGS = NeoSettings()


@dataclass(frozen=True)
class ReactiveResult:
    """Run of the reactive controller.

    Attributes
    ----------
    times : np.ndarray
        Shape (K,), s; control instants from 0 to the arrival (or the time-out).
    positions, velocities : np.ndarray
        Shape (K, n), rad and rad/s, at the control instants.
    accelerations : np.ndarray
        Shape (K, n), rad/s^2: the constant acceleration of the step that starts at
        each instant (zero at the last one).
    manipulability : np.ndarray
        Shape (K,).
    arrival_time_s : float or None
        First instant within ``goal_tolerance`` and below ``rest_speed``; None if never.
    mean_manipulability, min_manipulability, final_manipulability : float
        Time-mean (trapezoidal), minimum and last manipulability over the run.
    min_manipulability_after : float
        Minimum over t >= 0.2 of the run's duration.
    goal_error_m : float
        Tool distance from the goal at the last instant, m.
    max_speed_ratio, max_acceleration_ratio : float
        Largest |qd_j| / v_max_j and |qdd_j| / a_max_j (0 where a_max is infinite).
    qp_failures : int
        Control steps where the QP had no solution (then the joints brake as hard as allowed).
    settings : NeoSettings
    min_clearance_m : float or None
        Smallest capsule-obstacle distance over the run, m (None without obstacles).
    min_self_clearance_m : float or None
        Smallest distance between the checked capsule pairs of the arm, m (None without
        a self-collision checker).
    collision_relaxed_steps : int
        Control steps whose collision dampers needed their slack beyond 1 mm/s (acceleration-limited).
    """

    times: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    manipulability: np.ndarray
    arrival_time_s: Optional[float]
    mean_manipulability: float
    min_manipulability: float
    min_manipulability_after: float
    final_manipulability: float
    goal_error_m: float
    max_speed_ratio: float
    max_acceleration_ratio: float
    qp_failures: int
    settings: NeoSettings
    min_clearance_m: Optional[float] = None
    collision_relaxed_steps: int = 0
    min_self_clearance_m: Optional[float] = None

    @property
    def arrived(self) -> bool:
        """True when the controller reached the goal and came to (near) rest."""
        return self.arrival_time_s is not None


def effective_limits(limits: JointLimits):
    """Speed and acceleration limits a controller must keep, shape (n,) each (rad/s, rad/s^2).

    The scaled limits ``limits.max_velocity`` and ``limits.max_acceleration`` (MoveIt's
    default scaling factors applied; ``inf`` acceleration where none is given), the
    ones the limit check holds plans to.
    """
    return np.asarray(limits.max_velocity, dtype=float), np.asarray(limits.max_acceleration, dtype=float)


def step_bounds(
    q: np.ndarray,
    qd: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    v_max: np.ndarray,
    a_max: np.ndarray,
    dt: float,
    settings: NeoSettings,
):
    """Bounds ``(lb, ub)`` on the next joint velocity, shape (n,) each, rad/s.

    Speed limit, acceleration limit (change per step), NEO's position-limit velocity
    damper and the braking bound; see the module notes. Always ``lb <= ub``.
    """
    rho_i, rho_s, xi = settings.damper_influence, settings.damper_stop, settings.damper_gain
    a_step = a_max * dt
    lb = np.maximum(-v_max, qd - a_step)
    ub = np.minimum(v_max, qd + a_step)
    # Damper (NEO): speed towards a limit at most xi (rho - rho_s) / (rho_i - rho_s).
    d_up, d_lo = upper - q, q - lower
    ub_pos = np.where(d_up <= rho_i, xi * (d_up - rho_s) / (rho_i - rho_s), np.inf)
    lb_pos = np.where(d_lo <= rho_i, -xi * (d_lo - rho_s) / (rho_i - rho_s), -np.inf)
    finite_a = np.isfinite(a_max)
    if np.any(finite_a):
        # Braking: after the step (trapezoidal), v^2 / (2 a) + v dt / 2 <= D must hold.
        a = np.where(finite_a, a_max, 1.0)
        D_up = (upper - rho_s) - q - 0.5 * dt * qd
        D_lo = q - (lower + rho_s) + 0.5 * dt * qd
        brake_up = np.where(D_up >= 0, a * (-0.5 * dt + np.sqrt(0.25 * dt * dt + 2.0 * np.maximum(D_up, 0) / a)), 0.0)
        brake_lo = np.where(D_lo >= 0, a * (-0.5 * dt + np.sqrt(0.25 * dt * dt + 2.0 * np.maximum(D_lo, 0) / a)), 0.0)
        ub_pos = np.where(finite_a, np.minimum(ub_pos, brake_up), ub_pos)
        lb_pos = np.where(finite_a, np.maximum(lb_pos, -brake_lo), lb_pos)
    # Position bounds give way to the speed and acceleration bounds (which always intersect).
    ub_new = np.clip(ub_pos, lb, ub)
    lb_new = np.clip(lb_pos, lb, ub_new)
    return lb_new, ub_new


def run_neo(
    robot: RobotModel,
    q0: np.ndarray,
    goal: np.ndarray,
    lambda_max: Optional[float] = None,
    settings: NeoSettings = DEFAULT_NEO_SETTINGS,
    limits: Optional[JointLimits] = None,
    manipulability: Optional[ManipulabilityModel] = None,
    collision=None,
    self_collision=None,
) -> ReactiveResult:
    """Run the controller from rest at ``q0`` (rad) to the tool position ``goal`` (base frame, m).

    Parameters
    ----------
    robot : RobotModel
    q0 : np.ndarray
        Shape (n,): start configuration, rad (within the position limits).
    goal : np.ndarray
        Shape (3,): goal of the tool origin, m.
    lambda_max : float, optional
        Normalization of the manipulability gradient; the model's estimate when omitted.
    settings : NeoSettings
    limits : JointLimits, optional
        Position, speed and acceleration limits; default ``robot.limits``.
    manipulability : ManipulabilityModel, optional
        Shared model (avoids re-estimating lambda_max).
    collision : ArmCollisionChecker, optional
        Arm capsules and obstacles for the collision dampers; None = no obstacles.
    self_collision : SelfCollisionChecker, optional
        The arm's capsule pairs for self-collision dampers; None = none.

    Returns
    -------
    ReactiveResult
    """
    if not isinstance(settings, NeoSettings):
        raise InvalidInputError("settings", settings, "must be NeoSettings")
    limits = robot.limits if limits is None else limits
    q = robot.check_q(q0, "q0").copy()
    goal = np.asarray(goal, dtype=float).reshape(3)
    manip = manipulability or ManipulabilityModel(robot, kind=settings.manipulability, lambda_max=lambda_max)
    lam_max = float(manip.lambda_max if lambda_max is None else lambda_max)
    data = robot.create_data()
    n = robot.n_dof
    v_max, a_max = effective_limits(limits)
    lower, upper = np.asarray(limits.lower, dtype=float), np.asarray(limits.upper, dtype=float)
    dt = settings.dt
    steps = int(math.ceil(settings.max_time / dt))
    checkers = [ch for ch in (collision, self_collision) if ch is not None and ch.n_pairs > 0]
    use_collision = bool(checkers)
    m = n + 3 + (1 if use_collision else 0)
    P = np.zeros((m, m))
    P[np.arange(n), np.arange(n)] = settings.joint_velocity_weight
    if use_collision:
        P[m - 1, m - 1] = settings.collision_slack_weight
    A = np.zeros((3, m))
    A[:, n : n + 3] = np.eye(3)
    c = np.zeros(m)
    extra_lb = np.concatenate([np.full(3, -settings.slack_bound), np.zeros(m - n - 3)])
    extra_ub = np.concatenate([np.full(3, settings.slack_bound), np.full(m - n - 3, np.inf)])
    d_i, d_s, xi_c = settings.collision_influence, settings.collision_stop, settings.collision_gain
    qd = np.zeros(n)
    times, Q, QD, QDD, lam = [], [], [], [], []
    arrival, failures, relaxed = None, 0, 0
    min_clear = {id(ch): math.inf for ch in checkers}
    for k in range(steps + 1):
        t = k * dt
        log_lam, dlog = manip.log_lambda_and_gradient(data, q)
        value = math.exp(log_lam)
        J = robot.tool_jacobian(data, q)
        p = robot.tool_position(data, q)
        e = goal - p
        err = float(np.linalg.norm(e))
        G = h = None
        if use_collision:
            dists = [ch.signed_distances(data, q) for ch in checkers]
            for ch, (d_ch, _) in zip(checkers, dists):
                min_clear[id(ch)] = min(min_clear[id(ch)], float(d_ch.min()))
            d = np.concatenate([dd for dd, _ in dists])
            D = np.vstack([DD for _, DD in dists])
            near = d < d_i
            if np.any(near):
                G = np.zeros((int(near.sum()), m))
                G[:, :n] = -D[near]
                G[:, m - 1] = -1.0
                h = xi_c * (d[near] - d_s) / (d_i - d_s)
        times.append(t)
        Q.append(q.copy())
        QD.append(qd.copy())
        lam.append(float(manip.value(data, q)))
        if err <= settings.goal_tolerance and float(np.max(np.abs(qd))) <= settings.rest_speed:
            arrival = t
            QDD.append(np.zeros(n))
            break
        if k == steps:
            QDD.append(np.zeros(n))
            break
        nu = settings.position_gain * e
        speed = float(np.linalg.norm(nu))
        if speed > settings.max_task_speed:
            nu *= settings.max_task_speed / speed
        P[n : n + 3, n : n + 3] = np.eye(3) / max(err, settings.min_slack_error)
        A[:, :n] = J[:3]
        c[:n] = -settings.manipulability_gain * (value / lam_max) * dlog  # -k_m d(lambda/lambda_max)/dq
        lb, ub = step_bounds(q, qd, lower, upper, v_max, a_max, dt, settings)
        # quadprog takes a bound as two inequalities: keep them from coinciding (lb == ub).
        widen = np.where(ub - lb < 1e-9, 1e-9, 0.0)
        x = qpsolvers.solve_qp(
            P,
            c,
            G=G,
            h=h,
            A=A,
            b=nu,
            lb=np.concatenate([lb - widen, extra_lb]),
            ub=np.concatenate([ub + widen, extra_ub]),
            solver="quadprog",
        )
        if x is None or not np.all(np.isfinite(x)):
            failures += 1
            qd_next = np.clip(np.zeros(n), lb, ub)  # brake as hard as allowed
        else:
            qd_next = np.clip(x[:n], lb, ub)  # remove solver round-off beyond the bounds
            if use_collision and G is not None and x[m - 1] > 1e-3:
                relaxed += 1
        QDD.append((qd_next - qd) / dt)
        q = q + 0.5 * dt * (qd + qd_next)
        qd = qd_next
    times, Q, QD, QDD, lam = map(np.asarray, (times, Q, QD, QDD, lam))
    T = times[-1]
    mean = float(np.trapezoid(lam, times) / T) if T > 0 else float(lam[0])
    after = times >= 0.2 * T
    with np.errstate(divide="ignore", invalid="ignore"):
        acc_ratio = np.where(np.isfinite(a_max), np.abs(QDD) / a_max, 0.0)
    return ReactiveResult(
        times=times,
        positions=Q,
        velocities=QD,
        accelerations=QDD,
        manipulability=lam,
        arrival_time_s=arrival,
        mean_manipulability=mean,
        min_manipulability=float(lam.min()),
        min_manipulability_after=float(lam[after].min()),
        final_manipulability=float(lam[-1]),
        goal_error_m=float(np.linalg.norm(goal - robot.tool_position(data, Q[-1]))),
        max_speed_ratio=float(np.max(np.abs(QD) / v_max)),
        max_acceleration_ratio=float(np.max(acc_ratio)),
        qp_failures=failures,
        settings=settings,
        min_clearance_m=min_clear.get(id(collision)) if collision is not None else None,
        collision_relaxed_steps=relaxed,
        min_self_clearance_m=min_clear.get(id(self_collision)) if self_collision is not None else None,
    )
