"""sim_arm as a separate process, started as `ros2 run manip_planner sim_arm` would start it."""

import math
import re
import time

import numpy as np
import pytest
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.qos import QoSProfile
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.kinematics.robot_model import RobotModel
from manip_planner.msg_adapters.trajectory import seconds_to_duration

JOINTS = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint", "wrist_3_joint"]
HOME = [0.0, -1.57, 1.57, -1.57, -1.57, 0.0]
GOAL = [0.4, -1.2, 1.2, -1.9, -1.3, 0.5]
TOPIC = "/joint_trajectory_controller/joint_trajectory"


class Probe:
    """Test-process node: records /joint_states, publishes trajectories."""

    def __init__(self, context, spin_until):
        self.node = rclpy.create_node("probe", context=context)
        self.states = []
        self.node.create_subscription(JointState, "/joint_states", self.states.append, QoSProfile(depth=50))
        self.pub = self.node.create_publisher(JointTrajectory, TOPIC, QoSProfile(depth=10))
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._spin_until = spin_until

    def spin_until(self, predicate, timeout=5.0):
        return self._spin_until(self.executor, predicate, timeout)

    def spin_for(self, seconds):
        self._spin_until(self.executor, lambda: False, seconds)

    def wait_ready(self, timeout=15.0):
        """Until joint states arrive and the arm subscribes to the trajectory topic."""
        ok = self.spin_until(lambda: len(self.states) >= 3 and self.pub.get_subscription_count() > 0, timeout)
        assert ok, f"no joint_states / no trajectory subscriber (states: {len(self.states)})"

    def position(self, names=JOINTS):
        msg = self.states[-1]
        index = {n: i for i, n in enumerate(msg.name)}
        return np.array([msg.position[index[n]] for n in names])

    def velocity(self, names=JOINTS):
        msg = self.states[-1]
        index = {n: i for i, n in enumerate(msg.name)}
        return np.array([msg.velocity[index[n]] for n in names])

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()


@pytest.fixture
def probe(rclpy_context, ros_harness):
    p = Probe(rclpy_context, ros_harness.spin_until)
    yield p
    p.close()


def smooth_trajectory(q0, q1, duration, n_points=11, order=None, t_first=0.0):
    """Rest-to-rest cubic q0 -> q1 sampled at n_points, joints listed in ``order``."""
    order = order or JOINTS
    q0, q1 = np.asarray(q0), np.asarray(q1)
    msg = JointTrajectory()
    msg.joint_names = list(order)
    perm = [JOINTS.index(n) for n in order]
    for t in np.linspace(t_first, duration, n_points):
        s = (t - t_first) / (duration - t_first)
        pos = q0 + (q1 - q0) * (3 * s**2 - 2 * s**3)
        vel = (q1 - q0) * (6 * s - 6 * s**2) / (duration - t_first)
        point = JointTrajectoryPoint()
        point.positions = pos[perm].tolist()
        point.velocities = vel[perm].tolist()
        point.time_from_start = seconds_to_duration(t)
        msg.points.append(point)
    return msg


def test_executable_resolved_like_ros2_run(colcon_install, ros_harness):
    path = ros_harness.resolve_executable("manip_planner", "sim_arm")
    assert path == colcon_install / "manip_planner" / "lib" / "manip_planner" / "sim_arm"
    assert path.read_text().splitlines()[0] == f"#!{ros_harness.VENV / 'bin' / 'python'}"
    with pytest.raises(FileNotFoundError):
        ros_harness.resolve_executable("manip_planner", "no_such_exe")
    with pytest.raises(FileNotFoundError):
        ros_harness.resolve_executable("no_such_package", "sim_arm")


