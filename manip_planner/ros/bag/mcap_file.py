"""An MCAP file that is complete and indexed after every chunk (so a crash loses only the open chunk).

Layout of the file at any moment after :meth:`LiveMcapWriter.write_chunk` returns::

    magic | Header | Chunk + MessageIndex records ... | DataEnd | summary | Footer | magic
                                                      ^ data_end: the next chunk overwrites from here

The summary (schemas, channels, statistics, chunk indexes, metadata indexes, summary
offsets) describes the chunks written so far. Each new chunk is written together with
the new summary and footer in one ``pwrite`` starting at ``data_end``, so the file is
a valid, seekable MCAP between any two writes, and readers that need a footer and
summary (``rosbags``, ``mcap``'s seeking reader) read it while it grows or after the
writer was killed. A write cut short by the kill itself leaves a torn tail; ``reindex``
(:mod:`manip_planner.ros.bag.reindex`) rebuilds it from the complete chunks.

The record layouts come from the ``mcap`` package (:mod:`mcap.records`); only the
placement of the summary differs from :class:`mcap.writer.Writer`, which writes it once
at the end.
"""

from __future__ import annotations

import os
import struct
import zlib
from collections import OrderedDict
from dataclasses import dataclass, field
from pathlib import Path
from typing import Dict, List, Optional

from mcap.data_stream import RecordBuilder
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    Chunk,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Message,
    MessageIndex,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

__all__ = ["MCAP_MAGIC", "ChunkBuffer", "IndexState", "LiveMcapWriter"]

MCAP_MAGIC = b"\x89MCAP0\r\n"


class ChunkBuffer:
    """Records of one uncompressed chunk being filled, with its per-channel message index."""

    def __init__(self) -> None:
        self.records = RecordBuilder()
        self.message_indexes: Dict[int, MessageIndex] = {}
        self.message_count = 0
        self.channel_counts: Dict[int, int] = {}
        self.start_time = 0
        self.end_time = 0

    @property
    def size(self) -> int:
        """Bytes of records buffered."""
        return self.records.count

    def add(self, record) -> None:
        """Append a Schema, Channel or Message record."""
        if isinstance(record, Message):
            if self.message_count == 0:
                self.start_time = record.log_time
                self.end_time = record.log_time
            else:
                self.start_time = min(self.start_time, record.log_time)
                self.end_time = max(self.end_time, record.log_time)
            index = self.message_indexes.setdefault(record.channel_id, MessageIndex(record.channel_id, []))
            index.records.append((record.log_time, self.records.count))
            self.message_count += 1
            self.channel_counts[record.channel_id] = self.channel_counts.get(record.channel_id, 0) + 1
        record.write(self.records)

    def encode(self, offset: int) -> tuple[bytes, ChunkIndex]:
        """``(bytes, index)``: the Chunk record and its MessageIndex records, placed at ``offset``."""
        data = self.records.end()
        chunk = Chunk(
            compression="",
            data=data,
            message_start_time=self.start_time,
            message_end_time=self.end_time,
            uncompressed_crc=zlib.crc32(data),
            uncompressed_size=len(data),
        )
        out = RecordBuilder()
        chunk.write(out)
        chunk_length = out.count
        offsets = {}
        for channel_id, index in self.message_indexes.items():
            offsets[channel_id] = offset + out.count
            index.write(out)
        index = ChunkIndex(
            message_start_time=self.start_time,
            message_end_time=self.end_time,
            chunk_start_offset=offset,
            chunk_length=chunk_length,
            message_index_offsets=offsets,
            message_index_length=out.count - chunk_length,
            compression="",
            compressed_size=len(data),
            uncompressed_size=len(data),
        )
        return out.end(), index


