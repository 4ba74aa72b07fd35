"""Generalization sweep: the planner on the other arms of example-robot-data.

Every arm is loaded through the public paths a user has: :meth:`RobotModel.from_urdf_file`
with the base and tool frames named (sub-chains of bigger robots: the joints between
them are planned, the rest locked), the shipped or no ``joint_limits.yaml``
(:func:`~manip_planner.io.joint_limits_file.load_joint_limits`), and :class:`Planner`.
Per arm it records

* whether the arm loads, and whether a bad base or tool frame gives a typed
  :class:`~manip_planner.exceptions.UnknownFrameError`;
* the lambda_max estimate and whether it bounds lambda at random configurations;
* the plan statuses over random starts within the limits (half walked down the gradient
  of ln lambda to below 1 % of lambda_max: near singular), goals the tool position of
  another random configuration, without and with self-collision (no SRDF, and the
  robot's own SRDF when example-robot-data ships one), without and with a sphere obstacle
  on the straight line between the tool's start and goal;
* whether every ok plan is within the position, speed and acceleration limits
  (:func:`~manip_planner.trajectory.limit_check.check_samples`), and any exception that
  is not one of the package's typed errors (a crash);
* the plan times.

Plans use the default duration (2 s); where that is too short for the arm's speed limits
(:class:`~manip_planner.exceptions.InfeasibleDurationError`) the problem is planned again
with the shortest feasible duration (``--duration auto``), counted as ``auto:<status>``.

``python scripts/arm_sweep.py [--problems 4] [--seed 0] [--arms ur3,kinova,...]`` prints one
table row per arm (and, with ``--cli``, runs ``manip-plan plan`` once per arm).
"""

from __future__ import annotations

import time
import traceback
from collections import Counter
from dataclasses import dataclass, field
from typing import Dict, List, Optional, Sequence

import numpy as np

from manip_planner.exceptions import InfeasibleDurationError, ManipPlannerError, UnknownFrameError

__all__ = ["ArmSpec", "ARMS", "ArmOutcome", "arm_urdf_path", "arm_srdf_path", "load_arm", "sweep_arm", "table"]


@dataclass(frozen=True)
class ArmSpec:
    """One arm of example-robot-data: its URDF and SRDF (paths inside ``robots/``) and frames."""

    name: str
    urdf: tuple
    base: str
    tool: str
    srdf: Optional[tuple] = None
    note: str = ""


#: The arms of the sweep (the UR10 and the Panda are the tuned ones, left out).
ARMS: Dict[str, ArmSpec] = {
    a.name: a
    for a in (
        ArmSpec("ur3", ("ur_description", "urdf", "ur3_robot.urdf"), "base_link", "tool0"),
        ArmSpec(
            "ur5",
            ("ur_description", "urdf", "ur5_robot.urdf"),
            "base_link",
            "tool0",
            ("ur_description", "srdf", "ur5.srdf"),
        ),
        ArmSpec(
            "kinova_j2s6s200",
            ("kinova_description", "robots", "kinova.urdf"),
            "j2s6s200_link_base",
            "j2s6s200_end_effector",
            ("kinova_description", "srdf", "kinova.srdf"),
            "3 continuous joints",
        ),
        ArmSpec(
            "xarm7",
            ("xarm_description", "urdf", "xarm7.urdf"),
            "link_base",
            "link_eef",
            ("xarm_description", "srdf", "xarm7.srdf"),
            "7-DOF",
        ),
        ArmSpec(
            "z1",
            ("z1_description", "urdf", "z1.urdf"),
            "link00",
            "link06",
            ("z1_description", "srdf", "z1.srdf"),
            "gripper joint beyond the tool",
        ),
        ArmSpec(
            "so100",
            ("so_arm_description", "urdf", "so100.urdf"),
            "base",
            "gripper",
            None,
            "5-DOF (translation manipulability); joint and link both named gripper",
        ),
        ArmSpec(
            "tiago_arm",
            ("tiago_description", "robots", "tiago.urdf"),
            "torso_lift_link",
            "arm_tool_link",
            None,
            "sub-chain; torso, head, wheels locked",
        ),
        ArmSpec(
            "baxter_left",
            ("baxter_description", "urdf", "baxter.urdf"),
            "torso",
            "left_gripper",
            ("baxter_description", "srdf", "baxter_manipulation.srdf"),
            "sub-chain; mimic finger joints",
        ),
        ArmSpec(
            "pr2_left",
            ("pr2_description", "urdf", "pr2.urdf"),
            "torso_lift_link",
            "l_gripper_tool_frame",
            ("pr2_description", "srdf", "pr2.srdf"),
            "sub-chain; 2 continuous joints; mimic joints",
        ),
        ArmSpec(
            "talos_left",
            ("talos_data", "robots", "talos_reduced.urdf"),
            "torso_2_link",
            "gripper_left_base_link",
            ("talos_data", "srdf", "talos.srdf"),
            "sub-chain of a humanoid",
        ),
    )
}


