"""``manip-plan plan`` on starts whose capsules overlap: decided on the collision meshes (METHOD.md section 26)."""

import json

from manip_planner.cli.main import main
from manip_planner.kinematics.robot_model import default_ur10_urdf_path
from manip_planner.scenarios import START_CONTACT_APART, START_CONTACT_TOUCHING

#: UR10 starts in capsule contact (METHOD.md section 26), as --start / --goal values.
APART = ",".join(map(repr, START_CONTACT_APART.start_q))
GOAL = ",".join(map(repr, START_CONTACT_APART.goal_position))
TOUCHING = ",".join(map(repr, START_CONTACT_TOUCHING.start_q))


def run(capsys, *args):
    code = main(["plan", *args, "--json"])
    captured = capsys.readouterr()
    out = captured.out.strip().splitlines()
    assert len(out) == 1, out
    return code, json.loads(out[0]), captured.err


def test_a_start_whose_meshes_are_apart_is_planned(capsys):
    code, obj, _ = run(capsys, "--start", APART, "--goal", GOAL, "--no-singularity")
    assert code == 0 and obj["status"] == "ok", obj["message"]


def test_a_start_whose_meshes_touch_is_refused(capsys):
    code, obj, _ = run(capsys, "--start", TOUCHING, "--goal", GOAL, "--no-singularity")
    assert code == 1 and obj["status"] == "start_in_self_collision"
    assert "so do their meshes" in obj["message"]


def test_meshes_not_found_keep_the_capsule_decision_with_a_warning(capsys, tmp_path):
    text = open(default_ur10_urdf_path()).read().replace("package://example-robot-data/", "package://no_such_pkg/")
    urdf = tmp_path / "ur10_without_meshes.urdf"
    urdf.write_text(text)
    code, obj, err = run(capsys, "--robot", str(urdf), "--start", APART, "--goal", GOAL, "--no-singularity")
    assert code == 1 and obj["status"] == "start_in_self_collision"
    assert "so do their meshes" not in obj["message"]
    assert "collision meshes cannot be loaded" in err
