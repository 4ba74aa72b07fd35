r"""The solves behind one plan: feasibility rounds, fallbacks, shortest duration, deadline.

:func:`plan_problem` is what :meth:`~manip_planner.planner.Planner.plan` runs on a
prepared request; every solve it makes is recorded as an
:class:`~manip_planner.results.Attempt` in ``PlanResult.attempts``.

* **Feasibility rounds** (METHOD.md section 10, :func:`solve_feasible`): a solve whose
  continuous trajectory leaves a position, velocity or acceleration limit (or misses the
  goal) is solved again from its own solution with the weights of every limit hinge
  (or of the goal) multiplied by ``PlannerConfig.feasibility_penalty_growth``: penalty
  escalation, so the limits win over the singularity and goal factors within a few
  rounds instead of being traded against them at a fixed weight. A trajectory that
  penetrates an obstacle gets the same escalation of its collision hinges.
* **Fallbacks** (METHOD.md section 12, :func:`plan_at`): when the singularity-aware
  solve fails, plain GPMP2 is solved; when it succeeds, the singularity-aware problem
  is solved again warm-started from the GPMP2 trajectory, and the better of the two
  ok plans by time-mean manipulability is returned (the GPMP2 plan itself when the warm
  start does not beat it), so a singularity-aware request never fails where GPMP2
  succeeds and never returns a lower mean manipulability than that GPMP2 plan.
* **Shortest duration** (METHOD.md section 13, :func:`plan_shortest`): for
  ``duration = 0`` a bracketing search on T, from the rest-to-rest bound, with a
  time-scaling estimate and bisection down to :data:`DURATION_RTOL`.
* **Deadline** (METHOD.md section 14): ``deadline`` is checked by the optimizer between
  iterations and here between attempts; when it passes, the plan ends with
  ``PlanStatus.TIMEOUT`` and the best trajectory so far, unless an ok plan is at hand.
"""

from __future__ import annotations

import time
from dataclasses import replace
from typing import List, Optional, Tuple

import numpy as np

from manip_planner.collision.start_contact import self_clearance_along
from manip_planner.results import Attempt, PlanResult, PlanStatus
from manip_planner.solvers.batch import SolveOutcome, solve_batch
from manip_planner.solvers.graph import (
    FactorBuilder,
    GraphSpec,
    states_to_values,
    straight_line_values,
    values_to_states,
)
from manip_planner.trajectory.curve import Trajectory
from manip_planner.trajectory.initialization import DISTINCT as DISTINCT_END
from manip_planner.trajectory.initialization import (
    end_configuration_candidates,
    line_manipulability,
    manipulability_ascent,
)
from manip_planner.trajectory.limit_check import check_trajectory_limits

__all__ = ["plan_problem", "plan_at", "plan_shortest", "solve_feasible", "boundary_violation", "DURATION_RTOL"]

#: Largest deviation of the first support state from the requested start (rad, rad/s)
#: and largest final speed (rad/s) of an ok plan.
START_TOLERANCE = 1e-4
END_SPEED_TOLERANCE = 1e-3
#: Sample period of the collision check between feasibility rounds, s (the published one).
COLLISION_CHECK_DT = 0.01
#: Relative width of the final bracket of the shortest-duration search.
DURATION_RTOL = 0.03
#: Longest duration the search tries, as a multiple of the rest-to-rest bound (and
#: at least this many seconds).
DURATION_SEARCH_FACTOR = 8.0
DURATION_SEARCH_MIN_S = 10.0
#: Other end configurations must be reachable (rest-to-rest bound) within this fraction of the duration.
END_REACH_FRACTION = 0.8
#: Null-space ascent steps of each IK solution while the candidates are ranked (the one solved
#: gets the full ascent): 16 seeds screened this way cost what 8 fully ascended ones did.
SCREENING_ASCENT_ITERATIONS = 10


