"""The recorder node: records topics of the graph to a rosbag2 bag, like ``ros2 bag record``.

Parameters:
    output (string): The bag directory; default ``lfd_<YYYY_MM_DD-HH_MM_SS>``. An existing path
        is refused.
    topics (string[]): The topics to record; empty (default) records every topic that is not
        hidden. Relative names (``odom``, ``~/x``) are resolved against the node's namespace,
        as ``ros2 bag record`` resolves them (``odom`` is ``/odom`` in the root namespace).
    missing_warning (double): Every this many seconds, a requested topic that has not appeared
        (no publisher) yet is warned of, once, naming the topics there are (default 5.0); the
        log at the end names those never recorded.
    discovery_period (double): Seconds between looks for new topics (default 0.2).
    flush_period (double): Seconds between flushes to disk (default 0.5): what a SIGKILL loses;
        metadata.yaml is refreshed at each (``offline reindex`` rebuilds it after a kill).
    take_period (double): Seconds between takes of the waiting messages (default 0.005).
        These periods are of steady (wall) time, also on sim time.
    queue_depth (int): Subscription queue depth, KEEP_LAST (default 1000): at most this many
        messages of a topic wait between two takes. A queue found full is logged: messages may
        have been lost.
    compression (string): MCAP chunk compression, ``none`` (default) or ``zstd``.
    chunk_size (int): Message bytes per MCAP chunk (default rosbag2's, 768 KiB).

A topic is subscribed once it has a publisher, as rosbag2 does it: reliable if every publisher
offers reliable, transient local if every publisher offers it, otherwise best effort and
volatile. The publishers' offered QoS profiles and type hash go into the bag.

The recorded topics' subscriptions are taken by the node itself (lfd_learner/inbox.py), not by an
executor: once a message waits it takes every waiting message of every topic, topic by topic,
at most once per take_period; an executor woke the node and ran a callback for each message,
which cost several times the writing (bench/bench_experiment.py). Timers and parameter services
are served between takes. Composed with other nodes in one process (`composed ... recorder`,
lfd_experiment/composed.py), it takes every take_period whether or not a message waits. A take
that finds a whole queue's worth waiting has found the queue full, the recorder behind (a
KEEP_LAST queue drops its oldest message then, and neither DDS nor rclpy says so; Fast DDS
raises no message-lost event for it): that is counted and logged, as messages may have been
lost.

Times: ``log_time`` is the node's clock when the recorder takes the message (sim time with
use_sim_time, like rosbag2, which then waits for /clock to start as this node does: the newest
/clock, which each take takes first, so the messages of one take share their log time). Without
sim time rosbag2 takes the middleware's reception time instead; the take time differs from it
by the queueing delay only, and keeps log times in file order, which readers of a killed
recorder's (unindexed) bag need. ``publish_time`` is the publisher's source timestamp.
"""

from __future__ import annotations

import signal
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import rclpy
from lfd_learner.inbox import Inbox
from lfd_learner.messages import stamp_from_cdr, to_ns
from lfd_learner.nodes import STARTUP_ERRORS, exit_with_error, init
from lfd_learner.parameters import declare, path_parameter
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import InvalidTopicNameException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.impl.implementation_singleton import rclpy_implementation as _rclpy
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.topic_endpoint_info import TopicEndpointInfo
from rclpy.topic_or_service_is_hidden import topic_or_service_is_hidden
from rosgraph_msgs.msg import Clock as ClockMsg

from lfd_bag.bag_reader import BagReadError, message_type
from lfd_bag.bag_writer import DEFAULT_CHUNK_SIZE, BagError, BagWriter, Compression
from lfd_bag.qos import bag_profile, subscription_qos
from lfd_bag.schema import SchemaError, type_hash

# s to wait for a message before serving the node's timers and services again (discovery, flushes,
# parameters) when nothing comes
_IDLE_WAIT = 0.05
CLOCK_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)  # as rclpy's TimeSource


class _TopicRecorder:
    """The handler of one topic's messages: writes each to the bag."""

    def __init__(self, log_time: Callable[[], int], writer: BagWriter, topic: str) -> None:
        self._log_time = log_time
        self._writer = writer
        self.topic = topic
        self.full = 0  # takes that found its queue full

    def __call__(self, data: bytes, info: dict[str, Any]) -> None:
        log_time = self._log_time()
        self._writer.write(self.topic, data, log_time, info["source_timestamp"] or log_time)


