"""The one settings loader (manip_planner.io.settings): values, parameter files, overrides; no ROS."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from manip_planner.config import PlannerConfig
from manip_planner.exceptions import InvalidInputError
from manip_planner.io.parameters import PARAMETERS, PLANNER_FIELDS
from manip_planner.io.settings import NodeSettings, load_settings, settings_from_values

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "config" / "planner.yaml"


def test_defaults_are_the_planner_config_defaults():
    settings = load_settings()
    assert isinstance(settings, NodeSettings)
    assert settings.planner == PlannerConfig()
    assert {f for f in PLANNER_FIELDS} <= {s.name for s in PARAMETERS}


def test_files_then_overrides_later_wins(tmp_path):
    first = tmp_path / "a.yaml"
    first.write_text("planner_node:\n  ros__parameters:\n    qc: 2.0\n    sample_rate: 50.0\n")
    second = tmp_path / "b.yaml"
    second.write_text("/**:\n  ros__parameters:\n    qc: 3.0\n")
    settings = load_settings({"qc": 1.5, "n_support": 20}, files=[first, second], overrides={"sample_rate": 25.0})
    assert settings.planner.qc == 3.0 and settings.planner.n_support == 20 and settings.sample_rate == 25.0
    # the same values through the node's path (a mapping of parameter values) give the same settings
    assert settings == settings_from_values({"qc": 3.0, "n_support": 20, "sample_rate": 25.0})


def test_the_shipped_parameter_file_loads():
    settings = load_settings(files=[str(SHIPPED)])
    assert settings.planner.n_support >= 1 and settings.sample_rate > 0


@pytest.mark.parametrize(
    "values, field",
    [({"qc": -1.0}, "qc"), ({"sample_rate": 0.0}, "sample_rate"), ({"obstacles": ["{type: cone}"]}, "obstacles[0]")],
)
def test_invalid_values_name_the_parameter(values, field):
    with pytest.raises(InvalidInputError) as err:
        load_settings(overrides=values)
    assert str(err.value.field).startswith(field)


def test_a_missing_file_is_an_invalid_input(tmp_path):
    with pytest.raises(InvalidInputError) as err:
        load_settings(files=[str(tmp_path / "nope.yaml")])
    assert err.value.field == "config"


def test_the_loader_and_the_execution_core_import_no_ros():
    code = (
        "import sys, manip_planner.io.settings, manip_planner.execution; "
        "bad = sorted(m for m in sys.modules if m.split('.')[0] in "
        "('rclpy', 'rcl_interfaces', 'sensor_msgs', 'trajectory_msgs', 'manip_planner_msgs')); "
        "print(bad); sys.exit(1 if bad else 0)"
    )
    run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert run.returncode == 0, run.stdout + run.stderr
