"""``sim_arm``: a kinematic arm that follows trajectories, like mock hardware plus joint_trajectory_controller.

It stands in for a real arm plus ros2_control (mock hardware, ``joint_state_broadcaster``
and ``joint_trajectory_controller``) in demos and tests:

* publishes ``joint_states`` (``sensor_msgs/JointState``: positions and velocities of the
  configured joints; relative, so ``/arm1/joint_states`` under ``__ns:=/arm1``) at
  ``publish_rate``;
* subscribes to ``trajectory_topic`` (``trajectory_msgs/JointTrajectory``) and follows an
  accepted trajectory exactly, by cubic Hermite interpolation of the points' positions and
  velocities (:class:`manip_planner.trajectory.hermite.HermiteSpline`; piecewise linear when the
  points carry no velocities). As the controller does, the arm moves from its current
  state to the first point when that point's ``time_from_start`` is positive, a new
  trajectory replaces the one being followed, ``header.stamp`` zero starts on receipt
  and a non-zero stamp starts at that time (a trajectory that already ended is refused);
* refuses an invalid trajectory with one logged line ``rejected trajectory: <field>=<value>:
  <reason>`` and keeps its state: unknown, missing or repeated joints, a point with a wrong
  number of values, NaN or inf, a negative or non-increasing ``time_from_start``, or a
  motion leaving a position, velocity or acceleration limit (the URDF's, with the
  ``joint_limits`` file merged over them) at a point or on the curve between points,
  checked by the planner's own :func:`manip_planner.trajectory.limit_check.check_limits` (the same
  check and tolerance). A trajectory without velocities moves piecewise linearly: its
  positions and speeds are checked, and it is refused when the joints have acceleration
  limits (its accelerations at the points are unbounded);
* serves ``action_name`` (``control_msgs/action/FollowJointTrajectory``, when control_msgs is
  importable) as joint_trajectory_controller does: a goal is validated like a topic
  message (the same checks, plus tolerances naming unknown joints) and rejected with one
  logged line ``rejected goal: <field>=<value>: <reason>``; an accepted goal preempts the
  current motion (a goal being executed ends with ``INVALID_GOAL`` "Current goal
  cancelled due to new incoming action.", as joint_trajectory_controller's, status aborted
  since it was not asked to cancel; a topic message ends it the same way), publishes
  feedback (desired, actual, error) every ``publish_rate`` tick, aborts with
  ``PATH_TOLERANCE_VIOLATED`` when a joint leaves the goal's ``path_tolerance``, succeeds
  at the end time once every joint is within ``goal_tolerance`` (unspecified = any) and
  aborts with ``GOAL_TOLERANCE_VIOLATED`` when that is not so ``goal_time_tolerance``
  after it (0 = no limit). Cancel holds the current position. An aborted goal holds
  position too;
* never leaves the position limits (the interpolated curve is clamped).

Faults (for tests and demos of execution monitoring): ``speed_factor`` < 1 follows every
trajectory slower than commanded (a lagging arm), ``stall_after`` >= 0 stops moving that
many seconds into each trajectory (a stuck arm); both apply to the topic and the action.

Parameters (all read-only after start)
--------------------------------------
joint_names : string[]
    Simulated joints; default the UR10's six.
initial_positions : double[]
    Start positions, rad, one per joint; default zeros (clamped into the limits).
publish_rate : double
    ``joint_states`` rate, Hz, in [1, 1000]; default 100.
trajectory_topic : string
    Default ``joint_trajectory_controller/joint_trajectory`` (relative: in the node's namespace).
robot_urdf : string
    URDF path giving the joints' position and velocity limits; default the UR10 of
    ``example-robot-data``.
joint_limits : string
    MoveIt-style joint_limits.yaml merged over the URDF's limits (accelerations); "" =
    the file shipped for the robot, as the planner node.
action_name : string
    FollowJointTrajectory action served (relative), e.g.
    ``joint_trajectory_controller/follow_joint_trajectory`` (joint_trajectory_controller's name);
    default "" = none, the topic only (a planner in ``execution_mode: auto`` then publishes on
    the topic, as the node's process tests and the demo observe it).
speed_factor : double
    Fraction of the commanded speed the arm moves at, in (0, 10]; default 1 (a fault when < 1).
stall_after : double
    Seconds into each trajectory after which the arm stops moving; default -1 = never (a fault).

Run: ``ros2 run manip_planner sim_arm --ros-args -p initial_positions:="[0.0, -1.57, 1.57,
-1.57, -1.57, 0.0]"``.
"""

