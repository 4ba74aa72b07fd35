"""The planner node's run log against a real planner_node process: kill -9, offered QoS, command topic name."""

from __future__ import annotations

import signal
import subprocess
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import PointStamped
from rclpy.executors import SingleThreadedExecutor

from manip_planner.msg_adapters.diagnostics import diagnostics_to_dicts
from manip_planner.ros.run_log import LOG_PREFIX, log_topic_name
from manip_planner.scenarios import UNCONSTRAINED

START = list(UNCONSTRAINED.start_q)
GOAL = tuple(UNCONSTRAINED.goal_position)
COMMAND_TOPIC = "/joint_trajectory_controller/joint_trajectory"


def test_log_topic_name():
    traj = "trajectory_msgs/msg/JointTrajectory"
    assert log_topic_name(COMMAND_TOPIC, traj, "/planner_node") == LOG_PREFIX + COMMAND_TOPIC
    assert log_topic_name("/arm/arm_controller/joint_trajectory", traj, "/arm/planner_node") == (
        "/manip_planner/log/arm/arm_controller/joint_trajectory"
    )
    assert log_topic_name("/planner_node/plan/trajectory", traj, "/planner_node") == "/planner_node/plan/trajectory"
    assert log_topic_name(LOG_PREFIX + COMMAND_TOPIC, traj, "/planner_node") == LOG_PREFIX + COMMAND_TOPIC
    assert log_topic_name("/joint_states", "sensor_msgs/msg/JointState", "/planner_node") == "/joint_states"


def _read_with_rosbags(folder: Path):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    with AnyReader([folder], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        connections = {c.topic: c for c in reader.connections}
        messages = [(c.topic, reader.deserialize(raw, c.msgtype)) for c, _, raw in reader.messages()]
    return connections, messages


def test_kill_9_mid_run_keeps_every_completed_plan_readable_by_rosbags(
    ros_process, rclpy_context, ros_harness, tmp_path
):
    from manip_planner_msgs.srv import PlanTrajectory

    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": START})
    planner = ros_process("manip_planner", "planner_node", params={"log_directory": str(tmp_path)})
    planner.wait_for_line("planner_node.*ready", timeout=60.0)
    arm.wait_for_line("sim_arm ready", timeout=30.0)

    node = rclpy.create_node("run_log_probe", context=rclpy_context)
    records = []
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: records.extend(d for d in diagnostics_to_dicts(m) if d["name"].endswith(": plan")),  # plan records
        10,
    )
    goals = node.create_publisher(PointStamped, "/goal_point", 10)
    client = node.create_client(PlanTrajectory, "/planner_node/plan")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    spin_until = ros_harness.spin_until
    assert spin_until(executor, lambda: goals.get_subscription_count() > 0 and client.service_is_ready(), 20.0)
    time.sleep(1.0)  # joint states reach the planner

    def goal(x, y, z):
        msg = PointStamped()
        msg.header.frame_id = "base_link"
        msg.point.x, msg.point.y, msg.point.z = float(x), float(y), float(z)
        return msg

    def topic_records():
        return sum(r.get("source") == "topic" for r in records)

    deadline = time.monotonic() + 30.0  # until the planner has the arm's joint states
    while not any(
        r.get("error_code") not in (None, "", "no_joint_state") or r.get("status") != "rejected" for r in records
    ):
        assert time.monotonic() < deadline, planner.output
        n = topic_records()
        goals.publish(goal(*GOAL))
        assert spin_until(executor, lambda n=n: topic_records() > n, 60.0), planner.output
        spin_until(executor, lambda: False, 0.2)
    sent = [(GOAL[0], GOAL[1] - 0.1, GOAL[2] + 0.1), (0.8, 0.3, 0.5), (GOAL[0] - 0.05, GOAL[1], GOAL[2])]
    for point in sent:
        n = topic_records()
        goals.publish(goal(*point))
        assert spin_until(executor, lambda n=n: topic_records() > n, 60.0), planner.output
        spin_until(executor, lambda: False, 0.3)
    request = PlanTrajectory.Request()
    request.goal = goal(*GOAL)
    future = client.call_async(request)
    assert spin_until(executor, future.done, 60.0)
    assert spin_until(executor, lambda: any(r.get("source") == "service" for r in records), 20.0)
    completed = {int(r["plan_id"]) for r in records}
    assert len(completed) == len(records) >= len(sent) + 2

    goals.publish(goal(0.7, -0.2, 0.6))  # a plan in progress when the process dies
    spin_until(executor, lambda: False, 0.05)
    planner.proc.send_signal(signal.SIGKILL)
    assert planner.wait(timeout=10.0) == -signal.SIGKILL
    node.destroy_node()

    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    assert (bag / "metadata.yaml").is_file()  # kept current during the run
    repaired = False
    try:
        connections, messages = _read_with_rosbags(bag)
    except Exception:  # noqa: BLE001 - the kill hit the write itself: reindex, as documented
        exe = ros_harness.resolve_executable("manip_planner", "reindex")
        run = subprocess.run(
            [str(exe), str(bag)], env=ros_harness.ros_run_env(), capture_output=True, text=True, timeout=60
        )
        assert run.returncode == 0, run.stdout + run.stderr
        repaired = True
        connections, messages = _read_with_rosbags(bag)
    print(f"run log after kill -9: read by rosbags {'after reindex' if repaired else 'as it was'}")
    logged = [
        {kv.key: kv.value for kv in status.values}
        for topic, msg in messages
        if topic == "/diagnostics"
        for status in msg.status
    ]
    logged_ids = {int(r["plan_id"]) for r in logged}
    assert completed <= logged_ids, (completed, logged_ids, repaired)
    counts = {t: c.msgcount for t, c in connections.items()}
    assert counts["/goal_point"] >= len(sent) and counts["/planner_node/plan/goal"] >= 1

    # the controller command topic is recorded under a name no controller listens to
    assert COMMAND_TOPIC not in connections
    executed = sum(r.get("executed") == "true" for r in logged)
    assert executed >= 1, [(r.get("source"), r.get("status"), r.get("error_code"), r.get("executed")) for r in logged]
    assert counts[LOG_PREFIX + COMMAND_TOPIC] == executed

    # /joint_states with the QoS sim_arm offers (reliable), not the node's subscription (best effort)
    offered = connections["/joint_states"].ext.offered_qos_profiles
    assert [(q.reliability.name, q.durability.name) for q in offered] == [("RELIABLE", "VOLATILE")]
    own = connections[LOG_PREFIX + COMMAND_TOPIC].ext.offered_qos_profiles  # the node's own publisher
    assert [q.reliability.name for q in own] == ["RELIABLE"]  # history/depth: as the middleware reports them


