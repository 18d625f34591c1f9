"""Publishing that survives a dead subscriber.

A reliable KEEP_ALL writer (the lockstep graph's states and clock, the commands and decisions:
nothing of them may be lost) keeps each sample until every matched reader has acknowledged it.
A reader whose process was killed never does, and stays matched until DDS finds it gone (its
participant's lease runs out); meanwhile the writer's history fills (Fast DDS: 5000 samples,
about 10 s of a lockstep run), a write waits max_blocking_time and fails, and rclpy raises
RCLError ("Failed to publish"). That ended the simulator. A HeldPublisher holds such a message
instead (serialized: the nodes refill their messages) and publishes it again on a timer, with
those published meanwhile behind it in order, until the writer takes them: the graph waits for
the dead reader to be dropped, as it waits for a slow one, and goes on.
"""

from __future__ import annotations

from collections import deque
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.serialization import serialize_message

RETRY_PERIOD = 0.1  # s between attempts; each failed one waits max_blocking_time (100 ms)


class HeldPublisher:
    """A publisher's publish(), with failed messages held and sent again in order."""

    def __init__(self, node: Node, msg_type: type, topic: str, qos: Any) -> None:
        self._node = node
        self.publisher = node.create_publisher(msg_type, topic, qos)
        self._held: deque[bytes] = deque()
        # On the steady clock: sim time stands still while the graph waits for these messages.
        self._timer = node.create_timer(RETRY_PERIOD, self._retry,
                                        clock=Clock(clock_type=ClockType.STEADY_TIME))
        self._timer.cancel()

    @property
    def held(self) -> int:
        """Messages not published yet."""
        return len(self._held)

    def publish(self, msg: Any) -> None:
        if not self._held:
            try:
                self.publisher.publish(msg)
                return
            except _rclpy.RCLError as error:
                self._node.get_logger().warning(
                    f"cannot publish on {self.publisher.topic_name} ({error}): a subscriber that "
                    "takes nothing (a killed process?) until DDS drops it; holding the messages "
                    "and trying again")
                self._timer.reset()
        self._held.append(msg if isinstance(msg, bytes) else serialize_message(msg))

    def _retry(self) -> None:
        while self._held:
            try:
                self.publisher.publish(self._held[0])
            except _rclpy.RCLError:
                return
            self._held.popleft()
        self._timer.cancel()
        self._node.get_logger().info(f"publishing on {self.publisher.topic_name} again")
