"""``manip-plan plan`` on starts whose capsules overlap: decided on the collision meshes (METHOD.md section 26)."""

import json

from manip_planner.cli.main import main
from manip_planner.kinematics.robot_model import default_ur10_urdf_path

#: Random-benchmark UR10 starts (seed 0, as in test/collision/test_start_contact.py). APART: the
#: forearm and wrist_2 capsules overlap by 5.5 mm, the meshes are 11.2 mm apart. TOUCHING: the
#: forearm and wrist_3 capsules overlap by 10 mm and the meshes touch.
APART = ",".join(
    str(v)
    for v in (
        -0.44377702214662884,
        -2.2822584591202926,
        0.9957185181103152,
        1.5705182953814445,
        -2.1115105837343426,
        1.1894178921033083,
    )
)
GOAL = "-0.5031836174144823,0.7710199233599141,0.3877398517205932"
TOUCHING = ",".join(
    str(v)
    for v in (
        1.912533706201752,
        -1.6259933934399624,
        -0.3639802347220261,
        0.9938497447921478,
        3.013572132267023,
        1.9655664484867819,
    )
)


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