@dataclass
class IndexState:
    """What the summary section of a file lists: everything written to the data section so far."""

    schemas: OrderedDict[int, Schema] = field(default_factory=OrderedDict)
    channels: OrderedDict[int, Channel] = field(default_factory=OrderedDict)
    chunk_indexes: List[ChunkIndex] = field(default_factory=list)
    metadata_indexes: List[MetadataIndex] = field(default_factory=list)
    attachment_indexes: List[AttachmentIndex] = field(default_factory=list)
    channel_message_counts: Dict[int, int] = field(default_factory=dict)
    message_count: int = 0
    start_time: int = 0
    end_time: int = 0
    #: Chunk indexes serialized so far (the summary is rewritten after every chunk: serialize each once).
    _chunk_index_bytes: bytearray = field(default_factory=bytearray, repr=False, compare=False)
    _chunk_indexes_serialized: int = field(default=0, repr=False, compare=False)

    def _chunk_index_group(self) -> bytes:
        if self._chunk_indexes_serialized > len(self.chunk_indexes):  # the list was replaced
            self._chunk_index_bytes, self._chunk_indexes_serialized = bytearray(), 0
        if self._chunk_indexes_serialized < len(self.chunk_indexes):
            out = RecordBuilder()
            for index in self.chunk_indexes[self._chunk_indexes_serialized :]:
                index.write(out)
            self._chunk_index_bytes += out.end()
            self._chunk_indexes_serialized = len(self.chunk_indexes)
        return bytes(self._chunk_index_bytes)

    def add_chunk(self, index: ChunkIndex, chunk: ChunkBuffer) -> None:
        """Account for a chunk that is now in the data section."""
        self.chunk_indexes.append(index)
        if chunk.message_count:
            if self.message_count == 0:
                self.start_time, self.end_time = chunk.start_time, chunk.end_time
            else:
                self.start_time = min(self.start_time, chunk.start_time)
                self.end_time = max(self.end_time, chunk.end_time)
        self.message_count += chunk.message_count
        for channel_id, n in chunk.channel_counts.items():
            self.channel_message_counts[channel_id] = self.channel_message_counts.get(channel_id, 0) + n

    def tail(self, data_end: int) -> bytes:
        """DataEnd, summary section, Footer and closing magic for a data section ending at ``data_end``."""
        out = RecordBuilder()
        DataEnd(0).write(out)
        summary_start = data_end + out.count
        body = RecordBuilder()
        offsets: List[SummaryOffset] = []

        parts: List[bytes] = []
        length = 0

        def group(opcode: Opcode, records=None, data: Optional[bytes] = None) -> None:
            nonlocal length
            if data is None:
                for record in records:
                    record.write(body)
                data = body.end()
            if data:
                offsets.append(SummaryOffset(opcode, summary_start + length, len(data)))
                parts.append(data)
                length += len(data)

        statistics = Statistics(
            attachment_count=len(self.attachment_indexes),
            channel_count=len(self.channels),
            channel_message_counts=dict(self.channel_message_counts),
            chunk_count=len(self.chunk_indexes),
            message_count=self.message_count,
            metadata_count=len(self.metadata_indexes),
            message_start_time=self.start_time,
            message_end_time=self.end_time,
            schema_count=len(self.schemas),
        )
        group(Opcode.SCHEMA, self.schemas.values())
        group(Opcode.CHANNEL, self.channels.values())
        group(Opcode.STATISTICS, [statistics])
        group(Opcode.CHUNK_INDEX, data=self._chunk_index_group())
        group(Opcode.ATTACHMENT_INDEX, self.attachment_indexes)
        group(Opcode.METADATA_INDEX, self.metadata_indexes)
        summary_offset_start = summary_start + length
        for offset in offsets:
            offset.write(body)
        parts.append(body.end())
        summary = b"".join(parts)
        crc = zlib.crc32(summary)
        crc = zlib.crc32(struct.pack("<BQQQ", Opcode.FOOTER, 20, summary_start, summary_offset_start), crc)
        Footer(summary_start=summary_start, summary_offset_start=summary_offset_start, summary_crc=crc).write(body)
        return out.end() + summary + body.end() + MCAP_MAGIC


def _pwrite_all(fd: int, data: bytes, offset: int) -> None:
    view = memoryview(data)
    while view:
        n = os.pwrite(fd, view, offset)
        view = view[n:]
        offset += n


