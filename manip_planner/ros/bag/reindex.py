"""Rebuild the summary and ``metadata.yaml`` of a rosbag2 MCAP bag whose writer died (like ``ros2 bag reindex``).

For each ``.mcap`` file of the bag:

* a file with an intact footer and summary is left as it is;
* otherwise (a writer killed while writing, a file cut short) it is rewritten: every
  complete record up to the first torn or corrupt one (chunks are checked against
  their CRC) is kept — schemas, channels, messages (re-chunked), metadata records,
  attachments — followed by new message indexes, a new summary and footer. The
  rewrite goes to a temporary file that then replaces the original, so an interrupted
  reindex loses nothing. A stale ``rosbag2`` metadata record is dropped (the final
  one is written again).

Then ``metadata.yaml`` is written from the files' indexes (topics, types, offered QoS,
type hashes, counts, times).
"""

from __future__ import annotations

import os
import struct
import zlib
from dataclasses import dataclass
from io import BytesIO
from pathlib import Path
from typing import List, Optional

from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import SeekingReader
from mcap.records import Attachment, Channel, Chunk, Header, Message, Metadata, Schema
from mcap.stream_reader import breakup_chunk

from manip_planner.ros.bag.errors import BagLogError
from manip_planner.ros.bag.mcap_file import MCAP_MAGIC, IndexState, LiveMcapWriter
from manip_planner.ros.bag.metadata import bag_metadata, metadata_text, write_metadata_yaml
from manip_planner.ros.bag.reader import check_storage
from manip_planner.ros.bag.writer import DEFAULT_CHUNK_SIZE

__all__ = ["FileReport", "reindex_bag"]

#: Footer record: opcode, length, summary_start, summary_offset_start, summary_crc.
_FOOTER_SIZE = 1 + 8 + 8 + 8 + 4


@dataclass
class FileReport:
    """What :func:`reindex_bag` did to one file.

    Attributes
    ----------
    path : Path
    rewritten : bool
        False when the file's summary was intact.
    messages : int
        Messages in the file now.
    dropped_bytes : int
        Bytes of a torn or corrupt tail that were not recoverable (0 when intact).
    reason : str
        Why the file was rewritten ("" when intact).
    """

    path: Path
    rewritten: bool
    messages: int
    dropped_bytes: int
    reason: str = ""


def _index_from_summary(path: Path) -> Optional[IndexState]:
    """The IndexState of a file with an intact footer, summary and statistics, else None."""
    try:
        with open(path, "rb") as fh:
            size = fh.seek(0, os.SEEK_END)
            if size < len(MCAP_MAGIC) * 2 + _FOOTER_SIZE:
                return None
            fh.seek(size - _FOOTER_SIZE - len(MCAP_MAGIC))
            footer = fh.read()
            if footer[-len(MCAP_MAGIC) :] != MCAP_MAGIC or footer[0] != Opcode.FOOTER:
                return None
            summary_start, _, summary_crc = struct.unpack_from("<QQI", footer, 9)
            if summary_crc != 0:  # a stale footer left behind a torn write does not match the bytes
                fh.seek(summary_start)
                covered = fh.read(size - len(MCAP_MAGIC) - 4 - summary_start)
                if zlib.crc32(covered) != summary_crc:
                    return None
            fh.seek(0)
            summary = SeekingReader(fh).get_summary()
    except (McapError, struct.error, ValueError, EOFError, OSError):
        return None
    if summary is None or summary.statistics is None:
        return None
    state = IndexState()
    state.schemas.update(sorted(summary.schemas.items()))
    state.channels.update(sorted(summary.channels.items()))
    state.chunk_indexes = list(summary.chunk_indexes)
    stats = summary.statistics
    state.channel_message_counts = dict(stats.channel_message_counts)
    state.message_count = stats.message_count
    state.start_time, state.end_time = stats.message_start_time, stats.message_end_time
    return state


def _records(fh, size: int):
    """``(opcode, body, end_offset)`` of each complete record after the magic; stops at a torn one."""
    pos = len(MCAP_MAGIC)
    while pos + 9 <= size:
        fh.seek(pos)
        head = fh.read(9)
        if len(head) < 9:
            return
        opcode, length = struct.unpack("<BQ", head)
        if pos + 9 + length > size:
            return
        body = fh.read(length)
        if len(body) < length:
            return
        pos += 9 + length
        yield opcode, body, pos