def test_publishes_initial_state(ros_process, probe):
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME})
    line = arm.wait_for_line("sim_arm ready")
    assert "FollowJointTrajectory" not in line  # the topic only unless action_name is set
    probe.wait_ready()
    assert probe.spin_until(lambda: len(probe.states) >= 25, timeout=5.0)
    last = probe.states[-1]
    assert list(last.name) == JOINTS
    assert list(last.position) == HOME
    assert list(last.velocity) == [0.0] * 6
    stamps = np.array([m.header.stamp.sec + 1e-9 * m.header.stamp.nanosec for m in probe.states[-20:]])
    assert 0.005 < np.median(np.diff(stamps)) < 0.02  # ~100 Hz
    assert arm.stop() == 0  # SIGINT: clean shutdown


def test_follows_a_valid_trajectory(ros_process, probe):
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME})
    probe.wait_ready()
    order = [
        "wrist_3_joint",
        "elbow_joint",
        "shoulder_pan_joint",
        "wrist_1_joint",
        "shoulder_lift_joint",
        "wrist_2_joint",
    ]  # any joint order is accepted
    duration = 1.0
    start = len(arm.lines())
    probe.pub.publish(smooth_trajectory(HOME, GOAL, duration, order=order))
    t_sent = time.monotonic()
    arm.wait_for_line("accepted trajectory: 11 points", start=start)
    n_before = len(probe.states)
    arrived = probe.spin_until(
        lambda: np.allclose(probe.position(), GOAL, atol=1e-9) and not np.any(probe.velocity()), timeout=5.0
    )
    elapsed = time.monotonic() - t_sent
    assert arrived, f"not at the goal: {probe.position()} (log:\n{arm.output})"
    assert 0.8 * duration < elapsed < duration + 2.0
    arm.wait_for_line("trajectory finished", start=start)
    moving = probe.states[n_before:]
    vmax = RobotModel.ur10().limits.velocity
    speeds = np.array([np.abs(m.velocity) for m in moving])
    assert np.all(speeds <= vmax)
    peak = np.max(speeds, axis=0)
    expected_peak = 1.5 * np.abs(np.array(GOAL) - np.array(HOME)) / duration  # rest-to-rest cubic
    np.testing.assert_allclose(peak, expected_peak, rtol=0.05)
    assert arm.stop() == 0


def test_new_trajectory_replaces_the_current_one(ros_process, probe):
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME})
    probe.wait_ready()
    probe.pub.publish(smooth_trajectory(HOME, GOAL, 3.0))
    arm.wait_for_line("accepted trajectory")
    probe.spin_for(0.4)
    moved_to = probe.position()
    assert not np.allclose(moved_to, HOME) and not np.allclose(moved_to, GOAL)
    # the replacement starts later (first point at 0.3 s): the arm blends from where it is
    start = len(arm.lines())
    other = [0.1, -1.4, 1.4, -1.6, -1.5, 0.1]
    probe.pub.publish(smooth_trajectory(other, other, 0.6, n_points=2, t_first=0.3))
    arm.wait_for_line(r"accepted trajectory: .*replaces the current one", start=start)
    assert probe.spin_until(lambda: np.allclose(probe.position(), other, atol=1e-9), timeout=3.0)
    probe.spin_for(0.3)
    assert np.allclose(probe.position(), other, atol=1e-9)  # the first trajectory does not resume


def _point(positions, t, velocities=None):
    point = JointTrajectoryPoint()
    point.positions = [float(v) for v in positions]
    point.velocities = [] if velocities is None else [float(v) for v in velocities]
    point.time_from_start = seconds_to_duration(t)
    return point


