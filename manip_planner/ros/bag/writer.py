"""Append-only rosbag2 MCAP bags that every reader can open at any time, even after ``kill -9``.

:class:`BagLogger` records ROS messages the way ``ros2 bag record -s mcap`` (Jazzy) does::

    <directory>/<prefix>_<YYYY_MM_DD-HH_MM_SS>/
        <prefix>_<YYYY_MM_DD-HH_MM_SS>_0.mcap
        metadata.yaml

* header profile ``ros2``; one schema per message type (``pkg/msg/Type``, ``ros2msg``,
  :func:`~manip_planner.ros.bag.schema.message_definition`); one channel per (topic,
  type), message encoding ``cdr``, metadata ``offered_qos_profiles`` and
  ``topic_type_hash``; messages as exact CDR bytes, ``log_time`` = ``publish_time`` =
  the given stamp;
* small uncompressed chunks; whenever a chunk is written (by size, after
  ``flush_interval`` seconds, or on :meth:`BagLogger.flush`) the file gets a new summary
  and footer (:mod:`~manip_planner.ros.bag.mcap_file`) and ``metadata.yaml`` is rewritten
  atomically: at any moment the folder is a complete rosbag2 bag of everything written
  up to the last chunk, readable by ``rosbags``, ``mcap``, ``ros2 bag``;
* the bag is split into ``<name>_1.mcap``, ``<name>_2.mcap``, ... (rosbag2's split
  naming, all listed in ``metadata.yaml``) every ``max_file_chunks`` chunks, which
  bounds the summary rewritten with each chunk (one chunk index per chunk);
* :meth:`BagLogger.close` adds the ``rosbag2`` metadata record (key
  ``serialized_metadata``), as rosbag2 does, and syncs the file.
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Dict, List, Optional, Sequence, Tuple, Union

from rclpy.qos import QoSProfile

from manip_planner import __version__
from manip_planner.exceptions import InvalidInputError
from manip_planner.ros.bag.cdr import serialize_cdr
from manip_planner.ros.bag.errors import BagLogError
from manip_planner.ros.bag.mcap_file import LiveMcapWriter
from manip_planner.ros.bag.metadata import bag_metadata, metadata_text, write_metadata_yaml
from manip_planner.ros.bag.qos import qos_profiles_yaml
from manip_planner.ros.bag.schema import message_definition, message_type_name, type_description_hash

__all__ = ["BagLogger", "DEFAULT_CHUNK_SIZE", "DEFAULT_MAX_FILE_CHUNKS"]

_LIBRARY = f"manip_planner {__version__} bag"

#: Uncompressed chunk size, bytes: a written chunk is on disk, the open one is lost on a crash.
DEFAULT_CHUNK_SIZE = 32 * 1024
#: Chunks per file before the bag is split (the run log writes about one chunk per plan).
DEFAULT_MAX_FILE_CHUNKS = 2048


class BagLogger:
    """Append-only MCAP run log in rosbag2's folder layout (see the module docstring).

    Parameters
    ----------
    directory : str or Path
        Parent folder of the bag folder; created when missing.
    name_prefix : str
        Bag name prefix: the bag folder is ``<prefix>_<YYYY_MM_DD-HH_MM_SS>`` (local time;
        ``_2``, ``_3``, ... appended when that folder exists).
    chunk_size : int
        Uncompressed chunk size, bytes (default :data:`DEFAULT_CHUNK_SIZE`). Smaller:
        less lost on a crash, larger files.
    flush_interval : float or None
        A chunk is also written when it is older than this, s (default 1.0), bounding what
        a crash can lose in time. ``None``: by size only.
    max_file_chunks : int or None
        Split the bag into a new ``.mcap`` file after this many chunks (default
        :data:`DEFAULT_MAX_FILE_CHUNKS`); ``None``: one file.

    Attributes
    ----------
    path : Path
        The bag folder (pass it to :func:`~manip_planner.ros.bag.reader.read_bag`,
        ``rosbags``, ``ros2 bag info`` or ``ros2 bag play``).
    file_path : Path
        The ``.mcap`` file being written (``<folder name>_<k>.mcap``).
    file_paths : list of Path
        Every ``.mcap`` file of the bag so far, in split order.
    message_count : int
        Messages written so far (including those of the open chunk).

    Raises
    ------
    BagLogError
        Code ``log_unwritable`` when the folder or file cannot be created.
    InvalidInputError
        For an empty ``name_prefix`` or one containing a path separator.

    Notes
    -----
    Thread-safe: :meth:`write` may be called from several threads. Use as a context
    manager, or call :meth:`close` (idempotent) to finalize the file.
    """

    def __init__(
        self,
        directory,
        name_prefix: str = "run",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: Optional[float] = 1.0,
        max_file_chunks: Optional[int] = DEFAULT_MAX_FILE_CHUNKS,
    ):
        if not isinstance(name_prefix, str) or not name_prefix or "/" in name_prefix or "\\" in name_prefix:
            raise InvalidInputError("name_prefix", name_prefix, "must be a non-empty name without path separators")
        if int(chunk_size) <= 0:
            raise InvalidInputError("chunk_size", chunk_size, "must be > 0 bytes")
        if flush_interval is not None and not float(flush_interval) > 0.0:
            raise InvalidInputError("flush_interval", flush_interval, "must be > 0 s or None")
        if max_file_chunks is not None and int(max_file_chunks) < 1:
            raise InvalidInputError("max_file_chunks", max_file_chunks, "must be >= 1 or None")
        self._max_file_chunks = None if max_file_chunks is None else int(max_file_chunks)
        self._closed_files: list = []
        self._lock = threading.Lock()
        self._chunk_size = int(chunk_size)
        self._flush_interval = None if flush_interval is None else float(flush_interval)
        parent = Path(directory)
        try:
            parent.mkdir(parents=True, exist_ok=True)
            base = f"{name_prefix}_{time.strftime('%Y_%m_%d-%H_%M_%S')}"
            name, k = base, 1
            while True:
                try:
                    (parent / name).mkdir()
                    break
                except FileExistsError:
                    k += 1
                    name = f"{base}_{k}"
            self.path = parent / name
            self.file_path = self.path / f"{name}_0.mcap"
            self._writer = LiveMcapWriter(self.file_path, "ros2", _LIBRARY)
        except OSError as exc:
            raise BagLogError(parent, f"cannot create the run log: {exc.strerror or exc}") from None
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[Tuple[str, str], int] = {}
        self._sequence: Dict[int, int] = {}
        self._chunk_opened: Optional[float] = None
        self.message_count = 0
        self._closed = False
        self._write_metadata()

    # ------------------------------------------------------------------ writing
    def write(
        self,
        topic: str,
        msg,
        stamp_ns: Optional[int] = None,
        qos: Union[None, QoSProfile, Sequence[QoSProfile]] = None,
    ) -> None:
        """Append one message.

        Parameters
        ----------
        topic : str
            Topic name (e.g. ``/joint_states``).
        msg : rclpy message
            Any rosidl-generated message instance.
        stamp_ns : int, optional
            Receive / log time, ns since the epoch (an ``rclpy.time.Time`` is accepted);
            default: now (``time.time_ns()``).
        qos : QoSProfile or sequence of QoSProfile, optional
            QoS the topic is offered with (one profile per publisher, as rosbag2 records
            them); recorded as ``offered_qos_profiles`` when the (topic, type) channel is
            first created. Default ``[QoSProfile(depth=10)]`` (reliable, volatile).

        Raises
        ------
        BagLogError
            ``log_closed`` after :meth:`close`; ``log_unwritable`` on an I/O error
            (disk full, ...); ``unknown_message_type`` when the type's definition is not
            installed.
        InvalidInputError
            When ``msg`` is not a ROS message or ``stamp_ns`` is negative.
        """
        type_name = message_type_name(msg)
        if stamp_ns is None:
            stamp = time.time_ns()
        elif hasattr(stamp_ns, "nanoseconds"):
            stamp = int(stamp_ns.nanoseconds)
        else:
            stamp = int(stamp_ns)
        if stamp < 0:
            raise InvalidInputError("stamp_ns", stamp_ns, "must be >= 0 ns")
        data = serialize_cdr(msg)
        with self._lock:
            if self._closed:
                raise BagLogError(self.file_path, "the run log is closed", code="log_closed")
            channel_id = self._channel(topic, type_name, qos)
            seq = self._sequence[channel_id] = self._sequence[channel_id] + 1
            self._writer.add_message(channel_id, stamp, stamp, seq, data)
            self.message_count += 1
            now = time.monotonic()
            if self._chunk_opened is None:
                self._chunk_opened = now
            if self._writer.pending_bytes >= self._chunk_size or (
                self._flush_interval is not None and now - self._chunk_opened >= self._flush_interval
            ):
                self._write_chunk_locked()

    def flush(self) -> None:
        """Write the open chunk now: everything written so far is in the file and in metadata.yaml."""
        with self._lock:
            if not self._closed:
                self._write_chunk_locked()

    def close(self) -> None:
        """Finalize: last chunk, ``rosbag2`` metadata record, summary, ``metadata.yaml``; sync.

        Idempotent. Raises :class:`BagLogError` (``log_unwritable``) on an I/O error.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._writer.write_chunk()
                info = bag_metadata(self._files())
                self._writer.add_metadata("rosbag2", {"serialized_metadata": metadata_text(info)})
                self._writer.close()
            except OSError as exc:
                raise BagLogError(self.file_path, f"cannot finalize the run log: {exc.strerror or exc}") from None
            finally:
                if not self._writer.closed:
                    try:
                        self._writer.close()
                    except OSError:
                        pass
            write_metadata_yaml(self.path, info)

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    @property
    def file_paths(self) -> List[Path]:
        """Every ``.mcap`` file of the bag so far, in split order."""
        return [self.path / name for name, _ in self._files()]

    def __enter__(self) -> BagLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BagLogger({str(self.file_path)!r}, messages={self.message_count}, closed={self._closed})"

    # ------------------------------------------------------------------ internals
    def _write_chunk_locked(self) -> None:
        self._chunk_opened = None
        try:
            written = self._writer.write_chunk()
        except OSError as exc:
            raise BagLogError(self.file_path, f"cannot write the run log: {exc.strerror or exc}") from None
        if written and self._max_file_chunks is not None:
            if len(self._writer.index.chunk_indexes) >= self._max_file_chunks:
                self._split_locked()
        if written:
            self._write_metadata()

    def _split_locked(self) -> None:
        """Close the current file (complete, with its summary) and continue in the next one."""
        try:
            self._writer.close()
            self._closed_files.append((self.file_path.name, self._writer.index))
            self.file_path = self.path / f"{self.path.name}_{len(self._closed_files)}.mcap"
            self._writer = LiveMcapWriter(self.file_path, "ros2", _LIBRARY)
        except OSError as exc:
            raise BagLogError(self.file_path, f"cannot split the run log: {exc.strerror or exc}") from None
        self._schemas.clear()  # every file carries its own schemas and channels
        self._channels.clear()

    def _files(self) -> list:
        return self._closed_files + [(self.file_path.name, self._writer.index)]

    def _write_metadata(self) -> None:
        write_metadata_yaml(self.path, bag_metadata(self._files()))

    def _channel(self, topic: str, type_name: str, qos) -> int:
        key = (topic, type_name)
        channel_id = self._channels.get(key)
        if channel_id is not None:
            return channel_id
        if type_name not in self._schemas:
            encoding, text = message_definition(type_name)
            self._schemas[type_name] = self._writer.add_schema(type_name, encoding, text.encode("utf-8"))
        if qos is None:
            profiles = [QoSProfile(depth=10)]
        elif isinstance(qos, QoSProfile):
            profiles = [qos]
        else:
            profiles = list(qos) or [QoSProfile(depth=10)]
        channel_id = self._writer.add_channel(
            topic,
            "cdr",
            self._schemas[type_name],
            {"offered_qos_profiles": qos_profiles_yaml(profiles), "topic_type_hash": type_description_hash(type_name)},
        )
        self._channels[key] = channel_id
        self._sequence[channel_id] = 0
        return channel_id
