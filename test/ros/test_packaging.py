"""Packaging as a ROS 2 workspace sees it: colcon discovery and build, rosdep keys, installed layout, URDF lookup."""

from __future__ import annotations

import ast
import os
import shutil
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
VENV = Path(sys.prefix)

#: Top-level imports of the package's code -> the rosdep key that provides them.
#: Keys checked against ros/rosdistro (jazzy/distribution.yaml, rosdep/base.yaml, rosdep/python.yaml).
ROSDEP_KEYS = {
    "rclpy": "rclpy",
    "rcl_interfaces": "rcl_interfaces",
    "ament_index_python": "ament_index_python",
    "builtin_interfaces": "builtin_interfaces",
    "std_msgs": "std_msgs",
    "sensor_msgs": "sensor_msgs",
    "geometry_msgs": "geometry_msgs",
    "trajectory_msgs": "trajectory_msgs",
    "visualization_msgs": "visualization_msgs",
    "diagnostic_msgs": "diagnostic_msgs",
    "shape_msgs": "shape_msgs",
    "tf2_ros": "tf2_ros",  # imported only when installed (goal frames outside the URDF); a full ROS install has it
    "manip_planner_msgs": "manip_planner_msgs",
    "control_msgs": "control_msgs",  # FollowJointTrajectory; the venv gets third_party/control_msgs
    "action_msgs": "action_msgs",  # GoalStatus of FollowJointTrajectory results
    "launch": "launch",
    "launch_ros": "launch_ros",
    "pinocchio": "pinocchio",
    "coal": "coal",
    "scipy": "python3-scipy",
    "fcl": "python-fcl-pip",
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
}
#: Imports with no rosdep rule: installed from PyPI (requirements.txt), said so in the README.
PIP_ONLY = {"gtsam": "gtsam", "mcap": "mcap", "qpsolvers": "qpsolvers"}
#: Optional imports guarded by try/except ImportError (a full ROS install has rosidl_runtime_py;
#: rosbags, a test dependency, lets replay read sqlite3 bags when installed).
OPTIONAL = {"rosidl_runtime_py", "rosbags"}
TEST_KEYS = {
    "pytest": "python3-pytest",
    "scipy": "python3-scipy",
    "rosbags": "python3-rosbags-pip",
    "catkin_pkg": "python3-catkin-pkg",
    "action_msgs": "action_msgs",
    "lifecycle_msgs": "lifecycle_msgs",  # the lifecycle tests call the node's lifecycle services
}
TEST_PIP_ONLY = {"roboticstoolbox": "roboticstoolbox-python"}


def _package_xml(path: Path):
    root = ET.parse(path).getroot()
    deps = {}
    for tag in ("depend", "exec_depend", "build_depend", "test_depend", "buildtool_depend"):
        for el in root.findall(tag):
            deps.setdefault(tag, set()).add(el.text.strip())
    return root.findtext("name"), deps


