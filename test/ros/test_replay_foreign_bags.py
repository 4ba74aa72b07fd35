"""Replay of bags written by other tools: a compatibility sweep.

Every bag here is written from Python the way another recorder writes it (``ros2 bag
record``'s MCAP layout through the ``mcap`` package, or ``rosbags``), from the inputs of
the committed run log ``bags/ur10_goal_sequence`` (its joint states, goals and the
trajectories the node sent). Each case either replays with the plans of the reference
(the same inputs under their original names: the same episodes, and every recorded
trajectory matched within 1e-6 rad) or exits 2 with a specific message, never a traceback.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
import yaml

from manip_planner.ros.bag import read_bag
from manip_planner.ros.replay import main as replay_main
from manip_planner.ros.replay import replay_bag
from manip_planner.ros.run_log import LOG_PREFIX

REPO = Path(__file__).resolve().parents[2]
SOURCE = REPO / "bags" / "ur10_goal_sequence"
COMMAND = "/joint_trajectory_controller/joint_trajectory"
TYPES = {
    "/joint_states": "sensor_msgs/msg/JointState",
    "/goal_point": "geometry_msgs/msg/PointStamped",
    COMMAND: "trajectory_msgs/msg/JointTrajectory",
}
QOS_YAML = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 2\n  deadline:\n    sec: 9223372036\n"
    "    nsec: 854775807\n  lifespan:\n    sec: 9223372036\n    nsec: 854775807\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 9223372036\n    nsec: 854775807\n"
    "  avoid_ros_namespace_conventions: false\n"
)


def _inputs():
    """``[(topic, msg, log_time_ns)]``: the source log's inputs under the plain ROS names."""
    out = []
    for topic, msg, stamp in read_bag(SOURCE, topics=["/joint_states", "/goal_point", LOG_PREFIX + COMMAND]):
        out.append((COMMAND if topic == LOG_PREFIX + COMMAND else topic, msg, stamp))
    return out


@pytest.fixture
def inputs():
    """Fresh messages for each test (tests edit them)."""
    return _inputs()


def _definition(type_name: str) -> bytes:
    """rosbag2's ``ros2msg`` schema text (root, then ``====``-separated ``MSG:`` dependencies), by rosbags."""
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    try:
        return store.generate_msgdef(type_name, ros_version=2)[0].encode()
    except Exception:  # noqa: BLE001 - a type the store lacks: any text (the reader does not parse it)
        return b"# custom type\nuint8 data\n"


def write_mcap(path: Path, records, compression="zstd", chunked=True, finish=True, chunk_size=1 << 20, types=None):
    """An MCAP file as rosbag2's mcap storage plugin writes it (profile ``ros2``, ``ros2msg`` schemas,
    ``cdr`` channels with ``offered_qos_profiles`` YAML text and ``topic_type_hash`` metadata).

    ``records``: ``(topic, msg or bytes, log_time_ns)``; ``types`` maps topics to type names
    (default: the message's). ``finish=False`` leaves the file as a killed writer does.
    """
    from mcap.writer import CompressionType, Writer

    from manip_planner.ros.bag.cdr import serialize_cdr
    from manip_planner.ros.bag.schema import message_type_name

    fh = open(path, "wb")
    writer = Writer(
        fh,
        chunk_size=chunk_size,
        compression={"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "": CompressionType.NONE}[compression],
        use_chunking=chunked,
    )
    writer.start(profile="ros2", library="mcap-python test writer (rosbag2 layout)")
    channels = {}
    for seq, (topic, msg, stamp) in enumerate(records):
        if topic not in channels:
            type_name = (types or {}).get(topic) or message_type_name(msg)
            schema = writer.register_schema(type_name, "ros2msg", _definition(type_name))
            channels[topic] = writer.register_channel(
                topic, "cdr", schema, metadata={"offered_qos_profiles": QOS_YAML, "topic_type_hash": ""}
            )
        data = msg if isinstance(msg, bytes) else serialize_cdr(msg)
        writer.add_message(channels[topic], log_time=stamp, data=data, publish_time=stamp, sequence=seq)
    if finish:
        writer.finish()
    fh.close()


def write_metadata(folder: Path, files, version=9, qos_as_list=True, records=()):
    """``metadata.yaml`` with rosbag2's keys of ``version`` (5: Humble-era qos string ... 9: Jazzy list)."""
    topics = {}
    for topic, msg, _ in records:
        entry = topics.setdefault(topic, {"type": type(msg).__name__, "count": 0})
        entry["count"] += 1
    qos = yaml.safe_load(QOS_YAML) if qos_as_list else QOS_YAML
    info = {
        "version": version,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": 1},
        "starting_time": {"nanoseconds_since_epoch": 1},
        "message_count": sum(e["count"] for e in topics.values()),
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t,
                    "type": TYPES.get(t, ""),
                    "serialization_format": "cdr",
                    "offered_qos_profiles": qos,
                    **({"type_description_hash": ""} if version >= 8 else {}),
                },
                "message_count": e["count"],
            }
            for t, e in topics.items()
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": list(files),
    }
    if version >= 6:
        info["files"] = [{"path": f, "message_count": 0} for f in files]
    if version >= 7:
        info["custom_data"] = {}
    if version >= 8:
        info["ros_distro"] = "jazzy"
    (folder / "metadata.yaml").write_text(yaml.safe_dump({"rosbag2_bagfile_information": info}))


