"""planner_node as a process (started as `ros2 run manip_planner planner_node` would start it).

Two node set-ups are shared by the tests of this module (each on its own ROS domain):

* ``system``: sim_arm (at the paper's nearly singular UR10 start) and planner_node;
* ``lonely``: planner_node alone, whose /joint_states the test publishes itself (no
  joint state yet, stale, NaN, wrong lengths, missing joints).

Every bad input of issue 3 is driven through the real node; after each the node must
still answer a good request. The run logs are read back with rosbags at the end. The
lifecycle (``autostart:=false``, then configure / activate / deactivate / cleanup /
shutdown through the node's lifecycle services) is driven on a node of its own.
"""

from __future__ import annotations

import math
import os
import re
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory
from visualization_msgs.msg import Marker

from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.msg_adapters.trajectory import duration_to_seconds
from manip_planner.scenarios import UNCONSTRAINED
from manip_planner_msgs.srv import PlanTrajectory

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"
LOGGED_TRAJECTORY_TOPIC = "/manip_planner/log" + TRAJECTORY_TOPIC  # run logs never replay onto a controller
START = list(UNCONSTRAINED.start_q)
GOAL = tuple(UNCONSTRAINED.goal_position)
ROBOT = RobotModel.ur10()
#: The URDF's limits without acceleration limits, used by test_fault_injection.py (whose
#: scenarios predate acceleration-limited planning); the tests here use the shipped limits.
VELOCITY_ONLY_LIMITS = str(Path(__file__).with_name("data") / "joint_limits_ur10_velocity_only.yaml")


@pytest.fixture(scope="module")
def system(colcon_install, ros_harness, tmp_path_factory):
    logs = tmp_path_factory.mktemp("system_logs")
    # both nodes with the shipped joint limits (config/joint_limits_ur10.yaml: 10 rad/s^2): the
    # plans, iSAM2 updates included, are checked against them by the node and the arm
    params = {
        "log_directory": str(logs),
        "joint_state_timeout": 1.0,
        # generous: these tests are about replanning, not freshness (test_fault_injection.py is)
        "replan_max_state_age": 0.5,
    }
    with ros_harness.planner_system(
        params, arm_params={"initial_positions": START}, ready=lambda p: p.goal_pub.get_subscription_count() > 0
    ) as system:
        system.logs = logs
        yield system


@pytest.fixture(scope="module")
def lonely(colcon_install, ros_harness, tmp_path_factory):
    logs = tmp_path_factory.mktemp("lonely_logs")
    params = {"log_directory": str(logs), "joint_state_timeout": 0.5}
    with ros_harness.planner_system(params, ready=lambda p: p.js_pub.get_subscription_count() > 0) as lonely:
        lonely.logs = logs
        yield lonely


def _check_controller_trajectory(traj, duration=None):
    """What joint_trajectory_controller accepts (issue 3, section 2)."""
    assert list(traj.joint_names) == JOINTS
    assert (traj.header.stamp.sec, traj.header.stamp.nanosec) == (0, 0)
    times = np.array([duration_to_seconds(p.time_from_start) for p in traj.points])
    assert times[0] == 0.0 and np.all(np.diff(times) > 0)
    for p in traj.points:
        assert len(p.positions) == len(p.velocities) == 6
    assert np.all(np.abs(traj.points[-1].velocities) <= 1e-2)  # at rest (0 below 1e-4 rad/s)
    if duration is not None:
        assert times[-1] == pytest.approx(duration)


def _assert_still_serving(probe):
    response = probe.call(goal=GOAL, start=START)
    assert response.success, response.message


# ---------------------------------------------------------------------- the happy paths
def test_the_node_is_active_after_a_plain_start(system, ros_harness):
    get_state, _ = _lifecycle(system.probe.node, system.probe.executor, ros_harness)
    assert get_state() == "active"


