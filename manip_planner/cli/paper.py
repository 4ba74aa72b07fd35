"""``manip-plan paper``: the paper's experiments (METHOD.md section 7) on the UR10.

Runs the unconstrained and the table scenario, each with plain GPMP2 (no
singularity factors) and with singularity factors, sweeps the interpolated states
per interval, tests random nearly singular problems, compares with a NEO-style QP
controller under the same speed and acceleration limits at the controller's own
arrival times (:func:`equal_time_comparison`), prints the tables and writes the figures.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import replace
from typing import Dict, List

import numpy as np

from manip_planner.cli.metrics import NEARLY_SINGULAR_FRACTION, TrajectoryMetrics, metrics_of
from manip_planner.cli.output import EXIT_FAILURE, EXIT_OK
from manip_planner.cli.random_bench import check_samples, load_bench_robot
from manip_planner.cli.reactive import NeoSettings, effective_limits, run_neo
from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError
from manip_planner.kinematics.ik import solve_position_ik
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.scenarios import SCENARIOS, Scenario
from manip_planner.solvers.batch import SolveOutcome

__all__ = [
    "run_paper",
    "plan_scenario",
    "ik_only",
    "random_problems",
    "equal_time_comparison",
    "NEO_GAINS",
    "parse_gains",
    "EQUAL_TIME_TARGET",
]

#: (position gain k_p 1/s, manipulability gain k_m) of the NEO-style controller runs.
NEO_GAINS = ((2.0, 0.3), (4.0, 0.3), (8.0, 0.3), (4.0, 1.0), (8.0, 1.0))
#: The plan's time-mean manipulability must be at least this multiple of the controller's.
EQUAL_TIME_TARGET = 1.05
#: The paper scenario's support interval (T = 2 s, N = 10), s: longer plans keep it in the second variant.
SUPPORT_INTERVAL = 0.2


def plan_scenario(robot: RobotModel, scenario: Scenario, use_singularity: bool, lambda_max: float, **config_changes):
    """Plan ``scenario`` with or without singularity factors; returns (planner, result)."""
    config = PlannerConfig().with_changes(**{**scenario.config, **config_changes})
    planner = Planner(robot, config, scenario.obstacles, lambda_max=lambda_max)
    request = PlanRequest(start_q=scenario.start, goal_position=scenario.goal, use_singularity=use_singularity)
    return planner, planner.plan(request, sample_dt=0.01)


def ik_only(planner: Planner, scenario: Scenario):
    """The IK-only baseline: the initialization itself (straight line in joint space to the
    damped least-squares IK solution of the goal found from the start), unoptimized."""
    problem = planner.prepare(PlanRequest(start_q=scenario.start, goal_position=scenario.goal, use_singularity=False))
    tg = planner.builder.build(problem.spec)
    outcome = SolveOutcome(
        values=problem.initial,
        graph=tg,
        iterations=0,
        hit_iteration_limit=False,
        final_error=float(tg.graph.error(problem.initial)),
        error_by_factor=tg.error_by_type(problem.initial),
        finite=True,
        solve_time_s=0.0,
    )
    return planner.make_result(problem.spec, outcome, problem.init_time_s, 0.01, method="ik-only")


def random_problems(robot: RobotModel, count: int, seed: int):
    """Random nearly singular starts (elbow straight, wrist nearly singular) and reachable goals.

    The goal is the tool position of a random configuration, accepted when it lies
    0.8-1.4 m from the start's tool position and the goal IK converges.
    """
    rng = np.random.default_rng(seed)
    data = robot.create_data()
    lim = robot.limits
    problems = []
    while len(problems) < count:
        q = rng.uniform(np.maximum(lim.lower, -np.pi), np.minimum(lim.upper, np.pi))
        q[2] = rng.uniform(-1e-3, 1e-3)  # elbow straight
        q[4] = rng.choice([-1, 1]) * rng.uniform(5e-4, 3e-3)  # wrist nearly singular
        q[1] = rng.uniform(-2.0, -0.6)
        p0 = robot.tool_position(data, q)
        if p0[2] < 0.2:
            continue
        qg = rng.uniform(np.maximum(lim.lower, -np.pi), np.minimum(lim.upper, np.pi))
        goal = robot.tool_position(data, qg)
        dist = np.linalg.norm(goal - p0)
        if not (0.8 <= dist <= 1.4) or goal[2] < 0.2:
            continue
        if not solve_position_ik(robot, data, goal, q).converged:
            continue
        problems.append((q, goal))
    return problems


def parse_gains(text) -> tuple:
    """``"KP:KM,KP:KM"`` -> ((kp, km), ...); None or "" = :data:`NEO_GAINS`. InvalidInputError otherwise."""
    if not text:
        return NEO_GAINS
    gains = []
    for item in str(text).split(","):
        try:
            kp, km = (float(v) for v in item.split(":"))
        except ValueError:
            raise InvalidInputError("--neo-gains", text, "expected KP:KM,KP:KM,... (e.g. 4:0.3,8:1)") from None
        NeoSettings(position_gain=kp, manipulability_gain=km)  # validates both
        gains.append((kp, km))
    return tuple(gains)


def _limits_cell(check) -> str:
    return "within" if check.within_limits else f"{check.violation.kind} exceeded"


def equal_time_comparison(robot: RobotModel, scenario: Scenario, lambda_max: float, gains=NEO_GAINS):
    """Run the NEO-style controller with each (k_p, k_m) of ``gains`` and plan with its arrival time.

    The plan uses the scenario's settings (N = 10 support intervals whatever the
    duration) and, when the arrival time is longer than N * 0.2 s, once more with the
    scenario's support interval of at most :data:`SUPPORT_INTERVAL` s (N grows with T).
    Both are checked by the one limit check against the same limits (``robot.limits``:
    position, speed and acceleration). The controller uses NEO's collision dampers
    on the planner's capsules (obstacles and self-collision pairs); its obstacle clearance
    is reported. Returns
    (pairs, Markdown lines); ``pairs`` holds ``(label, controller run, plan result with
    the scenario's N or None)`` per gain.
    """
    limits = robot.limits
    _, a_max = effective_limits(limits)
    lines = [
        "",
        f"### NEO-style QP controller vs plan at equal arrival time ({scenario.name}; same limits: "
        f"URDF speeds, accelerations {_fmt_limits(a_max)} rad/s^2)",
        "",
        "| k_p | k_m | arrival s | NEO mean lambda | plan N | plan mean lambda | plan / NEO | "
        "NEO min lambda t>=0.2T | plan min lambda t>=0.2T | NEO max speed, acc / limit | "
        "plan max speed, acc / limit | limit check NEO / plan | min clearance m NEO / plan | plan status | >= 1.05x |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    pairs = []
    base = PlannerConfig().with_changes(**scenario.config)
    base_planner = Planner(robot, base, scenario.obstacles, lambda_max=lambda_max)
    for kp, km in gains:
        run = run_neo(
            robot,
            scenario.start,
            scenario.goal,
            settings=NeoSettings(position_gain=kp, manipulability_gain=km),
            manipulability=base_planner.manipulability,
            collision=base_planner.checker,
            self_collision=base_planner.self_checker,
        )
        neo_check = check_samples(robot, limits, run.times, run.positions, run.velocities, run.accelerations)
        head = f"| {kp:g} | {km:g} | {_fmt(run.arrival_time_s, '.2f')} | {run.mean_manipulability:.4f} |"
        neo_cells = f"{run.max_speed_ratio:.2f}, {run.max_acceleration_ratio:.2f}"
        label = f"k_p {kp:g}, k_m {km:g}"
        if not run.arrived:
            pairs.append((label, run, None))
            lines.append(
                f"{head} - | - | - | {run.min_manipulability_after:.4f} | - | {neo_cells} | - | - | "
                f"{_fmt(run.min_clearance_m)} / - | not arrived | - |"
            )
            continue
        T = run.arrival_time_s
        supports = [base.n_support]
        dense = max(base.n_support, int(math.ceil(T / SUPPORT_INTERVAL - 1e-9)))
        if dense != base.n_support:
            supports.append(dense)
        for n_support in supports:
            planner = Planner(robot, base.with_changes(n_support=n_support), scenario.obstacles, lambda_max=lambda_max)
            request = PlanRequest(start_q=scenario.start, goal_position=scenario.goal, use_singularity=True, duration=T)
            result = planner.plan(request, sample_dt=0.01)
            if n_support == base.n_support:
                pairs.append((label, run, result))
            s = result.sampled
            plan_check = check_samples(
                robot, limits, s.times, s.positions, s.velocities, getattr(s, "accelerations", None)
            )
            after = s.times >= 0.2 * s.times[-1]
            ratio = result.mean_manipulability / run.mean_manipulability
            met = result.success and plan_check.within_limits and neo_check.within_limits and ratio >= EQUAL_TIME_TARGET
            lines.append(
                f"{head} {n_support} | {result.mean_manipulability:.4f} | {ratio:.3f} | "
                f"{run.min_manipulability_after:.4f} | {float(s.manipulability[after].min()):.4f} | {neo_cells} | "
                f"{plan_check.max_speed_ratio:.2f}, {plan_check.max_acceleration_ratio:.2f} | "
                f"{_limits_cell(neo_check)} / {_limits_cell(plan_check)} | "
                f"{_fmt(run.min_clearance_m)} / {_fmt(result.min_clearance_m)} | {result.status.value} | "
                f"{'yes' if met else 'no'} |"
            )
    return pairs, lines


def _fmt_limits(values) -> str:
    vals = sorted({float(v) for v in values})
    return "/".join(f"{v:g}" for v in vals)


def _fmt(x, spec=".4f"):
    return "-" if x is None else format(x, spec)


def _row(name: str, m: TrajectoryMetrics, lam_max: float) -> str:
    return (
        f"| {name} | {m.mean_lambda:.4f} ({m.mean_lambda / lam_max:.2f}) | {m.final_lambda:.4f} | "
        f"{m.min_lambda_after:.2e} | {m.singular_fraction:.2f} | {m.goal_error_m:.1e} | "
        f"{m.max_speed:.2f} ({m.max_speed_ratio:.2f}) | {m.max_acceleration_ratio:.2f} | {m.limit_check} | "
        f"{_fmt(m.min_clearance_m)} | {m.solve_time_s * 1e3:.0f} | {m.status} |"
    )


HEADER = (
    "| run | mean lambda (/lambda_max) | final lambda | min lambda t>=0.2T | time nearly singular | "
    "goal error m | max speed rad/s (/limit) | max acc / limit | limit check | min clearance m | solve ms | status |\n"
    "|---|---|---|---|---|---|---|---|---|---|---|---|"
)


def run_paper(args) -> int:
    """Run the experiments; prints Markdown tables, writes figures to ``args.out``."""
    from manip_planner.cli import plots

    gains = parse_gains(getattr(args, "neo_gains", None))
    robot = load_bench_robot("ur10")  # URDF limits with the shipped joint_limits (accelerations)
    lam_max = Planner(robot).lambda_max
    vlim = robot.limits.velocity
    lines: List[str] = [
        f"UR10, lambda_max = {lam_max:.4f}; nearly singular = lambda < {NEARLY_SINGULAR_FRACTION} lambda_max",
        "",
        "### Scenarios (N = 10, 4 interpolated, T = 2 s)",
        "",
        HEADER,
    ]
    results: Dict[str, Dict[str, object]] = {}
    ok = True
    for name, scenario in SCENARIOS.items():
        results[name] = {}
        ik = ik_only(
            Planner(robot, PlannerConfig().with_changes(**scenario.config), scenario.obstacles, lambda_max=lam_max),
            scenario,
        )
        m_ik = metrics_of(ik, vlim, scenario.start, robot.limits)
        m_ik = replace(m_ik, status="not optimized" if ik.success else ik.status.value)
        lines.append(_row(f"{name}: IK-only (initialization)", m_ik, lam_max))
        for label, use in (("GPMP2", False), ("singularity-aware", True)):
            planner, result = plan_scenario(robot, scenario, use, lam_max)
            m = metrics_of(result, vlim, scenario.start, robot.limits)
            results[name][label] = (planner, result, m)
            lines.append(_row(f"{name}: {label}", m, lam_max))
            ok = ok and result.success
        g = results[name]["GPMP2"][2]
        s = results[name]["singularity-aware"][2]
        lines.append(
            f"| {name}: ratio | {s.mean_lambda / g.mean_lambda:.1f}x | "
            f"{s.final_lambda / g.final_lambda:.1f}x | | | | | | | | | |"
        )
    # NEO-style QP controller at its own arrival times; the plan with that duration.
    neo_pairs, neo_lines = equal_time_comparison(robot, SCENARIOS["unconstrained"], lam_max, gains)
    lines += neo_lines
    _, table_lines = equal_time_comparison(robot, SCENARIOS["table"], lam_max, gains)
    lines += table_lines
    arrived = [run for _, run, _ in neo_pairs if run.arrived]
    reactive = max(arrived, key=lambda run: run.mean_manipulability) if arrived else None
    # Interpolation sweep.
    sweep = [int(v) for v in args.interp_sweep.split(",") if v.strip()]
    lines += [
        "",
        "### Interpolated states per interval (singularity-aware; mean lambda, solve ms)",
        "",
        "| scenario | " + " | ".join(f"interp {k}" for k in sweep) + " |",
        "|---|" + "---|" * len(sweep),
    ]
    sweep_data: Dict[str, List[float]] = {}
    for name, scenario in SCENARIOS.items():
        cells, means = [], []
        for k in sweep:
            _, result = plan_scenario(robot, scenario, True, lam_max, n_interp=k)
            means.append(result.mean_manipulability)
            cells.append(
                f"{result.mean_manipulability:.4f} ({result.solve_time_s * 1e3:.0f} ms, {result.status.value})"
            )
        sweep_data[name] = means
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    # Random problems not tuned on.
    if args.random > 0:
        t0 = time.perf_counter()
        rows = []
        for q0, goal in random_problems(robot, args.random, args.seed):
            sc = Scenario(
                name="random",
                start_q=tuple(q0),
                goal_position=tuple(goal),
                config=dict(SCENARIOS["unconstrained"].config),
            )
            _, rg = plan_scenario(robot, sc, False, lam_max)
            _, rs = plan_scenario(robot, sc, True, lam_max)
            mg, ms = metrics_of(rg, vlim, q0), metrics_of(rs, vlim, q0)
            rows.append(
                (
                    ms.mean_lambda / max(mg.mean_lambda, 1e-12),
                    ms.mean_lambda / lam_max,
                    ms.final_lambda / lam_max,
                    ms.min_lambda_after / lam_max,
                    ms.goal_error_m,
                    ms.max_speed_ratio,
                    rs.success,
                    rg.success,
                    ms.solve_time_s,
                )
            )
        a = np.array(rows, dtype=float)
        q = lambda col: np.percentile(a[:, col], [0, 50, 100])  # noqa: E731
        lines += [
            "",
            f"### {len(rows)} random nearly singular problems (seed {args.seed}; min / median / max)",
            "",
            "| figure | min | median | max |",
            "|---|---|---|---|",
        ]
        for label, col, fmt in (
            ("mean lambda ratio vs GPMP2", 0, ".1f"),
            ("mean lambda / lambda_max", 1, ".2f"),
            ("final lambda / lambda_max", 2, ".2f"),
            ("min lambda t>=0.2T / lambda_max", 3, ".2f"),
            ("goal error m", 4, ".1e"),
            ("max speed / limit", 5, ".2f"),
            ("solve time s", 8, ".3f"),
        ):
            lo, med, hi = q(col)
            lines.append(f"| {label} | {lo:{fmt}} | {med:{fmt}} | {hi:{fmt}} |")
        lines.append(
            f"| successes (singularity-aware / GPMP2) | {int(a[:, 6].sum())}/{len(rows)} | "
            f"{int(a[:, 7].sum())}/{len(rows)} | |"
        )
        lines.append(f"(random set took {time.perf_counter() - t0:.1f} s)")
    text = "\n".join(lines)
    print(text)
    if args.markdown:
        with open(args.markdown, "w", encoding="utf-8") as fh:
            fh.write(text + "\n")
    os.makedirs(args.out, exist_ok=True)
    written = plots.paper_figures(robot, results, sweep, sweep_data, reactive, args.out)
    written.append(plots.equal_time_figure(neo_pairs, args.out))
    print("\nfigures: " + ", ".join(written))
    return EXIT_OK if ok else EXIT_FAILURE
