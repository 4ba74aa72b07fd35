"""``manip-plan random``: a random benchmark of plain GPMP2, the singularity-aware planner and NEO.

Problems are drawn with a fixed seed for each robot (UR10 and Panda by default), half
of them from a nearly singular start, half from a generic one, a third of them with a
sphere obstacle near the straight path; they are never tuned on. Each problem is
planned with plain GPMP2 and with singularity factors (same settings, same duration,
:func:`problem_duration`); a problem a planner refuses (e.g. a start whose link meshes
touch: the planners get the collision meshes to decide starts their capsules see in
self-collision, METHOD.md section 26) counts as a failure with the refusal's code. Each
problem also gets :func:`reachable_lambda_bound`, what the limits let any trajectory from
its start reach. Every trajectory is checked on its 100 Hz samples (plus the support
times the planner adds) by

* the one limit check of the core (position, speed and acceleration limits, also on
  the cubic Hermite curve between samples), and
* an independent self-collision check on the URDF's collision meshes
  (:mod:`manip_planner.cli.mesh_check`: pinocchio GeometryModel + coal) with
  example-robot-data's own SRDF pairs (:func:`independent_mesh_checker`), not the
  planner's capsules nor its SRDF.

The NEO-style controller (:mod:`.reactive`, same limits; NEO's collision dampers on
the planner's capsules, for the obstacle and the arm's own link pairs) runs on every
problem as well, and the singularity-aware planner plans again with the controller's
arrival time as duration, to compare the two at equal time.

Problem generation (robot-agnostic)
-----------------------------------
* generic start: uniform within the position limits, shrunk by ``START_MARGIN``;
* nearly singular start: a generic start moved down the gradient of ln(lambda) in
  steps of 0.05 rad until lambda < ``NEAR_SINGULAR_FRACTION`` * lambda_max (wherever
  the nearest singularity lies: wrist, elbow or shoulder);
* goal: the tool position of another generic configuration, ``GOAL_DISTANCE`` times
  the robot's reach away from the start's tool position, above ``MIN_HEIGHT``, and
  reachable by the damped least-squares IK from the start;
* start and goal configurations at least ``SELF_CLEARANCE`` from self-contact by the
  mesh check; obstacle problems keep ``OBSTACLE_CLEARANCE`` between the sphere and the
  arm's collision meshes (:class:`MeshSphereClearance`) at the start, the goal
  configuration and the IK solution. Nothing in the generation depends on the
  planner's own collision model.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Dict, List, Mapping, Optional, Sequence, Tuple

import numpy as np

from manip_planner.cli.main import EXIT_FAILURE, EXIT_OK
from manip_planner.cli.metrics import SampleCheck, check_samples, first_self_collision, hermite_accelerations
from manip_planner.cli.reactive import DEFAULT_NEO_SETTINGS, NeoSettings, ReactiveResult, run_neo
from manip_planner.collision.obstacles import Sphere
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, ManipPlannerError, StartInSelfCollisionError
from manip_planner.io.collision_meshes import load_collision_meshes
from manip_planner.kinematics.ik import reach_radius, solve_position_ik
from manip_planner.kinematics.manipulability import ManipulabilityModel
from manip_planner.kinematics.robot_data import example_robot_data_path
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.results import PlanResult
from manip_planner.trajectory.duration import minimum_duration

__all__ = [
    "BenchProblem",
    "SampleCheck",
    "PlanRecord",
    "ProblemOutcome",
    "make_problems",
    "descend_to_singularity",
    "check_samples",
    "hermite_accelerations",
    "run_problem",
    "problem_duration",
    "summary_markdown",
    "run_random",
    "load_bench_robot",
    "independent_mesh_checker",
    "MeshSphereClearance",
    "reachable_lambda_bound",
]

#: Generic starts and goal configurations keep this distance from the position limits, rad.
START_MARGIN = 0.1
#: A nearly singular start has lambda below this fraction of lambda_max.
NEAR_SINGULAR_FRACTION = 0.01
#: Goal distance from the start's tool position, as fractions of the robot's reach.
GOAL_DISTANCE = (0.3, 0.9)
#: Start and goal tool positions lie at least this high above the base, m.
MIN_HEIGHT = 0.1
#: Sphere radius range of obstacle problems, m, and mesh clearance kept at start and goal, m.
OBSTACLE_RADIUS = (0.06, 0.12)
OBSTACLE_CLEARANCE = 0.08
#: Mesh distance between the arm's own links at the start and goal configurations, m.
SELF_CLEARANCE = 0.02
#: Fraction of the problems with an obstacle.
OBSTACLE_SHARE = 1.0 / 3.0


@dataclass(frozen=True)
class BenchProblem:
    """One random problem.

    Attributes
    ----------
    index : int
    robot : str
        Name of the robot ("ur10", "panda").
    start_kind : str
        "near-singular" or "generic".
    start : np.ndarray
        Shape (n,), rad.
    goal : np.ndarray
        Shape (3,), base frame, m.
    obstacles : tuple
        Sphere obstacles in the base frame (empty for most problems).
    start_lambda_ratio : float
        lambda(start) / lambda_max.
    """

    index: int
    robot: str
    start_kind: str
    start: np.ndarray
    goal: np.ndarray
    obstacles: Tuple = ()
    start_lambda_ratio: float = math.nan


@dataclass(frozen=True)
class PlanRecord:
    """A plan of the benchmark and its checks (``check`` None when the plan raised)."""

    status: str
    message: str
    ok: bool
    mean_lambda: float
    plan_time_s: float
    duration_s: float
    check: Optional[SampleCheck]
    result: Optional[PlanResult] = field(default=None, repr=False)
    #: First mesh contact with the SRDF this package ships (:func:`_shipped_srdf_check`), None when free.
    all_pairs_collision: Optional[str] = None


@dataclass(frozen=True)
class ProblemOutcome:
    """Everything measured on one problem."""

    problem: BenchProblem
    lambda_max: float
    gpmp2: PlanRecord
    aware: PlanRecord
    neo: Optional[ReactiveResult] = None
    neo_check: Optional[SampleCheck] = None
    neo_plan: Optional[PlanRecord] = None
    #: The planner's capsules overlap at the start (planned when the meshes are apart, METHOD.md section 26).
    start_capsule_contact: bool = False
    #: :func:`reachable_lambda_bound` of the problem (fraction of lambda_max), NaN when not computed.
    lambda_bound: float = math.nan


# ---------------------------------------------------------------------------- robots
#: Robots the benchmark knows.
BENCH_ROBOTS = ("ur10", "panda")
#: SRDF of the independent mesh check per robot, inside example-robot-data's ``robots`` folder.
CHECK_SRDF = {
    "ur10": ("ur_description", "srdf", "ur5.srdf"),
    "panda": ("panda_description", "srdf", "panda.srdf"),
}


def load_bench_robot(name: str) -> RobotModel:
    """The named robot ("ur10" or "panda") with its shipped joint limits (speeds, accelerations)."""
    from manip_planner.io.joint_limits_file import load_joint_limits

    if name not in BENCH_ROBOTS:
        raise InvalidInputError("robot", name, f"must be one of {BENCH_ROBOTS}")
    robot = RobotModel.ur10() if name == "ur10" else RobotModel.panda()
    return load_joint_limits("", robot)


# ---------------------------------------------------------------------------- problems
def descend_to_singularity(manip: ManipulabilityModel, data, q: np.ndarray, lo, hi, target: float):
    """Move ``q`` down the gradient of ln(lambda) in 0.05 rad steps until lambda < target (None if stuck);
    the near-singular starts of this benchmark and of ``scripts/arm_sweep.py``."""
    q = q.copy()
    for _ in range(400):
        log_lam, g = manip.log_lambda_and_gradient(data, q)
        if math.exp(log_lam) < target:
            return q
        norm = float(np.linalg.norm(g))
        if norm < 1e-12:
            return None
        q = np.clip(q - 0.05 * g / norm, lo, hi)
    return None


def make_problems(
    robots: Mapping[str, RobotModel],
    count: int,
    seed: int,
    mesh_checkers: Optional[Mapping[str, object]] = None,
    lambda_max: Optional[Mapping[str, float]] = None,
) -> List[BenchProblem]:
    """Draw ``count`` problems, alternating between the robots (see the module notes).

    Parameters
    ----------
    robots : mapping name -> RobotModel
    count : int
    seed : int
        Seed of the one random generator (the problems are a function of it).
    mesh_checkers : mapping name -> mesh checker, optional
        Starts and goal configurations in self-collision are redrawn.
    lambda_max : mapping name -> float, optional
    """
    rng = np.random.default_rng(seed)
    names = list(robots)
    ctx = {}
    for name in names:
        robot = robots[name]
        lam = None if lambda_max is None else lambda_max.get(name)
        manip = ManipulabilityModel(robot, lambda_max=lam)
        lo = np.maximum(robot.limits.lower + START_MARGIN, -np.pi)
        hi = np.minimum(robot.limits.upper - START_MARGIN, np.pi)
        ctx[name] = (robot, manip, robot.create_data(), lo, hi, reach_radius(robot), MeshSphereClearance(robot))
    problems: List[BenchProblem] = []
    while len(problems) < count:
        k = len(problems)
        name = names[k % len(names)]
        robot, manip, data, lo, hi, reach, sphere_clearance = ctx[name]
        kind = "near-singular" if (k // len(names)) % 2 == 0 else "generic"
        with_obstacle = (k // (2 * len(names))) % 3 == 2 if OBSTACLE_SHARE else False
        mesh = None if mesh_checkers is None else mesh_checkers.get(name)
        for _attempt in range(1000):
            q0 = rng.uniform(lo, hi)
            if kind == "near-singular":
                q0 = descend_to_singularity(manip, data, q0, lo, hi, NEAR_SINGULAR_FRACTION * manip.lambda_max)
                if q0 is None:
                    continue
            p0 = robot.tool_position(data, q0)
            qg = rng.uniform(lo, hi)
            goal = robot.tool_position(data, qg)
            dist = float(np.linalg.norm(goal - p0))
            if p0[2] < MIN_HEIGHT or goal[2] < MIN_HEIGHT:
                continue
            if not (GOAL_DISTANCE[0] * reach <= dist <= GOAL_DISTANCE[1] * reach):
                continue
            if mesh is not None and not all(_self_clear(mesh, q) for q in (q0, qg)):
                continue
            ik = solve_position_ik(robot, data, goal, q0)
            if not ik.converged:
                continue
            obstacles: Tuple = ()
            if with_obstacle:
                obstacles = _place_sphere(rng, sphere_clearance, (q0, qg, ik.q), p0, goal)
                if not obstacles:
                    continue
            problems.append(
                BenchProblem(
                    index=k,
                    robot=name,
                    start_kind=kind,
                    start=q0,
                    goal=goal,
                    obstacles=obstacles,
                    start_lambda_ratio=float(manip.value(data, q0) / manip.lambda_max),
                )
            )
            break
        else:  # pragma: no cover - the acceptance rates are far above 1/1000
            raise RuntimeError(f"no {kind} problem found for {name} in 1000 draws")
    return problems


def _self_clear(mesh, q) -> bool:
    """At least ``SELF_CLEARANCE`` between the checked mesh pairs at ``q``."""
    return not mesh.in_collision(q) and mesh.min_distance(q)[0] >= SELF_CLEARANCE


class MeshSphereClearance:
    """Distance between a sphere and the arm's URDF collision meshes (coal), independent of the planner.

    Used to place the benchmark's obstacles, so that the problems do not depend on the
    planner's collision capsules.
    """

    def __init__(self, robot: RobotModel):
        import coal
        import pinocchio as pin

        from manip_planner.cli.mesh_check import default_package_dirs

        self._coal, self._pin = coal, pin
        self.robot = robot
        self._geom = pin.buildGeomFromUrdf(
            robot.pin_model, robot.urdf_path, pin.GeometryType.COLLISION, package_dirs=default_package_dirs()
        )
        self._gdata = pin.GeometryData(self._geom)
        self._data = robot.pin_model.createData()

    def clearance(self, q: np.ndarray, center_b: np.ndarray, radius: float) -> float:
        """Smallest distance, m, from the sphere (centre in the base frame) to any link mesh at ``q``."""
        coal, pin = self._coal, self._pin
        pin.updateGeometryPlacements(self.robot.pin_model, self._data, self._geom, self._gdata, np.asarray(q, float))
        c_world = self.robot.oMbase.act(np.asarray(center_b, dtype=float))
        sphere, T = coal.Sphere(float(radius)), coal.Transform3s(np.eye(3), c_world)
        req, res = coal.DistanceRequest(), coal.DistanceResult()
        best = math.inf
        for i, obj in enumerate(self._geom.geometryObjects):
            M = self._gdata.oMg[i]
            res.clear()
            best = min(
                best, coal.distance(obj.geometry, coal.Transform3s(M.rotation, M.translation), sphere, T, req, res)
            )
        return float(best)


def _place_sphere(rng, clearance: MeshSphereClearance, configurations, p0, goal) -> Tuple:
    """A sphere near the middle of the straight tool path, clear of the arm's meshes at the given configurations."""
    for _ in range(50):
        radius = float(rng.uniform(*OBSTACLE_RADIUS))
        d = goal - p0
        u = d / max(np.linalg.norm(d), 1e-9)
        side = np.cross(u, rng.normal(size=3))
        side /= max(np.linalg.norm(side), 1e-9)
        center = p0 + rng.uniform(0.35, 0.65) * d + side * rng.uniform(0.0, 0.15)
        if center[2] < radius:
            continue
        if all(clearance.clearance(q, center, radius) > OBSTACLE_CLEARANCE for q in configurations):
            return (Sphere(center=tuple(center), radius=radius, name="sphere"),)
    return ()