def test_service_plan_succeeds_and_beats_plain_gpmp2(system):
    probe = system.probe
    ours = probe.call()  # start = latest /joint_states (the sim arm at the nearly singular start)
    assert ours.success and ours.error_code == "", ours.message
    _check_controller_trajectory(ours.trajectory, duration=2.0)
    assert len(ours.manipulability) == len(ours.trajectory.points) == 201
    assert ours.goal_error < 1e-3 and ours.planning_time > 0.0
    # the first point is the start (up to the soft start prior)
    np.testing.assert_allclose(ours.trajectory.points[0].positions, START, atol=1e-4)
    plain = probe.call(use_singularity_avoidance=False)
    assert plain.success, plain.message
    assert ours.mean_manipulability > 1.3 * plain.mean_manipulability
    assert min(ours.manipulability) > min(plain.manipulability)
    assert not probe.trajectories  # execute=false: nothing was sent to the controller
    assert probe.spin_until(
        lambda: sum(d.get("source") == "service" and d.get("status") != "rejected" for d in probe.diagnostics) >= 2, 5.0
    )
    record = [d for d in probe.diagnostics if d.get("source") == "service" and d.get("status") != "rejected"][0]
    assert record["status"] in ("converged", "iteration_limit") and record["mean_manipulability"] == pytest.approx(
        ours.mean_manipulability
    )
    # the record is written after the response was sent: it carries the times of that answer
    assert record["sent_s"] >= record["resumed_s"] >= 0.0
    # a sanity bound on the service's own overhead (the overhead figures are in scripts/bench_node.py);
    # generous, as the first call also builds the worker's planner and the machine may be loaded
    assert ours.elapsed - ours.planning_time < 1.0


def test_moved_goal_during_execution_replans_on_isam2(system):
    probe = system.probe
    # from the nearly singular start (the arm is still there): the paper's goal, then moved by ~5 cm
    first, moved = GOAL, (1.0, 0.6, 0.25)
    n_traj = len(probe.trajectories)
    start_q = probe.position()
    probe.publish_goal(first)
    assert probe.spin_until(lambda: len(probe.trajectories) > n_traj, 60.0), system.planner.output
    # the arm is executing: it has left the start (conditions, not fixed waits, under load)
    assert probe.spin_until(lambda: np.linalg.norm(probe.position() - start_q) > 0.02, 30.0)
    probe.publish_goal(moved)
    assert probe.spin_until(lambda: probe.topic_record(moved) is not None, 60.0), system.planner.output
    record = probe.topic_record(moved)
    assert record["method"] == "isam2", {k: record.get(k) for k in ("isam2_status", "isam2_message", "t_exec_s")}
    assert record["executed"] and 0 < record["fixed_index"] < 10
    # the record and the trajectory travel on different topics: wait for the trajectory too
    assert probe.spin_until(lambda: len(probe.trajectories) > n_traj + 1, 30.0)
    replan = probe.trajectories[n_traj + 1]
    _check_controller_trajectory(replan, duration=2.0 - record["t_fixed_s"])
    final = np.array(replan.points[-1].positions)
    assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-6), 30.0)
    tool = ROBOT.tool_position(ROBOT.create_data(), probe.position())
    assert np.linalg.norm(tool - np.array(moved)) < 1e-3


def test_goal_topic_publishes_a_trajectory_and_the_arm_arrives(system):
    probe = system.probe
    goal = (0.6, -0.5, 0.6)
    n_traj = len(probe.trajectories)
    probe.publish_goal(goal)
    assert probe.spin_until(lambda: len(probe.trajectories) > n_traj, 60.0), system.planner.output
    traj = probe.trajectories[n_traj]
    _check_controller_trajectory(traj)
    final = np.array(traj.points[-1].positions)
    assert probe.spin_until(lambda: np.allclose(probe.position(), final, atol=1e-6), 30.0)
    tool = ROBOT.tool_position(ROBOT.create_data(), probe.position())
    assert np.linalg.norm(tool - np.array(goal)) < 1e-3
    assert probe.spin_until(lambda: probe.topic_record(goal) is not None, 30.0)  # the reporter is asynchronous
    record = probe.topic_record(goal)
    assert record["executed"] and record["method"].startswith("batch")  # arm was idle
    # markers: the tool path, one colored vertex per trajectory point, in the base frame
    assert probe.spin_until(lambda: probe.markers and len(probe.markers[-1].markers) > 0, 30.0)
    path = next(m for m in probe.markers[-1].markers if m.ns == "tool_path")
    assert path.type == Marker.LINE_STRIP and path.header.frame_id == "base_link"
    assert len(path.points) == len(path.colors) == len(traj.points)
    assert path.points[-1].x == pytest.approx(goal[0], abs=1e-3)


