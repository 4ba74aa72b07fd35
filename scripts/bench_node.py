#!/usr/bin/env python3
"""Benchmarks of the planner node (issue 3 targets); prints the figures.

``.venv/bin/python scripts/bench_node.py [--goals 20] [--replans 8] [--flood-seconds 10] [--flood-rate 200]
[--service-period 0.25] [--joint-limits FILE] [--worker-only] [--flood-only] [--prefix DIR] [--no-run-log]
[--raw FILE]``

Starts ``sim_arm`` and ``planner_node`` as processes (through the ament index, as
``ros2 run`` does; build first with ``bash scripts/setup_env.sh``) on a private
ROS_DOMAIN_ID and measures, from a probe node in this process:

0. **planning worker** (in this process, no ROS): the overhead of planning in a worker
   process (round trip minus the worker's own time, and against calling the Planner
   directly, side by side) and the time to replace a hung worker (deadline missed ->
   killed -> a new worker answers);
1. **node overhead**: goal published -> trajectory received, minus the planner's own
   time reported by the node (``planning_time_s`` of the diagnostics record), p50/p95,
   for batch plans (replanning off) and for iSAM2 replans;
2. **iSAM2 replanning**: goals moved by 2 cm while the arm executes: the share of them
   planned by the iSAM2 path (the others fall back to a batch plan, with the reason)
   and its time against the batch plans';
3. **goal flood**: goals at ``--flood-rate`` Hz for ``--flood-seconds`` s while the
   ``~/plan`` service is called every ``--service-period`` s: service response time minus
   its own planning time (target: p95 <= 20 ms), its planning time against the same calls
   without the flood, the node's resident memory before and after, and whether the last
   goal got a plan, the node process's CPU, and where the service's time goes (client, callback,
   before the plan, the worker round trip, after the plan, back to the client: the node resuming
   the request, sending the response, its delivery). The service client is on a node and
   executor of its own in this probe (its answers do not queue behind the trajectories,
   diagnostics and joint states the probe receives); ``--raw`` appends each call's parts to a
   file (JSON lines) to pool interleaved runs;
4. **post-processing** (in this process, no ROS graph): the node's work on a result before and
   now, side by side (see :func:`bench_post`).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

START = [0.0, -1.3, 1.4, -1.6, -1.57, 0.0]


def rss_mib(pid: int) -> float:
    """Resident set size of a process, MiB (from /proc)."""
    with open(f"/proc/{pid}/status", encoding="utf-8") as fh:
        for line in fh:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    return float("nan")


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far, s (from /proc)."""
    with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def percentile(values, p) -> float:
    return float(np.percentile(np.asarray(values, dtype=float), p)) if len(values) else float("nan")