def _top_level_imports(paths):
    stdlib = set(sys.stdlib_module_names)
    found = set()
    for path in paths:
        tree = ast.parse(path.read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            else:
                continue
            found |= {n.split(".")[0] for n in names if n.split(".")[0] not in stdlib}
    return found - {"manip_planner", "__future__", "msg_adapters"}  # msg_adapters: see the test below


#: What turns imports of the top-level name into the installed one (the package's only spelling).
SED = (
    "grep -rlE '\\b(from|import) msg_adapters\\b' --include='*.py' manip_planner msg_adapters test scripts launch"
    " | xargs -r sed -i -E 's/\\b(from|import) msg_adapters\\b/\\1 manip_planner.msg_adapters/g'"
    " && .venv/bin/ruff check --fix ."
)


def test_nothing_imports_msg_adapters_as_a_top_level_package():
    """The install has no top-level ``msg_adapters`` (only ``manip_planner.msg_adapters``): such an
    import works from the source tree only and fails in a colcon install."""
    offenders = []
    for path in _sources("manip_planner", "msg_adapters", "launch", "scripts", "test"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            names = []
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                names = [node.module]
            if any(n == "msg_adapters" or n.startswith("msg_adapters.") for n in names):
                offenders.append(f"{path.relative_to(REPO)}:{node.lineno}")
    assert offenders == [], f"import manip_planner.msg_adapters instead ({SED}): {offenders}"


def _sources(*folders):
    return [p for folder in folders for p in (REPO / folder).rglob("*.py") if "__pycache__" not in p.parts]


def test_every_import_of_the_package_is_declared_with_a_rosdep_key_or_pinned():
    name, deps = _package_xml(REPO / "package.xml")
    assert name == "manip_planner"
    run = deps.get("exec_depend", set()) | deps.get("depend", set())
    imports = _top_level_imports(_sources("manip_planner", "msg_adapters", "launch"))
    undeclared = sorted(i for i in imports if i not in ROSDEP_KEYS and i not in PIP_ONLY and i not in OPTIONAL)
    assert undeclared == [], f"imports without a rosdep key or a pip-only entry: {undeclared}"
    for module in imports & set(ROSDEP_KEYS):
        assert ROSDEP_KEYS[module] in run, f"{module}: add <exec_depend>{ROSDEP_KEYS[module]}</exec_depend>"
    assert run - set(ROSDEP_KEYS.values()) == set(), "an exec_depend that nothing imports"
    pins = {line.split("==")[0].split("[")[0].lower() for line in _requirement_lines("requirements.txt")}
    for module, dist in PIP_ONLY.items():
        assert dist in pins, f"{module} has no rosdep key: pin {dist} in requirements.txt"


def test_test_imports_are_declared():
    _, deps = _package_xml(REPO / "package.xml")
    declared = deps.get("test_depend", set())
    imports = _top_level_imports(_sources("test")) - set(ROSDEP_KEYS) - set(PIP_ONLY) - {"conftest", "bench_node"}
    imports -= OPTIONAL | {"rosidl_runtime_py", "std_srvs"}  # std_srvs: in ros-jazzy-common-interfaces
    for module in sorted(imports):
        if module in TEST_KEYS:
            assert TEST_KEYS[module] in declared, f"add <test_depend>{TEST_KEYS[module]}</test_depend>"
        else:
            assert module in TEST_PIP_ONLY, f"test import {module}: declare a rosdep key or a pip-only pin"
    dev = {line.split("==")[0].lower() for line in _requirement_lines("requirements-dev.txt")}
    assert set(TEST_PIP_ONLY.values()) <= dev


def _requirement_lines(name):
    return [
        line.strip()
        for line in (REPO / name).read_text().splitlines()
        if line.strip() and not line.lstrip().startswith("#")
    ]


def test_every_runtime_pin_is_used():
    imports = _top_level_imports(_sources("manip_planner", "msg_adapters", "launch"))
    dist_to_module = {
        "ros-jazzy-rclpy": "rclpy",
        "ros-jazzy-common-interfaces": "sensor_msgs",
        "gtsam": "gtsam",
        "pin": "pinocchio",
        "python-fcl": "fcl",
        "mcap": "mcap",
        "numpy": "numpy",
        "pyyaml": "yaml",
        "matplotlib": "matplotlib",
        "scipy": "scipy",
        "qpsolvers": "qpsolvers",
    }
    for line in _requirement_lines("requirements.txt"):
        dist = line.split("==")[0].split("[")[0].lower()
        if dist == "example-robot-data":  # data (URDFs), found by path: see the lookup test below
            continue
        if dist == "quadprog":  # the QP backend qpsolvers loads by name (solver="quadprog")
            continue
        assert dist in dist_to_module, f"{dist} is pinned but this test does not know what it provides"
        assert dist_to_module[dist] in imports, f"{dist} is pinned but never imported"


def test_interfaces_package_is_a_real_ament_package():
    name, deps = _package_xml(REPO / "manip_planner_msgs" / "package.xml")
    assert name == "manip_planner_msgs"
    assert {"ament_cmake", "rosidl_default_generators"} <= deps["buildtool_depend"]


def test_the_install_holds_no_generic_top_level_package(colcon_install):
    site = colcon_install / "manip_planner" / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}"
    names = sorted(p.name for p in (site / "site-packages").iterdir() if not p.name.endswith(".egg-info"))
    assert names == ["manip_planner"]
    assert (site / "site-packages" / "manip_planner" / "msg_adapters" / "params.py").is_file()
    assert (colcon_install / "manip_planner" / "lib" / "manip_planner" / "reindex").is_file()


def _workspace(tmp_path: Path, link_msgs: bool) -> Path:
    """A colcon workspace with this repository (its tracked and new files) as src/manip_planner."""
    ws = tmp_path / "ws"
    src = ws / "src" / "manip_planner"
    files = subprocess.run(
        ["git", "ls-files", "--cached", "--others", "--exclude-standard"],
        cwd=REPO,
        capture_output=True,
        text=True,
        check=True,
    ).stdout.split()
    for rel in files:
        source = REPO / rel
        if not source.exists() and not source.is_symlink():
            continue  # deleted in the work tree
        target = src / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        if source.is_symlink():
            os.symlink(os.readlink(source), target)
        else:
            shutil.copy2(source, target)
    if link_msgs:
        os.symlink("manip_planner/manip_planner_msgs", ws / "src" / "manip_planner_msgs")
    return ws


def _colcon_env():
    env = dict(os.environ)
    env["AMENT_PREFIX_PATH"] = str(VENV)
    env["CMAKE_PREFIX_PATH"] = str(VENV)
    env["PATH"] = os.pathsep.join([str(VENV / "bin"), env.get("PATH", "")])
    env.pop("PYTHONPATH", None)
    return env


def test_colcon_discovery_needs_the_documented_link(tmp_path):
    colcon = VENV / "bin" / "colcon"
    ws = _workspace(tmp_path, link_msgs=False)
    listed = subprocess.run([str(colcon), "list", "-n"], cwd=ws, env=_colcon_env(), capture_output=True, text=True)
    assert listed.stdout.split() == ["manip_planner"]  # colcon does not look inside a package
    os.symlink("manip_planner/manip_planner_msgs", ws / "src" / "manip_planner_msgs")
    listed = subprocess.run([str(colcon), "list", "-n"], cwd=ws, env=_colcon_env(), capture_output=True, text=True)
    assert sorted(listed.stdout.split()) == ["manip_planner", "manip_planner_msgs"]

    from catkin_pkg.packages import find_packages  # the crawl of `rosdep install --from-paths src`

    names = sorted(p.name for p in find_packages(str(ws / "src")).values())
    assert names == ["manip_planner", "manip_planner_msgs"]


def test_a_fresh_workspace_builds_with_plain_colcon_build(tmp_path):
    if shutil.which("cmake") is None:
        pytest.skip("cmake not installed")
    ws = _workspace(tmp_path, link_msgs=True)
    started = time.monotonic()
    build = subprocess.run(
        [str(VENV / "bin" / "colcon"), "build", "--event-handlers", "console_direct-"],
        cwd=ws,
        env=_colcon_env(),
        capture_output=True,
        text=True,
        timeout=300,
    )
    elapsed = time.monotonic() - started
    assert build.returncode == 0, build.stdout[-4000:] + build.stderr[-4000:]
    assert "2 packages finished" in build.stdout, build.stdout[-2000:]
    print(f"fresh workspace colcon build: {elapsed:.1f} s")
    install = ws / "install"
    py = f"python{sys.version_info.major}.{sys.version_info.minor}"
    sites = [install / pkg / "lib" / py / "site-packages" for pkg in ("manip_planner", "manip_planner_msgs")]
    env = _colcon_env()
    env["AMENT_PREFIX_PATH"] = os.pathsep.join([str(install / "manip_planner"), str(install / "manip_planner_msgs")])
    env["AMENT_PREFIX_PATH"] += os.pathsep + str(VENV)
    env["PYTHONPATH"] = os.pathsep.join(str(s) for s in sites)
    probe = (
        "from ament_index_python.packages import get_package_prefix as p\n"
        "import manip_planner, manip_planner.msg_adapters.params, manip_planner_msgs.srv as s\n"
        "print(p('manip_planner')); print(p('manip_planner_msgs')); print(manip_planner.__file__); print(s.__file__)"
    )
    run = subprocess.run([sys.executable, "-c", probe], cwd="/", env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0, run.stderr
    prefix_planner, prefix_msgs, planner_file, msgs_file = run.stdout.split()
    assert prefix_planner == str(install / "manip_planner") and prefix_msgs == str(install / "manip_planner_msgs")
    assert planner_file.startswith(str(install)) and msgs_file.startswith(str(install))
    exe = install / "manip_planner" / "lib" / "manip_planner" / "reindex"  # what `ros2 run manip_planner reindex` runs
    run = subprocess.run([str(exe), "--help"], env=env, capture_output=True, text=True, timeout=60)
    assert run.returncode == 0 and "metadata.yaml" in run.stdout, run.stderr


def test_default_ur10_urdf_found_in_a_ros_install_prefix(tmp_path, monkeypatch):
    from manip_planner.kinematics.robot_model import default_ur10_urdf_path

    wheel_file = Path(default_ur10_urdf_path())
    prefix = tmp_path / "opt_ros"
    target = prefix / "share" / "example-robot-data" / "robots" / "ur_description" / "urdf" / "ur10_robot.urdf"
    target.parent.mkdir(parents=True)
    shutil.copy(wheel_file, target)
    monkeypatch.setenv("AMENT_PREFIX_PATH", os.pathsep.join([str(tmp_path / "empty"), str(prefix)]))
    assert default_ur10_urdf_path() == str(target)
    monkeypatch.delenv("AMENT_PREFIX_PATH")
    monkeypatch.setenv("EXAMPLE_ROBOT_DATA_MODEL_DIR", str(prefix / "share" / "example-robot-data" / "robots"))
    assert default_ur10_urdf_path() == str(target)
    monkeypatch.delenv("EXAMPLE_ROBOT_DATA_MODEL_DIR")
    assert default_ur10_urdf_path() == str(wheel_file)  # the PyPI wheel's layout as the fallback