def test_goal_flood_is_coalesced_and_the_service_stays_responsive(system):
    probe = system.probe
    since = len(probe.diagnostics)
    goals = [(0.55 + 0.001 * i, -0.45, 0.6) for i in range(60)]
    for goal in goals[:30]:
        probe.publish_goal(goal)
        probe.spin_for(0.004)
    during = probe.call(goal=(0.6, -0.55, 0.55))
    for goal in goals[30:]:
        probe.publish_goal(goal)
        probe.spin_for(0.004)
    assert during.success, during.message
    assert during.elapsed - during.planning_time < 0.5
    assert probe.spin_until(lambda: probe.topic_record(goals[-1], since) is not None, 20.0), (
        "the last goal of the flood was not planned"
    )
    planned = [d for d in probe.diagnostics[since:] if d.get("source") == "topic"]
    assert len(planned) < len(goals)
    assert probe.topic_record(goals[-1], since)["coalesced_goals"] > 0


# ---------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "fields, code, words",
    [
        (dict(goal=(math.nan, 0.0, 0.5)), "invalid_goal", "nan"),
        (dict(goal=(0.5, math.inf, 0.5)), "invalid_goal", "inf"),
        (dict(frame="camera_link"), "unknown_frame", "'camera_link'"),  # not the UR10's `world` link
        (dict(goal=(3.0, 0.0, 0.5)), "goal_unreachable", "reach"),
        (dict(start=[0.0, -1.2, math.nan, -1.2, 0.0, 0.0]), "invalid_joint_state", "elbow_joint"),
        (dict(start=[0.0, -1.2, 0.1, -1.2, 0.0]), "joint_state_size_mismatch", "5 entries"),
        (dict(start=[0.0, -1.2, 0.1, -1.2, 0.0], names=JOINTS[:5]), "missing_joints", "wrist_3_joint"),
        (dict(start=[0.0, -1.2, 0.1, -1.2, 0.0, 9.0]), "start_out_of_limits", "wrist_3_joint"),
        (dict(duration=-1.0), "invalid_duration", "-1.0"),
    ],
    ids=[
        "nan_goal",
        "inf_goal",
        "unknown_frame",
        "unreachable",
        "nan_start",
        "length_mismatch",
        "missing_joints",
        "start_out_of_limits",
        "negative_duration",
    ],
)
def test_bad_service_requests_get_specific_errors(system, fields, code, words):
    response = system.probe.call(**fields)
    assert not response.success
    assert response.error_code == code, response.message
    assert words in response.message
    system.planner.wait_for_line(rf"\[{code}\] service", timeout=5.0)
    _assert_still_serving(system.probe)


def test_bad_goals_on_the_topic_are_reported_and_skipped(system):
    probe = system.probe
    start = len(system.planner.lines())
    since = len(probe.diagnostics)
    probe.publish_goal((math.nan, 0.0, 0.5))
    system.planner.wait_for_line(r"\[invalid_goal\] topic", timeout=5.0, start=start)
    probe.publish_goal((0.6, -0.6, 0.5), frame="map")
    system.planner.wait_for_line(r"\[unknown_frame\] topic.*'map'", timeout=5.0, start=start)
    assert probe.spin_until(
        lambda: (
            len([d for d in probe.diagnostics[since:] if d.get("status") == "rejected" and d.get("source") == "topic"])
            >= 2
        ),
        5.0,
    )
    codes = [
        d["error_code"]
        for d in probe.diagnostics[since:]
        if d.get("status") == "rejected" and d.get("source") == "topic"
    ]
    assert codes[:2] == ["invalid_goal", "unknown_frame"]
    _assert_still_serving(probe)