class Probe:
    """The benchmark's node: publishes goals, records trajectories and diagnostics."""

    def __init__(self, domain: int):
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from geometry_msgs.msg import PointStamped
        from rcl_interfaces.srv import SetParameters
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import qos_profile_sensor_data
        from sensor_msgs.msg import JointState
        from trajectory_msgs.msg import JointTrajectory

        from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
        from manip_planner_msgs.srv import PlanTrajectory

        self.context = rclpy.Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node("bench_probe", context=self.context)
        self.lock = threading.Lock()
        self.trajectories = []  # (perf time, msg)
        self.diagnostics = []  # (perf time, dict)
        self.js = None
        self._to_dicts = diagnostics_to_dicts
        self.node.create_subscription(
            JointTrajectory, "/joint_trajectory_controller/joint_trajectory", self._on_traj, 10
        )
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self._on_diag, 100)
        self.node.create_subscription(JointState, "/joint_states", self._on_js, qos_profile_sensor_data)
        self.goal_pub = self.node.create_publisher(PointStamped, "/goal_point", 100)
        # the service client on a node and executor of its own, as a client that only calls the
        # service would be: its answers never queue behind this probe's trajectories, diagnostics
        # and joint states
        self.client_node = rclpy.create_node("bench_probe_client", context=self.context)
        self.client = self.client_node.create_client(PlanTrajectory, "/planner_node/plan")
        self.params = self.node.create_client(SetParameters, "/planner_node/set_parameters")
        self.PlanTrajectory = PlanTrajectory
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        import gc

        gc.freeze()  # as the node does: no full collector passes over the start-up objects
        self.thread = threading.Thread(target=self.executor.spin, daemon=True)
        self.thread.start()
        self.client_executor = SingleThreadedExecutor(context=self.context)
        self.client_executor.add_node(self.client_node)
        self.client_thread = threading.Thread(target=self.client_executor.spin, daemon=True)
        self.client_thread.start()

    def _on_traj(self, msg):
        with self.lock:
            self.trajectories.append((time.perf_counter(), msg, time.time_ns()))

    def _on_diag(self, msg):
        t = time.perf_counter()
        with self.lock:
            self.diagnostics.extend((t, d) for d in self._to_dicts(msg))

    def _on_js(self, msg):
        with self.lock:
            self.js = msg

    def publish_goal(self, goal) -> float:
        from geometry_msgs.msg import PointStamped

        msg = PointStamped()  # built by hand: the recordings also send invalid goals
        msg.header.frame_id = "base_link"
        msg.header.stamp = self.node.get_clock().now().to_msg()
        msg.point.x, msg.point.y, msg.point.z = (float(v) for v in goal)
        t = time.perf_counter()
        self.goal_pub.publish(msg)
        return t

    def wait(self, predicate, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if predicate():
                    return True
            time.sleep(0.002)
        return False

    def diag_for(self, goal, source="topic"):
        for t, d in self.diagnostics:
            if d.get("source") == source and (d.get("goal_x"), d.get("goal_y"), d.get("goal_z")) == tuple(goal):
                return t, d
        return None

    def set_parameter(self, name: str, value) -> bool:
        from rclpy.parameter import Parameter

        request = self.params.srv_type.Request()
        request.parameters = [Parameter(name, value=value).to_parameter_msg()]
        future = self.params.call_async(request)
        deadline = time.monotonic() + 5.0
        while not future.done() and time.monotonic() < deadline:
            time.sleep(0.005)
        return bool(future.done() and future.result().results[0].successful)

    def call_service(self, goal, timeout: float = 30.0, duration: float = 2.0):
        from manip_planner.msg_adapters.goal import goal_to_point_stamped

        request = self.PlanTrajectory.Request()
        request.goal = goal_to_point_stamped(goal, "base_link")
        request.duration = float(duration)  # the configured default (0 = the shortest feasible)
        done = {}
        answered = threading.Event()  # waited on, not polled: this thread takes no GIL from the executor

        def on_done(_future):
            done.setdefault("t", time.perf_counter())
            answered.set()

        self.last_call_ns = time.time_ns()  # the node's clock is the system clock: request -> callback
        t0 = time.perf_counter()
        future = self.client.call_async(request)
        future.add_done_callback(on_done)
        if not answered.wait(timeout):
            return None, None
        return done["t"] - t0, future.result()

    def wait_planner_has_joint_states(self, timeout: float = 30.0) -> bool:
        """Until planner_node answers with something else than ``no_joint_state``.

        An unreachable goal is refused right after the joint state is read, without planning.
        """
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            _, response = self.call_service((100.0, 0.0, 0.0), timeout=10.0)
            if response is not None and response.error_code != "no_joint_state":
                return True
            time.sleep(0.1)
        return False

    def close(self):
        import rclpy

        self.executor.shutdown()
        self.client_executor.shutdown()
        self.node.destroy_node()
        self.client_node.destroy_node()
        rclpy.try_shutdown(context=self.context)


def fmt_ms(values) -> str:
    """p50 / p95 in ms of the finite values (a part a node does not report is nan), with their count if fewer."""
    v = np.asarray(values, dtype=float)
    v = v[np.isfinite(v)]
    if not v.size:
        return "n/a"
    missing = len(values) - v.size
    return f"{1e3 * np.percentile(v, 50):.1f} / {1e3 * np.percentile(v, 95):.1f}" + (
        f" ({v.size} calls)" if missing else ""
    )


#: The parts of a service call, in order (see :func:`breakdown`).
SERVICE_PARTS = {
    "total": "call -> answer in this probe",
    "overhead": "total minus the response's planning_time (the target)",
    "to_callback": "call -> the node's service callback (DDS, the executor taking the request)",
    "before_plan": "callback -> request sent to the planning worker (pool thread, inputs)",
    "planning": "the response's planning_time (the worker round trip)",
    "worker_ipc": "planning minus the worker's own time (pipe, pickling)",
    "after_plan": "plan back -> response ready (limit check, message, response)",
    "to_client": "response ready -> answer in this probe (executor resuming the callback, serializing, DDS)",
    "resume": "of to_client: response ready -> the node's executor resumed the service callback",
    "send": "of to_client: resumed -> response handed to the middleware (serializing, writing)",
    "delivery": "of to_client: response sent -> answer in this probe (DDS, the probe's executor)",
}


def breakdown(probe, rows) -> dict:
    """Per-part times (s) of service calls ``(dt, planning_time, ok, code, goal, call_ns)`` from their
    diagnostics records (:data:`SERVICE_PARTS`); {} when the records lack the fields."""
    parts = {k: [] for k in SERVICE_PARTS}
    with probe.lock:
        records = {
            (d.get("goal_x"), d.get("goal_y"), d.get("goal_z")): d
            for _, d in probe.diagnostics
            if d.get("source") == "service"
        }
    for dt, planning, _ok, _code, goal, call_ns in rows:
        d = records.get(tuple(goal))
        if d is None or d.get("worker_time_s") is None or d.get("queued_s") is None:
            continue
        callback_ns = d["goal_received_ns"] - int(round(d["queued_s"] * 1e9))
        to_callback = (callback_ns - call_ns) * 1e-9
        values = {
            "total": dt,
            "overhead": dt - planning,
            "to_callback": to_callback,
            "before_plan": d["queued_s"] + d.get("pre_plan_s", float("nan")),  # nan: a node without the field
            "planning": planning,
            "worker_ipc": planning - d["worker_time_s"],
            "after_plan": d.get("post_plan_s", float("nan")),
            "to_client": dt - to_callback - d["in_node_s"],
            "resume": d.get("resumed_s", float("nan")),
            "send": d.get("sent_s", float("nan")) - d.get("resumed_s", float("nan")),
            "delivery": dt - to_callback - d["in_node_s"] - d.get("sent_s", float("nan")),
        }
        for k, v in values.items():
            parts[k].append(v)
    return parts if parts["total"] else {}


def goal_set(n: int, seed: int, spread: float = 0.35):
    """Reachable goals: tool positions of configurations near START (rad)."""
    from manip_planner.kinematics.robot_model import RobotModel

    robot = RobotModel.ur10()
    data = robot.create_data()
    rng = np.random.default_rng(seed)
    goals = []
    while len(goals) < n:
        q = np.array(START) + rng.uniform(-spread, spread, 6)
        goals.append(tuple(float(round(v, 4)) for v in robot.tool_position(data, q)))
    return goals


def bench_worker(n_plans: int = 20, n_restarts: int = 5) -> None:
    """Section 0: worker overhead and restart time (see the module docstring)."""
    from manip_planner.collision.capsules import derive_link_capsules
    from manip_planner.config import PlannerConfig
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest
    from manip_planner.ros.plan_worker import PlanningTimeoutError, PlanWorker, spec_of

    robot = RobotModel.ur10()
    config = PlannerConfig()
    capsules = derive_link_capsules(robot)
    spec = spec_of(robot, config, (), capsules)
    hang = (0.81, 0.41, 0.31)
    t0 = time.perf_counter()
    worker = PlanWorker("bench", fault=f"hold_gil@{hang[0]},{hang[1]},{hang[2]}")
    worker.start(wait=60.0)
    first_start = time.perf_counter() - t0
    direct = Planner(robot, config, capsules=capsules)
    goals = goal_set(n_plans, seed=3)
    round_trip, inside, overhead, direct_times = [], [], [], []
    worker.plan("k", spec, PlanRequest(start_q=START, goal_position=goals[0]), 0.01, False, time.monotonic() + 30)
    for goal in goals:  # interleaved: worker and direct calls see the same machine load
        request = PlanRequest(start_q=START, goal_position=np.array(goal))
        t = time.perf_counter()
        worker.plan("k", spec, request, 0.01, False, time.monotonic() + 30.0)
        rt = time.perf_counter() - t
        _, _, wt = worker.plan("k", spec, request, 0.01, True, time.monotonic() + 30.0)
        round_trip.append(rt)
        t = time.perf_counter()
        direct.plan(request, sample_dt=0.01)
        direct_times.append(time.perf_counter() - t)
    for goal in goals:
        request = PlanRequest(start_q=START, goal_position=np.array(goal))
        t = time.perf_counter()
        _, _, wt = worker.plan("k", spec, request, 0.01, False, time.monotonic() + 30.0)
        rt = time.perf_counter() - t
        inside.append(wt)
        overhead.append(rt - wt)
    restarts = []
    for _ in range(n_restarts):
        request = PlanRequest(start_q=START, goal_position=np.array(hang))
        try:
            worker.plan("k", spec, request, 0.01, False, time.monotonic() + 0.3)
        except PlanningTimeoutError:
            pass
        t = time.perf_counter()  # killed and respawned at the deadline: until a plan is served again
        worker.plan("k", spec, PlanRequest(start_q=START, goal_position=goals[0]), 0.01, False, time.monotonic() + 30)
        plan_after = time.perf_counter() - t
        restarts.append((worker.last_restart_s, plan_after))
    worker.close()
    print("0. planning worker (no ROS; same plans, interleaved)")
    print(f"   first start (forkserver with gtsam/pinocchio preloaded, then the worker): {first_start:.2f} s")
    print(
        f"   overhead per plan (round trip - worker's own time): p50 {1e3 * percentile(overhead, 50):.2f} ms, "
        f"p95 {1e3 * percentile(overhead, 95):.2f} ms; worker plan time p50 {1e3 * percentile(inside, 50):.1f} ms"
    )
    print(
        f"   round trip p50 {1e3 * percentile(round_trip, 50):.1f} ms vs Planner.plan in this process p50 "
        f"{1e3 * percentile(direct_times, 50):.1f} ms "
        f"(ratio {percentile(round_trip, 50) / percentile(direct_times, 50):.2f})"
    )
    print(
        f"   hung worker replaced ({n_restarts} times): new worker ready after p50 "
        f"{1e3 * percentile([a for a, _ in restarts], 50):.0f} ms (max {1e3 * max(a for a, _ in restarts):.0f} ms); "
        f"first plan after the kill (incl. the Planner rebuild) p50 "
        f"{1e3 * percentile([b for _, b in restarts], 50):.0f} ms"
    )


def bench_post(n: int = 40) -> None:
    """Section 4: the node's work on a plan's result, side by side in this process (no ROS graph).

    "before": the check of the samples, a point-by-point message with the generated setters,
    the message read back and checked again (what the node did); "now": the worker's
    ``check_executable`` (timed separately: it runs in the worker) and the node's
    ``executable_message`` writing the checked arrays; the reply's pickling with and without
    the factor graph.
    """
    from builtin_interfaces.msg import Duration
    from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

    from manip_planner.collision.capsules import derive_link_capsules
    from manip_planner.config import PlannerConfig
    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.msg_adapters.plan_service import executable_message, limit_violation, published_violation
    from manip_planner.planner import Planner
    from manip_planner.problem import PlanRequest
    from manip_planner.ros.plan_worker import _dumps, _shippable
    from manip_planner.trajectory.limit_check import check_executable, executable_points

    robot = RobotModel.ur10()
    planner = Planner(robot, PlannerConfig(), capsules=derive_link_capsules(robot))
    result = planner.plan(PlanRequest(start_q=START, goal_position=np.array(goal_set(1, seed=5)[0]), duration=2.0))
    sampled, limits = result.sampled, robot.limits

    def before():
        limit_violation(sampled, limits)
        points = executable_points(sampled)
        msg = JointTrajectory(joint_names=list(points.joint_names))
        msg.points = [
            JointTrajectoryPoint(
                positions=points.positions[k].tolist(),
                velocities=points.velocities[k].tolist(),
                time_from_start=Duration(sec=int(t // 1_000_000_000), nanosec=int(t % 1_000_000_000)),
            )
            for k, t in enumerate(points.time_ns.tolist())
        ]
        published_violation(msg, limits)
        return msg

    checked = check_executable(sampled, limits)
    assert before() == executable_message(sampled, limits, checked)[0]
    import gc

    gc.collect()
    gc.freeze()  # as the node does: the collector's full passes skip the start-up objects
    times = {k: [] for k in ("before", "now", "worker check", "reply with graph", "reply without")}
    for _ in range(n):  # interleaved
        for key, fn in (
            ("before", before),
            ("now", lambda: executable_message(sampled, limits, checked)),
            ("worker check", lambda: check_executable(sampled, limits)),
            ("reply with graph", lambda: _dumps(("ok", 1, (result, None, None), 0.1))),
            ("reply without", lambda: _dumps(("ok", 1, (_shippable(result), None, checked), 0.1))),
        ):
            t = time.thread_time()  # CPU time: wall times of ms-long steps stretch with the machine's load
            fn()
            times[key].append(time.thread_time() - t)
    p50 = {k: percentile(v, 50) for k, v in times.items()}
    print(
        f"4. the node's work on a {len(sampled.times)}-sample result (this process, interleaved, {n} times, "
        f"CPU time of the thread)"
    )
    print(
        f"   previous pipeline (check samples, point-by-point message, read back, check) p50 "
        f"{1e3 * p50['before']:.2f} ms; now (message from the worker's checked points) p50 {1e3 * p50['now']:.2f} ms "
        f"(ratio {p50['before'] / p50['now']:.1f}); the check in the worker p50 {1e3 * p50['worker check']:.2f} ms"
    )
    print(
        f"   worker reply pickling: with the factor graph (failed attempt, then field by field) p50 "
        f"{1e3 * p50['reply with graph']:.2f} ms, graph dropped first p50 {1e3 * p50['reply without']:.2f} ms"
    )


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--goals", type=int, default=20, help="goals of the latency benchmark")
    p.add_argument("--replans", type=int, default=8, help="moved goals during execution")
    p.add_argument("--flood-seconds", type=float, default=10.0)
    p.add_argument("--flood-rate", type=float, default=200.0)
    p.add_argument("--service-period", type=float, default=0.25, help="s between service calls during the flood")
    p.add_argument("--joint-limits", default="", help="joint_limits file of both nodes (default: the shipped one)")
    p.add_argument("--worker-only", action="store_true", help="only section 0 (no ROS processes)")
    p.add_argument("--flood-only", action="store_true", help="only section 3 (the goal flood)")
    p.add_argument("--post-only", action="store_true", help="only section 4 (the node's work on a result, no ROS)")
    p.add_argument(
        "--nodes-only", action="store_true", help="skip sections 0 and 4 (in this process; e.g. with --prefix)"
    )
    p.add_argument(
        "--prefix", default="", help="install prefix of the nodes (e.g. another checkout's install/manip_planner)"
    )
    p.add_argument("--domain-id", type=int, default=None)
    p.add_argument("--no-run-log", action="store_true", help="planner_node without run logs (log_directory empty)")
    p.add_argument("--raw", default="", help="append the flood section's per-call parts (JSON lines) to this file")
    args = p.parse_args(argv)

    if args.post_only:
        bench_post()
        return 0
    if not (args.flood_only or args.nodes_only):
        bench_worker()
        bench_post()
    if args.worker_only:
        return 0

    from manip_planner.ros.demo import child_environment, find_package_prefix, start_executable

    domain = args.domain_id or (os.getpid() % 100) + 1
    prefix = Path(args.prefix).resolve() if args.prefix else find_package_prefix()
    env = child_environment(prefix, domain)
    out = Path(tempfile.mkdtemp(prefix="bench_node_"))
    start = "[" + ", ".join(repr(v) for v in START) + "]"
    limits = ["-p", f"joint_limits:={args.joint_limits}"] if args.joint_limits else []
    sim = start_executable(prefix, "sim_arm", ["-p", f"initial_positions:={start}"] + limits, env, out / "sim_arm.log")
    planner = start_executable(
        prefix,
        "planner_node",
        ["-p", "log_directory:=" + ("''" if args.no_run_log else str(out / "logs"))] + limits,
        env,
        out / "planner_node.log",
    )
    probe = None
    try:
        probe = Probe(domain)
        if not (
            probe.wait(
                lambda: (
                    probe.client.service_is_ready()
                    and probe.js is not None
                    and probe.goal_pub.get_subscription_count() > 0
                ),
                60.0,
            )
            and probe.wait_planner_has_joint_states()
        ):
            print(f"nodes did not come up; logs in {out}", file=sys.stderr)
            return 1
        print(f"planner_node pid {planner.pid}, ROS_DOMAIN_ID {domain}, logs in {out}")
        goals = goal_set(args.goals + args.replans + 40, seed=1)

        # warm-up (first plan pays for imports and caches)
        probe.publish_goal(goals[0])
        probe.wait(lambda: probe.diag_for(goals[0]) is not None, 30.0)

        if not args.flood_only:
            # 1. node overhead on batch plans
            probe.set_parameter("replan_during_execution", False)
            overhead, internal, transport, batch_times, failures, failure_codes = [], [], [], [], 0, {}
            parts, to_publish = [], []
            for goal in goals[1 : 1 + args.goals]:
                with probe.lock:
                    n_traj = len(probe.trajectories)
                t_pub = probe.publish_goal(goal)
                if not probe.wait(lambda goal=goal: probe.diag_for(goal) is not None, 30.0):
                    failures += 1
                    continue
                t_diag, d = probe.diag_for(goal)
                if d.get("error_code"):
                    failures += 1
                    failure_codes[d["error_code"]] = failure_codes.get(d["error_code"], 0) + 1
                    continue
                probe.wait(lambda n_traj=n_traj: len(probe.trajectories) > n_traj, 5.0)
                t_traj = probe.trajectories[n_traj][0]
                overhead.append((t_traj - t_pub) - d["planning_time_s"])
                internal.append(d["latency_s"] - d["planning_time_s"])
                parts.append((d["wait_s"], d["publish_s"]))
                transport.append(
                    (
                        (d["goal_received_ns"] - d["goal_stamp_ns"]) * 1e-9,
                        (probe.trajectories[n_traj][2] - d["published_ns"]) * 1e-9,
                    )
                )
                to_publish.append((d["published_ns"] - d["goal_stamp_ns"]) * 1e-9 - d["planning_time_s"])
                batch_times.append(d["planning_time_s"])
            print("\n1. goal in -> trajectory out, minus the planner's own time (batch plans)")
            print(
                f"   {len(overhead)} plans ({failures} failed{' ' + str(failure_codes) if failure_codes else ''}); "
                f"planner time p50 {1e3 * percentile(batch_times, 50):.0f} ms"
            )
            print(
                f"   goal published -> trajectory published by the node: p50 "
                f"{1e3 * percentile(to_publish, 50):.2f} ms, p95 {1e3 * percentile(to_publish, 95):.2f} ms "
                f"(target <= 10 ms p95)"
            )
            print(
                f"   goal published -> trajectory received by this probe: p50 {1e3 * percentile(overhead, 50):.2f} ms, "
                f"p95 {1e3 * percentile(overhead, 95):.2f} ms (adds DDS delivery and deserializing 201 points)"
            )
            print(
                f"   of which inside the node (goal callback -> publish, minus planner): p50 "
                f"{1e3 * percentile(internal, 50):.2f} ms, p95 {1e3 * percentile(internal, 95):.2f} ms"
            )
            goal_in = [a for a, _ in transport]
            print(
                f"   inside the node: mailbox to worker p95 {1e3 * percentile([a for a, _ in parts], 95):.2f} ms, "
                f"result to published (checks, message, publish) p50 {1e3 * percentile([b for _, b in parts], 50):.2f}"
                f" ms, p95 {1e3 * percentile([b for _, b in parts], 95):.2f} ms"
            )
            if os.environ.get("BENCH_DEBUG"):
                print("   goal_in ms:", [round(1e3 * a, 1) for a in goal_in])
                print("   internal ms:", [round(1e3 * a, 1) for a in internal])
            traj_out = [b for _, b in transport]
            print(
                f"   transport: goal to the node's callback p50 {1e3 * percentile(goal_in, 50):.2f} ms, p95 "
                f"{1e3 * percentile(goal_in, 95):.2f} ms; trajectory publish to this probe p50 "
                f"{1e3 * percentile(traj_out, 50):.2f} ms, p95 {1e3 * percentile(traj_out, 95):.2f} ms"
            )

            # 2. iSAM2 replanning on moved goals during execution
            probe.set_parameter("replan_during_execution", True)
            time.sleep(2.5)  # let the arm finish
            base = goals[1 + args.goals]
            probe.publish_goal(base)
            probe.wait(lambda: probe.diag_for(base) is not None, 30.0)
            methods, isam_times, isam_overhead, isam_attempts, fallbacks, reasons = [], [], [], [], [], []
            for i in range(args.replans):
                time.sleep(0.12)
                angle = 2.0 * np.pi * i / max(args.replans, 1)  # the goal moves by 2 cm, in a new direction each time
                moved = (round(base[0] + 0.02 * np.cos(angle), 4), round(base[1] + 0.02 * np.sin(angle), 4), base[2])
                with probe.lock:
                    n_traj = len(probe.trajectories)
                t_pub = probe.publish_goal(moved)
                if not probe.wait(lambda moved=moved: probe.diag_for(moved) is not None, 30.0):
                    methods.append("timeout")
                    continue
                _, d = probe.diag_for(moved)
                methods.append(
                    f"{d.get('method')}"
                    + (f"(k={d.get('fixed_index')})" if d.get("fixed_index") else "")
                    + (f"[iSAM2: {d.get('isam2_status')}]" if d.get("isam2_status") else "")
                )
                if d.get("isam2_time_s") is not None:
                    isam_attempts.append(d["isam2_time_s"])
                if d.get("method", "").startswith("batch") and d.get("isam2_status") and not d.get("error_code"):
                    fallbacks.append(d["planning_time_s"])
                    reasons.append(
                        f"t_exec {float(d.get('t_exec_s', 'nan')):.2f} s: {str(d.get('isam2_message'))[:90]}"
                    )
                if d.get("method") == "isam2" and not d.get("error_code"):
                    isam_times.append(d["planning_time_s"])
                    if probe.wait(lambda n_traj=n_traj: len(probe.trajectories) > n_traj, 5.0):
                        isam_overhead.append((probe.trajectories[n_traj][0] - t_pub) - d["planning_time_s"])
            print("\n2. moved goals during execution")
            print(f"   methods: {', '.join(methods)}")
            print(
                f"   iSAM2 path taken for {len(isam_times)}/{args.replans}; iSAM2 replan p50 "
                f"{1e3 * percentile(isam_times, 50):.1f} ms vs batch plan p50 "
                f"{1e3 * percentile(batch_times, 50):.0f} ms; "
                f"node overhead on them p95 {1e3 * percentile(isam_overhead, 95):.2f} ms"
            )
            print(
                f"   iSAM2 updates attempted: {len(isam_attempts)}/{args.replans}, update time p50 "
                f"{1e3 * percentile(isam_attempts, 50):.1f} ms (a failed update is followed by a batch plan)"
            )
            if isam_times and batch_times:
                ratio = percentile(batch_times, 50) / percentile(isam_times, 50)
                print(
                    f"   ratio batch plan p50 / iSAM2 replan p50: {ratio:.2f}x"
                    + (
                        f"; batch re-plans of the moved goals p50 {1e3 * percentile(fallbacks, 50):.0f} ms"
                        if fallbacks
                        else ""
                    )
                )
            for reason in reasons:
                print(f"   batch instead of iSAM2 at {reason}")

        # 3. flood
        if args.flood_seconds <= 0:
            return 0
        time.sleep(2.5)
        rss_before = rss_mib(planner.pid)
        flood = goals[-40:]
        quiet = []  # the same service calls without the flood
        calls = iter(range(1_000_000))

        def service_goal():  # every call's goal is unique (by 1 um steps): its diagnostics record is found by it
            k = next(calls)
            g = flood[k % len(flood)]
            return (round(g[0] + 1e-6 * k, 7), g[1], g[2])

        def call(into):
            goal = service_goal()
            dt, resp = probe.call_service(goal)
            if resp is not None:
                into.append((dt, resp.planning_time, resp.success, resp.error_code, goal, probe.last_call_ns))

        for _k in range(max(8, int(args.flood_seconds / args.service_period / 2))):
            call(quiet)
            time.sleep(args.service_period)
        stop = threading.Event()
        service = []

        def call_loop():
            while not stop.is_set():
                call(service)
                stop.wait(args.service_period)

        cpu_before = cpu_seconds(planner.pid)
        caller = threading.Thread(target=call_loop, daemon=True)
        caller.start()
        n_goals = int(args.flood_rate * args.flood_seconds)
        period = 1.0 / args.flood_rate
        t_start = time.perf_counter()
        last = None
        for i in range(n_goals):
            g = flood[i % len(flood)]
            last = (g[0], g[1], round(g[2] + 1e-4 * (i % 7), 6))
            probe.publish_goal(last)
            next_t = t_start + (i + 1) * period
            time.sleep(max(0.0, next_t - time.perf_counter()))
        t_flood = time.perf_counter() - t_start
        cpu_flood = cpu_seconds(planner.pid) - cpu_before
        got_last = probe.wait(lambda: probe.diag_for(last) is not None, 30.0)
        stop.set()
        caller.join(timeout=35.0)
        time.sleep(1.0)
        rss_after = rss_mib(planner.pid)
        with probe.lock:
            topic_plans = [d for _, d in probe.diagnostics if d.get("source") == "topic"]
        last_diag = probe.diag_for(last)
        with probe.lock:
            in_node = [
                d["in_node_s"] - d["planning_time_s"]
                for _, d in probe.diagnostics
                if d.get("source") == "service"
                and d.get("in_node_s") is not None
                and d.get("planning_time_s") is not None
            ]
        slack = [c[0] - c[1] for c in service]
        quiet_slack = [c[0] - c[1] for c in quiet]
        ok = sum(1 for s in service if s[2])
        print(
            f"\n3. {n_goals} goals at {n_goals / t_flood:.0f} Hz for {t_flood:.1f} s, service called every "
            f"{args.service_period} s"
        )
        print(
            f"   service during the flood: {len(service)} answers ({ok} ok), response time minus its planning time "
            f"p50 {1e3 * percentile(slack, 50):.1f} ms, p95 {1e3 * percentile(slack, 95):.1f} ms, max "
            f"{1e3 * max(slack) if slack else float('nan'):.1f} ms (target p95 <= 20 ms); planning time p50 "
            f"{1e3 * percentile([s[1] for s in service], 50):.0f} ms, "
            f"p95 {1e3 * percentile([s[1] for s in service], 95):.0f} ms"
        )
        print(
            f"   same calls without the flood: {len(quiet)} answers, response minus planning time p50 "
            f"{1e3 * percentile(quiet_slack, 50):.1f} ms, p95 {1e3 * percentile(quiet_slack, 95):.1f} ms; planning "
            f"time p50 {1e3 * percentile([s[1] for s in quiet], 50):.0f} ms, p95 "
            f"{1e3 * percentile([s[1] for s in quiet], 95):.0f} ms"
        )
        print(
            f"   of the service's own overhead, inside the node (request taken -> response ready, minus planning): "
            f"p50 {1e3 * percentile(in_node, 50):.1f} ms, p95 {1e3 * percentile(in_node, 95):.1f} ms (all calls)"
        )
        for label, rows in (("without the flood", quiet), ("during the flood", service)):
            parts = breakdown(probe, rows)
            if parts and args.raw:
                import json

                with open(args.raw, "a", encoding="utf-8") as fh:
                    fh.write(json.dumps({"label": label, "prefix": str(prefix), "parts": parts}) + "\n")
            if parts:
                print(f"   where the service's time goes {label} (p50 / p95 ms, {len(parts['total'])} calls):")
                print("      " + "; ".join(f"{k} {fmt_ms(v)}" for k, v in parts.items()))
        print(
            f"   node process CPU during the flood (its threads, not the planning workers): {cpu_flood:.2f} s in "
            f"{t_flood:.1f} s ({100 * cpu_flood / t_flood:.0f} % of a core)"
        )
        print(f"   node RSS {rss_before:.1f} MiB before, {rss_after:.1f} MiB after ({rss_after - rss_before:+.1f} MiB)")
        print(
            f"   last goal planned: {got_last} ({last_diag[1].get('status') if last_diag else '-'}); "
            f"topic plans during the flood: {len(topic_plans)}; coalesced goals: "
            f"{last_diag[1].get('coalesced_goals') if last_diag else '-'}"
        )
        return 0
    finally:
        if probe is not None:
            probe.close()
        from manip_planner.ros.demo import _stop

        _stop(planner)
        _stop(sim)


if __name__ == "__main__":
    raise SystemExit(main())
