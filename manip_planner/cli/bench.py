"""``manip-plan bench``: timing benchmarks on this machine, medians over repeated runs.

All figures are measured side by side in one run: batch plan times of both
scenarios (plain GPMP2 as the reference), time per optimizer iteration, iSAM2
replanning after a 5 cm goal move against a batch re-solve of the same change, and
plan time against the number of support states.
"""

from __future__ import annotations

import time
from statistics import median
from typing import Callable, List

import numpy as np

from manip_planner.cli.main import EXIT_OK
from manip_planner.config import PlannerConfig
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import SCENARIOS
from manip_planner.solvers.replanner import Replanner

__all__ = ["run_bench"]


def _median_ms(fn: Callable[[], float], runs: int) -> float:
    return 1e3 * median(fn() for _ in range(runs))


def run_bench(args) -> int:
    """Print the benchmark table."""
    runs = max(1, int(args.runs))
    robot = load_joint_limits("", RobotModel.ur10())  # shipped limits: 10 rad/s^2 on every joint
    lam_max = Planner(robot).lambda_max
    lines: List[str] = [
        f"manip-plan bench: medians over {runs} runs (UR10 with config/joint_limits_ur10.yaml, "
        f"lambda_max {lam_max:.4f})",
        "",
        "| figure | value |",
        "|---|---|",
    ]

    def planner_for(name, **changes):
        sc = SCENARIOS[name]
        cfg = PlannerConfig().with_changes(**{**sc.config, **changes})
        return sc, Planner(robot, cfg, sc.obstacles, lambda_max=lam_max)

    def plan_timer(planner, request, what="total"):
        def run():
            result = planner.plan(request)
            if not result.success:
                raise RuntimeError(f"benchmark plan failed: {result.message}")
            return result.total_time_s if what == "total" else result.solve_time_s

        return run

    per_iter = {}
    for name in SCENARIOS:
        sc, planner = planner_for(name)
        for label, use in (("GPMP2", False), ("singularity-aware", True)):
            req = PlanRequest(start_q=sc.start, goal_position=sc.goal, use_singularity=use)
            total = _median_ms(plan_timer(planner, req), runs)
            result = planner.plan(req)
            per_iter[(name, label)] = 1e3 * result.solve_time_s / max(result.iterations, 1)
            lines.append(
                f"| {name}, {label}: full plan (init + solve) | {total:.1f} ms ({result.iterations} iterations) |"
            )
    for (name, label), ms in per_iter.items():
        lines.append(f"| {name}, {label}: time per iteration | {ms:.2f} ms |")

    # iSAM2 replan after a 5 cm goal move vs batch re-solve of the same change.
    sc, planner = planner_for("unconstrained")
    req = PlanRequest(start_q=sc.start, goal_position=sc.goal)
    isam_times, batch_times, isam_failed = [], [], []
    for k in range(runs):
        rp = Replanner(planner, req)
        goal = sc.goal + np.array([0.05, 0.0, 0.0]) * (1 if k % 2 == 0 else -1)
        rp.move_goal(goal)
        res = rp.update()
        if not res.success:  # the node then re-plans in batch; counted, not hidden
            isam_failed.append(res.status.value)
        isam_times.append(res.solve_time_s)
        t0 = time.perf_counter()
        batch = planner.plan(PlanRequest(start_q=sc.start, goal_position=goal))
        batch_times.append(time.perf_counter() - t0)
        if not batch.success:
            raise RuntimeError(f"batch re-solve failed: {batch.message}")
    isam_ms, batch_ms = 1e3 * median(isam_times), 1e3 * median(batch_times)
    failed = f" ({len(isam_failed)}/{runs} not ok: {sorted(set(isam_failed))})" if isam_failed else ""
    lines.append(f"| iSAM2 replan after a 5 cm goal move | {isam_ms:.1f} ms{failed} |")
    lines.append(f"| batch re-solve of the same change (from scratch) | {batch_ms:.1f} ms |")
    lines.append(f"| ratio batch / iSAM2 | {batch_ms / isam_ms:.1f}x |")

    # Plan time vs number of support states.
    sizes = (10, 20) if args.quick else (10, 20, 40, 80)
    for N in sizes:
        sc, planner = planner_for("unconstrained", n_support=N)
        req = PlanRequest(start_q=sc.start, goal_position=sc.goal)
        total = _median_ms(plan_timer(planner, req), max(1, runs // 4) if N >= 40 else runs)
        lines.append(f"| plan time, N = {N} support intervals | {total:.1f} ms ({total / N:.2f} ms per interval) |")
    print("\n".join(lines))
    return EXIT_OK