# ---------------------------------------------------------------------------- what any plan could reach
#: Times, starts per time and ascent steps of :func:`reachable_lambda_bound`.
BOUND_TIMES = 21
BOUND_STARTS = 8
BOUND_STEPS = 40


def _reach_from_rest(t: float, v: np.ndarray, a: np.ndarray) -> np.ndarray:
    """Largest joint travel from rest within ``t`` s at speed ``v`` and acceleration ``a`` (rad)."""
    if not np.all(np.isfinite(a)):
        a = np.where(np.isfinite(a), a, 1e12)
    return np.where(t <= v / a, 0.5 * a * t * t, v * t - 0.5 * v * v / a)


def reachable_lambda_bound(manip: ManipulabilityModel, data, q0, limits, duration: float, seed: int = 0) -> float:
    """Estimated upper bound of the time-mean lambda / lambda_max of any plan from ``q0`` at rest.

    At time t every joint of any trajectory within the limits lies in the box it can reach
    from rest (bang-coast-bang at its speed and acceleration limits, cut to its position
    limits), so lambda(q(t)) <= max of lambda over that box; the bound is the time mean of
    min(1, that maximum / lambda_max) over :data:`BOUND_TIMES` times on [0, T] (trapezoid).
    The goal is ignored (a plan must also end on it, so the bound is loose where every IK
    solution is poorly manipulable). The maximum is estimated by projected steps on
    ln(lambda) from :data:`BOUND_STARTS` starts per time (the start and seeded random points
    of the box; :data:`BOUND_STEPS` steps, step size x1.5 after a gain, x0.5 after a loss):
    a local search, so an estimate of the bound rather than a proof (METHOD.md section 26).
    """
    rng = np.random.default_rng(seed)
    q0 = np.asarray(q0, dtype=float)
    n = q0.size
    times = np.linspace(0.0, float(duration), BOUND_TIMES)
    lo, hi = np.empty((BOUND_TIMES, n)), np.empty((BOUND_TIMES, n))
    v, a = np.asarray(limits.max_velocity, float), np.asarray(limits.max_acceleration, float)
    for k, t in enumerate(times):
        r = _reach_from_rest(t, v, a)
        lo[k], hi[k] = np.maximum(limits.lower, q0 - r), np.minimum(limits.upper, q0 + r)
    lo_s, hi_s = np.repeat(lo, BOUND_STARTS, axis=0), np.repeat(hi, BOUND_STARTS, axis=0)
    Q = lo_s + rng.uniform(size=lo_s.shape) * (hi_s - lo_s)
    Q[::BOUND_STARTS] = np.clip(q0, lo, hi)
    h, g = manip.costs_and_gradients(data, Q)
    step = np.full(Q.shape[0], 0.3)
    for _ in range(BOUND_STEPS):
        scale = np.max(np.abs(g), axis=1, keepdims=True) + 1e-12
        trial = np.clip(Q - step[:, None] * g / scale, lo_s, hi_s)
        h_t, g_t = manip.costs_and_gradients(data, trial)
        better = h_t < h
        Q[better], h[better], g[better] = trial[better], h_t[better], g_t[better]
        step = np.where(better, 1.5 * step, 0.5 * step)
    best = np.min(h.reshape(BOUND_TIMES, BOUND_STARTS), axis=1)  # h = ln(lambda_max / lambda)
    frac = np.minimum(np.exp(-best), 1.0)
    return float(np.trapezoid(frac, times) / max(float(duration), 1e-12))


