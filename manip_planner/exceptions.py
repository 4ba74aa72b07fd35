"""Typed exceptions raised at the public boundary of manip_planner.

Every error names the offending field and value, so that a CLI, a service response
or a log line can report it verbatim.
"""

from __future__ import annotations

from typing import Any, Optional


class ManipPlannerError(Exception):
    """Base class of every error raised by manip_planner.

    Attributes
    ----------
    code : str
        Stable machine-readable code (used as the CLI ``status`` and the service
        ``error_code``).
    """

    code = "error"


class InvalidInputError(ManipPlannerError, ValueError):
    """An argument has the wrong shape, a non-finite value or is out of range.

    Parameters
    ----------
    field : str
        Name of the offending argument or configuration field.
    value : Any
        The rejected value (abbreviated in the message when large).
    reason : str
        What is wrong with it.
    code : str, optional
        A more specific stable code for this cause (e.g. ``missing_joints``), set where the
        error is raised; default the class's ``code``.
    """

    code = "invalid_input"

    def __init__(self, field: str, value: Any, reason: str, code: Optional[str] = None):
        if code is not None:
            self.code = code
        self.field = field
        self.value = value
        self.reason = reason
        text = repr(value)
        if len(text) > 200:
            text = text[:197] + "..."
        super().__init__(f"{field}={text}: {reason}")


class RobotModelError(InvalidInputError):
    """The URDF, a frame or a joint list cannot be turned into a serial-arm model."""

    code = "invalid_robot_model"


class UnknownFrameError(RobotModelError):
    """A frame name is not in the robot model."""

    code = "unknown_frame"


class UnknownJointError(RobotModelError):
    """A joint name is not in the robot model."""

    code = "unknown_joint"


class ObstacleSpecError(InvalidInputError):
    """An obstacle specification is malformed."""

    code = "invalid_obstacle"


class StartInCollisionError(ManipPlannerError):
    """The start configuration already penetrates an obstacle."""

    code = "start_in_collision"

    def __init__(self, clearance_m: float, link: str, obstacle: str):
        self.clearance_m = clearance_m
        self.link = link
        self.obstacle = obstacle
        super().__init__(
            f"start configuration is in collision: link {link!r} is {clearance_m:.4f} m "
            f"from obstacle {obstacle!r} (signed distance < 0)"
        )


class UnreachableGoalError(ManipPlannerError):
    """The goal position is beyond the arm's reach."""

    code = "goal_unreachable"

    def __init__(self, goal, distance_m: float, reach_m: float):
        self.goal = goal
        self.distance_m = distance_m
        self.reach_m = reach_m
        super().__init__(
            f"goal={list(map(float, goal))} is {distance_m:.3f} m from the first joint's origin, "
            f"beyond the arm's reach of {reach_m:.3f} m"
        )


class InfeasibleDurationError(ManipPlannerError):
    """The requested duration is too short for the joint velocity or acceleration limits.

    Attributes
    ----------
    duration_s : float
        The requested duration, s.
    minimum_s : float
        A lower bound of the feasible durations (the straight joint-space motion
        from start to goal at the limits), s.
    joint : str
        The joint that sets the bound.
    """

    code = "duration_infeasible"

    def __init__(self, duration_s: float, minimum_s: float, joint: str, detail: str = ""):
        self.duration_s = float(duration_s)
        self.minimum_s = float(minimum_s)
        self.joint = joint
        self.field = "duration"
        self.value = self.duration_s
        super().__init__(
            f"duration={self.duration_s:.6g} s is too short for the joint limits: joint {joint!r} needs at least "
            f"{self.minimum_s:.4g} s{(' (' + detail + ')') if detail else ''}; "
            f"use a duration >= {self.minimum_s:.4g} s or duration 0 (the shortest feasible one)"
        )


