"""``manip-plan plan --robot FILE.urdf --base --tool`` on arms it was not tuned on, and the sweep."""

import json

import numpy as np
import pytest

from manip_planner.cli.arm_sweep import ARMS, arm_urdf_path, load_arm, sweep_arm, table
from manip_planner.cli.main import main
from manip_planner.trajectory.limit_check import check_limits


def _plan(capsys, spec, start, goal, *extra):
    code = main(
        ["plan", "--robot", arm_urdf_path(spec), "--base", spec.base, "--tool", spec.tool]
        + ["--start", ",".join(f"{v:.9f}" for v in start), "--goal", ",".join(f"{v:.9f}" for v in goal)]
        + list(extra)
        + ["--json"]
    )
    captured = capsys.readouterr()
    return code, json.loads(captured.out.strip().splitlines()[-1]), captured.err


def _problem(robot, seed):
    """A start and a goal configuration clear of self-collision (capsules), the goal's tool position."""
    from manip_planner.planner import Planner

    checker = Planner(robot).self_checker
    rng = np.random.default_rng(seed)
    lo, hi = robot.limits.lower + 0.2, robot.limits.upper - 0.2
    data = robot.create_data()
    q = [x for x in (rng.uniform(lo, hi) for _ in range(60)) if checker.min_clearance(data, x)[0] > 0.01][:2]
    return q[0], robot.tool_position(data, q[1])


def _within_limits(robot, obj):
    lim = obj["joint_limits"]
    acc = [np.inf if a is None else a for a in lim["max_acceleration"]]  # JSON null = no limit
    limits = robot.limits.replace(velocity=lim["max_velocity"], acceleration=acc)
    return (
        check_limits(
            limits,
            obj["joint_names"],
            np.array(obj["times"]),
            np.array(obj["positions"]),
            np.array(obj["velocities"]),
            np.array(obj["accelerations"]),
        )
        is None
    )


def test_five_joint_arm_plans_with_translation_manipulability(capsys):
    spec = ARMS["so100"]
    robot = load_arm(spec)
    start = np.array([0.0, 1.0, -1.0, 0.0, 0.0])
    code, obj, err = _plan(capsys, spec, start, [0.0, -0.2, 0.15], "--sample-dt", "0.05")
    assert code == 0 and obj["status"] == "ok", obj["message"]
    assert len(obj["joint_names"]) == 5 and "gripper" not in obj["joint_names"]
    assert any("translation" in w for w in obj["warnings"]) and "translation" in err
    assert any("no acceleration limits" in w for w in obj["warnings"])
    assert 0.0 < obj["lambda_max"] < 0.1 and _within_limits(robot, obj)


def test_continuous_joints_plan_through_the_cli(capsys):
    spec = ARMS["kinova_j2s6s200"]
    robot = load_arm(spec)
    start, goal = np.array([0.0, 2.0, 2.0, 0.0, 2.0, 0.0]), np.array([0.3, 0.1, 0.3])
    code, obj, _ = _plan(capsys, spec, start, goal, "--duration", "auto", "--sample-dt", "0.05")
    assert code == 0 and obj["status"] == "ok", obj["message"]
    assert obj["joint_names"] == list(robot.joint_names) and len(obj["joint_names"]) == 6
    assert any("continuous joints" in w for w in obj["warnings"])
    assert _within_limits(robot, obj) and obj["goal_error_m"] <= 1e-3


def test_sub_chain_plans_through_the_cli(capsys):
    spec = ARMS["tiago_arm"]
    robot = load_arm(spec)
    start, goal = _problem(robot, 3)
    code, obj, _ = _plan(capsys, spec, start, goal, "--no-singularity", "--sample-dt", "0.05")
    assert code == 0 and obj["status"] == "ok", obj["message"]
    assert obj["joint_names"] == [f"arm_{k}_joint" for k in range(1, 8)] and _within_limits(robot, obj)


@pytest.mark.parametrize("flag", ["--base", "--tool"])
def test_bad_frame_exits_2_with_the_frame(capsys, flag):
    spec = ARMS["z1"]
    args = {"--base": spec.base, "--tool": spec.tool, flag: "no_such_frame"}
    code = main(
        ["plan", "--robot", arm_urdf_path(spec), "--base", args["--base"], "--tool", args["--tool"]]
        + ["--start", "0,0,0,0,0,0", "--goal", "0.3,0,0.3", "--json"]
    )
    obj = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert code == 2 and obj["error_code"] == "unknown_frame" and "no_such_frame" in obj["message"]


def test_sweep_of_one_arm_reports_without_crashing():
    outcome = sweep_arm(ARMS["z1"], problems=1, variants=["free", "self+srdf"])
    assert outcome.loads and outcome.bad_frames_typed and outcome.lambda_max_bounds
    assert not outcome.crashes and sum(outcome.statuses.values()) == 2
    assert outcome.ok_within_limits == outcome.ok_plans
    assert "| z1 | 6 | yes | yes |" in table([outcome])