# ---------------------------------------------------------------------------- planning
#: sigma_S of the obstacle problems; None = the planner's own (default 0.01). The paper's table
#: setting, 0.1, was used up to METHOD.md section 26: on the random obstacle problems it cost
#: 0.1-0.17 lambda_max per plan (seed 1: 6 of 16) and the default plans stayed collision-free.
OBSTACLE_SIGMA_SINGULARITY: Optional[float] = None


def _config_for(problem: BenchProblem, base: PlannerConfig) -> PlannerConfig:
    """The planner's settings (with :data:`OBSTACLE_SIGMA_SINGULARITY` for obstacle problems when set)."""
    if problem.obstacles and OBSTACLE_SIGMA_SINGULARITY is not None:
        return base.with_changes(sigma_singularity=OBSTACLE_SIGMA_SINGULARITY)
    return base


#: Default duration policy: at least this long, s, and this multiple of the rest-to-rest bound.
BASE_DURATION = 2.0
DURATION_MARGIN = 1.5


def problem_duration(planner: Planner, problem: BenchProblem, base: float = BASE_DURATION) -> float:
    """The benchmark's duration of a problem, s: ``max(base, 1.5 T_min)`` rounded up to 0.1 s.

    ``T_min`` is the planner's own lower bound (:func:`~manip_planner.trajectory.duration.minimum_duration`)
    of the rest-to-rest motion to the IK solution of the goal, so that the same duration
    is feasible for both planners and long goals are not refused as too short.
    """
    robot = planner.robot
    ik = solve_position_ik(robot, robot.create_data(), problem.goal, problem.start)
    lim = robot.limits
    t_min, _ = minimum_duration(problem.start, np.zeros(robot.n_dof), ik.q, lim.max_velocity, lim.max_acceleration)
    return max(base, math.ceil(DURATION_MARGIN * t_min * 10.0) / 10.0)


