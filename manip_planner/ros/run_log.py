"""The planner node's run log: one rosbag2 MCAP bag per node run, safe to replay, current after every plan.

What is recorded, and how (see :class:`RunLog`):

* every plan's inputs and outputs, written as one group and then flushed: the chunk goes
  to disk with a new MCAP summary and ``metadata.yaml`` is rewritten atomically, so a
  ``kill -9`` loses no completed plan and the bag opens in ``rosbags``, ``mcap`` and
  ``ros2 bag`` as it is (:mod:`manip_planner.ros.bag.writer`);
* each topic with the QoS its publishers offer (``get_publishers_info_by_topic`` on the
  node's graph, as ``ros2 bag record`` does), not the QoS of the node's subscription;
  topics without a publisher (those the node only logs) with the profile given;
* controller command topics (``trajectory_msgs/JointTrajectory`` published outside the
  node's private namespace) under :data:`LOG_PREFIX` + the topic, e.g.
  ``/manip_planner/log/joint_trajectory_controller/joint_trajectory``: a plain
  ``ros2 bag play`` of a run log publishes nothing a controller listens to; remap to
  replay deliberately (``--remap /manip_planner/log/<topic>:=<topic>``);
* service calls: the node's own services (not the parameter services) get Jazzy's
  service introspection (``ServiceIntrospectionState.CONTENTS``, rclpy's
  ``Service.configure_introspection``), so ``ros2 service echo`` and ``ros2 bag record
  --all-services`` see every request and response on ``<service>/_service_event``. The
  run log itself keeps recording a service plan's inputs and result on
  ``<service>/start``, ``<service>/goal`` and ``<service>/trajectory`` (what replay reads,
  including the joint state the plan used, which the request does not carry): a bag
  holding a ``_service_event`` channel with rosbag2's schema text (``SRV:`` section)
  cannot be opened at all by ``rosbags`` 0.11 (``AnyReader``: "Could not parse"), so the
  events go into the bag only when asked for (``record_service_events=True``).
"""

from __future__ import annotations

import threading
from typing import Callable, Optional

import yaml
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import String

from manip_planner.ros.bag.qos import offered_qos_profiles

__all__ = ["LOG_PREFIX", "COMMAND_TYPES", "RunLog", "QuietWrites", "log_topic_name"]

#: Prefix of the recorded name of a controller command topic.
LOG_PREFIX = "/manip_planner/log"
#: Message types that command an arm when published on a controller's topic.
COMMAND_TYPES = frozenset({"trajectory_msgs/msg/JointTrajectory", "trajectory_msgs/msg/MultiDOFJointTrajectory"})

_RELIABLE = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=10,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)


def _type_name(msg) -> str:
    cls = type(msg)
    parts = cls.__module__.split(".")
    return f"{parts[0]}/{parts[1]}/{cls.__name__}" if len(parts) >= 2 else cls.__name__


def log_topic_name(topic: str, type_name: str, private_namespace: str) -> str:
    """The name under which ``topic`` is recorded.

    Parameters
    ----------
    topic : str
        Fully qualified topic name.
    type_name : str
        ``pkg/msg/Type`` of its messages.
    private_namespace : str
        The node's fully qualified name (``/ns/node``); topics under it are never commands.

    Returns
    -------
    str
        :data:`LOG_PREFIX` + ``topic`` for a command type outside the private namespace,
        else ``topic``.
    """
    if type_name in COMMAND_TYPES and not topic.startswith(private_namespace.rstrip("/") + "/"):
        if not topic.startswith(LOG_PREFIX + "/"):
            return LOG_PREFIX + topic
    return topic