def _bad_trajectories():
    def traj(names, points):
        msg = JointTrajectory()
        msg.joint_names = list(names)
        msg.points = points
        return msg

    nan = list(GOAL)
    nan[2] = math.nan
    out_of_limits = list(GOAL)
    out_of_limits[2] = 3.5  # elbow limit is pi
    too_fast = list(GOAL)
    too_fast[0] = 2.5  # 2.5 rad in 0.2 s on a 2.16 rad/s joint
    return [
        ("NaN", traj(JOINTS, [_point(nan, 1.0)]), r"trajectory\.points\[0\]\.positions.*NaN"),
        ("unknown joint", traj(JOINTS[:5] + ["gripper_joint"], [_point(GOAL, 1.0)]), r"unknown joints"),
        ("missing joint", traj(JOINTS[:5], [_point(GOAL[:5], 1.0)]), r"missing joints"),
        (
            "non-increasing time",
            traj(JOINTS, [_point(HOME, 0.5), _point(GOAL, 0.5)]),
            r"points\[1\]\.time_from_start.*strictly greater",
        ),
        ("length mismatch", traj(JOINTS, [_point(GOAL[:4], 1.0)]), r"points\[0\]\.positions.*4 entries"),
        ("outside limits", traj(JOINTS, [_point(out_of_limits, 2.0)]), r"'elbow_joint' position.*upper limit"),
        ("too fast", traj(JOINTS, [_point(too_fast, 0.2, [0.0] * 6)]), r"'shoulder_pan_joint' velocity.*limit"),
        (
            "waypoint velocity above limit",
            traj(JOINTS, [_point(HOME, 1.0, [3.0, 0, 0, 0, 0, 0]), _point(GOAL, 2.0, [0.0] * 6)]),
            r"'shoulder_pan_joint' velocity.*limit",
        ),
        (
            # 0.3 rad rest to rest in 0.4 s: peak speed 1.1 rad/s (under 2.16), acceleration 11.25 rad/s^2 (over 10)
            "acceleration above limit",
            traj(JOINTS, [_point(HOME, 0.0, [0.0] * 6), _point([HOME[0] + 0.3] + HOME[1:], 0.4, [0.0] * 6)]),
            r"'shoulder_pan_joint' acceleration.*limit",
        ),
        (
            "positions only with acceleration limits",
            traj(JOINTS, [_point(HOME, 0.5), _point(GOAL, 3.0)]),
            r"no velocities: the piecewise-linear motion has unbounded accelerations",
        ),
    ]


def test_rejects_invalid_trajectories(ros_process, probe):
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME})
    probe.wait_ready()
    for label, msg, reason in _bad_trajectories():
        start = len(arm.lines())
        probe.pub.publish(msg)
        line = arm.wait_for_line(r"rejected trajectory", start=start, timeout=5.0)
        assert re.search(reason, line), f"{label}: {line}"
    probe.spin_for(0.3)
    assert list(probe.position()) == HOME  # state unchanged
    assert not np.any(probe.velocity())
    assert "accepted trajectory" not in arm.output
    assert arm.stop() == 0


def test_bad_parameters_stop_the_node(ros_process):
    arm = ros_process("manip_planner", "sim_arm", params={"joint_names": ["shoulder_pan_joint", "nope"]})
    assert arm.wait(timeout=15.0) == 1
    assert "cannot start" in arm.output and "nope" in arm.output
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": [0.0, 0.0]})
    assert arm.wait(timeout=15.0) == 1
    assert "initial_positions" in arm.output


def test_stamped_start_in_process(rclpy_context):
    """A non-zero header.stamp starts the trajectory at that time; one that already ended is refused."""
    from rclpy.parameter import Parameter

    from manip_planner.exceptions import InvalidInputError
    from manip_planner.ros.sim_arm import SimArm

    arm = SimArm(context=rclpy_context, parameter_overrides=[Parameter("initial_positions", value=HOME)])
    try:
        now = arm.get_clock().now().nanoseconds
        msg = smooth_trajectory(HOME, GOAL, 1.0)
        start = now + 2_000_000_000
        msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(start, 1_000_000_000)
        arm._on_trajectory(msg)
        q, qd = arm.state_at(start - 100_000_000)  # before the stamp: holding still
        assert list(q) == HOME and not np.any(qd)
        q, _ = arm.state_at(start + 500_000_000)  # half way
        np.testing.assert_allclose(q, (np.array(HOME) + np.array(GOAL)) / 2, atol=1e-9)
        q, qd = arm.state_at(start + 1_500_000_000)
        np.testing.assert_allclose(q, GOAL, atol=1e-12)
        assert not np.any(qd)
        late = smooth_trajectory(HOME, GOAL, 1.0)
        late.header.stamp.sec = 1  # 1970: long over
        with pytest.raises(InvalidInputError, match="ended"):
            arm._accept(late, now)
    finally:
        arm.destroy_node()


