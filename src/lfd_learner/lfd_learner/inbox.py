"""Subscriptions whose messages the node takes itself, in batches, instead of an executor.

An executor wakes its thread for each message and takes it on its own, which costs a node on
these machines about 40-60 us of its main thread per message, more than most nodes do with it
(bench/bench_experiment.py). A node that need not answer each message at once (a recorder, the
critic's episode records) takes them here when it chooses: wait() until one is waiting, then
take() everything waiting on every subscription in one go, for a few us a message.

The subscriptions are the node's (its name in the graph, its namespace and remappings, the QoS
given), but no executor sees them: nothing is taken until take() is called.
"""

from __future__ import annotations

import contextlib
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.qos import HistoryPolicy, QoSProfile
from rclpy.type_support import check_is_valid_msg_type

Handler = Callable[[bytes, dict[str, Any]], None]  # the CDR bytes and the message info


@dataclass
class _Subscription:
    handle: Any  # _rclpy.Subscription
    msg_type: type
    handler: Handler
    depth: int


class Inbox:
    """Raw subscriptions of node that no executor takes; take() hands their messages to their
    handlers, topic by topic, each topic's in the order they arrived."""

    def __init__(self, node: Node) -> None:
        self._node = node
        self._subscriptions: list[_Subscription] = []
        self._wait_set: Any = None

    def subscribe(self, msg_type: type, topic: str, qos: QoSProfile, handler: Handler) -> int:
        """Subscribe to topic (resolved as Node.create_subscription resolves it); the index
        take() counts its messages by."""
        check_is_valid_msg_type(msg_type)
        self._node.resolve_topic_name(topic)  # a bad name raises here, as create_subscription
        with self._node.handle:
            handle = _rclpy.Subscription(self._node.handle, msg_type, topic, qos.get_c_qos_profile())
        # A queue's worth at most per take(); KEEP_ALL queues have no depth to keep to.
        depth = qos.depth if qos.history is HistoryPolicy.KEEP_LAST else sys.maxsize
        self._subscriptions.append(_Subscription(handle, msg_type, handler, depth))
        self._wait_set = None
        return len(self._subscriptions) - 1

    def wait(self, timeout: float) -> bool:
        """Whether a message is waiting on some subscription, waiting for one at most timeout s."""
        if not self._subscriptions:
            time.sleep(timeout)
            return False
        context = self._node.context.handle
        assert context is not None  # a node's context is initialised
        with contextlib.ExitStack() as handles:
            handles.enter_context(context)
            if self._wait_set is None:
                self._wait_set = _rclpy.WaitSet(len(self._subscriptions), 0, 0, 0, 0, 0, context)
            self._wait_set.clear_entities()
            for subscription in self._subscriptions:
                handles.enter_context(subscription.handle)
                self._wait_set.add_subscription(subscription.handle)
            self._wait_set.wait(round(timeout * 1e9))
            return bool(self._wait_set.get_ready_entities("subscription"))

    def take(self) -> dict[int, int]:
        """Hand the waiting messages to their handlers, at most a queue's worth (the depth of a
        KEEP_LAST queue) per subscription; how many of each (by index of subscription, those
        with any). A whole queue's worth means the queue was found full."""
        taken = {}
        for index, subscription in enumerate(self._subscriptions):
            count = 0
            with subscription.handle:
                while count < subscription.depth:
                    message = subscription.handle.take_message(subscription.msg_type, True)
                    if message is None:
                        break
                    subscription.handler(*message)
                    count += 1
            if count:
                taken[index] = count
        return taken

    def destroy(self) -> None:
        for subscription in self._subscriptions:
            subscription.handle.destroy_when_not_in_use()
        self._subscriptions.clear()
        self._wait_set = None
