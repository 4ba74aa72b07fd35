"""Generalization sweep over the other arms of example-robot-data (manip_planner/cli/arm_sweep.py).

    .venv/bin/python scripts/arm_sweep.py [--problems 4] [--seed 0] [--arms ur3,kinova_j2s6s200] [--cli]

Prints one Markdown table row per arm, then the tracebacks of any crash. ``--cli`` also
plans once per arm through ``manip-plan plan --robot FILE --base FRAME --tool FRAME``.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))

from manip_planner.cli.arm_sweep import ARMS, arm_urdf_path, load_arm, sweep_arm, table  # noqa: E402


def _cli_row(spec) -> str:
    """One ``manip-plan plan`` run with a start and goal of the arm, and one with a bad tool frame."""
    import numpy as np

    robot = load_arm(spec)
    data = robot.create_data()
    rng = np.random.default_rng(1)
    q0 = rng.uniform(robot.limits.lower + 0.1, robot.limits.upper - 0.1)
    goal = robot.tool_position(data, rng.uniform(robot.limits.lower + 0.1, robot.limits.upper - 0.1))
    base = [sys.executable, "-m", "manip_planner.cli.main", "plan", "--robot", arm_urdf_path(spec), "--base", spec.base]
    cmd = base + [
        "--tool",
        spec.tool,
        "--start",
        ",".join(f"{x:.6f}" for x in q0),
        "--goal",
        ",".join(f"{x:.6f}" for x in goal),
        "--json",
    ]
    if robot.n_dof < 6:
        cmd += ["--config", _translation_config()]
    t0 = time.perf_counter()
    run = subprocess.run(cmd, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    status = _field(run, "status")
    shown = f"{run.returncode} ({status})"
    if status == "duration_infeasible":  # the default 2 s is too short for the arm: as the sweep, --duration auto
        run_auto = subprocess.run(cmd + ["--duration", "auto"], capture_output=True, text=True)
        shown += f"; --duration auto: {run_auto.returncode} ({_field(run_auto, 'status')})"
    bad_cmd = base + ["--tool", "no_such_frame", "--start", "0", "--goal", "0,0,0", "--json"]
    bad = subprocess.run(bad_cmd, capture_output=True, text=True)
    tb = "Traceback" in run.stderr or "Traceback" in bad.stderr
    bad_shown = f"{bad.returncode} ({_field(bad, 'error_code')})"
    return f"| {spec.name} | {shown} | {wall:.2f} | {bad_shown} | {'YES' if tb else 'no'} |"


def _field(run, key: str) -> str:
    """A field of the JSON object a ``manip-plan plan --json`` run printed (its output start otherwise)."""
    text = run.stdout.strip()
    return str(json.loads(text).get(key)) if text.startswith("{") else repr(text[:60])


def _translation_config() -> str:
    path = os.path.join("/tmp", f"arm_sweep_translation_{os.getpid()}.yaml")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("manipulability: translation\n")
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--problems", type=int, default=4)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--arms", default=",".join(ARMS))
    parser.add_argument("--cli", action="store_true", help="also plan once per arm through manip-plan plan")
    args = parser.parse_args(argv)
    names = [n.strip() for n in args.arms.split(",") if n.strip()]
    unknown = [n for n in names if n not in ARMS]
    if unknown:
        parser.error(f"unknown arms {unknown}; known: {list(ARMS)}")
    outcomes = []
    for name in names:
        outcomes.append(sweep_arm(ARMS[name], problems=args.problems, seed=args.seed))
        print(f"[sweep] {name}: {outcomes[-1].wall_s:.1f} s", file=sys.stderr, flush=True)
    print(table(outcomes))
    for o in outcomes:
        for crash in o.crashes:
            print(f"--- crash on {o.name}: {crash}")
    if args.cli:
        print("| arm | manip-plan plan exit (status) | process s | bad --tool exit (error_code) | traceback |")
        print("|---|---|---|---|---|")
        for name in names:
            print(_cli_row(ARMS[name]), flush=True)
    return 1 if any(o.crashes for o in outcomes) else 0


if __name__ == "__main__":
    sys.exit(main())
