r"""Following a continuously moving target: the simulation of ``manip-plan moving`` (METHOD.md section 20).

A target point moves along a random closed path (a circle or a figure-eight through the
tool's start position, in a random plane) at a constant random speed in
[0.1, 0.3] m/s. Its position is sent to the arm as a new goal 20 times per second
(``--rate``), and between two goal updates the arm executes 1/rate s of its current
motion, simulated in-process and exactly (no controller error). Three ways of following
it are compared on the same paths:

``isam2``
    One :class:`~manip_planner.solvers.replanner.Replanner` (horizon ``--horizon`` s):
    at each goal update the arm's state is propagated along the executing trajectory to
    the next support t_k (exact in simulation, as the node's controller would continue
    until the new trajectory takes over), that support is pinned to it
    (:meth:`~manip_planner.solvers.replanner.Replanner.fix_state`), the goal moved
    and the graph updated; the arm executes the result from t_k. When fewer than
    ``--restart`` s of the horizon remain after t_k, or an update fails (not ok or a
    sample from t_k breaks the one limit check), a new replanner is made from the
    arm's current state (a batch plan; counted as a restart and timed like an update).
``batch``
    The same change solved from scratch: a batch plan (:meth:`Planner.plan`) from the
    same propagated state at t_k to the current goal, over the rest of the horizon, at
    every goal update, executed from t_k; restarts at the same points as ``isam2``.
``neo``
    The NEO-style reactive controller of :mod:`manip_planner.cli.reactive` at its own
    control period (10 ms), its goal replaced at every goal update; one QP per step
    (its bounds by :func:`~manip_planner.cli.reactive.step_bounds`).

Figures per method, over all goal updates or control steps and all paths: latency
p50/p95/max (planning time of each update on this machine; the simulated arm does not
wait for it), time-mean manipulability lambda/lambda_max of the executed motion, the
tracking error (distance of the tool to the target, sampled every 10 ms; mean, p95,
max) and limit violations (the executed motion, sampled every 10 ms, through
:func:`~manip_planner.trajectory.limit_check.check_limits`). Timing figures are
measured side by side in one process, interleaved path by path.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np
import qpsolvers

from manip_planner.cli.random_bench import BENCH_ROBOTS, MIN_HEIGHT, START_MARGIN, load_bench_robot
from manip_planner.cli.reactive import DEFAULT_NEO_SETTINGS, NeoSettings, effective_limits, step_bounds
from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.ik import solve_position_ik
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.solvers.replanner import Replanner
from manip_planner.trajectory.limit_check import check_limits

__all__ = ["TargetPath", "MethodRun", "make_paths", "follow_planned", "follow_neo", "run_experiment"]

#: Methods compared, in table order.
METHODS = ("isam2", "batch", "neo")
#: Period of the samples the tracking error, manipulability and limit check are taken on, s.
SAMPLE_DT = 0.01
#: Target speed range, m/s.
SPEED_RANGE = (0.1, 0.3)
#: Path size range (circle radius, figure-eight half-width), m.
SIZE_RANGE = (0.06, 0.15)
#: Smallest lambda/lambda_max of a start (a generic start, not a nearly singular one).
MIN_START_LAMBDA = 0.15


@dataclass(frozen=True)
class TargetPath:
    """A target moving at constant speed along a closed curve through ``p0``.

    Attributes
    ----------
    robot : str
    kind : str
        "circle" or "figure-eight".
    q0 : np.ndarray
        Shape (n,): start configuration (rad); its tool position is ``p0``.
    p0 : np.ndarray
        Shape (3,): the path's start point, m (base frame).
    u, v : np.ndarray
        Shape (3,): orthonormal axes of the path's plane.
    size : float
        Radius (circle) or half-width (figure-eight), m.
    speed : float
        Target speed, m/s.
    """

    robot: str
    kind: str
    q0: np.ndarray
    p0: np.ndarray
    u: np.ndarray
    v: np.ndarray
    size: float
    speed: float

    def position(self, t: float) -> np.ndarray:
        """Target position at time ``t`` (s), m."""
        r = self.size
        if self.kind == "circle":
            a = self.speed * t / r  # arc length / radius
            return self.p0 + r * (math.cos(a) - 1.0) * self.u + r * math.sin(a) * self.v
        # figure-eight (Gerono lemniscate) x = r sin(a), y = r sin(a) cos(a); the speed is kept
        # constant by advancing a by ds / |dp/da| (its arc length per radian lies in [r, sqrt(2) r])
        a = self._angle(t)
        return self.p0 + r * math.sin(a) * self.u + r * math.sin(a) * math.cos(a) * self.v

    def _angle(self, t: float) -> float:
        r, steps = self.size, max(1, int(math.ceil(t / 0.002)))
        a, h = 0.0, t / steps
        for _ in range(steps):
            da = math.sqrt(math.cos(a) ** 2 + math.cos(2.0 * a) ** 2)
            a += self.speed * h / (r * max(da, 1e-6))
        return a


def make_paths(robot_names: Sequence[str], count: int, seed: int, duration: float) -> List[TargetPath]:
    """``count`` random paths per robot, each reachable by position IK every 0.1 s for ``duration`` s."""
    rng = np.random.default_rng(seed)
    out: List[TargetPath] = []
    for name in robot_names:
        robot = load_bench_robot(name)
        planner = Planner(robot)
        data = robot.create_data()
        lo = np.maximum(robot.limits.lower + START_MARGIN, -np.pi)
        hi = np.minimum(robot.limits.upper - START_MARGIN, np.pi)
        made = 0
        for _attempt in range(2000):
            if made == count:
                break
            q0 = rng.uniform(lo, hi)
            p0 = robot.tool_position(data, q0)
            if p0[2] < MIN_HEIGHT + SIZE_RANGE[1]:
                continue
            if planner.manipulability.value(data, q0) < MIN_START_LAMBDA * planner.lambda_max:
                continue
            if planner.self_checker is not None and planner.self_checker.min_clearance(data, q0)[0] <= 0.02:
                continue
            u = rng.normal(size=3)
            u /= np.linalg.norm(u)
            v = np.cross(u, rng.normal(size=3))
            v /= np.linalg.norm(v)
            path = TargetPath(
                robot=name,
                kind=("circle", "figure-eight")[made % 2],
                q0=q0,
                p0=p0,
                u=u,
                v=v,
                size=float(rng.uniform(*SIZE_RANGE)),
                speed=float(rng.uniform(*SPEED_RANGE)),
            )
            if _reachable(robot, data, path, duration, lo, hi):
                out.append(path)
                made += 1
        else:  # pragma: no cover - the acceptance rate is far above 1/2000
            raise RuntimeError(f"no reachable target path found for {name}")
    return out


def _reachable(robot, data, path: TargetPath, duration: float, lo, hi) -> bool:
    q = path.q0
    for t in np.arange(0.1, duration + 0.1, 0.1):
        p = path.position(float(t))
        if p[2] < MIN_HEIGHT:
            return False
        ik = solve_position_ik(robot, data, p, q, restarts=0)
        if not ik.converged or np.any(ik.q < lo) or np.any(ik.q > hi) or np.max(np.abs(ik.q - q)) > 0.6:
            return False
        q = ik.q
    return True


@dataclass
class MethodRun:
    """One method following one path.

    Attributes
    ----------
    method : str
    latencies : list of float
        Planning time of each goal update (``neo``: of each control step), s.
    incremental : list of bool
        ``isam2``: whether each goal update was served by an iSAM2 update (False: a restart).
    restarts : int
        ``isam2``: updates made by a new batch replanner (horizon used up or update refused).
    failures : int
        Updates without a usable result (the arm kept its motion).
    times, positions, velocities : np.ndarray
        The executed motion sampled every :data:`SAMPLE_DT` s (s, rad, rad/s).
    tracking_error : np.ndarray
        Distance of the tool to the target at ``times``, m.
    lambda_ratio : np.ndarray
        lambda / lambda_max at ``times``.
    violation : str
        The limit check's message on the executed motion, "" when it passes.
    """

    method: str
    latencies: List[float] = field(default_factory=list)
    incremental: List[bool] = field(default_factory=list)
    restarts: int = 0
    failures: int = 0
    times: np.ndarray = None
    positions: np.ndarray = None
    velocities: np.ndarray = None
    tracking_error: np.ndarray = None
    lambda_ratio: np.ndarray = None
    violation: str = ""

    @property
    def mean_lambda_ratio(self) -> float:
        """Time mean of lambda / lambda_max (trapezoidal)."""
        return float(np.trapezoid(self.lambda_ratio, self.times) / max(self.times[-1] - self.times[0], 1e-12))


class _Executed:
    """The arm's motion as a sequence of trajectories, each taking over at a wall time."""

    def __init__(self):
        self.pieces: List[Tuple[float, float, object]] = []  # (wall from, wall offset, trajectory)

    def switch(self, wall_from: float, offset: float, trajectory) -> None:
        self.pieces = [p for p in self.pieces if p[0] < wall_from - 1e-12]
        self.pieces.append((wall_from, offset, trajectory))

    def state(self, wall: float) -> Tuple[np.ndarray, np.ndarray]:
        for wall_from, offset, traj in reversed(self.pieces):
            if wall >= wall_from - 1e-12:
                t = min(max(wall - offset, float(traj.times[0])), float(traj.times[-1]))
                q, qd = traj.state_at(t)
                if wall - offset > float(traj.times[-1]):
                    qd = np.zeros_like(qd)  # at rest after its end
                return np.asarray(q, dtype=float), np.asarray(qd, dtype=float)
        raise ValueError("no motion before the first trajectory")