def pair_mesh_distance(robot: RobotModel, q: np.ndarray, link_a: str, link_b: str) -> str:
    """The collision meshes' distance of one link pair at ``q`` (every geometry pair of the two
    links, no SRDF), as a sentence for the failure list of a refused start."""
    import pinocchio as pin

    checker = _all_pairs(robot)
    pin.computeDistances(robot.pin_model, checker._data, checker._geom, checker._gdata, np.asarray(q, dtype=float))
    d = [
        r.min_distance
        for pair, r in zip(checker.pairs, checker._gdata.distanceResults)
        if set(pair) == {link_a, link_b}
    ]
    if not d:
        return f"the meshes of {link_a} and {link_b} are not a checked pair"
    return f"their collision meshes are {1e3 * min(d):.1f} mm apart"


#: Mesh checkers of every non-adjacent pair (no SRDF) and with the shipped SRDF, per robot name.
_ALL_PAIRS: Dict[str, object] = {}
_SHIPPED: Dict[str, object] = {}


def _shipped_srdf_check(robot: RobotModel):
    """The mesh check with the SRDF this package ships for ``robot`` (cached per robot name).

    For the UR10 that is ``config/ur10.srdf``, sampled from the UR10's own meshes: it checks
    forearm-wrist_2 and forearm-wrist_3, which example-robot-data's UR5 SRDF (the
    independent check) disables although the UR10 meshes can touch; for the Panda it is
    Franka's SRDF, the independent check's own (whose disabled pairs, e.g. link5-link7,
    have overlapping meshes in ordinary configurations)."""
    from manip_planner.cli.mesh_check import MeshCollisionChecker, default_srdf_path

    checker = _SHIPPED.get(robot.name)
    if checker is None:
        checker = _SHIPPED[robot.name] = MeshCollisionChecker(robot, default_srdf_path(robot))
    return checker


