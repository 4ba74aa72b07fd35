"""Read rosbag2 MCAP bags (this package's run logs or any other writer's), also without summary.

:func:`read_bag` yields ``(topic, message, stamp_ns)`` with deserialized rclpy messages
from a bag folder or a single ``.mcap`` file; a file without a valid summary (a writer
killed while writing) is scanned record by record up to the last complete chunk.
sqlite3 bags are read through the ``rosbags`` package when it is installed
(:mod:`~manip_planner.ros.bag.sqlite_reader`); other storages, and sqlite3 without
``rosbags``, are refused with a message saying how to convert them (:func:`storage_of`).
"""

from __future__ import annotations

import heapq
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

__all__ = ["read_bag", "bag_topics", "bag_files", "check_storage", "storage_of"]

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


_ZSTD_MAGIC = b"\x28\xb5\x2f\xfd"
_LZ4_FRAME_MAGIC = b"\x04\x22\x4d\x18"
#: How to undo rosbag2's file compression (``--compression-mode file``), for the error message.
DECOMPRESS_HINT = (
    "decompress each file first (`zstd -d FILE.mcap.zstd`) and drop the .zstd suffix from "
    "relative_file_paths and compression_mode in metadata.yaml, or `ros2 bag decompress BAG`"
)


def _file_compressed(path: Path, what: str) -> BagLogError:
    return BagLogError(
        path,
        f"the bag is file-compressed ({what}), which is not supported; {DECOMPRESS_HINT}",
        code="unsupported_storage",
    )


def storage_of(path) -> str:
    """``"mcap"`` or ``"sqlite3"``: the storage of a bag folder or file.

    Raises
    ------
    BagLogError
        ``unsupported_storage`` for another storage (named in ``metadata.yaml``), a
        file-compressed bag (``.mcap.zstd``) or a ROS 1 bag; ``bag_unreadable`` for a file
        that is neither MCAP nor SQLite.
    """
    path = Path(path)
    if path.is_dir():
        meta = path / "metadata.yaml"
        info = {}
        if meta.is_file():
            try:
                info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"] or {}
            except (OSError, KeyError, TypeError, AttributeError, yaml.YAMLError):
                info = {}
            if not isinstance(info, dict):
                info = {}
        storage = info.get("storage_identifier")
        mode = str(info.get("compression_mode") or "").lower()
        if mode == "file" or (not any(path.glob("*.mcap")) and any(path.glob("*.zstd"))):
            raise _file_compressed(path, str(info.get("compression_format") or "zstd"))
        if storage == "sqlite3" or (storage in (None, "") and not any(path.glob("*.mcap")) and any(path.glob("*.db3"))):
            return "sqlite3"
        if storage not in (None, "", "mcap"):
            raise _unsupported(path, str(storage))
        return "mcap"
    if path.is_file():
        try:
            with open(path, "rb") as fh:
                head = fh.read(16)
        except OSError as exc:
            raise BagLogError(path, f"cannot read: {exc.strerror or exc}", code="bag_unreadable") from None
        if head.startswith(_SQLITE_MAGIC):
            return "sqlite3"
        if head.startswith(_ROS1_MAGIC):
            raise BagLogError(
                path,
                "ROS 1 bags are not supported; convert with `rosbags-convert --src BAG.bag --dst BAG_mcap "
                "--dst-storage mcap`",
                code="unsupported_storage",
            )
        if head.startswith((_ZSTD_MAGIC, _LZ4_FRAME_MAGIC)):
            raise _file_compressed(path, "zstd" if head.startswith(_ZSTD_MAGIC) else "lz4")
        if not head.startswith(MCAP_MAGIC):
            raise BagLogError(path, "not an MCAP file (no MCAP magic at its start)", code="bag_unreadable")
    return "mcap"


def check_storage(path) -> None:
    """Raise a clear :class:`BagLogError` (code ``unsupported_storage``) for a non-MCAP bag.

    Recognized: rosbag2 folders whose ``metadata.yaml`` names another storage
    (``sqlite3``) or that hold ``.db3`` files, SQLite files, file-compressed bags and
    ROS 1 ``.bag`` files (see :func:`storage_of`).
    """
    if storage_of(path) == "sqlite3":
        raise _unsupported(Path(path), "sqlite3")