def _trajectory(planner, values, duration: float) -> Trajectory:
    cfg = planner.config
    states = values_to_states(values, cfg.n_support)
    times = np.linspace(0.0, duration, cfg.n_support + 1)
    return Trajectory(times=times, states=states, qc=cfg.qc, joint_names=planner.robot.joint_names)


def _infeasible(
    planner, spec: GraphSpec, outcome: SolveOutcome, limits, start_contacts=None
) -> Tuple[bool, bool, bool]:
    """(limits violated or boundary states not kept, goal missed, in collision) of a finite outcome."""
    traj = _trajectory(planner, outcome.values, spec.duration)
    limits_bad = check_trajectory_limits(traj, limits) is not None or boundary_violation(traj, spec) != ""
    q_end = traj.positions[-1]
    goal_err, orientation_err = planner.goal_errors(q_end, spec)
    collision = False
    positions = None
    if planner.checker is not None and planner.checker.n_pairs:
        positions = traj.sample(COLLISION_CHECK_DT, knots=True).positions
        collision = planner.checker.min_clearance_along(planner._data, positions)[0] < 0.0
    self_checker = getattr(planner, "self_checker", None)
    if not collision and self_checker is not None and self_checker.n_pairs:  # self-collision: same hinge sigma
        if positions is None:
            positions = traj.sample(COLLISION_CHECK_DT, knots=True).positions
        collision = self_clearance_along(self_checker, planner._data, positions, start_contacts)[0] < 0.0
    missed = goal_err > planner.config.goal_tolerance or orientation_err > planner.config.goal_orientation_tolerance
    return limits_bad, missed, collision


def boundary_violation(traj: Trajectory, spec: GraphSpec) -> str:
    """Why the trajectory does not start at the requested state or end at rest, or "".

    Tolerances :data:`START_TOLERANCE` (rad, rad/s) and :data:`END_SPEED_TOLERANCE` (rad/s).
    """
    n = traj.n_dof
    dx = np.abs(traj.states[0] - spec.start_state)
    if dx.max() > START_TOLERANCE:
        j = int(np.argmax(dx))
        what = "position" if j < n else "velocity"
        return (
            f"the trajectory leaves the start state: joint {traj.joint_names[j % n]!r} {what} differs by "
            f"{dx[j]:.2e} (tolerance {START_TOLERANCE:g})"
        )
    v = np.abs(traj.velocities[-1])
    if v.max() > END_SPEED_TOLERANCE:
        j = int(np.argmax(v))
        return (
            f"the trajectory does not end at rest: joint {traj.joint_names[j]!r} moves at {v[j]:.3g} rad/s "
            f"at t = T (tolerance {END_SPEED_TOLERANCE:g} rad/s)"
        )
    return ""