def _all_pairs(robot: RobotModel):
    """The mesh check of every non-adjacent link pair of ``robot`` (no SRDF; cached per robot name)."""
    from manip_planner.cli.mesh_check import MeshCollisionChecker

    checker = _ALL_PAIRS.get(robot.name)
    if checker is None:
        checker = _ALL_PAIRS[robot.name] = MeshCollisionChecker(robot, srdf_path=None)
    return checker


def _plan(planner: Planner, problem: BenchProblem, use_singularity: bool, duration, mesh) -> PlanRecord:
    request = PlanRequest(
        start_q=problem.start, goal_position=problem.goal, use_singularity=use_singularity, duration=duration
    )
    t0 = time.perf_counter()
    try:
        result = planner.plan(request, sample_dt=0.01)
    except ManipPlannerError as exc:
        message = str(exc)
        if isinstance(exc, StartInSelfCollisionError):
            message += f"; {pair_mesh_distance(planner.robot, problem.start, exc.link_a, exc.link_b)}"
        return PlanRecord(
            status=exc.code,
            message=message,
            ok=False,
            mean_lambda=math.nan,
            plan_time_s=time.perf_counter() - t0,
            duration_s=math.nan,
            check=None,
        )
    s = result.sampled
    check = check_samples(
        planner.robot, planner.robot.limits, s.times, s.positions, s.velocities, getattr(s, "accelerations", None), mesh
    )
    strict = first_self_collision(_shipped_srdf_check(planner.robot), s.times, s.positions) if result.success else None
    return PlanRecord(
        status=result.status.value,
        message=result.message,
        ok=result.success,
        mean_lambda=result.mean_manipulability,
        plan_time_s=result.total_time_s,
        duration_s=float(s.times[-1] - s.times[0]),
        check=check,
        result=result,
        all_pairs_collision=strict,
    )


def run_problem(
    planner: Planner,
    problem: BenchProblem,
    mesh=None,
    duration=None,
    neo_settings: Optional[NeoSettings] = DEFAULT_NEO_SETTINGS,
) -> ProblemOutcome:
    """Plan ``problem`` with plain GPMP2 and with singularity factors; run NEO (with its collision dampers).

    ``planner`` is the robot's planner without obstacles (the problem's are added);
    ``duration`` None = :func:`problem_duration`, 0.0 = the planner's shortest feasible.
    """
    config = _config_for(problem, planner.config)
    p = Planner(
        planner.robot,
        config,
        problem.obstacles,
        planner.capsules,
        lambda_max=planner.lambda_max,
        collision_meshes=planner.collision_meshes,
    )
    if duration is None:
        duration = problem_duration(p, problem)
    gpmp2 = _plan(p, problem, False, duration, mesh)
    aware = _plan(p, problem, True, duration, mesh)
    neo = neo_check = neo_plan = None
    if neo_settings is not None:
        neo = run_neo(
            p.robot,
            problem.start,
            problem.goal,
            settings=neo_settings,
            manipulability=p.manipulability,
            collision=p.checker,
            self_collision=p.self_checker,
        )
        neo_check = check_samples(
            p.robot, p.robot.limits, neo.times, neo.positions, neo.velocities, neo.accelerations, mesh
        )
        if neo.arrived and neo.arrival_time_s > 0:
            neo_plan = _plan(p, problem, True, neo.arrival_time_s, mesh)
    contact = p.self_checker is not None and p.self_checker.min_clearance(p._data, problem.start)[0] < 0.0
    bound = math.nan
    if math.isfinite(aware.duration_s):
        bound = reachable_lambda_bound(p.manipulability, p._data, problem.start, p.robot.limits, aware.duration_s)
    return ProblemOutcome(problem, p.lambda_max, gpmp2, aware, neo, neo_check, neo_plan, contact, bound)


