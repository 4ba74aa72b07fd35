"""MCAP run logs in rosbag2's layout, and a reader for them (and for any rosbag2 MCAP file).

Writing
-------
:class:`BagLogger` records ROS messages the way ``ros2 bag record -s mcap`` (Jazzy) does,
so ``ros2 bag info``, ``ros2 bag play``, Foxglove and ``rosbags`` read the result::

    <directory>/<prefix>_<YYYY_MM_DD-HH_MM_SS>/
        <prefix>_<YYYY_MM_DD-HH_MM_SS>_0.mcap
        metadata.yaml                        (written by close())

Inside the ``.mcap`` file:

* header profile ``ros2``;
* one schema per message type, named ``pkg/msg/Type``, encoding ``ros2msg``, holding the
  full definition text: the type's ``.msg`` file followed, for every type it uses
  (recursively, each once, sorted by name), by a line of 80 ``=``, ``MSG: pkg/Type`` and
  that type's ``.msg`` file. The files are read from ``<prefix>/share/<pkg>/msg/`` of the
  installed packages (ament index). A type without a ``.msg`` file falls back to its
  ``.idl`` (encoding ``ros2idl``);
* one channel per (topic, type), message encoding ``cdr``, with metadata
  ``offered_qos_profiles`` (YAML list of QoS profiles, rosbag2 metadata version 9 style:
  ``history: keep_last``, ``reliability: reliable``, durations as ``sec``/``nsec``) and
  ``topic_type_hash`` (``RIHS01_...``);
* messages serialized with ``rclpy.serialization.serialize_message``, ``log_time`` and
  ``publish_time`` = the given stamp (ns since the epoch);
* small uncompressed chunks (:data:`DEFAULT_CHUNK_SIZE`), each written straight to the
  operating system when complete, and at least every ``flush_interval`` seconds: after a
  crash or ``kill -9`` every message of a completed chunk is on disk and
  :func:`read_bag` recovers it;
* at :meth:`BagLogger.close`: a ``rosbag2`` metadata record (key ``serialized_metadata``:
  the bag metadata YAML), the summary section (schemas, channels, statistics, chunk and
  metadata indexes) and ``metadata.yaml`` next to the file.

Reading
-------
:func:`read_bag` yields ``(topic, message, stamp_ns)`` with deserialized rclpy messages
from a bag folder or a single ``.mcap`` file; files without a summary (a crashed writer)
are scanned record by record up to the last complete chunk.

Example
-------
>>> from sensor_msgs.msg import JointState                      # doctest: +SKIP
>>> with BagLogger("/tmp/logs") as log:                         # doctest: +SKIP
...     log.write("/joint_states", JointState(), stamp_ns=1)
>>> for topic, msg, stamp_ns in read_bag(log.path):             # doctest: +SKIP
...     print(topic, type(msg).__name__, stamp_ns)
/joint_states JointState 1
"""

from __future__ import annotations

import functools
import importlib
import json
import logging
import os
import re
import struct
import sys
import threading
import time
from pathlib import Path
from typing import Dict, Iterable, Iterator, List, Optional, Sequence, Tuple

import yaml
from mcap.exceptions import McapError
from mcap.reader import SeekingReader
from mcap.records import Channel, Message, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rclpy.qos import QoSProfile
from rclpy.serialization import deserialize_message, serialize_message

from manip_planner import __version__
from manip_planner.exceptions import InvalidInputError, ManipPlannerError

__all__ = [
    "BagLogError",
    "BagLogger",
    "read_bag",
    "bag_topics",
    "message_definition",
    "type_description_hash",
    "qos_profiles_yaml",
    "serialize_cdr",
    "DEFAULT_CHUNK_SIZE",
]

_LOG = logging.getLogger(__name__)

#: Uncompressed chunk size, bytes: a completed chunk is on disk, the open one is lost on a crash.
DEFAULT_CHUNK_SIZE = 32 * 1024
#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9
#: rmw's "infinite" duration as rosbag2 writes it.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}
_DELIMITER = "=" * 80 + "\n"
_PRIMITIVES = frozenset(
    {
        "bool",
        "byte",
        "char",
        "float32",
        "float64",
        "int8",
        "uint8",
        "int16",
        "uint16",
        "int32",
        "uint32",
        "int64",
        "uint64",
        "string",
        "wstring",
    }
)
_TYPE_RE = re.compile(r"^([A-Za-z][A-Za-z0-9_]*)/(?:(msg|srv|action)/)?([A-Za-z][A-Za-z0-9_]*)$")
_FIELD_TYPE_RE = re.compile(r"\s*([A-Za-z0-9_/]+)(?:\[[^\]]*\])?\s")
_IDL_INCLUDE_RE = re.compile(r'^#include\s+["<]([A-Za-z0-9_/]+)\.idl[">]', re.MULTILINE)


