"""rosbag2-layout MCAP bags: writing run logs, reading any rosbag2 bag, repairing a crashed one.

Modules, by concern:

========================  ================================================================
``schema``                interface type names, rosbag2 schema text, RIHS01 type hashes,
                          message classes
``cdr``                   exact CDR bytes of a message
``qos``                   offered QoS profiles as rosbag2 records them (and from the graph)
``mcap_file``             an MCAP file that is complete and indexed after every chunk
``metadata``              ``metadata.yaml`` (rosbag2 version 9), written atomically
``writer``                :class:`BagLogger`: the run-log writer
``reader``                :func:`read_bag`, :func:`bag_topics`, unsupported-storage checks
``sqlite_reader``         sqlite3 (``.db3``) bags through ``rosbags``, when installed
``reindex``               :func:`reindex_bag`: summary and metadata of a bag whose writer died
========================  ================================================================

Example
-------
>>> from sensor_msgs.msg import JointState                      # doctest: +SKIP
>>> with BagLogger("/tmp/logs") as log:                         # doctest: +SKIP
...     log.write("/joint_states", JointState(), stamp_ns=1)
>>> for topic, msg, stamp_ns in read_bag(log.path):             # doctest: +SKIP
...     print(topic, type(msg).__name__, stamp_ns)
/joint_states JointState 1
"""

from manip_planner.ros.bag.cdr import serialize_cdr
from manip_planner.ros.bag.errors import BagLogError
from manip_planner.ros.bag.qos import offered_qos_profiles, qos_profiles_yaml
from manip_planner.ros.bag.reader import bag_topics, check_storage, read_bag
from manip_planner.ros.bag.reindex import reindex_bag
from manip_planner.ros.bag.schema import message_definition, type_description_hash
from manip_planner.ros.bag.writer import DEFAULT_CHUNK_SIZE, BagLogger

__all__ = [
    "BagLogError",
    "BagLogger",
    "read_bag",
    "bag_topics",
    "check_storage",
    "reindex_bag",
    "message_definition",
    "type_description_hash",
    "qos_profiles_yaml",
    "offered_qos_profiles",
    "serialize_cdr",
    "DEFAULT_CHUNK_SIZE",
]