def _sqlite(path: Path) -> bool:
    """True for a sqlite3 bag that can be read (``rosbags`` installed); raises when it cannot."""
    if not Path(path).exists() or storage_of(path) != "sqlite3":
        return False
    from manip_planner.ros.bag.sqlite_reader import sqlite_supported

    if not sqlite_supported():
        raise _unsupported(Path(path), "sqlite3 (reading it needs the pip package rosbags, which is not installed)")
    return True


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


_READ_ERRORS = (McapError, struct.error, ValueError, EOFError, KeyError)


def _usable_summary(reader):
    """The file's summary when it can drive indexed reading, else None (then the file is scanned).

    A writer may leave the summary out (killed, or unchunked without summary), or write one
    without repeating the channels and schemas (``repeat_channels=False``): its chunk
    indexes then name channels the summary does not define.
    """
    try:
        summary = reader.get_summary()
    except _READ_ERRORS:
        return None
    if summary is None or not summary.channels:
        return None
    if any(c.schema_id != 0 and c.schema_id not in summary.schemas for c in summary.channels.values()):
        return None
    if any(cid not in summary.channels for index in summary.chunk_indexes for cid in index.message_index_offsets):
        return None
    return summary


def _iter_file(path: Path, topics: Optional[set], recover: bool, log_time_order: bool):
    with open(path, "rb") as fh:
        reader = SeekingReader(fh, validate_crcs=True)
        summary = _usable_summary(reader)
        if summary is not None:
            try:
                yield from reader.iter_messages(topics=topics, log_time_order=log_time_order)
                return
            except _READ_ERRORS as exc:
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
        Yield the messages sorted by log time (default; the files of a split bag merged)
        or in file order.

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
    root = _bag_root(path)
    wanted = None if topics is None else set(topics)
    if _sqlite(root):
        from manip_planner.ros.bag.sqlite_reader import sqlite_messages

        for topic, type_name, data, stamp in sqlite_messages(root, wanted):
            yield topic, _deserialize(root, topic, type_name, data, stamp), stamp
        return
    streams = [_file_messages(f, wanted, recover, log_time_order) for f in bag_files(root)]
    if log_time_order and len(streams) > 1:  # split files: one log-time order (files may overlap)
        yield from heapq.merge(*streams, key=lambda item: item[2])
    else:
        for stream in streams:
            yield from stream


def _bag_root(path) -> Path:
    """The bag folder of a ``metadata.yaml`` path (as ``ros2 bag`` accepts either), else the path."""
    path = Path(path)
    return path.parent if path.name == "metadata.yaml" and path.is_file() else path


def _deserialize(path: Path, topic: str, type_name: str, data: bytes, stamp: int):
    cls = message_class(type_name)
    try:
        return deserialize_message(data, cls)
    except Exception as exc:  # noqa: BLE001 - rclpy raises RMWError (a RuntimeError) for bytes of another layout
        raise BagLogError(
            path,
            f"a message on {topic!r} (log time {stamp} ns) cannot be read as {type_name} ({exc}); "
            "was it recorded with another definition of the type?",
            code="bag_unreadable",
        ) from None


def _file_messages(file_path: Path, wanted, recover: bool, log_time_order: bool):
    """``(topic, message, log_time)`` of one ``.mcap`` file."""
    try:
        for schema, channel, message in _iter_file(file_path, wanted, recover, log_time_order):
            if schema is None or not schema.name:
                raise BagLogError(file_path, f"channel {channel.topic!r} has no schema", code="unknown_message_type")
            if channel.message_encoding != "cdr":
                raise BagLogError(
                    file_path,
                    f"channel {channel.topic!r} is encoded as {channel.message_encoding!r}, not cdr",
                    code="bag_unreadable",
                )
            stamp = int(message.log_time)
            yield channel.topic, _deserialize(file_path, channel.topic, schema.name, message.data, stamp), stamp
    except OSError as exc:
        raise BagLogError(file_path, f"cannot read: {exc.strerror or exc}", code="bag_unreadable") from None


def bag_topics(path) -> Dict[str, Tuple[str, int]]:
    """Topics of a bag: ``{topic: (type, message_count)}`` (scans files without summary)."""
    path = _bag_root(path)
    if _sqlite(path):
        from manip_planner.ros.bag.sqlite_reader import sqlite_topics

        return sqlite_topics(path)
    counts: Dict[str, Tuple[str, int]] = {}
    for file_path in bag_files(path):
        with open(file_path, "rb") as fh:
            summary = _usable_summary(SeekingReader(fh))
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