class RunLog:
    """The node's MCAP log: opened lazily, thread-safe, errors reported once per directory.

    Parameters
    ----------
    node : rclpy.node.Node
        The planner node. Read: ``node.settings.log_directory``, ``node.settings.values``
        (recorded on ``node.settings_topic`` when a bag opens and on every change),
        ``node.get_name()`` (bag name prefix), its graph (offered QoS) and its services
        (introspection).
    record_service_events : bool
        Also record the ``<service>/_service_event`` topics of the node's services in the
        bag, as ``ros2 bag record --all-services`` does (default False, see the module
        docstring).

    Attributes
    ----------
    error : str or None
        Why logging is disabled (the directory cannot be written), else None.
    """

    def __init__(self, node, record_service_events: bool = False):
        self._node = node
        self._record_service_events = bool(record_service_events)
        self._lock = threading.Lock()
        self._logger = None
        self._directory: Optional[str] = None
        self._failed_for: Optional[str] = None
        self._closed = False
        self._qos_cache: dict = {}
        self._services: dict = {}
        self.error: Optional[str] = None
        self.attach_services()

    # ------------------------------------------------------------------ services
    def attach_services(self) -> None:
        """Introspect every service the node offers (except ROS's parameter services).

        Called at construction and before each write; call :meth:`record_service` right
        after creating a service later to cover its first call too. A service whose
        introspection cannot be configured is logged and skipped.
        """
        for service in list(getattr(self._node, "services", [])):
            try:
                name = service.service_name  # resolved (the srv_name attribute keeps "~/...")
            except Exception:  # noqa: BLE001 - a destroyed service
                continue
            srv_type = getattr(service, "srv_type", None)
            if not name or srv_type is None or name in self._services:
                continue
            # ROS's own parameter, type-description and lifecycle services (introspecting the
            # lifecycle state machine's services crashes rclpy)
            if srv_type.__module__.split(".")[0] in ("rcl_interfaces", "type_description_interfaces", "lifecycle_msgs"):
                continue
            self.record_service(service)

    def record_service(self, service) -> None:
        """Enable introspection (``CONTENTS``) on ``service``; record its events if configured so."""
        from rclpy.qos import qos_profile_services_default
        from rclpy.service_introspection import ServiceIntrospectionState

        name = service.service_name
        if name in self._services:
            return
        try:
            service.configure_introspection(
                self._node.get_clock(), qos_profile_services_default, ServiceIntrospectionState.CONTENTS
            )
            sub = True
            if self._record_service_events:
                topic = name.rstrip("/") + "/_service_event"
                sub = self._node.create_subscription(
                    service.srv_type.Event, topic, lambda msg, t=topic: self._on_service_event(t, msg), _RELIABLE
                )
        except Exception as exc:  # noqa: BLE001 - introspection is optional; planning is not
            self._services[name] = None
            self._node.get_logger().warn(f"service calls of {name} are not logged: {type(exc).__name__}: {exc}")
            return
        self._services[name] = sub

    def _on_service_event(self, topic: str, msg) -> None:
        self.write_many([(topic, msg, self._node.get_clock().now().nanoseconds)])

    # ------------------------------------------------------------------ bag
    def _open(self, directory: str) -> bool:
        if self._logger is not None and self._directory == directory:
            return True
        self._close_locked()
        self._directory = directory
        if not directory:
            return False
        if self._failed_for == directory:
            return False
        try:
            from manip_planner.ros.bag.writer import BagLogger

            self._logger = BagLogger(directory, self._node.get_name())
        except Exception as exc:  # noqa: BLE001 - any failure disables logging, never planning
            self._report(directory, exc)
            return False
        self.error = None
        self._qos_cache.clear()
        self._write_settings_locked()
        return True

    def _report(self, directory: str, exc: Exception) -> None:
        self._failed_for = directory
        self._logger = None
        self.error = (
            f"log_directory={directory!r} cannot be written ({type(exc).__name__}: {exc}); "
            f"planning continues without run logs"
        )
        self._node.get_logger().error(f"[log_unwritable] {self.error}")

    def _write_settings_locked(self) -> None:
        text = yaml.safe_dump(self._node.settings.values, sort_keys=True)
        self._write_locked(self._node.settings_topic, String(data=text), None)

    def _offered_qos(self, topic: str, fallback):
        profiles = self._qos_cache.get(topic)
        if profiles is None:
            profiles = offered_qos_profiles(self._node, topic) or [fallback or _RELIABLE]
            self._qos_cache[topic] = profiles
        return profiles

    def _write_locked(self, topic: str, msg, stamp_ns: Optional[int], qos=None) -> None:
        if self._logger is None:
            return
        try:
            name = log_topic_name(topic, _type_name(msg), self._node.get_fully_qualified_name())
            self._logger.write(name, msg, stamp_ns=stamp_ns, qos=self._offered_qos(topic, qos))
        except Exception as exc:  # noqa: BLE001
            directory = self._directory or ""
            try:
                self._logger.close()
            except Exception:  # noqa: BLE001
                pass
            self._report(directory, exc)

    def write_many(self, items, wait: Optional[Callable[[], None]] = None) -> None:
        """Write ``(topic, msg, stamp_ns[, qos])`` items as one group, then flush.

        ``qos`` is used only when the topic has no publisher in the graph. Flushing after
        every plan puts it on disk with a current summary and ``metadata.yaml``: a
        ``kill -9`` loses nothing that was logged before it. ``wait`` (optional) is called
        before each item: the node's writers yield to a service request between messages
        (serializing one is pure Python holding the GIL, ~2 ms for a 201-point trajectory).
        """
        self.attach_services()
        with self._lock:
            if self._closed or not self._open(self._node.settings.log_directory):
                return
            for item in items:
                if wait is not None:
                    wait()
                self._write_locked(*item)
            if self._logger is not None:
                try:
                    self._logger.flush()
                except Exception as exc:  # noqa: BLE001
                    self._report(self._directory or "", exc)

    def settings_changed(self) -> None:
        """Record the new settings (and switch directory if it changed)."""
        with self._lock:
            if self._closed:
                return
            directory = self._node.settings.log_directory
            if directory != self._directory:
                self._close_locked()
                self._failed_for = None if directory != self._failed_for else self._failed_for
                self._open(directory)
            elif self._logger is not None:
                self._write_settings_locked()
            if self._logger is not None:
                try:
                    self._logger.flush()
                except Exception as exc:  # noqa: BLE001
                    self._report(self._directory or "", exc)

    @property
    def path(self) -> Optional[str]:
        """The bag folder being written, or None."""
        logger = self._logger
        return None if logger is None else str(logger.path)

    def _close_locked(self) -> None:
        if self._logger is not None:
            try:
                self._logger.close()
            except Exception as exc:  # noqa: BLE001
                self._node.get_logger().error(f"closing the run log failed: {exc}")
        self._logger = None

    def close(self) -> None:
        """Finalize the bag; later writes are ignored."""
        with self._lock:
            self._close_locked()
            self._closed = True


class QuietWrites:
    """The writes of a :class:`RunLog` that wait for ``wait_quiet()`` before each message.

    Given to writers in threads of their own (the execution records) so that they yield
    to a service request as the node's reports do.
    """

    def __init__(self, run_log: RunLog, wait_quiet: Callable[[], None]):
        self._run_log = run_log
        self._wait_quiet = wait_quiet

    def write_many(self, items) -> None:
        """:meth:`RunLog.write_many` of ``items``, waiting before each one."""
        self._run_log.write_many(items, wait=self._wait_quiet)