def _finish(run: MethodRun, planner: Planner, path: TargetPath, times, positions, velocities, check=None) -> MethodRun:
    """Fill in the figures of ``run`` from the executed motion on the uniform grid ``times``.

    ``check`` = (times, positions, velocities) are the samples the limit check sees
    (default the grid's).
    """
    robot = planner.robot
    data = robot.create_data()
    run.times, run.positions, run.velocities = times, positions, velocities
    run.tracking_error = np.array(
        [np.linalg.norm(robot.tool_position(data, q) - path.position(float(t))) for t, q in zip(times, positions)]
    )
    run.lambda_ratio = planner.manipulability.values(data, positions) / planner.lambda_max
    ct, cp, cv = check if check is not None else (times, positions, velocities)
    violation = check_limits(robot.limits, robot.joint_names, ct, cp, cv)
    run.violation = str(violation) if violation is not None else ""
    return run


def _finish_executed(run: MethodRun, planner: Planner, path: TargetPath, executed: _Executed, duration: float):
    """:func:`_finish` for planned motion: the limit check sees each plan on its own sample grid.

    A plan is published from the time it takes over, sampled every SAMPLE_DT s from there
    and at its support times (as the node publishes it); the executed motion is these
    samples, plan after plan.
    """
    grid = np.arange(0.0, duration + 0.5 * SAMPLE_DT, SAMPLE_DT)
    states = [executed.state(float(t)) for t in grid]
    ends = [p[0] for p in executed.pieces[1:]] + [duration]
    check_t = []
    for (start, offset, traj), end in zip(executed.pieces, ends):
        t = start + SAMPLE_DT * np.arange(int(math.floor((end - start) / SAMPLE_DT)) + 1)
        knots = offset + np.asarray(traj.times, dtype=float)  # published with the samples (Planner.sample)
        t = np.unique(np.concatenate([t, knots[(knots > start) & (knots < end)]]))
        check_t.append(t[t < end - 1e-6] if end < duration else t[t <= duration])
    check_t = np.unique(np.concatenate(check_t + [np.array([duration])]))
    check = [executed.state(float(t)) for t in check_t]
    return _finish(
        run,
        planner,
        path,
        grid,
        np.array([q for q, _ in states]),
        np.array([v for _, v in states]),
        (check_t, np.array([q for q, _ in check]), np.array([v for _, v in check])),
    )


