"""rosbag2's ``metadata.yaml`` (version 9, Jazzy): built from an MCAP file's index, written atomically."""

from __future__ import annotations

import copy
import functools
import os
from pathlib import Path
from typing import List, Sequence

import yaml

from manip_planner.ros.bag.errors import BagLogError
from manip_planner.ros.bag.mcap_file import IndexState

__all__ = ["METADATA_VERSION", "bag_metadata", "metadata_text", "write_metadata_yaml"]

#: rosbag2 metadata version written (Jazzy).
METADATA_VERSION = 9


#: libyaml's dumper and loader where PyYAML has them (metadata.yaml is rewritten after every chunk).
_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)


@functools.lru_cache(maxsize=256)
def _parse_qos(text: str) -> tuple:
    try:
        profiles = yaml.load(text, Loader=_LOADER) if text else []
    except yaml.YAMLError:
        return ()
    return tuple(profiles) if isinstance(profiles, list) else ()


def _qos_list(channel) -> list:
    return copy.deepcopy(list(_parse_qos(channel.metadata.get("offered_qos_profiles", ""))))


def bag_metadata(files: Sequence[tuple[str, IndexState]]) -> dict:
    """The ``rosbag2_bagfile_information`` mapping of a bag.

    Parameters
    ----------
    files : sequence of (file name, IndexState)
        The bag's ``.mcap`` files in split order with what their summaries list. A topic
        is listed once per (name, type, offered QoS, type hash), with its message count
        summed over the files.

    Returns
    -------
    dict
        Keys as rosbag2 writes them (version, storage_identifier, duration,
        starting_time, message_count, topics_with_message_count, compression_format,
        compression_mode, relative_file_paths, files, custom_data, ros_distro).
    """
    topics: dict = {}
    file_entries: List[dict] = []
    starts, ends, total = [], [], 0
    for name, index in files:
        for channel_id, channel in index.channels.items():
            schema = index.schemas.get(channel.schema_id)
            type_name = schema.name if schema is not None else ""
            qos_text = channel.metadata.get("offered_qos_profiles", "")
            key = (channel.topic, type_name, qos_text, channel.metadata.get("topic_type_hash", ""))
            entry = topics.get(key)
            if entry is None:
                entry = topics[key] = {
                    "topic_metadata": {
                        "name": channel.topic,
                        "type": type_name,
                        "serialization_format": channel.message_encoding,
                        "offered_qos_profiles": _qos_list(channel),
                        "type_description_hash": key[3],
                    },
                    "message_count": 0,
                }
            entry["message_count"] += int(index.channel_message_counts.get(channel_id, 0))
        start = index.start_time if index.message_count else 0
        duration = index.end_time - index.start_time if index.message_count else 0
        if index.message_count:
            starts.append(index.start_time)
            ends.append(index.end_time)
        total += index.message_count
        file_entries.append(
            {
                "path": name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": index.message_count,
            }
        )
    start = min(starts) if starts else 0
    return {
        "version": METADATA_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": (max(ends) - start) if ends else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": list(topics.values()),
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [name for name, _ in files],
        "files": file_entries,
        "custom_data": None,
        "ros_distro": os.environ.get("ROS_DISTRO", "jazzy") or "jazzy",
    }


def metadata_text(info: dict) -> str:
    """The YAML text of a metadata mapping (also stored in the MCAP ``rosbag2`` metadata record)."""
    return yaml.dump(info, Dumper=_DUMPER, default_flow_style=False, sort_keys=False)


def write_metadata_yaml(folder: Path, info: dict) -> Path:
    """Write ``<folder>/metadata.yaml`` atomically (temporary file, then rename).

    Raises :class:`BagLogError` (``log_unwritable``) on an I/O error.
    """
    path = Path(folder) / "metadata.yaml"
    tmp = path.with_name("metadata.yaml.tmp")
    try:
        tmp.write_text(metadata_text({"rosbag2_bagfile_information": info}), encoding="utf-8")
        os.replace(tmp, path)
    except OSError as exc:
        raise BagLogError(path, f"cannot write metadata.yaml: {exc.strerror or exc}") from None
    return path
