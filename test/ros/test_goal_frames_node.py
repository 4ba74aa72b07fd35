"""Pose goals, goal frames, the planning action and runtime obstacles through the real planner_node.

One set-up for the module: sim_arm at a non-singular UR10 configuration and planner_node
(started as ``ros2 run`` starts them), each on the module's own ROS domain.

The node plans with goal sigmas of 1e-5 m / 1e-5 rad: with the defaults (1e-4 m, 1e-3 rad)
the singularity factors pull orientation goals up to ~0.1 rad off (measured by
``scripts/bench_plan_action.py``), which is a property of the graph's weights, not of the
frames or messages tested here.
"""

from __future__ import annotations

import math
import re
import time
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
from action_msgs.msg import GoalStatus
from geometry_msgs.msg import PoseStamped
from shape_msgs.msg import SolidPrimitive

from manip_planner.collision.obstacles import Sphere
from manip_planner.kinematics.frames import quaternion_from_rotation
from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.planner import Planner
from manip_planner_msgs.action import PlanTrajectory as PlanAction
from manip_planner_msgs.msg import Obstacle, ObstacleArray

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
TRAJECTORY_TOPIC = "/joint_trajectory_controller/joint_trajectory"
START = [0.3, -1.1, 0.9, -1.4, 0.6, 0.2]
ROBOT = RobotModel.ur10()
VELOCITY_ONLY_LIMITS = str(Path(__file__).with_name("data") / "joint_limits_ur10_velocity_only.yaml")


@pytest.fixture(scope="module")
def system(colcon_install, ros_harness, tmp_path_factory):
    logs = tmp_path_factory.mktemp("frames_logs")
    params = {
        "log_directory": str(logs),
        "joint_limits": VELOCITY_ONLY_LIMITS,
        "sigma_goal": 1e-5,
        "sigma_goal_orientation": 1e-5,
        "replan_max_state_age": 0.5,
    }

    def ready(probe):
        return (
            probe.pose_pub.get_subscription_count() > 0
            and probe.obstacle_pub.get_subscription_count() > 0
            and probe.action.server_is_ready()
        )

    with ros_harness.planner_system(
        params,
        arm_params={"initial_positions": START, "joint_limits": VELOCITY_ONLY_LIMITS},
        ready=ready,
        wait_for_joint_states=False,
        default_start=START,
        spin_step=0.002,
        spin_timeout=20.0,
    ) as system:
        system.logs = logs
        yield system


def _pose_msg(frame, position, rotation=None):
    msg = PoseStamped()
    msg.header.frame_id = frame
    msg.pose.position.x, msg.pose.position.y, msg.pose.position.z = (float(v) for v in position)
    o = msg.pose.orientation
    o.x, o.y, o.z, o.w = (float(v) for v in quaternion_from_rotation(np.eye(3) if rotation is None else rotation))
    return msg


def _errors(q_end, goal_b, rotation_b=None):
    bM = ROBOT.tool_placement(ROBOT.create_data(), np.asarray(q_end, dtype=float))
    position = float(np.linalg.norm(bM.translation - goal_b))
    orientation = None if rotation_b is None else float(np.linalg.norm(pin.log3(rotation_b.T @ bM.rotation)))
    return position, orientation


def test_pose_goal_in_a_link_frame(system):
    """goal_pose in tool0: 10 cm along the tool's z axis, 5 cm sideways, turned 0.3 rad about x."""
    p = system.probe
    q0 = p.wait_at_rest()
    bMtool = ROBOT.tool_placement(ROBOT.create_data(), q0)  # the frame is placed at the measured state
    fRtool = pin.exp3(np.array([0.3, 0.0, 0.0]))
    goal_b = bMtool.rotation @ [0.05, -0.05, 0.1] + bMtool.translation
    rotation_b = bMtool.rotation @ fRtool
    n = len(p.trajectories)
    p.pose_pub.publish(_pose_msg("tool0", [0.05, -0.05, 0.1], fRtool))
    assert p.spin_until(lambda: len(p.trajectories) > n, 30.0), system.planner.output[-3000:]
    position, orientation = _errors(p.trajectories[-1].points[-1].positions, goal_b, rotation_b)
    print(f"\ngoal_pose in tool0 through the node: position error {position:.2e} m, orientation {orientation:.2e} rad")
    assert position <= 1e-3 and orientation <= 1e-2
    # the arm gets there too
    q_end = p.wait_at_rest()
    position, orientation = _errors(q_end, goal_b, rotation_b)
    assert position <= 1e-3 and orientation <= 1e-2


