"""Read rosbag2 sqlite3 (``.db3``) bags through the ``rosbags`` package, when it is installed.

rosbag2's default storage before Iron is sqlite3. The messages are the same CDR as in an
MCAP bag; :mod:`rosbags` reads the files (a bag folder with ``metadata.yaml`` or a single
``.db3`` file) and the raw CDR is deserialized into rclpy messages as for MCAP. Without
``rosbags`` the caller refuses the bag with the conversion command
(:func:`~manip_planner.ros.bag.reader.check_storage`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Dict, Iterator, Optional, Set, Tuple

from manip_planner.ros.bag.errors import BagLogError

__all__ = ["sqlite_supported", "sqlite_messages", "sqlite_topics"]


def sqlite_supported() -> bool:
    """True when the ``rosbags`` package (its rosbag2 reader) can be imported."""
    try:
        from rosbags.rosbag2 import Reader  # noqa: F401
    except ImportError:
        return False
    return True


def _open(path: Path):
    from rosbags.rosbag2 import Reader

    reader = Reader(path)
    try:
        reader.open()
    except Exception as exc:  # noqa: BLE001 - rosbags raises its own ReaderError and sqlite3 errors
        raise BagLogError(
            path, f"cannot read the sqlite3 bag ({type(exc).__name__}: {exc})", code="bag_unreadable"
        ) from None
    return reader


def sqlite_topics(path) -> Dict[str, Tuple[str, int]]:
    """``{topic: (type, message_count)}`` of a sqlite3 bag."""
    reader = _open(Path(path))
    try:
        counts: Dict[str, Tuple[str, int]] = {}
        for conn in reader.connections:
            prev = counts.get(conn.topic, (conn.msgtype, 0))
            counts[conn.topic] = (prev[0], prev[1] + int(conn.msgcount))
        return counts
    finally:
        reader.close()


def sqlite_messages(path, topics: Optional[Set[str]]) -> Iterator[Tuple[str, str, bytes, int]]:
    """``(topic, type, cdr bytes, log_time_ns)`` of a sqlite3 bag in log-time order."""
    reader = _open(Path(path))
    try:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        if not conns:
            return
        try:
            for conn, stamp, data in reader.messages(connections=conns):
                yield conn.topic, conn.msgtype, bytes(data), int(stamp)
        except Exception as exc:  # noqa: BLE001 - a corrupt database
            raise BagLogError(
                path, f"cannot read the sqlite3 bag ({type(exc).__name__}: {exc})", code="bag_unreadable"
            ) from None
    finally:
        reader.close()
