"""Offline bag replay: the committed run logs of bags/, regressions, foreign rosbag2 MCAP bags."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from manip_planner.ros.bag import read_bag
from manip_planner.ros.replay import main as replay_main
from manip_planner.ros.replay import replay_bag
from manip_planner.ros.run_log import LOG_PREFIX

REPO = Path(__file__).resolve().parents[2]
BAGS = sorted(p for p in (REPO / "bags").iterdir() if (p / "metadata.yaml").is_file())


def test_committed_bags_exist_and_are_small():
    assert len(BAGS) >= 2
    for bag in BAGS:
        assert sum(f.stat().st_size for f in bag.iterdir()) < 1_000_000, bag


@pytest.mark.parametrize("bag", BAGS, ids=lambda p: p.name)
def test_committed_bag_replays_clean_through_ros2_run(bag, colcon_install, ros_harness, tmp_path):
    exe = ros_harness.resolve_executable("manip_planner", "replay")
    report_file = tmp_path / "report.json"
    run = subprocess.run(
        [str(exe), str(bag), "--json", str(report_file)],
        env=ros_harness.ros_run_env(),
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert run.returncode == 0, run.stdout + run.stderr
    assert "RESULT: PASS" in run.stdout and "settings: recorded in the bag" in run.stdout
    report = json.loads(report_file.read_text())
    compared = [e for e in report["episodes"] if e["compared"]]
    assert len(compared) >= 3
    assert {e["source"] for e in compared} == {"topic", "service"}
    for e in compared:
        assert e["max_joint_deviation"] < 1e-6, e  # same code, same inputs: the same plan
        assert abs(e["manipulability_drop"]) < 1e-6, e


def test_isam2_replans_are_repeated_on_the_plan_they_updated():
    report = replay_bag(str(REPO / "bags" / "ur10_singular_start"))
    isam2 = [e for e in report.episodes if e.recorded_method == "isam2"]
    assert isam2, "the committed bag holds no iSAM2 replan (re-record: scripts/record_bags.py)"
    for e in isam2:
        assert e.compared and e.status.startswith("isam2/"), e
        assert e.max_joint_deviation < 1e-6, e


def test_a_planner_change_that_loses_manipulability_fails(tmp_path, capsys):
    config = tmp_path / "plain.yaml"
    # a singularity cost this weak is plain GPMP2: the paths run through the singular region
    config.write_text(
        "planner_node:\n  ros__parameters:\n    sigma_singularity: 1000.0\n    singularity_continuation: [1000.0]\n"
    )
    code = replay_main([str(REPO / "bags" / "ur10_singular_start"), "--config", str(config), "--no-service"])
    out = capsys.readouterr().out
    assert code == 1, out
    assert "EXCEEDED" in out and "manipulability" in out and "RESULT: FAIL" in out
    assert f"+ {config}" in out


def test_thresholds_are_options(tmp_path, capsys):
    config = tmp_path / "slow.yaml"
    config.write_text("planner_node:\n  ros__parameters:\n    qc: 10.0\n")
    bag = str(REPO / "bags" / "ur10_goal_sequence")
    assert replay_main([bag, "--config", str(config), "--max-joint-deviation", "0.0"]) == 1
    assert "joint_deviation" in capsys.readouterr().out
    assert (
        replay_main([bag, "--config", str(config), "--max-joint-deviation", "100", "--max-manipulability-drop", "100"])
        == 0
    )
    assert replay_main([bag, "--max-joint-deviation", "-1"]) == 2


def test_unusable_input_exits_2(tmp_path, capsys):
    assert replay_main([str(tmp_path / "missing_bag")]) == 2
    assert "bag_unreadable" in capsys.readouterr().err
    assert replay_main([str(BAGS[0]), "--goal-topic", "/no_such_topic"]) == 2
    assert "/no_such_topic" in capsys.readouterr().err
    assert replay_main([str(BAGS[0]), "--goal-topic", "/joint_states"]) == 2
    assert "expected geometry_msgs/msg/PointStamped" in capsys.readouterr().err


def _write_foreign_bag(source: Path, target: Path) -> int:
    """A rosbag2 MCAP bag written by rosbags (not by us) with other topic names.

    It holds a 'live' joint-state stream (the recorded states, each repeated, plus a
    decoy before it), goals as RViz clicks and the controller's trajectories, and no
    settings or diagnostics. Returns the number of goals.
    """
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore
    from sensor_msgs.msg import JointState

    store = get_typestore(Stores.ROS2_JAZZY)
    names = {
        "/joint_states": ("/arm/joint_states", "sensor_msgs/msg/JointState"),
        "/goal_point": ("/clicked_point", "geometry_msgs/msg/PointStamped"),
        LOG_PREFIX + "/joint_trajectory_controller/joint_trajectory": (  # the run log's name of the command
            "/arm_controller/joint_trajectory",
            "trajectory_msgs/msg/JointTrajectory",
        ),
    }
    goals = 0
    with Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connections = {
            topic: writer.add_connection(new, msgtype, typestore=store) for topic, (new, msgtype) in names.items()
        }
        for topic, msg, stamp in read_bag(source, topics=list(names)):
            if topic == "/joint_states":
                decoy = JointState(name=list(msg.name), position=[0.0] * len(msg.name))
                writer.write(connections[topic], stamp - 3_000_000, serialize_message(decoy))
                writer.write(connections[topic], stamp - 2_000_000, serialize_message(msg))
            if topic == "/goal_point":
                goals += 1
            writer.write(connections[topic], stamp, serialize_message(msg))
    return goals


def test_any_rosbag2_mcap_with_the_topics_named(tmp_path):
    bag = tmp_path / "foreign"
    goals = _write_foreign_bag(REPO / "bags" / "ur10_goal_sequence", bag)
    report = replay_bag(
        str(bag),
        joint_states_topic="/arm/joint_states",
        goal_topic="/clicked_point",
        trajectory_topic="/arm_controller/joint_trajectory",
    )
    assert report.settings_source == "defaults"
    assert len(report.episodes) == goals == report.compared >= 3
    assert report.ok, report.format()
    assert max(e.max_joint_deviation for e in report.episodes) < 1e-6


def test_module_runs_as_a_script():
    run = subprocess.run(
        [sys.executable, "-m", "manip_planner.ros.replay", "--help"], capture_output=True, text=True, timeout=60
    )
    assert run.returncode == 0 and "--max-manipulability-drop" in run.stdout


# ---------------------------------------------------------------------- honest exit codes, other writers
def _copy_bag(source: Path, target: Path, rename=None, only=None, transform=None) -> None:
    """Copy ``source`` with rosbags' writer, topics renamed by ``rename``; ``transform(topic, msg)`` may edit."""
    from rclpy.serialization import serialize_message
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from manip_planner.ros.bag import bag_topics

    store = get_typestore(Stores.ROS2_JAZZY)
    rename = rename or {}
    topics = {t: ty for t, (ty, _) in bag_topics(source).items() if only is None or t in only}
    with Writer(target, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t: writer.add_connection(rename.get(t, t), ty, typestore=store) for t, ty in topics.items()}
        for topic, msg, stamp in read_bag(source, topics=list(topics)):
            if transform is not None:
                msg = transform(topic, msg)
            writer.write(conns[topic], stamp, serialize_message(msg))