class StartInSelfCollisionError(ManipPlannerError):
    """The start configuration already has two non-adjacent links in contact.

    Raised when their capsules overlap and either the planner has no collision meshes to
    decide with, or the meshes touch as well (METHOD.md section 26).

    Attributes
    ----------
    clearance_m : float
        Signed distance of the closest capsule pair, m (< 0).
    link_a, link_b : str
        The two links.
    mesh_distance_m : float or None
        Distance of the two links' collision meshes at the start, m (<= 0), when they were
        looked up; None when the planner has no meshes.
    """

    code = "start_in_self_collision"

    def __init__(self, clearance_m: float, link_a: str, link_b: str, mesh_distance_m: Optional[float] = None):
        self.clearance_m = float(clearance_m)
        self.link_a = link_a
        self.link_b = link_b
        self.mesh_distance_m = None if mesh_distance_m is None else float(mesh_distance_m)
        meshes = (
            "their collision capsules overlap"
            if self.mesh_distance_m is None
            else f"their collision capsules overlap and so do their meshes ({self.mesh_distance_m:.4f} m)"
        )
        super().__init__(
            f"start configuration is in self-collision: links {link_a!r} and {link_b!r} are "
            f"{self.clearance_m:.4f} m apart ({meshes}); disable the pair in the "
            f"SRDF or set self_collision false if this configuration is known to be safe"
        )


class UnknownGoalFrameError(UnknownFrameError):
    """A goal or obstacle is given in a frame the planner cannot place in the base frame.

    Parameters
    ----------
    field : str
        Where the frame name came from (e.g. ``goal.header.frame_id``).
    frame : str
        The unknown frame name.
    known_frames : sequence of str
        The frames that are accepted (base frame, URDF links, configured world frame).
    external : bool
        True when an external lookup (tf2) was also asked and did not know the frame.
    """

    code = "unknown_frame"

    def __init__(self, field: str, frame: str, known_frames, external: bool = False):
        self.frame = frame
        self.known_frames = tuple(known_frames)
        where = "the base frame, a link of the robot's URDF or the configured world frame"
        if external:
            where += ", nor known to tf2"
        super().__init__(field, frame, f"unknown frame: not {where}; known frames: {list(self.known_frames)}")


class PlanningCanceledError(ManipPlannerError):
    """Planning was stopped on request (an action cancel, a preempting goal) before it finished.

    Parameters
    ----------
    stage : str
        Where the stop was noticed (e.g. ``"optimizer iteration 3"``).
    """

    code = "canceled"

    def __init__(self, stage: str = ""):
        self.stage = stage
        super().__init__("planning was canceled" + (f" ({stage})" if stage else ""))


class NoJointStateError(ManipPlannerError):
    """No joint state has been received yet, so there is no start to plan from.

    Parameters
    ----------
    source : str
        Where joint states were expected (a topic name, "the bag").
    """

    code = "no_joint_state"

    def __init__(self, source: str):
        self.source = source
        super().__init__(
            f"no sensor_msgs/JointState received on {source} yet; cannot plan from the current "
            f"state (publish joint states or give the service request a start state)"
        )


class StaleJointStateError(ManipPlannerError):
    """The latest joint state is older than the configured timeout.

    Parameters
    ----------
    source : str
        Where the joint state came from.
    age_s, timeout_s : float
        Its age and the ``joint_state_timeout``, s.
    """

    code = "stale_joint_state"

    def __init__(self, source: str, age_s: float, timeout_s: float):
        self.source = source
        self.age_s = float(age_s)
        self.timeout_s = float(timeout_s)
        super().__init__(
            f"the latest joint state on {source} is {self.age_s:.3f} s old, older than "
            f"joint_state_timeout={timeout_s} s; not planning from it"
        )


class FutureStampError(InvalidInputError):
    """A joint state stamped further in the future than ``future_stamp_tolerance``."""

    code = "invalid_joint_state"

    def __init__(self, source: str, field: str, ahead_s: float, tolerance_s: float):
        self.source = source
        self.ahead_s = float(ahead_s)
        super().__init__(
            f"{field}.header.stamp",
            f"{ahead_s:.3f} s ahead",
            f"the joint state from {source} is stamped {ahead_s:.3f} s in the future, more than "
            f"future_stamp_tolerance={tolerance_s} s (clocks out of sync?); not planning from it",
        )


class StartOutOfLimitsError(InvalidInputError):
    """A start joint outside its position limits or moving faster than its velocity limit."""

    code = "start_out_of_limits"


class InvalidTrajectoryError(ManipPlannerError):
    """A plan that cannot be sent to a controller (it leaves a joint limit, or cannot be converted)."""

    code = "invalid_trajectory"


class PlannerUnavailableError(ManipPlannerError):
    """The planner cannot be built from the current settings (robot model, joint limits)."""

    code = "planner_unavailable"
