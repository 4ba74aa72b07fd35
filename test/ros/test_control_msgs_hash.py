"""control_msgs/FollowJointTrajectory as built here carries upstream's RIHS01 type hashes.

ROS 2 (Iron and later) matches endpoints by type name and type hash, so these values decide
whether the planner's FollowJointTrajectory client talks to a real joint_trajectory_controller.
The reference values were not computed here: they are the hashes in the code rosidl generated
for upstream's package in another workspace (control_msgs 5.0.0 built with rosidl on Ubuntu,
``aprs_ws/build/control_msgs/rosidl_generator_c/control_msgs/action/detail/
follow_joint_trajectory__description.c`` and ``..._struct.h`` of the public repository
saahu27/aprs; the three definition files are unchanged from 5.0.0 to 5.8.0, Jazzy's release).
The same file lists the hashes of the types they nest (trajectory_msgs, std_msgs, ...), checked
against the installed ROS wheels too.

The test checks the hashes at runtime (what DDS discovery advertises, from a live action
server's endpoints) and in the installed type description files. It runs wherever
control_msgs is importable: a ROS installation's or the one ``scripts/setup_env.sh`` builds from
``third_party/control_msgs``.
"""

from __future__ import annotations

import json
import os
import time

import pytest

pytest.importorskip("rclpy")
control_msgs_action = pytest.importorskip("control_msgs.action")

_FJT = "control_msgs/action/FollowJointTrajectory"
#: RIHS01 hashes of upstream's control_msgs build (see the module docstring), by type name.
UPSTREAM_HASHES = {
    _FJT: "738ebcb7a2d7cfa42f9f1001cc99ce3a4383d1cfe508015d9be8485e4b1c66f6",
    _FJT + "_Goal": "8a9060704b269608f5a340934cc26e66869dd14bdac29e2e7fd9ec8b9882d205",
    _FJT + "_Result": "8002e99ed2c14c6faa522f2a93c26d744c5982f254f9e98ff9c6f19789bdb220",
    _FJT + "_Feedback": "3fd0aaecf71725121ae1ff7f01098a5e0da581e672be18a6b2c286cb43d96b49",
    _FJT + "_SendGoal": "b13789dddc325a7a962825c45e28c77d37237ec129dd0c34dc5994562938c57f",
    _FJT + "_SendGoal_Request": "179c93691f1f6d1d115881ff88c3917b7cc6eac2ba4bf56766cc7c4389e19ef1",
    _FJT + "_SendGoal_Response": "e6a48ba740ae254500129a877f0b071be8663a115da1a539b74599cc97921fbf",
    _FJT + "_SendGoal_Event": "906dd566308db02673c73c654f69bdd84738589629c1bc2841ddb49059ed1c6f",
    _FJT + "_GetResult": "e3ceb38e3e1867c8dc0f46014df26e90eb93422f27e9e97f936e07f94be4bc8b",
    _FJT + "_GetResult_Request": "ecf7ea8463d3beec7084bca75216d0b01b87b6e1e4e09679bb26093041efcbe9",
    _FJT + "_GetResult_Response": "08eefbaa146ce02ba45898d5e99160afd6c4c54a30d159aee0f2ca6035b1580f",
    _FJT + "_GetResult_Event": "43161a489e52daaa5bbc2fa74f73f1804d099574fcf8f819170807d75472662a",
    _FJT + "_FeedbackMessage": "80398fcb9674a79081a9906e2ccf0c804dd7cb15e22e362e606ee87186beab71",
    "control_msgs/msg/JointTolerance": "c254f9cece0f3b733017b6990fd46d1326e25242d6b8844398c97d9a88e7d648",
    "control_msgs/msg/JointComponentTolerance": "739ea7566931944d33830fa10f1bf5e7a7fbdc3172bce7a7eaac642bd6e3ffa4",
    # nested types, as listed by the same generated file
    "trajectory_msgs/msg/JointTrajectory": "179b33eba59d676f6d967ac71fe35e7ca2f64b2f3928f4a018cec115e213796e",
    "trajectory_msgs/msg/JointTrajectoryPoint": "de8907036d8bd45aac6f30cc9044a3d4a329c42cbf719aff7d95a584cfa532d7",
    "trajectory_msgs/msg/MultiDOFJointTrajectory": "3a18fd095292a65cfde8833c72985a30af981f3ec44494655c6267262b443a4a",
    "trajectory_msgs/msg/MultiDOFJointTrajectoryPoint": (
        "6ada1085b5ee64eaa069b074968e69f0e27c8c5e6f5bb0586dd1c834ef0e32b8"
    ),
    "std_msgs/msg/Header": "f49fb3ae2cf070f793645ff749683ac6b06203e41c891e17701b1cb597ce6a01",
    "builtin_interfaces/msg/Duration": "e8d009f659816f758b75334ee1a9ca5b5c0b859843261f14c7f937349599d93b",
    "builtin_interfaces/msg/Time": "b106235e25a4c5ed35098aa0a61a3ee9c9b18d197f398b0e4206cea9acf9c197",
    "unique_identifier_msgs/msg/UUID": "1b8e8aca958cbea28fe6ef60bf6c19b683c97a9ef60bb34752067d0f2f7ab437",
    "service_msgs/msg/ServiceEventInfo": "41bcbbe07a75c9b52bc96bfd5c24d7f0fc0a08c0cb7921b3373c5732345a6f45",
    "geometry_msgs/msg/Quaternion": "8a765f66778c8ff7c8ab94afcc590a2ed5325a1d9a076ffff38fbce36f458684",
    "geometry_msgs/msg/Transform": "beb83fbe698636351461f6f35d1abb20010c43d55374d81bd041f1ba2581fddc",
    "geometry_msgs/msg/Twist": "9c45bf16fe0983d80e3cfe750d6835843d265a9a6c46bd2e609fcddde6fb8d2a",
    "geometry_msgs/msg/Vector3": "cc12fe83e4c02719f1ce8070bfd14aecd40f75a96696a67a2a1f37f7dbb0765d",
}


