"""The main demo: the simulated UR10 and the planner node, a goal from a nearly singular start.

``demo [--output DIR] [--goal X Y Z] [--start Q1 ... Q6] [--domain-id ID]``
(also ``ros2 run manip_planner demo``)

1. starts ``sim_arm`` (at the start configuration) and ``planner_node`` as separate
   processes, resolved through the ament index exactly as ``ros2 run`` does, under a
   private ``ROS_DOMAIN_ID`` with localhost-only discovery;
2. publishes the goal on ``/goal_point`` and waits until the arm has executed the
   planned trajectory and come to rest;
3. asks the ``/planner_node/plan`` service for the same problem without singularity
   avoidance (plain GPMP2) for comparison;
4. prints the manipulability of both plans, stops the processes (the run log is
   closed) and writes a plot of the run log.

It leaves ``DIR/logs/planner_node_<date>/`` (the MCAP run log) and ``DIR/demo_run.png``.
The default problem is the paper's UR10 scenario of :mod:`manip_planner.scenarios`:
the elbow straight and the wrist nearly singular at the start.
"""

from __future__ import annotations

import argparse
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence

__all__ = ["find_package_prefix", "child_environment", "start_executable", "main"]

PACKAGE = "manip_planner"


# ---------------------------------------------------------------------- ros2 run, without ros2cli
def find_package_prefix(package: str = PACKAGE, executable: str = "planner_node") -> Path:
    """The install prefix of ``package`` that holds ``lib/<package>/<executable>``.

    Looked up in the ament index (``AMENT_PREFIX_PATH``, as ``ros2 run`` does); when the
    package is not indexed there, the colcon install of the source tree
    (``<repo>/install/<package>``, or ``./install/<package>``) is used.

    Raises
    ------
    FileNotFoundError
        With instructions, when neither holds the executable.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_prefix

    candidates: List[Path] = []
    try:
        candidates.append(Path(get_package_prefix(package)))
    except (OSError, PackageNotFoundError, ValueError):  # not indexed, or no AMENT_PREFIX_PATH
        pass
    repo = Path(__file__).resolve().parents[2]
    candidates += [repo / "install" / package, Path.cwd() / "install" / package]
    for prefix in candidates:
        marker = prefix / "share" / "ament_index" / "resource_index" / "packages" / package
        exe = prefix / "lib" / package / executable
        if marker.is_file() and exe.is_file() and os.access(exe, os.X_OK):
            return prefix
    raise FileNotFoundError(
        f"package {package!r} with executable {executable!r} is not installed (looked in the ament index "
        f"and in {[str(c) for c in candidates[-2:]]}); build it first: bash scripts/setup_env.sh"
    )


def child_environment(prefix: Path, domain_id: int) -> Dict[str, str]:
    """Environment of a process started as by ``ros2 run`` in a sourced workspace.

    ``AMENT_PREFIX_PATH`` starts with ``prefix``, the prefix's Python site-packages come
    first on ``PYTHONPATH``, and ``ROS_DOMAIN_ID`` / localhost-only discovery isolate the
    run.
    """
    env = dict(os.environ)
    paths = [p for p in env.get("AMENT_PREFIX_PATH", "").split(os.pathsep) if p]
    if str(prefix) not in paths:
        paths.insert(0, str(prefix))
    if sys.prefix not in paths:
        paths.append(sys.prefix)
    env["AMENT_PREFIX_PATH"] = os.pathsep.join(paths)
    site = prefix / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    if site.is_dir():
        env["PYTHONPATH"] = os.pathsep.join([str(site)] + [p for p in env.get("PYTHONPATH", "").split(os.pathsep) if p])
    env["PATH"] = os.pathsep.join([str(Path(sys.prefix) / "bin"), env.get("PATH", "")])
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env.pop("ROS_LOCALHOST_ONLY", None)
    env["PYTHONUNBUFFERED"] = "1"
    env["RCUTILS_COLORIZED_OUTPUT"] = "0"
    return env


def start_executable(
    prefix: Path, executable: str, ros_args: Sequence[str], env: Dict[str, str], log_path: Path
) -> subprocess.Popen:
    """Start ``<prefix>/lib/manip_planner/<executable> --ros-args ...`` with output to ``log_path``."""
    cmd = [str(prefix / "lib" / PACKAGE / executable)] + (["--ros-args"] + list(ros_args) if ros_args else [])
    out = open(log_path, "w", encoding="utf-8")
    return subprocess.Popen(
        cmd, env=env, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, start_new_session=True
    )


def _stop(proc: subprocess.Popen, timeout: float = 10.0) -> int:
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait(timeout=5.0)
    return proc.returncode


def _float_list(values) -> str:
    return "[" + ", ".join(repr(float(v)) for v in values) + "]"


# ---------------------------------------------------------------------- the demo
def _parser() -> argparse.ArgumentParser:
    from manip_planner.scenarios import UNCONSTRAINED

    p = argparse.ArgumentParser(prog="demo", description=__doc__.split("\n\n")[0])
    p.add_argument("--output", default="output", help="output directory (default ./output)")
    p.add_argument(
        "--goal",
        nargs=3,
        type=float,
        default=list(UNCONSTRAINED.goal_position),
        metavar=("X", "Y", "Z"),
        help="goal of the tool in base_link, m",
    )
    p.add_argument(
        "--start",
        nargs="+",
        type=float,
        default=list(UNCONSTRAINED.start_q),
        help="start configuration, rad (default: the nearly singular UR10 start)",
    )
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: random in 1..100)")
    p.add_argument("--timeout", type=float, default=60.0, help="overall time limit, s")
    return p


def main(argv: Optional[Sequence[str]] = None) -> int:
    """Run the demo; returns 0 when the arm reached the goal and both plans were made."""
    args = _parser().parse_args(sys.argv[1:] if argv is None else argv)
    out = Path(args.output).resolve()
    (out / "logs").mkdir(parents=True, exist_ok=True)
    domain = args.domain_id if args.domain_id is not None else random.Random(os.getpid()).randint(1, 100)
    try:
        prefix = find_package_prefix()
    except FileNotFoundError as exc:
        print(f"demo: {exc}", file=sys.stderr)
        return 2
    env = child_environment(prefix, domain)
    params = prefix / "share" / PACKAGE / "config"
    print(f"demo: ROS_DOMAIN_ID={domain}, executables from {prefix / 'lib' / PACKAGE}")
    sim_args = (["--params-file", str(params / "sim_arm.yaml")] if (params / "sim_arm.yaml").is_file() else []) + [
        "-p",
        f"initial_positions:={_float_list(args.start)}",
    ]
    planner_args = (["--params-file", str(params / "planner.yaml")] if (params / "planner.yaml").is_file() else []) + [
        "-p",
        f"log_directory:={out / 'logs'}",
    ]
    before = set((out / "logs").glob("planner_node_*"))
    procs = [
        start_executable(prefix, "sim_arm", sim_args, env, out / "sim_arm.log"),
        start_executable(prefix, "planner_node", planner_args, env, out / "planner_node.log"),
    ]
    code = 1
    try:
        code = _drive(args, domain, out)
    except KeyboardInterrupt:
        print("demo: interrupted", file=sys.stderr)
    finally:
        for proc in reversed(procs):
            _stop(proc)
    bags = sorted(set((out / "logs").glob("planner_node_*")) - before)
    if not bags:
        print(f"demo: no run log was written (see {out / 'planner_node.log'})", file=sys.stderr)
        return 1
    from manip_planner.ros.run_plot import plot_run

    png = plot_run(
        str(bags[-1]),
        str(out / "demo_run.png"),
        title="UR10 from a nearly singular start: singularity-aware vs plain GPMP2",
    )
    print(f"run log (MCAP): {bags[-1]}")
    print(f"plot:           {png}")
    return code


def _drive(args, domain: int, out: Path) -> int:
    """The ROS side of the demo (in this process, on the private domain)."""
    import numpy as np
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import PointStamped
    from rclpy.qos import qos_profile_sensor_data
    from sensor_msgs.msg import JointState
    from trajectory_msgs.msg import JointTrajectory

    from manip_planner.kinematics.robot_model import RobotModel
    from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
    from manip_planner.msg_adapters.goal import goal_to_point_stamped
    from manip_planner.msg_adapters.joint_state import arrays_to_joint_state, joint_state_to_arrays
    from manip_planner.msg_adapters.trajectory import duration_to_seconds, joint_trajectory_to_arrays
    from manip_planner_msgs.srv import PlanTrajectory

    robot = RobotModel.ur10()
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("demo", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    state: Dict[str, object] = {"js": None, "diag": [], "traj": None}
    node.create_subscription(JointState, "/joint_states", lambda m: state.__setitem__("js", m), qos_profile_sensor_data)
    node.create_subscription(
        DiagnosticArray, "/diagnostics", lambda m: state["diag"].extend(diagnostics_to_dicts(m)), 10
    )
    node.create_subscription(
        JointTrajectory, "/joint_trajectory_controller/joint_trajectory", lambda m: state.__setitem__("traj", m), 10
    )
    goal_pub = node.create_publisher(PointStamped, "/goal_point", 10)
    client = node.create_client(PlanTrajectory, "/planner_node/plan")
    deadline = time.monotonic() + args.timeout

    def spin_until(predicate, what: str) -> bool:
        while time.monotonic() < deadline:
            if predicate():
                return True
            executor.spin_once(timeout_sec=0.05)
        print(f"demo: timed out waiting for {what} (see {out}/*.log)", file=sys.stderr)
        return False

    try:
        if not spin_until(
            lambda: client.service_is_ready() and state["js"] is not None and goal_pub.get_subscription_count() > 0,
            "sim_arm and planner_node",
        ):
            return 1
        # until planner_node itself receives sim_arm's joint states (an unreachable goal is
        # refused right after the joint state is read, without planning)
        while True:
            probe = PlanTrajectory.Request()
            probe.goal = goal_to_point_stamped((100.0, 0.0, 0.0), robot.base_frame)
            future = client.call_async(probe)
            if not spin_until(future.done, "planner_node to receive joint states"):
                return 1
            if future.result().error_code != "no_joint_state":
                break
            executor.spin_once(timeout_sec=0.1)
        goal = np.array(args.goal, dtype=float)
        print(f"demo: start q = {np.round(args.start, 4).tolist()} rad, goal = {goal.tolist()} m (base_link)")
        goal_pub.publish(goal_to_point_stamped(goal, robot.base_frame, stamp=node.get_clock().now()))
        if not spin_until(lambda: any(d.get("source") == "topic" for d in state["diag"]), "the plan"):
            return 1
        ours = next(d for d in state["diag"] if d.get("source") == "topic")
        if ours.get("error_code"):
            print(f"demo: the plan failed: [{ours['error_code']}] {ours['message']}", file=sys.stderr)
            return 1
        if not spin_until(lambda: state["traj"] is not None, "the published trajectory"):
            return 1
        _, positions, _ = joint_trajectory_to_arrays(state["traj"], robot.joint_names)
        q_final = positions[-1]

        def arrived() -> bool:
            q, qd = joint_state_to_arrays(state["js"], robot.joint_names)
            return bool(np.max(np.abs(q - q_final)) < 1e-3 and np.max(np.abs(qd)) < 1e-3)

        t_sent = time.monotonic()
        if not spin_until(arrived, "the arm to arrive"):
            return 1
        q, _ = joint_state_to_arrays(state["js"], robot.joint_names)
        tool_error = float(np.linalg.norm(robot.tool_position(robot.create_data(), q) - goal))
        print(
            f"demo: the arm arrived {time.monotonic() - t_sent:.1f} s after the plan; tool "
            f"{1000 * tool_error:.2f} mm from the goal"
        )

        request = PlanTrajectory.Request()
        request.start = arrays_to_joint_state(robot.joint_names, args.start)
        request.goal = goal_to_point_stamped(goal, robot.base_frame)
        request.use_singularity_avoidance = False
        # the same duration as the executed plan (0 would ask for the shortest feasible one)
        request.duration = duration_to_seconds(state["traj"].points[-1].time_from_start)
        future = client.call_async(request)
        if not spin_until(future.done, "the plain GPMP2 plan"):
            return 1
        plain = future.result()
        lam_max = float(ours["lambda_max"])
        plain_min = min(plain.manipulability) if len(plain.manipulability) else float("nan")
        rows = [
            (
                "singularity-aware (this planner)",
                ours["mean_manipulability"],
                ours["final_manipulability"],
                ours["min_manipulability"],
                ours["planning_time_s"],
                ours["status"],
            ),
            (
                "plain GPMP2 (no singularity factor)",
                plain.mean_manipulability,
                plain.final_manipulability,
                plain_min,
                plain.planning_time,
                plain.error_code or "converged",
            ),
        ]
        print(f"\n{'plan':<38}{'mean':>8}{'final':>8}{'min':>10}{'time [s]':>10}  status")
        print(f"{'':<38}{f'(manipulability / lambda_max, lambda_max = {lam_max:.3f})'}")
        for name, mean, final, low, t, status in rows:
            print(f"{name:<38}{mean / lam_max:>8.3f}{final / lam_max:>8.3f}{low / lam_max:>10.2e}{t:>10.2f}  {status}")
        ratio = (
            ours["mean_manipulability"] / plain.mean_manipulability if plain.mean_manipulability > 0 else float("inf")
        )
        print(f"\nmean manipulability: {ratio:.1f}x that of plain GPMP2\n")
        return 0
    finally:
        node.destroy_node()
        rclpy.try_shutdown(context=context)


if __name__ == "__main__":
    raise SystemExit(main())
