#!/usr/bin/env python3
"""The planner node following a moving goal: per-update replan latency and the arm's tracking error.

``.venv/bin/python scripts/moving_goal_demo.py [--seconds 8] [--rate 20] [--speed 0.15] [--radius 0.1]
[--plan-duration S] [--joint-limits FILE] [--domain-id N] [--json]``

Starts ``sim_arm`` and ``planner_node`` as processes (through the ament index, as
``ros2 run`` does; build first with ``bash scripts/setup_env.sh``) on a private
ROS_DOMAIN_ID. A probe node in this process first sends the tool's start position as a
goal, then moves the goal along a horizontal circle through it at ``--speed`` m/s,
publishing it on ``/goal_point`` ``--rate`` times per second for ``--seconds`` s, while the
node replans on the executing trajectory (iSAM2, or a batch plan when it cannot) and
``sim_arm`` executes what it publishes. Measured:

* **replan latency** per plan the node made for these goals: goal received -> trajectory
  published, from the node's own diagnostics record of each plan
  (``published_ns - goal_received_ns``), by method (``isam2``, ``batch-lm``, ...), p50 /
  p95 / max (target: p95 <= 20 ms), and how many goals were superseded before they could
  be planned (the node plans the newest goal only);
* **tracking error**: distance of the tool (forward kinematics of ``/joint_states``) to
  the goal being published at that time, mean / p95 / max, and that of an arm standing still
  at its start for comparison.

``--json`` prints one JSON object with the figures as the last line.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "scripts"))
sys.path.insert(0, str(REPO))

from bench_node import START, Probe, percentile  # noqa: E402


class TrackingProbe(Probe):
    """The benchmark probe, keeping every joint state (receive time, positions)."""

    def __init__(self, domain: int):
        self.js_history = []
        super().__init__(domain)

    def _on_js(self, msg):
        with self.lock:
            self.js = msg
            self.js_history.append((time.perf_counter(), list(msg.name), np.array(msg.position, dtype=float)))


def circle(p0: np.ndarray, radius: float, speed: float, t: float) -> np.ndarray:
    """A horizontal circle through ``p0`` (centre ``p0 - radius x``) at ``speed`` m/s, m."""
    a = speed * t / radius
    return p0 + radius * np.array([np.cos(a) - 1.0, np.sin(a), 0.0])


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seconds", type=float, default=8.0, help="how long the goal moves, s")
    p.add_argument("--rate", type=float, default=20.0, help="goal messages per second")
    p.add_argument("--speed", type=float, default=0.15, help="goal speed, m/s (0.1-0.3 in the benchmark)")
    p.add_argument("--radius", type=float, default=0.1, help="radius of the goal's circle, m")
    p.add_argument("--joint-limits", default="", help="joint_limits file of both nodes (default: the shipped one)")
    p.add_argument(
        "--plan-duration",
        type=float,
        default=None,
        help="the node's trajectory duration, s (default: its configured one)",
    )
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--json", action="store_true", help="print the figures as one JSON object (last line)")
    args = p.parse_args(argv)
    if not (args.seconds > 0 and args.rate > 0 and args.speed > 0 and args.radius > 0):
        p.error("--seconds, --rate, --speed and --radius must be positive")

    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.ros.demo import child_environment, find_package_prefix, start_executable

    robot = RobotModel.ur10()
    data = robot.create_data()
    p0 = robot.tool_position(data, np.array(START))
    domain = args.domain_id or (os.getpid() % 100) + 1
    prefix = find_package_prefix()
    env = child_environment(prefix, domain)
    out = Path(tempfile.mkdtemp(prefix="moving_goal_demo_"))
    start = "[" + ", ".join(repr(v) for v in START) + "]"
    limits = ["-p", f"joint_limits:={args.joint_limits}"] if args.joint_limits else []
    sim = start_executable(prefix, "sim_arm", ["-p", f"initial_positions:={start}"] + limits, env, out / "sim_arm.log")
    duration = ["-p", f"duration:={float(args.plan_duration)}"] if args.plan_duration is not None else []
    planner = start_executable(
        prefix,
        "planner_node",
        ["-p", f"log_directory:={out / 'logs'}"] + limits + duration,
        env,
        out / "planner_node.log",
    )
    probe = None
    try:
        probe = TrackingProbe(domain)
        ready = probe.wait(
            lambda: (
                probe.client.service_is_ready() and probe.js is not None and probe.goal_pub.get_subscription_count()
            ),
            60.0,
        )
        if not (ready and probe.wait_planner_has_joint_states()):
            print(f"nodes did not come up; logs in {out}", file=sys.stderr)
            return 1
        print(f"planner_node pid {planner.pid}, ROS_DOMAIN_ID {domain}, logs in {out}")
        first = tuple(round(float(v), 6) for v in p0)
        probe.publish_goal(first)  # a plan to where the tool is: the first one pays for the caches
        if not probe.wait(lambda: probe.diag_for(first) is not None, 60.0):
            print("no plan for the start goal", file=sys.stderr)
            return 1
        with probe.lock:
            n_diag, n_js = len(probe.diagnostics), len(probe.js_history)
        sent = []  # (perf time, goal)
        period = 1.0 / args.rate
        t0 = time.perf_counter()
        for i in range(int(round(args.seconds * args.rate)) + 1):
            t_due = t0 + i * period
            time.sleep(max(0.0, t_due - time.perf_counter()))
            goal = tuple(round(float(v), 6) for v in circle(p0, args.radius, args.speed, i * period))
            sent.append((probe.publish_goal(goal), goal))
        t_end = time.perf_counter()
        time.sleep(1.0)  # the last plans and their diagnostics
        with probe.lock:
            diags = [d for _, d in probe.diagnostics[n_diag:] if d.get("source") == "topic"]
            js = probe.js_history[n_js:]
    finally:
        if probe is not None:
            probe.close()
        from manip_planner.ros.demo import _stop

        for proc in (planner, sim):
            _stop(proc)

    goals = {g for _, g in sent}
    mine = [d for d in diags if (d.get("goal_x"), d.get("goal_y"), d.get("goal_z")) in goals]
    by_method = {}
    for d in mine:
        if d.get("error_code") or d.get("published_ns") in (None, ""):
            key = f"failed ({d.get('error_code') or 'not published'})"
            by_method.setdefault(key, [])
            continue
        latency = (int(d["published_ns"]) - int(d["goal_received_ns"])) * 1e-9
        by_method.setdefault(str(d.get("method")), []).append((latency, float(d["planning_time_s"])))

    # tracking: tool position from each joint state against the goal published last before it
    names = robot.joint_names
    send_times = np.array([t for t, _ in sent])
    goal_arr = np.array([g for _, g in sent])
    errors, still, moved = [], [], []
    for t, js_names, pos in js:
        if t < send_times[0] or t > t_end:
            continue
        index = {n: i for i, n in enumerate(js_names)}
        if not all(n in index for n in names):
            continue
        q = np.array([pos[index[n]] for n in names])
        tool = robot.tool_position(data, q)
        goal = goal_arr[max(0, int(np.searchsorted(send_times, t, side="right")) - 1)]
        errors.append(float(np.linalg.norm(tool - goal)))
        still.append(float(np.linalg.norm(p0 - goal)))
        moved.append(float(np.linalg.norm(tool - p0)))
    errors, still = np.array(errors), np.array(still)

    print(
        f"\nmoving goal: circle r = {args.radius} m at {args.speed} m/s, {len(sent)} goals at {args.rate:g} Hz "
        f"over {args.seconds:g} s; {len(mine)} plans made for them "
        f"({len(sent) - len(mine)} goals superseded before planning)"
    )
    print("\n| plans by | count | goal received -> trajectory published p50 / p95 / max (ms) | planner p50 (ms) |")
    print("|---|---|---|---|")
    for method, rows in sorted(by_method.items()):
        if not rows:
            print(f"| {method} | - | - | - |")
            continue
        lat = [r[0] for r in rows]
        print(
            f"| {method} | {len(rows)} | {1e3 * percentile(lat, 50):.1f} / {1e3 * percentile(lat, 95):.1f} / "
            f"{1e3 * max(lat):.1f} | {1e3 * percentile([r[1] for r in rows], 50):.1f} |"
        )
    if errors.size:
        print(
            f"\ntracking error over {errors.size} joint states: mean {1e3 * errors.mean():.1f} mm, p95 "
            f"{1e3 * percentile(errors, 95):.1f} mm, max {1e3 * errors.max():.1f} mm (an arm standing still: "
            f"mean {1e3 * still.mean():.1f} mm); the tool moved up to {1e3 * max(moved):.0f} mm from its start"
        )
    all_lat = [r[0] for rows in by_method.values() for r in rows]
    summary = {
        "goals_sent": len(sent),
        "plans": len(mine),
        "plans_by_method": {m: len(rows) for m, rows in by_method.items()},
        "latency_p50_s": percentile(all_lat, 50),
        "latency_p95_s": percentile(all_lat, 95),
        "isam2_latency_p95_s": percentile([r[0] for r in by_method.get("isam2", [])], 95),
        "joint_states": int(errors.size),
        "tracking_error_mean_m": float(errors.mean()) if errors.size else None,
        "tracking_error_max_m": float(errors.max()) if errors.size else None,
        "standing_still_error_mean_m": float(still.mean()) if still.size else None,
        "tool_moved_max_m": float(max(moved)) if moved else None,
        "logs": str(out),
    }
    if args.json:
        print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
