"""Former single-module home of the bag code; kept so that existing imports keep working.

The code lives in :mod:`manip_planner.ros.bag`, split by concern (schema, CDR, QoS, MCAP
file, metadata, writer, reader, reindex). Import from there.
"""

from manip_planner.ros.bag import (  # noqa: F401
    DEFAULT_CHUNK_SIZE,
    BagLogError,
    BagLogger,
    bag_topics,
    message_definition,
    qos_profiles_yaml,
    read_bag,
    serialize_cdr,
    type_description_hash,
)
from manip_planner.ros.bag.metadata import METADATA_VERSION  # noqa: F401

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