class LiveMcapWriter:
    """Chunked, uncompressed MCAP writer that keeps the file complete after every chunk.

    Parameters
    ----------
    path : Path
        The file; must not exist (created with ``O_EXCL``).
    profile : str
        Header profile (``ros2`` for rosbag2).
    library : str
        Header library string.
    live : bool
        Write the summary and footer after every chunk (default). False: only at
        :meth:`close` (for a one-pass rewrite, e.g. reindexing).

    Notes
    -----
    Not thread-safe: the caller serializes calls. Schema and channel records go into the
    open chunk (so every chunk is self-contained); messages are buffered in memory until
    :meth:`write_chunk`.
    """

    def __init__(self, path: Path, profile: str, library: str, live: bool = True):
        self.path = Path(path)
        self._live = bool(live)
        self._fd = os.open(self.path, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o644)
        head = RecordBuilder()
        Header(profile=profile, library=library).write(head)
        start = MCAP_MAGIC + head.end()
        self.index = IndexState()
        self.data_end = len(start)
        self._chunk = ChunkBuffer()
        _pwrite_all(self._fd, start + self.index.tail(self.data_end), 0)

    # ------------------------------------------------------------------ records
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        """Register a schema; returns its id."""
        schema = Schema(id=len(self.index.schemas) + 1, name=name, encoding=encoding, data=data)
        self.index.schemas[schema.id] = schema
        self._chunk.add(schema)
        return schema.id

    def add_channel(self, topic: str, message_encoding: str, schema_id: int, metadata: Dict[str, str]) -> int:
        """Register a channel; returns its id."""
        channel = Channel(
            id=len(self.index.channels) + 1,
            topic=topic,
            message_encoding=message_encoding,
            schema_id=schema_id,
            metadata=dict(metadata),
        )
        self.index.channels[channel.id] = channel
        self._chunk.add(channel)
        return channel.id

    def add_message(self, channel_id: int, log_time: int, publish_time: int, sequence: int, data: bytes) -> None:
        """Buffer one message in the open chunk."""
        self._chunk.add(
            Message(channel_id=channel_id, sequence=sequence, log_time=log_time, publish_time=publish_time, data=data)
        )

    @property
    def pending_bytes(self) -> int:
        """Bytes buffered in the open chunk."""
        return self._chunk.size

    @property
    def pending_messages(self) -> int:
        """Messages buffered in the open chunk."""
        return self._chunk.message_count

    # ------------------------------------------------------------------ output
    def write_chunk(self) -> bool:
        """Write the open chunk (if it holds a message) with a new summary; True when written."""
        if self._chunk.message_count == 0:
            return False
        data, chunk_index = self._chunk.encode(self.data_end)
        chunk, self._chunk = self._chunk, ChunkBuffer()
        self.index.add_chunk(chunk_index, chunk)
        self._append(data)
        return True

    def _append(self, data: bytes) -> None:
        tail = self.index.tail(self.data_end + len(data)) if self._live else b""
        _pwrite_all(self._fd, data + tail, self.data_end)
        self.data_end += len(data)

    def add_metadata(self, name: str, metadata: Dict[str, str]) -> None:
        """Write the open chunk, then a Metadata record (indexed in the summary)."""
        self.write_chunk()
        out = RecordBuilder()
        Metadata(name=name, metadata=dict(metadata)).write(out)
        data = out.end()
        self.index.metadata_indexes.append(MetadataIndex(offset=self.data_end, length=len(data), name=name))
        self._append(data)

    def add_attachment(self, record: Attachment) -> None:
        """Write the open chunk, then an Attachment record (indexed in the summary)."""
        self.write_chunk()
        out = RecordBuilder()
        record.write(out)
        data = out.end()
        self.index.attachment_indexes.append(
            AttachmentIndex(
                offset=self.data_end,
                length=len(data),
                log_time=record.log_time,
                create_time=record.create_time,
                data_size=len(record.data),
                name=record.name,
                media_type=record.media_type,
            )
        )
        self._append(data)

    def add_record(self, record) -> None:
        """Add a Schema, Channel or Message record as it is (ids kept), e.g. copied from another file."""
        if isinstance(record, Schema):
            self.index.schemas[record.id] = record
        elif isinstance(record, Channel):
            self.index.channels[record.id] = record
        elif not isinstance(record, Message):
            raise TypeError(f"not a Schema, Channel or Message record: {type(record).__name__}")
        self._chunk.add(record)

    def close(self) -> None:
        """Write the open chunk, sync the file to disk and close it (idempotent)."""
        if self._fd < 0:
            return
        try:
            self.write_chunk()
            tail = self.index.tail(self.data_end)
            _pwrite_all(self._fd, tail, self.data_end)
            os.ftruncate(self._fd, self.data_end + len(tail))
            os.fsync(self._fd)
        finally:
            os.close(self._fd)
            self._fd = -1

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._fd < 0