def arm_urdf_path(spec: ArmSpec) -> str:
    """Path of the arm's URDF in the installed example-robot-data."""
    from manip_planner.kinematics.robot_data import example_robot_data_path

    return example_robot_data_path(spec.name, *spec.urdf)


def arm_srdf_path(spec: ArmSpec) -> Optional[str]:
    """Path of the arm's SRDF in example-robot-data, None when it has none."""
    from manip_planner.kinematics.robot_data import example_robot_data_path

    return None if spec.srdf is None else example_robot_data_path(spec.name, *spec.srdf)


def load_arm(spec: ArmSpec):
    """The arm as a user loads it: ``RobotModel.from_urdf_file`` + ``load_joint_limits("")``."""
    from manip_planner.io.joint_limits_file import load_joint_limits
    from manip_planner.kinematics.robot_model import RobotModel

    robot = RobotModel.from_urdf_file(arm_urdf_path(spec), base_frame=spec.base, tool_frame=spec.tool)
    return load_joint_limits("", robot)


def manipulability_kind(robot) -> str:
    """``full`` for 6 or more joints; ``translation`` for fewer (the 6-row lambda vanishes there)."""
    return "full" if robot.n_dof >= 6 else "translation"


@dataclass
class ArmOutcome:
    """What the sweep found for one arm (see the module notes)."""

    name: str
    loads: bool = False
    load_error: str = ""
    n_dof: int = 0
    continuous: tuple = ()
    bad_frames_typed: bool = False
    lambda_max: float = float("nan")
    lambda_max_bounds: bool = False
    kind: str = "full"
    statuses: Counter = field(default_factory=Counter)
    ok_plans: int = 0
    ok_within_limits: int = 0
    crashes: List[str] = field(default_factory=list)
    plan_times: List[float] = field(default_factory=list)
    wall_s: float = 0.0
    has_srdf: bool = False
    has_acceleration_limits: bool = False


#: Draws per start / goal configuration to find one clear of self-collision.
SELF_CLEAR_DRAWS = 30


def _variants(srdf_xml: Optional[str]):
    """(label, self_collision, srdf_xml, with_obstacle) of every planned variant of a problem."""
    out = [("free", False, None, False), ("self", True, None, False)]
    if srdf_xml is not None:
        out.append(("self+srdf", True, srdf_xml, False))
    out.append(("obstacle", True, srdf_xml, True))
    return out


