"""Execution parameters: declared with the node's, validated once (msg_adapters.execution_params)."""

from __future__ import annotations

import math

import pytest

from manip_planner.exceptions import InvalidInputError
from manip_planner.msg_adapters.execution_params import (
    EXECUTION_PARAMETER_NAMES,
    ExecutionSettings,
    execution_settings_from_values,
)
from manip_planner.msg_adapters.params import PARAMETERS, settings_from_values
from manip_planner.tracking import TrackingTolerances


def test_declared_with_the_node_parameters_and_defaults():
    specs = {s.name: s for s in PARAMETERS}
    assert set(EXECUTION_PARAMETER_NAMES) <= set(specs)
    assert specs["follow_joint_trajectory_action"].read_only
    assert specs["execution_mode"].descriptor().additional_constraints == "one of: auto, action, topic"
    assert settings_from_values({}).execution == ExecutionSettings()
    assert ExecutionSettings().tolerances == TrackingTolerances()


def test_values_reach_the_monitor_tolerances():
    settings = execution_settings_from_values(
        {
            "execution_mode": "topic",
            "follow_joint_trajectory_action": " /arm/jtc/follow_joint_trajectory ",
            "execution_path_tolerance": 0.2,
            "execution_latency_tolerance": 0.0,
            "execution_goal_tolerance": 0.002,
            "execution_goal_time_tolerance": 1,
            "execution_stall_window": 0.3,
            "execution_stall_motion": 0.01,
            "execution_feedback_timeout": 0.25,
            "execution_cancel_on_error": False,
        }
    )
    assert settings.mode == "topic" and settings.action_name == "/arm/jtc/follow_joint_trajectory"
    assert settings.cancel_on_error is False
    assert settings.tolerances == TrackingTolerances(
        path_tolerance=0.2,
        latency_tolerance=0.0,
        goal_tolerance=0.002,
        goal_time_tolerance=1.0,
        stall_window=0.3,
        stall_motion=0.01,
        feedback_timeout=0.25,
    )


@pytest.mark.parametrize(
    "name, value",
    [
        ("execution_mode", "fast"),
        ("follow_joint_trajectory_action", ""),
        ("follow_joint_trajectory_action", "a b"),
        ("execution_path_tolerance", 0.0),
        ("execution_path_tolerance", math.nan),
        ("execution_goal_time_tolerance", -1.0),
        ("execution_latency_tolerance", 2.0),
        ("execution_stall_window", True),
        ("execution_cancel_on_error", "yes"),
    ],
)
def test_bad_values_are_refused_naming_the_parameter(name, value):
    with pytest.raises(InvalidInputError) as info:
        execution_settings_from_values({name: value})
    assert info.value.field == name
