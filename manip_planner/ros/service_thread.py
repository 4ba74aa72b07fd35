"""A ROS service answered in a thread of its own: a hidden node and its own executor.

The planner node's ``~/plan`` service is served here (:class:`ServiceThread`) rather than by
the node's executor: a request is taken, planned (the thread blocks on the planning worker,
without the GIL) and answered in this one thread. The node's executor, busy with goal floods
and joint states, is not on the request's path, and no hand-over between threads is either
(each costs a wake-up, several ms on a loaded CPU).
"""

from __future__ import annotations

import threading
from typing import Callable

import rclpy
from rclpy.executors import ExternalShutdownException, ShutdownException, SingleThreadedExecutor

__all__ = ["ServiceThread"]

#: How long :meth:`ServiceThread.destroy` waits for a request being answered, s.
DESTROY_WAIT_S = 0.5


class ServiceThread:
    """``srv_type`` served under the fully qualified ``name`` by ``callback`` in a thread of its own.

    Parameters
    ----------
    owner : rclpy.node.Node
        The node the service belongs to: the hidden node ``_<owner name>_<suffix>`` is created
        in its namespace and context, without the command line's arguments (remapping rules
        such as ``__node:=`` apply to the owner only; ``name`` is resolved already).
    srv_type : type
        The service type.
    name : str
        Fully qualified service name (e.g. ``owner.resolve_service_name("~/plan")``).
    callback : callable
        ``callback(request, response) -> response``, called in the thread; it may block.
    suffix : str
        Of the hidden node's name.

    Attributes
    ----------
    node : rclpy.node.Node
        The hidden node serving ``service``.
    service : rclpy.service.Service
    """

    def __init__(self, owner, srv_type, name: str, callback: Callable, suffix: str = "service"):
        self._owner = owner
        self._lock = threading.Lock()
        self._pending: list = []  # after_send calls not run yet
        self.node = rclpy.create_node(
            f"_{owner.get_name()}_{suffix}",
            namespace=owner.get_namespace(),
            context=owner.context,
            use_global_arguments=False,
            start_parameter_services=False,
        )
        self.service = self.node.create_service(srv_type, name, callback)
        self._executor = SingleThreadedExecutor(context=owner.context)
        self._executor.add_node(self.node)
        self._thread = threading.Thread(target=self._spin, name=f"{owner.get_name()}_{suffix}", daemon=True)
        self._thread.start()

    @property
    def node_path(self) -> str:
        """The hidden node's fully qualified name."""
        return self.node.get_fully_qualified_name()

    def after_send(self, function: Callable, *args) -> None:
        """Run ``function(*args)`` in the thread after the response being returned has been sent
        (the executor sends it when the callback returns, then runs the tasks created meanwhile).

        Each call runs exactly once: if the executor stops first, :meth:`destroy` runs it.
        """
        entry = (function, args)
        with self._lock:
            self._pending.append(entry)

        def run():
            if self._take(entry):
                function(*args)

        try:
            self._executor.create_task(run)
        except Exception:  # noqa: BLE001 - the executor was shut down meanwhile: nothing will be sent
            run()

    def _take(self, entry) -> bool:
        with self._lock:
            if not any(e is entry for e in self._pending):
                return False
            self._pending = [e for e in self._pending if e is not entry]
            return True

    def _spin(self) -> None:
        try:
            self._executor.spin()
        except (ExternalShutdownException, ShutdownException, KeyboardInterrupt):
            pass
        except Exception as exc:  # noqa: BLE001 - e.g. a response to a service destroyed at shutdown
            self._owner.get_logger().warn(f"{self.service.service_name} thread ended: {type(exc).__name__}: {exc}")

    def destroy(self) -> None:
        """Stop serving: the executor stops (a request being answered gets :data:`DESTROY_WAIT_S`
        to finish), then the service and the hidden node are destroyed."""
        self._executor.shutdown(timeout_sec=DESTROY_WAIT_S)
        if threading.current_thread() is not self._thread:
            self._thread.join(timeout=DESTROY_WAIT_S)
        self.node.destroy_service(self.service)
        self.node.destroy_node()
        with self._lock:
            pending, self._pending = self._pending, []
        for function, args in pending:  # e.g. a request answered after the executor stopped
            function(*args)
