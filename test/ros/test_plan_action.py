"""The PlanTrajectory action server in process: goal, feedback per iteration, result, cancel, preemption.

A server node plans with a real Planner (UR10) through :class:`PlanActionServer`; a client
node in the same process sends goals over the ROS graph.
"""

import math
import threading
import time

import numpy as np
import pinocchio as pin
import pytest
import rclpy
from action_msgs.msg import GoalStatus
from rclpy.action import ActionClient
from rclpy.executors import SingleThreadedExecutor

from manip_planner.config import PlannerConfig
from manip_planner.kinematics.frames import GoalFrames, quaternion_from_rotation
from manip_planner.msg_adapters.joint_state import arrays_to_joint_state
from manip_planner.msg_adapters.plan_goal import action_goal_inputs
from manip_planner.msg_adapters.plan_service import error_code_for, fill_response
from manip_planner.msg_adapters.trajectory import sampled_to_joint_trajectory
from manip_planner.planner import Planner
from manip_planner.problem import PlanRequest
from manip_planner.ros.plan_action import PlanActionServer
from manip_planner.scenarios import TABLE
from manip_planner.solvers.progress import monitoring
from manip_planner_msgs.action import PlanTrajectory

START = np.array([0.3, -1.1, 0.9, -1.4, 0.6, 0.2])


class Server:
    """A node serving the action with a swappable planner, spun in a background thread."""

    def __init__(self, context, robot):
        self.robot = robot
        self.frames = GoalFrames(robot)
        # goal sigmas 1e-5 m / 1e-5 rad: with the defaults (1e-4 m, 1e-3 rad) the singularity factors pull pose
        # goals up to ~2 mm / ~4e-2 rad off (a soft trade-off of the graph, not a property of the action)
        self.free = Planner(robot, PlannerConfig(sigma_goal=1e-5, sigma_goal_orientation=1e-5))
        self.table = Planner(robot, self.free.config.with_changes(**TABLE.config), TABLE.obstacles)
        self.planner = self.free
        self.node = rclpy.create_node("plan_action_server", context=context)
        self.action = PlanActionServer(self.node, self.plan, error_code_fn=error_code_for)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self):
        try:
            self.executor.spin()
        except Exception:  # noqa: BLE001 - context shut down at teardown
            pass

    def plan(self, job):
        inputs = action_goal_inputs(job.goal, self.robot.joint_names)
        q, qd = inputs.start
        goal_b, rotation_b = inputs.goal.in_base(self.frames, q=q)
        planner = self.planner
        request = PlanRequest(
            start_q=q,
            start_qd=qd,
            goal_position=goal_b,
            goal_rotation=rotation_b,
            duration=inputs.duration,
            use_singularity=inputs.use_singularity,
            allowed_planning_time=inputs.allowed_planning_time,
            **inputs.core_options,
        )
        t0 = time.perf_counter()
        with monitoring(job.monitor(planner)):
            result = planner.plan(request)
        return fill_response(
            PlanTrajectory.Result(), result, sampled_to_joint_trajectory(result.sampled), time.perf_counter() - t0
        )

    def close(self):
        self.action.destroy()
        self.executor.shutdown(timeout_sec=1.0)
        self.thread.join(timeout=2.0)
        self.node.destroy_node()


class Client:
    def __init__(self, context):
        self.node = rclpy.create_node("plan_action_client", context=context)
        self.client = ActionClient(self.node, PlanTrajectory, "/plan_action_server/plan_trajectory")
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.feedback = {}

    def spin_until(self, predicate, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not predicate():
            self.executor.spin_once(timeout_sec=0.005)
        return predicate()

    def send(self, goal):
        feedback = []
        future = self.client.send_goal_async(goal, feedback_callback=lambda msg: feedback.append(msg.feedback))
        assert self.spin_until(future.done), "no goal response"
        handle = future.result()
        assert handle.accepted
        self.feedback[bytes(handle.goal_id.uuid)] = feedback
        return handle, feedback

    def result(self, handle, timeout=30.0, future=None):
        future = future or handle.get_result_async()
        assert self.spin_until(future.done, timeout), "no result"
        return future.result()


@pytest.fixture
def action(rclpy_context, ur10):
    server = Server(rclpy_context, ur10)
    client = Client(rclpy_context)
    assert client.client.wait_for_server(timeout_sec=10.0)
    yield server, client
    client.node.destroy_node()
    server.close()


def _goal(frame, position, rotation=None, start=START):
    goal = PlanTrajectory.Goal()
    goal.start = arrays_to_joint_state(
        [
            "shoulder_pan_joint",
            "shoulder_lift_joint",
            "elbow_joint",
            "wrist_1_joint",
            "wrist_2_joint",
            "wrist_3_joint",
        ],
        start,
        np.zeros(6),
    )
    goal.goal.header.frame_id = frame
    p = goal.goal.pose.position
    p.x, p.y, p.z = (float(v) for v in position)
    xyzw = quaternion_from_rotation(np.eye(3) if rotation is None else rotation)
    o = goal.goal.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in xyzw)
    goal.use_orientation = rotation is not None
    goal.duration = 2.0
    return goal