def solve_feasible(
    planner, spec: GraphSpec, initial, limits, deadline: Optional[float], start_contacts=None
) -> SolveOutcome:
    """Solve ``spec``, then escalate the limit (and goal) weights until feasible (METHOD.md section 10).

    ``start_contacts`` (:attr:`PreparedProblem.start_contacts`) are judged on the meshes
    (METHOD.md section 26).

    Returns
    -------
    SolveOutcome
        Of the last round, with ``iterations`` and ``solve_time_s`` summed over rounds
        and ``extras``-free; ``timed_out`` when the deadline stopped any round.
    """
    cfg = planner.config
    builder = planner.builder
    if not spec.use_singularity:
        # plain GPMP2 trajectories are smooth: the acceleration hinges are added only if its
        # solution breaks a limit (measured: table scenario 8 instead of 18 iterations)
        spec = replace(spec, acceleration_hinges=False)
    outcome = solve_batch(builder, spec, initial, deadline=deadline)
    iterations, elapsed = outcome.iterations, outcome.solve_time_s
    growth = cfg.feasibility_penalty_growth
    for _ in range(cfg.feasibility_rounds):
        if not outcome.finite or outcome.timed_out:
            break
        limits_bad, goal_bad, collision = _infeasible(planner, spec, outcome, limits, start_contacts)
        if not (limits_bad or goal_bad or collision):
            break
        if collision:  # the collision hinges' weight, through their configured sigma
            sigma = builder.config.sigma_obstacle / growth
            builder = FactorBuilder(
                planner.robot,
                builder.config.with_changes(sigma_obstacle=sigma),
                planner.manipulability,
                planner.checker,
                getattr(planner, "self_checker", None),
            )
        if deadline is not None and time.perf_counter() >= deadline:
            outcome = replace(outcome, timed_out=True)
            break
        lazy = not spec.acceleration_hinges
        spec = replace(
            spec,
            acceleration_hinges=True,
            limit_weight=spec.limit_weight * (growth if limits_bad and not lazy else 1.0),
            boundary_weight=spec.boundary_weight * (growth if limits_bad and not lazy else 1.0),
            goal_weight=spec.goal_weight * (growth if goal_bad else 1.0),
        )
        outcome = solve_batch(
            builder,
            spec,
            outcome.values,
            deadline=deadline,
            continuation=False,
            lambda_initial=outcome.lambda_final,
        )
        iterations += outcome.iterations
        elapsed += outcome.solve_time_s
    return replace(outcome, iterations=iterations, solve_time_s=elapsed)


def _attempt(planner, problem, name, spec, initial, sample_dt, deadline) -> Tuple[PlanResult, Attempt]:
    contacts = getattr(problem, "start_contacts", None)
    outcome = solve_feasible(planner, spec, initial, problem.limits, deadline, contacts)
    result = planner.make_result(
        spec,
        outcome,
        problem.init_time_s,
        sample_dt,
        method=f"batch-{planner.config.solver}",
        limits=problem.limits,
        start_contacts=contacts,
    )
    result = replace(result, graph=outcome.graph)
    record = Attempt(
        name=name,
        status=result.status,
        mean_manipulability=result.mean_manipulability,
        iterations=result.iterations,
        solve_time_s=result.solve_time_s,
        duration=float(spec.duration),
    )
    return result, record


def _finish(best: PlanResult, attempts: List[Attempt], method: Optional[str] = None, timed_out=False) -> PlanResult:
    changes = dict(
        attempts=tuple(attempts),
        iterations=int(sum(a.iterations for a in attempts)),
        solve_time_s=float(sum(a.solve_time_s for a in attempts)),
    )
    if method is not None:
        changes["method"] = method
    if timed_out and not best.success and best.status != PlanStatus.TIMEOUT:
        changes["status"] = PlanStatus.TIMEOUT
        changes["message"] = f"planning deadline reached before a fallback could run; best so far: {best.message}"
    return replace(best, **changes)


def _expired(deadline: Optional[float]) -> bool:
    return deadline is not None and time.perf_counter() >= deadline


def plan_at(planner, problem, duration: float, sample_dt: float, deadline, attempts: List[Attempt]) -> PlanResult:
    """Plan at one duration with the fallbacks of METHOD.md section 12 (appends to ``attempts``)."""
    req = problem.request
    cfg = planner.config
    spec = replace(problem.spec, duration=float(duration))
    q0, qd0 = req.start_q, req.start_qd
    initial = straight_line_values(q0, qd0, problem.q_ik, cfg.n_support, duration)
    label = "singularity-aware" if req.use_singularity else "GPMP2"
    primary, rec = _attempt(planner, problem, label, spec, initial, sample_dt, deadline)
    attempts.append(rec)
    if req.use_singularity and primary.status != PlanStatus.TIMEOUT:
        primary = _other_end_configurations(planner, problem, spec, primary, sample_dt, deadline, attempts)
    if primary.success or not req.use_singularity or primary.status == PlanStatus.TIMEOUT:
        return _finish(primary, attempts)
    if _expired(deadline):
        return _finish(primary, attempts, timed_out=True)
    plain_spec = replace(spec, use_singularity=False)
    plain_init = straight_line_values(q0, qd0, problem.q_ik_plain, cfg.n_support, duration)
    gpmp2, rec = _attempt(planner, problem, "GPMP2 (fallback)", plain_spec, plain_init, sample_dt, deadline)
    attempts.append(rec)
    if not gpmp2.success:
        return _finish(primary, attempts, timed_out=gpmp2.status == PlanStatus.TIMEOUT)
    if _expired(deadline):
        return _finish(gpmp2, attempts, method="gpmp2-fallback")
    warm = gpmp2.trajectory.states
    warm_res, rec = _attempt(
        planner, problem, "singularity-aware, warm start from GPMP2", spec, states_to_values(warm), sample_dt, deadline
    )
    attempts.append(rec)
    if warm_res.success and warm_res.mean_manipulability >= gpmp2.mean_manipulability:
        return _finish(warm_res, attempts)
    return _finish(gpmp2, attempts, method="gpmp2-fallback")