def test_a_plan_that_does_not_converge_is_an_error(system):
    probe = system.probe
    # plain GPMP2 without feasibility rounds: otherwise the rounds and the GPMP2 fallback
    # (METHOD.md sections 10, 12) reach even 1e-9 m within the iteration limit
    assert all(r.successful for r in probe.set_params(max_iterations=1, goal_tolerance=1e-9, feasibility_rounds=0))
    try:
        response = probe.call(goal=GOAL, start=START, use_singularity_avoidance=False)
        assert not response.success
        assert response.error_code == "goal_not_reached", response.message
        assert "tolerance" in response.message
        assert len(response.trajectory.points) > 0  # returned for inspection
    finally:
        assert all(
            r.successful for r in probe.set_params(max_iterations=100, goal_tolerance=1e-3, feasibility_rounds=3)
        )
    _assert_still_serving(probe)


@pytest.mark.parametrize(
    "values, words",
    [
        (dict(qc=-1.0), "qc"),
        (dict(solver="adam"), "solver='adam'"),
        (dict(obstacles=["{type: cone, center: [0, 0, 1]}"]), "obstacles[0]"),
        (dict(tool_frame="no_such_frame"), "no_such_frame"),
        (dict(sample_rate=0.0), "sample_rate"),
        (dict(n_support=2.5), "INTEGER"),
        (dict(trajectory_topic="/other"), "read-only"),
    ],
    ids=["negative_qc", "unknown_solver", "bad_obstacle", "unknown_tool_frame", "zero_rate", "wrong_type", "read_only"],
)
def test_invalid_parameters_are_rejected_with_a_reason(system, values, words):
    results = system.probe.set_params(**values)
    assert not results[0].successful
    assert words in results[0].reason
    _assert_still_serving(system.probe)


def test_parameter_changes_apply_to_the_next_plan(system):
    probe = system.probe
    assert probe.set_params(duration=3.0, sample_rate=50.0)[0].successful
    try:
        response = probe.call(goal=GOAL, start=START, duration=3.0)
        assert response.success
        _check_controller_trajectory(response.trajectory, duration=3.0)
        assert len(response.trajectory.points) == 151
        sphere = "{type: sphere, name: ball, center: [-0.8, -0.8, 0.3], radius: 0.1}"
        assert probe.set_params(obstacles=[sphere])[0].successful
        n_markers = len(probe.markers)
        response = probe.call(goal=GOAL, start=START)
        assert response.success, response.message
        assert probe.spin_until(lambda: len(probe.markers) > n_markers, 5.0)
        ball = [m for m in probe.markers[-1].markers if m.ns == "obstacles"]
        assert len(ball) == 1 and ball[0].type == Marker.SPHERE and ball[0].scale.x == pytest.approx(0.2)
    finally:
        assert probe.set_params(duration=2.0, sample_rate=100.0, obstacles=[""])[0].successful


def test_unwritable_log_directory_is_reported_once_and_planning_continues(system, tmp_path):
    probe = system.probe
    blocker = tmp_path / "a_file"
    blocker.write_text("not a directory")
    start = len(system.planner.lines())
    assert probe.set_params(log_directory=str(blocker / "logs"))[0].successful
    try:
        for _ in range(2):
            response = probe.call(goal=GOAL, start=START)
            assert response.success, response.message
        errors = [line for line in system.planner.lines()[start:] if "[log_unwritable]" in line]
        assert len(errors) == 1, system.planner.output
        assert str(blocker) in errors[0]
        assert probe.spin_until(lambda: probe.diagnostics and probe.diagnostics[-1].get("log_error"), 5.0)
    finally:
        assert probe.set_params(log_directory=str(system.logs))[0].successful


# ---------------------------------------------------------------------- the node's own joint states
def test_no_joint_state_yet(lonely):
    response = lonely.probe.call()
    assert (response.success, response.error_code) == (False, "no_joint_state")
    assert "/joint_states" in response.message
    lonely.probe.publish_goal(GOAL)
    lonely.planner.wait_for_line(r"\[no_joint_state\] topic", timeout=5.0)
    assert lonely.probe.call(start=START).success  # an explicit start needs no /joint_states


def _publish_state(probe, names, position, velocity=(), age=0.0):
    msg = JointState()
    now = probe.node.get_clock().now().nanoseconds - int(age * 1e9)
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(now, 1_000_000_000)
    msg.name = list(names)
    msg.position = [float(v) for v in position]
    msg.velocity = [float(v) for v in velocity]
    probe.js_pub.publish(msg)
    probe.spin_for(0.2)


