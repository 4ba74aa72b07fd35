"""What the node sends to the controller: a plan's JointTrajectory, checked as the controller follows it.

Shared by the node and replay, so both send (or refuse) exactly the same plans.
"""

from __future__ import annotations

from manip_planner.exceptions import InvalidTrajectoryError
from manip_planner.msg_adapters.plan_service import limit_violation, published_violation
from manip_planner.msg_adapters.trajectory import sampled_to_joint_trajectory

__all__ = ["checked_trajectory_message"]


def checked_trajectory_message(sampled, limits, **convert_kwargs):
    """The ``trajectory_msgs/JointTrajectory`` of ``sampled``, within ``limits``.

    The core limit check on the planner's samples, then on the message itself (its points
    and the cubic Hermite curve a controller draws between them).

    Raises
    ------
    InvalidTrajectoryError
        Code ``invalid_trajectory``: the samples or the message leave a joint limit.
    ManipPlannerError
        The samples cannot be converted (``sampled_to_joint_trajectory``).
    """
    violation = limit_violation(sampled, limits)
    if violation is not None:
        raise InvalidTrajectoryError(f"not sent to the controller: {violation}")
    traj_msg = sampled_to_joint_trajectory(sampled, **convert_kwargs)
    violation = published_violation(traj_msg, limits)
    if violation is not None:  # what the controller would follow
        raise InvalidTrajectoryError(f"not sent to the controller: {violation}")
    return traj_msg