from __future__ import annotations

import os
import sys
from typing import List, Optional, Tuple

import numpy as np
import rclpy
from rcl_interfaces.msg import ParameterDescriptor, ParameterType
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.callback_groups import ReentrantCallbackGroup
from rclpy.executors import ExternalShutdownException
from rclpy.logging import get_logger
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.task import Future
from rclpy.time import Time
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from manip_planner.exceptions import InvalidInputError, ManipPlannerError, UnknownJointError
from manip_planner.kinematics.robot_model import RobotModel, default_ur10_urdf_path
from manip_planner.msg_adapters import follow_joint_trajectory as fjt
from manip_planner.msg_adapters.joint_state import arrays_to_joint_state
from manip_planner.msg_adapters.trajectory import joint_trajectory_to_arrays
from manip_planner.trajectory.hermite import HermiteSpline
from manip_planner.trajectory.limit_check import LIMIT_TOLERANCE, check_limits

__all__ = ["SimArm", "main", "UR10_JOINTS", "SPEED_TOLERANCE"]

UR10_JOINTS = (
    "shoulder_pan_joint",
    "shoulder_lift_joint",
    "elbow_joint",
    "wrist_1_joint",
    "wrist_2_joint",
    "wrist_3_joint",
)
#: The one tolerance of the limit check (shared with the planner).
SPEED_TOLERANCE = LIMIT_TOLERANCE
DEFAULT_TRAJECTORY_TOPIC = "joint_trajectory_controller/joint_trajectory"