class BagLogError(ManipPlannerError):
    """A run log cannot be written or a bag cannot be read.

    Parameters
    ----------
    path : str or Path
        The file or folder concerned.
    reason : str
        What went wrong.
    code : str, optional
        Machine-readable code: ``"log_unwritable"`` (default: folder or file cannot be
        created or written), ``"log_closed"`` (write after close), ``"bag_unreadable"``
        (not an MCAP bag / corrupt), ``"unknown_message_type"`` (type not installed).
    """

    code = "log_unwritable"

    def __init__(self, path, reason: str, code: Optional[str] = None):
        self.path = str(path)
        self.reason = reason
        if code is not None:
            self.code = code
        super().__init__(f"{self.path}: {reason}")


# ---------------------------------------------------------------------- type helpers
def _split_type(type_name: str) -> Tuple[str, str, str]:
    match = _TYPE_RE.match(type_name)
    if not match:
        raise BagLogError(type_name, "not a ROS interface type name (pkg/msg/Type)", code="unknown_message_type")
    pkg, ns, name = match.groups()
    return pkg, ns or "msg", name


def _share_dir(pkg: str) -> Optional[Path]:
    """``<prefix>/share/<pkg>`` via the ament index; the running venv is a fallback prefix.

    With the PyPI ROS 2 wheels the venv itself is the ament prefix, and scripts often run
    without ``AMENT_PREFIX_PATH`` set.
    """
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        return Path(get_package_share_directory(pkg))
    except (PackageNotFoundError, OSError, ValueError, LookupError):
        pass
    prefix = Path(sys.prefix)
    if (prefix / "share" / "ament_index" / "resource_index" / "packages" / pkg).is_file():
        return prefix / "share" / pkg
    return None


def _read_interface_file(type_name: str, ext: str) -> Optional[str]:
    pkg, ns, name = _split_type(type_name)
    share = _share_dir(pkg)
    if share is None:
        return None
    path = share / ns / f"{name}.{ext}"
    try:
        return path.read_text(encoding="utf-8")
    except OSError:
        return None


def _msg_dependencies(text: str, package: str) -> List[str]:
    deps = set()
    for line in text.splitlines():
        match = _FIELD_TYPE_RE.match(line + "\n")
        if not match:
            continue
        field_type = match.group(1)
        if field_type in _PRIMITIVES:
            continue
        deps.add(field_type if "/" in field_type else f"{package}/{field_type}")
    return sorted(deps)


@functools.cache
def message_definition(type_name: str) -> Tuple[str, str]:
    """Full definition text of a message type, as rosbag2 stores it in an MCAP schema.

    Parameters
    ----------
    type_name : str
        ``pkg/msg/Type`` (``pkg/Type`` accepted).

    Returns
    -------
    encoding : str
        ``"ros2msg"`` or, when the type has no installed ``.msg`` file, ``"ros2idl"``.
    text : str
        The root definition followed by each dependency (depth first, each once, sorted by
        name within a definition) after a delimiter line of 80 ``=`` and ``MSG: pkg/Type``.

    Raises
    ------
    BagLogError
        Code ``unknown_message_type`` when neither a ``.msg`` nor an ``.idl`` is installed.
    """
    root = _read_interface_file(type_name, "msg")
    if root is not None:
        seen = set()

        def expand(text: str, package: str, depth: int) -> str:
            if depth > 50:
                raise BagLogError(
                    type_name, "message definitions nest deeper than 50 levels", code="unknown_message_type"
                )
            out = text
            for dep in _msg_dependencies(text, package):
                if dep in seen:
                    continue
                seen.add(dep)
                dep_text = _read_interface_file(dep, "msg")
                if dep_text is None:
                    raise BagLogError(
                        type_name, f"definition of dependency {dep} is not installed", code="unknown_message_type"
                    )
                out += "\n" + _DELIMITER + f"MSG: {dep}\n" + expand(dep_text, dep.split("/")[0], depth + 1)
            return out

        return "ros2msg", expand(root, _split_type(type_name)[0], 0)
    idl = _read_interface_file(type_name, "idl")
    if idl is None:
        raise BagLogError(type_name, "no .msg or .idl definition installed (ament index)", code="unknown_message_type")
    seen = set()

    def expand_idl(label: str, text: str) -> str:
        out = _DELIMITER + f"IDL: {label}\n" + text
        for dep in sorted(set(_IDL_INCLUDE_RE.findall(text))):
            if dep in seen:
                continue
            seen.add(dep)
            dep_text = _read_interface_file(dep, "idl")
            if dep_text is not None:
                out += "\n" + expand_idl(dep, dep_text)
        return out

    return "ros2idl", expand_idl(type_name, idl)