@pytest.mark.parametrize(
    "names, position, velocity, age, code, words",
    [
        (JOINTS, [0.0, -1.2, math.nan, -1.2, 0.0, 0.0], (), 0.0, "invalid_joint_state", "elbow_joint"),
        (JOINTS, [0.0, -1.2, 0.1, -1.2, 0.0, 0.0], [0.0] * 6, 5.0, "stale_joint_state", "5."),
        (JOINTS, [0.0, -1.2, 0.1, -1.2, 0.0], (), 0.0, "joint_state_size_mismatch", "5 entries"),
        (JOINTS, START, [0.0, 0.0, math.inf, 0.0, 0.0, 0.0], 0.0, "invalid_joint_state", "velocity"),
        (JOINTS[1:], START[1:], (), 0.0, "missing_joints", "shoulder_pan_joint"),
    ],
    ids=["nan_position", "stale", "length_mismatch", "inf_velocity", "missing_joints"],
)
def test_bad_joint_states_get_specific_errors(lonely, names, position, velocity, age, code, words):
    probe = lonely.probe
    _publish_state(probe, names, position, velocity, age)
    response = probe.call()
    assert (response.success, response.error_code) == (False, code), response.message
    assert words in response.message
    _publish_state(probe, list(reversed(JOINTS)) + ["gripper_joint"], list(reversed(START)) + [math.nan])
    good = probe.call()  # any joint order, extra joints ignored
    assert good.success, good.message
    np.testing.assert_allclose(good.trajectory.points[0].positions, START, atol=1e-4)


def test_stale_joint_state_by_receive_time(lonely):
    probe = lonely.probe
    msg = JointState(name=JOINTS, position=START)  # zero stamp: aged from its receipt
    probe.js_pub.publish(msg)
    probe.spin_for(0.1)
    assert probe.call().success
    probe.spin_for(0.7)  # joint_state_timeout is 0.5 s
    response = probe.call()
    assert response.error_code == "stale_joint_state", response.message


def test_joint_state_stamped_in_the_future_is_refused(lonely):
    probe = lonely.probe
    _publish_state(probe, JOINTS, START, age=-2.0)  # 2 s ahead of the clock (tolerance 0.1 s)
    response = probe.call()
    assert (response.success, response.error_code) == (False, "invalid_joint_state"), response.message
    assert "joint_state.header.stamp" in response.message and "future" in response.message
    probe.publish_goal(GOAL)
    lonely.planner.wait_for_line(r"\[invalid_joint_state\] topic.*future", timeout=10.0)
    _publish_state(probe, JOINTS, START, age=-0.05)  # within the tolerance
    assert probe.call().success


# ---------------------------------------------------------------------- run logs
def _read_with_rosbags(folder):
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    messages = []
    with AnyReader([Path(folder)], default_typestore=store) as reader:
        for connection in reader.connections:
            assert connection.ext.offered_qos_profiles, connection.topic  # channel QoS metadata
        for connection, _stamp, raw in reader.messages():
            messages.append((connection.topic, connection.msgtype, reader.deserialize(raw, connection.msgtype)))
    return messages


