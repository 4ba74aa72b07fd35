"""What the node sends to the controller: a plan's JointTrajectory, checked as the controller follows it.

Shared by the node and replay, so both send (or refuse) exactly the same plans.
"""

from __future__ import annotations

from manip_planner.exceptions import InvalidTrajectoryError
from manip_planner.msg_adapters.plan_service import executable_message

__all__ = ["checked_trajectory_message"]


def checked_trajectory_message(sampled, limits, checked=None, frame_id: str = ""):
    """The ``trajectory_msgs/JointTrajectory`` of ``sampled``, within ``limits``.

    The one check of what a controller receives
    (:func:`manip_planner.trajectory.limit_check.check_executable`: the planner's samples,
    then exactly the points the message carries and the cubic Hermite curve a controller
    draws between them), through :func:`~manip_planner.msg_adapters.plan_service.executable_message`.
    ``checked`` is that check as the planning worker ran it (used when made with the same limits).

    Raises
    ------
    InvalidTrajectoryError
        Code ``invalid_trajectory``: the samples or the message leave a joint limit, or the
        samples cannot be converted.
    """
    traj_msg, problem = executable_message(sampled, limits, checked, frame_id)
    if problem or traj_msg is None:
        raise InvalidTrajectoryError(f"not sent to the controller: {problem or 'the samples cannot be converted'}")
    return traj_msg