def ros2_bag(folder: Path, records, version=9, **kw) -> Path:
    folder.mkdir()
    write_mcap(folder / f"{folder.name}_0.mcap", records, **kw)
    write_metadata(folder, [f"{folder.name}_0.mcap"], version=version, qos_as_list=version >= 9, records=records)
    return folder


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    bag = ros2_bag(tmp_path_factory.mktemp("ref") / "plain", _inputs())
    report = replay_bag(str(bag))
    assert report.compared >= 3 and report.ok, report.format()
    return report


def assert_same_plans(report, reference):
    assert [e.status for e in report.episodes] == [e.status for e in reference.episodes], report.format()
    assert [e.goal for e in report.episodes] == [e.goal for e in reference.episodes]
    assert report.compared == reference.compared and report.ok, report.format()
    assert max(e.max_joint_deviation for e in report.episodes if e.compared) < 1e-6


def test_reference_matches_the_node_log(reference):
    """The inputs alone (no settings/diagnostics) plan what the node sent."""
    assert reference.settings_source == "defaults"
    assert max(e.max_joint_deviation for e in reference.episodes if e.compared) < 1e-6


# ---------------------------------------------------------------------- storage layouts
@pytest.mark.parametrize(
    "kw",
    [
        {"compression": "zstd"},
        {"compression": "lz4"},
        {"compression": ""},
        {"compression": "zstd", "chunk_size": 2048},  # many small chunks
        {"chunked": False},
        {"chunked": False, "finish": False},  # unchunked, writer killed: no summary, every message present
    ],
    ids=["zstd", "lz4", "uncompressed", "small_chunks", "unchunked", "unchunked_no_summary"],
)
def test_ros2_bag_record_layouts(tmp_path, inputs, reference, kw):
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", inputs, **kw))), reference)


@pytest.mark.parametrize("version", [5, 6, 7, 8, 9])
def test_metadata_versions(tmp_path, inputs, reference, version):
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", inputs, version=version))), reference)


def test_single_mcap_file_path(tmp_path, inputs, reference):
    bag = ros2_bag(tmp_path / "bag", inputs)
    assert_same_plans(replay_bag(str(bag / "bag_0.mcap")), reference)


def test_chunked_bag_of_a_killed_recorder_replays_what_was_written(tmp_path, inputs, reference, caplog):
    bag = tmp_path / "crashed"
    bag.mkdir()  # no metadata.yaml (rosbag2 writes it at the end), no summary, the open chunk lost
    write_mcap(bag / "crashed_0.mcap", inputs, chunk_size=16384, finish=False)
    with open(bag / "crashed_0.mcap", "r+b") as fh:  # killed while writing a chunk: a torn tail
        fh.truncate(fh.seek(0, 2) - 10_000)
    assert len(list(read_bag(bag))) < len(inputs)  # the open chunk is lost
    goals_kept = sum(1 for topic, _, _ in read_bag(bag) if topic == "/goal_point")
    assert goals_kept >= 1
    report = replay_bag(str(bag))
    n = len(report.episodes)
    assert n == goals_kept and report.compared >= 1  # one episode per goal that survived
    assert [e.status for e in report.episodes] == [e.status for e in reference.episodes[:n]]
    assert all(e.max_joint_deviation < 1e-6 for e in report.episodes if e.compared)


