"""QoS profiles as rosbag2 (Jazzy, metadata version 9) records them."""

from __future__ import annotations

from typing import Dict, List, Sequence

import yaml
from rclpy.qos import QoSProfile

__all__ = ["qos_profiles_yaml", "qos_dict", "offered_qos_profiles"]

#: rmw's "infinite" duration as rosbag2 writes it.
_INFINITE = {"sec": 9223372036, "nsec": 854775807}


def _duration_dict(duration) -> Dict[str, int]:
    ns = int(duration.nanoseconds)
    if ns <= 0:  # "unspecified": what the middleware reports as an offer is "infinite"
        return dict(_INFINITE)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def qos_dict(qos: QoSProfile) -> dict:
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
    return yaml.safe_dump([qos_dict(q) for q in profiles], default_flow_style=False, sort_keys=False).rstrip("\n")


def offered_qos_profiles(node, topic: str) -> List[QoSProfile]:
    """QoS profiles offered by the publishers of ``topic``, as seen in ``node``'s graph.

    What ``ros2 bag record`` records as ``offered_qos_profiles``: one profile per
    publisher (``rclpy.node.Node.get_publishers_info_by_topic``); for remote publishers
    the middleware reports history ``unknown`` and depth 0, recorded as reported. Empty
    when the topic has no publisher or the graph cannot be queried.

    Parameters
    ----------
    node : rclpy.node.Node
    topic : str
        Fully qualified topic name.
    """
    try:
        infos = node.get_publishers_info_by_topic(topic)
    except Exception:  # noqa: BLE001 - a graph query failure only loses the QoS detail
        return []
    return [info.qos_profile for info in infos]