def test_run_logs_read_back_with_rosbags_after_sigint_and_sigterm(system, lonely):
    import signal

    for probe in (system.probe, lonely.probe):  # collect the last diagnostics records
        probe.spin_for(0.5)
    assert system.planner.stop() == 0  # SIGINT
    lonely.planner.proc.send_signal(signal.SIGTERM)
    assert lonely.planner.wait(timeout=10.0) == 0
    bags = sorted(p for p in system.logs.iterdir() if p.is_dir())
    assert bags, "no run log"
    messages = [m for bag in bags for m in _read_with_rosbags(bag)]
    topics = {(t, ty) for t, ty, _ in messages}
    for expected in [
        ("/joint_states", "sensor_msgs/msg/JointState"),
        ("/goal_point", "geometry_msgs/msg/PointStamped"),
        (LOGGED_TRAJECTORY_TOPIC, "trajectory_msgs/msg/JointTrajectory"),
        ("/diagnostics", "diagnostic_msgs/msg/DiagnosticArray"),
        ("/planner_node/settings", "std_msgs/msg/String"),
        ("/planner_node/plan/goal", "geometry_msgs/msg/PointStamped"),
        ("/planner_node/plan/start", "sensor_msgs/msg/JointState"),
        ("/planner_node/plan/trajectory", "trajectory_msgs/msg/JointTrajectory"),
    ]:
        assert expected in topics
    records = [{kv.key: kv.value for kv in m.status[0].values} for t, _, m in messages if t == "/diagnostics"]
    # every plan made while logging was possible is in the log (plan ids run 1, 2, ...)
    logged_ids = {int(r["plan_id"]) for r in records}
    unlogged = {d["plan_id"] for d in system.probe.diagnostics if d.get("log_error")}
    assert logged_ids | unlogged == set(range(1, max(logged_ids | unlogged) + 1))
    assert {d["plan_id"] for d in system.probe.diagnostics} - unlogged <= logged_ids
    assert {r["status"] for r in records} >= {"converged", "rejected", "goal_not_reached"}
    assert any(r.get("method") == "isam2" for r in records)
    executed = [m for t, _, m in messages if t == LOGGED_TRAJECTORY_TOPIC]
    assert len(executed) == sum(r.get("executed") == "true" for r in records)
    lonely_bags = sorted(p for p in lonely.logs.iterdir() if p.is_dir())
    lonely_records = [m for bag in lonely_bags for t, _, m in _read_with_rosbags(bag) if t == "/diagnostics"]
    lonely_ids = {int(kv.value) for m in lonely_records for kv in m.status[0].values if kv.key == "plan_id"}
    assert lonely_ids == set(range(1, len(lonely_records) + 1)) and len(lonely_ids) > 5


def test_robot_description_topic_and_a_log_that_survives_kill_9(
    colcon_install, ros_process, rclpy_context, ros_harness, tmp_path
):
    import signal

    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    from manip_planner.ros.bag_log import read_bag

    planner = ros_process(
        "manip_planner",
        "planner_node",
        params={
            "log_directory": str(tmp_path),
            "robot_description_topic": "/robot_description",
        },
    )
    node = rclpy.create_node("description_publisher", context=rclpy_context)
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    pub = node.create_publisher(String, "/robot_description", latched)
    pub.publish(String(data=ROBOT.urdf_xml))  # as robot_state_publisher does
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    planner.wait_for_line("planner_node.*ready", timeout=60.0)
    planner.wait_for_line(r"parameters changed \(robot_description\)", timeout=10.0)
    client = node.create_client(PlanTrajectory, "/planner_node/plan")
    req = PlanTrajectory.Request()
    req.start.name, req.start.position = JOINTS, START
    req.goal.point.x, req.goal.point.y, req.goal.point.z = GOAL
    req.duration = 2.0
    assert ros_harness.spin_until(executor, client.service_is_ready, 10.0)
    future = client.call_async(req)
    assert ros_harness.spin_until(executor, future.done, 30.0)
    assert future.result().success, future.result().message
    time.sleep(0.5)  # the run log is written right after the answer
    planner.proc.send_signal(signal.SIGKILL)
    planner.proc.wait(timeout=5.0)
    node.destroy_node()
    bag = next(p for p in tmp_path.iterdir() if p.is_dir())
    assert (bag / "metadata.yaml").is_file()  # never closed, yet kept current after every plan
    topics = [topic for topic, _, _ in read_bag(bag)]
    assert {
        "/planner_node/plan/start",
        "/planner_node/plan/goal",
        "/planner_node/plan/trajectory",
        "/diagnostics",
    } <= set(topics)
    settings = [msg.data for topic, msg, _ in read_bag(bag, topics=["/planner_node/settings"])]
    assert len(settings) >= 2 and "<robot" in settings[-1]  # the URDF from the topic became the setting