def _request(q, qd, goal, horizon: float) -> PlanRequest:
    return PlanRequest(start_q=q, start_qd=qd, goal_position=goal, duration=horizon)


def _usable(planner: Planner, result, t_start: float) -> bool:
    if not result.success:
        return False
    s = planner.sample(result.trajectory, SAMPLE_DT, t_start=t_start)
    return check_limits(planner.robot.limits, s.joint_names, s.times, s.positions, s.velocities) is None


def follow_planned(
    planner: Planner,
    path: TargetPath,
    duration: float,
    rate: float,
    horizon: float,
    restart: float,
    method: str = "isam2",
    max_polish_iterations: Optional[int] = None,
) -> MethodRun:
    """The ``isam2`` or ``batch`` method of the module notes over ``duration`` s.

    Both follow the same timeline: the arm's state propagated to the next support t_k of
    the executing plan is the start of the change, the rest of the horizon its duration,
    and both restart from the arm's current state with a full horizon at the same points
    (fewer than ``restart`` s left after t_k, or no usable result).
    """
    if method not in ("isam2", "batch"):
        raise InvalidInputError("method", method, "must be 'isam2' or 'batch'")
    run = MethodRun(method)
    period = 1.0 / rate
    n_dof = planner.robot.n_dof
    times = np.linspace(0.0, horizon, planner.config.n_support + 1)

    def restart_from(wall: float, q, qd):
        request = _request(q, qd, path.position(wall), horizon)
        if method == "isam2":
            rp = Replanner(planner, request, sample_dt=SAMPLE_DT, max_polish_iterations=max_polish_iterations)
            return rp, rp.result
        return None, planner.plan(request, sample_dt=SAMPLE_DT)

    executed = _Executed()
    rp, result = restart_from(0.0, path.q0, np.zeros(n_dof))
    offset = 0.0  # wall time of the current timeline's t = 0
    executed.switch(0.0, offset, result.trajectory)
    for i in range(1, int(round(duration * rate)) + 1):
        wall = i * period
        goal = path.position(wall)
        k = int(np.searchsorted(times, wall - offset - 1e-9, side="left"))
        ok = False
        t0 = time.perf_counter()
        if k < len(times) - 1 and float(times[-1] - times[k]) >= restart:
            t_k = float(times[k])
            q_k, qd_k = executed.state(offset + t_k)
            if method == "isam2":
                rp.fix_state(k, q_k, qd_k)
                rp.move_goal(goal)
                result = rp.update()
                ok = _usable(planner, result, t_k)
                if ok:
                    executed.switch(offset + t_k, offset, result.trajectory)
            else:
                result = planner.plan(_request(q_k, qd_k, goal, float(times[-1] - t_k)), sample_dt=SAMPLE_DT)
                ok = _usable(planner, result, 0.0)
                if ok:
                    executed.switch(offset + t_k, offset + t_k, result.trajectory)
                    offset, times = offset + t_k, times[k:] - t_k
                    times = np.linspace(0.0, float(times[-1]), planner.config.n_support + 1)
        if not ok:
            q, qd = executed.state(wall)
            rp, result = restart_from(wall, q, qd)
            run.restarts += 1
            if result.success:
                offset = wall
                times = np.linspace(0.0, horizon, planner.config.n_support + 1)
                executed.switch(wall, offset, result.trajectory)
            else:
                run.failures += 1
        run.latencies.append(time.perf_counter() - t0)
        run.incremental.append(ok)
    return _finish_executed(run, planner, path, executed, duration)