@pytest.mark.parametrize("record_events", [False, True])
def test_service_introspection_is_enabled_and_events_recorded_on_request(
    record_events, colcon_install, rclpy_context, ros_harness, tmp_path
):
    """In process: a RunLog on a node with a service; events are published, and recorded when asked."""
    from std_srvs.srv import Trigger

    from manip_planner.ros.bag import read_bag
    from manip_planner.ros.run_log import RunLog

    class Settings:
        log_directory = str(tmp_path)
        values = {"log_directory": str(tmp_path)}

    server = rclpy.create_node("introspected", context=rclpy_context)
    server.settings = Settings()
    server.settings_topic = "/introspected/settings"
    server.create_service(Trigger, "~/do", lambda req, resp: setattr(resp, "success", True) or resp)
    log = RunLog(server, record_service_events=record_events)
    log.settings_changed()  # opens the bag, as the node does at start-up
    client_node = rclpy.create_node("caller", context=rclpy_context)
    events = []
    client_node.create_subscription(Trigger.Event, "/introspected/do/_service_event", events.append, 10)
    client = client_node.create_client(Trigger, "/introspected/do")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(server)
    executor.add_node(client_node)
    assert ros_harness.spin_until(executor, client.service_is_ready, 10.0)
    future = client.call_async(Trigger.Request())
    assert ros_harness.spin_until(executor, future.done, 10.0) and future.result().success
    assert ros_harness.spin_until(executor, lambda: len(events) >= 2, 10.0)  # request received, response sent
    assert events[-1].response and events[-1].response[0].success  # CONTENTS: the payload is in the event
    ros_harness.spin_until(executor, lambda: False, 0.5)
    log.close()
    topics = [t for t, _, _ in read_bag(next(tmp_path.iterdir()))]
    assert ("/introspected/do/_service_event" in topics) == record_events
    server.destroy_node()
    client_node.destroy_node()


class _FakeNode:
    """What :class:`RunLog` reads from the planner node, without a ROS graph."""

    services: list = []
    settings_topic = "/planner_node/settings"

    def __init__(self, directory):
        from types import SimpleNamespace

        self.settings = SimpleNamespace(log_directory=str(directory), values={"sample_rate": 100.0})

    def get_name(self):
        return "planner_node"

    def get_fully_qualified_name(self):
        return "/planner_node"

    def get_publishers_info_by_topic(self, topic):
        return []

    def get_logger(self):
        return rclpy.logging.get_logger("run_log_test")


def test_quiet_writes_wait_before_each_message_and_write_them_all(tmp_path):
    from std_msgs.msg import String

    from manip_planner.ros.bag.reader import read_bag
    from manip_planner.ros.run_log import QuietWrites, RunLog

    log = RunLog(_FakeNode(tmp_path))
    seen = []  # messages in the bag writer each time the writer waited
    writes = QuietWrites(log, lambda: seen.append(log._logger.message_count))
    items = [(f"/t{k}", String(data=f"m{k}"), 1_000 + k) for k in range(3)]
    writes.write_many(items)
    path = log.path
    log.close()
    assert seen == [1, 2, 3]  # after the settings record, before each of the three messages
    got = [(topic, msg.data, stamp) for topic, msg, stamp in read_bag(path) if topic != _FakeNode.settings_topic]
    assert got == [(topic, msg.data, stamp) for topic, msg, stamp in items]