class SimArm(Node):
    """Kinematic arm node (see the module docstring for topics and parameters).

    Raises
    ------
    InvalidInputError, RobotModelError
        At construction, for invalid parameters (unknown joints, wrong number of
        initial positions, positions outside the limits, a bad rate or URDF).
    """

    def __init__(self, **kwargs):
        super().__init__("sim_arm", **kwargs)
        ro = dict(read_only=True)
        names = self.declare_parameter(
            "joint_names",
            list(UR10_JOINTS),
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING_ARRAY, description="simulated joints", **ro),
        ).value
        initial = self.declare_parameter(
            "initial_positions",
            Parameter.Type.DOUBLE_ARRAY,
            ParameterDescriptor(
                type=ParameterType.PARAMETER_DOUBLE_ARRAY,
                description="start positions, rad, one per joint (default zeros)",
                **ro,
            ),
        ).value
        rate = self.declare_parameter(
            "publish_rate",
            100.0,
            ParameterDescriptor(dynamic_typing=True, description="joint_states rate, Hz, in [1, 1000]", **ro),
        ).value
        topic = self.declare_parameter(
            "trajectory_topic",
            DEFAULT_TRAJECTORY_TOPIC,
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING, description="JointTrajectory command topic", **ro),
        ).value
        try:
            default_urdf = default_ur10_urdf_path()
        except ManipPlannerError:
            default_urdf = ""
        urdf = self.declare_parameter(
            "robot_urdf",
            default_urdf,
            ParameterDescriptor(type=ParameterType.PARAMETER_STRING, description="URDF with the joints' limits", **ro),
        ).value
        limits_file = self.declare_parameter(
            "joint_limits",
            "",
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING,
                description="MoveIt joint_limits.yaml merged over the URDF's limits; empty = the shipped default",
                **ro,
            ),
        ).value

        action_name = self.declare_parameter(
            "action_name",
            "",
            ParameterDescriptor(
                type=ParameterType.PARAMETER_STRING,
                description="FollowJointTrajectory action served (relative); empty = none",
                **ro,
            ),
        ).value
        speed_factor = self.declare_parameter(
            "speed_factor",
            1.0,
            ParameterDescriptor(
                dynamic_typing=True, description="fault: fraction of the commanded speed, in (0, 10]", **ro
            ),
        ).value
        stall_after = self.declare_parameter(
            "stall_after",
            -1.0,
            ParameterDescriptor(
                dynamic_typing=True,
                description="fault: seconds into each trajectory after which the arm stops; -1 = never",
                **ro,
            ),
        ).value

        self.joint_names: Tuple[str, ...] = tuple(str(n) for n in names)
        for name, value, ok in (
            ("speed_factor", speed_factor, lambda v: 0.0 < v <= 10.0),
            ("stall_after", stall_after, lambda v: v == -1.0 or v >= 0.0),
        ):
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not ok(float(value)):
                raise InvalidInputError(
                    name, value, "must be in (0, 10]" if name == "speed_factor" else "must be -1 or >= 0 s"
                )
        self._speed_factor = float(speed_factor)
        self._stall_after = float(stall_after)
        if not self.joint_names or len(set(self.joint_names)) != len(self.joint_names):
            raise InvalidInputError("joint_names", list(self.joint_names), "need unique joint names")
        if isinstance(rate, bool) or not isinstance(rate, (int, float)) or not 1.0 <= float(rate) <= 1000.0:
            raise InvalidInputError("publish_rate", rate, "must be a number in [1, 1000] Hz")
        self.limits = _limits(urdf, limits_file, self.joint_names)
        self.lower, self.upper, self.vmax = self.limits.lower, self.limits.upper, self.limits.max_velocity
        n = len(self.joint_names)
        if initial is None or len(initial) == 0:
            q0 = np.clip(np.zeros(n), self.lower, self.upper)
        else:
            q0 = np.asarray(initial, dtype=float)
            if q0.size != n or not np.all(np.isfinite(q0)):
                raise InvalidInputError("initial_positions", list(initial), f"expected {n} finite values (rad)")
            if np.any(q0 < self.lower) or np.any(q0 > self.upper):
                raise InvalidInputError("initial_positions", list(initial), "outside the joint position limits")
        self._q = q0
        self._qd = np.zeros(n)
        self._spline: Optional[HermiteSpline] = None
        self._start_ns = 0
        self._goal: Optional[_ActiveGoal] = None

        self._pub = self.create_publisher(
            JointState,
            "joint_states",
            QoSProfile(
                depth=10,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE,
            ),
        )
        self._sub = self.create_subscription(
            JointTrajectory,
            topic,
            self._on_trajectory,
            QoSProfile(
                depth=10,
                history=HistoryPolicy.KEEP_LAST,
                reliability=ReliabilityPolicy.RELIABLE,
                durability=DurabilityPolicy.VOLATILE,
            ),
        )
        self._timer = self.create_timer(1.0 / float(rate), self._on_timer)
        self._action = None
        if action_name and fjt.available():
            self._action = ActionServer(
                self,
                fjt.FollowJointTrajectory,
                action_name,
                execute_callback=self._execute_goal,
                goal_callback=self._on_goal_request,
                cancel_callback=lambda _handle: CancelResponse.ACCEPT,
                callback_group=ReentrantCallbackGroup(),  # its coroutine awaits the timer's verdict
            )
        served = self.resolve_topic_name(action_name) if self._action is not None else None
        faults = []
        if self._speed_factor != 1.0:
            faults.append(f"speed_factor {self._speed_factor:g}")
        if self._stall_after >= 0.0:
            faults.append(f"stall_after {self._stall_after:g} s")
        self.get_logger().info(
            f"sim_arm ready: joints {list(self.joint_names)}, joint_states at {float(rate):g} Hz, "
            f"following {self._sub.topic_name}"
            + (f" and the FollowJointTrajectory action {served}" if served else "")
            + (" (control_msgs not installed: no FollowJointTrajectory action)" if action_name and not served else "")
            + (f"; faults: {', '.join(faults)}" if faults else "")
        )

    # ------------------------------------------------------------------ state
    def state_at(self, now_ns: int) -> Tuple[np.ndarray, np.ndarray]:
        """Joint positions (rad) and velocities (rad/s) at ``now_ns`` (ROS time, ns)."""
        if self._spline is None or now_ns < self._start_ns:  # idle, or holding until a stamped start
            return self._q.copy(), np.zeros_like(self._q)
        tau = self._progress(now_ns)
        q, qd = self._spline.evaluate(tau)
        if self._speed_factor != 1.0 or (self._stall_after >= 0.0 and tau >= self._stall_after):
            qd = np.zeros_like(qd) if tau >= self._stall_after >= 0.0 else qd * self._speed_factor
        clamped = (q < self.lower) | (q > self.upper)
        q = np.clip(q, self.lower, self.upper)
        qd = np.where(clamped, 0.0, qd)
        return q, qd

    def _progress(self, now_ns: int) -> float:
        """Time along the followed curve, s: elapsed time, scaled and frozen by the faults."""
        tau = (now_ns - self._start_ns) * 1e-9 * self._speed_factor
        return min(tau, self._stall_after) if self._stall_after >= 0.0 else tau

    def _on_timer(self) -> None:
        now = self.get_clock().now()
        q, qd = self.state_at(now.nanoseconds)
        self._q, self._qd = q, qd
        if self._spline is not None and self._progress(now.nanoseconds) >= self._spline.end_time:
            self._spline = None
            self._qd = np.zeros_like(q)
            self.get_logger().info(f"trajectory finished at {np.round(q, 4).tolist()}")
        if self._goal is not None:
            self._step_goal(now, self._q, self._qd)
        self._pub.publish(arrays_to_joint_state(self.joint_names, self._q, self._qd, stamp=now.to_msg()))

    def _hold(self) -> None:
        """Stop where the arm is (cancel, abort)."""
        self._spline = None
        self._qd = np.zeros_like(self._q)

    # ------------------------------------------------------------------ commands
    def _on_trajectory(self, msg: JointTrajectory) -> None:
        now_ns = self.get_clock().now().nanoseconds
        try:
            spline, start_ns = self._accept(msg, now_ns)
        except InvalidInputError as exc:
            self.get_logger().error(f"rejected trajectory: {exc}")
            return
        replaced = self._spline is not None
        self._preempt_goal()
        self._q, self._qd = self.state_at(now_ns)
        self._spline, self._start_ns = spline, start_ns
        self.get_logger().info(
            f"accepted trajectory: {len(msg.points)} points over {spline.end_time:.3f} s"
            + (" (replaces the current one)" if replaced else "")
        )

    # ------------------------------------------------------------------ FollowJointTrajectory
    def _validate_goal(self, goal, now_ns: int):
        """``(spline, start_ns, path_tol, goal_tol, goal_time)`` of a goal, or InvalidInputError."""
        if len(goal.multi_dof_trajectory.joint_names) or len(goal.multi_dof_trajectory.points):
            raise InvalidInputError(
                "goal.multi_dof_trajectory.joint_names",
                list(goal.multi_dof_trajectory.joint_names),
                "this arm has no multi-DOF joints",
            )
        spline, start_ns = self._accept(goal.trajectory, now_ns)
        path_tol, goal_tol, goal_time = fjt.goal_tolerances(goal, self.joint_names)
        return spline, start_ns, path_tol, goal_tol, goal_time

    def _on_goal_request(self, goal) -> GoalResponse:
        try:
            self._validate_goal(goal, self.get_clock().now().nanoseconds)
        except InvalidInputError as exc:
            self.get_logger().error(f"rejected goal: {exc}")
            return GoalResponse.REJECT
        return GoalResponse.ACCEPT

    async def _execute_goal(self, handle):
        now_ns = self.get_clock().now().nanoseconds
        try:
            spline, start_ns, path_tol, goal_tol, goal_time = self._validate_goal(handle.request, now_ns)
        except InvalidInputError as exc:  # e.g. a stamped start that passed since the goal was accepted
            self.get_logger().error(f"aborted goal: {exc}")
            handle.abort()
            return fjt.make_result(fjt.FollowJointTrajectory.Result.INVALID_GOAL, str(exc))
        replaced = self._spline is not None
        self._preempt_goal()
        self._q, self._qd = self.state_at(now_ns)
        self._spline, self._start_ns = spline, start_ns
        done = Future()
        self._goal = _ActiveGoal(handle, done, spline, start_ns, path_tol, goal_tol, goal_time)
        self.get_logger().info(
            f"accepted goal: {len(handle.request.trajectory.points)} points over {spline.end_time:.3f} s"
            + (" (replaces the current motion)" if replaced else "")
        )
        state, result = await done
        if state == "canceled" and not handle.is_cancel_requested:
            state = "aborted"  # preempted: an executing goal can only be canceled after a cancel request
        {"succeeded": handle.succeed, "aborted": handle.abort, "canceled": handle.canceled}[state]()
        return result

    def _finish_goal(self, state: str, code: int, text: str) -> None:
        goal, self._goal = self._goal, None
        if goal is not None and not goal.done.done():
            goal.done.set_result((state, fjt.make_result(code, text)))
            line = f"goal {state}: {fjt.result_code_name(code)} {text}".rstrip()
            if state == "succeeded":  # one logging call per severity (rclpy refuses a call site changing it)
                self.get_logger().info(line)
            else:
                self.get_logger().warn(line)

    def _preempt_goal(self) -> None:
        if self._goal is not None:
            self._finish_goal(
                "canceled",
                fjt.FollowJointTrajectory.Result.INVALID_GOAL,
                "Current goal cancelled due to new incoming action.",
            )

    def _step_goal(self, now, q: np.ndarray, qd: np.ndarray) -> None:
        """Feedback, tolerances and the end of the goal being executed (every timer tick)."""
        goal = self._goal
        Result = fjt.FollowJointTrajectory.Result
        if goal.handle.is_cancel_requested:
            self._hold()
            self._finish_goal("canceled", Result.SUCCESSFUL, "canceled: holding position")
            return
        t = (now.nanoseconds - goal.start_ns) * 1e-9
        if t < 0.0:
            return
        end = goal.spline.end_time
        desired_q, desired_qd = goal.spline.evaluate(min(t, end))
        goal.handle.publish_feedback(fjt.make_feedback(now.to_msg(), self.joint_names, t, desired_q, desired_qd, q, qd))
        if t <= end:
            error = np.abs(q - desired_q)
            bad = error > goal.path_tolerance
            if np.any(bad):
                j = int(np.argmax(np.where(bad, error, -1.0)))
                self._hold()
                self._finish_goal(
                    "aborted",
                    Result.PATH_TOLERANCE_VIOLATED,
                    f"{self.joint_names[j]} is {error[j]:.4g} rad from the trajectory at t={t:.3f} s "
                    f"(path tolerance {goal.path_tolerance[j]:g} rad)",
                )
            return
        error = np.abs(q - goal.spline.positions[-1])
        if np.all(error <= goal.goal_tolerance):
            self._finish_goal("succeeded", Result.SUCCESSFUL, "")
        elif goal.goal_time > 0.0 and t > end + goal.goal_time:
            j = int(np.argmax(error - goal.goal_tolerance))
            self._hold()
            self._finish_goal(
                "aborted",
                Result.GOAL_TOLERANCE_VIOLATED,
                f"{self.joint_names[j]} is {error[j]:.4g} rad from the goal {t - end:.3f} s after the end time "
                f"(goal tolerance {goal.goal_tolerance[j]:g} rad, goal time tolerance {goal.goal_time:g} s)",
            )

    def _accept(self, msg: JointTrajectory, now_ns: int) -> Tuple[HermiteSpline, int]:
        """Validate ``msg`` and build the curve to follow (time 0 = trajectory start)."""
        times, positions, velocities = joint_trajectory_to_arrays(msg, self.joint_names, field="trajectory")
        stamp_ns = Time.from_msg(msg.header.stamp).nanoseconds
        start_ns = now_ns if stamp_ns == 0 else stamp_ns
        if start_ns + times[-1] * 1e9 < now_ns:
            raise InvalidInputError(
                "trajectory.header.stamp",
                stamp_ns,
                f"the trajectory ended {(now_ns - start_ns) * 1e-9 - times[-1]:.3f} s ago",
            )
        if times[0] > 0.0:
            q_now, qd_now = self.state_at(now_ns)
            times = np.concatenate([[0.0], times])
            positions = np.vstack([q_now, positions])
            if velocities is not None:
                velocities = np.vstack([qd_now, velocities])
        spline = HermiteSpline(times, positions, velocities)
        if velocities is not None:
            violation = check_limits(self.limits, self.joint_names, times, positions, velocities)
        else:  # piecewise linear: positions (in the hull of the points) and segment speeds
            unbounded = self.limits.replace(
                velocity=np.full(len(self.joint_names), np.inf), acceleration=np.full(len(self.joint_names), np.inf)
            )
            violation = check_limits(unbounded, self.joint_names, times, positions, np.zeros_like(positions))
            if violation is None:
                peak = spline.max_abs_velocity()
                fast = peak > self.vmax * (1.0 + SPEED_TOLERANCE)
                if np.any(fast):
                    j = int(np.argmax(fast))
                    raise InvalidInputError(
                        "trajectory.points",
                        f"peak speed {peak[j]:.6g} rad/s of {self.joint_names[j]!r}",
                        f"the interpolated motion exceeds the velocity limit {self.vmax[j]:.6g} rad/s",
                    )
                if times.size > 1 and self.limits.has_acceleration_limits:
                    raise InvalidInputError(
                        "trajectory.points.velocities",
                        [],
                        "no velocities: the piecewise-linear motion has unbounded accelerations at its points, "
                        "and the joints have acceleration limits; give each point its velocities",
                    )
        if violation is not None:
            raise InvalidInputError("trajectory.points", f"{violation.kind} {violation.value:.6g}", violation.message)
        return spline, start_ns


