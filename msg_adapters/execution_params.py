"""Execution parameters: in :mod:`manip_planner.io.execution_settings` (no ROS in them); re-exported here."""

from manip_planner.io.execution_settings import (  # noqa: F401
    DEFAULT_ACTION_NAME,
    EXECUTION_MODES,
    EXECUTION_PARAMETER_NAMES,
    EXECUTION_PARAMETER_ROWS,
    ExecutionSettings,
    execution_param_specs,
    execution_settings_from_values,
)
