"""Interface types: names, rosbag2 schema text (message definitions), type hashes, classes.

A schema is stored the way rosbag2 (Jazzy) stores it in an MCAP file: encoding
``ros2msg``, the type's ``.msg`` file followed, for every type it uses (recursively,
each once, sorted by name), by a line of 80 ``=``, ``MSG: pkg/Type`` and that type's
``.msg`` file, read from ``<prefix>/share/<pkg>/msg/`` of the installed packages
(ament index). A type without a ``.msg`` file falls back to its ``.idl`` (``ros2idl``).
"""

from __future__ import annotations

import functools
import importlib
import json
import re
import sys
from pathlib import Path
from typing import List, Optional, Tuple

from manip_planner.exceptions import InvalidInputError
from manip_planner.ros.bag.errors import BagLogError

__all__ = ["message_definition", "type_description_hash", "message_type_name", "message_class", "split_type"]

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


def split_type(type_name: str) -> Tuple[str, str, str]:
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
    pkg, ns, name = split_type(type_name)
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


_SERVICE_SUFFIXES = ("_Event", "_Request", "_Response")


def _service_base(ns: str, name: str) -> Optional[str]:
    """``Svc`` for ``srv`` member types ``Svc_Event`` / ``Svc_Request`` / ``Svc_Response``, else None."""
    if ns != "srv":
        return None
    for suffix in _SERVICE_SUFFIXES:
        if name.endswith(suffix) and len(name) > len(suffix):
            return name[: -len(suffix)]
    return None


def _expand_msg(type_name: str, text: str, package: str, seen: set, depth: int) -> str:
    """``text`` followed by each dependency not in ``seen`` (recursively, depth first, sorted by name)."""
    if depth > 50:
        raise BagLogError(type_name, "message definitions nest deeper than 50 levels", code="unknown_message_type")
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
        out += (
            "\n" + _DELIMITER + f"MSG: {dep}\n" + _expand_msg(type_name, dep_text, dep.split("/")[0], seen, depth + 1)
        )
    return out


def _service_event_definition(pkg: str, service: str) -> Tuple[str, str]:
    """rosbag2's schema text of a service event type: the ``.srv`` file after ``SRV: pkg/srv/Svc``,
    then every message it uses, as for a message."""
    label = f"{pkg}/srv/{service}"
    text = _read_interface_file(label, "srv")
    if text is None:
        raise BagLogError(label, "no .srv definition installed (ament index)", code="unknown_message_type")
    body = _expand_msg(label, text, pkg, set(), 0)
    return "ros2msg", _DELIMITER + f"SRV: {label}\n" + body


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
    pkg, ns, name = split_type(type_name)
    service = _service_base(ns, name)
    if service is not None and name.endswith("_Event"):
        return _service_event_definition(pkg, service)
    root = _read_interface_file(type_name, "msg")
    if root is not None:
        return "ros2msg", _expand_msg(type_name, root, pkg, set(), 0)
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
    pkg, ns, name = split_type(type_name)
    share = _share_dir(pkg)
    if share is None:
        return ""
    base = _service_base(ns, name) or name
    try:
        data = json.loads((share / ns / f"{base}.json").read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return ""
    full = f"{pkg}/{ns}/{name}"
    for entry in data.get("type_hashes", []):
        if entry.get("type_name") == full:
            return str(entry.get("hash_string", ""))
    return ""


def message_type_name(msg) -> str:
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
def message_class(type_name: str):
    """The rclpy message class of ``pkg/msg/Type``.

    Uses ``rosidl_runtime_py.utilities.get_message`` where installed (a full ROS 2
    install); the PyPI wheels do not ship it, so otherwise the generated module
    ``pkg.msg`` is imported directly, which is what that function does.
    """
    pkg, ns, name = split_type(type_name)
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
        service = _service_base(ns, name)
        if service is not None and not hasattr(module, name):  # Svc_Event is Svc.Event
            return getattr(getattr(module, service), name[len(service) + 1 :])
        return getattr(module, name)
    except (ImportError, AttributeError):
        raise BagLogError(
            type_name, "message type is not installed (cannot import its Python module)", code="unknown_message_type"
        ) from None
