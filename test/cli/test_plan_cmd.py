"""The ``manip-plan plan`` contract: one JSON object, exit codes 0 / 1 / 2."""

import json
import subprocess
import sys

import pytest

from manip_planner.cli.main import main
from manip_planner.scenarios import TABLE, UNCONSTRAINED

START = ",".join(str(v) for v in UNCONSTRAINED.start)
GOAL = ",".join(str(v) for v in UNCONSTRAINED.goal)
KEYS = {
    "status",
    "message",
    "joint_names",
    "times",
    "positions",
    "velocities",
    "manipulability",
    "lambda_max",
    "goal_error_m",
    "min_clearance_m",
    "iterations",
    "solve_time_s",
}


def run(capsys, *args):
    code = main(["plan", *args, "--json"])
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1, out
    return code, json.loads(out[0])


def test_plain_plan_json(capsys):
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--no-singularity", "--sample-dt", "0.05")
    assert code == 0 and obj["status"] == "ok"
    assert KEYS <= set(obj)
    assert obj["joint_names"][0] == "shoulder_pan_joint"
    n = len(obj["times"])
    assert n == 41 and len(obj["positions"]) == n and len(obj["velocities"][0]) == 6
    assert len(obj["manipulability"]) == n
    assert obj["min_clearance_m"] is None and obj["goal_error_m"] <= 1e-3


def test_obstacle_and_settings(capsys):
    code, obj = run(
        capsys,
        "--start",
        START,
        "--goal",
        GOAL,
        "--obstacle",
        "box:0,-1.0,0.5,0.2,0.2,0.2",
        "--obstacle",
        "sphere:-0.8,0,0.5,0.1",
        "--support",
        "10",
        "--interp",
        "2",
        "--duration",
        "2.0",
    )
    assert code == 0, obj["message"]
    assert obj["min_clearance_m"] > 0.05


def test_table_through_cli(capsys, tmp_path):
    cfg = tmp_path / "table.yaml"
    cfg.write_text(f"sigma_singularity: {TABLE.config['sigma_singularity']}\n")
    box = "box:" + ",".join(str(v) for v in (*TABLE.obstacles[0].center, *TABLE.obstacles[0].size))
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--obstacle", box, "--config", str(cfg))
    assert code == 0, obj["message"]
    assert obj["min_clearance_m"] >= 0.0


def test_config_file(capsys, tmp_path):
    cfg = tmp_path / "planner.yaml"
    cfg.write_text(
        "planner_node:\n  ros__parameters:\n    n_support: 8\n    duration: 2.5\n    base_frame: base_link\n"
    )
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--config", str(cfg), "--no-singularity")
    assert code == 0 and obj["times"][-1] == pytest.approx(2.5)


@pytest.mark.parametrize(
    "args, field",
    [
        (["--start", "a,b,c,d,e,f", "--goal", GOAL], "--start"),
        (["--start", "0,0,0", "--goal", GOAL], "--start"),
        (["--start", START, "--goal", "1,2"], "goal_position"),
        (["--start", START, "--goal", "nan,0,0.5"], "goal_position"),
        (["--start", START, "--goal", GOAL, "--obstacle", "box:1,2,3"], "box"),
        (["--start", START, "--goal", GOAL, "--obstacle", "cone:1,2,3,4"], "obstacle"),
        (["--start", START, "--goal", GOAL, "--robot", "/nonexistent.urdf"], "--robot"),
        (["--start", START, "--goal", GOAL, "--tool", "no_such_frame"], "tool_frame"),
        (["--start", START, "--goal", GOAL, "--support", "0"], "n_support"),
        (["--start", START], "--goal"),
    ],
)
def test_invalid_input_exit_2(capsys, args, field):
    code, obj = run(capsys, *args)
    assert code == 2 and obj["status"] == "invalid_input"
    assert field in obj["message"]


def test_unreachable_goal_exit_1(capsys):
    code, obj = run(capsys, "--start", START, "--goal", "4,0,0.5")
    assert code == 1 and obj["status"] == "goal_unreachable"


def test_console_script_runs():
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "manip_planner.cli.main",
            "plan",
            "--start",
            START,
            "--goal",
            GOAL,
            "--no-singularity",
            "--json",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["status"] == "ok"
    assert "Traceback" not in proc.stderr