def test_point_goals_in_other_frames_and_an_unknown_frame(system):
    p = system.probe
    # the URDF's own `world` link (the UR10 stands at its origin); then a configured frame `map`
    goal_world = np.array([0.6, -0.4, 0.5])
    answer = p.call(goal_world, frame="world")
    assert answer.success, answer.message
    assert _errors(answer.trajectory.points[-1].positions, goal_world)[0] <= 1e-3
    s = math.sqrt(0.5)
    results = p.set_params(
        world_frame="map", world_to_base_translation=[1.0, 2.0, 0.0], world_to_base_rotation=[0.0, 0.0, s, s]
    )
    assert all(r.successful for r in results), [r.reason for r in results]
    goal_map = np.array([1.4, 2.6, 0.5])  # base x is map y: base (0.6, -0.4, 0.5)
    answer = p.call(goal_map, frame="map")
    assert answer.success, answer.message
    assert _errors(answer.trajectory.points[-1].positions, [0.6, -0.4, 0.5])[0] <= 1e-3
    # a world frame that is a URDF link is refused on set, with the reason
    results = p.set_params(world_frame="forearm_link")
    assert not results[0].successful and "link of the robot's URDF" in results[0].reason
    answer = p.call(goal_map, frame="camera_link")
    assert not answer.success and answer.error_code == "unknown_frame"
    assert "camera_link" in answer.message and "map" in answer.message and "tool0" in answer.message
    assert p.call(goal_world, frame="").success  # still serving


def test_bad_pose_goals_are_reported_and_skipped(system):
    p = system.probe
    start = len(system.planner.lines())
    zero = _pose_msg("tool0", [0.0, 0.0, 0.1])
    zero.pose.orientation.w = 0.0
    p.pose_pub.publish(zero)
    system.planner.wait_for_line(r"\[invalid_goal\] topic: goal.pose.orientation.*zero-norm", timeout=10.0, start=start)
    nan = _pose_msg("tool0", [0.0, float("nan"), 0.1])
    p.pose_pub.publish(nan)
    system.planner.wait_for_line(r"\[invalid_goal\] topic: goal.pose.position", timeout=10.0, start=start)
    p.pose_pub.publish(_pose_msg("lidar_link", [0.0, 0.0, 0.1]))
    system.planner.wait_for_line(r"\[unknown_frame\] topic: .*'lidar_link'.*known frames", timeout=10.0, start=start)
    assert p.call([0.6, -0.4, 0.5]).success  # still serving


