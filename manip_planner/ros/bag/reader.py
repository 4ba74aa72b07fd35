"""Read rosbag2 MCAP bags (this package's run logs or any other writer's), also without summary.

:func:`read_bag` yields ``(topic, message, stamp_ns)`` with deserialized rclpy messages
from a bag folder or a single ``.mcap`` file; a file without a valid summary (a writer
killed while writing) is scanned record by record up to the last complete chunk.
Storage formats other than MCAP are refused with a message saying how to convert them
(:func:`check_storage`).
"""

from __future__ import annotations

import logging
import re
import struct
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Optional, Tuple

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from rclpy.serialization import deserialize_message

from manip_planner.ros.bag.errors import BagLogError
from manip_planner.ros.bag.mcap_file import MCAP_MAGIC
from manip_planner.ros.bag.schema import message_class

__all__ = ["read_bag", "bag_topics", "bag_files", "check_storage"]

_LOG = logging.getLogger(__name__)
_SQLITE_MAGIC = b"SQLite format 3\x00"
_ROS1_MAGIC = b"#ROSBAG V"
#: How to turn another storage into MCAP, for the error messages.
CONVERT_HINT = (
    "convert it to MCAP first, e.g. `rosbags-convert --src BAG --dst BAG_mcap --dst-storage mcap` "
    "(pip package rosbags) or `ros2 bag convert -i BAG -o out.yaml` with "
    "out.yaml = {output_bags: [{uri: BAG_mcap, storage_id: mcap}]}"
)


def _unsupported(path: Path, what: str) -> BagLogError:
    return BagLogError(path, f"{what} storage is not supported; {CONVERT_HINT}", code="unsupported_storage")


def check_storage(path) -> None:
    """Raise a clear :class:`BagLogError` (code ``unsupported_storage``) for a non-MCAP bag.

    Recognized: rosbag2 folders whose ``metadata.yaml`` names another storage
    (``sqlite3``) or that hold ``.db3`` files, SQLite files and ROS 1 ``.bag`` files.
    """
    path = Path(path)
    if path.is_dir():
        meta = path / "metadata.yaml"
        storage = None
        if meta.is_file():
            try:
                storage = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"].get(
                    "storage_identifier"
                )
            except (OSError, KeyError, TypeError, AttributeError, yaml.YAMLError):
                storage = None
        if storage not in (None, "", "mcap"):
            raise _unsupported(path, str(storage))
        if not any(path.glob("*.mcap")) and any(path.glob("*.db3")):
            raise _unsupported(path, "sqlite3")
        return
    if path.is_file():
        try:
            with open(path, "rb") as fh:
                head = fh.read(16)
        except OSError as exc:
            raise BagLogError(path, f"cannot read: {exc.strerror or exc}", code="bag_unreadable") from None
        if head.startswith(_SQLITE_MAGIC):
            raise _unsupported(path, "sqlite3")
        if head.startswith(_ROS1_MAGIC):
            raise BagLogError(
                path,
                "ROS 1 bags are not supported; convert with `rosbags-convert --src BAG.bag --dst BAG_mcap "
                "--dst-storage mcap`",
                code="unsupported_storage",
            )
        if not head.startswith(MCAP_MAGIC):
            raise BagLogError(path, "not an MCAP file (no MCAP magic at its start)", code="bag_unreadable")


def bag_files(path: Path) -> List[Path]:
    """The ``.mcap`` files of a bag folder (from ``metadata.yaml``, else every ``*.mcap`` in split order)."""
    path = Path(path)
    check_storage(path)
    if path.is_file():
        return [path]
    if not path.is_dir():
        raise BagLogError(path, "no such bag folder or .mcap file", code="bag_unreadable")
    meta = path / "metadata.yaml"
    if meta.is_file():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            files = [path / Path(p).name for p in info.get("relative_file_paths", [])]
            if files and all(f.is_file() for f in files):
                return files
        except (OSError, KeyError, TypeError, yaml.YAMLError):
            pass  # fall back to the files present (e.g. a bag whose writer crashed)

    def split_index(p: Path):
        match = re.search(r"_(\d+)\.mcap$", p.name)
        return (int(match.group(1)) if match else -1, p.name)

    files = sorted(path.glob("*.mcap"), key=split_index)
    if not files:
        raise BagLogError(path, "the folder holds no .mcap file", code="bag_unreadable")
    return files


