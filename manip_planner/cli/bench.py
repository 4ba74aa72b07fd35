"""``manip-plan bench``: timing benchmarks on this machine, medians over repeated runs.

All figures are measured side by side in one run (wall-time medians; plan figures also
give the median process CPU time, which a shared machine inflates less): full plan times (init + solve, both
planners) of the paper's scenarios and of a harder singular start
(:data:`~manip_planner.scenarios.BENCH_SCENARIOS`), time per optimizer iteration,
iSAM2 replanning after a 5 cm goal move against a batch re-solve of the same change,
plan time against the number of support intervals (N = 10 .. 80), and the process
wall time of a one-shot ``plan --json`` (which reads lambda_max, the self-collision pairs and
the parsed joint limits from the user cache, METHOD.md section 25). The UR10 has the shipped
joint limits; lambda_max comes from the user cache (:mod:`manip_planner.io.lambda_cache`) and
is not timed.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time
from statistics import median
from typing import Callable, List

import numpy as np

from manip_planner.cli.output import EXIT_OK
from manip_planner.config import PlannerConfig
from manip_planner.io.joint_limits_file import load_joint_limits
from manip_planner.io.lambda_cache import load_or_estimate
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import BENCH_SCENARIOS
from manip_planner.solvers.replanner import Replanner

__all__ = ["run_bench", "cli_wall_times"]


def _median_ms(fn: Callable[[], float], runs: int) -> float:
    return 1e3 * median(fn() for _ in range(runs))


def cli_wall_times(runs: int, scenario_name: str = "unconstrained") -> List[float]:
    """Process wall times (s) of ``python -m manip_planner.cli.main plan ... --json`` on a scenario."""
    sc = BENCH_SCENARIOS[scenario_name]
    argv = [
        sys.executable,
        "-m",
        "manip_planner.cli.main",
        "plan",
        "--start=" + ",".join(repr(v) for v in sc.start_q),
        "--goal=" + ",".join(repr(v) for v in sc.goal_position),
        "--json",
    ]
    times = []
    for _ in range(runs):
        t0 = time.perf_counter()
        done = subprocess.run(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, env=dict(os.environ))
        times.append(time.perf_counter() - t0)
        if done.returncode != 0:
            raise RuntimeError(f"manip-plan plan failed ({done.returncode}): {done.stderr.decode()[-300:]}")
    return times


def run_bench(args) -> int:
    """Print the benchmark table (plans have a 60 s deadline: a loaded machine slows them, it
    does not change them)."""
    runs = max(1, int(args.runs))
    robot = load_joint_limits("", RobotModel.ur10())  # shipped limits: 10 rad/s^2 on every joint
    lam_max = load_or_estimate(robot, PlannerConfig().manipulability)
    lines: List[str] = [
        f"manip-plan bench: medians over {runs} runs (UR10 with config/joint_limits_ur10.yaml, "
        f"lambda_max {lam_max:.4f})",
        "",
        "| figure | value |",
        "|---|---|",
    ]

    def planner_for(name, **changes):
        sc = BENCH_SCENARIOS[name]
        cfg = PlannerConfig().with_changes(**{**sc.config, **changes})
        return sc, Planner(robot, cfg, sc.obstacles, lambda_max=lam_max)

    cpu: List[float] = []  # process CPU time of the plans of the last timing (a shared machine's fairer figure)

    def plan_timer(planner, request, what="total"):
        def run():
            c0 = time.process_time()
            result = planner.plan(request)
            cpu.append(time.process_time() - c0)
            if not result.success:
                raise RuntimeError(f"benchmark plan failed: {result.message}")
            return result.total_time_s if what == "total" else result.solve_time_s

        return run

    def timed(fn, n) -> str:
        cpu.clear()
        wall = _median_ms(fn, n)
        return f"{wall:.1f} ms (CPU {1e3 * median(cpu):.1f} ms)"

    per_iter = {}
    for name in BENCH_SCENARIOS:
        sc, planner = planner_for(name)
        for label, use in (("GPMP2", False), ("singularity-aware", True)):
            req = PlanRequest(start_q=sc.start, goal_position=sc.goal, use_singularity=use, allowed_planning_time=60.0)
            result = planner.plan(req)  # warm-up (first plan of a planner builds its graph structure)
            total = timed(plan_timer(planner, req), runs)
            per_iter[(name, label)] = 1e3 * result.solve_time_s / max(result.iterations, 1)
            lines.append(f"| {name}, {label}: full plan (init + solve) | {total}, {result.iterations} iterations |")
    for (name, label), ms in per_iter.items():
        lines.append(f"| {name}, {label}: time per iteration | {ms:.2f} ms |")

    # The first plan of a new planner builds its graph structure (later plans of the same
    # duration and limits re-target it): measured on fresh planners (construction not timed).
    sc = BENCH_SCENARIOS["unconstrained"]
    req = PlanRequest(start_q=sc.start, goal_position=sc.goal, allowed_planning_time=60.0)
    cold = []
    cpu.clear()
    for _ in range(runs):
        planner = planner_for("unconstrained")[1]
        cold.append(plan_timer(planner, req)())
    lines.append(
        f"| unconstrained, singularity-aware: first plan of a new planner | {1e3 * median(cold):.1f} ms "
        f"(CPU {1e3 * median(cpu):.1f} ms) |"
    )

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
        req = PlanRequest(start_q=sc.start, goal_position=sc.goal, allowed_planning_time=60.0)
        planner.plan(req)  # warm-up
        total = timed(plan_timer(planner, req), max(1, runs // 4) if N >= 40 else runs)
        lines.append(f"| plan time, N = {N} support intervals | {total} |")

    # One-shot command line: a fresh process per plan (imports, robot, lambda_max from the cache).
    cli_runs = 2 if args.quick else min(runs, 5)
    wall = 1e3 * median(cli_wall_times(cli_runs))
    lines.append(f"| `manip-plan plan ... --json` (paper scenario), process wall | {wall:.0f} ms |")
    print("\n".join(lines))
    return EXIT_OK
