"""TrajectoryExecution: FollowJointTrajectory or topic, outcome reports, monitoring (in one process).

The controller side is sim_arm's node class (its FollowJointTrajectory server and topic) or a
tiny server that rejects every goal, on the same executor as the client's node.
"""

from __future__ import annotations

import time

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
from manip_planner.msg_adapters.execution_params import execution_settings_from_values
from manip_planner.msg_adapters.trajectory import seconds_to_duration

fjt = pytest.importorskip("manip_planner.msg_adapters.follow_joint_trajectory")
if not fjt.available():
    pytest.skip("control_msgs is not importable", allow_module_level=True)

from manip_planner.ros.sim_arm import SimArm  # noqa: E402
from manip_planner.ros.trajectory_execution import TrajectoryExecution  # noqa: E402

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
HOME = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
GOAL = [0.4, -1.2, 1.2, -1.9, -1.3, 0.5]
TOPIC = "joint_trajectory_controller/joint_trajectory"


def trajectory(q0=HOME, q1=GOAL, duration=1.0, n_points=11):
    """Rest-to-rest cubic q0 -> q1."""
    q0, q1 = np.asarray(q0), np.asarray(q1)
    msg = JointTrajectory(joint_names=list(JOINTS))
    for t in np.linspace(0.0, duration, n_points):
        s = t / duration
        msg.points.append(
            JointTrajectoryPoint(
                positions=(q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)).tolist(),
                velocities=((q1 - q0) * (6 * s - 6 * s**2) / duration).tolist(),
                time_from_start=seconds_to_duration(t),
            )
        )
    return msg


class Rig:
    """A client node with a TrajectoryExecution, optional controller nodes, one executor."""

    def __init__(self, context, spin_until, namespace="", **settings):
        self.context = context
        self._spin_until = spin_until
        self.node = rclpy.create_node("planner_probe", namespace=namespace, context=context)
        self.settings = execution_settings_from_values(settings)
        self.publisher = self.node.create_publisher(JointTrajectory, TOPIC, QoSProfile(depth=10))
        self.diag_pub = self.node.create_publisher(DiagnosticArray, "/diagnostics", QoSProfile(depth=50))
        self.received = []
        self.node.create_subscription(JointTrajectory, TOPIC, self.received.append, QoSProfile(depth=10))
        self.diagnostics = []
        self.node.create_subscription(
            DiagnosticArray,
            "/diagnostics",
            lambda m: self.diagnostics.extend(d for d in diagnostics_to_dicts(m) if d["name"].endswith(": execution")),
            QoSProfile(depth=50),
        )
        self.execution = TrajectoryExecution(
            self.node, self.publisher, lambda: self.settings, "joint_states", diagnostics=self.diag_pub
        )
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self.others = []

    def add(self, node):
        self.others.append(node)
        self.executor.add_node(node)
        return node

    def sim_arm(self, namespace="", **params):
        values = dict(initial_positions=HOME, action_name="joint_trajectory_controller/follow_joint_trajectory")
        values.update(params)
        overrides = [Parameter(k, value=v) for k, v in values.items()]
        return self.add(SimArm(context=self.context, namespace=namespace, parameter_overrides=overrides))

    def spin_until(self, predicate, timeout=5.0):
        return self._spin_until(self.executor, predicate, timeout, 0.005)

    def outcomes(self):
        return [e.outcome for e in self.execution.events]

    def wait_outcome(self, outcome, timeout=10.0):
        assert self.spin_until(lambda: outcome in self.outcomes(), timeout), f"no {outcome!r}: {self.outcomes()}"
        return next(e for e in self.execution.events if e.outcome == outcome)

    def close(self):
        self.execution.destroy()
        for node in self.others:
            node.destroy_node()
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def rig_factory(rclpy_context, ros_harness):
    rigs = []

    def make(namespace="", **settings):
        rig = Rig(rclpy_context, ros_harness.spin_until, namespace, **settings)
        rigs.append(rig)
        return rig

    yield make
    for rig in rigs:
        rig.close()


def test_accepted_and_succeeded_through_follow_joint_trajectory(rig_factory):
    rig = rig_factory()
    arm = rig.sim_arm()
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    assert rig.execution.send(trajectory(), plan_id=7) == "action"
    accepted = rig.wait_outcome("accepted")
    done = rig.wait_outcome("succeeded")
    assert rig.outcomes() == ["accepted", "succeeded"]
    assert rig.received == []  # nothing on the topic
    assert accepted.values["path"] == "action" and accepted.values["plan_id"] == 7
    assert accepted.values["controller"] == "/joint_trajectory_controller/follow_joint_trajectory"
    assert done.values["monitor"] == "succeeded" and done.values["max_error_rad"] < 0.05
    np.testing.assert_allclose(arm.state_at(arm.get_clock().now().nanoseconds)[0], GOAL, atol=1e-9)
    assert rig.spin_until(lambda: [d["outcome"] for d in rig.diagnostics] == ["accepted", "succeeded"])
    record = rig.diagnostics[-1]
    assert record["name"] == "/planner_probe: execution" and record["level"] == 0 and record["plan_id"] == 7


