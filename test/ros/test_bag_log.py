"""MCAP run logs: rosbag2 layout checked with independent readers (rosbags, mcap), crash recovery."""

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from builtin_interfaces.msg import Duration
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import PointStamped
from mcap.reader import make_reader
from mcap.records import Message
from mcap.stream_reader import StreamReader
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory, JointTrajectoryPoint

from manip_planner.exceptions import InvalidInputError, ManipPlannerError
from manip_planner.ros.bag import (
    BagLogError,
    BagLogger,
    bag_topics,
    check_storage,
    message_definition,
    qos_profiles_yaml,
    read_bag,
    serialize_cdr,
    type_description_hash,
)

ROOT = Path(__file__).resolve().parents[2]
T0 = 1_700_000_000_000_000_000


def _joint_state(i):
    msg = JointState()
    msg.header.stamp.sec = 100 + i
    msg.name = ["shoulder_pan_joint", "elbow_joint"]
    msg.position = [0.1 * i, -0.2 * i]
    msg.velocity = [0.0, 0.5]
    return msg


def _trajectory():
    msg = JointTrajectory()
    msg.joint_names = ["a", "b"]
    for k in range(4):
        point = JointTrajectoryPoint()
        point.positions = [0.1 * k, 0.2 * k]
        point.velocities = [0.0, 0.0] if k == 3 else [0.3, 0.6]
        sec, nanosec = divmod(250_000_000 * (k + 1), 1_000_000_000)
        point.time_from_start = Duration(sec=sec, nanosec=nanosec)
        msg.points.append(point)
    return msg


def _diagnostics():
    msg = DiagnosticArray()
    msg.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.WARN,
            name="planner",
            message="slow",
            values=[KeyValue(key="planning_time", value="0.8")],
        )
    ]
    return msg


def _goal():
    msg = PointStamped()
    msg.header.frame_id = "base_link"
    msg.point.x, msg.point.y, msg.point.z = 0.6, -0.1, 0.4
    return msg


LATCHED = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL, reliability=ReliabilityPolicy.RELIABLE)


@pytest.fixture
def bag(tmp_path):
    """A closed bag with four topics; returns (bag folder, the written (topic, msg, stamp) list)."""
    written = []
    with BagLogger(tmp_path, name_prefix="test") as log:
        for i in range(3):
            written.append(("/joint_states", _joint_state(i), T0 + i * 10_000_000))
        written.append(("/goal", _goal(), T0 + 5_000_000))
        written.append(("/joint_trajectory_controller/joint_trajectory", _trajectory(), T0 + 25_000_000))
        written.append(("/diagnostics", _diagnostics(), T0 + 30_000_000))
        for topic, msg, stamp in written:
            log.write(topic, msg, stamp_ns=stamp, qos=LATCHED if topic == "/diagnostics" else None)
    return log, written