def test_run_logs_with_the_command_topic_under_the_log_prefix_replay_the_same(tmp_path):

    old = "/joint_trajectory_controller/joint_trajectory"
    bag = tmp_path / "new_names"
    _copy_bag(REPO / "bags" / "ur10_goal_sequence", bag, rename={old: LOG_PREFIX + old})
    report = replay_bag(str(bag))
    reference = replay_bag(str(REPO / "bags" / "ur10_goal_sequence"))
    assert report.compared == reference.compared >= 3
    assert report.ok and max(e.max_joint_deviation for e in report.episodes if e.compared) < 1e-6


def test_missing_joint_states_topic_exits_2_naming_the_topics(capsys):
    assert replay_main([str(BAGS[0]), "--joint-states-topic", "/arm/joint_states"]) == 2
    err = capsys.readouterr().err
    assert "no joint-states topic '/arm/joint_states'" in err and "/joint_states" in err
    assert "RESULT: PASS" not in err


def test_every_goal_rejected_exits_3(tmp_path, capsys):
    def other_frame(topic, msg):
        if topic == "/goal_point":
            msg.header.frame_id = "no_such_frame"
        return msg

    bag = tmp_path / "rejected"
    _copy_bag(REPO / "bags" / "ur10_goal_sequence", bag, only={"/joint_states", "/goal_point"}, transform=other_frame)
    code = replay_main([str(bag)])
    out = capsys.readouterr().out
    assert code == 3, out
    assert "RESULT: NOTHING PLANNED" in out and "RESULT: PASS" not in out
    assert "rejected: unknown_frame" in out
    assert "0 planned, 0 compared" in out


