"""Exact CDR bytes of a message (what a middleware puts on the wire)."""

from __future__ import annotations

from rclpy.serialization import serialize_message

__all__ = ["serialize_cdr"]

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
