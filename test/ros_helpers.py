"""Helpers for tests that talk to the graph's nodes over real DDS.

    with spinning_node("my_test") as node:        # an rclpy node of the test process
        client = node.create_client(Reset, "/simulator/reset")
        response = call_service(client, Reset.Request(...), timeout=30)
        assert wait_for(lambda: received, timeout=30), "nothing received"

The node has a Context of its own (so a test never depends on, or disturbs, rclpy's global
one) and its executor spins in a background thread: the test's own thread stays free to
publish, call services and wait for conditions while callbacks keep being served, as in the
nodes under test. Callbacks run in that thread: guard what they share with the test by a lock,
or keep to single appends and lookups.

Waits are for conditions, with generous timeouts, never fixed sleeps: the machine is shared,
and a loaded machine must make a test slower, not make it fail.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any, TypeVar

import rclpy
from rclpy.client import Client
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

T = TypeVar("T")


@contextmanager
def spinning_node(name: str) -> Iterator[Node]:
    """A node in a Context of its own, spun by an executor in a daemon thread until the end of
    the block; then the executor, the node and the context are shut down, in that order."""
    context = rclpy.Context()
    rclpy.init(context=context)
    node = Node(name, context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    thread = threading.Thread(target=executor.spin, name=f"{name}-executor", daemon=True)
    thread.start()
    try:
        yield node
    finally:
        executor.shutdown()
        thread.join(timeout=10)
        node.destroy_node()
        rclpy.shutdown(context=context)


def wait_for(predicate: Callable[[], T], timeout: float, interval: float = 0.002) -> T | None:
    """Poll predicate() until it returns something truthy, and return that; None after timeout s.

    Returning the value lets a test wait for and take a thing at once:
    `event = wait_for(lambda: events.get(key), 30)`.
    """
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() > deadline:
            return None
        time.sleep(interval)


def call_service(client: Client, request: Any, timeout: float) -> Any:
    """The response of a service call, waiting up to timeout s for the server, then for the answer.

    Raises:
        TimeoutError: the service did not appear or did not answer in time.
    """
    if not client.wait_for_service(timeout_sec=timeout):
        raise TimeoutError(f"service {client.srv_name} is not available after {timeout} s")
    future = client.call_async(request)
    if not wait_for(future.done, timeout):
        client.remove_pending_request(future)
        raise TimeoutError(f"service {client.srv_name} did not answer within {timeout} s")
    return future.result()


def free_port() -> int:
    """A TCP port free on 127.0.0.1 now (for a page node of the test's own)."""
    with socket.socket() as probe:
        probe.bind(("127.0.0.1", 0))
        return probe.getsockname()[1]