@functools.cache
def type_description_hash(type_name: str) -> str:
    """The ``RIHS01_...`` type hash of ``pkg/msg/Type`` from its installed ``.json``, or ``""``."""
    pkg, ns, name = _split_type(type_name)
    share = _share_dir(pkg)
    if share is None:
        return ""
    try:
        data = json.loads((share / ns / f"{name}.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    full = f"{pkg}/{ns}/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def _message_type_name(msg) -> str:
    cls = type(msg)
    parts = cls.__module__.split(".")
    if (
        len(parts) < 2
        or parts[1] not in ("msg", "srv", "action")
        or not hasattr(cls, "get_fields_and_field_types")
        or not hasattr(type(cls), "_TYPE_SUPPORT")
    ):
        raise InvalidInputError("msg", cls.__name__, "not a ROS 2 message (rosidl generated class)")
    return f"{parts[0]}/{parts[1]}/{cls.__name__}"


@functools.cache
def _message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``.

    Uses ``rosidl_runtime_py.utilities.get_message`` where installed (a full ROS 2
    install); the PyPI wheels do not ship it, so otherwise the generated module
    ``pkg.msg`` is imported directly, which is what that function does.
    """
    pkg, ns, name = _split_type(type_name)
    try:
        from rosidl_runtime_py.utilities import get_message
    except ImportError:
        get_message = None
    if get_message is not None:
        try:
            return get_message(f"{pkg}/{ns}/{name}")
        except (ImportError, AttributeError, ValueError):
            pass
    try:
        module = importlib.import_module(f"{pkg}.{ns}")
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagLogError(
            type_name, "message type is not installed (cannot import its Python module)", code="unknown_message_type"
        ) from None


# ---------------------------------------------------------------------- CDR
_BASIC_SIZES = {
    "boolean": 1,
    "octet": 1,
    "char": 1,
    "int8": 1,
    "uint8": 1,
    "int16": 2,
    "uint16": 2,
    "int32": 4,
    "uint32": 4,
    "float": 4,
    "int64": 8,
    "uint64": 8,
    "double": 8,
}


class _CdrLayoutUnknown(Exception):
    """A field whose CDR layout is not computed here (wide strings, long double)."""


def _cdr_align(pos: int, size: int, pads: list) -> int:
    aligned = (pos + size - 1) // size * size
    if aligned > pos:
        pads.append((pos, aligned))
    return aligned


def _kinds(kind) -> set:
    """Names of the rosidl_parser definition classes a field type is an instance of."""
    return {cls.__name__ for cls in type(kind).__mro__}


def _cdr_walk_value(kind, value, pos: int, pads: list) -> int:
    kinds = _kinds(kind)
    if "BasicType" in kinds:
        size = _BASIC_SIZES.get(kind.typename)
        if size is None:
            raise _CdrLayoutUnknown(kind.typename)
        return _cdr_align(pos, size, pads) + size
    if "AbstractWString" in kinds:
        raise _CdrLayoutUnknown("wstring")
    if "AbstractString" in kinds:
        return _cdr_align(pos, 4, pads) + 4 + len(value.encode("utf-8")) + 1
    if "NamespacedType" in kinds:
        return _cdr_walk_message(value, pos, pads)
    if "Array" in kinds:
        return _cdr_walk_items(kind.value_type, value, kind.size, pos, pads)
    if "AbstractSequence" in kinds:
        pos = _cdr_align(pos, 4, pads) + 4
        return _cdr_walk_items(kind.value_type, value, len(value), pos, pads)
    raise _CdrLayoutUnknown(type(kind).__name__)


def _cdr_walk_items(kind, values, count: int, pos: int, pads: list) -> int:
    if count == 0:
        return pos
    if "BasicType" in _kinds(kind):
        size = _BASIC_SIZES.get(kind.typename)
        if size is None:
            raise _CdrLayoutUnknown(kind.typename)
        return _cdr_align(pos, size, pads) + count * size
    for value in values:
        pos = _cdr_walk_value(kind, value, pos, pads)
    return pos


def _cdr_walk_message(msg, pos: int, pads: list) -> int:
    cls = type(msg)
    if not cls.SLOT_TYPES:  # an empty structure carries one uint8 placeholder member
        return pos + 1
    for name, kind in zip(cls.get_fields_and_field_types(), cls.SLOT_TYPES):
        pos = _cdr_walk_value(kind, getattr(msg, name), pos, pads)
    return pos


def serialize_cdr(msg) -> bytes:
    """CDR bytes of ``msg`` as a middleware would put them on the wire.

    ``rclpy.serialization.serialize_message`` (Fast DDS) returns a buffer of the
    *estimated* size: the exact CDR data followed by uninitialized bytes, and with
    uninitialized alignment padding. Strict readers (``rosbags``) reject such records.
    This walks the message layout (CDR v1, alignment relative to the data after the
    4-byte encapsulation header), cuts the buffer to the exact length and zeroes the
    padding, so equal messages give equal bytes. Layouts not computed here (wide strings)
    are returned as serialized.
    """
    data = serialize_message(msg)
    if len(data) < 4 or data[:2] not in (b"\x00\x00", b"\x00\x01"):
        return data
    pads: list = []
    try:
        length = 4 + _cdr_walk_message(msg, 0, pads)
    except _CdrLayoutUnknown:
        return data
    if length > len(data):
        return data
    out = bytearray(data[:length])
    for start, end in pads:
        out[4 + start : 4 + end] = bytes(end - start)
    return bytes(out)


# ---------------------------------------------------------------------- QoS
def _duration_dict(duration) -> Dict[str, int]:
    ns = int(duration.nanoseconds)
    if ns <= 0:  # "unspecified": what the middleware reports as an offer is "infinite"
        return dict(_INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def _qos_dict(qos: QoSProfile) -> dict:
    def name(policy, default: str) -> str:
        text = policy.name.lower()
        return default if text == "system_default" else text

    return {
        "history": qos.history.name.lower(),
        "depth": int(qos.depth),
        "reliability": name(qos.reliability, "reliable"),
        "durability": name(qos.durability, "volatile"),
        "deadline": _duration_dict(qos.deadline),
        "lifespan": _duration_dict(qos.lifespan),
        "liveliness": name(qos.liveliness, "automatic"),
        "liveliness_lease_duration": _duration_dict(qos.liveliness_lease_duration),
        "avoid_ros_namespace_conventions": bool(qos.avoid_ros_namespace_conventions),
    }


def qos_profiles_yaml(profiles: Sequence[QoSProfile]) -> str:
    """The ``offered_qos_profiles`` channel metadata string (rosbag2 Jazzy format).

    Parameters
    ----------
    profiles : sequence of rclpy.qos.QoSProfile
        Offered profiles (one per publisher). System-default policies are written as
        the middleware's defaults (reliable, volatile, automatic) and unspecified
        durations as rmw's infinite duration, as a recorder sees them offered.

    Returns
    -------
    str
        A YAML block sequence of mappings, no trailing newline.
    """
    return yaml.safe_dump([_qos_dict(q) for q in profiles], default_flow_style=False, sort_keys=False).rstrip("\n")


# ---------------------------------------------------------------------- writer
class _DirectFile:
    """Write-only file without a user-space buffer: every write reaches the OS at once.

    The MCAP writer hands over whole records (a complete chunk with its indexes in one
    call), so after a crash the file ends at a record boundary or inside the record
    being written.
    """

    def __init__(self, path: Path):
        self._fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        self._pos = 0

    def write(self, data) -> int:
        view = memoryview(data)
        while view:
            written = os.write(self._fd, view)
            view = view[written:]
        self._pos += len(data)
        return len(data)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def seekable(self) -> bool:
        return False

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1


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
        A chunk is also closed when it is older than this, s (default 1.0), bounding what
        a crash can lose in time. ``None``: by size only.

    Attributes
    ----------
    path : Path
        The bag folder (pass it to :func:`read_bag`, ``ros2 bag info`` or ``ros2 bag play``).
    file_path : Path
        The ``.mcap`` file inside it.
    message_count : int
        Messages written so far.

    Raises
    ------
    BagLogError
        Code ``log_unwritable`` when the folder or file cannot be created.
    InvalidInputError
        For an empty ``name_prefix`` or one containing a path separator.

    Notes
    -----
    Thread-safe: :meth:`write` may be called from several executor threads. Use as a
    context manager, or call :meth:`close` (idempotent) to finalize the file.
    """

    def __init__(
        self,
        directory,
        name_prefix: str = "run",
        chunk_size: int = DEFAULT_CHUNK_SIZE,
        flush_interval: Optional[float] = 1.0,
    ):
        if not isinstance(name_prefix, str) or not name_prefix or "/" in name_prefix or "\\" in name_prefix:
            raise InvalidInputError("name_prefix", name_prefix, "must be a non-empty name without path separators")
        if int(chunk_size) <= 0:
            raise InvalidInputError("chunk_size", chunk_size, "must be > 0 bytes")
        if flush_interval is not None and not float(flush_interval) > 0.0:
            raise InvalidInputError("flush_interval", flush_interval, "must be > 0 s or None")
        self._lock = threading.Lock()
        self._flush_interval = None if flush_interval is None else float(flush_interval)
        parent = Path(directory)
        try:
            parent.mkdir(parents=True, exist_ok=True)
            stamp = time.strftime("%Y_%m_%d-%H_%M_%S")
            base = f"{name_prefix}_{stamp}"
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
            self._file = _DirectFile(self.file_path)
        except OSError as exc:
            raise BagLogError(parent, f"cannot create the run log: {exc.strerror or exc}") from None
        self._writer = Writer(self._file, chunk_size=int(chunk_size), compression=CompressionType.NONE)
        self._guard(lambda: self._writer.start(profile="ros2", library=f"manip_planner {__version__} bag_log"))
        self._schemas: Dict[str, int] = {}
        self._channels: Dict[Tuple[str, str], int] = {}
        self._topics: Dict[Tuple[str, str], dict] = {}
        self._sequence: Dict[int, int] = {}
        self._first_ns: Optional[int] = None
        self._last_ns: Optional[int] = None
        self._chunk_opened: Optional[float] = None
        self.message_count = 0
        self._closed = False

    # ------------------------------------------------------------------ writing
    def write(self, topic: str, msg, stamp_ns: Optional[int] = None, qos: Optional[QoSProfile] = None) -> None:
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
        qos : rclpy.qos.QoSProfile, optional
            QoS the topic is offered with; recorded as ``offered_qos_profiles`` when the
            (topic, type) channel is first created. Default ``QoSProfile(depth=10)``
            (reliable, volatile).

        Raises
        ------
        BagLogError
            ``log_closed`` after :meth:`close`; ``log_unwritable`` on an I/O error
            (disk full, ...); ``unknown_message_type`` when the type's definition is not
            installed.
        InvalidInputError
            When ``msg`` is not a ROS message or ``stamp_ns`` is negative.
        """
        type_name = _message_type_name(msg)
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
            self._guard(
                lambda: self._writer.add_message(
                    channel_id=channel_id, log_time=stamp, data=data, publish_time=stamp, sequence=seq
                )
            )
            self.message_count += 1
            self._topics[(topic, type_name)]["message_count"] += 1
            self._first_ns = stamp if self._first_ns is None else min(self._first_ns, stamp)
            self._last_ns = stamp if self._last_ns is None else max(self._last_ns, stamp)
            now = time.monotonic()
            if self._chunk_opened is None:
                self._chunk_opened = now
            elif self._flush_interval is not None and now - self._chunk_opened >= self._flush_interval:
                self._guard(self._writer.flush)
                self._chunk_opened = None

    def flush(self) -> None:
        """Close the open chunk now, so every message written so far survives a crash."""
        with self._lock:
            if not self._closed:
                self._guard(self._writer.flush)
                self._chunk_opened = None

    def close(self) -> None:
        """Finalize: rosbag2 metadata record, summary and indexes, footer, ``metadata.yaml``.

        Idempotent. Raises :class:`BagLogError` (``log_unwritable``) on an I/O error.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                info = self._bag_metadata()
                self._writer.add_metadata(
                    "rosbag2", {"serialized_metadata": yaml.safe_dump(info, default_flow_style=False, sort_keys=False)}
                )
                self._writer.finish()
            except OSError as exc:
                raise BagLogError(self.file_path, f"cannot finalize the run log: {exc.strerror or exc}") from None
            finally:
                self._file.close()
            meta = self.path / "metadata.yaml"
            tmp = self.path / "metadata.yaml.tmp"
            try:
                tmp.write_text(
                    yaml.safe_dump({"rosbag2_bagfile_information": info}, default_flow_style=False, sort_keys=False),
                    encoding="utf-8",
                )
                tmp.replace(meta)
            except OSError as exc:
                raise BagLogError(meta, f"cannot write metadata.yaml: {exc.strerror or exc}") from None

    @property
    def closed(self) -> bool:
        """True after :meth:`close`."""
        return self._closed

    def __enter__(self) -> BagLogger:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"BagLogger({str(self.file_path)!r}, messages={self.message_count}, closed={self._closed})"

    # ------------------------------------------------------------------ internals
    def _guard(self, action):
        try:
            return action()
        except OSError as exc:
            raise BagLogError(self.file_path, f"cannot write the run log: {exc.strerror or exc}") from None

    def _channel(self, topic: str, type_name: str, qos: Optional[QoSProfile]) -> int:
        key = (topic, type_name)
        channel_id = self._channels.get(key)
        if channel_id is not None:
            return channel_id
        if type_name not in self._schemas:
            encoding, text = message_definition(type_name)
            self._schemas[type_name] = self._guard(
                lambda: self._writer.register_schema(name=type_name, encoding=encoding, data=text.encode("utf-8"))
            )
        profile = qos if qos is not None else QoSProfile(depth=10)
        type_hash = type_description_hash(type_name)
        qos_yaml = qos_profiles_yaml([profile])
        channel_id = self._guard(
            lambda: self._writer.register_channel(
                topic=topic,
                message_encoding="cdr",
                schema_id=self._schemas[type_name],
                metadata={"offered_qos_profiles": qos_yaml, "topic_type_hash": type_hash},
            )
        )
        self._channels[key] = channel_id
        self._sequence[channel_id] = 0
        self._topics[key] = {"qos": [_qos_dict(profile)], "hash": type_hash, "message_count": 0}
        return channel_id

    def _bag_metadata(self) -> dict:
        start = self._first_ns or 0
        duration = (self._last_ns - self._first_ns) if self._first_ns is not None else 0
        topics = []
        for (topic, type_name), info in self._topics.items():
            topics.append(
                {
                    "topic_metadata": {
                        "name": topic,
                        "type": type_name,
                        "serialization_format": "cdr",
                        "offered_qos_profiles": info["qos"],
                        "type_description_hash": info["hash"],
                    },
                    "message_count": info["message_count"],
                }
            )
        return {
            "version": METADATA_VERSION,
            "storage_identifier": "mcap",
            "duration": {"nanoseconds": duration},
            "starting_time": {"nanoseconds_since_epoch": start},
            "message_count": self.message_count,
            "topics_with_message_count": topics,
            "compression_format": "",
            "compression_mode": "",
            "relative_file_paths": [self.file_path.name],
            "files": [
                {
                    "path": self.file_path.name,
                    "starting_time": {"nanoseconds_since_epoch": start},
                    "duration": {"nanoseconds": duration},
                    "message_count": self.message_count,
                }
            ],
            "custom_data": None,
            "ros_distro": os.environ.get("ROS_DISTRO", "jazzy") or "jazzy",
        }


# ---------------------------------------------------------------------- reader
def _bag_files(path: Path) -> List[Path]:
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


def _scan_records(fh, path: Path, recover: bool) -> Iterator[Tuple[Optional[Schema], Channel, Message]]:
    """Messages in file order by a sequential scan; stops at a truncated or corrupt tail."""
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
        _LOG.warning(
            "%s: stopped at a truncated or corrupt record (%s); messages before it were read", path, type(exc).__name__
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
    for file_path in _bag_files(root):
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
                cls = _message_class(schema.name)
                yield channel.topic, deserialize_message(message.data, cls), int(message.log_time)
        except OSError as exc:
            raise BagLogError(file_path, f"cannot read: {exc.strerror or exc}", code="bag_unreadable") from None


def bag_topics(path) -> Dict[str, Tuple[str, int]]:
    """Topics of a bag: ``{topic: (type, message_count)}`` (scans files without summary)."""
    counts: Dict[str, Tuple[str, int]] = {}
    for file_path in _bag_files(Path(path)):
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
            for schema, channel, _ in _scan_records(fh, file_path, True):
                prev = counts.get(channel.topic, (schema.name if schema else "", 0))
                counts[channel.topic] = (prev[0], prev[1] + 1)
    return counts
