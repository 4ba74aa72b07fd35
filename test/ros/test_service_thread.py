"""ServiceThread: a service answered in a thread of its own, each after-send call run exactly once."""

from __future__ import annotations

import threading
import time

import rclpy
from rclpy.executors import SingleThreadedExecutor
from std_srvs.srv import Trigger

from manip_planner.ros.service_thread import ServiceThread


def _wait(predicate, timeout: float) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.01)
    return False


def test_requests_are_answered_in_the_service_thread_then_the_after_send_calls_run(rclpy_context):
    owner = rclpy.create_node("owner", namespace="/arm", context=rclpy_context)
    client_node = rclpy.create_node("client", context=rclpy_context)
    events = []

    def callback(request, response):
        events.append(("callback", threading.current_thread().name))
        server.after_send(lambda: events.append(("after_send", threading.current_thread().name)))
        response.success, response.message = True, "planned"
        return response

    server = ServiceThread(owner, Trigger, "/arm/owner/plan", callback, "plan")
    client = client_node.create_client(Trigger, "/arm/owner/plan")
    executor = SingleThreadedExecutor(context=rclpy_context)
    executor.add_node(client_node)  # the owner is not spun: the service does not need its executor
    try:
        assert server.node_path == "/arm/_owner_plan"
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(Trigger.Request())
        executor.spin_until_future_complete(future, timeout_sec=10.0)
        assert future.done() and future.result().message == "planned"
        assert _wait(lambda: len(events) == 2, 5.0), events
        assert events == [("callback", "owner_plan"), ("after_send", "owner_plan")]
    finally:
        server.destroy()
        executor.shutdown()
        client_node.destroy_node()
        owner.destroy_node()


def test_after_send_calls_left_when_the_executor_stops_run_on_destroy(rclpy_context):
    owner = rclpy.create_node("owner", context=rclpy_context)
    server = ServiceThread(owner, Trigger, "/owner/plan", lambda request, response: response, "plan")
    calls = []
    try:
        server._executor.shutdown()  # stopped before the call below could run in it
        server.after_send(calls.append, "answered")
    finally:
        server.destroy()
        owner.destroy_node()
    assert calls == ["answered"]  # exactly once
