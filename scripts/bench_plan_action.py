#!/usr/bin/env python3
"""Figures of the PlanTrajectory action and of pose goals in link frames (UR10).

1. Cancel latency: an action server (``PlanActionServer``, planning with a real Planner on
   the table scenario) and a client in one process; each goal is canceled after a random
   number of feedback messages. Reported: cancel callback -> planning stopped (the
   planner's cooperative stop), and client sends the cancel -> client holds the CANCELED
   result (both ends of the ROS round trip), p50 / p95 / max.
2. Pose goals in link frames: random goals "move by up to 10 cm and turn by up to 0.4 rad
   in the frame of link L at the start configuration" for random starts, planned with the
   default goal sigmas and with tighter ones; reported: the worst final position and
   orientation errors of successful plans and the success count.

Usage: ``.venv/bin/python scripts/bench_plan_action.py [--cancels 20] [--goals 20]``
"""

from __future__ import annotations

import argparse
import os
import threading
import time

import numpy as np
import pinocchio as pin


def _percentiles(values):
    a = np.asarray(values, dtype=float) * 1e3
    return f"p50 {np.percentile(a, 50):.1f} ms, p95 {np.percentile(a, 95):.1f} ms, max {a.max():.1f} ms"


def bench_cancel(n: int, seed: int) -> None:
    import rclpy
    from action_msgs.msg import GoalStatus
    from rclpy.action import ActionClient
    from rclpy.executors import SingleThreadedExecutor

    from manip_planner.config import PlannerConfig
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.msg_adapters.joint_state import arrays_to_joint_state
    from manip_planner.msg_adapters.plan_service import fill_response
    from manip_planner.msg_adapters.trajectory import sampled_to_joint_trajectory
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest
    from manip_planner.ros.plan_action import PlanActionServer
    from manip_planner.scenarios import TABLE
    from manip_planner.solvers.progress import monitoring
    from manip_planner_msgs.action import PlanTrajectory

    robot = RobotModel.ur10()
    planner = Planner(robot, PlannerConfig().with_changes(**TABLE.config), TABLE.obstacles)

    def plan(job):
        request = PlanRequest(start_q=TABLE.start, goal_position=TABLE.goal_position, duration=2.0)
        with monitoring(job.monitor(planner)):
            result = planner.plan(request)
        return fill_response(PlanTrajectory.Result(), result, sampled_to_joint_trajectory(result.sampled), 0.0)

    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    context = rclpy.Context()
    rclpy.init(context=context)
    server_node = rclpy.create_node("bench_plan_action_server", context=context)
    server = PlanActionServer(server_node, plan)
    server_exec = SingleThreadedExecutor(context=context)
    server_exec.add_node(server_node)
    spinner = threading.Thread(target=server_exec.spin, daemon=True)
    spinner.start()
    client_node = rclpy.create_node("bench_plan_action_client", context=context)
    client = ActionClient(client_node, PlanTrajectory, "/bench_plan_action_server/plan_trajectory")
    client_exec = SingleThreadedExecutor(context=context)
    client_exec.add_node(client_node)
    client.wait_for_server(timeout_sec=10.0)

    def spin_until(predicate, timeout=30.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end and not predicate():
            client_exec.spin_once(timeout_sec=0.002)
        return predicate()

    rng = np.random.default_rng(seed)
    goal = PlanTrajectory.Goal()
    goal.start = arrays_to_joint_state(robot.joint_names, TABLE.start)
    goal.goal.header.frame_id = robot.base_frame
    goal.goal.pose.position.x, goal.goal.pose.position.y, goal.goal.pose.position.z = TABLE.goal_position
    goal.duration = 2.0
    stop_s, round_trip_s, iterations = [], [], []
    for _ in range(n):
        feedback = []
        sent = client.send_goal_async(goal, feedback_callback=lambda m, fb=feedback: fb.append(m.feedback))
        spin_until(sent.done)
        handle = sent.result()
        result_future = handle.get_result_async()
        wait_for = int(rng.integers(1, 8))
        spin_until(lambda fb=feedback, k=wait_for, rf=result_future: len(fb) >= k or rf.done())
        if result_future.done():
            continue  # finished before the cancel point
        t0 = time.perf_counter()
        handle.cancel_goal_async()
        spin_until(result_future.done)
        t1 = time.perf_counter()
        if result_future.result().status != GoalStatus.STATUS_CANCELED:
            continue
        spin_until(lambda: server.last_job is not None and server.last_job.stop_requested_perf is not None)
        job = server.last_job
        stop_s.append(job.stop_latency_s)
        round_trip_s.append(t1 - t0)
        iterations.append(feedback[-1].iteration if feedback else 0)
    print(f"## Cancel latency ({len(stop_s)} canceled goals of {n}, table scenario, canceled after 1-7 iterations)")
    print()
    print("| figure | value |")
    print("|---|---|")
    print(f"| cancel callback -> planning stopped | {_percentiles(stop_s)} |")
    print(f"| client sends cancel -> client has the CANCELED result | {_percentiles(round_trip_s)} |")
    print()
    server.destroy()
    client_node.destroy_node()
    server_exec.shutdown(timeout_sec=1.0)
    spinner.join(timeout=2.0)
    server_node.destroy_node()
    rclpy.shutdown(context=context)


def bench_pose_goals(n: int, seed: int) -> None:
    from manip_planner.config import PlannerConfig
    from manip_planner.kinematics.frames import GoalFrames
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest

    robot = RobotModel.ur10()
    frames = GoalFrames(robot)
    data = robot.create_data()
    links = ["tool0", "wrist_3_link", "wrist_1_link", "forearm_link", "base"]
    rng = np.random.default_rng(seed)
    problems = []
    while len(problems) < n:
        q0 = robot.random_configuration(rng) * 0.5  # away from the joint limits
        link = links[len(problems) % len(links)]
        p_f = rng.uniform(-0.1, 0.1, 3)
        R_f = pin.exp3(rng.uniform(-0.4, 0.4, 3))
        if link not in ("tool0", "wrist_3_link"):  # a point near the tool, given in that link's frame
            bMf = frames.bMframe(link, q=q0)
            bMtool = robot.tool_placement(data, q0)
            p_f = bMf.rotation.T @ (bMtool.translation - bMf.translation) + p_f
            R_f = bMf.rotation.T @ bMtool.rotation @ R_f
        p_b, R_b = frames.to_base(link, p_f, R_f, q=q0)
        problems.append((q0, link, p_b, R_b))
    print(f"## Pose goals in link frames ({n} random problems: links {links}, moves <= 10 cm, turns <= 0.4 rad)")
    print()
    print("| goal sigmas (m, rad) | successes | max position error m | max orientation error rad | median solve s |")
    print("|---|---|---|---|---|")
    for sigmas in ((1e-4, 1e-3), (1e-5, 1e-5)):
        planner = Planner(robot, PlannerConfig(sigma_goal=sigmas[0], sigma_goal_orientation=sigmas[1]))
        pos, rot, times, ok = [], [], [], 0
        for q0, _link, p_b, R_b in problems:
            try:
                result = planner.plan(PlanRequest(start_q=q0, goal_position=p_b, goal_rotation=R_b, duration=0.0))
            except Exception:  # noqa: BLE001 - an unreachable goal or a start out of limits counts as a failure
                continue
            times.append(result.total_time_s)
            if not result.success:
                continue
            ok += 1
            bM = robot.tool_placement(data, result.trajectory.positions[-1])
            pos.append(np.linalg.norm(bM.translation - p_b))
            rot.append(np.linalg.norm(pin.log3(R_b.T @ bM.rotation)))
        label = f"{sigmas[0]:g}, {sigmas[1]:g}" + (" (default)" if sigmas == (1e-4, 1e-3) else "")
        print(
            f"| {label} | {ok}/{n} | {max(pos, default=float('nan')):.2e} | {max(rot, default=float('nan')):.2e} "
            f"| {np.median(times):.3f} |"
        )
    print()


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cancels", type=int, default=20)
    parser.add_argument("--goals", type=int, default=20)
    parser.add_argument("--seed", type=int, default=7)
    args = parser.parse_args(argv)
    if args.cancels > 0:
        bench_cancel(args.cancels, args.seed)
    if args.goals > 0:
        bench_pose_goals(args.goals, args.seed)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