def test_a_bag_written_by_rosbags_with_goals_only_replays_and_prints_the_new_figures(tmp_path, capsys):
    """JointState + PointStamped written by another tool: nothing to compare, every goal planned."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from manip_planner.scenarios import UNCONSTRAINED

    store = get_typestore(Stores.ROS2_JAZZY)
    JointState = store.types["sensor_msgs/msg/JointState"]
    PointStamped = store.types["geometry_msgs/msg/PointStamped"]
    Header = store.types["std_msgs/msg/Header"]
    Time = store.types["builtin_interfaces/msg/Time"]
    Point = store.types["geometry_msgs/msg/Point"]
    import numpy as np

    names = ["shoulder_pan_joint", "shoulder_lift_joint", "elbow_joint", "wrist_1_joint", "wrist_2_joint"]
    names += ["wrist_3_joint"]
    q = np.asarray(UNCONSTRAINED.start_q, dtype=float)
    goals = [tuple(UNCONSTRAINED.goal_position), (0.9, 0.4, 0.5)]
    bag = tmp_path / "rosbags_bag"
    t0 = 1_700_000_000_000_000_000
    with Writer(bag, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        js = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=store)
        gp = writer.add_connection("/goal_point", "geometry_msgs/msg/PointStamped", typestore=store)
        for k, goal in enumerate(goals):
            stamp = t0 + k * 1_000_000_000
            header = Header(stamp=Time(sec=k, nanosec=0), frame_id="")
            state = JointState(header=header, name=names, position=q, velocity=np.zeros(6), effort=np.zeros(0))
            writer.write(js, stamp, store.serialize_cdr(state, js.msgtype))
            point = PointStamped(header=Header(stamp=Time(sec=k, nanosec=1), frame_id="base_link"), point=Point(*goal))
            writer.write(gp, stamp + 1000, store.serialize_cdr(point, gp.msgtype))
    code = replay_main([str(bag)])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "2 goals, 2 planned, 0 compared" in out and "RESULT: PASS" in out
    assert out.count("no recording; new: final lam") == 2
    report = replay_bag(str(bag))
    for e in report.episodes:
        assert e.planned and not e.compared
        assert e.new_mean_manipulability > 0 and e.new_goal_error_m < 1e-3 and e.new_duration_s > 0


def test_sqlite3_bags_are_read_through_rosbags(tmp_path, capsys):
    """(Without rosbags installed they are refused with the conversion command: test_replay_foreign_bags.)"""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / "db3_bag"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        writer.add_connection("/goal_point", "geometry_msgs/msg/PointStamped", typestore=store)
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "no joint-states topic '/joint_states'" in err  # read: the topics are listed


def test_a_truncated_bag_replays_with_one_warning(tmp_path, capsys, caplog):
    source = REPO / "bags" / "ur10_goal_sequence"
    bag = tmp_path / "torn"
    bag.mkdir()
    mcap = next(source.glob("*.mcap"))
    data = mcap.read_bytes()
    (bag / mcap.name).write_bytes(data[: int(len(data) * 0.8)])  # no summary, no metadata.yaml
    with caplog.at_level("WARNING"):
        code = replay_main([str(bag)])
    out = capsys.readouterr().out
    assert code in (0, 1), out
    warnings = [r for r in caplog.records if "truncated or corrupt" in r.getMessage()]
    assert len(warnings) == 1, [r.getMessage() for r in caplog.records]


def test_a_run_log_of_a_namespaced_node_replays_like_the_original(tmp_path):

    source = REPO / "bags" / "ur10_goal_sequence"
    command = "/joint_trajectory_controller/joint_trajectory"
    rename = {
        "/joint_states": "/arm/joint_states",
        "/goal_point": "/arm/goal_point",
        LOG_PREFIX + command: LOG_PREFIX + "/arm" + command,
        "/diagnostics": "/arm/diagnostics",
        "/planner_node/settings": "/arm/planner_node/settings",
        "/planner_node/plan/start": "/arm/planner_node/plan/start",
        "/planner_node/plan/goal": "/arm/planner_node/plan/goal",
        "/planner_node/plan/trajectory": "/arm/planner_node/plan/trajectory",
    }
    bag = tmp_path / "namespaced"
    _copy_bag(source, bag, rename=rename)
    report = replay_bag(
        str(bag),
        joint_states_topic="/arm/joint_states",
        goal_topic="/arm/goal_point",
        trajectory_topic="/arm" + command,
    )
    reference = replay_bag(str(source))
    assert report.settings_source == "recorded in the bag"
    assert [e.status for e in report.episodes] == [e.status for e in reference.episodes]
    assert [e.recorded_status for e in report.episodes] == [e.recorded_status for e in reference.episodes]
    assert {e.source for e in report.episodes if e.compared} == {"topic", "service"}
    assert report.compared == reference.compared and report.ok