def follow_neo(
    planner: Planner, path: TargetPath, duration: float, rate: float, settings: NeoSettings = DEFAULT_NEO_SETTINGS
) -> MethodRun:
    """The ``neo`` method of the module notes over ``duration`` s (no obstacles on these paths).

    Each control step solves the QP of :mod:`manip_planner.cli.reactive` (same cost, task
    row, slack and bounds) for the goal of the last goal update; between control instants
    the velocity ramps linearly (constant acceleration, trapezoidal positions).
    """
    run = MethodRun("neo")
    robot, manip = planner.robot, planner.manipulability
    data = robot.create_data()
    n, dt = robot.n_dof, settings.dt
    v_max, a_max = effective_limits(robot.limits)
    lower, upper = np.asarray(robot.limits.lower, float), np.asarray(robot.limits.upper, float)
    m = n + 3
    P = np.zeros((m, m))
    P[np.arange(n), np.arange(n)] = settings.joint_velocity_weight
    A = np.zeros((3, m))
    A[:, n:] = np.eye(3)
    c = np.zeros(m)
    slack = np.full(3, settings.slack_bound)
    q, qd = path.q0.copy(), np.zeros(n)
    steps = int(round(duration / dt))
    per_update = max(1, int(round(1.0 / (rate * dt))))
    Q, QD = [q.copy()], [qd.copy()]
    goal = path.position(0.0)
    for k in range(steps):
        if k % per_update == 0:
            goal = path.position(k * dt)
        t0 = time.perf_counter()
        log_lam, dlog = manip.log_lambda_and_gradient(data, q)
        e = goal - robot.tool_position(data, q)
        err = float(np.linalg.norm(e))
        nu = settings.position_gain * e
        speed = float(np.linalg.norm(nu))
        if speed > settings.max_task_speed:
            nu *= settings.max_task_speed / speed
        P[n:, n:] = np.eye(3) / max(err, settings.min_slack_error)
        A[:, :n] = robot.tool_jacobian(data, q)[:3]
        c[:n] = -settings.manipulability_gain * (math.exp(log_lam) / planner.lambda_max) * dlog
        lb, ub = step_bounds(q, qd, lower, upper, v_max, a_max, dt, settings)
        widen = np.where(ub - lb < 1e-9, 1e-9, 0.0)
        x = qpsolvers.solve_qp(
            P,
            c,
            A=A,
            b=nu,
            lb=np.concatenate([lb - widen, -slack]),
            ub=np.concatenate([ub + widen, slack]),
            solver="quadprog",
        )
        if x is None or not np.all(np.isfinite(x)):
            run.failures += 1
            qd_next = np.clip(np.zeros(n), lb, ub)
        else:
            qd_next = np.clip(x[:n], lb, ub)
        run.latencies.append(time.perf_counter() - t0)
        q = q + 0.5 * dt * (qd + qd_next)
        qd = qd_next
        Q.append(q.copy())
        QD.append(qd.copy())
    times = np.arange(len(Q)) * dt
    # resample on the common grid (the control period may differ from SAMPLE_DT)
    grid = np.arange(0.0, duration + 0.5 * SAMPLE_DT, SAMPLE_DT)
    Q, QD = np.array(Q), np.array(QD)
    Qg = np.array([np.interp(grid, times, Q[:, j]) for j in range(n)]).T
    QDg = np.array([np.interp(grid, times, QD[:, j]) for j in range(n)]).T
    return _finish(run, planner, path, grid, Qg, QDg)