def test_action_feedback_and_cancel(system):
    p = system.probe
    p.wait_at_rest()
    goal = PlanAction.Goal()
    goal.goal = _pose_msg("base_link", [0.6, -0.4, 0.5])
    goal.duration = 2.0
    feedback = []
    sent = p.action.send_goal_async(goal, feedback_callback=lambda m: feedback.append(m.feedback))
    assert p.spin_until(sent.done)
    handle = sent.result()
    assert handle.accepted
    result_future = handle.get_result_async()
    assert p.spin_until(result_future.done, 30.0)
    response = result_future.result()
    assert response.status == GoalStatus.STATUS_SUCCEEDED, response.result.message
    iterations = [f.iteration for f in feedback]
    assert iterations == list(range(1, len(iterations) + 1)) and len(iterations) >= 2, iterations
    assert all(f.mean_manipulability > 0 and math.isfinite(f.cost) for f in feedback)
    assert p.spin_until(lambda: any(d.get("source") == "action" for d in p.diagnostics), 10.0)
    record = next(d for d in reversed(p.diagnostics) if d.get("source") == "action")
    assert int(record["iterations"]) == iterations[-1]  # one feedback per optimizer iteration
    # cancel after the first feedback (a plan here takes 10-30 iterations)
    latencies = []
    for _ in range(5):
        feedback = []
        goal.goal = _pose_msg("base_link", [0.3, 0.7, 0.3])
        sent = p.action.send_goal_async(goal, feedback_callback=lambda m, fb=feedback: fb.append(m.feedback))
        assert p.spin_until(sent.done)
        handle = sent.result()
        result_future = handle.get_result_async()
        assert p.spin_until(lambda fb=feedback, rf=result_future: len(fb) >= 1 or rf.done(), 30.0)
        if result_future.done():
            continue
        t0 = time.perf_counter()
        handle.cancel_goal_async()
        assert p.spin_until(result_future.done, 10.0)
        latency = time.perf_counter() - t0
        response = result_future.result()
        if response.status == GoalStatus.STATUS_SUCCEEDED:
            continue  # it finished before the cancel arrived
        assert response.status == GoalStatus.STATUS_CANCELED, (response.status, response.result.message)
        assert response.result.error_code == "canceled"
        latencies.append(latency)
    assert latencies, "no plan was still running at its cancel"

    def stops():  # the node logs each stop after sending the result
        return [float(m) for m in re.findall(r"canceled: planning stopped ([0-9.]+) ms", system.planner.output)]

    deadline = time.monotonic() + 5.0
    while len(stops()) < len(latencies) and time.monotonic() < deadline:
        time.sleep(0.05)
    stops = stops()
    assert len(stops) >= len(latencies)
    print(
        f"\naction cancel through the node: planning stopped {', '.join(f'{t:.1f}' for t in stops)} ms after the "
        f"cancel request; client sends cancel -> CANCELED result in {', '.join(f'{1e3 * t:.1f}' for t in latencies)} ms"
    )
    # the node still serves
    assert p.call([0.6, -0.4, 0.5]).success


def _sphere(name, center, radius, op=Obstacle.ADD):
    o = Obstacle()
    o.name = name
    o.operation = op
    o.shape.type = SolidPrimitive.SPHERE
    o.shape.dimensions = [float(radius)]
    o.pose.position.x, o.pose.position.y, o.pose.position.z = (float(v) for v in center)
    o.pose.orientation.w = 1.0
    return o


