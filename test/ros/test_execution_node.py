"""planner_node's execution feedback as processes: FollowJointTrajectory to sim_arm, the topic, a
controller that rejects, a stuck arm; the records on ``~/execution`` / ``/diagnostics`` and in the run log.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile, qos_profile_sensor_data
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner_msgs.srv import PlanTrajectory

fjt = pytest.importorskip("manip_planner.msg_adapters.follow_joint_trajectory")
if not fjt.available():
    pytest.skip("control_msgs is not importable", allow_module_level=True)

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
START = [float(v) for v in UNCONSTRAINED.start_q]
GOAL = tuple(float(v) for v in UNCONSTRAINED.goal_position)
ACTION = "joint_trajectory_controller/follow_joint_trajectory"
TOPIC = "/joint_trajectory_controller/joint_trajectory"


class Probe:
    def __init__(self, context, spin_until):
        self.node = rclpy.create_node("probe", context=context)
        self.records, self.diagnostics, self.trajectories, self.states = [], [], [], []
        self.node.create_subscription(
            DiagnosticArray,
            "/planner_node/execution",
            lambda m: self.records.extend((time.monotonic(), d) for d in diagnostics_to_dicts(m)),
            QoSProfile(depth=50),
        )
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", lambda m: self.diagnostics.extend(diagnostics_to_dicts(m)), 100
        )
        self.node.create_subscription(JointTrajectory, TOPIC, self.trajectories.append, 10)
        self.node.create_subscription(JointState, "/joint_states", self.states.append, qos_profile_sensor_data)
        self.client = self.node.create_client(PlanTrajectory, "/planner_node/plan")
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._spin_until = spin_until

    def spin_until(self, predicate, timeout=10.0):
        return self._spin_until(self.executor, predicate, timeout)

    def outcomes(self, since=0):
        return [d["outcome"] for _, d in self.records[since:]]

    def wait_outcome(self, outcome, since=0, timeout=20.0):
        assert self.spin_until(lambda: outcome in self.outcomes(since), timeout), self.outcomes(since)
        return next((t, d) for t, d in self.records[since:] if d["outcome"] == outcome)

    def plan(self, start=None, timeout=60.0):
        req = PlanTrajectory.Request(duration=2.0, execute=True)
        req.goal.header.frame_id = "base_link"
        req.goal.point.x, req.goal.point.y, req.goal.point.z = GOAL
        if start is not None:
            req.start.name, req.start.position = list(JOINTS), list(start)
        deadline = time.monotonic() + 20.0
        while True:
            future = self.client.call_async(req)
            assert self.spin_until(future.done, timeout), "no service response"
            response = future.result()
            if response.error_code not in ("no_joint_state", "stale_joint_state") or time.monotonic() > deadline:
                break
            self.spin_until(lambda: False, 0.1)  # the node has not received the (new) sim_arm's joint states yet
        assert response.success, response.message
        return response

    def position(self):
        msg = self.states[-1]
        index = {n: i for i, n in enumerate(msg.name)}
        return np.array([msg.position[index[n]] for n in JOINTS])


@pytest.fixture
def probe(rclpy_context, ros_harness):
    p = Probe(rclpy_context, ros_harness.spin_until)
    yield p
    p.executor.shutdown()
    p.node.destroy_node()


def _planner(ros_process, probe, logs):
    planner = ros_process("manip_planner", "planner_node", params={"log_directory": str(logs)})
    planner.wait_for_line("planner_node.*ready", timeout=60.0)
    assert probe.spin_until(probe.client.service_is_ready, 30.0), planner.output
    return planner


def _read_records(folder: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = []
    for bag in sorted(p for p in folder.iterdir() if p.is_dir()):
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            for connection, _stamp, raw in reader.messages():
                if connection.topic == "/planner_node/execution":
                    msg = reader.deserialize(raw, connection.msgtype)
                    out.append({kv.key: kv.value for kv in msg.status[0].values})
    return out


def test_node_executes_through_follow_joint_trajectory_or_the_topic_and_reports_the_outcome(
    ros_process, probe, tmp_path
):
    planner = _planner(ros_process, probe, tmp_path)
    # 1. sim_arm with the topic only: the node publishes and monitors against joint_states
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": START})
    assert probe.spin_until(lambda: len(probe.states) > 5, 20.0)
    probe.spin_until(lambda: False, 1.0)  # the node receives joint states too
    response = probe.plan()
    _, sent = probe.wait_outcome("sent")
    _, done = probe.wait_outcome("succeeded")
    assert sent["path"] == "topic" and sent["controller"] == TOPIC and len(probe.trajectories) == 1
    assert done["monitor"] == "succeeded" and done["max_error_rad"] < 0.1
    final = np.array(response.trajectory.points[-1].positions)
    assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-9), 5.0)  # at rest there
    assert arm.stop() == 0

    # 2. sim_arm serving FollowJointTrajectory (as joint_trajectory_controller): the node uses the action
    since = len(probe.records)
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": START, "action_name": ACTION})
    arm.wait_for_line("FollowJointTrajectory action /" + ACTION)
    probe.states.clear()
    assert probe.spin_until(lambda: len(probe.states) > 5, 20.0)
    probe.spin_until(lambda: False, 1.0)  # the node discovers the server
    response = probe.plan()
    _, accepted = probe.wait_outcome("accepted", since)
    _, done = probe.wait_outcome("succeeded", since)
    assert accepted["path"] == "action" and accepted["controller"] == "/" + ACTION
    assert probe.outcomes(since) == ["accepted", "succeeded"]
    assert len(probe.trajectories) == 1  # nothing more on the topic
    arm.wait_for_line("goal succeeded")
    final = np.array(response.trajectory.points[-1].positions)
    assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-9), 5.0)
    assert any(d["name"] == "/planner_node: execution" and d["outcome"] == "succeeded" for d in probe.diagnostics)
    planner.wait_for_line(r"\[execution\] succeeded: plan 2 via action", timeout=5.0)  # stdout lags the records
    assert arm.stop() == 0

    # 3. a stuck arm: the monitor (stalled / tracking_error, then it cancels the goal) or the controller
    #    (the goal's path_tolerance: aborted, PATH_TOLERANCE_VIOLATED), whichever sees it first
    since = len(probe.records)
    arm = ros_process(
        "manip_planner", "sim_arm", params={"initial_positions": START, "action_name": ACTION, "stall_after": 0.3}
    )
    arm.wait_for_line("faults: stall_after 0.3 s")
    probe.states.clear()
    assert probe.spin_until(lambda: len(probe.states) > 5, 20.0)
    probe.spin_until(lambda: False, 1.0)
    probe.plan()
    probe.wait_outcome("accepted", since)
    assert probe.spin_until(lambda: len(probe.outcomes(since)) >= 2, 10.0)
    failure = probe.records[since + 1][1]
    assert failure["level"] == 2  # ERROR
    if failure["outcome"] == "aborted":
        assert failure["error_code_name"] == "PATH_TOLERANCE_VIOLATED", failure
        arm.wait_for_line("goal aborted: PATH_TOLERANCE_VIOLATED")
    else:
        assert failure["outcome"] in ("stalled", "tracking_error"), probe.outcomes(since)
        arm.wait_for_line("goal canceled")  # execution_cancel_on_error
    probe.spin_until(lambda: False, 0.5)
    assert probe.outcomes(since) == ["accepted", failure["outcome"]]  # one outcome per execution
    assert arm.stop() == 0

    assert planner.stop() == 0
    logged = [r["outcome"] for r in _read_records(tmp_path)]
    assert logged == ["sent", "succeeded", "accepted", "succeeded", "accepted", failure["outcome"]]


def test_a_trajectory_the_controller_rejects_is_reported_within_100_ms(ros_process, probe, tmp_path):
    """Issue 7: a tiny FollowJointTrajectory server in the test rejects every goal."""
    from rclpy.action import ActionServer, GoalResponse

    rejected_at = []

    def reject(goal):
        rejected_at.append(time.monotonic())
        return GoalResponse.REJECT

    server = ActionServer(
        probe.node,
        fjt.FollowJointTrajectory,
        "/" + ACTION,
        execute_callback=lambda handle: fjt.make_result(0),
        goal_callback=reject,
    )
    planner = _planner(ros_process, probe, tmp_path)
    deadline = time.monotonic() + 30.0  # until the node has discovered the server (a plan goes to it)
    while not rejected_at:
        assert time.monotonic() < deadline, planner.output
        since = len(probe.records)
        probe.plan(start=START)
        assert probe.spin_until(lambda s=since: len(probe.records) > s, 10.0)
        probe.spin_until(lambda: False, 0.5)
    rejected_at.clear()
    since_warmup = planner.output.count("[execution] rejected")
    delays, node_latencies = [], []
    for k in range(5):
        since = len(probe.records)
        probe.plan(start=START)  # an explicit start: no joint states needed
        received, record = probe.wait_outcome("rejected", since, timeout=10.0)
        assert len(rejected_at) == k + 1
        delays.append(received - rejected_at[-1])
        node_latencies.append(record["latency_s"])
        assert record["path"] == "action" and record["level"] == 2
    print(
        "controller refusal -> record received: "
        + ", ".join(f"{1e3 * d:.1f}" for d in delays)
        + " ms; send -> report in the node: "
        + ", ".join(f"{1e3 * d:.1f}" for d in node_latencies)
        + " ms"
    )
    assert max(delays) < 0.1, delays
    assert max(node_latencies) < 0.1, node_latencies
    deadline = time.monotonic() + 5.0  # the node's log lines arrive through its stdout pipe, after the records
    while planner.output.count("[execution] rejected") < since_warmup + 5 and time.monotonic() < deadline:
        time.sleep(0.05)
    assert planner.output.count("[execution] rejected") == since_warmup + 5
    assert len(probe.trajectories) == planner.output.count("[execution] sent")  # only the warm-up's, if any
    server.destroy()