def run_experiment(
    robot_names: Sequence[str],
    paths_per_robot: int,
    seed: int,
    duration: float,
    rate: float = 20.0,
    horizon: float = 0.6,
    restart: float = 0.25,
    max_polish_iterations: Optional[int] = None,
    methods: Sequence[str] = METHODS,
    progress: Optional[Callable[[str], None]] = None,
) -> Dict[Tuple[str, str], List[MethodRun]]:
    """Every method on every path, interleaved path by path; keys ``(robot, method)``."""
    for name in robot_names:
        if name not in BENCH_ROBOTS:
            raise InvalidInputError("robots", name, f"must be among {BENCH_ROBOTS}")
    for value, name in ((duration, "duration"), (rate, "rate"), (horizon, "horizon"), (restart, "restart")):
        if not (math.isfinite(value) and value > 0):
            raise InvalidInputError(name, value, "must be a positive number")
    if restart >= horizon:
        raise InvalidInputError("restart", restart, f"must be below the horizon {horizon} s")
    unknown = [m for m in methods if m not in METHODS]
    if unknown:
        raise InvalidInputError("methods", unknown, f"must be among {METHODS}")
    paths = make_paths(robot_names, paths_per_robot, seed, duration)
    planners = {name: Planner(load_bench_robot(name)) for name in robot_names}
    results: Dict[Tuple[str, str], List[MethodRun]] = {}
    for i, path in enumerate(paths):
        planner = planners[path.robot]
        for method in methods:
            if method in ("isam2", "batch"):
                run = follow_planned(planner, path, duration, rate, horizon, restart, method, max_polish_iterations)
            else:
                run = follow_neo(planner, path, duration, rate)
            results.setdefault((path.robot, method), []).append(run)
            if progress is not None:
                lat = 1e3 * np.asarray(run.latencies)
                progress(
                    f"path {i + 1}/{len(paths)} {path.robot} {path.kind} {path.speed:.2f} m/s {method}: "
                    f"p50 {np.median(lat):.1f} ms, tracking mean {1e3 * run.tracking_error.mean():.1f} mm"
                    + (f", {run.violation}" if run.violation else "")
                )
    return results
