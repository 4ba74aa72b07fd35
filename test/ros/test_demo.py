"""The README's main job (`ros2 run manip_planner demo`) and the launch file for real installs."""

from __future__ import annotations

import importlib.util
import subprocess
from pathlib import Path

from manip_planner.ros.bag_log import bag_topics

REPO = Path(__file__).resolve().parents[2]


def test_demo_reaches_the_goal_and_leaves_a_log_and_a_plot(colcon_install, ros_harness, ros_domain, tmp_path):
    exe = ros_harness.resolve_executable("manip_planner", "demo")
    out = tmp_path / "output"
    run = subprocess.run(
        [str(exe), "--output", str(out), "--domain-id", str(ros_domain), "--timeout", "90"],
        env=ros_harness.ros_run_env(),
        capture_output=True,
        text=True,
        timeout=150,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "the arm arrived" in run.stdout and "plain GPMP2" in run.stdout
    assert "x that of plain GPMP2" in run.stdout
    png = out / "demo_run.png"
    assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    bags = [p for p in (out / "logs").iterdir() if p.is_dir()]
    assert len(bags) == 1 and (bags[0] / "metadata.yaml").is_file()  # closed cleanly
    topics = bag_topics(bags[0])
    assert topics["/manip_planner/log/joint_trajectory_controller/joint_trajectory"][1] == 1
    assert topics["/planner_node/plan/trajectory"][1] == 1  # the plain GPMP2 comparison


def test_launch_file_starts_the_same_pair_from_the_packaged_configs():
    path = REPO / "launch" / "planner_sim.launch.py"
    spec = importlib.util.spec_from_file_location("planner_sim_launch", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)  # importable without launch installed
    assert callable(module.generate_launch_description)
    text = path.read_text()
    for needle in ('executable="sim_arm"', 'executable="planner_node"', '"sim_arm.yaml"', '"planner.yaml"'):
        assert needle in text
    for config in ("sim_arm.yaml", "planner.yaml"):
        assert (REPO / "config" / config).is_file()