# ---------------------------------------------------------------------------- summary
def _spread(values: Sequence[float], fmt: str) -> str:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return "-"
    return f"{np.median(v):{fmt}} ({v.min():{fmt}} - {v.max():{fmt}})"


def _count(flags: Sequence[bool]) -> str:
    flags = list(flags)
    return f"{sum(flags)}/{len(flags)}"


def _percentiles(values: Sequence[float]) -> str:
    v = np.asarray([x for x in values if np.isfinite(x)], dtype=float)
    if v.size == 0:
        return "-"
    return " / ".join(f"{x:.2f}" for x in np.percentile(v, [10, 25, 50, 75, 90]))


def _from_other_end(result: Optional[PlanResult]) -> bool:
    """The plan is the solve from another end configuration (METHOD.md section 19)."""
    if result is None:
        return False
    ok = [a for a in result.attempts if a.status.success]
    best = max(ok, key=lambda a: a.mean_manipulability, default=None)
    return best is not None and "end configuration" in best.name and result.method != "gpmp2-fallback"


def _kinds(records: Sequence[PlanRecord]) -> str:
    """'a/n, b/n, c/n': plans whose limit check finds no position / speed / acceleration violation."""
    return ", ".join(
        _count([not r.check.kind(kind) for r in records]) for kind in ("position", "velocity", "acceleration")
    )