@pytest.mark.parametrize("with_metadata", [True, False])
def test_split_bag(tmp_path, inputs, reference, with_metadata):
    bag = tmp_path / "split"
    bag.mkdir()
    parts = [
        inputs[: len(inputs) // 3],
        inputs[len(inputs) // 3 : 2 * len(inputs) // 3],
        inputs[2 * len(inputs) // 3 :],
    ]
    names = [f"split_{i}.mcap" for i in range(len(parts))]
    for name, part in zip(names, parts):
        write_mcap(bag / name, part)
    if with_metadata:
        write_metadata(bag, names, records=inputs)
    assert_same_plans(replay_bag(str(bag)), reference)


def test_messages_out_of_log_time_order_in_the_file(tmp_path, inputs, reference):
    shuffled = list(inputs)
    random.Random(3).shuffle(shuffled)
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", shuffled))), reference)
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag2", shuffled, chunked=False, finish=False))), reference)


def test_rosbags_writer_mcap_and_sqlite3(tmp_path, inputs, reference):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from manip_planner.ros.bag.cdr import serialize_cdr

    store = get_typestore(Stores.ROS2_JAZZY)
    for plugin, version in (
        (StoragePlugin.MCAP, 9),
        (StoragePlugin.MCAP, 8),
        (StoragePlugin.SQLITE3, 8),
        (StoragePlugin.SQLITE3, 9),
    ):
        bag = tmp_path / f"{plugin.name}_{version}"
        with Writer(bag, version=version, storage_plugin=plugin) as writer:
            conns = {t: writer.add_connection(t, ty, typestore=store) for t, ty in TYPES.items()}
            for topic, msg, stamp in inputs:
                writer.write(conns[topic], stamp, serialize_cdr(msg))
        assert_same_plans(replay_bag(str(bag)), reference)
        if plugin is StoragePlugin.SQLITE3:
            db3 = next(bag.glob("*.db3"))
            assert_same_plans(replay_bag(str(db3)), reference)


def test_sqlite3_without_rosbags_exits_2_with_the_conversion_command(tmp_path, inputs, monkeypatch, capsys):
    import builtins

    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    bag = tmp_path / "db3"
    with Writer(bag, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        writer.add_connection("/goal_point", "geometry_msgs/msg/PointStamped", typestore=store)
    real_import = builtins.__import__

    def no_rosbags(name, *args, **kwargs):
        if name.startswith("rosbags"):
            raise ImportError(name)
        return real_import(name, *args, **kwargs)

    monkeypatch.setattr(builtins, "__import__", no_rosbags)
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "unsupported_storage" in err and "rosbags-convert" in err and "Traceback" not in err


def test_file_compressed_bag_exits_2_naming_the_decompression(tmp_path, inputs, capsys):
    bag = ros2_bag(tmp_path / "bag", inputs)
    mcap = bag / "bag_0.mcap"
    mcap.rename(bag / "bag_0.mcap.zstd")  # contents need not be zstd for the check
    meta = yaml.safe_load((bag / "metadata.yaml").read_text())
    meta["rosbag2_bagfile_information"].update(
        compression_format="zstd", compression_mode="FILE", relative_file_paths=["bag_0.mcap.zstd"]
    )
    (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "compressed" in err and "zstd -d" in err


# ---------------------------------------------------------------------- contents
def test_unrelated_topics_and_unknown_types_are_skipped(tmp_path, inputs, reference):
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
    from geometry_msgs.msg import TransformStamped
    from sensor_msgs.msg import Image

    extra = []
    t0 = inputs[0][2]
    for k in range(40):
        stamp = t0 + k * 50_000_000
        extra.append(("/tf", _tf_bytes(TransformStamped(child_frame_id="tool0")), stamp))
        diag = DiagnosticArray(
            status=[DiagnosticStatus(name="motor", message="ok", values=[KeyValue(key="temp", value="not json {")])]
        )
        extra.append(("/diagnostics", diag, stamp + 1))
        extra.append(("/vendor/status", b"\x00\x01\x00\x00\x05\x00\x00\x00", stamp + 2))
    image = Image(height=480, width=640, encoding="rgb8", step=1920, data=bytes(480 * 1920))
    extra += [("/camera/image_raw", image, t0 + k * 100_000_000) for k in range(10)]
    records = sorted(inputs + extra, key=lambda r: r[2])
    types = {"/vendor/status": "vendor_msgs/msg/Status", "/tf": "tf2_msgs/msg/TFMessage"}
    bag = ros2_bag(tmp_path / "bag", records, types=types)
    assert_same_plans(replay_bag(str(bag)), reference)


def _tf_bytes(transform) -> bytes:
    """CDR of a tf2_msgs/TFMessage with one transform (tf2_msgs may not be installed: a type unknown here)."""
    from rclpy.serialization import serialize_message

    one = serialize_message(transform)  # header + fields of TransformStamped, after the 4-byte encapsulation
    return one[:4] + (1).to_bytes(4, "little") + one[4:]


def test_joint_states_in_another_order_with_extra_joints(tmp_path, inputs, reference):
    from sensor_msgs.msg import JointState

    def reorder(topic, msg):
        if topic != "/joint_states":
            return msg
        order = list(reversed(range(len(msg.name))))
        vel = list(msg.velocity) or [0.0] * len(msg.name)
        return JointState(
            header=msg.header,
            name=["gripper_finger_joint"] + [msg.name[i] for i in order],
            position=[0.04] + [msg.position[i] for i in order],
            velocity=[0.0] + [vel[i] for i in order],
            effort=[],
        )

    records = [(t, reorder(t, m), s) for t, m, s in inputs]
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", records))), reference)


def test_zero_header_stamps(tmp_path, inputs, reference):
    from builtin_interfaces.msg import Time

    records = []
    for topic, msg, stamp in inputs:
        msg.header.stamp = Time()
        records.append((topic, msg, stamp))
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", records))), reference)


def test_missing_arm_joint_rejects_each_goal_and_exits_3(tmp_path, inputs, capsys):
    from sensor_msgs.msg import JointState

    records = []
    for topic, msg, stamp in inputs:
        if topic == "/joint_states":
            msg = JointState(header=msg.header, name=list(msg.name[:-1]), position=list(msg.position[:-1]))
        if topic != COMMAND:
            records.append((topic, msg, stamp))
    assert replay_main([str(ros2_bag(tmp_path / "bag", records))]) == 3
    out = capsys.readouterr().out
    assert out.count("rejected: missing_joints") == 4, out


# ---------------------------------------------------------------------- other topic names
def _renamed(inputs, names):
    return [(names.get(t, t), m, s) for t, m, s in inputs]


def test_remap_option_and_ros_args_remap(tmp_path, inputs, reference):
    names = {"/joint_states": "/robot/joint_states", "/goal_point": "/ui/target", COMMAND: "/arm/command"}
    bag = str(ros2_bag(tmp_path / "bag", _renamed(inputs, names)))
    assert_same_plans(replay_bag(bag, remap={v: k for k, v in names.items()}), reference)
    argv = [bag, "--json", str(tmp_path / "a.json")]
    for old, new in names.items():
        argv += ["--remap", f"{new}:={old}"]
    assert replay_main(argv) == 0
    # the node's remaps (node topic:=actual topic), relative or absolute, also node-qualified
    rules = ["joint_states:=/robot/joint_states", "planner_node:goal_point:=/ui/target", f"{COMMAND}:=/arm/command"]
    assert replay_main([bag, "--ros-args"] + [a for r in rules for a in ("-r", r)]) == 0


def test_remap_errors_exit_2(tmp_path, inputs, capsys):
    bag = str(ros2_bag(tmp_path / "bag", inputs))
    assert replay_main([bag, "--remap", "no_separator"]) == 2
    assert "--remap" in capsys.readouterr().err
    assert replay_main([bag, "--remap", "/joint_states:=/goal_point"]) == 2  # two bag topics onto one
    assert "both onto '/goal_point'" in capsys.readouterr().err
    assert replay_main([bag, "--remap", "/robot/joint_states:=/joint_states"]) == 2  # not in the bag
    assert "'/robot/joint_states'] that the bag does not hold" in capsys.readouterr().err


def test_pose_stamped_goals(tmp_path, inputs, reference):
    from geometry_msgs.msg import Pose, PoseStamped

    def as_pose(topic, msg):
        if topic != "/goal_point":
            return topic, msg
        pose = Pose()
        pose.position.x, pose.position.y, pose.position.z = msg.point.x, msg.point.y, msg.point.z
        return "/goal_pose", PoseStamped(header=msg.header, pose=pose)

    records = [(*as_pose(t, m), s) for t, m, s in inputs]
    config = tmp_path / "position_only.yaml"
    config.write_text("planner_node:\n  ros__parameters:\n    goal_pose_orientation: false\n")
    bag = ros2_bag(tmp_path / "bag", records)
    assert_same_plans(replay_bag(str(bag), config=str(config)), reference)
    moved = ros2_bag(
        tmp_path / "custom", [(("/my/pose_goal" if t == "/goal_pose" else t), m, s) for t, m, s in records]
    )
    assert_same_plans(replay_bag(str(moved), config=str(config), remap={"/my/pose_goal": "/goal_pose"}), reference)
    assert replay_main([str(moved), "--config", str(config), "--goal-pose-topic", "/my/pose_goal"]) == 0


def test_no_goal_topic_names_the_goal_topics_found(tmp_path, inputs, capsys):
    bag = ros2_bag(tmp_path / "bag", _renamed(inputs, {"/goal_point": "/clicked_point"}))
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "/clicked_point" in err and "--remap" in err and "Traceback" not in err


# ---------------------------------------------------------------------- other MCAP writers' choices
def _plain_mcap(path: Path, records, type_name=lambda t: t, **writer_options):
    """An MCAP written with ``mcap``'s writer options (what other tools leave out), empty schema data."""
    from mcap.writer import Writer

    from manip_planner.ros.bag.cdr import serialize_cdr
    from manip_planner.ros.bag.schema import message_type_name

    with open(path, "wb") as fh:
        writer = Writer(fh, **writer_options)
        writer.start(profile="ros2", library="other writer")
        channels = {}
        for seq, (topic, msg, stamp) in enumerate(records):
            if topic not in channels:
                schema = writer.register_schema(type_name(message_type_name(msg)), "ros2msg", b"")
                channels[topic] = writer.register_channel(topic, "cdr", schema, {})
            writer.add_message(channels[topic], log_time=stamp, data=serialize_cdr(msg), publish_time=0, sequence=seq)
        writer.finish()
    return path


@pytest.mark.parametrize(
    "options",
    [
        {"use_statistics": False},
        {"index_types": 0},  # no message indexes
        {"use_summary_offsets": False},
        {"repeat_channels": False, "repeat_schemas": False},  # chunk indexes naming channels the summary lacks
        {"use_statistics": False, "index_types": 0, "use_summary_offsets": False, "repeat_channels": False},
    ],
    ids=["no_statistics", "no_message_index", "no_summary_offsets", "no_repeated_channels", "minimal_summary"],
)
def test_summaries_without_parts(tmp_path, inputs, reference, options):
    from mcap.writer import IndexType

    if "index_types" in options:
        options = {**options, "index_types": IndexType.NONE}
    assert_same_plans(replay_bag(str(_plain_mcap(tmp_path / "bag.mcap", inputs, **options))), reference)


def test_ros1_style_type_names(tmp_path, inputs, reference):
    bag = _plain_mcap(tmp_path / "bag.mcap", inputs, type_name=lambda t: t.replace("/msg/", "/"))
    assert_same_plans(replay_bag(str(bag)), reference)


def test_a_corrupt_chunk_exits_2_instead_of_replaying_garbage(tmp_path, inputs, capsys):
    bag = ros2_bag(tmp_path / "bag", inputs, compression="", chunk_size=16384)
    mcap = bag / "bag_0.mcap"
    data = bytearray(mcap.read_bytes())
    data[len(data) // 2] ^= 0xFF  # inside a trajectory message: still parses, the CRC tells
    mcap.write_bytes(bytes(data))
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "[bag_unreadable]" in err and "crc validation failed" in err


def test_empty_bags_exit_2(tmp_path, inputs, capsys):
    assert replay_main([str(ros2_bag(tmp_path / "empty", []))]) == 2
    assert "no goal topic '/goal_point'" in capsys.readouterr().err
    only_state = [r for r in inputs if r[0] == "/joint_states"][:1]
    bag = tmp_path / "goal_channel_only.mcap"
    from mcap.writer import Writer

    from manip_planner.ros.bag.cdr import serialize_cdr

    with open(bag, "wb") as fh:
        writer = Writer(fh)
        writer.start(profile="ros2", library="other writer")
        writer.register_channel("/goal_point", "cdr", writer.register_schema(TYPES["/goal_point"], "ros2msg", b""))
        js = writer.register_channel("/joint_states", "cdr", writer.register_schema(TYPES["/joint_states"], "", b""))
        writer.add_message(js, log_time=1, data=serialize_cdr(only_state[0][1]), publish_time=1)
        writer.finish()
    assert replay_main([str(bag)]) == 2
    assert "no messages on the goal topics ['/goal_point']" in capsys.readouterr().err
    (tmp_path / "zero.mcap").write_bytes(b"")
    assert replay_main([str(tmp_path / "zero.mcap")]) == 2
    assert "not an MCAP file" in capsys.readouterr().err


def test_goals_in_a_urdf_frame_are_placed_as_the_node_places_them(tmp_path, inputs, reference):
    """UR's ``base`` frame is ``base_link`` turned by pi about z: the same goals, given there."""
    from geometry_msgs.msg import PointStamped

    def in_base(topic, msg):
        if topic != "/goal_point":
            return msg
        out = PointStamped(header=msg.header)
        out.header.frame_id = "base"
        out.point.x, out.point.y, out.point.z = -msg.point.x, -msg.point.y, msg.point.z
        return out

    report = replay_bag(str(ros2_bag(tmp_path / "bag", [(t, in_base(t, m), s) for t, m, s in inputs])))
    assert [e.status for e in report.episodes] == [e.status for e in reference.episodes], report.format()
    assert report.compared == reference.compared and report.ok
    assert max(e.max_joint_deviation for e in report.episodes if e.compared) < 1e-6


def test_split_files_listed_out_of_order_are_merged_by_log_time(tmp_path, inputs, reference):
    bag = tmp_path / "split"
    bag.mkdir()
    half = len(inputs) // 2
    write_mcap(bag / "split_0.mcap", inputs[:half])
    write_mcap(bag / "split_1.mcap", inputs[half:])
    write_metadata(bag, ["split_1.mcap", "split_0.mcap"], records=inputs)
    assert_same_plans(replay_bag(str(bag)), reference)


def test_a_message_of_another_layout_exits_2_naming_topic_and_type(tmp_path, inputs, capsys):
    records = [(t, b"\x00\x01\x00\x00\x05" if t == "/goal_point" else m, s) for t, m, s in inputs]
    bag = ros2_bag(tmp_path / "bag", records, types=TYPES)
    assert replay_main([str(bag)]) == 2
    err = capsys.readouterr().err
    assert "'/goal_point'" in err and "cannot be read as geometry_msgs/msg/PointStamped" in err
    assert "Traceback" not in err


def test_log_times_all_zero_replay_in_file_order(tmp_path, inputs, reference):
    assert_same_plans(replay_bag(str(ros2_bag(tmp_path / "bag", [(t, m, 0) for t, m, _ in inputs]))), reference)


def test_a_namespaced_node_with_its_ros_args(tmp_path, inputs, reference):
    """``--ros-args -r __ns:=/arm`` (as the node was started) moves the default topics under /arm."""
    bag = ros2_bag(tmp_path / "bag", [("/arm" + t, m, s) for t, m, s in inputs])
    assert replay_main([str(bag), "--ros-args", "-r", "__ns:=/arm"]) == 0
    assert replay_main([str(bag)]) == 2
    moved = [(("/arm/clicked" if t == "/goal_point" else "/arm" + t), m, s) for t, m, s in inputs]
    bag = ros2_bag(tmp_path / "moved", moved)
    assert replay_main([str(bag), "--ros-args", "-r", "__ns:=/arm", "-r", "goal_point:=clicked"]) == 0


def test_cli_paths(tmp_path, inputs, reference, capsys):
    bag = ros2_bag(tmp_path / "bag", inputs)
    report = tmp_path / "report.json"
    assert replay_main([str(bag / "metadata.yaml"), "--json", str(report)]) == 0
    assert json.loads(report.read_text())["compared"] == reference.compared
    assert replay_main([str(bag), "--json", str(tmp_path / "no_dir" / "r.json")]) == 2
    assert "--json" in capsys.readouterr().err


@pytest.mark.parametrize("compression", ["zstd", "lz4"])
def test_reindex_repairs_another_recorders_crashed_bag(tmp_path, inputs, compression, capsys):
    from manip_planner.ros.bag.reader import _usable_summary
    from manip_planner.ros.reindex import main as reindex_main

    bag = tmp_path / "crashed"
    bag.mkdir()
    write_mcap(bag / "crashed_0.mcap", inputs, compression=compression, chunk_size=16384, finish=False)
    with open(bag / "crashed_0.mcap", "r+b") as fh:
        fh.truncate(fh.seek(0, 2) - 10_000)
    kept = len(list(read_bag(bag)))
    assert 0 < kept < len(inputs)
    assert reindex_main([str(bag)]) == 0
    from mcap.reader import SeekingReader

    with open(bag / "crashed_0.mcap", "rb") as fh:
        assert _usable_summary(SeekingReader(fh)) is not None  # indexed now
    assert len(list(read_bag(bag))) == kept and (bag / "metadata.yaml").is_file()
    assert replay_main([str(bag)]) == 0
