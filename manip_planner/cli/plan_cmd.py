"""``manip-plan plan``: one plan, as JSON or a human-readable summary."""

from __future__ import annotations

import dataclasses
import json
import os
import sys
from typing import List

import numpy as np

from manip_planner.cli.output import EXIT_FAILURE, EXIT_OK, emit
from manip_planner.collision.capsules import derive_link_capsules
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError, StartInSelfCollisionError
from manip_planner.io.collision_meshes import mesh_retry_planner
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.io.lambda_cache import load_or_estimate
from manip_planner.io.mesh_capsules import default_fitted_capsules
from manip_planner.io.self_collision_cache import load_or_select_pairs
from manip_planner.io.settings import load_settings
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest

__all__ = ["run_plan", "parse_floats", "load_config_file", "load_robot", "parse_duration"]


def parse_floats(field: str, text: str) -> List[float]:
    """Parse ``"a,b,c"`` into floats; raises InvalidInputError naming ``field``."""
    try:
        values = [float(part) for part in str(text).split(",") if part.strip() != ""]
    except ValueError:
        raise InvalidInputError(field, text, "expected comma-separated numbers") from None
    if not values:
        raise InvalidInputError(field, text, "expected comma-separated numbers")
    return values


def load_config_file(path: str):
    """Read planner settings and obstacles from YAML.

    Accepts either a flat mapping of :class:`PlannerConfig` fields (plus optional
    ``obstacles``, a list of dicts, and ``link_capsules``, a mapping) or the ROS form
    ``planner_node: ros__parameters: ...``
    (keys that are not planner settings are ignored there).

    Returns
    -------
    dict
        Parameter values for :func:`~manip_planner.io.settings.load_settings` (the one
        settings loader of the node, replay and this command): planner settings,
        ``obstacles`` (one JSON mapping per entry) and ``link_capsules`` (text).
    """
    import yaml

    try:
        with open(path, encoding="utf-8") as fh:
            data = yaml.safe_load(fh) or {}
    except OSError as exc:
        raise InvalidInputError("--config", path, f"cannot be read: {exc.strerror}") from None
    except yaml.YAMLError as exc:
        raise InvalidInputError("--config", path, f"is not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise InvalidInputError("--config", path, "must hold a mapping")
    ros_form = "planner_node" in data
    if ros_form:
        data = dict((data.get("planner_node") or {}).get("ros__parameters") or {})
    obstacles_spec = data.pop("obstacles", []) or []
    capsules = data.pop("link_capsules", {}) or {}
    if isinstance(capsules, str):  # the ROS form holds it as YAML text
        capsules = yaml.safe_load(capsules) or {}
    if isinstance(obstacles_spec, str):
        obstacles_spec = yaml.safe_load(obstacles_spec) or []
    known = set(PlannerConfig.__dataclass_fields__)
    if ros_form:
        data = {k: v for k, v in data.items() if k in known}
    else:
        unknown = sorted(set(data) - known)
        if unknown:
            raise InvalidInputError("--config", unknown, f"unknown planner settings; known: {sorted(known)}")
    if not isinstance(obstacles_spec, list):
        raise InvalidInputError("obstacles", obstacles_spec, "must be a list of obstacle mappings")
    if not isinstance(capsules, dict) or not all(isinstance(v, dict) for v in capsules.values()):
        raise InvalidInputError(
            "link_capsules", capsules, "must be a mapping link -> {radius, p0, p1} or {disabled: true}"
        )
    # the node's parameter forms: one JSON mapping per obstacle, the capsule overrides as text
    data["obstacles"] = [o if isinstance(o, str) else json.dumps(o) for o in obstacles_spec]
    data["link_capsules"] = json.dumps(capsules) if capsules else ""
    return data


def load_robot(name: str, base, tool, joints, joint_limits: str = "") -> RobotModel:
    """The robot of ``--robot`` (``ur10``, ``panda`` or a URDF file) with its joint limits.

    ``joint_limits`` is a MoveIt ``joint_limits.yaml`` merged over the URDF's limits;
    ``""`` uses the shipped default of ``ur10`` / ``panda`` (METHOD.md section 9).
    """
    joint_names = None if joints is None else [j.strip() for j in joints.split(",") if j.strip()]
    kwargs = {"joint_names": joint_names}
    if tool is not None:
        kwargs["tool_frame"] = tool
    if base is not None:
        kwargs["base_frame"] = base
    if name == "ur10":
        robot = RobotModel.ur10(**kwargs)
    elif name == "panda":
        robot = RobotModel.panda(**kwargs)
    elif not os.path.isfile(name):
        raise InvalidInputError("--robot", name, "must be 'ur10', 'panda' or an existing URDF file")
    else:
        kwargs.setdefault("tool_frame", "tool0")
        robot = RobotModel.from_urdf_file(name, **kwargs)
    return load_joint_limits(joint_limits or "", robot)


def _foreign_arm_settings(robot: RobotModel, config: PlannerConfig, manipulability_set: bool):
    """Settings adjusted to the arm, and the warnings about what the arm's files leave out.

    * fewer than 6 planned joints and ``manipulability`` not set: ``translation`` (the
      6-row lambda = sqrt(det(J J^T)) of a 5-DOF arm is 0 everywhere, METHOD.md section 1);
    * no acceleration limit on some joint (a URDF without a joint_limits.yaml): the plan
      keeps to position and speed limits only;
    * continuous joints: planned within ``CONTINUOUS_RANGE``.

    Returns
    -------
    config : PlannerConfig
    warnings : list of str
    """
    from manip_planner.kinematics.robot_model import CONTINUOUS_RANGE

    warnings = []
    if robot.n_dof < 6 and config.manipulability == "full" and not manipulability_set:
        config = dataclasses.replace(config, manipulability="translation")
        warnings.append(
            f"the arm has {robot.n_dof} joints: the full 6-row manipulability vanishes identically; "
            "using manipulability: translation (set it in --config to choose)"
        )
    no_acc = [j for j, a in zip(robot.joint_names, robot.limits.acceleration) if not np.isfinite(a)]
    if no_acc:
        warnings.append(
            f"no acceleration limits for joints {no_acc} (the URDF has none and no joint_limits.yaml names them): "
            "the plan keeps to position and speed limits only; pass --joint-limits FILE.yaml (max_acceleration)"
        )
    if getattr(robot, "continuous_joints", ()):
        warnings.append(
            f"continuous joints {list(robot.continuous_joints)} are planned within "
            f"[{CONTINUOUS_RANGE[0]:.4f}, {CONTINUOUS_RANGE[1]:.4f}] rad (narrow it with --joint-limits)"
        )
    return config, warnings


def parse_duration(text):
    """``--duration``: seconds > 0, or ``auto`` (0.0: the shortest feasible duration); None when absent."""
    if text is None:
        return None
    if str(text).strip().lower() == "auto":
        return 0.0
    try:
        value = float(text)
    except ValueError:
        raise InvalidInputError("--duration", text, "expected seconds (> 0) or 'auto'") from None
    if not value > 0.0 or value != value or value == float("inf"):
        raise InvalidInputError("--duration", text, "expected seconds (> 0, finite) or 'auto'")
    return value


def run_plan(args) -> int:
    """Run ``manip-plan plan`` with parsed arguments; returns the exit code."""
    values = {} if args.config is None else load_config_file(args.config)
    duration = parse_duration(getattr(args, "duration", None))
    for attr, key in (("support", "n_support"), ("interp", "n_interp")):
        value = getattr(args, attr)
        if value is not None:
            values[key] = value
    if duration:
        values["duration"] = duration
    settings = load_settings(overrides=values)  # validated once, as the node's parameters are
    config = settings.planner
    obstacles = list(settings.obstacles)
    if args.obstacle:
        from manip_planner.collision.obstacles import parse_obstacle_spec

        obstacles += [parse_obstacle_spec(spec, name=f"obstacle_{i}") for i, spec in enumerate(args.obstacle)]
    capsules = settings.capsule_overrides
    robot = load_robot(args.robot, args.base, args.tool, args.joints, getattr(args, "joint_limits", None) or "")
    start = parse_floats("--start", args.start)
    goal = parse_floats("--goal", args.goal)
    request = PlanRequest(
        start_q=start,
        goal_position=goal,
        use_singularity=not args.no_singularity,
        duration=0.0 if duration == 0.0 else None,
        velocity_scaling=getattr(args, "velocity_scaling", None),
        acceleration_scaling=getattr(args, "acceleration_scaling", None),
        allowed_planning_time=getattr(args, "allowed_planning_time", None),
    )
    if len(start) != robot.n_dof:
        raise InvalidInputError(
            "--start", args.start, f"expected {robot.n_dof} values for joints {list(robot.joint_names)}"
        )
    config, warnings = _foreign_arm_settings(robot, config, "manipulability" in values)
    for text in warnings:
        print(f"manip-plan: warning: {text}", file=sys.stderr)
    lambda_max = load_or_estimate(robot, config.manipulability)  # cached across processes (io/lambda_cache.py)
    # arms without a shipped capsule table: capsules fitted to their meshes, cached (io/mesh_capsules.py)
    fitted, mesh_warning = default_fitted_capsules(robot)
    if mesh_warning is not None:
        print(f"manip-plan: warning: {mesh_warning}", file=sys.stderr)
        warnings = list(warnings) + [mesh_warning]
    arm_capsules = derive_link_capsules(robot, overrides=capsules or None, fitted=fitted)
    # the self-collision pair selection, cached across processes as lambda_max (io/self_collision_cache.py)
    self_pairs = load_or_select_pairs(robot, arm_capsules, fitted=fitted) if config.self_collision else None
    planner = Planner(
        robot,
        config,
        obstacles,
        capsules=arm_capsules,
        lambda_max=lambda_max,
        self_collision_pairs=self_pairs,
        fitted_capsules=fitted,
    )
    try:
        result = planner.plan(request, sample_dt=args.sample_dt)
    except StartInSelfCollisionError as exc:  # capsules overlap: decided on the meshes (METHOD.md section 26)
        retry, warning = mesh_retry_planner(planner, exc)
        if retry is None:
            if warning:
                print(f"warning: {warning}", file=sys.stderr)
            raise
        planner = retry
        result = planner.plan(request, sample_dt=args.sample_dt)
    request_limits = planner.request_limits(request)
    status = "ok" if result.success else result.status.value
    s = result.sampled
    payload = {
        "status": status,
        "message": result.message,
        "joint_names": list(robot.joint_names),
        "times": s.times.tolist(),
        "positions": s.positions.tolist(),
        "velocities": s.velocities.tolist(),
        "manipulability": s.manipulability.tolist(),
        "lambda_max": result.lambda_max,
        "goal_error_m": result.goal_error_m,
        "min_clearance_m": result.min_clearance_m,
        "iterations": result.iterations,
        "solve_time_s": result.solve_time_s,
        "mean_manipulability": result.mean_manipulability,
        "final_manipulability": result.final_manipulability,
        "init_time_s": result.init_time_s,
        "planner_status": result.status.value,
        "duration": result.duration,
        "accelerations": None if s.accelerations is None else s.accelerations.tolist(),
        "joint_limits": {
            "lower": robot.limits.lower.tolist(),
            "upper": robot.limits.upper.tolist(),
            "max_velocity": request_limits.max_velocity.tolist(),
            "max_acceleration": request_limits.max_acceleration.tolist(),
        },
        "warnings": warnings,
        "attempts": [
            {
                "name": a.name,
                "status": a.status.value,
                "mean_manipulability": a.mean_manipulability,
                "iterations": a.iterations,
                "solve_time_s": a.solve_time_s,
                "duration": a.duration,
            }
            for a in result.attempts
        ],
    }
    if args.json:
        emit(payload, True)
    else:
        print(f"status: {status} ({result.message})")
        print(
            f"samples: {len(s.times)} over {result.duration:.3f} s; iterations {result.iterations}; "
            f"solve {result.solve_time_s * 1e3:.1f} ms + init {result.init_time_s * 1e3:.1f} ms"
        )
        print(
            f"manipulability: mean {result.mean_manipulability:.4f}, final {result.final_manipulability:.4f}, "
            f"lambda_max {result.lambda_max:.4f}; goal error {result.goal_error_m:.2e} m"
        )
        if result.min_clearance_m is not None:
            print(f"min clearance: {result.min_clearance_m:.4f} m")
        if len(result.attempts) > 1:
            tried = "; ".join(f"{a.name}: {a.status.value}" for a in result.attempts)
            print(f"attempts: {tried}")
    return EXIT_OK if result.success else EXIT_FAILURE