def _column(outcomes: Sequence[ProblemOutcome]) -> Dict[str, str]:
    ok_g = [o for o in outcomes if o.gpmp2.ok]
    ok_s = [o for o in outcomes if o.aware.ok]
    ok_plans = [o.gpmp2 for o in ok_g] + [o.aware for o in ok_s]
    both = [o for o in outcomes if o.gpmp2.ok and o.aware.ok]
    neo = [o for o in outcomes if o.neo is not None]
    arrived = [o for o in neo if o.neo.arrived]
    eq = [o for o in arrived if o.neo_plan is not None and o.neo_plan.ok]
    eq_ratio = [o.neo_plan.mean_lambda / o.neo.mean_manipulability for o in eq]
    kinds = [o.problem.start_kind for o in outcomes]
    ratios = [o.aware.mean_lambda / max(o.gpmp2.mean_lambda, 1e-12) for o in both]
    return {
        "problems (near-singular / generic / with an obstacle)": (
            f"{len(outcomes)} ({kinds.count('near-singular')} / {kinds.count('generic')} / "
            f"{sum(bool(o.problem.obstacles) for o in outcomes)})"
        ),
        "start lambda / lambda_max, near-singular starts": _spread(
            [o.problem.start_lambda_ratio for o in outcomes if o.problem.start_kind == "near-singular"], ".1e"
        ),
        "start lambda / lambda_max, generic starts": _spread(
            [o.problem.start_lambda_ratio for o in outcomes if o.problem.start_kind == "generic"], ".2f"
        ),
        "plan duration, s": _spread([o.aware.duration_s for o in outcomes], ".1f"),
        "GPMP2 ok": _count([o.gpmp2.ok for o in outcomes]),
        "singularity-aware ok": _count([o.aware.ok for o in outcomes]),
        "singularity-aware ok where GPMP2 ok": _count([o.aware.ok for o in ok_g]),
        "singularity-aware ok plans that are the GPMP2 fallback": _count(
            [o.aware.result is not None and o.aware.result.method == "gpmp2-fallback" for o in ok_s]
        ),
        "GPMP2 ok plans within position / speed / acceleration limits (core limit check, 100 Hz)": _kinds(
            [o.gpmp2 for o in ok_g]
        ),
        "GPMP2 ok plans free of self-collision (mesh check)": _count([o.gpmp2.check.collision_free for o in ok_g]),
        "singularity-aware ok plans within position / speed / acceleration limits": _kinds([o.aware for o in ok_s]),
        "singularity-aware ok plans free of self-collision (mesh check)": _count(
            [o.aware.check.collision_free for o in ok_s]
        ),
        "ok plans free of self-collision by the mesh check with the shipped SRDF, GPMP2 / singularity-aware": (
            f"{_count([o.gpmp2.all_pairs_collision is None for o in ok_g])} / "
            f"{_count([o.aware.all_pairs_collision is None for o in ok_s])}"
        ),
        "max speed / limit, ok plans (both planners): median (min - max)": _spread(
            [p.check.max_speed_ratio for p in ok_plans], ".2f"
        ),
        "max acceleration / limit, ok plans (both planners)": _spread(
            [p.check.max_acceleration_ratio for p in ok_plans], ".2f"
        ),
        "mean-lambda ratio singularity-aware / GPMP2 (both ok)": _spread(ratios, ".2f"),
        "same ratio: 10th / 25th / 50th / 75th / 90th percentile": _percentiles(ratios),
        "same ratio, near-singular starts / generic starts": (
            f"{_spread([r for r, o in zip(ratios, both) if o.problem.start_kind == 'near-singular'], '.2f')} / "
            f"{_spread([r for r, o in zip(ratios, both) if o.problem.start_kind == 'generic'], '.2f')}"
        ),
        "problems with the ratio >= 3 (both ok)": _count([r >= 3.0 for r in ratios]),
        "largest possible ratio, lambda_max / GPMP2 mean lambda (both ok)": _spread(
            [o.lambda_max / max(o.gpmp2.mean_lambda, 1e-12) for o in both], ".2f"
        ),
        "ratio bound by the limits, reachable-box bound / GPMP2 mean lambda (both ok)": _spread(
            [o.lambda_bound * o.lambda_max / max(o.gpmp2.mean_lambda, 1e-12) for o in both], ".2f"
        ),
        "singularity-aware mean lambda / reachable-box bound (both ok)": _spread(
            [o.aware.mean_lambda / (o.lambda_bound * o.lambda_max) for o in both], ".2f"
        ),
        "mean lambda / lambda_max, GPMP2 ok": _spread([o.gpmp2.mean_lambda / o.lambda_max for o in ok_g], ".2f"),
        "mean lambda / lambda_max, singularity-aware ok": _spread(
            [o.aware.mean_lambda / o.lambda_max for o in ok_s], ".2f"
        ),
        "plan time GPMP2 (planned problems), s": _spread(
            [o.gpmp2.plan_time_s for o in outcomes if o.gpmp2.result is not None], ".3f"
        ),
        "plan time singularity-aware (planned problems), s": _spread(
            [o.aware.plan_time_s for o in outcomes if o.aware.result is not None], ".3f"
        ),
        "singularity-aware solves per plan (attempts)": _spread(
            [len(o.aware.result.attempts) for o in outcomes if o.aware.result is not None], ".0f"
        ),
        "singularity-aware ok plans from another end configuration": _count(
            [_from_other_end(o.aware.result) for o in ok_s]
        ),
        "starts whose capsules overlap (meshes apart): planned, GPMP2 ok / singularity-aware ok": (
            f"{sum(o.start_capsule_contact and o.aware.result is not None for o in outcomes)}/"
            f"{sum(o.start_capsule_contact for o in outcomes)}, "
            f"{sum(o.start_capsule_contact and o.gpmp2.ok for o in outcomes)} / "
            f"{sum(o.start_capsule_contact and o.aware.ok for o in outcomes)}"
        ),
        "problems refused before planning (both planners)": _count(
            [o.gpmp2.result is None and o.aware.result is None for o in outcomes]
        ),
        "NEO arrived": _count([o.neo.arrived for o in neo]),
        "NEO clear of the obstacle (obstacle problems)": _count(
            [o.neo.min_clearance_m >= 0.0 for o in neo if o.neo.min_clearance_m is not None]
        ),
        "NEO within limits / free of self-collision": (
            f"{_count([o.neo_check.within_limits for o in neo])} / {_count([o.neo_check.collision_free for o in neo])}"
        ),
        "NEO arrival time, s": _spread([o.neo.arrival_time_s for o in arrived], ".2f"),
        "plan at NEO's arrival time ok": _count([o.neo_plan is not None and o.neo_plan.ok for o in arrived]),
        "mean-lambda ratio plan / NEO at equal time": _spread(eq_ratio, ".2f"),
        "plan >= 1.05x NEO at equal time": _count([r >= 1.05 for r in eq_ratio]),
    }