class _ActiveGoal:
    """The FollowJointTrajectory goal being executed: its handle, the future its execute
    coroutine awaits, the commanded curve (time 0 = ``start_ns``) and its tolerances."""

    __slots__ = ("handle", "done", "spline", "start_ns", "path_tolerance", "goal_tolerance", "goal_time")

    def __init__(self, handle, done, spline, start_ns, path_tolerance, goal_tolerance, goal_time):
        self.handle = handle
        self.done = done
        self.spline = spline
        self.start_ns = start_ns
        self.path_tolerance = path_tolerance
        self.goal_tolerance = goal_tolerance
        self.goal_time = goal_time


def _limits(urdf: str, limits_file: str, joint_names):
    """The :class:`~manip_planner.kinematics.robot_model.JointLimits` of ``joint_names``: the URDF's, with
    the joint-limits file (or the default shipped for the robot) merged over them."""
    if not urdf:
        raise InvalidInputError("robot_urdf", urdf, "no URDF given and the default UR10 URDF is not installed")
    from manip_planner.io.joint_limits_file import load_joint_limits

    try:
        is_default = os.path.samefile(urdf, default_ur10_urdf_path())
    except (OSError, ManipPlannerError):
        is_default = False
    model = RobotModel.from_urdf_file(urdf, name="ur10" if is_default else None)
    model = load_joint_limits(limits_file or "", model)
    known = list(model.joint_names)
    unknown = [n for n in joint_names if n not in known]
    if unknown:
        raise UnknownJointError("joint_names", unknown, f"not joints of {urdf}; its joints: {known}")
    idx = [known.index(n) for n in joint_names]
    lim = model.limits
    return lim.replace(
        lower=np.array(lim.lower)[idx],
        upper=np.array(lim.upper)[idx],
        velocity=np.array(lim.velocity)[idx],
        acceleration=np.array(lim.acceleration)[idx],
        velocity_scaling=1.0,  # the hardware limits: scaling factors are the planner's business
        acceleration_scaling=1.0,
    )


def main(args: Optional[List[str]] = None) -> int:
    """Run the node until SIGINT / shutdown; returns the process exit code."""
    rclpy.init(args=args)
    node = None
    code = 0
    try:
        node = SimArm()
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except ManipPlannerError as exc:
        get_logger("sim_arm").fatal(f"cannot start: {exc}")
        code = 1
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
    return code


if __name__ == "__main__":
    sys.exit(main())