def _scan_records(
    fh, path: Path, recover: bool, warn: bool = True
) -> Iterator[Tuple[Optional[Schema], Channel, Message]]:
    """Messages in file order by a sequential scan; stops at a truncated or corrupt tail.

    With ``recover``, a torn tail ends the scan with one warning (``warn``), else it raises.
    """
    schemas: Dict[int, Schema] = {}
    channels: Dict[int, Channel] = {}
    reader = StreamReader(fh, validate_crcs=True)
    try:
        for record in reader.records:
            if isinstance(record, Schema):
                schemas[record.id] = record
            elif isinstance(record, Channel):
                channels[record.id] = record
            elif isinstance(record, Message):
                channel = channels.get(record.channel_id)
                if channel is None:
                    continue
                yield schemas.get(channel.schema_id), channel, record
    except (McapError, struct.error, ValueError, EOFError) as exc:
        if not recover:
            raise BagLogError(
                path, f"truncated or corrupt MCAP file ({type(exc).__name__}: {exc})", code="bag_unreadable"
            ) from None
        if warn:
            _LOG.warning(
                "%s: stopped at a truncated or corrupt record (%s); messages before it were read "
                "(repair the file with `reindex`)",
                path,
                type(exc).__name__,
            )


def _iter_file(path: Path, topics: Optional[set], recover: bool, log_time_order: bool):
    with open(path, "rb") as fh:
        summary = None
        try:
            reader = SeekingReader(fh)
            summary = reader.get_summary()
        except (McapError, struct.error, ValueError, EOFError):
            summary = None
        if summary is not None:
            try:
                yield from reader.iter_messages(topics=topics, log_time_order=log_time_order)
                return
            except (McapError, struct.error, ValueError, EOFError) as exc:
                raise BagLogError(
                    path, f"corrupt MCAP file ({type(exc).__name__}: {exc})", code="bag_unreadable"
                ) from None
        fh.seek(0)
        records = (r for r in _scan_records(fh, path, recover) if topics is None or r[1].topic in topics)
        if log_time_order:
            yield from sorted(records, key=lambda r: r[2].log_time)
        else:
            yield from records


def read_bag(
    path, topics: Optional[Iterable[str]] = None, recover: bool = True, log_time_order: bool = True
) -> Iterator[Tuple[str, object, int]]:
    """Messages of a bag folder or ``.mcap`` file, deserialized.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder (its ``metadata.yaml`` lists the files; without one, every
        ``*.mcap`` in split order) or a single ``.mcap`` file.
    topics : iterable of str, optional
        Only these topics; default all.
    recover : bool
        For a file without summary (its writer crashed or was killed): read every message
        up to the last complete record (True, default) or raise.
    log_time_order : bool
        Yield each file's messages sorted by log time (default) or in file order.

    Yields
    ------
    topic : str
    message : rclpy message
        Deserialized with ``rclpy.serialization.deserialize_message`` into the class named
        by the channel's schema (``pkg/msg/Type``).
    stamp_ns : int
        Log (receive) time, ns.

    Raises
    ------
    BagLogError
        ``bag_unreadable`` for a missing path, a non-MCAP file or a corrupt one (with
        ``recover=False``); ``unknown_message_type`` for a type not installed here.
    """
    root = Path(path)
    wanted = None if topics is None else set(topics)
    for file_path in bag_files(root):
        try:
            for schema, channel, message in _iter_file(file_path, wanted, recover, log_time_order):
                if schema is None or not schema.name:
                    raise BagLogError(
                        file_path, f"channel {channel.topic!r} has no schema", code="unknown_message_type"
                    )
                if channel.message_encoding != "cdr":
                    raise BagLogError(
                        file_path,
                        f"channel {channel.topic!r} is encoded as {channel.message_encoding!r}, not cdr",
                        code="bag_unreadable",
                    )
                cls = message_class(schema.name)
                yield channel.topic, deserialize_message(message.data, cls), int(message.log_time)
        except OSError as exc:
            raise BagLogError(file_path, f"cannot read: {exc.strerror or exc}", code="bag_unreadable") from None


def bag_topics(path) -> Dict[str, Tuple[str, int]]:
    """Topics of a bag: ``{topic: (type, message_count)}`` (scans files without summary)."""
    counts: Dict[str, Tuple[str, int]] = {}
    for file_path in bag_files(Path(path)):
        with open(file_path, "rb") as fh:
            summary = None
            try:
                summary = SeekingReader(fh).get_summary()
            except (McapError, struct.error, ValueError, EOFError):
                summary = None
            if summary is not None and summary.statistics is not None:
                for cid, channel in summary.channels.items():
                    schema = summary.schemas.get(channel.schema_id)
                    type_name = schema.name if schema else ""
                    n = summary.statistics.channel_message_counts.get(cid, 0)
                    prev = counts.get(channel.topic, (type_name, 0))
                    counts[channel.topic] = (type_name, prev[1] + n)
                continue
            fh.seek(0)
            for schema, channel, _ in _scan_records(fh, file_path, True, warn=False):
                prev = counts.get(channel.topic, (schema.name if schema else "", 0))
                counts[channel.topic] = (prev[0], prev[1] + 1)
    return counts