def test_pose_goal_in_a_link_frame_with_feedback_per_iteration(action, ur10):
    server, client = action
    # 10 cm along the tool's current z axis, 5 cm sideways, turned 0.3 rad about the tool's x axis
    fRtool = pin.exp3(np.array([0.3, 0.0, 0.0]))
    handle, feedback = client.send(_goal("tool0", [0.05, -0.05, 0.1], fRtool))
    response = client.result(handle)
    result = response.result
    assert response.status == GoalStatus.STATUS_SUCCEEDED, result.message
    assert result.success and result.error_code == ""
    # the goal is defined at the start configuration
    data = ur10.create_data()
    bMstart = ur10.tool_placement(data, START)
    goal_b = bMstart.rotation @ [0.05, -0.05, 0.1] + bMstart.translation
    bMend = ur10.tool_placement(data, np.array(result.trajectory.points[-1].positions))
    position_error = np.linalg.norm(bMend.translation - goal_b)
    rotation_error = np.linalg.norm(pin.log3((bMstart.rotation @ fRtool).T @ bMend.rotation))
    print(f"\naction pose goal in tool0: position error {position_error:.2e} m, orientation {rotation_error:.2e} rad")
    assert position_error <= 1e-3
    assert rotation_error <= 1e-2
    # feedback: every optimizer iteration 1..K reported, in order, with its cost and manipulability
    assert client.spin_until(lambda: server.action.last_job is not None)
    iterations = [f.iteration for f in feedback]
    assert iterations == list(range(1, len(iterations) + 1)) and len(iterations) >= 2
    assert len(iterations) == server.action.last_job.feedback_count
    assert all(math.isfinite(f.cost) and f.cost >= 0 for f in feedback)
    assert all(0 < f.min_manipulability <= f.mean_manipulability for f in feedback)
    assert feedback[-1].stage.startswith("sigma_S=")


def test_cancel_stops_planning(action):
    server, client = action
    server.planner = server.table  # ~0.3 s of optimization here
    handle, feedback = client.send(_goal("base_link", TABLE.goal_position, start=TABLE.start))
    result_future = handle.get_result_async()
    assert client.spin_until(lambda: len(feedback) >= 1), "no feedback before the cancel"
    t_cancel = time.perf_counter()
    cancel = handle.cancel_goal_async()
    response = client.result(handle, future=result_future)
    t_result = time.perf_counter()
    assert client.spin_until(cancel.done)
    assert len(cancel.result().goals_canceling) == 1
    assert response.status == GoalStatus.STATUS_CANCELED
    assert response.result.error_code == "canceled" and not response.result.success
    assert len(response.result.trajectory.points) == 0
    job = server.action.last_job
    assert job.stop_reason == "canceled" and job.stop_latency_s is not None
    # stopped, not run to completion: a full plan of this problem takes more iterations than were reported
    full = server.table.plan(
        PlanRequest(start_q=TABLE.start, goal_position=TABLE.goal_position, duration=2.0), sample_dt=0.01
    )
    assert job.feedback_count < full.iterations
    print(
        f"\ncancel: callback {1e3 * (job.stop_requested_perf - t_cancel):.1f} ms after the client sent it; "
        f"planning stopped {job.stop_latency_s * 1e3:.1f} ms after the cancel callback; "
        f"result {1e3 * (t_result - t_cancel):.1f} ms after the client sent the cancel "
        f"({job.feedback_count} of {full.iterations} iterations done)"
    )


def test_new_goal_preempts_the_active_one(action):
    server, client = action
    server.planner = server.table
    first, feedback = client.send(_goal("base_link", TABLE.goal_position, start=TABLE.start))
    assert client.spin_until(lambda: len(feedback) >= 1)
    server.planner = server.free
    second, _ = client.send(_goal("tool0", [0.0, 0.0, 0.1]))
    first_response = client.result(first)
    second_response = client.result(second)
    assert first_response.status == GoalStatus.STATUS_ABORTED
    assert first_response.result.error_code == "preempted"
    assert "newer goal" in first_response.result.message
    assert second_response.status == GoalStatus.STATUS_SUCCEEDED, second_response.result.message


@pytest.mark.parametrize(
    "mutate, code, text",
    [
        (lambda g: setattr(g.goal.pose.orientation, "w", float("nan")), "invalid_goal", "NaN"),
        (lambda g: setattr(g.goal.header, "frame_id", "camera_link"), "unknown_frame", "known frames"),
        (lambda g: setattr(g, "velocity_scaling_factor", 1.5), "invalid_request", "(0, 1]"),
        (lambda g: setattr(g, "duration", -1.0), "invalid_duration", "duration"),
    ],
)
def test_bad_goals_abort_with_the_reason_and_the_server_keeps_serving(action, mutate, code, text):
    server, client = action
    goal = _goal("tool0", [0.0, 0.0, 0.1], np.eye(3))
    mutate(goal)
    handle, _ = client.send(goal)
    response = client.result(handle)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == code
    assert text in response.result.message
    handle, _ = client.send(_goal("tool0", [0.0, 0.0, 0.1]))
    assert client.result(handle).status == GoalStatus.STATUS_SUCCEEDED