def _other_end_configurations(planner, problem, spec, primary: PlanResult, sample_dt, deadline, attempts) -> PlanResult:
    """Solve from the most manipulable other IK branches of a position goal (METHOD.md section 19).

    Searched only when ``primary`` failed, its time-mean manipulability is below
    ``PlannerConfig.initialization_search_below`` lambda_max, or the manipulability of its end
    configuration ``problem.q_ik`` (the ascended IK solution) is below
    ``PlannerConfig.initialization_search_end_below`` lambda_max (METHOD.md section 26). Candidates come from
    :func:`~manip_planner.trajectory.initialization.end_configuration_candidates`
    (reachable within ``END_REACH_FRACTION`` of the duration, distinct from the primary end
    configuration ``problem.q_ik``); one is solved when its manipulability is at least
    ``PlannerConfig.initialization_gain`` times that of ``problem.q_ik``, at most
    ``PlannerConfig.initializations - 1`` of them. Returns the ok plan with the highest
    time-mean manipulability (``primary`` when none beats it), every solve appended to ``attempts``.
    The time of the search is added to ``problem.init_time_s`` (and so to the result's).
    """
    cfg = planner.config
    req = problem.request
    if cfg.initializations < 2 or req.goal_rotation is not None or _expired(deadline):
        return primary
    lam_max = planner.lambda_max
    data = planner._data
    model = planner.manipulability
    if (
        primary.success
        and primary.mean_manipulability >= cfg.initialization_search_below * lam_max
        and model.value(data, problem.q_ik) >= cfg.initialization_search_end_below * lam_max
    ):
        return primary  # little left to gain: not worth the search and a second solve
    t0 = time.perf_counter()
    score = line_manipulability(model, data, req.start_q, problem.q_ik)
    candidates = end_configuration_candidates(
        model,
        data,
        req.goal_position,
        req.start_q,
        req.start_qd,
        problem.limits,
        END_REACH_FRACTION * spec.duration,
        seeds=cfg.initialization_seeds,
        ascent_iterations=SCREENING_ASCENT_ITERATIONS,
    )
    candidates = [
        c
        for c in candidates
        if c.line_manipulability >= cfg.initialization_gain * score
        and np.max(np.abs(c.q - problem.q_ik)) >= DISTINCT_END
    ]
    # the search is initialization work: counted in init_time_s of this and every later result
    problem.init_time_s += time.perf_counter() - t0
    best = replace(primary, init_time_s=problem.init_time_s)
    for k, cand in enumerate(candidates[: cfg.initializations - 1]):
        if _expired(deadline):
            break
        # the candidates were ranked after a short ascent; the one solved gets the full one
        q_end = manipulability_ascent(model, data, req.goal_position, cand.q)
        initial = straight_line_values(req.start_q, req.start_qd, q_end, cfg.n_support, spec.duration)
        name = (
            f"singularity-aware, end configuration {k + 2} (lambda {cand.manipulability:.3g}, "
            f"on the initial line {cand.line_manipulability:.3g} against {score:.3g})"
        )
        res, rec = _attempt(planner, problem, name, spec, initial, sample_dt, deadline)
        attempts.append(rec)
        if res.success and (not best.success or res.mean_manipulability > best.mean_manipulability):
            best = res
    return best


