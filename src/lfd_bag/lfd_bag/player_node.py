"""The player node: replays a bag onto its topics, like ``ros2 bag play``, then exits.

Parameters:
    bag (string): The bag directory or ``.mcap`` file (required).
    rate (double): 1.0 (default) replays at the recorded speed, 2.0 twice as fast; 0 publishes
        as fast as possible.
    topics (string[]): The topics to replay; empty (default) replays all.
    message_order (string): ``received`` (default) plays the messages in log-time order, timed
        by their log times (when the recorder took them); ``sent`` in publish-time order, timed
        by their publish times (the publishers' source timestamps), as rosbag2's
        ``--message-order sent`` (Kilted) does. A recorder that fell behind took each topic's
        backlog in turn, so across topics only ``sent`` keeps the order of publication (an
        episode's END before the next episode's odometry); it holds the whole bag in memory.
    clock (bool): Publish /clock (rosgraph_msgs/Clock, best effort like rosbag2's) for nodes on
        sim time: each message's time (in message_order) before the message, and the first one
        while waiting for subscribers. A recorded /clock topic is then not replayed. Default
        false. A bag of a graph on sim time (the lockstep simulator) holds the graph's own
        /clock: replay it with clock false and message_order sent to give the nodes the
        clock of the recording, interleaved with the messages as it was.
    wait_for_subscribers (int): Before playing, wait until every replayed topic has this many
        subscribers (default 0: start at once).
    wait_timeout (double): Seconds to wait for them before giving up with an error (default 10).
    queue_depth (int): Publisher queue depth, KEEP_LAST (default 1000), so that a reliable
        subscriber that falls behind for a moment does not lose messages.

Each topic is offered the QoS its recorded publishers offered (rosbag2's rule: their common
profile, else the default). Messages are published as recorded, CDR; before exiting the player
waits until reliable subscribers have acknowledged everything.

    ros2 run lfd_bag player --ros-args -p bag:=session -p rate:=2.0 -p clock:=true
"""

from __future__ import annotations

import itertools
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import rclpy
from lfd_learner.nodes import REPLAY_CLOCK_QOS, STARTUP_ERRORS, exit_with_error, init
from lfd_learner.parameters import declare, path_parameter
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.publisher import Publisher
from rclpy.time import Time
from rosgraph_msgs.msg import Clock

from lfd_bag.bag_reader import BagReadError, RawMessage, message_type, read_raw, read_topics
from lfd_bag.errors import LfdBagError
from lfd_bag.qos import publisher_qos

CLOCK_TOPIC = "/clock"
_SLEEP_SLICE_S = 0.05  # longest sleep before looking whether the node was shut down
_ACK_TIMEOUT = Duration(seconds=5)
_MESSAGE_TIMES: dict[str, Callable[[RawMessage], int]] = {
    "received": lambda message: message.log_time_ns,
    "sent": lambda message: message.publish_time_ns,
}


class PlayerError(LfdBagError, RuntimeError):
    """The bag cannot be replayed, or its subscribers did not appear."""