# ---------------------------------------------------------------------- lifecycle
def _lifecycle(node, executor, ros_harness, name="/planner_node"):
    """``(get_state(), change(transition id) -> success)`` through the node's lifecycle services."""
    from lifecycle_msgs.srv import ChangeState, GetState

    get_client = node.create_client(GetState, f"{name}/get_state")
    change_client = node.create_client(ChangeState, f"{name}/change_state")
    assert ros_harness.spin_until(
        executor, lambda: get_client.service_is_ready() and change_client.service_is_ready(), 60.0
    )

    def call(client, request):
        future = client.call_async(request)
        assert ros_harness.spin_until(executor, future.done, 60.0), "no lifecycle response"
        return future.result()

    def get_state() -> str:
        return call(get_client, GetState.Request()).current_state.label

    def change(transition_id: int) -> bool:
        request = ChangeState.Request()
        request.transition.id = transition_id
        return call(change_client, request).success

    return get_state, change


def test_lifecycle_transitions_with_autostart_false(colcon_install, ros_process, rclpy_context, ros_harness, tmp_path):
    from lifecycle_msgs.msg import Transition

    planner = ros_process("manip_planner", "planner_node", params={"log_directory": str(tmp_path), "autostart": False})
    node = rclpy.create_node("lifecycle_probe", context=rclpy_context)
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    client = node.create_client(PlanTrajectory, "/planner_node/plan")
    trajectories = []
    node.create_subscription(JointTrajectory, TRAJECTORY_TOPIC, trajectories.append, 10)
    get_state, change = _lifecycle(node, executor, ros_harness)

    def plan(execute=False):
        req = PlanTrajectory.Request()
        req.start.name, req.start.position = JOINTS, START
        req.goal.point.x, req.goal.point.y, req.goal.point.z = GOAL
        req.duration, req.execute = 2.0, execute
        future = client.call_async(req)
        assert ros_harness.spin_until(executor, future.done, 60.0), "no service response"
        return future.result()

    def serving() -> bool:
        return node.count_services("/planner_node/plan") > 0

    assert get_state() == "unconfigured"
    ros_harness.spin_until(executor, lambda: False, 0.5)
    assert not serving() and "planning workers" not in planner.output  # nothing built yet

    assert change(Transition.TRANSITION_CONFIGURE) and get_state() == "inactive"
    line = planner.wait_for_line("configured: planning workers", timeout=10.0)
    pids = [int(p) for p in re.search(r"planning workers \[([0-9, ]+)\]", line).group(1).split(",")]
    assert all(os.path.exists(f"/proc/{pid}") for pid in pids)
    assert not serving()

    assert change(Transition.TRANSITION_ACTIVATE) and get_state() == "active"
    planner.wait_for_line("planner_node.*ready", timeout=10.0)
    assert ros_harness.spin_until(executor, client.service_is_ready, 10.0)
    answer = plan(execute=True)
    assert answer.success, answer.message
    assert ros_harness.spin_until(executor, lambda: len(trajectories) == 1, 10.0)

    assert change(Transition.TRANSITION_DEACTIVATE) and get_state() == "inactive"
    assert ros_harness.spin_until(executor, lambda: not serving(), 10.0)  # the service is gone

    assert change(Transition.TRANSITION_ACTIVATE) and get_state() == "active"  # and back
    assert ros_harness.spin_until(executor, client.service_is_ready, 10.0)
    assert plan().success

    assert change(Transition.TRANSITION_DEACTIVATE) and change(Transition.TRANSITION_CLEANUP)
    assert get_state() == "unconfigured"
    time.sleep(0.5)
    for pid in pids:  # the planning workers were stopped
        assert not os.path.exists(f"/proc/{pid}") or "zombie" in open(f"/proc/{pid}/status").read().lower()
    assert len(trajectories) == 1

    assert change(Transition.TRANSITION_CONFIGURE) and change(Transition.TRANSITION_ACTIVATE)  # again
    assert ros_harness.spin_until(executor, client.service_is_ready, 10.0)
    assert plan().success
    assert change(Transition.TRANSITION_ACTIVE_SHUTDOWN) and get_state() == "finalized"
    assert ros_harness.spin_until(executor, lambda: not serving(), 10.0)
    node.destroy_node()
    assert planner.stop() == 0  # SIGINT still ends the finalized node cleanly