class Recorder(Node):
    """Records the graph's topics to a bag until it is shut down."""

    def __init__(self) -> None:
        super().__init__("recorder")
        # As ros2 bag record: by default a new directory in the working directory.
        given = declare(self, "output", "", "the bag directory (default: lfd_<date-time>)")
        output = path_parameter(self, "output") if given else \
            Path(time.strftime("lfd_%Y_%m_%d-%H_%M_%S")).absolute()
        requested = declare(self, "topics", [], "topics to record (empty: all); relative names "
                            "in the node's namespace", type_=Parameter.Type.STRING_ARRAY)
        try:
            self._wanted = {self.resolve_topic_name(topic, only_expand=True) for topic in requested}
        except InvalidTopicNameException as error:
            raise BagError(f"topics: {error}") from None
        missing_warning = declare(self, "missing_warning", 5.0, "s after which a requested topic "
                                  "with no publisher is warned of", above=0.0)
        discovery_period = declare(self, "discovery_period", 0.2, "s between looks for new topics",
                                   above=0.0)
        flush_period = declare(self, "flush_period", 0.5, "s between flushes to disk", above=0.0)
        self._depth = declare(self, "queue_depth", 1000, "subscription queue depth (KEEP_LAST)",
                              at_least=1)
        compression = declare(self, "compression", "none", "MCAP chunk compression",
                              choices=tuple(Compression))
        chunk_size = declare(self, "chunk_size", DEFAULT_CHUNK_SIZE, "message bytes per MCAP chunk",
                             at_least=1)
        self.take_period = declare(self, "take_period", 0.005, "s between takes of the waiting "
                                   "messages", above=0.0)
        # Composed with other nodes (nodes.spin_nodes), it takes every take_period, idle or not:
        # a take later than that would give the first messages after a pause later log times.
        self.idle_take_period = self.take_period
        self._use_sim_time = self.get_parameter("use_sim_time").value
        # The log time: the node's clock when a message is taken. Without sim time that is the
        # system clock, which time.time_ns reads in well under a microsecond (rclpy's
        # Clock.now() takes about 13 us); on sim time, the newest /clock, taken before the
        # messages at every take (module docstring): the executor would serve the node's own
        # clock only between takes, after the messages.
        self._inbox = Inbox(self)
        self._sim_ns = 0
        if self._use_sim_time:
            self._inbox.subscribe(ClockMsg, "/clock", CLOCK_QOS, self._on_clock)
        self._log_time = (lambda: self._sim_ns) if self._use_sim_time else time.time_ns
        self._taken_ns = 0  # steady time of the last take

        self._writer = BagWriter(output, compression=compression, chunk_size=chunk_size)
        self._recorded: dict[str, _TopicRecorder] = {}
        self._handlers: dict[int, _TopicRecorder] = {}  # by inbox subscription
        self._skipped: set[str] = set()
        # On the steady clock, not the node's: on sim time a clock that stands still (lockstep
        # between episodes, a paused or finished simulation) would stop discovery and flushes.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.create_timer(discovery_period, self._discover, clock=steady)
        self.create_timer(flush_period, self._writer.flush, clock=steady)
        self._missing_warning = missing_warning
        self._warned: set[str] = set()
        if self._wanted:
            self.create_timer(missing_warning, self._warn_missing, clock=steady)
        wanted = ", ".join(sorted(self._wanted)) if self._wanted else "all topics"
        self.get_logger().info(f"recording {wanted} to {self._writer.path}")

    def record(self, timeout: float) -> None:
        """Write the messages waiting, once one has come within timeout s; at most once per
        take_period, so that one wake-up takes many (module docstring)."""
        if not self._inbox.wait(timeout):
            return
        time.sleep(max(0.0, self._taken_ns + self.take_period * 1e9 - time.monotonic_ns()) / 1e9)
        self.take()

    def take(self) -> bool:
        """Write the messages waiting (nodes.TakesInBatches); whether there were any."""
        self._taken_ns = time.monotonic_ns()
        taken = self._inbox.take()
        for index, count in taken.items():
            handler = self._handlers.get(index)
            if handler is not None and count >= self._depth:
                handler.full += 1
                self.get_logger().error(
                    f"{handler.topic}: its queue (queue_depth {self._depth}) was full: the recorder "
                    "fell behind and may have lost messages",
                    throttle_duration_sec=5.0,
                )
        return bool(taken)

    def _on_clock(self, data: bytes, _: dict[str, Any]) -> None:
        stamp_ns = stamp_from_cdr(data)
        self._sim_ns = stamp_ns if stamp_ns is not None else to_ns(deserialize_message(data, ClockMsg).clock)

    def destroy_node(self) -> None:
        """No more messages, then the bag finished (summary, indexes, final metadata.yaml)."""
        self._inbox.destroy()
        super().destroy_node()
        self._close()

    def _close(self) -> None:
        self._writer.close()
        self.get_logger().info(
            f"wrote {self._writer.message_count} messages on {len(self._recorded)} topics "
            f"to {self._writer.path}"
        )
        for topic, callback in self._recorded.items():
            if callback.full:
                self.get_logger().error(
                    f"{topic}: the queue was full {callback.full} times: messages may have been "
                    "lost (a larger queue_depth, or less load, keeps them)"
                )
        if missing := sorted(self._wanted - self._recorded.keys()):
            self.get_logger().warning(f"never recorded (no publisher appeared): {', '.join(missing)}")

    def _warn_missing(self) -> None:
        """Each requested topic that has not appeared yet, once."""
        missing = sorted(self._wanted - self._recorded.keys() - self._skipped - self._warned)
        if not missing:
            return
        there = sorted(t for t, _ in self.get_topic_names_and_types() if not topic_or_service_is_hidden(t))
        for topic in missing:
            self.get_logger().warning(
                f"no publisher of {topic} has appeared in {self._missing_warning:g} s: is the name "
                f"right? (topics there are: {', '.join(there) or 'none'})"
            )
        self._warned.update(missing)

    def _discover(self) -> None:
        if self._use_sim_time and self.get_clock().now().nanoseconds == 0:
            return  # no /clock yet: every log time would be 0
        for topic, types in self.get_topic_names_and_types():
            if topic in self._recorded or topic in self._skipped:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            if not self._wanted and topic_or_service_is_hidden(topic):
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:
                continue  # the subscription's QoS is matched to the publishers: wait for one
            if len(types) != 1:
                self._skip(topic, f"it has more than one type: {types}")
                continue
            try:
                self._subscribe(topic, types[0], publishers)
            except (BagReadError, SchemaError) as error:
                self._skip(topic, str(error))

    def _subscribe(self, topic: str, type_name: str, publishers: list[TopicEndpointInfo]) -> None:
        msg_type = message_type(type_name)
        installed_hash = type_hash(type_name)
        hashes = {str(p.topic_type_hash) for p in publishers} - {"INVALID"}
        topic_hash = hashes.pop() if len(hashes) == 1 else installed_hash
        if topic_hash != installed_hash:
            self.get_logger().warning(
                f"{topic}: the publishers' {type_name} ({topic_hash}) differs from the "
                "installed one, whose definition the bag stores"
            )
        self._writer.add_topic(
            topic, type_name, [bag_profile(p.qos_profile) for p in publishers], topic_hash
        )
        handler = _TopicRecorder(self._log_time, self._writer, topic)
        qos = subscription_qos(publishers, self._depth)
        self._handlers[self._inbox.subscribe(msg_type, topic, qos, handler)] = handler
        self._recorded[topic] = handler
        self.get_logger().info(
            f"recording {topic} ({type_name}, {qos.reliability.name}, {qos.durability.name})"
        )

    def _skip(self, topic: str, reason: str) -> None:
        self._skipped.add(topic)
        self.get_logger().error(f"not recording {topic}: {reason}")


def main(args: list[str] | None = None) -> None:
    # rclpy's handlers end the spin on SIGINT and SIGTERM and then call the handler found at
    # rclpy.init. Replacing Python's KeyboardInterrupt there means no message is half-written.
    signal.signal(signal.SIGINT, lambda signum, frame: None)
    try:
        init(args)
        recorder = Recorder()
    except (BagError, *STARTUP_ERRORS) as error:
        exit_with_error(error)
    executor = SingleThreadedExecutor()
    executor.add_node(recorder)
    try:
        while rclpy.ok():
            executor.spin_once(timeout_sec=0)  # timers, parameter services, the node's clock
            recorder.record(timeout=_IDLE_WAIT)
    except ExternalShutdownException:
        pass
    except _rclpy.RCLError:
        # A shutdown between the check of the context and a wait set's wait ends in this error.
        if recorder.context.ok():
            raise
    finally:
        executor.shutdown()
        recorder.destroy_node()  # before the shutdown: no log to /rosout after it
        rclpy.try_shutdown()


if __name__ == "__main__":
    main()