def _rewrite(path: Path, chunk_size: int) -> FileReport:
    size = path.stat().st_size
    tmp = path.with_name(path.name + ".reindex")
    with open(path, "rb") as fh:
        if fh.read(len(MCAP_MAGIC)) != MCAP_MAGIC:
            raise BagLogError(path, "not an MCAP file (no MCAP magic at its start)", code="bag_unreadable")
        records = _records(fh, size)
        first = next(records, None)
        if first is None or first[0] != Opcode.HEADER:
            raise BagLogError(path, "no MCAP header record: nothing to recover", code="bag_unreadable")
        header = Header.read(ReadDataStream(BytesIO(first[1])))
        good_end = first[2]
        reason = "no footer (the file ends inside a record)"
        if tmp.exists():
            tmp.unlink()
        writer = LiveMcapWriter(tmp, header.profile, header.library, live=False)
        try:
            for opcode, body, end in records:
                stream = ReadDataStream(BytesIO(body))
                if opcode in (Opcode.DATA_END, Opcode.FOOTER):
                    reason = "the summary after the data section is torn or invalid"
                    good_end = end
                    break
                if opcode == Opcode.CHUNK:
                    try:
                        inner = breakup_chunk(Chunk.read(stream), validate_crc=True)
                    except (McapError, struct.error, ValueError, EOFError) as exc:
                        reason = f"a corrupt chunk ({type(exc).__name__}) at byte {end - 9 - len(body)}"
                        break
                    for record in inner:
                        writer.add_record(record)
                        if writer.pending_bytes >= chunk_size:
                            writer.write_chunk()
                elif opcode == Opcode.SCHEMA:
                    writer.add_record(Schema.read(stream))
                elif opcode == Opcode.CHANNEL:
                    writer.add_record(Channel.read(stream))
                elif opcode == Opcode.MESSAGE:
                    writer.add_record(Message.read(stream, len(body)))
                    if writer.pending_bytes >= chunk_size:
                        writer.write_chunk()
                elif opcode == Opcode.METADATA:
                    record = Metadata.read(stream)
                    if record.name != "rosbag2":
                        writer.add_metadata(record.name, record.metadata)
                elif opcode == Opcode.ATTACHMENT:
                    writer.add_attachment(Attachment.read(stream))
                # indexes, statistics and summary records are rebuilt
                good_end = end
            writer.write_chunk()
            info = bag_metadata([(path.name, writer.index)])
            writer.add_metadata("rosbag2", {"serialized_metadata": metadata_text(info)})
            writer.close()
        except BaseException:
            if not writer.closed:
                writer.close()
            tmp.unlink(missing_ok=True)
            raise
    os.replace(tmp, path)
    return FileReport(path, True, writer.index.message_count, max(size - good_end, 0), reason)


def reindex_bag(path, chunk_size: int = DEFAULT_CHUNK_SIZE) -> List[FileReport]:
    """Repair the ``.mcap`` files of a bag folder (or one file) and rewrite ``metadata.yaml``.

    Parameters
    ----------
    path : str or Path
        A rosbag2 folder (every ``*.mcap`` in it, in split order; ``metadata.yaml`` may
        be missing or stale) or a single ``.mcap`` file (no ``metadata.yaml`` then).
    chunk_size : int
        Chunk size of rewritten files, bytes.

    Returns
    -------
    list of FileReport

    Raises
    ------
    BagLogError
        ``bag_unreadable`` for a missing path, a folder without ``.mcap`` files or a
        file that is not MCAP; ``unsupported_storage`` for sqlite3 / ROS 1 bags;
        ``log_unwritable`` when the files cannot be rewritten.
    """
    root = Path(path)
    if not root.exists():
        raise BagLogError(root, "no such bag folder or .mcap file", code="bag_unreadable")
    check_storage(root)
    if root.is_dir():
        import re

        def split_index(p: Path):
            match = re.search(r"_(\d+)\.mcap$", p.name)
            return (int(match.group(1)) if match else -1, p.name)

        files = sorted(root.glob("*.mcap"), key=split_index)
        if not files:
            raise BagLogError(root, "the folder holds no .mcap file", code="bag_unreadable")
    else:
        files = [root]
    reports, indexes = [], []
    for file_path in files:
        state = _index_from_summary(file_path)
        try:
            if state is None:
                report = _rewrite(file_path, chunk_size)
                state = _index_from_summary(file_path)
                if state is None:  # pragma: no cover - the rewrite always ends with a summary
                    raise BagLogError(file_path, "the rewritten file has no valid summary", code="bag_unreadable")
            else:
                report = FileReport(file_path, False, state.message_count, 0)
        except OSError as exc:
            raise BagLogError(file_path, f"cannot rewrite: {exc.strerror or exc}") from None
        reports.append(report)
        indexes.append((file_path.name, state))
    if root.is_dir():
        write_metadata_yaml(root, bag_metadata(indexes))
    return reports