def summary_markdown(outcomes: Sequence[ProblemOutcome], seed: int) -> str:
    """The benchmark's Markdown table (one column per robot and one for all) and the failure list."""
    robots = list(dict.fromkeys(o.problem.robot for o in outcomes))
    columns = [_column([o for o in outcomes if o.problem.robot == r]) for r in robots] + [_column(outcomes)]
    names = robots + ["all"]
    lines = [
        f"### Random benchmark: {len(outcomes)} problems, seed {seed}",
        "",
        "| figure | " + " | ".join(names) + " |",
        "|---|" + "---|" * len(names),
    ]
    for key in columns[-1]:
        lines.append(f"| {key} | " + " | ".join(c[key] for c in columns) + " |")
    failures = []
    for o in outcomes:
        pr = o.problem
        for label, rec in (("GPMP2", o.gpmp2), ("singularity-aware", o.aware), ("plan at NEO time", o.neo_plan)):
            if rec is None:
                continue
            notes = []
            if not rec.ok:
                notes.append(f"{rec.status}: {rec.message}")
            elif rec.check is not None and not rec.check.within_limits:
                notes.append(f"ok but the limit check finds: {rec.check.violation.message}")
            if rec.ok and rec.check is not None and not rec.check.collision_free:
                notes.append(f"ok but self-collision: {rec.check.self_collision}")
            if rec.ok and rec.all_pairs_collision is not None:
                notes.append(f"ok but the check with the shipped SRDF finds: {rec.all_pairs_collision}")
            if notes:
                failures.append(
                    f"- problem {pr.index} ({pr.robot}, {pr.start_kind}"
                    f"{', obstacle' if pr.obstacles else ''}), {label}: " + "; ".join(notes)
                )
        if o.neo_plan is not None and o.neo_plan.ok and o.neo is not None:
            ratio = o.neo_plan.mean_lambda / o.neo.mean_manipulability
            if ratio < 1.05:
                failures.append(
                    f"- problem {pr.index} ({pr.robot}, {pr.start_kind}), plan at NEO time "
                    f"{o.neo.arrival_time_s:.2f} s: mean lambda {o.neo_plan.mean_lambda:.4f} = {ratio:.3f}x NEO's "
                    f"{o.neo.mean_manipulability:.4f}"
                )
        if o.neo is not None and o.neo_check is not None:
            notes = [] if o.neo.arrived else [f"not arrived within {o.neo.settings.max_time:g} s"]
            if not o.neo_check.within_limits:
                notes.append(o.neo_check.violation.message)
            if not o.neo_check.collision_free:
                notes.append(f"self-collision: {o.neo_check.self_collision}")
            if o.neo.min_clearance_m is not None and o.neo.min_clearance_m < 0.0:
                notes.append(f"penetrates the obstacle by {-o.neo.min_clearance_m:.4f} m")
            if notes:
                failures.append(f"- problem {pr.index} ({pr.robot}, {pr.start_kind}), NEO: " + "; ".join(notes))
    if failures:
        lines += ["", "Failures and findings:", ""] + failures
    return "\n".join(lines)


def _parse_duration(value):
    """None (the planner's), 0.0 for "auto" (shortest feasible) or a positive duration, s."""
    if value is None:
        return None
    if value == "auto":
        return 0.0
    try:
        d = float(value)
    except ValueError:
        raise InvalidInputError("--duration", value, "must be a number of seconds or 'auto'") from None
    if not (np.isfinite(d) and d > 0):
        raise InvalidInputError("--duration", value, "must be finite and > 0 s, or 'auto'")
    return d


def independent_mesh_checker(robot: RobotModel):
    """The mesh check of a benchmark robot with example-robot-data's own SRDF (not the planner's).

    UR10: ``ur_description/srdf/ur5.srdf`` (its link names match the UR10's); Panda:
    ``panda_description/srdf/panda.srdf``; other robots: no SRDF (adjacent links skipped).
    """
    from manip_planner.cli.mesh_check import MeshCollisionChecker

    parts = CHECK_SRDF.get(robot.name)
    srdf = None if parts is None else example_robot_data_path(robot.name, *parts)
    return MeshCollisionChecker(robot, srdf_path=srdf)


def run_random(args) -> int:
    """Run the benchmark; prints the Markdown table (and writes it to ``args.markdown``)."""
    t_start = time.perf_counter()
    if args.problems < 1:
        raise InvalidInputError("--problems", args.problems, "must be >= 1")
    names = [r.strip() for r in args.robots.split(",") if r.strip()]
    unknown = [n for n in names if n not in BENCH_ROBOTS]
    if unknown or not names:
        raise InvalidInputError("--robots", args.robots, f"must name robots among {BENCH_ROBOTS}")
    duration = _parse_duration(args.duration)
    robots = {name: load_bench_robot(name) for name in names}
    meshes = {name: independent_mesh_checker(robot) for name, robot in robots.items()}
    # the planners get the meshes to decide starts their capsules see in self-collision (METHOD.md section 26)
    planners = {name: Planner(robot, collision_meshes=load_collision_meshes(robot)) for name, robot in robots.items()}
    problems = make_problems(robots, args.problems, args.seed, meshes, {n: p.lambda_max for n, p in planners.items()})
    neo_settings = None if args.no_neo else NeoSettings()
    outcomes = []
    for problem in problems:
        outcomes.append(run_problem(planners[problem.robot], problem, meshes[problem.robot], duration, neo_settings))
        if args.verbose:
            o = outcomes[-1]
            print(
                f"problem {problem.index} {problem.robot} {problem.start_kind}: GPMP2 {o.gpmp2.status}, "
                f"aware {o.aware.status}, {time.perf_counter() - t_start:.0f} s",
                flush=True,
            )
    text = summary_markdown(outcomes, args.seed)
    text += f"\n\n(benchmark wall time {time.perf_counter() - t_start:.0f} s)"
    print(text)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    ok_plans = [r for o in outcomes for r in (o.gpmp2, o.aware) if r.ok]
    clean = all(r.check.within_limits and r.check.collision_free for r in ok_plans)
    return EXIT_OK if clean else EXIT_FAILURE