# ---------------------------------------------------------------------- FollowJointTrajectory
ACTION = "/joint_trajectory_controller/follow_joint_trajectory"


class ActionProbe:
    """Test-process FollowJointTrajectory client (on the probe's node)."""

    def __init__(self, probe):
        from rclpy.action import ActionClient

        from manip_planner.msg_adapters import follow_joint_trajectory as fjt

        self.fjt = fjt
        self.probe = probe
        self.client = ActionClient(probe.node, fjt.FollowJointTrajectory, ACTION)
        self.feedback = []

    def wait_server(self, timeout=15.0):
        assert self.probe.spin_until(self.client.server_is_ready, timeout), "no FollowJointTrajectory server"

    def send(self, trajectory, path_tolerance=0.0, goal_tolerance=0.0, goal_time=0.0):
        goal = self.fjt.FollowJointTrajectory.Goal()
        goal.trajectory = trajectory
        if path_tolerance:
            goal.path_tolerance = self.fjt._tolerances(trajectory.joint_names, path_tolerance)
        if goal_tolerance:
            goal.goal_tolerance = self.fjt._tolerances(trajectory.joint_names, goal_tolerance)
        goal.goal_time_tolerance = seconds_to_duration(goal_time)
        future = self.client.send_goal_async(goal, feedback_callback=lambda m: self.feedback.append(m.feedback))
        assert self.probe.spin_until(future.done, 5.0), "no goal response"
        return future.result()

    def result(self, handle, timeout=10.0):
        future = handle.get_result_async()
        assert self.probe.spin_until(future.done, timeout), "no result"
        return future.result()


@pytest.fixture
def action_probe(probe):
    pytest.importorskip("control_msgs.action")
    client = ActionProbe(probe)
    yield client
    client.client.destroy()


def test_follow_joint_trajectory_goal_succeeds_with_feedback(ros_process, probe, action_probe):
    from action_msgs.msg import GoalStatus

    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME, "action_name": ACTION})
    arm.wait_for_line(r"sim_arm ready: .* and the FollowJointTrajectory action " + ACTION)
    probe.wait_ready()
    action_probe.wait_server()
    handle = action_probe.send(smooth_trajectory(HOME, GOAL, 1.0), path_tolerance=0.01, goal_tolerance=1e-6)
    assert handle.accepted
    response = action_probe.result(handle)
    assert response.status == GoalStatus.STATUS_SUCCEEDED
    assert response.result.error_code == 0
    # the result can arrive before the joint state of the final point: wait for that state
    at_goal = lambda: np.allclose(probe.position(), GOAL, atol=1e-9)  # noqa: E731
    assert probe.spin_until(at_goal, 2.0), f"arm at {probe.position()}, goal {GOAL}"
    fb = action_probe.feedback
    assert len(fb) >= 50, f"{len(fb)} feedback messages over 1 s at 100 Hz"
    assert list(fb[0].joint_names) == JOINTS
    for m in fb:  # the kinematic arm follows exactly: error = desired - actual = 0
        assert np.max(np.abs(m.error.positions)) < 1e-9
        np.testing.assert_allclose(np.array(m.desired.positions) - m.actual.positions, m.error.positions)
    times = [m.desired.time_from_start.sec + 1e-9 * m.desired.time_from_start.nanosec for m in fb]
    assert times == sorted(times) and times[-1] >= 1.0
    assert arm.stop() == 0