def _description_hashes(share: str, relative: str) -> dict:
    with open(os.path.join(share, relative), encoding="utf-8") as f:
        data = json.load(f)
    return {h["type_name"]: h["hash_string"] for h in data["type_hashes"]}


def test_installed_type_descriptions_match_upstream(monkeypatch, ros_harness):
    from ament_index_python.packages import get_package_share_directory

    monkeypatch.setenv("AMENT_PREFIX_PATH", os.environ.get("AMENT_PREFIX_PATH") or ros_harness.ament_prefix_path())

    share = get_package_share_directory("control_msgs")
    found = _description_hashes(share, "action/FollowJointTrajectory.json")
    found.update(_description_hashes(share, "msg/JointTolerance.json"))
    found.update(_description_hashes(share, "msg/JointComponentTolerance.json"))
    assert set(UPSTREAM_HASHES) <= set(found), sorted(set(UPSTREAM_HASHES) - set(found))
    mismatched = {name: found[name] for name, value in UPSTREAM_HASHES.items() if found[name] != "RIHS01_" + value}
    assert not mismatched, mismatched


def test_runtime_endpoint_hash_matches_upstream(rclpy_context):
    """What discovery advertises for a live server's feedback topic (the type hash DDS peers compare)."""
    import rclpy
    from rclpy.action import ActionServer
    from rclpy.executors import SingleThreadedExecutor

    node = rclpy.create_node("hash_probe", context=rclpy_context)
    server = ActionServer(
        node, control_msgs_action.FollowJointTrajectory, "probe/follow_joint_trajectory", lambda handle: None
    )
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(node)
    infos = []
    deadline = time.monotonic() + 5.0
    while time.monotonic() < deadline and not infos:
        executor.spin_once(timeout_sec=0.05)
        infos = node.get_publishers_info_by_topic("/probe/follow_joint_trajectory/_action/feedback")
    try:
        assert infos, "the action server's feedback publisher was not discovered"
        info = infos[0]
        assert info.topic_type == "control_msgs/action/FollowJointTrajectory_FeedbackMessage"
        assert str(info.topic_type_hash) == "RIHS01_" + UPSTREAM_HASHES[info.topic_type]
    finally:
        server.destroy()
        node.destroy_node()
