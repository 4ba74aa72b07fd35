"""PlanTrajectory action goal -> inputs (the service's rules for the numbers), feedback."""

import math

import numpy as np
import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.joint_state import arrays_to_joint_state
from manip_planner.msg_adapters.plan_goal import action_goal_inputs, fill_feedback
from manip_planner.msg_adapters.plan_service import error_code_for
from manip_planner.solvers.progress import ProgressSummary
from manip_planner_msgs.action import PlanTrajectory

JOINTS = ["a", "b", "c"]


def _goal(**fields):
    goal = PlanTrajectory.Goal()
    goal.goal.header.frame_id = "tool0"
    goal.goal.pose.position.z = 0.1
    for name, value in fields.items():
        setattr(goal, name, value)
    return goal


def test_defaults_mean_not_set():
    inputs = action_goal_inputs(_goal(), JOINTS)
    assert inputs.start is None
    assert inputs.goal.frame_id == "tool0" and inputs.goal.rotation is None
    np.testing.assert_array_equal(inputs.goal.position, [0.0, 0.0, 0.1])
    assert inputs.duration == 0.0  # automatic
    assert inputs.allowed_planning_time is None and inputs.core_options == {}
    assert inputs.use_singularity and not inputs.execute


def test_fields_are_converted():
    goal = _goal(
        use_orientation=True,
        duration=3.0,
        velocity_scaling_factor=0.5,
        acceleration_scaling_factor=0.25,
        allowed_planning_time=2.0,
        use_singularity_avoidance=False,
        execute=True,
    )
    goal.start = arrays_to_joint_state(["c", "a", "b"], [3.0, 1.0, 2.0], [0.3, 0.1, 0.2])
    s = math.sqrt(0.5)
    goal.goal.pose.orientation.z, goal.goal.pose.orientation.w = s, s
    inputs = action_goal_inputs(goal, JOINTS)
    np.testing.assert_array_equal(inputs.start[0], [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(inputs.start[1], [0.1, 0.2, 0.3])
    np.testing.assert_allclose(inputs.goal.rotation, [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-12)
    assert inputs.duration == 3.0 and inputs.allowed_planning_time == 2.0
    assert inputs.core_options == {"velocity_scaling": 0.5, "acceleration_scaling": 0.25}
    assert not inputs.use_singularity and inputs.execute


@pytest.mark.parametrize(
    "fields, field, code",
    [
        ({"duration": -1.0}, "duration", "invalid_duration"),
        ({"duration": float("nan")}, "duration", "invalid_duration"),
        ({"velocity_scaling_factor": 1.5}, "velocity_scaling_factor", "invalid_request"),
        ({"acceleration_scaling_factor": -0.1}, "acceleration_scaling_factor", "invalid_request"),
        ({"allowed_planning_time": float("inf")}, "allowed_planning_time", "invalid_request"),
    ],
)
def test_bad_numbers_are_refused_as_by_the_service(fields, field, code):
    with pytest.raises(InvalidInputError) as err:
        action_goal_inputs(_goal(**fields), JOINTS)
    assert err.value.field == field and error_code_for(err.value) == code


def test_bad_pose_and_start():
    goal = _goal(use_orientation=True)
    goal.goal.pose.orientation.w = 0.0
    with pytest.raises(InvalidInputError, match="zero-norm") as err:
        action_goal_inputs(goal, JOINTS)
    assert error_code_for(err.value) == "invalid_goal"
    goal.use_orientation = False  # the orientation is then not looked at
    assert action_goal_inputs(goal, JOINTS).goal.rotation is None
    goal.start = arrays_to_joint_state(["a", "b"], [1.0, 2.0])
    with pytest.raises(InvalidInputError) as err:
        action_goal_inputs(goal, JOINTS)
    assert error_code_for(err.value) == "missing_joints"


def test_fill_feedback():
    fb = fill_feedback(PlanTrajectory.Feedback(), ProgressSummary("sigma_S=0.01", 4, 12.5, 0.3, 0.1, 0.05))
    assert (fb.stage, fb.iteration, fb.cost, fb.mean_manipulability, fb.min_manipulability, fb.elapsed_time) == (
        "sigma_S=0.01",
        4,
        12.5,
        0.3,
        0.1,
        0.05,
    )


def test_service_request_with_a_point_in_any_frame():
    from manip_planner.msg_adapters.plan_goal import service_goal_inputs
    from manip_planner_msgs.srv import PlanTrajectory as PlanService

    request = PlanService.Request()
    request.goal.header.frame_id = "wrist_1_link"
    request.goal.point.x = 0.2
    request.duration = 1.5
    request.velocity_scaling_factor = 0.5
    inputs = service_goal_inputs(request, JOINTS)
    assert inputs.goal.frame_id == "wrist_1_link" and inputs.goal.rotation is None
    np.testing.assert_array_equal(inputs.goal.position, [0.2, 0.0, 0.0])
    assert inputs.duration == 1.5 and inputs.core_options == {"velocity_scaling": 0.5}
    request.goal.point.y = float("nan")
    with pytest.raises(InvalidInputError) as err:
        service_goal_inputs(request, JOINTS)
    assert err.value.field == "goal.point" and error_code_for(err.value) == "invalid_goal"