def _limit_ratio(result: PlanResult, limits) -> float:
    """Time scale factor that brings the trajectory's peak speed or acceleration onto its limit."""
    traj = result.trajectory
    ts = np.linspace(0.0, traj.duration, 20 * traj.n_support + 1)
    _, qd = traj.states_at(ts)
    r = float(np.max(np.abs(qd) / limits.max_velocity[None, :]))
    acc = np.concatenate([traj.accelerations_at(ts[:-1]), traj.accelerations_at(ts[-1:])])
    finite = np.isfinite(limits.max_acceleration)
    if np.any(finite):
        ra = np.abs(acc[:, finite]) / limits.max_acceleration[None, finite]
        r = max(r, float(np.sqrt(np.max(ra))))
    return r


def plan_shortest(planner, problem, sample_dt: float, deadline) -> PlanResult:
    """The plan at the shortest duration that meets every limit, within :data:`DURATION_RTOL` (METHOD.md section 13)."""
    attempts: List[Attempt] = []
    t_lb = max(problem.minimum_duration, 1e-2)
    t_cap = max(DURATION_SEARCH_FACTOR * t_lb, DURATION_SEARCH_MIN_S)
    cfg = planner.config
    lo, hi, best = t_lb, None, None
    T = min(max(1.25 * t_lb, 0.2), t_cap)
    while T <= t_cap * (1 + 1e-9):
        res = _single(planner, problem, T, sample_dt, deadline, attempts)
        if res.success:
            hi, best = T, res
            break
        if res.status == PlanStatus.TIMEOUT:
            return _finish(res, attempts)
        lo = T
        T = min(T * 1.6, t_cap) if T < t_cap else t_cap * 2
    if best is None:
        # no duration up to the cap works without fallbacks: the fixed-duration plan with them
        return plan_at(planner, problem, min(t_cap, max(cfg.duration, lo)), sample_dt, deadline, attempts)
    # time-scaling estimate of the boundary, then bisection
    est = best.duration * _limit_ratio(best, problem.limits)
    if lo < est < hi * (1 - DURATION_RTOL):
        res = _single(planner, problem, max(est, lo * (1 + DURATION_RTOL)), sample_dt, deadline, attempts)
        if res.success:
            hi, best = res.duration, res
        else:
            lo = res.duration
    while hi / lo > 1 + DURATION_RTOL and not _expired(deadline):
        T = float(np.sqrt(lo * hi))
        res = _single(planner, problem, T, sample_dt, deadline, attempts)
        if res.success:
            hi, best = T, res
        else:
            lo = T
    return _finish(best, attempts)


def _single(planner, problem, T, sample_dt, deadline, attempts: List[Attempt]) -> PlanResult:
    """One primary solve at duration T (no fallbacks), recorded as ``duration T s``."""
    req = problem.request
    cfg = planner.config
    spec = replace(problem.spec, duration=float(T))
    initial = straight_line_values(req.start_q, req.start_qd, problem.q_ik, cfg.n_support, float(T))
    label = ("singularity-aware" if req.use_singularity else "GPMP2") + f", duration {T:.4f} s"
    res, rec = _attempt(planner, problem, label, spec, initial, sample_dt, deadline)
    attempts.append(rec)
    return res


def plan_problem(planner, problem, sample_dt: float, deadline: Optional[float]) -> PlanResult:
    """Plan a prepared problem (fixed or shortest duration) with fallbacks and deadline."""
    if problem.request.auto_duration:
        return plan_shortest(planner, problem, sample_dt, deadline)
    return plan_at(planner, problem, problem.spec.duration, sample_dt, deadline, [])