def test_folder_layout(bag):
    log, _ = bag
    assert log.path.name.startswith("test_")
    assert log.file_path == log.path / f"{log.path.name}_0.mcap"
    assert sorted(p.name for p in log.path.iterdir()) == sorted([log.file_path.name, "metadata.yaml"])
    info = yaml.safe_load((log.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap"
    assert info["message_count"] == 6
    assert info["relative_file_paths"] == [log.file_path.name]
    assert info["starting_time"]["nanoseconds_since_epoch"] == T0
    assert info["duration"]["nanoseconds"] == 30_000_000
    assert info["files"][0]["message_count"] == 6
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts["/joint_states"] == 3 and counts["/diagnostics"] == 1


def test_rosbags_reads_contents_types_and_qos(bag):
    from rosbags.highlevel import AnyReader

    log, written = bag
    with AnyReader([log.path]) as reader:
        conns = {c.topic: c for c in reader.connections}
        assert {t: c.msgtype for t, c in conns.items()} == {
            "/joint_states": "sensor_msgs/msg/JointState",
            "/goal": "geometry_msgs/msg/PointStamped",
            "/joint_trajectory_controller/joint_trajectory": "trajectory_msgs/msg/JointTrajectory",
            "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray",
        }
        assert conns["/joint_states"].msgcount == 3
        assert conns["/joint_states"].digest == type_description_hash("sensor_msgs/msg/JointState")
        assert conns["/joint_states"].digest.startswith("RIHS01_")
        qos = conns["/joint_states"].ext.offered_qos_profiles[0]
        assert (qos.history.name, qos.depth, qos.reliability.name, qos.durability.name) == (
            "KEEP_LAST",
            10,
            "RELIABLE",
            "VOLATILE",
        )
        assert conns["/diagnostics"].ext.offered_qos_profiles[0].durability.name == "TRANSIENT_LOCAL"
        assert conns["/diagnostics"].ext.offered_qos_profiles[0].depth == 1
        got = [(c.topic, ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages()]
    assert [(t, s) for t, s, _ in got] == sorted([(t, s) for t, _, s in written], key=lambda x: x[1])
    by_topic = {}
    for topic, _, msg in got:
        by_topic.setdefault(topic, []).append(msg)
    np.testing.assert_allclose(by_topic["/joint_states"][2].position, [0.2, -0.4])
    assert list(by_topic["/joint_states"][2].name) == ["shoulder_pan_joint", "elbow_joint"]
    assert by_topic["/goal"][0].header.frame_id == "base_link"
    assert by_topic["/goal"][0].point.x == 0.6
    traj = by_topic["/joint_trajectory_controller/joint_trajectory"][0]
    assert len(traj.points) == 4 and traj.points[3].time_from_start.nanosec == 0
    assert traj.points[3].time_from_start.sec == 1
    diag = by_topic["/diagnostics"][0]
    assert diag.status[0].name == "planner" and diag.status[0].values[0].value == "0.8"


def test_mcap_records_follow_rosbag2(bag):
    log, _ = bag
    with open(log.file_path, "rb") as fh:
        reader = make_reader(fh)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
        assert summary.statistics.message_count == 6
        assert summary.statistics.chunk_count >= 1 and summary.chunk_indexes
        schemas = {s.name: s for s in summary.schemas.values()}
        assert all(s.encoding == "ros2msg" for s in schemas.values())
        assert (
            schemas["sensor_msgs/msg/JointState"].data.decode() == message_definition("sensor_msgs/msg/JointState")[1]
        )
        for channel in summary.channels.values():
            assert channel.message_encoding == "cdr"
            assert set(channel.metadata) == {"offered_qos_profiles", "topic_type_hash"}
            parsed = yaml.safe_load(channel.metadata["offered_qos_profiles"])
            assert parsed[0]["reliability"] == "reliable"
            assert parsed[0]["deadline"] == {"sec": 9223372036, "nsec": 854775807}
        metadata = list(reader.iter_metadata())
        assert [m.name for m in metadata] == ["rosbag2"]
        serialized = yaml.safe_load(metadata[0].metadata["serialized_metadata"])
        assert serialized["version"] == 9 and serialized["message_count"] == 6


def test_message_definition_text():
    encoding, text = message_definition("sensor_msgs/msg/JointState")
    assert encoding == "ros2msg"
    share = Path(sys.prefix) / "share"
    assert text.startswith((share / "sensor_msgs" / "msg" / "JointState.msg").read_text())
    sep = "=" * 80 + "\n"
    assert text.count(sep + "MSG: std_msgs/Header\n") == 1
    assert text.count(sep + "MSG: builtin_interfaces/Time\n") == 1
    assert text.index("MSG: std_msgs/Header") < text.index("MSG: builtin_interfaces/Time")
    _, diag = message_definition("diagnostic_msgs/msg/DiagnosticArray")
    # an unqualified field type resolves in its own package; dependencies sorted by name
    names = [line[5:] for line in diag.splitlines() if line.startswith("MSG: ")]
    assert names == [
        "diagnostic_msgs/DiagnosticStatus",
        "diagnostic_msgs/KeyValue",
        "std_msgs/Header",
        "builtin_interfaces/Time",
    ]
    with pytest.raises(BagLogError) as err:
        message_definition("no_such_pkg/msg/Nothing")
    assert err.value.code == "unknown_message_type"


def test_qos_yaml():
    text = qos_profiles_yaml(
        [QoSProfile(depth=5, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.BEST_EFFORT)]
    )
    assert not text.endswith("\n")
    (profile,) = yaml.safe_load(text)
    assert profile["history"] == "keep_last" and profile["depth"] == 5
    assert profile["reliability"] == "best_effort" and profile["durability"] == "volatile"
    assert profile["liveliness"] == "automatic"
    assert profile["avoid_ros_namespace_conventions"] is False


def test_read_bag_round_trip(bag):
    log, written = bag
    got = list(read_bag(log.path))
    expected = sorted(written, key=lambda w: w[2])
    assert [(t, s) for t, _, s in got] == [(t, s) for t, _, s in expected]
    for (_, msg, _), (_, ref, _) in zip(got, expected):
        assert type(msg) is type(ref) and msg == ref
    only = list(read_bag(log.file_path, topics=["/goal"]))
    assert len(only) == 1 and only[0][1] == _goal()
    topics = bag_topics(log.path)
    assert topics["/joint_states"] == ("sensor_msgs/msg/JointState", 3)


def test_read_bag_of_an_independent_rosbag2_writer(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    Point = store.types["geometry_msgs/msg/Point"]
    path = tmp_path / "other"
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conn = writer.add_connection("/point", "geometry_msgs/msg/Point", typestore=store)
        for i in range(3):
            writer.write(conn, T0 + i, store.serialize_cdr(Point(x=float(i), y=2.0, z=3.0), conn.msgtype))
    got = list(read_bag(path))
    assert [m.x for _, m, _ in got] == [0.0, 1.0, 2.0]
    assert [s for _, _, s in got] == [T0, T0 + 1, T0 + 2]


def test_serialized_bytes_are_exact_cdr():
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for msg, name in [
        (_joint_state(2), "sensor_msgs/msg/JointState"),
        (_trajectory(), "trajectory_msgs/msg/JointTrajectory"),
        (_diagnostics(), "diagnostic_msgs/msg/DiagnosticArray"),
    ]:
        data = serialize_cdr(msg)
        assert bytes(store.serialize_cdr(store.deserialize_cdr(data, name), name)) == data
        assert serialize_cdr(msg) == data  # padding zeroed: deterministic


def test_unwritable_directory(tmp_path):
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    with pytest.raises(BagLogError) as err:
        BagLogger(blocker / "logs")
    assert err.value.code == "log_unwritable"
    assert isinstance(err.value, ManipPlannerError)
    assert str(blocker) in str(err.value)


def test_misuse(tmp_path):
    log = BagLogger(tmp_path)
    with pytest.raises(InvalidInputError):
        log.write("/x", "not a message")
    with pytest.raises(InvalidInputError):
        log.write("/x", JointState(), stamp_ns=-5)
    log.close()
    log.close()  # idempotent
    with pytest.raises(BagLogError) as err:
        log.write("/joint_states", JointState())
    assert err.value.code == "log_closed"
    with pytest.raises(InvalidInputError):
        BagLogger(tmp_path, name_prefix="a/b")
    second = BagLogger(tmp_path)
    third = BagLogger(tmp_path)
    assert second.path != third.path  # same second: a suffix keeps folders apart
    second.close()
    third.close()


def test_read_errors(tmp_path):
    with pytest.raises(BagLogError) as err:
        list(read_bag(tmp_path / "missing"))
    assert err.value.code == "bag_unreadable"
    junk = tmp_path / "junk.mcap"
    junk.write_bytes(b"this is not mcap")
    with pytest.raises(BagLogError) as err:
        list(read_bag(junk, recover=False))
    assert err.value.code == "bag_unreadable"


def test_flush_interval_closes_chunks(tmp_path):
    log = BagLogger(tmp_path, flush_interval=0.05)
    log.write("/joint_states", _joint_state(0))
    size = os.path.getsize(log.file_path)
    time.sleep(0.1)
    log.write("/joint_states", _joint_state(1))
    assert os.path.getsize(log.file_path) > size  # the chunk went to disk without flush()
    log.close()


CRASHING_WRITER = textwrap.dedent("""
    import os, sys, time
    from manip_planner.ros.bag import BagLogger
    from sensor_msgs.msg import JointState

    log = BagLogger(sys.argv[1], chunk_size=2048, flush_interval=None)
    size, complete = os.path.getsize(log.file_path), 0
    for i in range(150):
        msg = JointState()
        msg.name = ["a"]
        msg.position = [float(i)]
        log.write("/joint_states", msg, stamp_ns=1000 + i)
        if os.path.getsize(log.file_path) != size:  # a chunk holding messages 0..i went to disk
            size, complete = os.path.getsize(log.file_path), i + 1
    print("SIZE_COMPLETE", complete, flush=True)
    log.flush()
    for i in range(150, 155):  # these stay in the open chunk and are lost
        msg = JointState()
        msg.name = ["a"]
        msg.position = [float(i)]
        log.write("/joint_states", msg, stamp_ns=1000 + i)
    print("READY", log.file_path, flush=True)
    time.sleep(60)
""")


def test_kill_9_keeps_completed_chunks(tmp_path):
    env = dict(os.environ, PYTHONPATH=str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    proc = subprocess.Popen(
        [sys.executable, "-c", CRASHING_WRITER, str(tmp_path)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        size_complete = None
        file_path = None
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline:
            line = proc.stdout.readline()
            if not line:
                break
            if line.startswith("SIZE_COMPLETE"):
                size_complete = int(line.split()[1])
            if line.startswith("READY"):
                file_path = Path(line.split(maxsplit=1)[1].strip())
                break
        assert file_path is not None, proc.stderr.read() if proc.poll() is not None else "writer timed out"
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == -signal.SIGKILL
    assert 0 < size_complete < 150  # chunks completed by size alone before the explicit flush

    # the folder is a complete bag as it is: metadata.yaml and the MCAP summary are current
    from rosbags.highlevel import AnyReader

    with AnyReader([file_path.parent]) as reader:
        got = [reader.deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages()]
    assert got == [float(i) for i in range(150)]  # the open chunk (150..154) is lost
    with open(file_path, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary.statistics.message_count == 150

    # independent check with mcap's own sequential reader
    positions = []
    with open(file_path, "rb") as fh:
        for record in StreamReader(fh, validate_crcs=True).records:
            if isinstance(record, Message):
                positions.append(record.log_time - 1000)
    assert positions == list(range(150))

    recovered = list(read_bag(file_path.parent, recover=False))
    assert [m.position[0] for _, m, _ in recovered] == [float(i) for i in range(150)]
    assert all(t == "/joint_states" and isinstance(m, JointState) for t, m, _ in recovered)


# ---------------------------------------------------------------------- complete after every chunk
def _rosbags_positions(folder):
    from rosbags.highlevel import AnyReader

    with AnyReader([Path(folder)]) as reader:
        conns = [c for c in reader.connections if c.topic == "/joint_states"]
        return [reader.deserialize(raw, c.msgtype).position[0] for c, _, raw in reader.messages(connections=conns)]


def _snapshot(bag_dir: Path, dest: Path) -> Path:
    """A byte copy of the bag folder as it is now (what a kill -9 at this moment leaves)."""
    import shutil

    shutil.copytree(bag_dir, dest)
    return dest


def test_the_folder_is_a_complete_bag_after_every_flush(tmp_path):
    log = BagLogger(tmp_path / "logs", chunk_size=1 << 20, flush_interval=None)
    for group in range(4):
        for i in range(5):
            log.write("/joint_states", _joint_state(5 * group + i), stamp_ns=T0 + 5 * group + i)
        if group == 2:  # a new topic appears in a later chunk
            log.write("/goal", _goal(), stamp_ns=T0 + 100)
        log.flush()
        snap = _snapshot(log.path, tmp_path / f"snap{group}")
        expected = [0.1 * k for k in range(5 * (group + 1))]
        np.testing.assert_allclose(_rosbags_positions(snap), expected)  # rosbags: metadata.yaml + MCAP
        with open(next(snap.glob("*.mcap")), "rb") as fh:
            summary = make_reader(fh).get_summary()  # mcap's seeking reader: footer + summary
        assert summary.statistics.message_count == 5 * (group + 1) + (group >= 2)
        info = yaml.safe_load((snap / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
        assert info["message_count"] == 5 * (group + 1) + (group >= 2)
    # messages of the open chunk are not in the file yet
    log.write("/joint_states", _joint_state(99), stamp_ns=T0 + 1000)
    snap = _snapshot(log.path, tmp_path / "open")
    assert len(_rosbags_positions(snap)) == 20
    log.close()
    assert len(_rosbags_positions(log.path)) == 21


def test_reindex_repairs_a_file_cut_anywhere(tmp_path):
    from rosbags.highlevel import AnyReader, AnyReaderError

    from manip_planner.ros.bag import reindex_bag

    log = BagLogger(tmp_path / "logs", chunk_size=600, flush_interval=None)
    for i in range(40):
        log.write("/joint_states", _joint_state(i), stamp_ns=T0 + i)
    log.close()
    full = log.file_path.read_bytes()
    cuts = sorted({len(full) - 1, len(full) - 40, len(full) // 2, len(full) // 3 + 7, 200})
    for cut in cuts:
        bag = tmp_path / f"cut{cut}"
        bag.mkdir()
        (bag / log.file_path.name).write_bytes(full[:cut])  # a torn tail, no metadata.yaml
        with pytest.raises(AnyReaderError):  # the lone file: no footer, no summary
            with AnyReader([bag / log.file_path.name]) as reader:
                list(reader.messages())
        reports = reindex_bag(bag)
        assert len(reports) == 1 and reports[0].rewritten, cut
        positions = _rosbags_positions(bag)
        n = len(positions)
        np.testing.assert_allclose(positions, [0.1 * k for k in range(n)])  # a prefix, in order
        assert reports[0].messages == n
        if cut >= len(full) - 40:  # only the summary was cut: nothing lost
            assert n == 40
        with open(bag / log.file_path.name, "rb") as fh:
            assert make_reader(fh).get_summary().statistics.message_count == n
        again = reindex_bag(bag)  # idempotent: the repaired file is left as it is
        assert not again[0].rewritten and again[0].messages == n


def test_reindex_of_an_intact_bag_only_rewrites_metadata(tmp_path, bag):
    from manip_planner.ros.bag import reindex_bag

    log, _ = bag
    before = log.file_path.read_bytes()
    meta = yaml.safe_load((log.path / "metadata.yaml").read_text())
    (log.path / "metadata.yaml").unlink()
    reports = reindex_bag(log.path)
    assert not reports[0].rewritten and log.file_path.read_bytes() == before
    again = yaml.safe_load((log.path / "metadata.yaml").read_text())
    assert again == meta


def test_reindex_command_line(tmp_path, capsys):
    from manip_planner.ros.reindex import main

    log = BagLogger(tmp_path / "logs", chunk_size=300, flush_interval=None)
    for i in range(20):
        log.write("/joint_states", _joint_state(i), stamp_ns=T0 + i)
    log.flush()
    data = log.file_path.read_bytes()
    log.file_path.write_bytes(data[: len(data) - 10])  # the summary torn off
    (log.path / "metadata.yaml").unlink()
    assert main([str(log.path)]) == 0
    out = capsys.readouterr().out
    assert "rebuilt" in out and "metadata.yaml" in out
    assert len(_rosbags_positions(log.path)) == 20
    assert main([str(tmp_path / "missing")]) == 2
    assert "no such bag" in capsys.readouterr().err


def test_offered_qos_profiles_one_per_publisher(tmp_path):
    best_effort = QoSProfile(depth=5, reliability=ReliabilityPolicy.BEST_EFFORT)
    with BagLogger(tmp_path) as log:
        log.write("/joint_states", _joint_state(0), stamp_ns=T0, qos=[best_effort, LATCHED])
    from rosbags.highlevel import AnyReader

    with AnyReader([log.path]) as reader:
        profiles = reader.connections[0].ext.offered_qos_profiles
    assert [(p.reliability.name, p.durability.name, p.depth) for p in profiles] == [
        ("BEST_EFFORT", "VOLATILE", 5),
        ("RELIABLE", "TRANSIENT_LOCAL", 1),
    ]


def test_sqlite3_and_other_storages_get_a_clear_message(tmp_path):
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    path = tmp_path / "sqlite_bag"
    with Writer(path, version=9, storage_plugin=StoragePlugin.SQLITE3) as writer:
        conn = writer.add_connection("/point", "geometry_msgs/msg/Point", typestore=store)
        writer.write(conn, T0, store.serialize_cdr(store.types["geometry_msgs/msg/Point"](1.0, 2.0, 3.0), conn.msgtype))
    for target in (path, next(path.glob("*.db3"))):
        # read through rosbags (installed here); only MCAP can be reindexed
        [(topic, point, stamp)] = list(read_bag(target))
        assert topic == "/point" and (point.x, point.y, point.z) == (1.0, 2.0, 3.0) and stamp == T0
        with pytest.raises(BagLogError) as err:
            check_storage(target)
        assert err.value.code == "unsupported_storage"
        assert "sqlite3 storage is not supported; convert" in str(err.value)
        assert "--dst-storage mcap" in str(err.value)
    ros1 = tmp_path / "old.bag"
    ros1.write_bytes(b"#ROSBAG V2.0\n" + bytes(100))
    with pytest.raises(BagLogError) as err:
        list(read_bag(ros1))
    assert err.value.code == "unsupported_storage" and "ROS 1" in str(err.value)


def test_service_event_schema_as_rosbag2_writes_it():
    encoding, text = message_definition("manip_planner_msgs/srv/PlanTrajectory_Event")
    assert encoding == "ros2msg"
    lines = text.splitlines()
    assert lines[0] == "=" * 80 and lines[1] == "SRV: manip_planner_msgs/srv/PlanTrajectory"
    assert "---" in lines and "MSG: sensor_msgs/JointState" in lines
    assert sum(line == "MSG: std_msgs/Header" for line in lines) == 1  # each dependency once
    assert type_description_hash("manip_planner_msgs/srv/PlanTrajectory_Event").startswith("RIHS01_")


def test_the_bag_is_split_to_bound_the_rewritten_summary(tmp_path):
    from manip_planner.ros.bag import reindex_bag

    log = BagLogger(tmp_path / "logs", flush_interval=None, max_file_chunks=3)
    for i in range(10):
        log.write("/joint_states", _joint_state(i), stamp_ns=T0 + i)
        log.write("/goal", _goal(), stamp_ns=T0 + i)
        log.flush()  # one chunk per "plan"
        if i == 6:
            snap = _snapshot(log.path, tmp_path / "mid_run")
    log.close()
    names = [p.name for p in log.file_paths]
    assert names == [f"{log.path.name}_{k}.mcap" for k in range(4)]
    info = yaml.safe_load((log.path / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["relative_file_paths"] == names and info["message_count"] == 20
    assert [f["message_count"] for f in info["files"]] == [6, 6, 6, 2]
    counts = {t["topic_metadata"]["name"]: t["message_count"] for t in info["topics_with_message_count"]}
    assert counts == {"/joint_states": 10, "/goal": 10}
    np.testing.assert_allclose(_rosbags_positions(log.path), [0.1 * i for i in range(10)])
    assert [m.position[0] for t, m, _ in read_bag(log.path) if t == "/joint_states"] == pytest.approx(
        [0.1 * i for i in range(10)]
    )
    np.testing.assert_allclose(_rosbags_positions(snap), [0.1 * i for i in range(7)])  # a kill at plan 7
    (snap / "metadata.yaml").unlink()
    assert [r.rewritten for r in reindex_bag(snap)] == [False, False, False]
    np.testing.assert_allclose(_rosbags_positions(snap), [0.1 * i for i in range(7)])


def test_reindex_does_not_trust_a_stale_footer_behind_a_torn_write(tmp_path):
    from manip_planner.ros.bag import reindex_bag

    log = BagLogger(tmp_path / "logs", chunk_size=1 << 20, flush_interval=None)
    for i in range(5):
        log.write("/joint_states", _joint_state(i), stamp_ns=T0 + i)
    log.flush()
    complete = log.file_path.read_bytes()
    data_end = log._writer.data_end
    log.write("/joint_states", _joint_state(5), stamp_ns=T0 + 5)
    log.flush()
    grown = log.file_path.read_bytes()
    log.close()
    # a kill during the second chunk's pwrite after 20 bytes: the old tail's end (its footer and
    # magic) is still at the end of the file, the start of its summary is overwritten
    torn = bytearray(complete)
    torn[data_end : data_end + 20] = grown[data_end : data_end + 20]
    bag = tmp_path / "torn"
    bag.mkdir()
    (bag / log.file_path.name).write_bytes(bytes(torn))
    reports = reindex_bag(bag)
    assert reports[0].rewritten
    np.testing.assert_allclose(_rosbags_positions(bag), [0.1 * i for i in range(5)])