def test_follow_joint_trajectory_rejects_invalid_goals(ros_process, probe, action_probe):
    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME, "action_name": ACTION})
    probe.wait_ready()
    action_probe.wait_server()
    for label, msg, reason in _bad_trajectories():
        start = len(arm.lines())
        handle = action_probe.send(msg)
        assert not handle.accepted, label
        line = arm.wait_for_line(r"rejected goal", start=start, timeout=5.0)
        assert re.search(reason, line), f"{label}: {line}"
    # a tolerance naming a joint the arm does not have
    goal_msg = smooth_trajectory(HOME, GOAL, 1.0)
    start = len(arm.lines())
    goal = action_probe.fjt.FollowJointTrajectory.Goal(trajectory=goal_msg)
    goal.path_tolerance = action_probe.fjt._tolerances(["gripper_joint"], 0.1)
    future = action_probe.client.send_goal_async(goal)
    assert probe.spin_until(future.done, 5.0) and not future.result().accepted
    assert "gripper_joint" in arm.wait_for_line(r"rejected goal: goal\.path_tolerance\[0\]\.name", start=start)
    probe.spin_for(0.2)
    assert list(probe.position()) == HOME
    assert arm.stop() == 0


def test_follow_joint_trajectory_cancel_and_preemption(ros_process, probe, action_probe):
    from action_msgs.msg import GoalStatus

    arm = ros_process("manip_planner", "sim_arm", params={"initial_positions": HOME, "action_name": ACTION})
    probe.wait_ready()
    action_probe.wait_server()
    first = action_probe.send(smooth_trajectory(HOME, GOAL, 3.0))
    assert first.accepted
    probe.spin_for(0.5)
    second = action_probe.send(smooth_trajectory(GOAL, GOAL, 3.0, n_points=2, t_first=1.0))  # preempts
    response = action_probe.result(first)
    assert response.status == GoalStatus.STATUS_ABORTED
    assert response.result.error_code == action_probe.fjt.FollowJointTrajectory.Result.INVALID_GOAL
    assert "new incoming action" in response.result.error_string
    probe.spin_for(0.3)
    cancel = second.cancel_goal_async()
    assert probe.spin_until(cancel.done, 5.0)
    response = action_probe.result(second)
    assert response.status == GoalStatus.STATUS_CANCELED
    # joint states published before the cancel took effect may arrive after its result (two
    # topics, no ordering between them): let them in, then the position must stay put
    probe.spin_for(0.1)
    held = probe.position()
    assert not np.allclose(held, GOAL, atol=1e-3)
    probe.spin_for(0.3)
    np.testing.assert_allclose(probe.position(), held, atol=1e-12)  # holding position after the cancel
    assert arm.stop() == 0


def test_faults_violate_the_path_and_goal_tolerances(ros_process, probe, action_probe):
    """A slow arm leaves the path tolerance; a stuck arm misses the goal: the goal aborts with the code."""
    arm = ros_process(
        "manip_planner", "sim_arm", params={"initial_positions": HOME, "action_name": ACTION, "speed_factor": 0.5}
    )
    arm.wait_for_line("faults: speed_factor 0.5")
    probe.wait_ready()
    action_probe.wait_server()
    Result = action_probe.fjt.FollowJointTrajectory.Result
    handle = action_probe.send(smooth_trajectory(HOME, GOAL, 1.0), path_tolerance=0.05)
    response = action_probe.result(handle)
    assert response.result.error_code == Result.PATH_TOLERANCE_VIOLATED, response.result.error_string
    assert "path tolerance 0.05" in response.result.error_string
    assert arm.stop() == 0

    arm = ros_process(
        "manip_planner", "sim_arm", params={"initial_positions": HOME, "action_name": ACTION, "stall_after": 0.5}
    )
    probe.states.clear()
    probe.wait_ready()
    action_probe.wait_server()
    handle = action_probe.send(smooth_trajectory(HOME, GOAL, 1.0), goal_tolerance=0.01, goal_time=0.3)
    response = action_probe.result(handle)
    assert response.result.error_code == Result.GOAL_TOLERANCE_VIOLATED, response.result.error_string
    assert "goal time tolerance 0.3 s" in response.result.error_string
    assert arm.stop() == 0