class Player(Node):
    """Replays one bag; `play` returns when it is done or the node is shut down."""

    def __init__(self) -> None:
        super().__init__("player")
        bag = declare(self, "bag", "", "the bag directory or .mcap file to replay") \
            and path_parameter(self, "bag")
        self._rate = declare(self, "rate", 1.0, "speed against the recording's (0: as fast as "
                             "possible)", at_least=0.0)
        wanted = set(declare(self, "topics", [], "topics to replay (empty: all)",
                             type_=Parameter.Type.STRING_ARRAY))
        order = declare(self, "message_order", "received", "play by log time (received) or "
                        "publish time (sent)", choices=tuple(_MESSAGE_TIMES))
        clock = declare(self, "clock", False, "publish /clock")
        self._subscribers = declare(self, "wait_for_subscribers", 0, "subscribers every topic "
                                    "must have before playing", at_least=0)
        self._wait_timeout = declare(self, "wait_timeout", 10.0, "s to wait for them",
                                     above=0.0)
        depth = declare(self, "queue_depth", 1000, "publisher queue depth (KEEP_LAST)", at_least=1)
        if not bag:
            raise PlayerError("parameter bag (the bag to replay) is not set")
        self._bag = Path(bag)
        self._sent_order = order == "sent"
        self._time_of = _MESSAGE_TIMES[order]

        self._topic_publishers: dict[str, Publisher] = {}
        for topic in read_topics(self._bag):
            if wanted and topic.name not in wanted:
                continue
            if clock and topic.name == CLOCK_TOPIC:
                self.get_logger().info(f"not replaying the recorded {CLOCK_TOPIC}: clock is set")
                continue
            qos = publisher_qos(topic.offered_qos_profiles, depth)
            self._topic_publishers[topic.name] = self.create_publisher(
                message_type(topic.type_name), topic.name, qos
            )
        if missing := wanted - set(self._topic_publishers):
            raise PlayerError(f"{self._bag} has no topics {sorted(missing)}")
        self._clock_publisher = (
            self.create_publisher(Clock, CLOCK_TOPIC, REPLAY_CLOCK_QOS) if clock else None
        )

    def play(self) -> int:
        """Replay the bag; the number of messages published.

        Raises:
            PlayerError: the subscribers did not appear in time.
        """
        messages: Iterator[RawMessage] = read_raw(self._bag, list(self._topic_publishers))
        if self._sent_order:
            messages = iter(sorted(messages, key=self._time_of))  # stable: ties as recorded
        first = next(messages, None)
        if first is None:
            self.get_logger().info(f"{self._bag} has no messages to replay")
            return 0
        first_ns = self._time_of(first)
        self._wait_for_subscribers(first_ns)
        self.get_logger().info(f"playing {self._bag} at rate {self._rate or 'unlimited'}")
        published = 0
        start_wall = time.monotonic()
        for message in itertools.chain([first], messages):
            message_ns = self._time_of(message)
            if self._rate > 0:
                due = start_wall + (message_ns - first_ns) / 1e9 / self._rate
                if not self._sleep_until(due):
                    break
            if not self.context.ok():
                break
            self._publish_clock(message_ns)
            self._topic_publishers[message.topic].publish(message.data)
            published += 1
        if self.context.ok():
            for publisher in self._topic_publishers.values():
                publisher.wait_for_all_acked(_ACK_TIMEOUT)
        self.get_logger().info(f"published {published} messages from {self._bag}")
        return published

    def _publish_clock(self, nanoseconds: int) -> None:
        if self._clock_publisher is not None:
            self._clock_publisher.publish(Clock(clock=Time(nanoseconds=nanoseconds).to_msg()))

    def _wait_for_subscribers(self, start_ns: int) -> None:
        """Wait for the subscribers; meanwhile /clock (if published) shows the bag's start time,
        for subscribers on sim time that wait for a clock first, like a recorder."""
        deadline = time.monotonic() + self._wait_timeout
        while self.context.ok():
            counts = {
                topic: p.get_subscription_count() for topic, p in self._topic_publishers.items()
            }
            waiting = {topic: count for topic, count in counts.items() if count < self._subscribers}
            if not waiting:
                return
            if time.monotonic() > deadline:
                raise PlayerError(
                    f"after {self._wait_timeout} s, topics have fewer than {self._subscribers} "
                    f"subscribers: {waiting}"
                )
            self._publish_clock(start_ns)
            time.sleep(_SLEEP_SLICE_S)

    def _sleep_until(self, due: float) -> bool:
        """Sleep until the monotonic time `due`; False if the node was shut down meanwhile."""
        while (remaining := due - time.monotonic()) > 0:
            if not self.context.ok():
                return False
            time.sleep(min(remaining, _SLEEP_SLICE_S))
        return True


def main(args: list[str] | None = None) -> None:
    try:
        init(args)
        player = Player()
    except (PlayerError, BagReadError, *STARTUP_ERRORS) as error:
        exit_with_error(error)
    try:
        try:
            player.play()
        finally:
            player.destroy_node()
    except (PlayerError, BagReadError) as error:  # no subscribers came, or a damaged bag
        exit_with_error(error)
    except KeyboardInterrupt:
        pass
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
