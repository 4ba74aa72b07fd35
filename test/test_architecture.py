"""The math core imports neither ROS, nor message packages, nor plotting."""

import ast
import pathlib

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
CORE_PACKAGES = ("", "kinematics", "collision", "trajectory", "solvers", "factors")
CORE = [p for sub in CORE_PACKAGES for p in sorted((ROOT / "manip_planner" / sub).glob("*.py"))]
FORBIDDEN = (
    "rclpy",
    "matplotlib",
    "sensor_msgs",
    "geometry_msgs",
    "trajectory_msgs",
    "visualization_msgs",
    "std_msgs",
    "builtin_interfaces",
    "manip_planner_msgs",
    "msg_adapters",
    "mcap",
    "rosbags",
    "yaml",
)


def _imports(path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            yield node.module


def test_core_modules_exist():
    names = {p.stem for p in CORE}
    assert {"robot_model", "manipulability", "gp", "curve", "planner", "replanner", "linear", "capsules"} <= names


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(ROOT)))
def test_core_has_no_edge_imports(path):
    bad = [m for m in _imports(path) if m.split(".")[0] in FORBIDDEN]
    assert bad == [], f"{path.name} imports {bad}"


@pytest.mark.parametrize("path", CORE, ids=lambda p: str(p.relative_to(ROOT)))
def test_core_modules_stay_small(path):
    assert len(path.read_text().splitlines()) < 600


def test_core_does_no_file_io():
    offenders = []
    for path in CORE:
        if path.name == "robot_model.py":  # from_urdf_file reads the URDF text, documented
            continue
        src = path.read_text()
        if "open(" in src.replace("isopen(", ""):
            offenders.append(path.name)
    assert offenders == []