def test_runtime_obstacle_is_avoided_by_the_next_plan(system):
    p = system.probe
    goal = np.array([0.6, -0.4, 0.5])
    start = [0.0, -1.2, 0.6, -1.0, -1.2, 0.0]
    first = p.call(goal, start=start)
    assert first.success, first.message
    positions = np.array([pt.positions for pt in first.trajectory.points])
    # a ball 2 cm off the planned tool path half-way (not centred on a capsule axis)
    center = ROBOT.tool_position(ROBOT.create_data(), positions[len(positions) // 2]) + [0.0, 0.0, 0.02]
    ball = Sphere(center=center, radius=0.05, name="ball")
    oracle = Planner(ROBOT, obstacles=[ball])
    assert oracle._min_clearance(positions) < 0  # the first plan passes through it
    msg = ObstacleArray()
    msg.header.frame_id = "base_link"
    msg.obstacles = [_sphere("ball", center, 0.05)]
    p.obstacle_pub.publish(msg)
    assert system.planner.wait_for_line("runtime obstacles from .*added \\['ball'\\]", timeout=10.0)
    second = p.call(goal, start=start)
    assert second.success, second.message
    clearance = oracle._min_clearance(np.array([pt.positions for pt in second.trajectory.points]))
    before = oracle._min_clearance(positions)
    print(f"\nruntime obstacle: clearance of the plan before {before:.3f} m, after {clearance:.3f} m")
    assert clearance > 0.0
    # a bad update is refused whole, the set unchanged; REMOVE takes it out again
    bad = ObstacleArray()
    bad.header.frame_id = "base_link"
    cone = _sphere("cone", center, 0.05)
    cone.shape.type = SolidPrimitive.CONE
    bad.obstacles = [_sphere("ball", center, 0.2), cone]
    p.obstacle_pub.publish(bad)
    assert system.planner.wait_for_line("\\[invalid_obstacle\\] obstacles on .*CONE", timeout=10.0)
    msg.obstacles = [_sphere("ball", center, 0.05, op=Obstacle.REMOVE)]
    p.obstacle_pub.publish(msg)
    assert system.planner.wait_for_line("runtime obstacles from .*removed \\['ball'\\]", timeout=10.0)


def test_obstacle_during_execution_goes_to_the_live_graph(system):
    p = system.probe
    q0 = p.wait_at_rest()
    goal = np.array([0.5, 0.5, 0.6])
    # the plan is made once without executing it, to place the ball before the arm moves: the
    # oracle's cost then never eats into the execution (the same request plans the same path)
    answer = p.call(goal, start=q0, duration=4.0)
    assert answer.success, answer.message
    positions = np.array([pt.positions for pt in answer.trajectory.points])
    # a ball 2 cm off the tool path late in the motion, clear of the arm during its first 1.6 s
    early = positions[: int(len(positions) * 1.6 / 4.0)]
    for fraction in np.linspace(0.95, 0.55, 9):
        center = ROBOT.tool_position(ROBOT.create_data(), positions[int(fraction * (len(positions) - 1))])
        center = center + np.array([0.0, 0.0, 0.02])
        oracle = Planner(ROBOT, obstacles=[Sphere(center=center, radius=0.05, name="late_ball")])
        if oracle._min_clearance(early) > 0.05 and oracle._min_clearance(positions) < 0:
            break
    else:
        pytest.fail("no point of the path is far enough from its beginning")
    n = len(p.trajectories)
    executed = p.call(goal, start=q0, duration=4.0, execute=True)
    assert executed.success, executed.message
    np.testing.assert_allclose([pt.positions for pt in executed.trajectory.points], positions, atol=1e-6)
    assert p.spin_until(lambda: len(p.trajectories) > n, 10.0)
    p.spin_until(lambda: False, 1.0)  # the ball appears about 1 s into the motion
    since = len(p.diagnostics)
    n = len(p.trajectories)
    msg = ObstacleArray()
    msg.header.frame_id = "base_link"
    msg.obstacles = [_sphere("late_ball", center, 0.05)]
    p.obstacle_pub.publish(msg)
    assert p.spin_until(lambda: len(p.trajectories) > n, 10.0), system.planner.output[-3000:]
    assert p.spin_until(lambda: any(d.get("source") == "topic" for d in p.diagnostics[since:]), 10.0)
    record = next(d for d in p.diagnostics[since:] if d.get("source") == "topic")
    assert int(record["isam2_obstacle_changes"]) == 1  # the live graph got the obstacle
    rest = np.array([pt.positions for pt in p.trajectories[-1].points])
    clearance = oracle._min_clearance(rest)
    print(
        f"\nobstacle during execution: replanned by {record['method']} "
        f"({record.get('isam2_status', 'isam2 ok')}), clearance of the rest {clearance:.3f} m"
    )
    assert clearance > 0.0
    p.wait_at_rest()
    msg.obstacles = [_sphere("late_ball", center, 0.05, op=Obstacle.REMOVE)]
    p.obstacle_pub.publish(msg)
    assert system.planner.wait_for_line("runtime obstacles from .*removed \\['late_ball'\\]", timeout=10.0)


def test_run_log_has_the_new_inputs(system):
    """Read back with rosbags: pose goals, action goals and every obstacle update, with their types."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    system.probe.spin_until(lambda: False, 0.5)
    assert system.planner.stop() == 0
    messages = []
    for bag in sorted(p for p in system.logs.iterdir() if p.is_dir()):
        with AnyReader([bag], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
            for connection, _stamp, raw in reader.messages():
                messages.append((connection.topic, connection.msgtype, reader.deserialize(raw, connection.msgtype)))
    topics = {(t, ty) for t, ty, _ in messages}
    assert ("/goal_pose", "geometry_msgs/msg/PoseStamped") in topics
    assert ("/planner_node/plan_trajectory/goal", "geometry_msgs/msg/PoseStamped") in topics
    updates = [m for t, ty, m in messages if t == "/obstacles" and ty == "manip_planner_msgs/msg/ObstacleArray"]
    assert [len(m.obstacles) for m in updates] == [1, 2, 1, 1, 1]  # the refused update too
    assert updates[0].obstacles[0].name == "ball" and updates[0].obstacles[0].shape.type == SolidPrimitive.SPHERE