def sweep_arm(spec: ArmSpec, problems: int = 4, seed: int = 0, variants: Optional[Sequence[str]] = None) -> ArmOutcome:
    """Run the sweep on one arm (module notes); never raises for the arm's own failures.

    Parameters
    ----------
    spec : ArmSpec
    problems : int
        Random start/goal pairs (the even ones near singular).
    seed : int
    variants : sequence of str, optional
        Subset of ``free``, ``self``, ``self+srdf``, ``obstacle`` (default all).
    """
    from manip_planner.collision.obstacles import Sphere
    from manip_planner.config import PlannerConfig
    from manip_planner.io.srdf_file import load_srdf
    from manip_planner.kinematics.manipulability import ManipulabilityModel
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest
    from manip_planner.trajectory.limit_check import check_samples

    out = ArmOutcome(spec.name)
    t_start = time.perf_counter()
    try:
        robot = load_arm(spec)
    except ManipPlannerError as exc:
        out.load_error = f"{type(exc).__name__}: {exc}"
        out.wall_s = time.perf_counter() - t_start
        return out
    except Exception:  # a crash is what the sweep looks for
        out.crashes.append("load: " + traceback.format_exc(limit=3))
        out.wall_s = time.perf_counter() - t_start
        return out
    out.loads, out.n_dof, out.continuous = True, robot.n_dof, robot.continuous_joints
    out.has_acceleration_limits = robot.limits.has_acceleration_limits
    typed = 0
    for kwargs in (
        {"base_frame": "no_such_frame", "tool_frame": spec.tool},
        {"base_frame": spec.base, "tool_frame": "no_such_frame"},
    ):
        try:
            RobotModel.from_urdf_file(arm_urdf_path(spec), **kwargs)
        except UnknownFrameError:
            typed += 1
        except Exception:
            out.crashes.append("bad frame: " + traceback.format_exc(limit=3))
    out.bad_frames_typed = typed == 2
    rng = np.random.default_rng(seed)
    out.kind = manipulability_kind(robot)
    try:
        manip = ManipulabilityModel(robot, kind=out.kind)
    except Exception:
        out.crashes.append("lambda_max: " + traceback.format_exc(limit=3))
        out.wall_s = time.perf_counter() - t_start
        return out
    out.lambda_max = manip.lambda_max
    data = robot.create_data()
    lams = [manip.value(data, robot.random_configuration(rng)) for _ in range(200)]
    out.lambda_max_bounds = bool(
        np.isfinite(out.lambda_max) and out.lambda_max > 0 and max(lams) <= out.lambda_max * (1 + 1e-6)
    )
    srdf_path = arm_srdf_path(spec)
    srdf_xml = load_srdf(srdf_path, robot) if srdf_path else None
    out.has_srdf = srdf_xml is not None
    chosen = [v for v in _variants(srdf_xml) if variants is None or v[0] in variants]
    planners = {}
    margin = 0.05
    lo = robot.limits.lower + margin
    hi = robot.limits.upper - margin
    # starts and goal configurations clear of self-collision by the planner's own check
    # (capsules, the robot's SRDF when it has one): random ones often fold into the body
    # the capsules a user gets: fitted to the meshes for an arm without a shipped table (io/mesh_capsules.py)
    from manip_planner.cli.random_bench import descend_to_singularity
    from manip_planner.collision.capsules import derive_link_capsules
    from manip_planner.io.mesh_capsules import default_fitted_capsules

    fitted = default_fitted_capsules(robot)[0]
    capsules = derive_link_capsules(robot, fitted=fitted)
    screen = Planner(
        robot,
        PlannerConfig(manipulability=out.kind),
        capsules=capsules,
        lambda_max=manip.lambda_max,
        srdf_xml=srdf_xml,
        fitted_capsules=fitted,
    )

    def draw(near_singular: bool):
        for _ in range(SELF_CLEAR_DRAWS):
            q = rng.uniform(lo, hi)
            if near_singular:
                q = descend_to_singularity(manip, data, q, lo, hi, 0.01 * manip.lambda_max)
                if q is None:
                    continue
            if screen.self_checker.min_clearance(data, q)[0] > 0.0:
                return q
        return rng.uniform(lo, hi)  # none found: planned anyway, refused as start_in_self_collision

    for k in range(problems):
        q0 = draw(k % 2 == 0)
        qg = draw(False)
        p0 = robot.tool_position(data, q0)
        goal = robot.tool_position(data, qg)
        for label, self_collision, srdf, with_obstacle in chosen:
            try:
                key = (self_collision, srdf is not None, with_obstacle, k if with_obstacle else -1)
                if key not in planners:
                    obstacles = ()
                    if with_obstacle:
                        mid = 0.5 * (p0 + goal)
                        obstacles = (
                            Sphere(center=mid, radius=min(0.05, 0.2 * float(np.linalg.norm(goal - p0)) + 0.01)),
                        )
                    config = PlannerConfig(self_collision=self_collision, manipulability=out.kind)
                    planners[key] = Planner(
                        robot,
                        config,
                        obstacles,
                        capsules=capsules,
                        lambda_max=manip.lambda_max,
                        srdf_xml=srdf,
                        fitted_capsules=fitted,
                    )
                planner = planners[key]
                request = PlanRequest(start_q=q0, goal_position=goal)
                t0 = time.perf_counter()
                prefix = ""
                try:
                    result = planner.plan(request)
                except InfeasibleDurationError:  # the default 2 s is too short for a slow arm: as --duration auto
                    request = PlanRequest(start_q=q0, goal_position=goal, duration=0.0)
                    prefix = "auto:"
                    result = planner.plan(request)
                out.plan_times.append(time.perf_counter() - t0)
                status = prefix + ("ok" if result.success else result.status.value)
                if result.success:
                    out.ok_plans += 1
                    within = check_samples(result.sampled, planner.request_limits(request)) is None
                    out.ok_within_limits += int(within)
            except ManipPlannerError as exc:
                status = f"refused:{exc.code}"
            except Exception:
                status = "crash"
                out.crashes.append(f"{label} problem {k}: " + traceback.format_exc(limit=4))
            out.statuses[f"{status}"] += 1
    out.wall_s = time.perf_counter() - t_start
    return out


def table(outcomes: Sequence[ArmOutcome]) -> str:
    """The sweep as a Markdown table, one row per arm."""
    head = (
        "| arm | DOF | loads | bad frame typed | lambda_max (kind) | bounds lambda | acc. limits | SRDF "
        "| plans: status counts | ok within limits | crashes | median plan s | arm total s |\n"
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n"
    )
    rows = []
    for o in outcomes:
        if not o.loads:
            dashes = " | ".join(["-"] * 7)
            err = o.load_error[:80]
            rows.append(f"| {o.name} | - | no: {err} | {dashes} | {len(o.crashes)} | - | {o.wall_s:.1f} |")
            continue
        counts = ", ".join(f"{k} {v}" for k, v in sorted(o.statuses.items()))
        med = f"{float(np.median(o.plan_times)):.3f}" if o.plan_times else "-"
        dof = f"{o.n_dof}" + (f" ({len(o.continuous)} continuous)" if o.continuous else "")
        acc = "yes" if o.has_acceleration_limits else "none (speed only)"
        rows.append(
            f"| {o.name} | {dof} | yes | {'yes' if o.bad_frames_typed else 'NO'} | {o.lambda_max:.4g} ({o.kind}) "
            f"| {'yes' if o.lambda_max_bounds else 'NO'} | {acc} "
            f"| {'yes' if o.has_srdf else 'no'} | {counts} | {o.ok_within_limits}/{o.ok_plans} | {len(o.crashes)} "
            f"| {med} | {o.wall_s:.1f} |"
        )
    return head + "\n".join(rows) + "\n"