def test_a_rejected_trajectory_is_reported_within_100_ms(rig_factory):
    from rclpy.action import ActionServer, GoalResponse

    rig = rig_factory()
    server_node = rig.add(rclpy.create_node("rejecting_controller", context=rig.context))
    received = []

    def reject(goal):
        received.append(time.monotonic())
        return GoalResponse.REJECT

    ActionServer(
        server_node,
        fjt.FollowJointTrajectory,
        "joint_trajectory_controller/follow_joint_trajectory",
        execute_callback=lambda handle: fjt.make_result(0),
        goal_callback=reject,
    )
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    latencies = []
    for _ in range(5):
        rig.execution.events.clear()
        t0 = time.monotonic()
        assert rig.execution.send(trajectory()) == "action"
        event = rig.wait_outcome("rejected", timeout=5.0)
        latencies.append(event.monotonic - t0)
        assert 0.0 < event.values["latency_s"] <= event.monotonic - t0
    print(f"rejection reported after {', '.join(f'{1e3 * x:.1f}' for x in latencies)} ms")
    assert len(received) == 5
    assert max(latencies) < 0.1, latencies  # issue 7: reported within 100 ms
    assert rig.spin_until(lambda: sum(d["outcome"] == "rejected" for d in rig.diagnostics) == 5)
    assert all(d["level"] == 2 for d in rig.diagnostics if d["outcome"] == "rejected")  # ERROR


def test_topic_when_no_server_is_discovered(rig_factory):
    rig = rig_factory()
    rig.sim_arm(action_name="")  # the topic only
    rig.spin_until(lambda: False, 0.3)
    assert not rig.execution.server_ready
    assert rig.execution.send(trajectory(), plan_id=3) == "topic"
    assert rig.wait_outcome("sent").values["controller"] == "/" + TOPIC
    done = rig.wait_outcome("succeeded")
    assert done.values["path"] == "topic" and done.values["n_measurements"] > 50
    assert len(rig.received) == 1


def test_execution_mode_topic_ignores_the_server(rig_factory):
    rig = rig_factory(execution_mode="topic")
    rig.sim_arm()
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    assert rig.execution.send(trajectory()) == "topic"  # the server is there but not used
    rig.wait_outcome("succeeded")
    assert len(rig.received) == 1


def test_execution_mode_action_without_a_server_sends_nothing(rig_factory):
    rig = rig_factory(execution_mode="action")
    rig.spin_until(lambda: False, 0.3)
    assert rig.execution.send(trajectory()) == "none"
    assert rig.outcomes() == ["no_controller"]
    rig.spin_until(lambda: False, 0.2)
    assert rig.received == []


def test_a_slow_arm_is_a_tracking_error_on_the_topic(rig_factory):
    rig = rig_factory(execution_path_tolerance=0.05)
    rig.sim_arm(action_name="", speed_factor=0.5)
    rig.spin_until(lambda: False, 0.3)
    rig.execution.send(trajectory())
    event = rig.wait_outcome("tracking_error")
    assert "path tolerance 0.05" in event.message
    assert event.values["max_error_rad"] > 0.05 and event.values["path"] == "topic"


def test_a_stuck_arm_is_stalled_and_its_goal_canceled(rig_factory):
    rig = rig_factory()
    arm = rig.sim_arm(stall_after=0.2)
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    rig.execution.send(trajectory(HOME, [0.05] + HOME[1:], duration=3.0))  # slow: the error stays small
    rig.wait_outcome("accepted")
    event = rig.wait_outcome("stalled")
    assert event.values["max_error_rad"] < 0.1 and "moved 0 rad" in event.message
    assert rig.spin_until(lambda: arm._goal is None, 3.0)  # canceled: the arm holds position
    assert "canceled" not in rig.outcomes()  # the cancel the monitor asked for is not a second outcome


def test_no_joint_states_is_no_feedback(rig_factory):
    rig = rig_factory(execution_feedback_timeout=0.2)
    rig.execution.send(trajectory())
    event = rig.wait_outcome("no_feedback", timeout=3.0)
    assert "since the start" in event.message


def test_a_newer_trajectory_preempts(rig_factory):
    rig = rig_factory()
    arm = rig.sim_arm()
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    rig.execution.send(trajectory(duration=2.0), plan_id=1)
    rig.wait_outcome("accepted")
    rig.spin_until(lambda: False, 0.3)
    here = arm.state_at(arm.get_clock().now().nanoseconds)[0]
    rig.execution.send(trajectory(here, HOME, duration=1.5), plan_id=2)  # a replan: back home from here
    rig.wait_outcome("preempted")
    assert rig.spin_until(lambda: rig.outcomes().count("accepted") == 2), rig.outcomes()
    assert rig.spin_until(lambda: "succeeded" in rig.outcomes(), 5.0), rig.outcomes()
    first = [e for e in rig.execution.events if e.values["plan_id"] == 1]
    assert [e.outcome for e in first] == ["accepted", "preempted"]
    second = [e for e in rig.execution.events if e.values["plan_id"] == 2]
    assert [e.outcome for e in second] == ["accepted", "succeeded"]
    assert rig.spin_until(lambda: np.allclose(arm.state_at(arm.get_clock().now().nanoseconds)[0], HOME), 2.0)


def test_namespaced_planner_and_arms_do_not_cross_talk(rig_factory):
    """Relative names: /arm1's planner reaches /arm1's controller and monitors /arm1's joint states only."""
    rig = rig_factory(namespace="/arm1")
    arm1 = rig.sim_arm(namespace="/arm1")
    arm2 = rig.sim_arm(namespace="/arm2")
    assert rig.spin_until(lambda: rig.execution.server_ready, 10.0)
    assert rig.execution.send(trajectory()) == "action"
    accepted = rig.wait_outcome("accepted")
    rig.wait_outcome("succeeded")
    assert accepted.values["controller"] == "/arm1/joint_trajectory_controller/follow_joint_trajectory"
    now = arm1.get_clock().now().nanoseconds
    np.testing.assert_allclose(arm1.state_at(now)[0], GOAL, atol=1e-9)
    np.testing.assert_allclose(arm2.state_at(now)[0], HOME, atol=0)