def test_link_capsule_overrides_from_the_config_file(capsys, tmp_path):
    box = "box:0,-1.0,0.5,0.2,0.2,0.2"
    base = ["--start", START, "--goal", GOAL, "--obstacle", box, "--no-singularity"]
    code, plain = run(capsys, *base)
    cfg = tmp_path / "capsules.yaml"
    cfg.write_text(
        "link_capsules:\n  shoulder_link: {radius: 0.2}\n  upper_arm_link: {radius: 0.2}\n"
        "  forearm_link: {radius: 0.2}\n"
    )
    code2, fat = run(capsys, *base, "--config", str(cfg))
    assert code == code2 == 0
    assert fat["min_clearance_m"] < plain["min_clearance_m"] - 0.09  # radii grew by >= 0.12 m


@pytest.mark.parametrize(
    "text, field",
    [
        ("link_capsules:\n  no_such_link: {radius: 0.1}\n", "no_such_link"),
        ("link_capsules: [1, 2]\n", "link_capsules"),
        ("link_capsules:\n  forearm_link: {radius: -1}\n", "radius"),
    ],
)
def test_bad_link_capsules_are_invalid_input(capsys, tmp_path, text, field):
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--config", str(cfg))
    assert code == 2 and obj["status"] == "invalid_input" and field in obj["message"]


# ---------------------------------------------------------------------------- joint limits, duration
@pytest.mark.parametrize(
    "text, field",
    [
        ("joint_limits:\n  wrist_9_joint:\n    max_velocity: 1.0\n", "joint_limits.wrist_9_joint"),
        ("joint_limits:\n  elbow_joint:\n    max_acceleration: -3\n", "joint_limits.elbow_joint.max_acceleration"),
        ("joint_limits:\n  elbow_joint:\n    max_velocity: .nan\n", "joint_limits.elbow_joint.max_velocity"),
        ("joint_limits: [not, yaml: {", "joint_limits"),
    ],
)
def test_bad_joint_limits_file_exits_2_naming_joint_and_field(capsys, tmp_path, text, field):
    path = tmp_path / "limits.yaml"
    path.write_text(text)
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--joint-limits", str(path))
    assert code == 2 and obj["status"] == "invalid_input"
    assert obj["message"].startswith(field + "=")


def test_shipped_limits_are_used_and_kept(capsys):
    import numpy as np

    code, obj = run(capsys, "--start", START, "--goal", GOAL)
    assert code == 0 and obj["status"] == "ok"
    assert obj["joint_limits"]["max_acceleration"] == [10.0] * 6
    acc = np.abs(np.array(obj["accelerations"]))
    assert acc.max() <= 10.0 * (1 + 1e-6)
    # independent of the reported accelerations: finite differences of the velocities
    t, v = np.array(obj["times"]), np.array(obj["velocities"])
    assert np.max(np.abs(np.diff(v, axis=0)) / np.diff(t)[:, None]) <= 10.0 * (1 + 1e-6)


def test_duration_auto_and_panda(capsys):
    code, obj = run(capsys, "--robot", "panda", "--start=0,-0.5,0,-2,0,1.5,0.7", "--goal", "0.4,0.3,0.5")
    assert code == 0 and obj["joint_names"][0] == "panda_joint1" and obj["duration"] == 2.0
    code, auto = run(
        capsys, "--robot", "panda", "--start=0,-0.5,0,-2,0,1.5,0.7", "--goal", "0.4,0.3,0.5", "--duration", "auto"
    )
    assert code == 0 and auto["status"] == "ok"
    assert 0.1 < auto["duration"] < 2.0 and auto["times"][-1] == pytest.approx(auto["duration"])
    assert len(auto["attempts"]) >= 2 and all("duration" in a["name"] for a in auto["attempts"])


def test_too_short_duration_is_refused_with_its_code(capsys):
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--duration", "0.0015")
    assert code == 1 and obj["status"] == "duration_infeasible"
    assert "at least" in obj["message"]
    code, obj = run(capsys, "--start", START, "--goal", GOAL, "--duration", "soon")
    assert code == 2 and obj["message"].startswith("--duration=")
